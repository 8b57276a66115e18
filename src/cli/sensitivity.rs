//! `roadsim sensitivity`: how the comfort index depends on every chosen parameter.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use roadsim::io::OutputSet;
use roadsim::sensitivity::morris::MorrisSettings;
use roadsim::sensitivity::sobol::SobolSettings;
use roadsim::sensitivity::study::StudySettings;
use roadsim::sensitivity::vehicle::{iso8608_profile, terrain_study, vehicle_study, Excitation};
use roadsim::sensitivity::Progress;
use roadsim::vehicle::params::ParamId;
use roadsim::vehicle::terrain::{Profile, TerrainSettings};
use roadsim::vehicle::{Vehicle, VehicleError};

/// Options of `roadsim sensitivity`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).multiple(false)))]
pub struct Args {
    /// Vehicle file (TOML).
    #[arg(long, value_name = "V.toml")]
    vehicle: PathBuf,
    /// Where the excitation comes from.
    #[command(flatten)]
    source: SourceArgs,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Parameters to study (comma-separated names or globs); default: the vehicle's
    /// `[fit].free`, else body mass and inertias and every corner spring and damper.
    #[arg(long, value_name = "LIST")]
    params: Option<String>,
    /// The body sensor the index is evaluated at.
    #[arg(long, default_value = "seat", value_name = "NAME")]
    sensor: String,
    /// Comfort limit on a_w (m/s²) for the acceptable intervals; default: where the nominal
    /// design's ISO 2631-1 Annex C comfort label gives way to the next (0.315, 0.561,
    /// 0.894, 1.414 or 2.236: Annex C's ranges overlap, and the labels change at the
    /// geometric mean of each overlap, e.g. √(0.8·1.0) between "fairly uncomfortable" and
    /// "uncomfortable"), or 1.25 × the nominal a_w above 2.236.
    #[arg(long, value_name = "A_W", allow_negative_numbers = true)]
    limit: Option<f64>,
    /// Points per one-at-a-time sweep (3 to 10000).
    #[arg(long, default_value_t = 21, value_name = "N", value_parser = super::whole_in::<3, 10_000>)]
    sweep_points: usize,
    /// Sobol base sample size N, 2 to 65535 (N (d + 2) model runs; a power of two keeps the
    /// Sobol sequence balanced).
    #[arg(long, default_value_t = 256, value_name = "N", value_parser = super::whole_in::<2, 65_535>)]
    sobol_samples: usize,
    /// Bootstrap resamples for the Sobol intervals (10 to 100000).
    #[arg(long, default_value_t = 500, value_name = "B", value_parser = super::whole_in::<10, 100_000>)]
    bootstrap: usize,
    /// Morris trajectories, 2 to 100000 (r (d + 1) model runs).
    #[arg(long, default_value_t = 20, value_name = "R", value_parser = super::whole_in::<2, 100_000>)]
    morris_trajectories: usize,
    /// Seed of the Sobol scrambling, bootstrap and Morris trajectories.
    #[arg(long, default_value_t = 1, value_name = "SEED")]
    seed: u64,
    /// Skip the Sobol study.
    #[arg(long)]
    no_sobol: bool,
    /// Skip the Morris screening.
    #[arg(long)]
    no_morris: bool,
    /// Road tests (`--profile`, `--road-class`): the relative step of the elasticities'
    /// central differences (the check column uses half). Default: sized from the noise of
    /// the index at the nominal point, reported as `gradient_step` and `index_noise`.
    #[arg(long, value_name = "REL", allow_negative_numbers = true)]
    road_step: Option<f64>,
}

/// The excitation source options shared by `sensitivity` and `optimize`: exactly one of a
/// rig file, a terrain profile or an ISO 8608 road class.
#[derive(Debug, Clone, clap::Args)]
#[group(skip)]
pub(crate) struct SourceArgs {
    /// Excitation: a time series with a `u_<corner>` column (m) for every corner.
    #[arg(long, value_name = "E.csv", group = "source")]
    pub excitation: Option<PathBuf>,
    /// Terrain profile (columns `x` and `z`, or `z_left` and `z_right`, m) driven over at
    /// `--speed` (the terrain path). `sensitivity` drives every parameter vector over it
    /// (a road test: tire and unsprung parameters count); `optimize` likewise.
    #[arg(long, value_name = "P.csv", group = "source")]
    pub profile: Option<PathBuf>,
    /// An ISO 8608 road class (A–H) generated with `--length` and `--road-seed`, driven over
    /// at `--speed`.
    #[arg(long, value_name = "CLASS", group = "source")]
    pub road_class: Option<String>,
    /// Speed over the profile or road, m/s.
    #[arg(
        long,
        default_value_t = 10.0,
        value_name = "M_PER_S",
        allow_negative_numbers = true,
        conflicts_with = "excitation"
    )]
    pub speed: f64,
    /// Sample rate of the terrain traverse, Hz.
    #[arg(
        long,
        default_value_t = 200.0,
        value_name = "HZ",
        allow_negative_numbers = true,
        conflicts_with = "excitation"
    )]
    pub rate: f64,
    /// Length of the generated road, m.
    #[arg(
        long,
        default_value_t = 200.0,
        value_name = "M",
        allow_negative_numbers = true,
        conflicts_with_all = ["excitation", "profile"]
    )]
    pub length: f64,
    /// Seed of the generated road.
    #[arg(long, default_value_t = 1, value_name = "SEED", conflicts_with_all = ["excitation", "profile"])]
    pub road_seed: u64,
}

/// The resolved excitation source.
pub(crate) enum Source {
    /// A rig file's spindle signals.
    Rig(Excitation),
    /// A profile and the traverse settings.
    Terrain(Profile, TerrainSettings),
}

impl SourceArgs {
    /// Reads or generates the source (`vehicle` read from `vehicle_path`, for warnings).
    pub(crate) fn resolve(
        &self,
        vehicle: &Vehicle,
        vehicle_path: &Path,
    ) -> roadsim::Result<Source> {
        if let Some(path) = &self.excitation {
            let excitation = read_excitation(path, vehicle)?;
            super::simulate::warn_unresolved_mode(vehicle, vehicle_path, path, excitation.dt);
            return Ok(Source::Rig(excitation));
        }
        // The terrain path drives the tires and unsprung masses.
        vehicle.check_terrain_keys()?;
        let settings = TerrainSettings::new(self.speed, self.rate)
            .map_err(super::usage("options --speed/--rate"))?;
        // A rate whose Nyquist frequency is below the body's modes gives a comfort index of
        // the record's samples, not of the ride (--rate 1: a_w 0.036 m/s² against 0.77).
        let top = roadsim::vehicle::model::RigModel::new(vehicle).highest_mode_hz();
        if top.is_finite() && top > 0.5 * self.rate {
            super::warn(&format!(
                "{}: the body's fastest mode ({top:.4e} Hz) lies above the Nyquist frequency of \
                 --rate {} Hz, so the traverse cannot resolve it and the comfort index is \
                 unreliable: give a --rate of at least {:.0} Hz",
                vehicle_path.display(),
                roadsim::io::ten_digits(self.rate),
                (10.0 * top).ceil()
            ));
        }
        let profile = if let Some(path) = &self.profile {
            let table = roadsim::io::read_table_with(
                path,
                &["x"],
                roadsim::vehicle::terrain::Profile::COLUMNS,
            )?;
            Profile::from_table(&table).map_err(VehicleError::from)?
        } else {
            let class = self.road_class.as_deref().ok_or_else(|| {
                roadsim::Error::Invalid(
                    "no excitation: give --excitation, --profile or --road-class".into(),
                )
            })?;
            // The generated road depends on the options alone: a traverse too short or too
            // long for a record is a usage error naming them (it failed later, exit 1,
            // naming none).
            let samples = self.length / self.speed * self.rate;
            let most = roadsim::vehicle::terrain::MAX_SAMPLES as f64;
            if !(16.0..=most).contains(&samples) {
                return Err(roadsim::Error::Usage(format!(
                    "options --length/--speed/--rate: a road of {} m at {} m/s, sampled at {} \
                     Hz, gives {samples:.3e} samples (need 16 to {most:.0})",
                    self.length, self.speed, self.rate
                )));
            }
            let dx = (self.speed / self.rate).min(0.05);
            iso8608_profile(class, self.length, dx, self.road_seed)
                .map_err(super::usage("options --road-class/--length"))?
        };
        Ok(Source::Terrain(profile, settings))
    }
}

/// Warns that the tire and unsprung parameters among `params` do not enter a rig test
/// (the spindles are driven), so that they `consequence` (e.g. "have zero sensitivity").
pub(crate) fn warn_terrain_only(vehicle: &Vehicle, params: &[ParamId], consequence: &str) {
    let tire: Vec<String> = params
        .iter()
        .filter(|p| matches!(p, ParamId::Corner { field, .. } if field.is_terrain_only()))
        .map(|&p| vehicle.param_name(p))
        .collect();
    if !tire.is_empty() {
        super::warn(&format!(
            "tire and unsprung parameters do not enter a rig test (the spindles are driven), \
             so these {consequence}: {}; give --profile or --road-class for a road test",
            tire.join(", ")
        ));
    }
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub(crate) struct BarProgress {
    bar: Mutex<Option<ProgressBar>>,
}

impl BarProgress {
    pub(crate) fn new() -> Self {
        Self {
            bar: Mutex::new(None),
        }
    }
}

impl Progress for BarProgress {
    fn start(&self, stage: &str, total: u64) {
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template("{msg:40} [{bar:30}] {pos}/{len} ({eta})") {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(stage.to_string());
        if let Ok(mut b) = self.bar.lock() {
            *b = Some(bar);
        }
    }
    fn advance(&self, n: u64) {
        if let Ok(b) = self.bar.lock() {
            if let Some(bar) = b.as_ref() {
                bar.inc(n);
            }
        }
    }
    fn finish(&self) {
        if let Ok(mut b) = self.bar.lock() {
            if let Some(bar) = b.take() {
                bar.finish_and_clear();
            }
        }
    }
}

/// Reads and validates the vehicle file.
pub(crate) fn read_vehicle(path: &Path) -> roadsim::Result<Vehicle> {
    let text = roadsim::io::read_text(path)?;
    Ok(Vehicle::from_toml(&text, path)?)
}

/// Reads the excitation's `u_<corner>` columns.
pub(crate) fn read_excitation(path: &Path, vehicle: &Vehicle) -> roadsim::Result<Excitation> {
    let cols: Vec<String> = vehicle
        .corners()
        .iter()
        .map(|c| format!("u_{}", c.name))
        .collect();
    let req: Vec<&str> = cols.iter().map(String::as_str).collect();
    let ts = roadsim::io::read_timeseries(path, &req)?;
    let mut u = Vec::with_capacity(cols.len());
    for c in &cols {
        let col = ts.column(c).ok_or_else(|| {
            roadsim::Error::Invalid(format!("{}: missing column `{c}`", path.display()))
        })?;
        u.push(col.to_vec());
    }
    if u.iter().all(|c| c.iter().all(|&v| v == c[0])) {
        let what = if u.iter().flatten().all(|&v| v == 0.0) {
            "zero"
        } else {
            "constant (the body rests at its static equilibrium)"
        };
        return Err(roadsim::Error::Invalid(format!(
            "{}: every spindle input ({}) is {what}: nothing excites the vehicle, so the \
             comfort index is 0",
            path.display(),
            cols.join(", ")
        )));
    }
    Ok(Excitation { dt: ts.dt, u })
}

/// Resolves `--params` (or the default list) into parameter ids, canonical order, no
/// duplicates.
pub(crate) fn resolve_params(
    vehicle: &Vehicle,
    list: Option<&str>,
    option: &str,
    default: &[&str],
) -> roadsim::Result<Vec<ParamId>> {
    let patterns: Vec<String> = match list {
        Some(l) => l
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(String::from)
            .collect(),
        None => default.iter().map(|s| s.to_string()).collect(),
    };
    if patterns.is_empty() {
        // Only an option can be empty (the defaults never are): bad usage, exit 2.
        return Err(roadsim::Error::Usage(format!(
            "{option}: no parameters given"
        )));
    }
    let mut ids = Vec::new();
    for p in &patterns {
        ids.extend(vehicle.expand(p, option)?);
    }
    ids.sort();
    ids.dedup();
    Ok(ids)
}

/// The default parameter list of a sensitivity study.
pub(crate) fn default_study_params(vehicle: &Vehicle) -> Vec<String> {
    match vehicle.fit() {
        Some(f) if !f.free.is_empty() => f.free.clone(),
        _ => vec![
            "body.mass".into(),
            "body.ixx".into(),
            "body.iyy".into(),
            "corner.*.spring".into(),
            "corner.*.damper".into(),
        ],
    }
}

/// Adds a result table (numbers and the `parameter` names) as both CSV and Parquet.
pub(crate) fn add_tables(
    out: &mut OutputSet,
    stem: &str,
    cols: &[(String, roadsim::sensitivity::study::TableColumn)],
) -> roadsim::Result<()> {
    let view: Vec<(&str, roadsim::io::Cells<'_>)> =
        cols.iter().map(|(n, v)| (n.as_str(), v.cells())).collect();
    out.add_cells(format!("{stem}.csv"), &view)?;
    out.add_cells(format!("{stem}.parquet"), &view)?;
    Ok(())
}

/// Runs `roadsim sensitivity`.
pub fn run(args: Args) -> roadsim::Result<()> {
    if let Some(l) = args.limit {
        if !(l.is_finite() && l > 0.0) {
            return Err(roadsim::Error::Usage(format!(
                "--limit must be a positive a_w in m/s², got {l}"
            )));
        }
    }
    let vehicle = read_vehicle(&args.vehicle)?;
    let defaults = default_study_params(&vehicle);
    let defaults: Vec<&str> = defaults.iter().map(String::as_str).collect();
    let params = resolve_params(&vehicle, args.params.as_deref(), "--params", &defaults)?;
    let source = args.source.resolve(&vehicle, &args.vehicle)?;
    let settings = StudySettings {
        limit: args.limit,
        sweep_points: args.sweep_points,
        sobol: (!args.no_sobol).then_some(SobolSettings {
            samples: args.sobol_samples,
            bootstrap: args.bootstrap,
            seed: args.seed,
        }),
        morris: (!args.no_morris).then_some(MorrisSettings {
            trajectories: args.morris_trajectories,
            levels: 4,
            seed: args.seed,
        }),
        ..StudySettings::default()
    };
    if let Some(h) = args.road_step {
        if matches!(source, Source::Rig(_)) {
            return Err(roadsim::Error::Usage(
                "--road-step applies to road tests (--profile or --road-class); a rig test's \
                 elasticities are exact"
                    .into(),
            ));
        }
        if !(h.is_finite() && h > 0.0 && h <= 0.5) {
            return Err(roadsim::Error::Usage(format!(
                "--road-step must be in (0, 0.5], got {h}"
            )));
        }
    }
    let progress = BarProgress::new();
    let report = match &source {
        // A rig test: the model driven by the file's spindle motion.
        Source::Rig(excitation) => {
            warn_terrain_only(&vehicle, &params, "have zero sensitivity");
            vehicle_study(
                &vehicle,
                &params,
                &args.sensor,
                excitation,
                &settings,
                &progress,
            )?
        }
        // A road test: every evaluation drives the vehicle over the road again.
        Source::Terrain(profile, terrain) => terrain_study(
            &vehicle,
            &params,
            &args.sensor,
            profile,
            terrain,
            &settings,
            args.road_step,
            &progress,
        )?,
    };
    let mut out = OutputSet::new();
    out.add_json("sensitivity.json", &report)?;
    for (stem, cols) in report.tables() {
        add_tables(&mut out, &stem, &cols)?;
    }
    for (name, svg) in roadsim::report::sensitivity::study_figures(&report)? {
        out.add_text(name, svg);
    }
    out.commit(&args.out)?;
    Ok(())
}
