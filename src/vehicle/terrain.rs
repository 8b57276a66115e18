//! The terrain path (the paper's technique 3, Figures 6 and 7): a surveyed terrain profile,
//! traversed at constant speed, drives the full vehicle model — the rigid sprung body (bounce,
//! pitch, roll about the CG) on one unsprung mass per corner, each on a point-follower tire
//! that can lift off ([`super::tire::Tire`]) — and the model's spindle displacements are the
//! road simulator's position control signals.
//!
//! # Profile and time base
//!
//! A [`Profile`] holds `x` (m, strictly increasing, any spacing) and the left and right track
//! elevations (m). Between survey points each track is interpolated by the monotone
//! piecewise-cubic Hermite interpolant of Fritsch and Carlson (PCHIP, identical to SciPy's
//! `PchipInterpolator`): C¹, exact at the survey points, and free of overshoot at the steps of
//! block-paved courses. Before the first and after the last survey point the elevation is held.
//! Each track is referenced to its first elevation, so the vehicle starts at rest in static
//! equilibrium on level ground (a constant cross slope is not a ride input).
//!
//! At speed `v` the front axle (the corners of largest `x`) is at distance `s = x₀ + v t`
//! along the profile, and a corner a distance `L = x_front − x_corner` behind it meets the
//! profile delayed by `L / v`: `s = x₀ + v t − L`. Corners with `y > 0` run on the left track,
//! the others on the right. Samples are taken at `t_k = k / rate` until the last axle has left
//! the profile (or for a given duration).
//!
//! # Terrain velocity
//!
//! The point follower needs the terrain velocity ẏ(t) (the paper: "the digitized terrain
//! profile is digitally differentiated"). It is the analytic derivative of the interpolant,
//! `ẏ = v dz/dx`, evaluated wherever the integrator needs it — continuous (PCHIP is C¹), exact
//! for the interpolant, and free of the lag and noise amplification of a finite difference.
//!
//! # Equations of motion (deviations from static equilibrium)
//!
//! With the body point above corner i at `z_i = bounce − X_i pitch + Y_i roll`
//! (`X_i = x_i − cg_x`, `Y_i = y_i − cg_y`), the suspension deflection
//! `δ_i = z_u,i − z_i` (compression positive) and its force
//! `F_i = k δ + k₃ δ³ + k_bs max(0, δ − clearance) + c(δ̇) δ̇` (c = `damper` in bump,
//! `damper_rebound` in rebound), and the tire contact force `T_i` of [`super::tire::Tire`]:
//!
//! ```text
//! m  b̈ = Σ F_i         I_yy θ̈ = −Σ X_i F_i         I_xx φ̈ = Σ Y_i F_i
//! m_u,i z̈_u,i = T_i − T_i,static − F_i
//! ```
//!
//! (gravity and the static preloads balance at equilibrium; the static tire load is the
//! corner's share of the sprung weight from the CG position,
//! [`super::tire::static_ground_loads`], plus the unsprung weight; a wheel that the elastic
//! solution would make pull hangs at rest, with zero tire load and `lift_i = 1` until the
//! road reaches it). The spindle displacement `u_i = z_u,i` is the rig's control signal;
//! `lift_i = 1` while the tire deflection `δ₀ + y − z_u` is not positive.
//!
//! # Integration and accuracy
//!
//! Classical fixed-step Runge–Kutta (RK4) with `ceil(1 / (rate · max_step))` sub-steps per
//! output sample (default `max_step` = 0.25 ms, i.e. 4 sub-steps at 1 kHz). The fastest
//! M151 mode (wheel hop, about 10 Hz, damping rate 50 s⁻¹) has |λ h| ≈ 0.02, so the RK4
//! truncation error is far below the signal; lift-off and landing are kinks in the force
//! law where RK4 drops locally to first order in the kink's step. Against SciPy `solve_ivp`
//! (DOP853, rtol 1e-10) on a bump large enough to throw the wheel, the spindle signals agree
//! to better than 1e-4 relative r.m.s. at 1 kHz (test `terrain_matches_scipy_reference`).
//! The time loop allocates nothing (work vectors and outputs are sized before it).

use thiserror::Error;

use super::file::VehicleFile;
use super::tire::{static_ground_loads, Tire, GRAVITY};
use crate::io::Table;

/// |λ h| at which classical RK4 loses stability on the negative real axis.
const RK4_LIMIT: f64 = 2.78;

/// The RK4 sub-step (s) of `settings`: the output interval cut into
/// `ceil(1 / (rate · max_step))` equal steps.
fn sub_step(settings: &TerrainSettings) -> f64 {
    let h = 1.0 / settings.rate;
    h / (h / settings.max_step).ceil().max(1.0)
}

/// A step with |λ h| = 2 for a mode of rate `rate` (1/s), s.
fn stable_step(rate: f64) -> f64 {
    2.0 / rate.max(f64::MIN_POSITIVE)
}

/// What to do about the fastest mode `mode` of rate `rate` (1/s) at output rate
/// `out_rate` (Hz): a `--max-step` with |λ h| = 2, unless that step would need more than
/// [`MAX_SUBSTEPS`] steps per sample (then no step the settings accept will do).
fn step_advice(mode: &FastMode, rate: f64, out_rate: f64) -> String {
    let stable = stable_step(rate);
    if 1.0 / (out_rate * stable) > MAX_SUBSTEPS {
        format!(
            "a stable step ({stable:.3e} s) would take more than {MAX_SUBSTEPS:.0} steps per \
             sample at {out_rate} Hz: check {} (units?), or raise the rate",
            mode.values
        )
    } else {
        format!("use a max_step (--max-step) below {stable:.3e} s")
    }
}

/// The fastest mode of the terrain model: a corner's wheel hop or a body mode.
#[derive(Debug, Clone, PartialEq)]
struct FastMode {
    /// What it is, e.g. `corner fl's wheel hop`, `the body's pitch`.
    name: String,
    /// The values that set it, for advice.
    values: String,
}

/// How corner `corner`'s wheel hop is named in errors and in
/// [`TerrainModel::step_resolution`].
pub(crate) fn wheel_hop_name(corner: &str) -> String {
    format!("corner {corner}'s wheel hop")
}

impl FastMode {
    fn wheel_hop(corner: &str) -> Self {
        Self {
            name: wheel_hop_name(corner),
            values: format!("corner {corner}'s unsprung_mass, tire and spring values"),
        }
    }
}

/// Most RK4 sub-steps per output sample ([`TerrainSettings::max_step`]).
const MAX_SUBSTEPS: f64 = 1e4;

/// Errors of the terrain path and road generator (part of the `vehicle` layer).
#[derive(Debug, Error)]
pub enum TerrainError {
    /// A profile that cannot be used; names the source, column and row.
    #[error("{origin}: {msg}")]
    Profile {
        /// The file (or generator) the profile came from.
        origin: String,
        /// What is wrong, naming the column and 1-based data row.
        msg: String,
    },
    /// A vehicle parameter the terrain path cannot use.
    #[error("vehicle parameter {key}: {msg}")]
    Parameter {
        /// The parameter name (`body.mass`, `corner.fl.tire_stiffness`, ...).
        key: String,
        /// What is wrong.
        msg: String,
    },
    /// A static tire load (sprung load plus unsprung weight) that is not positive.
    #[error("corner {corner}: static tire load {load} N {}", static_load_hint(*.load))]
    StaticLoad {
        /// The corner.
        corner: String,
        /// The load, N.
        load: f64,
    },
    /// A bad speed.
    #[error("speed must be positive and finite, got {0} m/s")]
    Speed(f64),
    /// A bad sample rate.
    #[error("rate must be positive and finite, got {0} Hz")]
    Rate(f64),
    /// A bad integration setting.
    #[error("invalid setting {name}: {msg}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// What is wrong.
        msg: String,
    },
    /// The traverse would give more than [`MAX_SAMPLES`] samples.
    #[error("the traverse lasts {duration} s, {samples} samples at the requested rate (at most 20 000 000)")]
    TooLong {
        /// Duration, s.
        duration: f64,
        /// Number of samples.
        samples: f64,
    },
    /// The fixed-step integration blew up (a mode too fast for the step).
    #[error(
        "the traverse diverged at t = {t} s: {mode} (|λ| ≈ {rate:.3e} 1/s) is too fast for \
         the integration step {max_step} s; {advice}"
    )]
    Diverged {
        /// Time of the first non-finite state, s.
        t: f64,
        /// The fastest mode: `corner <name>'s wheel hop` or `the body's bounce` (pitch, roll).
        mode: String,
        /// Its rate estimate, 1/s.
        rate: f64,
        /// The step used, s.
        max_step: f64,
        /// What to change: a `--max-step` with |λ h| = 2, or (when that would take more
        /// than 10⁴ steps per sample) the values or the rate.
        advice: String,
    },
    /// The integration step is beyond RK4's stability limit for the fastest unsprung mode:
    /// the traverse would grow without bound (it wrote 27 m spindle motion before it
    /// overflowed). With progressive tires or springs the mode stiffens with deflection, so
    /// this is also checked along the traverse (`at` the first sample past the limit).
    #[error(
        "the integration step {step:.3e} s (--max-step {max_step} s at the output rate) is \
         beyond the stability limit of {mode} (|λ| ≈ {rate:.3e} 1/s, |λ h| = {product:.2} > \
         2.78{at}); {advice}"
    )]
    Unstable {
        /// The RK4 sub-step the settings give, s.
        step: f64,
        /// The step asked for, s.
        max_step: f64,
        /// The fastest mode: `corner <name>'s wheel hop` or `the body's bounce` (pitch, roll).
        mode: String,
        /// Its rate estimate, 1/s.
        rate: f64,
        /// |λ| times the step.
        product: f64,
        /// Where along the traverse (empty: at the static equilibrium, before it).
        at: String,
        /// What to change: a `--max-step` with |λ h| = 2, or (when that would take more
        /// than 10⁴ steps per sample) the values or the rate.
        advice: String,
    },
    /// The traverse gives too few samples for a time series.
    #[error("the traverse lasts {duration} s, {samples} samples at the requested rate (need at least 16)")]
    TooShort {
        /// Duration, s.
        duration: f64,
        /// Number of samples.
        samples: usize,
    },
}

/// The cause [`TerrainError::StaticLoad`] suggests for a load of `load` N.
fn static_load_hint(load: f64) -> &'static str {
    if load.is_finite() {
        "is not positive (is the CG outside the corners?)"
    } else {
        "is not a number: a tire or spring rate near the end of f64's range overflows the \
         load balance (check the rates and their units)"
    }
}

/// The largest number of output samples of one traverse (memory guard).
pub const MAX_SAMPLES: usize = 20_000_000;

/// Which wheel track of a profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Track {
    /// The left track (corners with y > 0).
    Left,
    /// The right track (corners with y ≤ 0).
    Right,
}

/// A terrain profile: elevations of the left and right tracks over distance.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    x: Vec<f64>,
    z: [Vec<f64>; 2],
    slope: [Vec<f64>; 2],
}

impl Profile {
    /// A profile from distance `x` (m, strictly increasing, at least 2 points) and the
    /// elevations of the left and right tracks (m). `source` names the origin in errors.
    pub fn new(
        source: &str,
        x: Vec<f64>,
        left: Vec<f64>,
        right: Vec<f64>,
    ) -> Result<Self, TerrainError> {
        Self::with_names(source, x, left, right, ["z_left", "z_right"])
    }

    fn with_names(
        source: &str,
        x: Vec<f64>,
        left: Vec<f64>,
        right: Vec<f64>,
        names: [&str; 2],
    ) -> Result<Self, TerrainError> {
        let err = |msg: String| TerrainError::Profile {
            origin: source.to_string(),
            msg,
        };
        if x.len() < 2 {
            return Err(err(format!(
                "a profile needs at least 2 rows, got {}",
                x.len()
            )));
        }
        for (name, col) in [(names[0], &left), (names[1], &right)] {
            if col.len() != x.len() {
                return Err(err(format!(
                    "column {name} has {} rows, x has {}",
                    col.len(),
                    x.len()
                )));
            }
        }
        for (name, col) in [("x", &x), (names[0], &left), (names[1], &right)] {
            if let Some(r) = col.iter().position(|v| !v.is_finite()) {
                return Err(err(format!(
                    "column {name}, row {}: not a finite number",
                    r + 1
                )));
            }
        }
        if let Some(r) = x.windows(2).position(|w| w[1] <= w[0]) {
            return Err(err(format!(
                "column x, row {}: x = {} does not increase (previous row {})",
                r + 2,
                x[r + 1],
                x[r]
            )));
        }
        let slope = [pchip_slopes(&x, &left), pchip_slopes(&x, &right)];
        Ok(Self {
            x,
            z: [left, right],
            slope,
        })
    }

    /// A profile with the same elevation `z` on both tracks.
    pub fn both(source: &str, x: Vec<f64>, z: Vec<f64>) -> Result<Self, TerrainError> {
        Self::with_names(source, x, z.clone(), z, ["z", "z"])
    }

    /// The elevation columns a profile table may hold (read them with
    /// [`crate::io::read_table_with`] so that a typo in one is an error, not a dropped column).
    pub const COLUMNS: &'static [&'static str] = &["z", "z_left", "z_right"];

    /// A profile from a table with `x` and either `z` or both `z_left` and `z_right`
    /// (`CONTRACT.md`, `roadsim terrain`); a table with both forms is an error (one of them
    /// would be ignored).
    pub fn from_table(table: &Table) -> Result<Self, TerrainError> {
        let source = table.path.display().to_string();
        // A missing elevation column names the columns the file has besides (a misspelt
        // `z_lfet` is then visible).
        let other: Vec<&str> = table
            .names
            .iter()
            .chain(&table.ignored)
            .map(String::as_str)
            .filter(|n| *n != "x")
            .collect();
        let others = if other.is_empty() {
            String::new()
        } else {
            format!("; the file's other columns: {}", other.join(", "))
        };
        let err = |msg: String| TerrainError::Profile {
            origin: source.clone(),
            msg: if msg.starts_with("missing") {
                format!("{msg}{others}")
            } else {
                msg
            },
        };
        let x = table
            .column("x")
            .ok_or_else(|| err("missing column x".into()))?
            .to_vec();
        match (
            table.column("z_left"),
            table.column("z_right"),
            table.column("z"),
        ) {
            (l, r, Some(_)) if l.is_some() || r.is_some() => Err(err(format!(
                "columns z and {}: a profile holds either z (both tracks) or z_left and \
                 z_right, not both",
                if l.is_some() { "z_left" } else { "z_right" }
            ))),
            (Some(l), Some(r), _) => Self::new(&source, x, l.to_vec(), r.to_vec()),
            (Some(_), None, None) => Err(err(
                "missing column z_right (a profile needs z, or z_left and z_right)".into(),
            )),
            (None, Some(_), None) => Err(err(
                "missing column z_left (a profile needs z, or z_left and z_right)".into(),
            )),
            (_, _, Some(z)) => Self::both(&source, x, z.to_vec()),
            (None, None, None) => Err(err(
                "missing column z (a profile needs z, or z_left and z_right)".into(),
            )),
        }
    }

    /// Survey distances, m.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Survey elevations of a track, m.
    pub fn z(&self, track: Track) -> &[f64] {
        &self.z[track as usize]
    }

    /// Elevation (m) and slope dz/dx of `track` at distance `s` (m) from the PCHIP
    /// interpolant; held constant (slope 0) outside the survey. `hint` is a segment index
    /// carried between calls (any value is valid; nearby calls are O(1)).
    #[inline]
    pub fn eval(&self, track: Track, s: f64, hint: &mut usize) -> (f64, f64) {
        let x = &self.x;
        let n = x.len();
        let z = &self.z[track as usize];
        if s <= x[0] {
            return (z[0], 0.0);
        }
        if s >= x[n - 1] {
            return (z[n - 1], 0.0);
        }
        let mut i = (*hint).min(n - 2);
        while s < x[i] {
            i -= 1;
        }
        while s > x[i + 1] {
            i += 1;
        }
        *hint = i;
        let d = &self.slope[track as usize];
        let h = x[i + 1] - x[i];
        let t = (s - x[i]) / h;
        let (t2, t3) = (t * t, t * t * t);
        let (z0, z1, d0, d1) = (z[i], z[i + 1], d[i], d[i + 1]);
        // Hermite form with h00 = 1 − h01 folded in: exact on level segments.
        let zv = z0
            + (3.0 * t2 - 2.0 * t3) * (z1 - z0)
            + h * ((t3 - 2.0 * t2 + t) * d0 + (t3 - t2) * d1);
        let dz = (6.0 * t2 - 6.0 * t) * (z0 - z1) / h
            + (3.0 * t2 - 4.0 * t + 1.0) * d0
            + (3.0 * t2 - 2.0 * t) * d1;
        (zv, dz)
    }
}

/// PCHIP node derivatives (Fritsch–Carlson with SciPy's end conditions).
fn pchip_slopes(x: &[f64], z: &[f64]) -> Vec<f64> {
    let n = x.len();
    let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let del: Vec<f64> = (0..n - 1).map(|i| (z[i + 1] - z[i]) / h[i]).collect();
    let mut d = vec![0.0; n];
    if n == 2 {
        d[0] = del[0];
        d[1] = del[0];
        return d;
    }
    for k in 1..n - 1 {
        let (a, b) = (del[k - 1], del[k]);
        if a == 0.0 || b == 0.0 || a.signum() != b.signum() {
            d[k] = 0.0;
        } else {
            let w1 = 2.0 * h[k] + h[k - 1];
            let w2 = h[k] + 2.0 * h[k - 1];
            d[k] = (w1 + w2) / (w1 / a + w2 / b);
        }
    }
    let edge = |h0: f64, h1: f64, m0: f64, m1: f64| -> f64 {
        let d = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1);
        if d.signum() != m0.signum() || m0 == 0.0 {
            0.0
        } else if m0.signum() != m1.signum() && d.abs() > 3.0 * m0.abs() {
            3.0 * m0
        } else {
            d
        }
    };
    d[0] = edge(h[0], h[1], del[0], del[1]);
    d[n - 1] = edge(h[n - 2], h[n - 3], del[n - 2], del[n - 3]);
    d
}

/// Settings of a terrain traverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerrainSettings {
    /// Vehicle speed, m/s (> 0).
    pub speed: f64,
    /// Output sample rate, Hz (> 0).
    pub rate: f64,
    /// Largest integration sub-step, s (default 0.25 ms).
    pub max_step: f64,
    /// Duration, s; `None`: until the last axle has left the profile.
    pub duration: Option<f64>,
}

impl TerrainSettings {
    /// Validated settings with the default sub-step and duration.
    pub fn new(speed: f64, rate: f64) -> Result<Self, TerrainError> {
        let s = Self {
            speed,
            rate,
            max_step: 2.5e-4,
            duration: None,
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), TerrainError> {
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return Err(TerrainError::Speed(self.speed));
        }
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(TerrainError::Rate(self.rate));
        }
        if !(self.max_step.is_finite() && self.max_step > 0.0) {
            return Err(TerrainError::Setting {
                name: "max_step",
                msg: format!("must be positive, got {} s", self.max_step),
            });
        }
        // A bound on the work per sample: 1e-12 s at 500 Hz ran for ever.
        let sub = 1.0 / (self.rate * self.max_step);
        if sub > MAX_SUBSTEPS {
            return Err(TerrainError::Setting {
                name: "max_step",
                msg: format!(
                    "{} s gives {sub:.3e} integration steps per sample at {} Hz, more than \
                     the {MAX_SUBSTEPS:e} supported",
                    self.max_step, self.rate
                ),
            });
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(TerrainError::Setting {
                    name: "duration",
                    msg: format!("must be positive, got {d} s"),
                });
            }
        }
        Ok(())
    }
}

/// One corner of the terrain model (geometry relative to the CG, suspension and tire).
#[derive(Debug, Clone, PartialEq)]
struct CornerModel {
    lx: f64,
    ly: f64,
    behind: f64,
    track: Track,
    k: f64,
    k3: f64,
    bump_clearance: f64,
    bump_rate: f64,
    c_bump: f64,
    c_rebound: f64,
    inv_mu: f64,
    tire: Tire,
}

/// The full vehicle model of the terrain path, built from a vehicle file.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainModel {
    names: Vec<String>,
    inv_mass: f64,
    inv_ixx: f64,
    inv_iyy: f64,
    corners: Vec<CornerModel>,
}

impl TerrainModel {
    /// Builds the model: geometry about the CG, static loads, tire static deflections.
    /// Every corner needs `unsprung_mass`, `tire_stiffness` and `tire_damping` (optional in
    /// the file for rig-only vehicles): an error names the missing key, and
    /// [`super::Vehicle::check_terrain_keys`] makes the same check naming the file.
    pub fn new(vehicle: &VehicleFile) -> Result<Self, TerrainError> {
        let body = &vehicle.body;
        for (key, v) in [
            ("body.mass", body.mass),
            ("body.ixx", body.ixx),
            ("body.iyy", body.iyy),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(TerrainError::Parameter {
                    key: key.into(),
                    msg: format!("must be positive and finite, got {v}"),
                });
            }
        }
        if vehicle.corners.len() < 2 {
            return Err(TerrainError::Parameter {
                key: "corner".into(),
                msg: "a vehicle needs at least 2 corners".into(),
            });
        }
        let positive = |c: &str, key: &str, v: f64, allow_zero: bool| {
            if v.is_finite() && (v > 0.0 || (allow_zero && v == 0.0)) {
                Ok(v)
            } else {
                Err(TerrainError::Parameter {
                    key: format!("corner.{c}.{key}"),
                    msg: format!("must be positive and finite, got {v}"),
                })
            }
        };
        if let Some(key) = vehicle.missing_terrain_key() {
            return Err(TerrainError::Parameter {
                key,
                msg: super::file::TERRAIN_KEYS_NEEDED.into(),
            });
        }
        let loads = static_ground_loads(vehicle)?;
        let x_front = vehicle
            .corners
            .iter()
            .map(|c| c.x)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut corners = Vec::with_capacity(vehicle.corners.len());
        for (c, w) in vehicle.corners.iter().zip(loads) {
            let n = c.name.as_str();
            let mu = positive(n, "unsprung_mass", c.unsprung_mass.unwrap_or(0.0), false)?;
            let k = positive(n, "spring", c.spring, false)?;
            let cb = positive(n, "damper", c.damper, true)?;
            let cr = positive(n, "damper_rebound", c.damper_rebound.unwrap_or(cb), true)?;
            let k3 = positive(n, "spring_cubic", c.spring_cubic.unwrap_or(0.0), true)?;
            let bump_rate = positive(n, "bumpstop_rate", c.bumpstop_rate.unwrap_or(0.0), true)?;
            let bump_clearance = match c.bumpstop_clearance {
                Some(v) => positive(n, "bumpstop_clearance", v, true)?,
                None => f64::INFINITY,
            };
            let tire = Tire::new(
                n,
                c.tire_stiffness.unwrap_or(0.0),
                c.tire_cubic.unwrap_or(0.0),
                c.tire_damping.unwrap_or(0.0),
                w + mu * GRAVITY,
            )?;
            corners.push(CornerModel {
                lx: c.x - body.cg_x,
                ly: c.y - body.cg_y,
                behind: x_front - c.x,
                track: if c.y > 0.0 { Track::Left } else { Track::Right },
                k,
                k3,
                bump_clearance,
                bump_rate,
                c_bump: cb,
                c_rebound: cr,
                inv_mu: 1.0 / mu,
                tire,
            });
        }
        Ok(Self {
            names: vehicle.corners.iter().map(|c| c.name.clone()).collect(),
            inv_mass: 1.0 / body.mass,
            inv_ixx: 1.0 / body.ixx,
            inv_iyy: 1.0 / body.iyy,
            corners,
        })
    }

    /// Corner names, in file order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The tire of each corner (static deflection etc.).
    pub fn tires(&self) -> impl Iterator<Item = &Tire> {
        self.corners.iter().map(|c| &c.tire)
    }

    /// Distance of each corner behind the front axle, m.
    pub fn distances_behind_front(&self) -> Vec<f64> {
        self.corners.iter().map(|c| c.behind).collect()
    }

    /// The fastest mode (`corner <name>'s wheel hop`, or `the body's bounce`, `pitch` or
    /// `roll`) and |λ h| for it at the RK4 sub-step the settings give: above about 1 the step
    /// resolves it coarsely (RK4's phase error grows like (λh)⁴/120 per step), above 2.78
    /// (RK4's stability limit) the traverse is refused.
    pub fn step_resolution(&self, settings: &TerrainSettings) -> (String, f64) {
        let (mode, rate) = self.fastest_mode();
        (mode.name, rate * sub_step(settings))
    }

    /// The fastest mode and its rate (1/s), each mode's rate estimated as `c/m + √(k/m)`:
    /// a wheel hop with the suspension and tire (and bump stop) rates in parallel on the
    /// unsprung mass; a body mode with the suspensions (and bump stops) in parallel, levered
    /// by the corners' positions, on the body's mass or inertia (the tires in series only
    /// slow it). A body far lighter than its wheels (a mass or inertia a thousandth of what
    /// it should be, say) is then named as such, not as a wheel hop.
    fn fastest_mode(&self) -> (FastMode, f64) {
        let mut best = (FastMode::wheel_hop(""), 0.0_f64);
        for (c, name) in self.corners.iter().zip(&self.names) {
            let k = c.k + c.bump_rate + c.tire.stiffness;
            let damping = c.c_bump.max(c.c_rebound) + c.tire.damping;
            let r = damping * c.inv_mu + (k * c.inv_mu).sqrt();
            if r > best.1 {
                best = (FastMode::wheel_hop(name), r);
            }
        }
        // Generalised stiffness and damping of each body mode: the corners' rates levered by
        // 1, x² and y² (positions from the CG).
        type Lever = fn(&CornerModel) -> f64;
        let levers: [(&str, &str, f64, Lever); 3] = [
            ("bounce", "body.mass", self.inv_mass, |_| 1.0),
            ("pitch", "body.iyy", self.inv_iyy, |c| c.lx * c.lx),
            ("roll", "body.ixx", self.inv_ixx, |c| c.ly * c.ly),
        ];
        for (mode, key, inv, lever) in levers {
            let (mut k, mut damping) = (0.0, 0.0);
            for c in &self.corners {
                k += (c.k + c.bump_rate) * lever(c);
                damping += c.c_bump.max(c.c_rebound) * lever(c);
            }
            let r = damping * inv + (k * inv).sqrt();
            if r > best.1 {
                best = (
                    FastMode {
                        name: format!("the body's {mode}"),
                        values: format!("{key} and the corners' spring and damper values"),
                    },
                    r,
                );
            }
        }
        best
    }

    /// The error of a traverse that blew up at `t`: names the fastest mode
    /// ([`Self::fastest_mode`]) and a step with |λ h| = 2 for it (RK4's real stability limit
    /// is 2.78; the margin covers the modes' coupling).
    fn diverged(&self, t: f64, settings: &TerrainSettings) -> TerrainError {
        let (mode, rate) = self.fastest_mode();
        TerrainError::Diverged {
            t,
            advice: step_advice(&mode, rate, settings.rate),
            mode: mode.name,
            rate,
            max_step: settings.max_step,
        }
    }

    /// Raises `peak` to the fastest wheel hop at state `y` (time `t`, road elevations in
    /// `ws` from the derivative at `y`; RK4 step `hs`).
    #[inline]
    fn track_peak(&self, y: &[f64], ws: &Scratch, t: f64, hs: f64, peak: &mut PeakWheelHop) {
        for (i, &zr) in ws.road.iter().enumerate() {
            let r = self.wheel_hop_at(i, y, zr);
            if r > peak.rate {
                *peak = PeakWheelHop {
                    corner: i,
                    rate: r,
                    t,
                    product: r * hs,
                };
            }
        }
    }

    /// Refuses a traverse whose wheel hop stiffened past RK4's stability limit.
    fn check_peak(
        &self,
        p: &PeakWheelHop,
        hs: f64,
        settings: &TerrainSettings,
    ) -> Result<(), TerrainError> {
        if p.product <= RK4_LIMIT {
            return Ok(());
        }
        let mode = FastMode::wheel_hop(&self.names[p.corner]);
        Err(TerrainError::Unstable {
            step: hs,
            max_step: settings.max_step,
            advice: step_advice(&mode, p.rate, settings.rate),
            mode: mode.name,
            rate: p.rate,
            product: p.product,
            at: format!(
                " at t = {} s, where the progressive springs stiffen it",
                p.t
            ),
        })
    }

    /// The rate (1/s) of corner `i`'s wheel hop at state `y` with road elevation `zr`,
    /// `c/m_u + √(k/m_u)` from the tangent stiffnesses there (suspension with its cubic
    /// term and bump stop, tire with its cubic term when it touches the ground).
    #[inline]
    fn wheel_hop_at(&self, i: usize, y: &[f64], zr: f64) -> f64 {
        let c = &self.corners[i];
        let zu = y[3 + i];
        let d = zu - (y[0] - c.lx * y[1] + c.ly * y[2]);
        let mut k = c.k + 3.0 * c.k3 * d * d + c.tire.tangent_stiffness(zr - zu);
        if d > c.bump_clearance {
            k += c.bump_rate;
        }
        let damping = c.c_bump.max(c.c_rebound) + c.tire.damping;
        damping * c.inv_mu + (k * c.inv_mu).sqrt()
    }

    /// State derivative. State layout: `[bounce, pitch, roll, z_u (n), their rates]`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn deriv(
        &self,
        profile: &Profile,
        origin: &TrackOrigin,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        ws: &mut Scratch,
    ) {
        let n = self.corners.len();
        let q = 3 + n;
        let (b, th, ph) = (y[0], y[1], y[2]);
        let (vb, vth, vph) = (y[q], y[q + 1], y[q + 2]);
        let (mut fz, mut my, mut mx) = (0.0, 0.0, 0.0);
        for (i, c) in self.corners.iter().enumerate() {
            let s = origin.x0 + origin.speed * t - c.behind;
            let (z, dz) = profile.eval(c.track, s, &mut ws.hints[i]);
            let zr = z - origin.z0[c.track as usize];
            let vr = origin.speed * dz;
            let (zu, vu) = (y[3 + i], y[q + 3 + i]);
            let d = zu - (b - c.lx * th + c.ly * ph);
            let dd = vu - (vb - c.lx * vth + c.ly * vph);
            let mut fs = c.k * d + c.k3 * d * d * d;
            if d > c.bump_clearance {
                fs += c.bump_rate * (d - c.bump_clearance);
            }
            fs += if dd >= 0.0 { c.c_bump } else { c.c_rebound } * dd;
            let (ft, contact) = c.tire.force(zr - zu, vr - vu);
            ws.road[i] = zr;
            ws.contact[i] = contact;
            ws.tire_force[i] = ft;
            dy[3 + i] = vu;
            dy[q + 3 + i] = (ft - c.tire.static_force - fs) * c.inv_mu;
            fz += fs;
            my -= c.lx * fs;
            mx += c.ly * fs;
        }
        dy[0] = vb;
        dy[1] = vth;
        dy[2] = vph;
        dy[q] = fz * self.inv_mass;
        dy[q + 1] = my * self.inv_iyy;
        dy[q + 2] = mx * self.inv_ixx;
    }

    /// Drives the model over `profile` (see the module documentation) and records the spindle
    /// signals. Allocation-free per sample.
    pub fn traverse(
        &self,
        profile: &Profile,
        settings: &TerrainSettings,
    ) -> Result<SpindleRecord, TerrainError> {
        settings.validate()?;
        let n = self.corners.len();
        let max_behind = self.corners.iter().map(|c| c.behind).fold(0.0, f64::max);
        let xs = profile.x();
        let (x0, x_end) = (xs[0], xs[xs.len() - 1]);
        let duration = settings
            .duration
            .unwrap_or((x_end - x0 + max_behind) / settings.speed);
        let h = 1.0 / settings.rate;
        let samples_f = (duration * settings.rate * (1.0 + 1e-12)).floor() + 1.0;
        if samples_f > MAX_SAMPLES as f64 {
            return Err(TerrainError::TooLong {
                duration,
                samples: samples_f,
            });
        }
        if !(16.0..=1e9).contains(&samples_f) {
            return Err(TerrainError::TooShort {
                duration,
                samples: if samples_f.is_finite() && samples_f > 0.0 {
                    samples_f as usize
                } else {
                    0
                },
            });
        }
        let len = samples_f as usize;
        let sub = (h / settings.max_step).ceil().max(1.0) as usize;
        let hs = h / sub as f64;
        // RK4's stability interval on the real axis ends at |λ h| = 2.785 (2.83 on the
        // imaginary one): a longer step for the fastest mode can only diverge.
        let (mode, rate) = self.fastest_mode();
        if rate * hs > RK4_LIMIT {
            return Err(TerrainError::Unstable {
                step: hs,
                max_step: settings.max_step,
                advice: step_advice(&mode, rate, settings.rate),
                mode: mode.name,
                rate,
                product: rate * hs,
                at: String::new(),
            });
        }
        let origin = TrackOrigin {
            x0,
            speed: settings.speed,
            z0: [profile.z(Track::Left)[0], profile.z(Track::Right)[0]],
        };
        let dim = 2 * (3 + n);
        let mut y = vec![0.0; dim];
        let mut k1 = vec![0.0; dim];
        let mut k2 = vec![0.0; dim];
        let mut k3 = vec![0.0; dim];
        let mut k4 = vec![0.0; dim];
        let mut tmp = vec![0.0; dim];
        let mut ws = Scratch::new(n);
        let mut rec = SpindleRecord::with_capacity(self.names.clone(), len);
        let q = 3 + n;
        for k in 0..len {
            let tk = k as f64 * h;
            // Derivative at the sample: recorded, and the first stage of the next step.
            self.deriv(profile, &origin, tk, &y, &mut k1, &mut ws);
            rec.t.push(tk);
            rec.bounce.push(y[0]);
            rec.pitch.push(y[1]);
            rec.roll.push(y[2]);
            for i in 0..n {
                rec.u[i].push(y[3 + i]);
                rec.a[i].push(k1[q + 3 + i]);
                rec.road[i].push(ws.road[i]);
                rec.lift[i].push(if ws.contact[i] { 0.0 } else { 1.0 });
                rec.tire_force[i].push(ws.tire_force[i]);
            }
            if k + 1 == len {
                self.track_peak(&y, &ws, tk, hs, &mut rec.peak_wheel_hop);
                self.check_peak(&rec.peak_wheel_hop, hs, settings)?;
                break;
            }
            if !y.iter().all(|v| v.is_finite()) {
                return Err(self.diverged(tk, settings));
            }
            for j in 0..sub {
                let t = tk + j as f64 * hs;
                if j > 0 {
                    self.deriv(profile, &origin, t, &y, &mut k1, &mut ws);
                }
                // Progressive tires and springs stiffen the wheel hop with deflection (an
                // impact can peak between two output samples: every step is checked).
                self.track_peak(&y, &ws, t, hs, &mut rec.peak_wheel_hop);
                self.check_peak(&rec.peak_wheel_hop, hs, settings)?;
                for m in 0..dim {
                    tmp[m] = y[m] + 0.5 * hs * k1[m];
                }
                self.deriv(profile, &origin, t + 0.5 * hs, &tmp, &mut k2, &mut ws);
                for m in 0..dim {
                    tmp[m] = y[m] + 0.5 * hs * k2[m];
                }
                self.deriv(profile, &origin, t + 0.5 * hs, &tmp, &mut k3, &mut ws);
                for m in 0..dim {
                    tmp[m] = y[m] + hs * k3[m];
                }
                self.deriv(profile, &origin, t + hs, &tmp, &mut k4, &mut ws);
                for m in 0..dim {
                    y[m] += hs / 6.0 * (k1[m] + 2.0 * (k2[m] + k3[m]) + k4[m]);
                }
            }
        }
        Ok(rec)
    }
}

/// Where the traverse starts and how fast it goes.
#[derive(Debug, Clone, Copy)]
struct TrackOrigin {
    x0: f64,
    speed: f64,
    z0: [f64; 2],
}

/// Per-corner work values of the derivative.
#[derive(Debug, Clone)]
struct Scratch {
    hints: Vec<usize>,
    road: Vec<f64>,
    contact: Vec<bool>,
    tire_force: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            hints: vec![0; n],
            road: vec![0.0; n],
            contact: vec![true; n],
            tire_force: vec![0.0; n],
        }
    }
}

/// The result of a terrain traverse: the rig's control signals and what produced them.
#[derive(Debug, Clone, PartialEq)]
pub struct SpindleRecord {
    /// Corner names, in file order.
    pub names: Vec<String>,
    /// Time, s.
    pub t: Vec<f64>,
    /// Spindle displacement from static equilibrium per corner, m (the control signal).
    pub u: Vec<Vec<f64>>,
    /// Spindle (unsprung mass) acceleration per corner, m/s².
    pub a: Vec<Vec<f64>>,
    /// Terrain elevation under each tire (relative to the track's start), m.
    pub road: Vec<Vec<f64>>,
    /// 1 while the tire is off the ground, else 0, per corner.
    pub lift: Vec<Vec<f64>>,
    /// Tire contact force per corner (total, ≥ 0), N.
    pub tire_force: Vec<Vec<f64>>,
    /// Body bounce at the CG, m.
    pub bounce: Vec<f64>,
    /// Body pitch, rad (nose down +).
    pub pitch: Vec<f64>,
    /// Body roll, rad (right side down +).
    pub roll: Vec<f64>,
    /// The fastest wheel hop met along the traverse (tangent stiffnesses at each sample).
    pub peak_wheel_hop: PeakWheelHop,
}

/// The fastest wheel hop of a traverse: with progressive tires or springs (or a bump stop)
/// the unsprung mode stiffens with deflection, beyond the rate at static equilibrium.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeakWheelHop {
    /// Index of the corner (file order).
    pub corner: usize,
    /// Its rate estimate `c/m_u + √(k/m_u)` with the tangent stiffnesses, 1/s.
    pub rate: f64,
    /// When, s.
    pub t: f64,
    /// |λ h| at the traverse's integration step: above about 1 the step resolves the wheel
    /// hop coarsely; above 2.78 the traverse is refused.
    pub product: f64,
}

impl SpindleRecord {
    fn with_capacity(names: Vec<String>, len: usize) -> Self {
        let n = names.len();
        let v = || (0..n).map(|_| Vec::with_capacity(len)).collect::<Vec<_>>();
        Self {
            names,
            t: Vec::with_capacity(len),
            u: v(),
            a: v(),
            road: v(),
            lift: v(),
            tire_force: v(),
            bounce: Vec::with_capacity(len),
            pitch: Vec::with_capacity(len),
            roll: Vec::with_capacity(len),
            peak_wheel_hop: PeakWheelHop::default(),
        }
    }

    /// Fraction of samples during which corner `i` was lifted off (0 for a bad index).
    pub fn lift_fraction(&self, i: usize) -> f64 {
        self.lift
            .get(i)
            .filter(|l| !l.is_empty())
            .map_or(0.0, |l| l.iter().sum::<f64>() / l.len() as f64)
    }

    /// The columns of `CONTRACT.md` (`roadsim terrain`): `t`, `u_<corner>`, `lift_<corner>`.
    pub fn contract_columns(&self) -> Vec<(String, &[f64])> {
        let mut cols: Vec<(String, &[f64])> = vec![("t".into(), &self.t)];
        for (name, u) in self.names.iter().zip(&self.u) {
            cols.push((format!("u_{name}"), u));
        }
        for (name, l) in self.names.iter().zip(&self.lift) {
            cols.push((format!("lift_{name}"), l));
        }
        cols
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m151() -> VehicleFile {
        toml::from_str(include_str!("../../fixtures/m151.toml")).unwrap()
    }

    fn flat() -> Profile {
        Profile::both("flat", vec![0.0, 50.0], vec![0.3, 0.3]).unwrap()
    }

    /// A raised-cosine bump of height `hgt` and length `len` starting at x = 5 m, densely sampled.
    fn bump(hgt: f64, len: f64) -> Profile {
        let x: Vec<f64> = (0..=4000).map(|i| i as f64 * 0.005).collect();
        let z = x
            .iter()
            .map(|&x| {
                if (5.0..5.0 + len).contains(&x) {
                    0.5 * hgt * (1.0 - (2.0 * std::f64::consts::PI * (x - 5.0) / len).cos())
                } else {
                    0.0
                }
            })
            .collect();
        Profile::both("bump", x, z).unwrap()
    }

    /// A step past RK4's stability limit for the fastest wheel hop is refused before the
    /// traverse (a 0.02 s step at 50 Hz wrote 27 m spindle motion); one under it runs, and
    /// `step_resolution` gives |λ h| for the corner, λ from the file's own values.
    #[test]
    fn a_step_beyond_the_stability_limit_is_refused() {
        let file = m151();
        let (name, rate) = file
            .corners
            .iter()
            .map(|c| {
                let mu = c.unsprung_mass.unwrap();
                let k = c.spring + c.tire_stiffness.unwrap();
                let damping =
                    c.damper.max(c.damper_rebound.unwrap_or(0.0)) + c.tire_damping.unwrap();
                (c.name.clone(), damping / mu + (k / mu).sqrt())
            })
            .fold(
                (String::new(), 0.0_f64),
                |b, (n, r)| if r > b.1 { (n, r) } else { b },
            );
        let model = TerrainModel::new(&file).unwrap();
        // One RK4 step per output sample of h = |λ h| / λ.
        let at = |product: f64| {
            let mut s = TerrainSettings::new(10.0, rate / product).unwrap();
            s.max_step = product / rate;
            s
        };
        let e = model.traverse(&flat(), &at(3.0)).unwrap_err();
        let hop = format!("corner {name}'s wheel hop");
        assert!(
            matches!(&e, TerrainError::Unstable { mode, product, .. }
                if *mode == hop && (product - 3.0).abs() < 1e-9),
            "{e}"
        );
        assert!(e.to_string().contains("below"), "{e}");
        assert!(model.traverse(&flat(), &at(1.5)).is_ok());
        let (mode, product) = model.step_resolution(&at(1.5));
        assert_eq!(mode, hop);
        assert!((product - 1.5).abs() < 1e-9, "{product}");
    }

    /// A progressive tire stiffens the wheel hop beyond the linear rate the check before the
    /// traverse uses: its tangent `k + 3 k₃ δ²` is checked along the way. A k₃ of 1e30 N/m³
    /// (tangent 4e10 N/m at the static deflection) ran past the limit with exit 0 and 1.9e9 m
    /// spindle motion; a milder one runs, and the resolution reported is the tangent's.
    #[test]
    fn progressive_tires_are_checked_at_their_tangent_stiffness() {
        let with_cubic = |k3: f64| {
            let mut f = m151();
            for c in &mut f.corners {
                c.tire_cubic = Some(k3);
            }
            TerrainModel::new(&f).unwrap()
        };
        let settings = TerrainSettings::new(10.0, 500.0).unwrap();
        let model = with_cubic(1e30);
        let (_, linear) = model.step_resolution(&settings);
        assert!(linear < 0.5, "{linear}");
        let e = model.traverse(&bump(0.05, 1.0), &settings).unwrap_err();
        assert!(
            matches!(&e, TerrainError::Unstable { product, .. } if *product > RK4_LIMIT),
            "{e}"
        );
        assert!(
            e.to_string().contains("at t = 0 s, where the progressive"),
            "{e}"
        );
        // k₃ = 1e11: the tangent at corner 0's static deflection, from the tire's own root.
        let model = with_cubic(1e11);
        let rec = model.traverse(&flat(), &settings).unwrap();
        let c = &model.corners[0];
        let d = c.tire.static_deflection;
        let k = c.k + c.tire.stiffness + 3.0 * 1e11 * d * d;
        let want = (c.c_bump.max(c.c_rebound) + c.tire.damping) * c.inv_mu + (k * c.inv_mu).sqrt();
        let peak = rec.peak_wheel_hop;
        assert!((peak.rate / want - 1.0).abs() < 1e-9, "{peak:?} vs {want}");
        assert!(peak.rate > 1.5 * model.fastest_mode().1);
        assert!((peak.product - peak.rate * 2.5e-4).abs() < 1e-12);
    }

    /// When a stable step would take more than 10⁴ RK4 steps per sample (which the settings
    /// refuse), the advice is to check the values, not an unusable `--max-step`.
    #[test]
    fn an_unusable_step_is_not_suggested() {
        let mut f = m151();
        for c in &mut f.corners {
            c.unsprung_mass = Some(1e-6);
        }
        let model = TerrainModel::new(&f).unwrap();
        let e = model
            .traverse(&flat(), &TerrainSettings::new(10.0, 500.0).unwrap())
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("check corner") && !msg.contains("--max-step) below"),
            "{msg}"
        );
        // A heavier wheel gets the step.
        for c in &mut f.corners {
            c.unsprung_mass = Some(0.05);
        }
        let e = TerrainModel::new(&f)
            .unwrap()
            .traverse(&flat(), &TerrainSettings::new(10.0, 500.0).unwrap())
            .unwrap_err();
        assert!(e.to_string().contains("--max-step) below"), "{e}");
    }

    /// A body far lighter than its wheels (a mass or inertia slip of a thousandfold or more)
    /// makes a body mode the fastest: the error names it and its key, where it used to
    /// blame a wheel hop and the unsprung values. The rate is `c/m + √(k/m)` of the levered
    /// suspensions: for the bounce, Σ c / m + √(Σ k / m).
    #[test]
    fn a_body_mode_too_fast_for_the_step_is_named() {
        let settings = TerrainSettings::new(10.0, 500.0).unwrap();
        for (key, mode) in [
            ("body.mass", "bounce"),
            ("body.iyy", "pitch"),
            ("body.ixx", "roll"),
        ] {
            let mut f = m151();
            match key {
                "body.mass" => f.body.mass = 0.5,
                "body.iyy" => f.body.iyy = 0.5,
                _ => f.body.ixx = 0.2,
            }
            let model = TerrainModel::new(&f).unwrap();
            let e = model.traverse(&flat(), &settings).unwrap_err();
            let want = format!("the body's {mode}");
            assert!(
                matches!(&e, TerrainError::Unstable { mode, .. } if *mode == want),
                "{key}: {e}"
            );
            assert!(e.to_string().contains(&want), "{e}");
            if key == "body.mass" {
                let (k, c) = f.corners.iter().fold((0.0, 0.0), |(k, c), x| {
                    (
                        k + x.spring,
                        c + x.damper.max(x.damper_rebound.unwrap_or(0.0)),
                    )
                });
                let rate = c / 0.5 + (k / 0.5_f64).sqrt();
                assert!(
                    matches!(&e, TerrainError::Unstable { rate: r, .. } if (r / rate - 1.0).abs() < 1e-12),
                    "{e} vs {rate}"
                );
            }
        }
        // A thousandth of a kilogram: no usable step, and the advice names the body's mass.
        let mut f = m151();
        f.body.mass = 1e-3;
        let e = TerrainModel::new(&f)
            .unwrap()
            .traverse(&flat(), &settings)
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("the body's bounce") && msg.contains("check body.mass"),
            "{msg}"
        );
    }

    #[test]
    fn flat_road_is_static_equilibrium() {
        let model = TerrainModel::new(&m151()).unwrap();
        let rec = model
            .traverse(&flat(), &TerrainSettings::new(10.0, 500.0).unwrap())
            .unwrap();
        for i in 0..4 {
            assert!(rec.u[i].iter().all(|&u| u == 0.0));
            assert!(rec.lift[i].iter().all(|&l| l == 0.0));
        }
        assert!(rec.bounce.iter().all(|&b| b == 0.0));
    }

    #[test]
    fn pchip_matches_scipy_on_a_few_points() {
        // scipy.interpolate.PchipInterpolator([0,1,2.5,3,4],[0,1,1.2,0.5,0.6]): values and
        // first derivatives computed with SciPy (interior and both end conditions).
        let p = Profile::both(
            "p",
            vec![0.0, 1.0, 2.5, 3.0, 4.0],
            vec![0.0, 1.0, 1.2, 0.5, 0.6],
        )
        .unwrap();
        let expected = [
            (0.5, 0.637_341_597_796_143_2, 1.101_349_862_258_953),
            (1.7, 1.139_381_205_999_387_7, 0.146_218_549_127_64),
            (2.75, 0.85, -2.1),
            (3.5, 0.5125, 0.075),
            (0.05, 0.067_429_490_358_126_73, 1.349_499_449_035_812_8),
            (3.95, 0.585_737_5, 0.270_75),
        ];
        let mut hint = 0;
        for (s, z, dz) in expected {
            let (zv, dv) = p.eval(Track::Left, s, &mut hint);
            assert!((zv - z).abs() < 1e-12, "z({s}) = {zv}, scipy {z}");
            assert!((dv - dz).abs() < 1e-12, "dz({s}) = {dv}, scipy {dz}");
        }
    }

    #[test]
    fn each_axle_meets_the_profile_delayed_by_its_distance() {
        let v = m151();
        let model = TerrainModel::new(&v).unwrap();
        // Speed such that the 2.159 m wheelbase takes exactly 0.5 s = 250 samples at 500 Hz.
        let speed = 2.159 / 0.5;
        let rec = model
            .traverse(
                &bump(0.02, 1.0),
                &TerrainSettings::new(speed, 500.0).unwrap(),
            )
            .unwrap();
        let (fl, rl) = (&rec.road[0], &rec.road[2]);
        for k in 250..fl.len() {
            assert!((rl[k] - fl[k - 250]).abs() < 1e-12, "sample {k}");
        }
        // The spindle responses peak about a wheelbase apart in time.
        let peak = |u: &[f64]| {
            u.iter()
                .enumerate()
                .fold((0, f64::MIN), |a, (i, &v)| if v > a.1 { (i, v) } else { a })
                .0
        };
        let lag = peak(&rec.u[2]) as f64 - peak(&rec.u[0]) as f64;
        assert!((lag - 250.0).abs() <= 5.0, "lag {lag} samples");
    }

    #[test]
    fn every_axle_of_the_m656_is_delayed_by_its_distance() {
        let v: VehicleFile = toml::from_str(include_str!("../../fixtures/m656.toml")).unwrap();
        let model = TerrainModel::new(&v).unwrap();
        // 1.524 m axle spacing at 3.048 m/s: 0.5 s = 500 samples per axle at 1 kHz.
        let rec = model
            .traverse(
                &bump(0.03, 1.0),
                &TerrainSettings::new(3.048, 1000.0).unwrap(),
            )
            .unwrap();
        assert_eq!(model.distances_behind_front()[6], 4.572);
        for axle in 1..4 {
            let lag = 500 * axle;
            for side in 0..2 {
                let (front, back) = (&rec.road[side], &rec.road[2 * axle + side]);
                for k in lag..front.len() {
                    assert!(
                        (back[k] - front[k - lag]).abs() < 1e-12,
                        "axle {axle} sample {k}"
                    );
                }
            }
        }
    }

    #[test]
    fn left_track_drives_left_corners_only() {
        let model = TerrainModel::new(&m151()).unwrap();
        let b = bump(0.05, 0.5);
        let p = Profile::new(
            "p",
            b.x().to_vec(),
            b.z(Track::Left).to_vec(),
            vec![0.0; 4001],
        )
        .unwrap();
        let rec = model
            .traverse(&p, &TerrainSettings::new(5.0, 500.0).unwrap())
            .unwrap();
        assert!(rec.road[0].iter().any(|&z| z > 0.04));
        assert!(rec.road[1].iter().all(|&z| z == 0.0));
        // Right side down is positive roll: a bump under the left wheels rolls the body right
        // side down? No — it lifts the left side, i.e. left side up = right side down: roll > 0.
        let max_roll = rec.roll.iter().cloned().fold(f64::MIN, f64::max);
        let min_roll = rec.roll.iter().cloned().fold(f64::MAX, f64::min);
        assert!(max_roll > -min_roll, "roll {min_roll}..{max_roll}");
    }

    /// A spring set so uneven that the rr wheel hangs at rest (see
    /// `tire::tests::a_wheel_that_would_pull_hangs_on_the_ground`): on a flat road that is an
    /// equilibrium too — nothing moves, rr is lifted throughout with zero tire force, and the
    /// other tires carry their static loads. A bump under the right track brings rr down onto
    /// the road: it makes contact (force > 0) and lifts off again.
    #[test]
    fn a_hanging_wheel_is_at_rest_on_a_flat_road_and_touches_down_on_a_bump() {
        let v = super::super::tire::tests::m151_with_a_hanging_wheel();
        let model = TerrainModel::new(&v).unwrap();
        let s = TerrainSettings::new(10.0, 500.0).unwrap();
        let rec = model.traverse(&flat(), &s).unwrap();
        for i in 0..4 {
            assert!(rec.u[i].iter().all(|&u| u == 0.0), "{i}");
            let hanging = i == 3;
            assert!(
                rec.lift[i]
                    .iter()
                    .all(|&l| l == f64::from(u8::from(hanging))),
                "{i}"
            );
            assert!(
                rec.tire_force[i].iter().all(|&f| (f == 0.0) == hanging),
                "{i}"
            );
        }
        assert!(rec.bounce.iter().all(|&b| b == 0.0));
        let bump = bump(0.03, 1.0);
        let x = bump.x().to_vec();
        let zr = bump.z(Track::Right).to_vec();
        let right_only = Profile::new("right bump", x.clone(), vec![0.0; x.len()], zr).unwrap();
        let rec = model.traverse(&right_only, &s).unwrap();
        let touched = rec.lift[3].iter().filter(|&&l| l == 0.0).count();
        assert!(touched > 0 && rec.lift[3][0] == 1.0 && *rec.lift[3].last().unwrap() == 1.0);
        assert!(rec.tire_force[3].iter().any(|&f| f > 0.0));
    }

    #[test]
    fn small_bump_keeps_contact_large_bump_lifts_off() {
        let model = TerrainModel::new(&m151()).unwrap();
        let s = TerrainSettings::new(10.0, 1000.0).unwrap();
        let small = model.traverse(&bump(0.005, 2.0), &s).unwrap();
        assert!((0..4).all(|i| small.lift_fraction(i) == 0.0));
        let big = model.traverse(&bump(0.10, 0.6), &s).unwrap();
        assert!((0..4).all(|i| big.lift_fraction(i) > 0.0));
        // While lifted the tire force is zero, and it is never negative.
        for i in 0..4 {
            for (f, l) in big.tire_force[i].iter().zip(&big.lift[i]) {
                assert!(*f >= 0.0);
                if *l == 1.0 {
                    assert_eq!(*f, 0.0);
                }
            }
        }
    }

    /// The committed SciPy solution (tests/reference/terrain_bump.py: DOP853, rtol 1e-10)
    /// of the same model over two bumps that throw the wheels off the ground, sampled at
    /// 1 kHz; every other and every fourth reference sample check 500 Hz and 250 Hz output.
    /// Measured relative r.m.s. errors of the spindle displacements through lift-off and
    /// landing: 2e-6 to 1.2e-5 with the default 0.25 ms sub-step at every output rate (the
    /// sub-step, not the output rate, sets the accuracy); 1.6e-5 to 1.9e-4 with a 1 ms step
    /// and 2.4e-5 to 2.1e-4 with a 2 ms step (the kinks at lift-off and landing make the
    /// step error first order there). Lift-off samples agree exactly in all five cases
    /// (asserted to within one sample at each edge).
    #[test]
    fn terrain_matches_scipy_reference() {
        let mut v = m151();
        for c in &mut v.corners {
            c.tire_cubic = Some(5e7);
        }
        let x: Vec<f64> = (0..=4000).map(|i| i as f64 * 0.005).collect();
        let cos_bump = |x: f64, x0: f64, len: f64, h: f64| {
            if x >= x0 && x < x0 + len {
                0.5 * h * (1.0 - (2.0 * std::f64::consts::PI * (x - x0) / len).cos())
            } else {
                0.0
            }
        };
        let zl = x.iter().map(|&x| cos_bump(x, 3.0, 0.8, 0.12)).collect();
        let zr = x.iter().map(|&x| cos_bump(x, 5.0, 0.5, 0.06)).collect();
        let profile = Profile::new("bumps", x, zl, zr).unwrap();
        let model = TerrainModel::new(&v).unwrap();
        let text = include_str!("../../tests/data/terrain_bump.csv");
        let all: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        for (stride, max_step, tol) in [
            (1usize, 2.5e-4, 3e-5),
            (2, 2.5e-4, 3e-5),
            (4, 2.5e-4, 3e-5),
            (1, 1e-3, 5e-4),
            (2, 2e-3, 5e-4),
        ] {
            let rate = 1000.0 / stride as f64;
            let mut settings = TerrainSettings::new(8.0, rate).unwrap();
            settings.max_step = max_step;
            let rec = model.traverse(&profile, &settings).unwrap();
            let rows: Vec<&Vec<f64>> = all.iter().step_by(stride).take(rec.t.len()).collect();
            assert_eq!(rows.len(), rec.t.len(), "{rate} Hz");
            for (c, col) in [(0, 1), (1, 2), (2, 3), (3, 4)] {
                let (mut e2, mut r2) = (0.0, 0.0);
                for (k, row) in rows.iter().enumerate() {
                    assert!((rec.t[k] - row[0]).abs() < 1e-9);
                    e2 += (rec.u[c][k] - row[col]).powi(2);
                    r2 += row[col].powi(2);
                }
                let rel = (e2 / r2).sqrt();
                assert!(rel < tol, "{rate} Hz, corner {c}: relative rms error {rel}");
            }
            // Lift-off happens, and at the same samples (to within one sample at each edge).
            for (c, col) in [(0, 5), (2, 6)] {
                let lifted: f64 = rows.iter().map(|r| r[col]).sum();
                assert!(lifted > 50.0 / stride as f64);
                let mismatch = rows
                    .iter()
                    .enumerate()
                    .filter(|(k, r)| rec.lift[c][*k] != r[col])
                    .count();
                assert!(
                    mismatch <= 4,
                    "{rate} Hz, corner {c}: {mismatch} lift samples differ"
                );
            }
        }
    }

    #[test]
    fn profile_errors_name_column_and_row() {
        let e = Profile::both("p.csv", vec![0.0, 1.0, 1.0], vec![0.0; 3]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "p.csv: column x, row 3: x = 1 does not increase (previous row 1)"
        );
        let e = Profile::both("p.csv", vec![0.0, 1.0], vec![0.0, f64::NAN]).unwrap_err();
        assert!(e.to_string().contains("column z, row 2"));
        assert!(TerrainSettings::new(-1.0, 100.0).is_err());
        assert!(TerrainSettings::new(1.0, 0.0).is_err());
        // A misspelt elevation column is named with the missing one.
        let table = Table {
            path: "p.csv".into(),
            names: vec!["x".into(), "z_lfet".into()],
            columns: vec![vec![0.0, 1.0], vec![0.0, 0.0]],
            ignored: vec!["note".into()],
        };
        assert_eq!(
            Profile::from_table(&table).unwrap_err().to_string(),
            "p.csv: missing column z (a profile needs z, or z_left and z_right); the file's \
             other columns: z_lfet, note"
        );
    }

    /// A tire rate that overflows the static load balance is named as such, not as a CG
    /// outside the corners.
    #[test]
    fn an_overflowing_tire_rate_is_named() {
        let mut f = m151();
        f.corners[0].tire_stiffness = Some(1e308);
        let e = TerrainModel::new(&f).unwrap_err().to_string();
        assert!(e.contains("overflows"), "{e}");
        assert!(!e.contains("CG outside"), "{e}");
        // So does a body mass of 1e300 kg (it read "the corners cannot balance the body's
        // weight about the CG").
        let mut f = m151();
        f.body.mass = 1e300;
        let e = TerrainModel::new(&f).unwrap_err().to_string();
        assert!(e.contains("body.mass") && e.contains("overflows"), "{e}");
        assert!(!e.contains("cannot balance"), "{e}");
    }
}
