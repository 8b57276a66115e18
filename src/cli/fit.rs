//! `roadsim fit`: identify vehicle parameters from rig records (see `CONTRACT.md`).

use std::path::PathBuf;

use roadsim::ident::lm::LmSettings;
use roadsim::ident::study::{fit_files, FitRequest};
use roadsim::ident::vehicle_fit::Weighting;

/// Channel weighting on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WeightingArg {
    /// Each channel divided by its measured standard deviation (r.m.s. about its mean).
    Rms,
    /// Each channel divided by its estimated noise level (its r.m.s. residual, re-estimated
    /// and refitted until it settles); use when channels have different noise-to-signal
    /// ratios.
    Noise,
}

/// Options of `roadsim fit`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle file (TOML, CONTRACT.md §1); its `[fit]` table gives free parameters and bounds.
    #[arg(long)]
    pub vehicle: PathBuf,
    /// Response file (CSV or Parquet); repeat for several experiments sharing one cost.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Output folder: fit.json, fitted_vehicle.toml and SVG reports.
    #[arg(long)]
    pub out: PathBuf,
    /// Free parameters, comma-separated names or globs (overrides `[fit].free`).
    #[arg(long, value_delimiter = ',')]
    pub free: Option<Vec<String>>,
    /// Iteration limit of the Levenberg–Marquardt solver (at least 1).
    #[arg(long, default_value_t = 100, value_parser = max_iterations)]
    pub max_iterations: u64,
    /// Channel weighting.
    #[arg(long, value_enum, default_value = "rms")]
    pub weighting: WeightingArg,
    /// Global start: number of seeded candidates (with a Nelder–Mead refinement on the first
    /// 1500 samples) before the polish; 0 or 1 starts from the file's values (at most 10000).
    #[arg(long, default_value_t = 0, value_parser = super::whole_in::<0, 10_000>)]
    pub starts: usize,
    /// Seed of the global start.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Free parameters (comma-separated exact names) that also get a 95 % profile-likelihood
    /// interval, `profile_ci95` in fit.json (one refit per trial value: slower).
    #[arg(long, value_delimiter = ',')]
    pub profile: Vec<String>,
}

impl Args {
    /// The fit request these options describe.
    pub fn request(&self) -> FitRequest {
        FitRequest {
            free: self.free.clone(),
            free_origin: "--free".into(),
            settings: LmSettings {
                max_iterations: self.max_iterations,
                ..LmSettings::default()
            },
            weighting: match self.weighting {
                WeightingArg::Rms => Weighting::Rms,
                WeightingArg::Noise => Weighting::Noise,
            },
            starts: self.starts,
            seed: self.seed,
            profile: self.profile.clone(),
        }
    }
}

/// Runs `roadsim fit`: everything is computed before the output folder is written.
pub fn run(args: Args) -> roadsim::Result<()> {
    if let Some(free) = &args.free {
        if free.iter().all(|s| s.trim().is_empty()) {
            return Err(roadsim::Error::Usage(
                "--free: no free parameters given".into(),
            ));
        }
    }
    let outcome = fit_files(&args.vehicle, &args.data, &args.request())?;
    let set = roadsim::report::ident::fit_outputs(&outcome)?;
    set.commit(&args.out)?;
    Ok(())
}

/// `--max-iterations`: at least 1 (a usage error otherwise, exit 2).
fn max_iterations(s: &str) -> Result<u64, String> {
    super::at_least_one(s).map(|n| n as u64)
}
