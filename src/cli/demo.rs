//! `roadsim demo`: the whole study on the shipped fixtures, written to one folder with an
//! `index.html` that links every SVG.
//!
//! The demo is a list of [`Step`]s. Each step reads what it needs from the fixtures folder,
//! calls the library's study functions and returns its figures (file name, SVG) and a report
//! [`Section`] (caption with the key numbers, optional table). Steps run in parallel (one
//! thread each; their inner work shares rayon's pool); their
//! outputs are gathered in step order into one [`OutputSet`] and committed at the end, so a
//! failed step leaves nothing behind and the same fixtures always give the same bytes.
//!
//! To add a step: write `fn my_step(ctx: &Context) -> roadsim::Result<StepOutput>` calling the
//! library, and append `Step { name: "...", run: my_step }` to [`STEPS`].
//!
//! The study, in report order: the paper's techniques 1 and 2 (Figures 1–5), terrain to
//! spindle over the Belgian block, drive iteration on the simulated rig, the fit of the
//! fixture rig run (with the fixture's true values beside the fitted ones), ISO 2631-1
//! comfort of the seat, the sensitivity study and the comfort-optimal design of the
//! *identified* model, and an inventory of the fixtures. The fit is shared by the steps
//! that need the identified model ([`Context::fit`]: computed once, whichever step asks
//! first).
//!
//! `--quick` runs the same study with smaller sample counts (Sobol N, Morris trajectories,
//! sweep points, Pareto points, SQP iterations) for the CLI test; the default is the full
//! study.

use roadsim::ident::study::FitRequest;
use roadsim::io::{self, OutputSet};
use roadsim::report::ident::FitStudy;
use roadsim::report::{self, Chart, Scale, Section, Series, Style};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Options of `roadsim demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created if missing); receives index.html and every SVG.
    #[arg(long, default_value = "reports/demo")]
    pub out: PathBuf,
    /// Folder with the shipped fixtures (default: ./fixtures, else the source tree's).
    #[arg(long)]
    pub fixtures: Option<PathBuf>,
    /// Smaller sample counts (Sobol N = 64, Morris 6 trajectories, 11-point sweeps, 3-point
    /// Pareto front, 15 SQP iterations) for a fast check; the default is the full study.
    #[arg(long)]
    pub quick: bool,
}

/// What every step may read.
pub struct Context {
    /// The fixtures folder.
    pub fixtures: PathBuf,
    /// Smaller sample counts (see [`Args::quick`]).
    pub quick: bool,
    /// The fit of the fixture rig run, computed once by the first step that asks.
    fit: OnceLock<Result<FitStudy, String>>,
}

impl Context {
    /// A context on `fixtures`.
    pub fn new(fixtures: PathBuf, quick: bool) -> Self {
        Self {
            fixtures,
            quick,
            fit: OnceLock::new(),
        }
    }

    /// The fit of `m151_rig_run.csv` starting from `m151.toml` (its `[fit]` free list,
    /// default solver settings) with its figures (`roadsim::report::ident::fit_study`).
    pub fn fit(&self) -> roadsim::Result<&FitStudy> {
        self.fit
            .get_or_init(|| {
                report::ident::fit_study(
                    &self.fixtures.join(VEHICLE),
                    &[self.fixtures.join(RIG_RUN)],
                    &FitRequest::default(),
                )
                .map_err(|e| e.to_string())
            })
            .as_ref()
            .map_err(|e| roadsim::Error::Invalid(format!("fit of {RIG_RUN}: {e}")))
    }
}

/// What one step produced.
#[derive(Default)]
pub struct StepOutput {
    /// Figures as (file name relative to the output folder, SVG document). They are linked
    /// from the step's section automatically, in this order.
    pub figures: Vec<(String, String)>,
    /// Other files to write (CSV, JSON, ...), relative to the output folder.
    pub files: OutputSet,
    /// The report section (title, caption with the key numbers, optional table).
    pub section: Section,
}

/// One step of the demo study.
pub struct Step {
    /// Short name, used in error messages.
    pub name: &'static str,
    /// Runs the step.
    pub run: fn(&Context) -> roadsim::Result<StepOutput>,
}

/// The study, in report order.
pub const STEPS: &[Step] = &[
    Step {
        name: "signal",
        run: signal_path,
    },
    Step {
        name: "terrain",
        run: terrain_path,
    },
    Step {
        name: "rig",
        run: rig_iteration,
    },
    Step {
        name: "fit",
        run: fit_rig_run,
    },
    Step {
        name: "comfort",
        run: seat_comfort,
    },
    Step {
        name: "sensitivity",
        run: sensitivity_study,
    },
    Step {
        name: "road-test sensitivity",
        run: road_test_sensitivity,
    },
    Step {
        name: "design",
        run: comfort_design,
    },
    Step {
        name: "design on the terrain path",
        run: terrain_design,
    },
    Step {
        name: "fixtures",
        run: fixtures_overview,
    },
];

/// The seed of every random signal in the demo.
const SEED: u64 = 1971;
/// The vehicle of the study (nominal M151).
const VEHICLE: &str = "m151.toml";
/// The rig run that is fitted (made with the "true" M151, see fixtures/README.md).
const RIG_RUN: &str = "m151_rig_run.csv";
/// The terrain profile of the terrain path.
const PROFILE: &str = "belgian_block.csv";
/// The drive-iteration target.
const RIG_TARGET: &str = "rig_target.csv";
/// Speed over the Belgian block, m/s.
const TERRAIN_SPEED: f64 = 10.0;
/// Sample rate of the spindle signals, Hz.
const TERRAIN_RATE: f64 = 500.0;
/// Road-holding limit of the terrain-path design (r.m.s. dynamic / static tire load).
const TERRAIN_TIRE_LOAD: f64 = 0.8;
/// Sample rate of the body on the terrain-path studies (road-test sensitivity, design), Hz.
const STUDY_RATE: f64 = 200.0;

/// The Belgian block profile of the fixtures (its optional columns checked, as the CLI does).
fn belgian_block(ctx: &Context) -> roadsim::Result<roadsim::vehicle::terrain::Profile> {
    use roadsim::vehicle::terrain::Profile;
    let table = io::read_table_with(&ctx.fixtures.join(PROFILE), &["x"], Profile::COLUMNS)?;
    Ok(Profile::from_table(&table).map_err(roadsim::vehicle::VehicleError::from)?)
}

/// Formats a number for a report table: 6 significant digits (trailing zeros dropped), in
/// exponent form below 1e-3 and from 1e6 on.
fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    if x.abs() < 1e-3 || x.abs() >= 1e6 {
        return format!("{x:.5e}");
    }
    let decimals = (5 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Step "signal": the paper's techniques 1 and 2 on the field-like record and PSD —
/// Figures 1–5, the double-integration accuracy check, the shaping-filter fit against eq. 6,
/// and the noise validation (`roadsim::report::signal::paper_figures`).
fn signal_path(ctx: &Context) -> roadsim::Result<StepOutput> {
    let accel = io::read_timeseries(&ctx.fixtures.join("field_accel.csv"), &["a_fl"])?;
    let psd = io::read_table(&ctx.fixtures.join("field_psd.csv"), &["f", "psd"])?;
    let study = report::signal::paper_figures(
        accel.require("a_fl")?,
        accel.dt,
        psd.require("f")?,
        psd.require("psd")?,
        SEED,
    )?;
    let n = &study.numbers;
    let caption = format!(
        "Technique 1 (double integration, G2(s) = s²/(s + 4)⁴): the displacement control \
         signal differentiated twice correlates with the field acceleration at r = {} in \
         0.5–50 Hz. Technique 2 (filtered noise): the shaping filter fitted to \
         fixtures/field_psd.csv has max / rms error {} / {} dB against the desired response \
         and stays within {} dB of the paper's eq. 6 over 0.5–50 Hz; the seeded noise \
         (seed {SEED}) has variance {} × theory and channel cross-correlation {}.",
        num(n.double_integration_correlation),
        num(n.fit_max_error_db),
        num(n.fit_rms_error_db),
        num(n.fit_vs_eq6_max_db),
        num(n.noise_variance_ratio),
        num(n.noise_channel_correlation),
    );
    let poly = |p: &[f64]| p.iter().map(|c| num(*c)).collect::<Vec<_>>().join(", ");
    let table = vec![
        vec!["quantity".to_string(), "value".to_string()],
        vec![
            "double-integration correlation (0.5–50 Hz)".into(),
            num(n.double_integration_correlation),
        ],
        vec!["fitted H(s) numerator".into(), poly(&n.fit_num)],
        vec!["fitted H(s) denominator".into(), poly(&n.fit_den)],
        vec!["fit max error (dB)".into(), num(n.fit_max_error_db)],
        vec!["fit rms error (dB)".into(), num(n.fit_rms_error_db)],
        vec!["fit vs eq. 6, max (dB)".into(), num(n.fit_vs_eq6_max_db)],
        vec![
            "noise variance / theory".into(),
            num(n.noise_variance_ratio),
        ],
        vec![
            "noise channel correlation".into(),
            num(n.noise_channel_correlation),
        ],
    ];
    let section = Section::new("Control signals: the paper's techniques 1 and 2", caption)
        .with_table(table)
        .with_figure_caption(
            "fig1_bode.svg",
            "Figure 1: the double integrator G2(s) = K s²/(s + a)⁴ (K = 1, a = 4 rad/s, and \
             K = 2, a = 3 rad/s) against the ideal 1/s²; the asymptotes cross at a/2π = \
             0.636 Hz, below which G2 rolls off instead of growing without bound.",
        )
        .with_figure_caption(
            "fig2_accel_disp.svg",
            "Figure 2: the field-like spindle acceleration (fixtures/field_accel.csv) and the \
             displacement control signal G2 makes of it.",
        )
        .with_figure_caption(
            "fig2b_accuracy.svg",
            format!(
                "Accuracy check of technique 1: the displacement differentiated twice against \
                 the original acceleration, 0.5–50 Hz band: r = {}.",
                num(n.double_integration_correlation)
            ),
        )
        .with_figure_caption(
            "fig3_psd.svg",
            "Figure 3: Welch PSD of the field record against the acceleration PSD of eq. 6 \
             (eq. 4 with white input of PSD 1).",
        )
        .with_figure_caption(
            "fig4_shape.svg",
            format!(
                "Figure 4: the desired shaping response from the PSD (eq. 5), the fitted \
                 minimum-phase H(s) (max error {} dB, rms {} dB) and the paper's eq. 6 (within \
                 {} dB over 0.5–50 Hz).",
                num(n.fit_max_error_db),
                num(n.fit_rms_error_db),
                num(n.fit_vs_eq6_max_db)
            ),
        )
        .with_figure_caption(
            "fig5_noise.svg",
            format!(
                "Figure 5: two channels of seeded white noise (seed {SEED}) through the fitted \
                 H(s), the rig's filtered-noise control signals."
            ),
        )
        .with_figure_caption(
            "fig5b_noise_validation.svg",
            format!(
                "Noise validation: histogram against the Gaussian PDF, autocorrelation, \
                 cross-correlation between the channels (lag-0 r = {}) and output PSD against \
                 |H|² (variance {} × theory).",
                num(n.noise_channel_correlation),
                num(n.noise_variance_ratio)
            ),
        );
    Ok(StepOutput {
        figures: study.figures,
        files: OutputSet::new(),
        section,
    })
}

/// Where the fixtures are: `--fixtures`, else `./fixtures`, else the source tree's.
fn fixtures_dir(arg: Option<PathBuf>) -> PathBuf {
    if let Some(dir) = arg {
        return dir;
    }
    let local = PathBuf::from("fixtures");
    if local.is_dir() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// Runs every step and assembles the output set (nothing is written).
pub fn build(ctx: &Context, steps: &[Step]) -> roadsim::Result<OutputSet> {
    // One OS thread per step (not rayon tasks): a step waiting for the shared fit
    // ([`Context::fit`]) must not block a rayon worker that the fit itself needs.
    let results: Vec<roadsim::Result<StepOutput>> = std::thread::scope(|scope| {
        let handles: Vec<_> = steps
            .iter()
            .map(|s| scope.spawn(move || (s.run)(ctx)))
            .collect();
        handles
            .into_iter()
            .zip(steps)
            .map(|(h, s)| {
                h.join().unwrap_or_else(|_| {
                    Err(roadsim::Error::Invalid(format!(
                        "demo step '{}' panicked",
                        s.name
                    )))
                })
            })
            .collect()
    });
    let mut out = OutputSet::new();
    let mut sections = Vec::with_capacity(steps.len());
    for (step, result) in steps.iter().zip(results) {
        let mut o = result
            .map_err(|e| roadsim::Error::Invalid(format!("demo step '{}': {e}", step.name)))?;
        for (name, svg) in o.figures {
            if out.get(&name).is_some() || name == "index.html" {
                return Err(roadsim::Error::Invalid(format!(
                    "demo step '{}': output '{name}' is produced twice",
                    step.name
                )));
            }
            if !o.section.figures.contains(&name) {
                o.section.figures.push(name.clone());
            }
            out.add_text(name, svg);
        }
        out.merge("", o.files);
        sections.push(o.section);
    }
    let intro = format!(
        "roadsim demo{}: the whole laboratory road-simulator study on the shipped fixtures \
         (all synthetic; see fixtures/README.md for how each was made), in the order a test \
         engineer meets it: control signals from field data (the 1971 TACOM paper's \
         techniques 1 and 2), terrain to spindle (technique 3), drive iteration on the rig, \
         identification of the vehicle from a rig run, ride comfort (ISO 2631-1), how comfort \
         depends on each parameter of the identified model, and the comfort-optimal design. \
         Every figure is an SVG in this folder; click one to open it at full size.",
        if ctx.quick {
            " (--quick: reduced sample counts)"
        } else {
            ""
        }
    );
    out.add_text(
        "index.html",
        report::html_page(
            "roadsim — laboratory road-simulator study",
            &intro,
            &sections,
        ),
    );
    Ok(out)
}

/// Runs `roadsim demo`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let ctx = Context::new(fixtures_dir(args.fixtures), args.quick);
    let out = build(&ctx, STEPS)?;
    let n = out.len();
    out.commit(&args.out)?;
    // The outputs are in place: a failure to say so does not fail the run.
    let done = format!(
        "demo: wrote {n} files; open {}\n",
        args.out.join("index.html").display()
    );
    let _ = super::to_stdout(done.as_bytes());
    Ok(())
}

/// A label for a fixture's column in a figure legend.
fn series_for(table: &io::Table, x: &str, ys: &[String]) -> Vec<Series> {
    let xs = table.column(x).unwrap_or_default();
    ys.iter()
        .filter_map(|name| {
            table
                .column(name)
                .map(|y| Series::line(name.clone(), xs, y))
        })
        .collect()
}

/// Step "fixtures": an inventory of the shipped fixtures (rows, columns, sampling) with a
/// quick-look plot of each numeric table (first column on x, up to four other columns).
fn fixtures_overview(ctx: &Context) -> roadsim::Result<StepOutput> {
    let files = io::list_dir(&ctx.fixtures)?;
    let mut table = vec![vec![
        "file".to_string(),
        "kind".into(),
        "rows".into(),
        "columns".into(),
        "rate (Hz)".into(),
        "duration (s)".into(),
    ]];
    let mut figures = Vec::new();
    for path in &files {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or_default()
            .to_ascii_lowercase();
        match ext.as_str() {
            "csv" | "parquet" => {
                let t = io::read_table(path, &[])?;
                let (rate, dur) = match io::TimeSeries::from_table(t.clone()) {
                    Ok(ts) => (format!("{:.6}", ts.rate()), format!("{:.3}", ts.duration())),
                    Err(_) => ("—".into(), "—".into()),
                };
                table.push(vec![
                    name.clone(),
                    "table".into(),
                    t.len().to_string(),
                    t.names.join(", "),
                    rate,
                    dur,
                ]);
                let Some(x) = t.names.first().cloned() else {
                    continue;
                };
                let ys: Vec<String> = t.names.iter().skip(1).take(4).cloned().collect();
                if ys.is_empty() {
                    continue;
                }
                let log = x == "f";
                let mut chart = Chart::new(format!("fixtures/{name}"), x.clone(), "value").scales(
                    if log { Scale::Log } else { Scale::Linear },
                    if log { Scale::Log } else { Scale::Linear },
                );
                chart.series = series_for(&t, &x, &ys);
                let stem = name.rsplit_once('.').map_or(name.as_str(), |(s, _)| s);
                figures.push((
                    format!("fixture_{stem}.svg"),
                    report::chart_svg(&chart, 900, 360)?,
                ));
            }
            "toml" | "json" | "md" => {
                let text = io::read_text(path)?;
                table.push(vec![
                    name,
                    ext,
                    text.lines().count().to_string() + " lines",
                    String::new(),
                    String::new(),
                    String::new(),
                ]);
            }
            _ => {}
        }
    }
    let caption = format!(
        "{} fixture files in {}; each numeric table was read and validated by roadsim::io \
         (CONTRACT.md §2 for time series) and is plotted below (first column on x).",
        table.len() - 1,
        ctx.fixtures.display()
    );
    Ok(StepOutput {
        figures,
        files: OutputSet::new(),
        section: Section::new("Appendix: the shipped fixtures", caption).with_table(table),
    })
}

/// A serialisable enum's contract spelling (`"converged"`, ...).
fn label<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|j| j.as_str().map(String::from))
        .unwrap_or_default()
}

/// An interval as `lo … hi`.
fn interval(i: Option<[f64; 2]>) -> String {
    i.map_or_else(
        || "—".into(),
        |[lo, hi]| format!("{} … {}", num(lo), num(hi)),
    )
}

/// Step "terrain": technique 3 — the nominal M151 driven over the Belgian block
/// (`roadsim::report::rig::terrain_study`), its spindle displacements being the rig's control
/// signals.
fn terrain_path(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::comfort::metrics::rms;
    use roadsim::vehicle::terrain::TerrainSettings;
    use roadsim::vehicle::VehicleError;
    let vehicle = super::terrain::load_terrain_vehicle(&ctx.fixtures.join(VEHICLE))?;
    let profile = belgian_block(ctx)?;
    let settings = TerrainSettings::new(TERRAIN_SPEED, TERRAIN_RATE).map_err(VehicleError::from)?;
    let study = roadsim::report::rig::terrain_study(&vehicle, &profile, &settings)?;
    let rec = &study.record;
    let mut rows = vec![vec![
        "corner".to_string(),
        "r.m.s. u (mm)".into(),
        "peak |u| (mm)".into(),
        "r.m.s. spindle acceleration (m/s²)".into(),
        "tire off the ground (% of time)".into(),
    ]];
    let mut worst_lift = 0.0_f64;
    for (i, name) in rec.names.iter().enumerate() {
        let u = rec.u.get(i).map_or(&[][..], Vec::as_slice);
        let a = rec.a.get(i).map_or(&[][..], Vec::as_slice);
        let peak = u.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        worst_lift = worst_lift.max(rec.lift_fraction(i));
        rows.push(vec![
            name.clone(),
            num(1e3 * rms(u)),
            num(1e3 * peak),
            num(rms(a)),
            num(100.0 * rec.lift_fraction(i)),
        ]);
    }
    let duration = rec.t.last().copied().unwrap_or(0.0);
    let caption = format!(
        "Technique 3 (terrain to spindle): the nominal M151 (fixtures/{VEHICLE}, tire and \
         unsprung dynamics included) driven at {TERRAIN_SPEED} m/s over the synthetic Belgian \
         block (fixtures/{PROFILE}, 100 m), sampled at {TERRAIN_RATE} Hz for {} s. The spindle \
         displacements u are the rig's control signals: playing them on the rig reproduces the \
         body motion of the drive without the test course. The worst tire is off the ground \
         {} % of the time (lift-off is kept in the model, not linearised away).",
        num(duration),
        num(100.0 * worst_lift)
    );
    let section = Section::new("Terrain to spindle: the Belgian block at 10 m/s", caption)
        .with_table(rows)
        .with_figure_caption(
            "terrain_spindle.svg",
            "Top: the profile of both tracks; middle: the spindle displacement per corner \
             (the rig's control signals); bottom: tire lift-off per corner (raised while the \
             tire is off the ground).",
        );
    Ok(StepOutput {
        figures: vec![("terrain_spindle.svg".into(), study.svg)],
        files: OutputSet::new(),
        section,
    })
}

/// Step "rig": drive iteration on the simulated road simulator towards the field-like
/// spindle-acceleration target (`roadsim::report::rig::rig_study`, default settings as
/// `roadsim rig`).
fn rig_iteration(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::rig::{ActuatorParams, IterationSettings};
    let vehicle = super::terrain::load_vehicle(&ctx.fixtures.join(VEHICLE))?;
    let cols: Vec<String> = vehicle
        .corners
        .iter()
        .map(|c| format!("a_{}", c.name))
        .collect();
    let req: Vec<&str> = cols.iter().map(String::as_str).collect();
    let ts = io::read_timeseries(&ctx.fixtures.join(RIG_TARGET), &req)?;
    let target = req
        .iter()
        .map(|n| ts.require(n).map(<[f64]>::to_vec))
        .collect::<Result<Vec<_>, _>>()?;
    let settings = IterationSettings::default();
    let study = roadsim::report::rig::rig_study(
        &vehicle,
        ts.rate(),
        target,
        &ActuatorParams::default(),
        &settings,
    )?;
    let s = &study.summary;
    let mut rows = vec![{
        let mut h = vec!["drive".to_string(), "r.m.s. error".into()];
        h.extend(study.names.iter().map(|n| format!("correlation {n}")));
        h
    }];
    for (k, it) in s.iterations.iter().enumerate() {
        let mut r = vec![
            if k == 0 {
                "initial (H⁻¹ · target)".to_string()
            } else {
                format!("iteration {k}")
            },
            num(it.rms_error),
        ];
        r.extend(it.corner_correlation.values().map(|c| format!("{c:.6}")));
        rows.push(r);
    }
    let limits = if s.limits_hit.is_empty() {
        "no actuator limit (stroke, velocity, force) was reached".to_string()
    } else {
        let hits: Vec<String> = s
            .limits_hit
            .iter()
            .map(|h| {
                format!(
                    "{} {} (peak {} vs {})",
                    h.corner,
                    label(&h.limit),
                    num(h.peak),
                    num(h.limit_value)
                )
            })
            .collect();
        format!("actuator limits reached: {}", hits.join("; "))
    };
    let caption = format!(
        "Drive iteration (the laboratory side of technique 3): the rig's frequency response is \
         identified with a seeded random drive (seed {}), the drive is started from its \
         regularised inverse applied to the target (fixtures/{RIG_TARGET}: field-like spindle \
         accelerations, {} s at {} Hz) and corrected d ← d + β H⁻¹ (target − response), \
         β = {}. Status: {} after {} played drives; the returned drive (no. {}) has relative \
         r.m.s. error {} (tolerance {}) and worst-corner correlation {:.6} between field and \
         laboratory spindle acceleration; {limits}. Closed-loop actuator bandwidth with the \
         lightest unsprung mass: {} Hz.",
        settings.seed,
        num(ts.duration()),
        num(ts.rate()),
        num(settings.gain),
        label(&s.status),
        s.iterations.len(),
        s.best_iteration,
        num(s.rms_error),
        num(s.tolerance),
        s.correlation,
        num(s.actuator_bandwidth_hz),
    );
    let mut files = OutputSet::new();
    files.add_json("rig.json", s)?;
    let section = Section::new("Drive iteration on the road simulator", caption)
        .with_table(rows)
        .with_figure_caption(
            "rig_convergence.svg",
            format!(
                "Convergence: relative r.m.s. error (log scale, tolerance line) and worst-corner \
                 correlation per played drive; final error {}.",
                num(s.rms_error)
            ),
        )
        .with_figure_caption(
            "rig_target_vs_achieved.svg",
            "Field target against the spindle acceleration achieved in the laboratory with \
             the returned drive, per corner, over 4 s in the middle of the record.",
        );
    Ok(StepOutput {
        figures: vec![
            ("rig_convergence.svg".into(), study.convergence_svg),
            ("rig_target_vs_achieved.svg".into(), study.target_svg),
        ],
        files,
        section,
    })
}

/// The "true" value of a parameter in the rig run `m151_rig_run.csv`: the nominal
/// `m151.toml` changed as fixtures/README.md documents (springs +8 %, dampers −12 %,
/// `body.cg_x` +40 mm, `body.iyy` +10 %, everything else nominal).
fn rig_run_truth(nominal: &roadsim::vehicle::Vehicle, name: &str) -> Option<f64> {
    let v = nominal.get(nominal.param(name).ok()?);
    Some(
        if name.starts_with("corner.") && name.ends_with(".spring") {
            v * 1.08
        } else if name.starts_with("corner.") && name.ends_with(".damper") {
            v * 0.88
        } else if name == "body.cg_x" {
            v + 0.040
        } else if name == "body.iyy" {
            v * 1.10
        } else {
            v
        },
    )
}

/// Step "fit": the fit of the fixture rig run from the nominal file
/// (`roadsim::ident::study::fit_files`, figures by `roadsim::report::ident::fit_svgs`), with
/// the fixture's true values beside the fitted ones.
fn fit_rig_run(ctx: &Context) -> roadsim::Result<StepOutput> {
    let study = ctx.fit()?;
    let out = &study.outcome;
    let nominal = super::sensitivity::read_vehicle(&ctx.fixtures.join(VEHICLE))?;
    let j = &out.json;
    let mut rows = vec![vec![
        "parameter".to_string(),
        "start (m151.toml)".into(),
        "true".into(),
        "fitted".into(),
        "std error".into(),
        "95 % interval".into(),
        "fitted − true (% of true)".into(),
        "true value inside the interval".into(),
    ]];
    let mut inside = 0;
    let mut worst: f64 = 0.0;
    for p in &j.parameters {
        let truth = rig_run_truth(&nominal, &p.name);
        let err = truth.map(|t| 100.0 * (p.value - t) / t.abs().max(f64::MIN_POSITIVE));
        if let Some(e) = err {
            worst = worst.max(e.abs());
        }
        let contains = match (truth, p.ci95) {
            (Some(t), Some([lo, hi])) => {
                let c = lo <= t && t <= hi;
                inside += usize::from(c);
                if c { "yes" } else { "no" }.to_string()
            }
            _ => "—".into(),
        };
        rows.push(vec![
            p.name.clone(),
            num(p.initial),
            truth.map_or_else(|| "—".into(), num),
            num(p.value),
            p.std_error.map_or_else(|| "— (at a bound)".into(), num),
            interval(p.ci95),
            err.map_or_else(|| "—".into(), |e| format!("{e:+.3}")),
            contains,
        ]);
    }
    let fits: Vec<String> = j
        .channels
        .iter()
        .map(|c| format!("{} {:.2} %", c.name, c.fit_percent))
        .collect();
    let min_fit = j
        .channels
        .iter()
        .map(|c| c.fit_percent)
        .fold(f64::INFINITY, f64::min);
    let warnings = if j.warnings.is_empty() {
        "no warnings".to_string()
    } else {
        format!("warnings: {}", j.warnings.join(" "))
    };
    let caption = format!(
        "Identification (the paper's closing proposal): the {} free parameters of \
         fixtures/{VEHICLE} ([fit] table) fitted by Levenberg–Marquardt to the rig run \
         fixtures/{RIG_RUN} (20 s at 500 Hz, measured spindle displacements in, body and seat \
         responses out, 0.1–1 % sensor noise). Status {} after {} iterations ({} model \
         evaluations), cost {}. Fit per channel (100 (1 − NRMSE), as MATLAB's compare): {}; \
         worst {:.2} %. The rig run was made with a \"true\" vehicle documented in \
         fixtures/README.md: every fitted value is within {:.3} % of it, and {} of {} true \
         values lie inside the 95 % interval (the intervals assume white residuals and the \
         model structure; they are a precision, not an accuracy, statement); {warnings}. \
         fitted_vehicle.toml holds the identified model used by the sensitivity and design \
         sections.",
        j.parameters.len(),
        label(&j.status),
        j.iterations,
        j.evaluations,
        num(j.cost),
        fits.join(", "),
        min_fit,
        worst,
        inside,
        j.parameters.len(),
    );
    let figures = study.figures.clone();
    let mut section = Section::new("Identification of the rig run", caption).with_table(rows);
    for (name, _) in &figures {
        let what = if name.starts_with("fit_overlay") {
            format!(
                "Measured, initial-model and fitted-model responses per channel (fit percent \
                 in the legend; worst fitted channel {min_fit:.2} %)."
            )
        } else if name.starts_with("fit_residuals") {
            "Residual (measured − fitted) per channel and its PSD against the measured \
             signal's: a flat residual PSD far below the signal means only sensor noise is \
             left."
                .to_string()
        } else if name == "fit_correlation.svg" {
            "Correlation matrix of the fitted parameters (from the Jacobian at the \
             solution); values near ±1 flag parameters the data cannot separate."
                .to_string()
        } else {
            format!(
                "Cost ½Σr² and scaled step per accepted iteration ({} iterations).",
                j.iterations
            )
        };
        section = section.with_figure_caption(name.clone(), what);
    }
    let mut files = OutputSet::new();
    files.add_text("fitted_vehicle.toml", out.fitted.to_toml());
    Ok(StepOutput {
        figures,
        files,
        section,
    })
}

/// Step "comfort": ISO 2631-1 (Wk) and absorbed power of the seat acceleration of the rig run,
/// measured and as the identified model reproduces it (`roadsim::comfort::evaluate`).
fn seat_comfort(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::comfort::{self, Weighting, ABSORBED_POWER_LIMIT_W};
    let ts = io::read_timeseries(&ctx.fixtures.join(RIG_RUN), &["seat_az"])?;
    let a = ts.require("seat_az")?;
    let measured = comfort::evaluate(a, ts.dt, Weighting::Wk)?;
    let power = comfort::absorbed_power(a, ts.dt)?;
    let fit = &ctx.fit()?.outcome;
    let model: Option<&[f64]> = fit.traces.first().and_then(|tr| {
        tr.names
            .iter()
            .position(|n| n == "seat_az")
            .and_then(|i| tr.fitted.get(i))
            .map(Vec::as_slice)
    });
    let (model_r, model_p) = match model {
        Some(m) => (
            Some(comfort::evaluate(m, ts.dt, Weighting::Wk)?),
            Some(comfort::absorbed_power(m, ts.dt)?),
        ),
        None => (None, None),
    };
    let duration = ts.len() as f64 * ts.dt;
    let vdv_ratio = measured.vdv / (measured.a_w * duration.powf(0.25));
    let mtvv_ratio = measured.mtvv / measured.a_w;
    let basic_ok = measured.crest_factor <= 9.0 && mtvv_ratio <= 1.5 && vdv_ratio <= 1.75;
    let m = |f: &dyn Fn(&comfort::ComfortReport) -> String| {
        model_r.as_ref().map_or_else(|| "—".to_string(), f)
    };
    let rows = vec![
        vec![
            "quantity".to_string(),
            "measured seat_az".into(),
            "identified model".into(),
        ],
        vec![
            "a_w, Wk-weighted r.m.s. (m/s²)".into(),
            num(measured.a_w),
            m(&|r| num(r.a_w)),
        ],
        vec![
            "comfort reaction (ISO 2631-1 Annex C)".into(),
            measured.comfort.clone().unwrap_or_default(),
            m(&|r| r.comfort.clone().unwrap_or_default()),
        ],
        vec![
            "VDV (m/s^1.75)".into(),
            num(measured.vdv),
            m(&|r| num(r.vdv)),
        ],
        vec![
            "MTVV, 1 s running r.m.s. (m/s²)".into(),
            num(measured.mtvv),
            m(&|r| num(r.mtvv)),
        ],
        vec![
            "crest factor".into(),
            num(measured.crest_factor),
            m(&|r| num(r.crest_factor)),
        ],
        vec![
            "absorbed power, vertical (W)".into(),
            num(power),
            model_p.map_or_else(|| "—".into(), num),
        ],
    ];
    let caption = format!(
        "Ride comfort at the driver's seat during the rig run (fixtures/{RIG_RUN}, column \
         seat_az, {} s): a_w = {} m/s² — \"{}\" on the ISO 2631-1 Annex C scale; VDV = {} \
         m/s^1.75, MTVV = {} m/s², crest factor {}. Basic-method checks (ISO 2631-1 §6.3): \
         crest factor ≤ 9, MTVV/a_w = {} ≤ 1.5, VDV/(a_w T^¼) = {} ≤ 1.75 — {}. Absorbed power \
         (Pradko–Lee, vertical) {} W against the US Army's {} W tolerance limit. The \
         identified model, driven by the same spindle motion, gives the values in the last \
         column.",
        num(duration),
        num(measured.a_w),
        measured.comfort.as_deref().unwrap_or_default(),
        num(measured.vdv),
        num(measured.mtvv),
        num(measured.crest_factor),
        num(mtvv_ratio),
        num(vdv_ratio),
        if basic_ok {
            "the weighted r.m.s. is an adequate measure here"
        } else {
            "report VDV / MTVV alongside a_w"
        },
        num(power),
        num(ABSORBED_POWER_LIMIT_W),
    );
    // Figure: a 4 s window of the raw and weighted signals, and the Wk weighting curve.
    let aw = comfort::metrics::weight(a, ts.dt, Weighting::Wk)?;
    let win = ((4.0 / ts.dt) as usize).min(a.len());
    let start = (a.len() - win) / 2;
    let t: Vec<f64> = (start..start + win).map(|k| k as f64 * ts.dt).collect();
    let signal = Chart::new(
        "Seat vertical acceleration (4 s in the middle of the run)",
        "time (s)",
        "acceleration (m/s²)",
    )
    .with(Series::line("seat_az", &t, &a[start..start + win]))
    .with(Series::line("Wk-weighted", &t, &aw[start..start + win]).with_style(Style::Dashed));
    let f: Vec<f64> = (0..=300)
        .map(|k| 10f64.powf(-1.0 + 3.0 * k as f64 / 300.0))
        .collect();
    let g: Vec<f64> = f.iter().map(|&x| Weighting::Wk.gain(x)).collect();
    let weighting = Chart::new(
        "ISO 2631-1 weighting Wk (vertical, seated)",
        "frequency (Hz)",
        "|Wk|",
    )
    .scales(Scale::Log, Scale::Log)
    .with(Series::line("Wk", &f, &g));
    let svg = report::panels_svg(&[signal, weighting], 900, 300)?;
    let section = Section::new("Ride comfort at the seat (ISO 2631-1)", caption)
        .with_table(rows)
        .with_figure_caption(
            "comfort_seat.svg",
            format!(
                "Top: the measured seat acceleration and its Wk-weighted version (a_w = {} \
                 m/s²); bottom: the Wk weighting (band-limited, most sensitive around 4–8 Hz).",
                num(measured.a_w)
            ),
        );
    Ok(StepOutput {
        figures: vec![("comfort_seat.svg".into(), svg)],
        files: OutputSet::new(),
        section,
    })
}

/// Step "sensitivity": how a_w (Wk) at the seat of the *identified* model, driven by the rig
/// run's spindle motion, depends on every fitted parameter
/// (`roadsim::sensitivity::vehicle::vehicle_study`, figures by
/// `roadsim::report::sensitivity::study_figures`).
fn sensitivity_study(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::sensitivity::morris::MorrisSettings;
    use roadsim::sensitivity::sobol::SobolSettings;
    use roadsim::sensitivity::study::StudySettings;
    use roadsim::sensitivity::NoProgress;
    let vehicle = &ctx.fit()?.outcome.fitted;
    let defaults = super::sensitivity::default_study_params(vehicle);
    let defaults: Vec<&str> = defaults.iter().map(String::as_str).collect();
    let params = super::sensitivity::resolve_params(vehicle, None, "--params", &defaults)?;
    let excitation = super::sensitivity::read_excitation(&ctx.fixtures.join(RIG_RUN), vehicle)?;
    let q = ctx.quick;
    let settings = StudySettings {
        sweep_points: if q { 11 } else { 21 },
        sobol: Some(SobolSettings {
            samples: if q { 64 } else { 512 },
            bootstrap: if q { 100 } else { 500 },
            seed: 1,
        }),
        morris: Some(MorrisSettings {
            trajectories: if q { 6 } else { 20 },
            levels: 4,
            seed: 1,
        }),
        ..StudySettings::default()
    };
    let r = roadsim::sensitivity::vehicle::vehicle_study(
        vehicle,
        &params,
        "seat",
        &excitation,
        &settings,
        &NoProgress,
    )?;
    let intro = "Sensitivity of the identified model's comfort index J = a_w (Wk) at the seat, \
         driven by the rig run's spindle motion (a rig test). Elasticities come from the \
         model's forward sensitivities and are checked against central differences (both \
         columns).";
    study_output(
        &r,
        "Sensitivity of ride comfort to the identified parameters",
        intro,
        "sensitivity",
        settings.morris.map_or(0, |m| m.trajectories),
    )
}

/// The demo section of a sensitivity study: the parameter table, a caption that starts
/// with `intro`, the study figures as `<prefix>_<figure>.svg` and the report as
/// `<prefix>.json`.
fn study_output(
    r: &roadsim::sensitivity::study::StudyReport,
    title: &str,
    intro: &str,
    prefix: &str,
    morris_trajectories: usize,
) -> roadsim::Result<StepOutput> {
    let mut rows = vec![vec![
        "parameter".to_string(),
        "identified value".into(),
        "elasticity (%/%)".into(),
        "elasticity, central differences".into(),
        "acceptable range (a_w ≤ limit)".into(),
        "swept range".into(),
        "Sobol S1 [95 %]".into(),
        "Sobol ST [95 %]".into(),
    ]];
    for p in &r.parameters {
        let sob = r.sobol.iter().find(|s| s.name == p.name);
        rows.push(vec![
            p.name.clone(),
            num(p.nominal),
            format!("{:+.4}", p.elasticity),
            format!("{:+.4}", p.elasticity_fd),
            interval(p.acceptable),
            interval(Some(p.range)),
            sob.map_or_else(
                || "—".into(),
                |s| format!("{:.3} [{:.3}, {:.3}]", s.s1, s.s1_ci95[0], s.s1_ci95[1]),
            ),
            sob.map_or_else(
                || "—".into(),
                |s| format!("{:.3} [{:.3}, {:.3}]", s.st, s.st_ci95[0], s.st_ci95[1]),
            ),
        ]);
    }
    let top_e = r
        .parameters
        .iter()
        .max_by(|a, b| a.elasticity.abs().total_cmp(&b.elasticity.abs()));
    let top_s = r.sobol.iter().max_by(|a, b| a.st.total_cmp(&b.st));
    let restricted: Vec<String> = r
        .parameters
        .iter()
        .filter(|p| p.acceptable != Some(p.range))
        .map(|p| format!("{} {}", p.name, interval(p.acceptable)))
        .collect();
    let global = if r.sobol.is_empty() {
        String::new()
    } else {
        format!(
            " Global: Sobol indices from N = {} Saltelli samples (Jansen / Saltelli-2010 \
             estimators, bootstrap 95 % intervals), largest total index {}; Morris screening \
             with {} trajectories.",
            r.sobol_samples,
            top_s.map_or_else(
                || "—".into(),
                |s| format!("{} (ST = {:.3}, S1 = {:.3})", s.name, s.st, s.s1)
            ),
            morris_trajectories,
        )
    };
    let caption = format!(
        "{intro} Nominal J = {} m/s² (\"{}\"); comfort limit for the acceptable ranges {} \
         m/s² (upper boundary of that ISO 2631-1 comfort class). The acceptable range of each \
         parameter (others at their identified values) is located to 0.1 % by bisection; \
         parameters restricted inside their swept range: {}. Largest elasticity: {}.{global} \
         {} model runs in all.",
        num(r.nominal),
        r.comfort,
        num(r.limit),
        if restricted.is_empty() {
            "none".to_string()
        } else {
            restricted.join("; ")
        },
        top_e.map_or_else(
            || "—".into(),
            |p| format!("{} ({:+.3})", p.name, p.elasticity)
        ),
        r.evaluations,
    );
    let mut section = Section::new(title, caption).with_table(rows);
    let mut figures = Vec::new();
    for (name, svg) in report::sensitivity::study_figures(r)? {
        let file = format!("{prefix}_{name}");
        let what = match name.as_str() {
            "tornado.svg" => top_e.map_or_else(String::new, |p| {
                format!(
                    "Tornado of the local elasticities (∂J/∂p)(p/J), largest on top: {} \
                     changes a_w by {:+.2} % per 1 % change.",
                    p.name, p.elasticity
                )
            }),
            "sweeps.svg" => format!(
                "One-at-a-time sweeps of a_w over each parameter's range, the limit {} m/s² \
                 as a horizontal line, the acceptable range shaded, the identified value \
                 marked.",
                num(r.limit)
            ),
            "sobol.svg" => format!(
                "First-order (S1) and total (ST) Sobol indices with 95 % bootstrap intervals \
                 (N = {}): the share of a_w's variance over the parameter box due to each \
                 parameter alone (S1) and with its interactions (ST).",
                r.sobol_samples
            ),
            _ => "Morris screening: mean absolute elementary effect μ* against its spread σ; \
                  parameters far right matter, high σ flags non-linearity or interaction."
                .to_string(),
        };
        section = section.with_figure_caption(file.clone(), what);
        figures.push((file, svg));
    }
    let mut files = OutputSet::new();
    files.add_json(format!("{prefix}.json"), r)?;
    Ok(StepOutput {
        figures,
        files,
        section,
    })
}

/// Step "road-test sensitivity": the parameters a rig test cannot see — tire stiffness and
/// unsprung mass — with the springs, on the terrain path: every evaluation drives the
/// identified model over the Belgian block again
/// (`roadsim::sensitivity::vehicle::terrain_study`).
fn road_test_sensitivity(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::sensitivity::morris::MorrisSettings;
    use roadsim::sensitivity::study::StudySettings;
    use roadsim::sensitivity::NoProgress;
    use roadsim::vehicle::terrain::TerrainSettings;
    use roadsim::vehicle::VehicleError;
    let vehicle = &ctx.fit()?.outcome.fitted;
    let params = super::sensitivity::resolve_params(
        vehicle,
        Some("corner.*.tire_stiffness,corner.*.unsprung_mass,corner.*.spring"),
        "--params",
        &[],
    )?;
    let profile = belgian_block(ctx)?;
    let rate = STUDY_RATE;
    let traverse = TerrainSettings::new(TERRAIN_SPEED, rate).map_err(VehicleError::from)?;
    let morris = MorrisSettings {
        trajectories: if ctx.quick { 4 } else { 12 },
        levels: 4,
        seed: 1,
    };
    let settings = StudySettings {
        sweep_points: if ctx.quick { 5 } else { 11 },
        sobol: None,
        morris: Some(morris),
        ..StudySettings::default()
    };
    let r = roadsim::sensitivity::vehicle::terrain_study(
        vehicle,
        &params,
        "seat",
        &profile,
        &traverse,
        &settings,
        None,
        &NoProgress,
    )?;
    let intro = format!(
        "A road test of the identified model: a_w (Wk) at the seat with the vehicle driven at \
         {TERRAIN_SPEED} m/s over the Belgian block (fixtures/{PROFILE}, {rate} Hz) through \
         its tires and unsprung masses, the traverse run again for every parameter vector. \
         Tire stiffness and unsprung mass change the spindle motion, so they matter here, \
         where a rig test (the previous section) cannot see them. Elasticities are central \
         differences of the whole chain at relative step {}, checked at half of it: the tires \
         leave the ground on this course, the fixed-step traverse makes J rough at the {} \
         level (Moré–Wild estimate at the nominal point), and the step is sized to balance \
         that noise against the differences' truncation error.",
        num(r.gradient_step.unwrap_or(f64::NAN)),
        num(r.index_noise.unwrap_or(f64::NAN)),
    );
    study_output(
        &r,
        "Road-test sensitivity: tires, unsprung masses and springs",
        &intro,
        "road_sensitivity",
        morris.trajectories,
    )
}

/// The parameter table of a design (identified, optimum, change, bounds) and the active
/// constraints as `name = value`.
fn design_table(
    res: &roadsim::sensitivity::design::DesignResult,
) -> (Vec<Vec<String>>, Vec<String>) {
    let mut rows = vec![vec![
        "parameter".to_string(),
        "identified".into(),
        "optimum".into(),
        "change (%)".into(),
        "bounds".into(),
        "at a bound".into(),
    ]];
    for p in &res.parameters {
        rows.push(vec![
            p.name.clone(),
            num(p.initial),
            num(p.value),
            format!("{:+.1}", 100.0 * (p.value / p.initial - 1.0)),
            interval(Some(p.bounds)),
            if p.at_bound { "yes" } else { "no" }.into(),
        ]);
    }
    let active = res
        .constraints
        .iter()
        .filter(|c| c.active)
        .map(|c| {
            if c.name.starts_with("tire_load") {
                format!("{} = {}", c.name, num(c.value))
            } else {
                format!("{} = {} mm", c.name, num(1e3 * c.value))
            }
        })
        .collect();
    (rows, active)
}

/// The parameters both design steps optimise: every spring and damper rate.
fn design_params(
    vehicle: &roadsim::vehicle::Vehicle,
) -> roadsim::Result<Vec<roadsim::vehicle::params::ParamId>> {
    super::sensitivity::resolve_params(
        vehicle,
        Some("corner.*.spring,corner.*.damper"),
        "--params",
        &[],
    )
}

/// Step "design on the terrain path": the same springs and dampers optimised over the
/// Belgian block, where the tires are in the model, so road holding is constrained too
/// (`roadsim::sensitivity::vehicle::design_study` with `DesignSource::Terrain`).
fn terrain_design(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::sensitivity::design::{DesignLimits, SqpSettings, StartSettings, TravelMeasure};
    use roadsim::sensitivity::vehicle::DesignSource;
    use roadsim::sensitivity::NoProgress;
    use roadsim::vehicle::terrain::TerrainSettings;
    use roadsim::vehicle::VehicleError;
    let vehicle = &ctx.fit()?.outcome.fitted;
    let params = design_params(vehicle)?;
    let profile = belgian_block(ctx)?;
    let rate = STUDY_RATE;
    let traverse = TerrainSettings::new(TERRAIN_SPEED, rate).map_err(VehicleError::from)?;
    let limits = DesignLimits {
        travel: f64::NAN,
        measure: TravelMeasure::Peak,
        tire_load_fraction: TERRAIN_TIRE_LOAD,
    };
    let settings = SqpSettings {
        max_iterations: if ctx.quick { 4 } else { 40 },
        ..SqpSettings::default()
    };
    let d = roadsim::sensitivity::vehicle::design_study(
        vehicle,
        &params,
        "seat",
        DesignSource::Terrain {
            profile: &profile,
            settings: &traverse,
        },
        &limits,
        0,
        &settings,
        &StartSettings::default(),
        &NoProgress,
    )?;
    let res = &d.result;
    let (rows, active) = design_table(res);
    let caption = format!(
        "The same {} springs and dampers optimised on the terrain path: the identified model \
         with its tires driven at {TERRAIN_SPEED} m/s over the Belgian block \
         (fixtures/{PROFILE}, {rate} Hz), a_w at the seat minimised subject to peak \
         suspension deflection ≤ {} mm (the identified design's travel there) and road \
         holding: r.m.s. dynamic tire load ≤ {} of the static load at every corner. (The \
         course is so rough that the tires leave the ground part of the time — see the \
         terrain section; with the usual limit of 0.3 the optimiser finds no feasible design \
         (`roadsim optimize --tire-load-fraction 0.3` reports \"infeasible\"), so the demo \
         uses {}.) a_w {} → {} m/s² \
         ({:+.1} %), status {} after {} iterations ({} traverses; \"noise_limited\": \
         feasible, and first-order optimal down to the noise floor of the terrain model, \
         whose results move in steps of about 2e-5 relative as a parameter changes because \
         the fixed-step integration crosses each touchdown's damping-force jump); active \
         constraints: {}. \
         optimized_vehicle_terrain.toml holds the optimum.",
        res.parameters.len(),
        num(1e3 * d.travel_limit),
        num(TERRAIN_TIRE_LOAD),
        num(TERRAIN_TIRE_LOAD),
        num(res.index_initial),
        num(res.index),
        100.0 * (res.index / res.index_initial - 1.0),
        label(&res.status),
        res.iterations,
        res.evaluations,
        if active.is_empty() {
            "none".to_string()
        } else {
            active.join(", ")
        },
    );
    let mut files = OutputSet::new();
    files.add_json("optimize_terrain.json", &d)?;
    files.add_text(
        "optimized_vehicle_terrain.toml",
        d.optimized_vehicle.clone(),
    );
    Ok(StepOutput {
        figures: Vec::new(),
        files,
        section: Section::new("Design on the terrain path, with road holding", caption)
            .with_table(rows),
    })
}

/// Step "design": the comfort-optimal springs and dampers of the identified model under the
/// working-space constraint, and the comfort–travel Pareto front
/// (`roadsim::sensitivity::vehicle::design_study`, rig mode on the rig run's spindle motion).
fn comfort_design(ctx: &Context) -> roadsim::Result<StepOutput> {
    use roadsim::sensitivity::design::{DesignLimits, SqpSettings, StartSettings, TravelMeasure};
    use roadsim::sensitivity::vehicle::DesignSource;
    use roadsim::sensitivity::NoProgress;
    let vehicle = &ctx.fit()?.outcome.fitted;
    let params = design_params(vehicle)?;
    let excitation = super::sensitivity::read_excitation(&ctx.fixtures.join(RIG_RUN), vehicle)?;
    let limits = DesignLimits {
        travel: f64::NAN,
        measure: TravelMeasure::Peak,
        tire_load_fraction: 0.3,
    };
    let settings = SqpSettings {
        max_iterations: if ctx.quick { 15 } else { 40 },
        ..SqpSettings::default()
    };
    let pareto_points = if ctx.quick { 3 } else { 6 };
    let d = roadsim::sensitivity::vehicle::design_study(
        vehicle,
        &params,
        "seat",
        DesignSource::Rig(&excitation),
        &limits,
        pareto_points,
        &settings,
        &StartSettings::default(),
        &NoProgress,
    )?;
    let res = &d.result;
    let (rows, active) = design_table(res);
    let front: Vec<String> = d
        .pareto
        .iter()
        .map(|p| {
            format!(
                "{} mm → {} m/s² ({})",
                num(1e3 * p.travel_limit),
                num(p.index),
                label(&p.status)
            )
        })
        .collect();
    let caption = format!(
        "Comfort-optimal design: the {} spring and damper rates of the identified model chosen \
         within their bounds to minimise a_w (Wk) at the seat on the rig run's spindle motion, \
         subject to suspension working space — peak deflection at every corner ≤ {} mm, the \
         identified design's own travel — by SQP steps solved with clarabel. a_w {} → {} m/s² \
         ({:+.1} %), status {} after {} iterations ({} model runs; statuses as the solver \
         reports them — \"converged\": constraints within 1e-6 of their limits and the KKT \
         residual under 1e-6; \"infeasible\" marks a best compromise that exceeds a limit \
         by more than that feasibility tolerance); active constraints: {}. \
         Road holding (r.m.s. dynamic tire load) needs the tires and is constrained only on \
         the terrain path (`roadsim optimize --profile …`); rig mode has the spindles bolted \
         to the actuators. Pareto front (travel limit → optimal a_w, status): {}. \
         optimized_vehicle.toml holds the optimum.",
        res.parameters.len(),
        num(1e3 * d.travel_limit),
        num(res.index_initial),
        num(res.index),
        100.0 * (res.index / res.index_initial - 1.0),
        label(&res.status),
        res.iterations,
        res.evaluations,
        if active.is_empty() {
            "none".to_string()
        } else {
            active.join(", ")
        },
        if front.is_empty() {
            "not computed".to_string()
        } else {
            front.join("; ")
        },
    );
    let mut section = Section::new("Comfort-optimal suspension design", caption).with_table(rows);
    let mut figures = Vec::new();
    if !d.pareto.is_empty() {
        figures.push((
            "design_pareto.svg".to_string(),
            report::sensitivity::pareto_svg(&d.pareto, "peak")?,
        ));
        section = section.with_figure_caption(
            "design_pareto.svg",
            format!(
                "The comfort–travel trade-off: the optimal a_w for each peak-travel limit from \
                 60 % to 140 % of the identified design's {} mm — more working space buys \
                 comfort.",
                num(1e3 * d.nominal_travel)
            ),
        );
    }
    let mut files = OutputSet::new();
    files.add_json("optimize.json", &d)?;
    files.add_text("optimized_vehicle.toml", d.optimized_vehicle.clone());
    Ok(StepOutput {
        figures,
        files,
        section,
    })
}
