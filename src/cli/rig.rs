//! `roadsim rig`: drive iteration on the simulated road simulator.

use std::path::PathBuf;

use roadsim::io::{read_timeseries, OutputSet};
use roadsim::report::rig::rig_study_with;
use roadsim::rig::{ActuatorParams, IterationSettings, RigError};

use super::terrain::load_vehicle;

/// Options of `roadsim rig`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle file (TOML, CONTRACT.md §1; non-linear corner keys are simulated, and the
    /// drive iteration corrects for them).
    #[arg(long)]
    pub vehicle: PathBuf,
    /// Target (CSV or Parquet): t and a_<corner> (m/s²) for every corner.
    #[arg(long)]
    pub target: PathBuf,
    /// Output folder: drive.csv, response.csv, rig.json, convergence.svg,
    /// target_vs_achieved.svg.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest number of iterations after the initial drive (0: play the initial drive
    /// only, the regularised inverse of the identified FRF applied to the target).
    #[arg(long, default_value_t = 10)]
    pub iterations: usize,
    /// Stop when every corner's ||achieved - target|| / ||target|| is at most this.
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub tolerance: f64,
    /// Iteration gain beta in d_{k+1} = d_k + beta H^-1 (target - response_k).
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub gain: f64,
    /// Relative Tikhonov regularisation of the inverse FRF.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub regularisation: f64,
    /// Seed of the random drive used to identify the rig's FRF.
    #[arg(long, default_value_t = 1971)]
    pub seed: u64,
    /// Correction band FMIN,FMAX in Hz (default 0.5 Hz to min(50 Hz, 0.4 × rate)).
    #[arg(long)]
    pub band: Option<String>,
    /// Band-limit the target to the correction band before iterating (what a rig can
    /// reproduce); the error and correlation are then against the band-limited target,
    /// which is written as target_band_limited.csv.
    #[arg(long)]
    pub band_limit_target: bool,
    /// Length of the fades at the start and end of the drive, s: the rig starts and ends at
    /// rest, so the drive cannot follow a target that does not fade in and out itself there
    /// (shorter fades leave the drive too little time to get there; on unfaded 0.5-20 Hz
    /// targets 0.5 to 1 s did best, depending on the target).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub fade: f64,
}

/// Smallest r.m.s. of a target column, m/s².
const MIN_TARGET_RMS: f64 = 1e-100;

/// Runs `roadsim rig`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let settings = IterationSettings {
        max_iterations: args.iterations,
        tolerance: args.tolerance,
        gain: args.gain,
        regularisation: args.regularisation,
        seed: args.seed,
        fade_s: args.fade,
        band: args
            .band
            .as_deref()
            .map(super::shape::parse_band)
            .transpose()?,
        ..IterationSettings::default()
    };
    // Each setting is an option of the same name (the others keep their defaults).
    settings.validate().map_err(|e| match e {
        RigError::Setting { name, msg } => roadsim::Error::Usage(format!("--{name}: {msg}")),
        e => e.into(),
    })?;
    let vehicle = load_vehicle(&args.vehicle)?;
    let names: Vec<String> = vehicle
        .corners
        .iter()
        .map(|c| format!("a_{}", c.name))
        .collect();
    let required: Vec<&str> = names.iter().map(String::as_str).collect();
    let ts = read_timeseries(&args.target, &required)?;
    let target: Vec<Vec<f64>> = required
        .iter()
        .map(|n| ts.column(n).map(<[f64]>::to_vec).unwrap_or_default())
        .collect();
    // A corner without motion, or with so little that its square underflows (an r.m.s.
    // below 1e-100 m/s², e.g. a unit slip), has no error to iterate on.
    if let Some((name, c)) = required
        .iter()
        .zip(&target)
        .find(|(_, c)| roadsim::comfort::metrics::rms(c) < MIN_TARGET_RMS)
    {
        let peak = c.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let what = if peak == 0.0 {
            "is zero throughout".to_string()
        } else {
            format!(
                "has an r.m.s. below {MIN_TARGET_RMS:e} m/s² (its largest value is {peak:e}: \
                 is it in m/s²?)"
            )
        };
        return Err(roadsim::Error::Invalid(format!(
            "{}: column {name} {what}: a target to iterate towards needs motion at every corner",
            args.target.display()
        )));
    }
    // A setting the target's rate or length makes wrong names its option too.
    let mut study = rig_study_with(
        &vehicle,
        ts.rate(),
        target,
        &ActuatorParams::default(),
        &settings,
        args.band_limit_target,
    )
    .map_err(|e| match e {
        roadsim::Error::Rig(RigError::Setting { name, msg }) => {
            roadsim::Error::Invalid(format!("{}: --{name}: {msg}", args.target.display()))
        }
        roadsim::Error::Rig(RigError::Vehicle(msg)) => {
            roadsim::Error::Invalid(format!("{}: {msg}", args.vehicle.display()))
        }
        e => e,
    })?;
    // Time as in the target file.
    study.t = ts.t.clone();
    let mut set = OutputSet::new();
    let drive = study.drive_columns();
    let drive: Vec<(&str, &[f64])> = drive.iter().map(|(n, c)| (n.as_str(), *c)).collect();
    set.add_table("drive.csv", &drive)?;
    let resp = study.response_columns();
    let resp: Vec<(&str, &[f64])> = resp.iter().map(|(n, c)| (n.as_str(), *c)).collect();
    set.add_table("response.csv", &resp)?;
    set.add_json("rig.json", &study.summary)?;
    set.add_text("convergence.svg", study.convergence_svg.clone());
    set.add_text("target_vs_achieved.svg", study.target_svg.clone());
    if args.band_limit_target {
        let cols: Vec<(&str, &[f64])> = std::iter::once(("t", study.t.as_slice()))
            .chain(
                names
                    .iter()
                    .zip(&study.target)
                    .map(|(n, a)| (n.as_str(), a.as_slice())),
            )
            .collect();
        set.add_table("target_band_limited.csv", &cols)?;
    }
    // A run without --band-limit-target does not leave an earlier run's band-limited target.
    set.own_file("target_band_limited.csv");
    set.commit(&args.out)?;
    let s = &study.summary;
    if s.status == roadsim::rig::IterationStatus::LimitsExceeded {
        let names: Vec<String> = s
            .limits_hit
            .iter()
            .map(|l| format!("{} {}", l.corner, l.limit.as_str()))
            .collect();
        super::warn(&format!(
            "drive iteration reached the tolerance, but the drive exceeds {} actuator limit(s) \
             ({}; rig.json limits_hit): a real rig could not play it (reduce the target or \
             use a rig with more stroke, velocity or force)",
            s.limits_hit.len(),
            names.join(", ")
        ));
    } else if !s.converged {
        let (lo, hi) = s.band_hz;
        let mut msg = format!(
            "drive iteration stopped ({}) at error {:.3} (corner {}: {:.3}) > tolerance {}",
            s.status.as_str(),
            s.rms_error,
            s.worst_corner,
            s.worst_corner_error,
            s.tolerance
        );
        if !s.target_band_limited && s.band_error_floor > s.tolerance {
            msg.push_str(&format!(
                "; {:.2} % of the target's energy lies outside the correction band {lo}-{hi} Hz \
                 (with its tapered edges): a response equal to the band-limited target would \
                 have error {:.3} (rig.json band_error_floor), and the iteration cannot do much \
                 better (band-limit the target with --band-limit-target, or widen --band)",
                100.0 * (1.0 - s.target_band_energy),
                s.band_error_floor
            ));
        }
        if s.fade_error_share > 0.5 {
            msg.push_str(&format!(
                "; {:.0} % of the remaining squared error lies in the {} s fades at the start and \
                 end, where the drive corrections are faded out so that the rig starts and ends \
                 at rest: there the response follows the target only as far as the target itself \
                 is near rest (fading the target in and out over a few seconds, as field targets \
                 are prepared, lowers this part)",
                100.0 * s.fade_error_share,
                s.fade_s
            ));
        }
        if !s.limits_hit.is_empty() {
            msg.push_str(&format!(
                "; {} actuator limit(s) exceeded (rig.json limits_hit)",
                s.limits_hit.len()
            ));
        }
        super::warn(&msg);
    }
    Ok(())
}
