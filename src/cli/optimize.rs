//! `roadsim optimize`: comfort-optimal parameters under working-space and road-holding
//! constraints.

use std::path::PathBuf;

use roadsim::io::OutputSet;
use roadsim::sensitivity::design::{DesignLimits, SqpSettings, StartSettings, TravelMeasure};
use roadsim::sensitivity::vehicle::{design_study, DesignSource};

use super::sensitivity::{read_vehicle, resolve_params, BarProgress, Source, SourceArgs};

/// Options of `roadsim optimize`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).multiple(false)))]
pub struct Args {
    /// Vehicle file (TOML).
    #[arg(long, value_name = "V.toml")]
    vehicle: PathBuf,
    /// Where the design is evaluated: a rig excitation (travel constraints only) or the
    /// terrain path over a profile or ISO 8608 road (travel and road holding).
    #[command(flatten)]
    source: SourceArgs,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Parameters to optimise (comma-separated names or globs).
    #[arg(
        long,
        default_value = "corner.*.spring,corner.*.damper",
        value_name = "LIST"
    )]
    params: String,
    /// The body sensor of the comfort index.
    #[arg(long, default_value = "seat", value_name = "NAME")]
    sensor: String,
    /// Suspension working-space limit, m; default: the nominal design's travel.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    travel_limit: Option<f64>,
    /// Travel measure the limit applies to.
    #[arg(long, default_value = "peak", value_parser = ["peak", "rms"])]
    travel_measure: String,
    /// Road holding: r.m.s. dynamic tire load under this fraction of the static load (road
    /// tests only: a rig test has no tire loads) [default: 0.3]
    #[arg(long, value_name = "F", allow_negative_numbers = true)]
    tire_load_fraction: Option<f64>,
    /// Points of the comfort–travel Pareto front (0: none, else 2 to 100).
    #[arg(long, default_value_t = 6, value_name = "N", value_parser = pareto_points)]
    pareto_points: usize,
    /// SQP iteration limit.
    #[arg(long, default_value_t = 40, value_name = "N")]
    max_iterations: usize,
    /// KKT tolerance (scaled Lagrangian gradient and complementarity, relative).
    #[arg(
        long,
        default_value_t = 1e-6,
        value_name = "TOL",
        allow_negative_numbers = true
    )]
    tolerance: f64,
    /// Feasibility tolerance: every constraint value ≤ limit·(1 + this) at convergence.
    #[arg(
        long,
        default_value_t = 1e-6,
        value_name = "TOL",
        allow_negative_numbers = true
    )]
    feasibility: f64,
    /// Finite-difference step of the gradients, as a fraction of each parameter's range
    /// (raise it for models whose response is not smooth at that scale).
    #[arg(
        long,
        default_value_t = 1e-6,
        value_name = "H",
        allow_negative_numbers = true
    )]
    fd_step: f64,
    /// Starts of the SQP, the nominal design included: more than one adds a seeded Latin
    /// hypercube of starts over the parameter ranges and keeps the best end (the SQP is
    /// local; optimize.json lists every start's end).
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = starts)]
    starts: usize,
    /// Seed of the extra starts.
    #[arg(long, default_value_t = 1, value_name = "SEED")]
    seed: u64,
}

/// Runs `roadsim optimize`.
pub fn run(args: Args) -> roadsim::Result<()> {
    // The solver's options are checked (and named) before any file is read.
    SqpSettings {
        max_iterations: args.max_iterations,
        tolerance: args.tolerance,
        feasibility: args.feasibility,
        fd_step: args.fd_step,
        ..SqpSettings::default()
    }
    .validate()
    .map_err(super::usage(
        "options --max-iterations/--tolerance/--feasibility/--fd-step",
    ))?;
    if let Some(t) = args.travel_limit {
        if !(t.is_finite() && t > 0.0) {
            return Err(roadsim::Error::Usage(format!(
                "--travel-limit must be positive (m), got {t}"
            )));
        }
    }
    let tire_load_fraction = args.tire_load_fraction.unwrap_or(0.3);
    if !(tire_load_fraction.is_finite() && tire_load_fraction > 0.0) {
        return Err(roadsim::Error::Usage(format!(
            "--tire-load-fraction must be positive, got {tire_load_fraction}"
        )));
    }
    let vehicle = read_vehicle(&args.vehicle)?;
    let params = resolve_params(&vehicle, Some(&args.params), "--params", &[])?;
    let source = args.source.resolve(&vehicle, &args.vehicle)?;
    if let Source::Rig(_) = source {
        if args.tire_load_fraction.is_some() {
            super::warn(
                "--tire-load-fraction applies to road tests (--profile or --road-class): a rig \
                 test drives the spindles and has no tire loads, so it is ignored",
            );
        }
        super::sensitivity::warn_terrain_only(&vehicle, &params, "cannot change the index");
    }
    let measure = if args.travel_measure == "rms" {
        TravelMeasure::Rms
    } else {
        TravelMeasure::Peak
    };
    let settings = SqpSettings {
        max_iterations: args.max_iterations,
        tolerance: args.tolerance,
        feasibility: args.feasibility,
        fd_step: args.fd_step,
        ..SqpSettings::default()
    };
    let limits = DesignLimits {
        travel: args.travel_limit.unwrap_or(f64::NAN),
        measure,
        tire_load_fraction,
    };
    let progress = BarProgress::new();
    let design_source = match &source {
        Source::Rig(e) => DesignSource::Rig(e),
        Source::Terrain(profile, settings) => DesignSource::Terrain { profile, settings },
    };
    let study = design_study(
        &vehicle,
        &params,
        &args.sensor,
        design_source,
        &limits,
        args.pareto_points,
        &settings,
        &StartSettings {
            starts: args.starts,
            seed: args.seed,
        },
        &progress,
    )?;
    let mut out = OutputSet::new();
    out.add_json("optimize.json", &study)?;
    out.add_text("optimized_vehicle.toml", study.optimized_vehicle.clone());
    if !study.pareto.is_empty() {
        let x: Vec<f64> = study.pareto.iter().map(|p| p.travel_limit).collect();
        let y: Vec<f64> = study.pareto.iter().map(|p| p.index).collect();
        let t: Vec<f64> = study.pareto.iter().map(|p| p.travel).collect();
        let v: Vec<f64> = study.pareto.iter().map(|p| p.max_violation).collect();
        let f: Vec<f64> = study
            .pareto
            .iter()
            .map(|p| if p.feasible { 1.0 } else { 0.0 })
            .collect();
        let cols = [
            ("travel_limit", x.as_slice()),
            ("a_w", y.as_slice()),
            ("travel", t.as_slice()),
            ("max_violation", v.as_slice()),
            ("feasible", f.as_slice()),
        ];
        out.add_table("pareto.csv", &cols)?;
        out.add_table("pareto.parquet", &cols)?;
        out.add_text(
            "pareto.svg",
            roadsim::report::sensitivity::pareto_svg(&study.pareto, &args.travel_measure)?,
        );
    }
    out.commit(&args.out)?;
    warn_local_optima(&study, settings.feasibility);
    let r = &study.result;
    let stopped_short = matches!(
        r.status,
        roadsim::sensitivity::design::DesignStatus::MaxIterations
            | roadsim::sensitivity::design::DesignStatus::Stalled
    );
    if stopped_short && r.max_violation <= settings.feasibility {
        let kinks = if vehicle.has_nonlinear_keys() {
            "; this vehicle's non-linear corners make J kinked where bump stops engage or \
             dampers change rate"
        } else {
            ""
        };
        super::warn(&format!(
            "the design iteration stopped ({}) at KKT residual {:.1e} > tolerance {:.0e}: the \
             design is feasible and the best found, but not shown optimal (more \
             --max-iterations may help{kinks})",
            r.status.as_str(),
            r.kkt_residual,
            settings.tolerance
        ));
    }
    if r.max_violation > settings.feasibility && stopped_short {
        super::warn(&format!(
            "the design iteration stopped ({}) before any design it reached met the limits \
             (the design reported violates them by {:.3e} relative): more --max-iterations \
             may help; optimize.json reports the best compromise",
            r.status.as_str(),
            r.max_violation
        ));
    } else if r.max_violation > settings.feasibility {
        super::warn(&format!(
            "the design found (status {}) violates its limits by {:.3e} relative: \
             they cannot be met within the parameter ranges (relax --travel-limit or \
             --tire-load-fraction, or widen the ranges); optimize.json reports the best \
             compromise",
            r.status.as_str(),
            r.max_violation
        ));
    }
    Ok(())
}

/// Warns when the starts ended at different optima (feasible ends whose J differ by more
/// than 0.1 %): the design space has several local optima.
fn warn_local_optima(study: &roadsim::sensitivity::vehicle::DesignStudy, feasibility: f64) {
    let ends: Vec<f64> = study
        .starts
        .iter()
        .filter(|s| s.max_violation.is_some_and(|v| v <= feasibility))
        .filter_map(|s| s.index)
        .collect();
    let (lo, hi) = ends
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &j| {
            (a.min(j), b.max(j))
        });
    if ends.len() > 1 && hi > lo * 1.001 {
        super::warn(&format!(
            "the {} starts ended at different optima (feasible ends with a_w from {lo:.6} to \
             {hi:.6} m/s²): the design space has several local optima; the best, start {}, \
             is reported and optimize.json lists every start's end",
            study.starts.len(),
            study.best_start
        ));
    }
    let failed = study.starts.iter().filter(|s| s.error.is_some()).count();
    if failed > 0 {
        super::warn(&format!(
            "{failed} of the {} starts could not be evaluated (optimize.json gives each \
             error)",
            study.starts.len()
        ));
    }
}

/// `--starts`: 1 to [`roadsim::sensitivity::design::MAX_STARTS`] (a usage error otherwise,
/// exit 2).
fn starts(s: &str) -> Result<usize, String> {
    let max = roadsim::sensitivity::design::MAX_STARTS;
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        Ok(n) => Err(format!("must be 1 to {max}, got {n}")),
        Err(_) => Err(format!("`{s}` is not a whole number")),
    }
}

/// Most points of `--pareto-points` (each is a constrained optimisation of a few seconds).
const MAX_PARETO_POINTS: usize = 100;

/// `--pareto-points`: 0 (no front) or 2 to [`MAX_PARETO_POINTS`] (a usage error otherwise,
/// exit 2).
fn pareto_points(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(1) => Err("must be 0 (no front) or at least 2 (a front needs two travel limits)".into()),
        Ok(n) if n > MAX_PARETO_POINTS => Err(format!(
            "{n} points: at most {MAX_PARETO_POINTS} (each is a constrained optimisation)"
        )),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("`{s}` is not a whole number")),
    }
}
