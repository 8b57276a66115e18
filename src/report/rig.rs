//! Reports of the terrain path and the road-simulator rig, and the two studies `roadsim demo`
//! (and the `terrain` / `rig` commands) call: each returns its data and its SVG documents.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{chart_svg, panels_svg, Chart, ReportError, Scale, Series, Style};
use crate::rig::iteration::{iterate, DriveIteration, IterationRecord, IterationSettings};
use crate::rig::{ActuatorParams, LimitHit, RigPlant};
use crate::vehicle::file::VehicleFile;
use crate::vehicle::terrain::{Profile, SpindleRecord, TerrainModel, TerrainSettings, Track};

/// Largest number of points drawn per series (longer records are decimated for drawing).
const MAX_POINTS: usize = 4000;

fn decimate(x: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let stride = x.len().div_ceil(MAX_POINTS).max(1);
    (
        x.iter().step_by(stride).copied().collect(),
        y.iter().step_by(stride).copied().collect(),
    )
}

fn line(label: &str, x: &[f64], y: &[f64]) -> Series {
    let (x, y) = decimate(x, y);
    Series::line(label, &x, &y)
}

/// The terrain-path figure: the profile of both tracks, the spindle signals and lift-off.
pub fn terrain_svg(profile: &Profile, record: &SpindleRecord) -> Result<String, ReportError> {
    let mut prof = Chart::new("Terrain profile", "distance x (m)", "elevation (m)");
    prof.series
        .push(line("left track", profile.x(), profile.z(Track::Left)));
    prof.series
        .push(line("right track", profile.x(), profile.z(Track::Right)).with_style(Style::Dashed));
    let mut spindle = Chart::new(
        "Spindle displacement (rig control signal)",
        "time (s)",
        "u (m)",
    );
    let mut lift = Chart::new(
        "Tire lift-off (corner index + 0.8 while off the ground)",
        "time (s)",
        "corner",
    );
    for (i, name) in record.names.iter().enumerate() {
        spindle
            .series
            .push(line(&format!("u_{name}"), &record.t, &record.u[i]));
        let y: Vec<f64> = record.lift[i].iter().map(|l| i as f64 + 0.8 * l).collect();
        lift.series
            .push(line(&format!("lift_{name}"), &record.t, &y));
    }
    panels_svg(&[prof, spindle, lift], 900, 300)
}

/// The terrain-to-spindle study: the traverse and its figure.
#[derive(Debug, Clone)]
pub struct TerrainStudy {
    /// The spindle signals and what produced them.
    pub record: SpindleRecord,
    /// The figure (profile, spindle signals, lift-off).
    pub svg: String,
    /// The fastest mode (`corner <name>'s wheel hop`, `the body's bounce`, …) and |λ h| for
    /// it at the traverse's step: at the static equilibrium
    /// ([`TerrainModel::step_resolution`]) or, when progressive springs stiffen it further,
    /// along the traverse
    /// ([`crate::vehicle::terrain::SpindleRecord::peak_wheel_hop`]).
    pub step_resolution: (String, f64),
}

/// Runs the terrain path of `vehicle` over `profile` and draws it.
pub fn terrain_study(
    vehicle: &VehicleFile,
    profile: &Profile,
    settings: &TerrainSettings,
) -> crate::Result<TerrainStudy> {
    let model = TerrainModel::new(vehicle).map_err(crate::vehicle::VehicleError::from)?;
    let record = model
        .traverse(profile, settings)
        .map_err(crate::vehicle::VehicleError::from)?;
    let svg = terrain_svg(profile, &record)?;
    // The equilibrium's fastest mode, or a faster wheel hop the progressive springs met on
    // the way.
    let (mode, product) = model.step_resolution(settings);
    let peak = record.peak_wheel_hop;
    let step_resolution = if peak.product > product {
        (
            crate::vehicle::terrain::wheel_hop_name(&record.names[peak.corner]),
            peak.product,
        )
    } else {
        (mode, product)
    };
    Ok(TerrainStudy {
        record,
        svg,
        step_resolution,
    })
}

/// Convergence of drive iteration: r.m.s. error and worst-corner correlation per iteration.
pub fn convergence_svg(history: &[IterationRecord], tolerance: f64) -> Result<String, ReportError> {
    let it: Vec<f64> = (0..history.len()).map(|i| i as f64).collect();
    let err: Vec<f64> = history.iter().map(|r| r.rms_error).collect();
    let cor: Vec<f64> = history.iter().map(|r| r.correlation).collect();
    let mut a = Chart::new(
        "Drive iteration: r.m.s. error ||achieved - target|| / ||target||",
        "iteration",
        "relative r.m.s. error",
    )
    .scales(Scale::Linear, Scale::Log)
    .with(Series::line("rms error", &it, &err));
    a.series
        .push(Series::line("", &it, &err).with_style(Style::Points));
    a.hlines.push((tolerance, format!("tolerance {tolerance}")));
    let mut b = Chart::new(
        "Field-vs-laboratory spindle acceleration correlation (worst corner)",
        "iteration",
        "correlation",
    )
    .with(Series::line("correlation", &it, &cor));
    b.series
        .push(Series::line("", &it, &cor).with_style(Style::Points));
    b.hlines.push((0.99, "0.99".into()));
    panels_svg(&[a, b], 900, 320)
}

/// Target against achieved spindle acceleration, one panel per corner, over a window of at
/// most 4 s in the middle of the record.
pub fn target_vs_achieved_svg(
    t: &[f64],
    names: &[String],
    target: &[Vec<f64>],
    achieved: &[Vec<f64>],
) -> Result<String, ReportError> {
    let len = t.len();
    let dt = if len > 1 { t[1] - t[0] } else { 1.0 };
    let win = ((4.0 / dt) as usize).min(len);
    let start = (len - win) / 2;
    let r = start..start + win;
    let charts: Vec<Chart> = names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            Chart::new(
                format!("Spindle acceleration a_{n}: field target vs laboratory"),
                "time (s)",
                "acceleration (m/s²)",
            )
            .with(line("target", &t[r.clone()], &target[i][r.clone()]))
            .with(
                line("achieved", &t[r.clone()], &achieved[i][r.clone()]).with_style(Style::Dashed),
            )
        })
        .collect();
    panels_svg(&charts, 900, 260)
}

/// One iteration in `rig.json`.
#[derive(Debug, Clone, Serialize)]
pub struct IterationSummary {
    /// ‖achieved − target‖/‖target‖ over all corners.
    pub rms_error: f64,
    /// Worst-corner correlation coefficient.
    pub correlation: f64,
    /// Correlation per corner.
    pub corner_correlation: BTreeMap<String, f64>,
    /// Relative r.m.s. error per corner (the tolerance applies to each).
    pub corner_rms_error: BTreeMap<String, f64>,
}

/// The content of `rig.json` (`CONTRACT.md`, `roadsim rig`) plus diagnostics.
#[derive(Debug, Clone, Serialize)]
pub struct RigSummary {
    /// True when every corner's error reached the tolerance with the actuators inside their
    /// limits.
    pub converged: bool,
    /// `converged`, `max_iterations`, `stalled` or `limits_exceeded`.
    pub status: crate::rig::IterationStatus,
    /// One entry per played drive (the initial drive first).
    pub iterations: Vec<IterationSummary>,
    /// Worst-corner correlation of the returned drive.
    pub correlation: f64,
    /// Relative r.m.s. error of the returned drive.
    pub rms_error: f64,
    /// The largest relative r.m.s. error of any corner for the returned drive (what the
    /// tolerance applies to), and that corner.
    pub worst_corner_error: f64,
    /// The corner with that error.
    pub worst_corner: String,
    /// Index of the returned (best) drive in `iterations`.
    pub best_iteration: usize,
    /// Actuator limits exceeded by the returned drive.
    pub limits_hit: Vec<LimitHit>,
    /// The tolerance used.
    pub tolerance: f64,
    /// Closed-loop actuator bandwidth with the lightest corner's unsprung mass, Hz.
    pub actuator_bandwidth_hz: f64,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// The correction band of the iteration, Hz.
    pub band_hz: (f64, f64),
    /// Fraction of the (original) target's energy inside the correction band: the part a
    /// rig controlled in that band can reproduce; the squared error stays roughly above
    /// `1 − target_band_energy` unless the target is band-limited first.
    pub target_band_energy: f64,
    /// The relative r.m.s. error of a response that reproduces exactly the band-limited
    /// target, `‖target − band-limited‖ / ‖target‖` (0 for a band-limited target): about the
    /// best a rig controlled in the band can do — the drive may follow part of the tapered
    /// edges and end a little below it. It is below `√(1 − target_band_energy)`.
    pub band_error_floor: f64,
    /// True when the target was band-limited to the correction band before iterating (the
    /// error and correlation are then against the band-limited target).
    pub target_band_limited: bool,
    /// Length of the drive's fades at the start and end, s.
    pub fade_s: f64,
    /// Fraction of the returned drive's squared error (all corners) that lies inside those
    /// fades, where the drive is tapered to start and end at rest.
    pub fade_error_share: f64,
}

/// The rig drive-iteration study: data, `rig.json` summary and figures.
#[derive(Debug, Clone)]
pub struct RigStudy {
    /// Corner names.
    pub names: Vec<String>,
    /// Time, s.
    pub t: Vec<f64>,
    /// Target spindle acceleration per corner, m/s².
    pub target: Vec<Vec<f64>>,
    /// The iteration's outcome (best drive and its response).
    pub result: DriveIteration,
    /// What `rig.json` holds.
    pub summary: RigSummary,
    /// Convergence figure.
    pub convergence_svg: String,
    /// Target vs achieved figure.
    pub target_svg: String,
}

impl RigStudy {
    /// The columns of `drive.csv`: `t`, `d_<corner>`.
    pub fn drive_columns(&self) -> Vec<(String, &[f64])> {
        let mut c: Vec<(String, &[f64])> = vec![("t".into(), &self.t)];
        for (n, d) in self.names.iter().zip(&self.result.drive) {
            c.push((format!("d_{n}"), d));
        }
        c
    }

    /// The columns of `response.csv`: `t`, `a_<corner>`, `u_<corner>` (spindle displacement)
    /// and the body channels of `CONTRACT.md` §2.
    pub fn response_columns(&self) -> Vec<(String, &[f64])> {
        let r = &self.result.response;
        let mut c: Vec<(String, &[f64])> = vec![("t".into(), &self.t)];
        for (n, a) in self.names.iter().zip(&r.acceleration) {
            c.push((format!("a_{n}"), a));
        }
        for (n, u) in self.names.iter().zip(&r.displacement) {
            c.push((format!("u_{n}"), u));
        }
        for (n, v) in &r.body {
            c.push((n.clone(), v));
        }
        c
    }
}

/// The share of `Σ (target − achieved)²` over all corners that falls in the first and last
/// `fade` samples (0 for no error).
fn fade_error_share(target: &[Vec<f64>], achieved: &[Vec<f64>], fade: usize) -> f64 {
    let (mut inside, mut total) = (0.0, 0.0);
    for (t, a) in target.iter().zip(achieved) {
        let len = t.len();
        for (k, (x, y)) in t.iter().zip(a).enumerate() {
            let e = (x - y) * (x - y);
            total += e;
            if k < fade || k + fade >= len {
                inside += e;
            }
        }
    }
    if total > 0.0 {
        inside / total
    } else {
        0.0
    }
}

/// Runs drive iteration for `vehicle` on the simulated rig towards `target` (per corner in
/// vehicle order, m/s², sampled at `rate` Hz) and draws the figures.
pub fn rig_study(
    vehicle: &VehicleFile,
    rate: f64,
    target: Vec<Vec<f64>>,
    actuator: &ActuatorParams,
    settings: &IterationSettings,
) -> crate::Result<RigStudy> {
    rig_study_with(vehicle, rate, target, actuator, settings, false)
}

/// [`rig_study`], optionally band-limiting the target to the correction band first
/// (`band_limit_target`), as rig operators filter field recordings to the rig's control
/// band before iterating.
pub fn rig_study_with(
    vehicle: &VehicleFile,
    rate: f64,
    target: Vec<Vec<f64>>,
    actuator: &ActuatorParams,
    settings: &IterationSettings,
    band_limit_target: bool,
) -> crate::Result<RigStudy> {
    settings.validate_at(rate)?;
    let band = settings.band_at(rate);
    let limited: Vec<Vec<f64>> = target
        .iter()
        .map(|a| crate::rig::target::band_limit(a, rate, band))
        .collect();
    let target_band_energy = crate::rig::target::energy_fraction(&limited, &target);
    let band_error_floor = if band_limit_target {
        0.0
    } else {
        let outside: Vec<Vec<f64>> = target
            .iter()
            .zip(&limited)
            .map(|(a, l)| a.iter().zip(l).map(|(x, y)| x - y).collect())
            .collect();
        crate::rig::target::energy_fraction(&outside, &target).sqrt()
    };
    let target = if band_limit_target { limited } else { target };
    let plant = RigPlant::new(vehicle, actuator, rate)?;
    let result = iterate(&plant, &target, settings)?;
    let names = plant.names().to_vec();
    let len = target.first().map_or(0, Vec::len);
    let t: Vec<f64> = (0..len).map(|k| k as f64 / rate).collect();
    let last = &result.history[result.best];
    let summary = RigSummary {
        converged: result.status == crate::rig::IterationStatus::Converged,
        status: result.status,
        iterations: result
            .history
            .iter()
            .map(|h| IterationSummary {
                rms_error: h.rms_error,
                correlation: h.correlation,
                corner_correlation: names
                    .iter()
                    .cloned()
                    .zip(h.corner_correlation.iter().copied())
                    .collect(),
                corner_rms_error: names
                    .iter()
                    .cloned()
                    .zip(h.corner_rms_error.iter().copied())
                    .collect(),
            })
            .collect(),
        correlation: last.correlation,
        rms_error: last.rms_error,
        worst_corner_error: last.worst().1,
        worst_corner: names.get(last.worst().0).cloned().unwrap_or_default(),
        best_iteration: result.best,
        limits_hit: result.response.limits.clone(),
        tolerance: settings.tolerance,
        actuator_bandwidth_hz: actuator.bandwidth_hz(
            vehicle
                .corners
                .iter()
                .map(|c| c.unsprung_mass.unwrap_or(0.0))
                .fold(f64::INFINITY, f64::min),
        ),
        rate_hz: rate,
        band_hz: band,
        target_band_energy,
        band_error_floor,
        target_band_limited: band_limit_target,
        fade_s: settings.fade_s,
        fade_error_share: fade_error_share(
            &target,
            &result.response.acceleration,
            settings.fade_samples(rate, len)?,
        ),
    };
    let convergence_svg = convergence_svg(&result.history, settings.tolerance)?;
    let target_svg = target_vs_achieved_svg(&t, &names, &target, &result.response.acceleration)?;
    Ok(RigStudy {
        names,
        t,
        target,
        result,
        summary,
        convergence_svg,
        target_svg,
    })
}

/// A single chart of one record (used by callers that want a quick look at a signal).
pub fn signal_svg(title: &str, t: &[f64], y: &[f64], unit: &str) -> Result<String, ReportError> {
    chart_svg(
        &Chart::new(title, "time (s)", unit).with(line(title, t, y)),
        900,
        300,
    )
}
