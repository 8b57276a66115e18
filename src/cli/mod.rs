//! Command-line parsing and dispatch. Each sub-command lives in its own module with an
//! `Args` struct (clap) and a `run` function; errors become one line on stderr and exit 1,
//! bad usage exits 2 (clap's convention): a command line that is wrong by itself (an option
//! value out of its range, contradicting options — [`usage`]) exits 2, a failure that
//! depends on what the files hold exits 1.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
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
        to_stderr(&format!(
            "error: internal error (a bug in roadsim): {}",
            one_line(&msg)
        ));
    }));
    let cli = match parse() {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() => {
            // Bad usage is one line too: clap's message up to its first blank line (a list
            // of missing options is indented below it), without the usage block and the
            // `--help` hint that follow.
            let text = e.render().to_string();
            let body: Vec<&str> = text
                .lines()
                .skip_while(|l| l.trim().is_empty())
                .take_while(|l| !l.trim().is_empty())
                .map(str::trim)
                .collect();
            to_stderr(&body.join(" "));
            return ExitCode::from(2);
        }
        Err(e) => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
    };
    roadsim::io::protect_inputs();
    // SIGINT, SIGTERM (what a scheduler sends at its time limit) and SIGHUP: remove this
    // run's unfinished outputs, say so in the contract's one line, and exit 1.
    let _ = ctrlc::set_handler(|| {
        roadsim::io::remove_unfinished();
        to_stderr("error: interrupted by a signal; the outputs being written were removed");
        std::process::exit(1);
    });
    let result = std::panic::catch_unwind(|| run(cli.command));
    match result {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            to_stderr(&format!("error: {}", one_line(&e.to_string())));
            ExitCode::from(if matches!(e, roadsim::Error::Usage(_)) {
                2
            } else {
                1
            })
        }
        Err(_) => ExitCode::from(1),
    }
}

/// The command line, parsed. Option values may be negative numbers (`--iterations -1`), so
/// that the option's own range check names it instead of clap reading `-1` as an unknown
/// flag.
fn parse() -> Result<Cli, clap::Error> {
    fn negatives(cmd: clap::Command) -> clap::Command {
        cmd.mut_args(|a| {
            if a.get_action().takes_values() {
                a.allow_negative_numbers(true)
            } else {
                a
            }
        })
        .mut_subcommands(negatives)
    }
    let mut cmd = negatives(Cli::command());
    let matches = cmd.try_get_matches_from_mut(std::env::args_os())?;
    Cli::from_arg_matches(&matches).map_err(|e| e.format(&mut cmd))
}

/// Reads the time series `path` for its signal column `column` (`--column` of `comfort`,
/// `psd` and `integrate`), which may not be the time column.
fn read_signal(path: &std::path::Path, column: &str) -> roadsim::Result<roadsim::io::TimeSeries> {
    if column == "t" {
        return Err(roadsim::Error::Usage(format!(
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

/// An error message as the one line the CLI prints: whitespace runs become one space, and
/// numbers that Rust's `Display` spells out in full (`1e300` as 301 digits, `1e-300` as 302
/// characters) are written in scientific notation instead (see [`compact_numbers`]).
fn one_line(s: &str) -> String {
    compact_numbers(&s.split_whitespace().collect::<Vec<_>>().join(" "))
}

/// Prints `warning: msg` as one line on stderr, numbers compacted like errors' (`one_line`).
pub(crate) fn warn(msg: &str) {
    to_stderr(&format!("warning: {}", one_line(msg)));
}

/// Writes `line` and a newline to stderr, ignoring a failure to write: `eprintln!` panics
/// when stderr cannot be written (a log on a full disk), and a panic while reporting an
/// error aborted the process (SIGABRT) with its outputs left in place.
pub(crate) fn to_stderr(line: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{line}");
    let _ = err.flush();
}

/// Writes `bytes` to stdout; a failure (a full disk, a closed pipe) is an error of the run.
pub(crate) fn to_stdout(bytes: &[u8]) -> roadsim::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .map_err(|e| roadsim::Error::Invalid(format!("standard output: {e}")))
}

/// Longest plain decimal number always left as it is: 17 significant digits and a point,
/// e.g. `0.30000000000000004`. Longer ones are rewritten when their magnitude is at least
/// [`PLAIN_ABOVE`] or below [`PLAIN_BELOW`] (where `Display` pads with zeros); integer counts
/// below 1e16 are never touched.
const LONGEST_PLAIN_NUMBER: usize = 18;
/// Magnitudes from which long numbers are written in scientific notation.
const PLAIN_ABOVE: f64 = 1e16;
/// Magnitudes below which long numbers are written in scientific notation.
const PLAIN_BELOW: f64 = 1e-5;

/// Rewrites each stand-alone decimal number longer than [`LONGEST_PLAIN_NUMBER`] characters
/// whose magnitude is at least [`PLAIN_ABOVE`] or below [`PLAIN_BELOW`] in scientific
/// notation: the same `f64` (the shortest round-trip digits, so nothing is lost), e.g.
/// `1e300` instead of `1000…0`, `-1.25e-20` instead of `-0.0000000000000000000125`. A number
/// is stand-alone when it neither continues a word, path or file name (letter, digit, `_`,
/// `.`, `/` or `\` before it) nor runs on into one (letter or `_` after it); a sentence's
/// final `.` is not part of it.
fn compact_numbers(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = String::with_capacity(s.len());
    let mut copied = 0;
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b"_./\\".contains(&b[i - 1])));
        if !starts {
            i += 1;
            continue;
        }
        let mut end = i;
        let mut dot = false;
        while end < b.len() && (b[end].is_ascii_digit() || (b[end] == b'.' && !dot)) {
            dot |= b[end] == b'.';
            end += 1;
        }
        if b[end - 1] == b'.' {
            end -= 1;
        }
        let runs_on = end < b.len() && (b[end].is_ascii_alphabetic() || b[end] == b'_');
        if end - i > LONGEST_PLAIN_NUMBER && !runs_on {
            if let Some(x) = s[i..end]
                .parse::<f64>()
                .ok()
                .filter(|x| x.abs() >= PLAIN_ABOVE || (*x != 0.0 && x.abs() < PLAIN_BELOW))
            {
                out.push_str(&s[copied..i]);
                out.push_str(&format!("{x:e}"));
                copied = end;
            }
        }
        i = end.max(i + 1);
    }
    out.push_str(&s[copied..]);
    out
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

/// Makes an error of checking option values before any file is read a usage error (exit
/// 2), prefixed with the options it is about: `map_err(usage("option --segment"))`.
pub(crate) fn usage<E: std::fmt::Display>(options: &str) -> impl FnOnce(E) -> roadsim::Error + '_ {
    move |e| roadsim::Error::Usage(format!("{options}: {e}"))
}

/// Option value parser: a whole number from `LO` to `HI` (a bad value is a usage error).
pub(crate) fn whole_in<const LO: usize, const HI: usize>(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (LO..=HI).contains(&n) => Ok(n),
        Ok(n) => Err(format!("must be {LO} to {HI}, got {n}")),
        Err(_) => Err(format!("`{s}` is not a whole number")),
    }
}

/// Option value parser: a whole number of at least 1 (a bad value is a usage error, exit 2).
pub(crate) fn at_least_one(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("`{s}` is not a whole number")),
    }
}

#[cfg(test)]
mod tests {
    use super::compact_numbers;

    #[test]
    fn long_numbers_are_written_in_scientific_notation() {
        let big = format!("must be positive, got {}", -1e300);
        assert!(big.len() > 300);
        assert_eq!(compact_numbers(&big), "must be positive, got -1e300");
        let tiny = format!("step {} is too small.", 1.5e-300);
        assert_eq!(compact_numbers(&tiny), "step 1.5e-300 is too small.");
        let odd = format!("({}, {})", 123456789.0e20, 2.0f64.powi(-70));
        assert_eq!(
            compact_numbers(&odd),
            "(1.23456789e28, 8.470329472543003e-22)"
        );
        let edge = format!("{} {} {}", -1.25e-20, -1.25e23, -1e-19);
        assert_eq!(compact_numbers(&edge), "-1.25e-20 -1.25e23 -1e-19");
        // Round trip: the rewritten number is the same f64.
        let x = 6.02214076e123;
        assert_eq!(compact_numbers(&x.to_string()).parse::<f64>().unwrap(), x);
    }

    #[test]
    fn short_numbers_paths_and_names_are_left_alone() {
        for s in [
            "got 30000 at row 1234567890123456",
            "0.30000000000000004 and 0.000012345678901234567 and 1234567.8901234567",
            "/data/run_000000000000000000000000000001.csv: bad",
            "corner.a1000000000000000000000000000.spring",
            "file 0000000000000000000000000000001x.csv",
            "0.000001 and 12345.678",
        ] {
            assert_eq!(compact_numbers(s), s);
        }
    }
}
