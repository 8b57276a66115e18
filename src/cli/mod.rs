//! Command-line parsing and dispatch. Each sub-command lives in its own module with an
//! `Args` struct (clap) and a `run` function; errors become one line on stderr and exit 1,
//! bad usage exits 2 (clap's convention).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod batch;
mod bode;
mod comfort;
mod demo;
mod fit;
mod integrate;
mod noise;
mod optimize;
mod psd;
mod rig;
mod sensitivity;
mod shape;
mod simulate;
mod terrain;

/// roadsim — a workbench for laboratory road-simulator (shaker rig) testing of vehicles.
#[derive(Debug, Parser)]
#[command(name = "roadsim", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Identify vehicle parameters from rig data (bounded Levenberg–Marquardt).
    Fit(fit::Args),
    /// Drive the ride model with a file's spindle displacements.
    Simulate(simulate::Args),
    /// Terrain profile → tire and vehicle model → spindle control signals.
    Terrain(terrain::Args),
    /// Drive iteration on the simulated road simulator.
    Rig(rig::Args),
    /// ISO 2631-1 evaluation of one acceleration channel.
    Comfort(comfort::Args),
    /// Welch power spectral density of one channel.
    Psd(psd::Args),
    /// Frequency response of the double integrator G2(s) = K s²/(s + a)⁴.
    Bode(bode::Args),
    /// Play an acceleration channel through G2(s) to give displacement.
    Integrate(integrate::Args),
    /// Design the filtered-noise shaping filter from an acceleration PSD.
    Shape(shape::Args),
    /// Seeded white noise through a shaping filter.
    Noise(noise::Args),
    /// Sensitivity of the comfort index to every physical parameter.
    Sensitivity(sensitivity::Args),
    /// Comfort-optimal parameters under travel and road-holding constraints.
    Optimize(optimize::Args),
    /// Run many fit jobs from a manifest in parallel.
    Batch(batch::Args),
    /// Join the summaries of sharded batch runs.
    BatchMerge(batch::MergeArgs),
    /// The whole study on the shipped fixtures, with an HTML report.
    Demo(demo::Args),
}

/// Parses the command line, runs the command, and maps errors to exit codes.
pub fn main() -> ExitCode {
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        eprintln!(
            "error: internal error (a bug in roadsim): {}",
            one_line(&msg)
        );
    }));
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    roadsim::io::protect_inputs();
    let result = std::panic::catch_unwind(|| run(cli.command));
    match result {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {}", one_line(&e.to_string()));
            ExitCode::from(1)
        }
        Err(_) => ExitCode::from(1),
    }
}

/// Reads the time series `path` for its signal column `column` (`--column` of `comfort`,
/// `psd` and `integrate`), which may not be the time column.
fn read_signal(path: &std::path::Path, column: &str) -> roadsim::Result<roadsim::io::TimeSeries> {
    if column == "t" {
        return Err(roadsim::Error::Invalid(format!(
            "{}: --column t is the time column; name a signal column",
            path.display()
        )));
    }
    Ok(roadsim::io::read_timeseries(path, &[column])?)
}

/// The column `column` of `ts`, read from `path`.
fn signal_column<'a>(
    ts: &'a roadsim::io::TimeSeries,
    path: &std::path::Path,
    column: &str,
) -> roadsim::Result<&'a [f64]> {
    ts.column(column).ok_or_else(|| {
        roadsim::Error::Invalid(format!("{}: missing column {column}", path.display()))
    })
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn run(command: Command) -> roadsim::Result<()> {
    match command {
        Command::Fit(a) => fit::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Terrain(a) => terrain::run(a),
        Command::Rig(a) => rig::run(a),
        Command::Comfort(a) => comfort::run(a),
        Command::Psd(a) => psd::run(a),
        Command::Bode(a) => bode::run(a),
        Command::Integrate(a) => integrate::run(a),
        Command::Shape(a) => shape::run(a),
        Command::Noise(a) => noise::run(a),
        Command::Sensitivity(a) => sensitivity::run(a),
        Command::Optimize(a) => optimize::run(a),
        Command::Batch(a) => batch::run(a),
        Command::BatchMerge(a) => batch::merge(a),
        Command::Demo(a) => demo::run(a),
    }
}
