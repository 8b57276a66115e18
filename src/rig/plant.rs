//! The road simulator as a plant: one [`ActuatorParams`] actuator per spindle, coupled to the
//! vehicle's rigid sprung body through its suspension.
//!
//! The vehicle is mounted as in the paper: wheels removed, each spindle bolted to its
//! actuator, so the unsprung mass moves with the piston and the suspension force
//! `F_i = k_i (x_i − z_i) + c_i (ẋ_i − ż_i)` loads it (`z_i = bounce − X_i pitch + Y_i roll`
//! the body point above the spindle, `X_i, Y_i` relative to the CG). A corner without
//! `unsprung_mass` (a rig-only vehicle file) counts 0 kg: the piston then carries the
//! actuator's moving mass alone. The body obeys
//! `m b̈ = Σ F_i`, `I_yy θ̈ = −Σ X_i F_i`, `I_xx φ̈ = Σ Y_i F_i` — the rig-mode ride model.
//!
//! With linear corners the whole plant is linear time-invariant,
//! state `[q (n), x (n), ẋ (n), p (n), bounce, pitch, roll, their rates]` and input the drive
//! `d` (one per actuator, m); it is simulated with the exact cubic-hold discretisation
//! [`crate::signal::lti::CubicHold`].
//!
//! # Non-linear corners
//! A real specimen is not linear, and that is why rigs iterate their drives. Corners with the
//! non-linear keys of the vehicle file (progressive spring, bump stop, asymmetric damper) add
//! the force `f_i(δ_i, δ̇_i)` of [`crate::vehicle::nonlinear::extra_force`] at extension
//! `δ_i = z_i − x_i` (body point minus piston, m): `+f_i` on the body, `−f_i` on the piston.
//! It enters as an extra input `ẋ = A x + B d + G f` integrated with the same exact
//! exponential integrator as the vehicle model's non-linear path: the drive through the
//! cubic hold and `f` linear in time over each step
//! (`x[k+1] = x_lin[k+1] + P₀ f[k] + P₁ f[k+1]`, [`crate::signal::lti::first_order_hold`]),
//! with `f[k+1]` from a predictor and two corrector passes. When every non-linear force is
//! zero (e.g. a bump stop that is never reached) the result is bit-for-bit the linear plant's
//! (test `inactive_non_linear_keys_reproduce_the_linear_plant_exactly`). Against SciPy DOP853
//! on the M151 with all three non-linearities engaged (`tests/reference/rig_plant_nonlinear.py`,
//! bump stops penetrated by 2–7 mm) the relative r.m.s. error is, at 500 Hz, 1.1e-3 to 2.5e-3
//! on the spindle accelerations and 1.0e-4 to 2.8e-4 on the body channels; at 1 kHz 6.3e-4 and
//! 6.3e-5 at worst — second order, as the linear-in-time force predicts (the linear plant is
//! off by 4e-2 or more on the same record). Test `non_linear_rig_matches_scipy_reference`.
//!
//! Every output (spindle acceleration, body channels, actuator force) is a linear function of
//! the state (no direct feed-through: the drive acts through the valve). Stroke, velocity and
//! force are checked against the actuator limits at every sample; excursions are reported as
//! [`LimitHit`]s and never clipped.

use nalgebra::DMatrix;
use serde::Serialize;

use super::actuator::ActuatorParams;
use super::RigError;
use crate::signal::lti::{first_order_hold, row_major, CubicHold, CubicStepper};
use crate::vehicle::file::{Corner, VehicleFile};
use crate::vehicle::nonlinear::{corner_is_linear, extra_force};
use crate::vehicle::tire::{static_sprung_loads, GRAVITY};

/// Which actuator limit was exceeded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LimitKind {
    /// Piston displacement beyond ± stroke.
    Stroke,
    /// Piston velocity beyond the maximum.
    Velocity,
    /// Total actuator force (static load + dynamic) beyond the maximum.
    Force,
}

impl LimitKind {
    /// The name used in `rig.json` (`stroke`, `velocity`, `force`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Stroke => "stroke",
            Self::Velocity => "velocity",
            Self::Force => "force",
        }
    }
}

/// Serialised as [`LimitKind::as_str`], the one place the names are spelled.
impl Serialize for LimitKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// An actuator limit exceeded during a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitHit {
    /// The corner whose actuator exceeded the limit.
    pub corner: String,
    /// Which limit.
    pub limit: LimitKind,
    /// The limit value (m, m/s or N).
    pub limit_value: f64,
    /// The largest magnitude reached (same unit).
    pub peak: f64,
    /// Time of the first sample beyond the limit, s (for a breach between samples only,
    /// the time of the interpolated peak).
    pub first_time: f64,
    /// Number of samples beyond the limit.
    pub samples: usize,
    /// Whether the band-limited signal between the samples goes beyond the limit where no
    /// sample does ([`intersample_peak`]). An estimate: a 100 Hz record of 15–38 Hz content
    /// stayed at 1.42 m/s at the samples under a 1.5 m/s limit; its interpolation peaks at
    /// 1.51 m/s, the plant's continuous motion (an independent model) at 1.61.
    pub between_samples: bool,
}

/// Half-width (samples) of the Lanczos kernel of [`intersample_peak`].
const LANCZOS: usize = 32;

/// Points per sample interval at which [`intersample_peak`] evaluates the interpolant.
const SUBSAMPLES: usize = 8;

/// The peak magnitude of `offset + x` between the samples, and where (in samples), from a
/// band-limited (Lanczos, 32 lobes) interpolation around every local maximum of the
/// magnitude at or above `gate`; `None` when there is none. Accurate to about 1 % for
/// content up to 0.4 of the sample rate (the breach a sampled check misses there can be
/// 10–20 % above the largest sample).
pub fn intersample_peak(x: &[f64], offset: f64, gate: f64) -> Option<(f64, f64)> {
    let n = x.len();
    let mag = |k: usize| (x[k] + offset).abs();
    let kernel = |d: f64| -> f64 {
        if d == 0.0 {
            1.0
        } else if d.abs() >= LANCZOS as f64 {
            0.0
        } else {
            let (p, q) = (
                std::f64::consts::PI * d,
                std::f64::consts::PI * d / LANCZOS as f64,
            );
            (p.sin() / p) * (q.sin() / q)
        }
    };
    let mut best: Option<(f64, f64)> = None;
    // Maxima within a kernel's half-width of the ends are left out (the interpolant there
    // lacks the samples beyond the record; a rig record fades in and out there anyway).
    for k in LANCZOS..n.saturating_sub(LANCZOS) {
        let m = mag(k);
        if m < gate || m < mag(k - 1) || m < mag(k + 1) {
            continue;
        }
        let (lo, hi) = (k - LANCZOS, k + LANCZOS);
        for j in 1..2 * SUBSAMPLES {
            let s = (k - 1) as f64 + j as f64 / SUBSAMPLES as f64;
            let v: f64 = (lo..=hi).map(|i| x[i] * kernel(s - i as f64)).sum::<f64>() + offset;
            if best.is_none_or(|(b, _)| v.abs() > b) {
                best = Some((v.abs(), s));
            }
        }
    }
    best
}

/// What the rig recorded while playing a drive.
#[derive(Debug, Clone, PartialEq)]
pub struct RigResponse {
    /// Spindle (piston) vertical acceleration per corner, m/s².
    pub acceleration: Vec<Vec<f64>>,
    /// Spindle (piston) displacement per corner, m.
    pub displacement: Vec<Vec<f64>>,
    /// Dynamic actuator force A p per corner (deviation from the static preload), N.
    pub force: Vec<Vec<f64>>,
    /// Body channels of `CONTRACT.md` §2: `bounce`, `pitch`, `roll`, `bounce_acc`,
    /// `pitch_acc`, `roll_acc`, then `<sensor>_z`, `<sensor>_az` per sensor.
    pub body: Vec<(String, Vec<f64>)>,
    /// Limits exceeded (empty when none).
    pub limits: Vec<LimitHit>,
}

/// The simulated road simulator with a vehicle on it, at one sample rate.
#[derive(Debug, Clone)]
pub struct RigPlant {
    names: Vec<String>,
    actuator: ActuatorParams,
    rate: f64,
    sys: CubicHold,
    /// Output rows over the state: accelerations (n), body channels (6 + 2 per sensor).
    acc_rows: DMatrix<f64>,
    body_rows: DMatrix<f64>,
    body_names: Vec<String>,
    static_force: Vec<f64>,
    /// The non-linear corner forces, when any corner has active non-linear keys.
    nonlinear: Option<NonLinear>,
}

/// The non-linear corner forces of the plant (module docs).
#[derive(Debug, Clone)]
struct NonLinear {
    corners: Vec<Corner>,
    /// Per corner: the rows of `[b, θ, φ]` giving the body point's height, `[1, −X, Y]`.
    lever: Vec<[f64; 3]>,
    /// First-order-hold weights of `f[k]` and `f[k+1]`, row-major n × corners.
    p0: Vec<f64>,
    p1: Vec<f64>,
    /// Contributions of `f` to the spindle accelerations (corners × corners) and the body
    /// channels (rows × corners), row-major.
    acc_f: Vec<f64>,
    body_f: Vec<f64>,
}

impl NonLinear {
    /// The non-linear forces `f` at state `x` (layout of [`RigPlant`]) into `out`.
    fn forces(&self, x: &[f64], out: &mut [f64]) {
        let m = self.corners.len();
        let ib = 4 * m;
        for (i, (c, l)) in self.corners.iter().zip(&self.lever).enumerate() {
            let z = l[0] * x[ib] + l[1] * x[ib + 1] + l[2] * x[ib + 2];
            let zd = l[0] * x[ib + 3] + l[1] * x[ib + 4] + l[2] * x[ib + 5];
            out[i] = extra_force(c, z - x[m + i], zd - x[2 * m + i]);
        }
    }
}

impl RigPlant {
    /// The rig carrying `vehicle`, sampled at `rate` Hz.
    pub fn new(
        vehicle: &VehicleFile,
        actuator: &ActuatorParams,
        rate: f64,
    ) -> Result<Self, RigError> {
        actuator.validate()?;
        if !(rate.is_finite() && rate > 0.0) {
            return Err(RigError::Setting {
                name: "rate",
                msg: format!("must be positive and finite, got {rate} Hz"),
            });
        }
        let body = &vehicle.body;
        for (key, v) in [
            ("body.mass", body.mass),
            ("body.ixx", body.ixx),
            ("body.iyy", body.iyy),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(RigError::Vehicle(format!(
                    "{key} must be positive and finite, got {v}"
                )));
            }
        }
        let m = vehicle.corners.len();
        if m < 2 {
            return Err(RigError::Vehicle(
                "a vehicle needs at least 2 corners".into(),
            ));
        }
        // The unsprung mass rides on the actuator piston; a rig-only vehicle file may leave it
        // out, and the piston then carries the actuator's moving mass alone (0 kg unsprung).
        let unsprung = |c: &crate::vehicle::file::Corner| c.unsprung_mass.unwrap_or(0.0);
        for c in &vehicle.corners {
            for (key, v) in [
                ("spring", c.spring),
                ("damper", c.damper),
                ("unsprung_mass", unsprung(c)),
            ] {
                if !(v.is_finite() && v >= 0.0)
                    || (v == 0.0 && (key == "spring" || c.unsprung_mass.is_some()))
                {
                    return Err(RigError::Vehicle(format!(
                        "corner.{}.{key} must be positive and finite, got {v}",
                        c.name
                    )));
                }
            }
        }
        let loads = static_sprung_loads(vehicle).map_err(|e| RigError::Vehicle(e.to_string()))?;
        let n = 4 * m + 6;
        let (iq, ix, iv, ip, ib) = (0, m, 2 * m, 3 * m, 4 * m);
        let tau = actuator.valve_time_constant();
        let g = actuator.loop_gain * actuator.area / tau;
        let cp = 4.0 * actuator.bulk_modulus / actuator.volume;
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DMatrix::<f64>::zeros(n, m);
        let inertia = [body.mass, body.iyy, body.ixx];
        for (i, c) in vehicle.corners.iter().enumerate() {
            let (lx, ly) = (c.x - body.cg_x, c.y - body.cg_y);
            let mass = actuator.moving_mass + unsprung(c);
            // Suspension force F_i over the state.
            let mut f = vec![0.0; n];
            f[ix + i] = c.spring;
            f[iv + i] = c.damper;
            f[ib] = -c.spring;
            f[ib + 1] = c.spring * lx;
            f[ib + 2] = -c.spring * ly;
            f[ib + 3] = -c.damper;
            f[ib + 4] = c.damper * lx;
            f[ib + 5] = -c.damper * ly;
            // Valve.
            a[(iq + i, iq + i)] = -1.0 / tau;
            a[(iq + i, ix + i)] = -g;
            b[(iq + i, i)] = g;
            // Piston kinematics and dynamics.
            a[(ix + i, iv + i)] = 1.0;
            a[(iv + i, ip + i)] = actuator.area / mass;
            a[(iv + i, iv + i)] -= actuator.friction / mass;
            for (col, fv) in f.iter().enumerate() {
                a[(iv + i, col)] -= fv / mass;
            }
            // Oil column.
            a[(ip + i, iq + i)] = cp;
            a[(ip + i, iv + i)] = -cp * actuator.area;
            a[(ip + i, ip + i)] = -cp * actuator.leakage;
            // Body: bounce, pitch (−X F), roll (Y F).
            for (r, lever) in [1.0, -lx, ly].iter().enumerate() {
                for (col, fv) in f.iter().enumerate() {
                    a[(ib + 3 + r, col)] += lever * fv / inertia[r];
                }
            }
        }
        for r in 0..3 {
            a[(ib + r, ib + 3 + r)] = 1.0;
        }
        let sys = CubicHold::new(&a, &b, None, 1.0 / rate)?;
        // Where a non-linear corner force f_i enters: +f_i on the body, −f_i on the piston.
        let mut gf = DMatrix::<f64>::zeros(n, m);
        let mut lever = Vec::with_capacity(m);
        for (i, c) in vehicle.corners.iter().enumerate() {
            let (lx, ly) = (c.x - body.cg_x, c.y - body.cg_y);
            gf[(iv + i, i)] = -1.0 / (actuator.moving_mass + unsprung(c));
            for (r, l) in [1.0, -lx, ly].iter().enumerate() {
                gf[(ib + 3 + r, i)] = l / inertia[r];
            }
            lever.push([1.0, -lx, ly]);
        }
        // Output rows.
        let mut acc_rows = DMatrix::zeros(m, n);
        for i in 0..m {
            acc_rows.row_mut(i).copy_from(&a.row(iv + i));
        }
        let ns = vehicle.sensors.len();
        let mut body_rows = DMatrix::zeros(6 + 2 * ns, n);
        let mut body_names: Vec<String> = ["bounce", "pitch", "roll"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        body_names.extend(
            ["bounce_acc", "pitch_acc", "roll_acc"]
                .iter()
                .map(|s| s.to_string()),
        );
        let mut body_f = DMatrix::zeros(6 + 2 * ns, m);
        for r in 0..3 {
            body_rows[(r, ib + r)] = 1.0;
            body_rows.row_mut(3 + r).copy_from(&a.row(ib + 3 + r));
            body_f.row_mut(3 + r).copy_from(&gf.row(ib + 3 + r));
        }
        for (j, s) in vehicle.sensors.iter().enumerate() {
            let (lx, ly) = (s.x - body.cg_x, s.y - body.cg_y);
            body_rows[(6 + 2 * j, ib)] = 1.0;
            body_rows[(6 + 2 * j, ib + 1)] = -lx;
            body_rows[(6 + 2 * j, ib + 2)] = ly;
            let acc = a.row(ib + 3) - a.row(ib + 4) * lx + a.row(ib + 5) * ly;
            body_rows.row_mut(6 + 2 * j + 1).copy_from(&acc);
            let acc_f = gf.row(ib + 3) - gf.row(ib + 4) * lx + gf.row(ib + 5) * ly;
            body_f.row_mut(6 + 2 * j + 1).copy_from(&acc_f);
            body_names.push(format!("{}_z", s.name));
            body_names.push(format!("{}_az", s.name));
        }
        let static_force = vehicle
            .corners
            .iter()
            .zip(&loads)
            .map(|(c, w)| w + (unsprung(c) + actuator.moving_mass) * GRAVITY)
            .collect();
        let nonlinear = if vehicle.corners.iter().all(corner_is_linear) {
            None
        } else {
            let (p0, p1) = first_order_hold(&a, &gf, 1.0 / rate)?;
            let mut acc_f = DMatrix::zeros(m, m);
            for i in 0..m {
                acc_f.row_mut(i).copy_from(&gf.row(iv + i));
            }
            Some(NonLinear {
                corners: vehicle.corners.clone(),
                lever,
                p0: row_major(&p0),
                p1: row_major(&p1),
                acc_f: row_major(&acc_f),
                body_f: row_major(&body_f),
            })
        };
        Ok(Self {
            names: vehicle.corners.iter().map(|c| c.name.clone()).collect(),
            actuator: *actuator,
            rate,
            sys,
            acc_rows,
            body_rows,
            body_names,
            static_force,
            nonlinear,
        })
    }

    /// Corner (actuator) names, in file order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of actuators.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Always false (a rig has at least two actuators).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Sample rate, Hz.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The actuator parameters.
    pub fn actuator(&self) -> &ActuatorParams {
        &self.actuator
    }

    /// Static force each actuator carries (corner load + unsprung and moving mass), N.
    pub fn static_force(&self) -> &[f64] {
        &self.static_force
    }

    /// True when some corner has active non-linear keys (module docs).
    pub fn is_nonlinear(&self) -> bool {
        self.nonlinear.is_some()
    }

    /// Plays `drive` (one record per actuator, m, equal lengths ≥ 4) from rest and records the
    /// rig's response. Allocation-free per sample.
    pub fn play(&self, drive: &[Vec<f64>]) -> Result<RigResponse, RigError> {
        let m = self.len();
        if drive.len() != m {
            return Err(RigError::Setting {
                name: "drive",
                msg: format!("expected {m} drive channels, got {}", drive.len()),
            });
        }
        let len = drive[0].len();
        if len < 4 || drive.iter().any(|d| d.len() != len) {
            return Err(RigError::Setting {
                name: "drive",
                msg: "drive channels must have equal length of at least 4 samples".into(),
            });
        }
        if let Some((c, _)) = drive
            .iter()
            .enumerate()
            .find(|(_, d)| d.iter().any(|v| !v.is_finite()))
        {
            return Err(RigError::Setting {
                name: "drive",
                msg: format!("drive channel {} has non-finite values", self.names[c]),
            });
        }
        let nb = self.body_rows.nrows();
        let n = self.sys.n;
        let mut acc = vec![vec![0.0; len]; m];
        let mut disp = vec![vec![0.0; len]; m];
        let mut vel = vec![vec![0.0; len]; m];
        let mut force = vec![vec![0.0; len]; m];
        let mut body = vec![vec![0.0; len]; nb];
        let acc_rows = row_major(&self.acc_rows);
        let body_rows = row_major(&self.body_rows);
        let area = self.actuator.area;
        let inputs: Vec<&[f64]> = drive.iter().map(|d| d.as_slice()).collect();
        let x0 = vec![0.0; n];
        // Row j of a row-major matrix with `v.len()` columns, times v.
        let row_dot = |mat: &[f64], j: usize, v: &[f64]| -> f64 {
            let c = v.len();
            mat[j * c..(j + 1) * c]
                .iter()
                .zip(v)
                .map(|(a, b)| a * b)
                .sum()
        };
        let mut record = |k: usize, x: &[f64], f: &[f64]| {
            let nl = self.nonlinear.as_ref();
            for i in 0..m {
                let mut a = row_dot(&acc_rows, i, x);
                if let Some(nl) = nl {
                    a += row_dot(&nl.acc_f, i, f);
                }
                acc[i][k] = a;
                disp[i][k] = x[m + i];
                vel[i][k] = x[2 * m + i];
                force[i][k] = area * x[3 * m + i];
            }
            for (j, ch) in body.iter_mut().enumerate() {
                let mut v = row_dot(&body_rows, j, x);
                if let Some(nl) = nl {
                    v += row_dot(&nl.body_f, j, f);
                }
                ch[k] = v;
            }
        };
        match &self.nonlinear {
            None => self.sys.simulate(&x0, &inputs, |k, x| record(k, x, &[]))?,
            Some(nl) => play_nonlinear(&self.sys.stepper(), nl, n, &x0, &inputs, &mut record),
        }
        let t = |k: usize| k as f64 / self.rate;
        // A model that blows up (a bump stop or spring too stiff for the rate, parameters
        // far from physical values) is the vehicle's fault, not the drive's: say so here,
        // before the iteration turns it into a non-finite drive.
        for (i, a) in acc.iter().enumerate() {
            if let Some(k) = a.iter().position(|v| !v.is_finite()) {
                return Err(RigError::Vehicle(format!(
                    "the rig's response is not finite from t = {} s (corner {}'s spindle \
                     acceleration): the vehicle's corners (a bump stop or spring too stiff \
                     for the rate of {} Hz) or its parameters make the rig model blow up",
                    t(k),
                    self.names[i],
                    self.rate
                )));
            }
        }
        let mut limits = Vec::new();
        for i in 0..m {
            let checks = [
                (LimitKind::Stroke, self.actuator.stroke, &disp[i], 0.0),
                (
                    LimitKind::Velocity,
                    self.actuator.max_velocity,
                    &vel[i],
                    0.0,
                ),
                (
                    LimitKind::Force,
                    self.actuator.max_force,
                    &force[i],
                    self.static_force[i],
                ),
            ];
            for (kind, lim, sig, offset) in checks {
                let mut first = None;
                let mut count = 0;
                let mut peak: f64 = 0.0;
                for (k, v) in sig.iter().enumerate() {
                    let mag = (v + offset).abs();
                    peak = peak.max(mag);
                    if mag > lim {
                        count += 1;
                        first.get_or_insert(k);
                    }
                }
                // A sampled tone peaks above its largest sample by 1/cos(π f/fs) at most:
                // 43 % at a quarter of the rate, so maxima under 0.7 of the limit are left
                // out (content above fs/4 could hide a breach under them).
                let between = intersample_peak(sig, offset, 0.7 * lim);
                if let Some(k) = first {
                    limits.push(LimitHit {
                        corner: self.names[i].clone(),
                        limit: kind,
                        limit_value: lim,
                        peak: between.map_or(peak, |(b, _)| b.max(peak)),
                        first_time: t(k),
                        samples: count,
                        between_samples: false,
                    });
                } else if let Some((b, at)) = between.filter(|(b, _)| *b > lim) {
                    limits.push(LimitHit {
                        corner: self.names[i].clone(),
                        limit: kind,
                        limit_value: lim,
                        peak: b,
                        first_time: at / self.rate,
                        samples: 0,
                        between_samples: true,
                    });
                }
            }
        }
        Ok(RigResponse {
            acceleration: acc,
            displacement: disp,
            force,
            body: self.body_names.iter().cloned().zip(body).collect(),
            limits,
        })
    }
}

/// The non-linear plant's recursion (module docs): the cubic-hold step of the drive plus the
/// first-order hold of the corner forces, predictor and two corrector passes. Calls
/// `record(k, x, f)` with the state and forces at every sample. Allocation-free per sample.
fn play_nonlinear(
    stepper: &CubicStepper,
    nl: &NonLinear,
    n: usize,
    x0: &[f64],
    inputs: &[&[f64]],
    record: &mut impl FnMut(usize, &[f64], &[f64]),
) {
    let m = nl.corners.len();
    let len = inputs.first().map_or(0, |c| c.len());
    let mut x = x0.to_vec();
    let mut xl = vec![0.0; n];
    let mut fk = vec![0.0; m];
    let mut f1 = vec![0.0; m];
    nl.forces(&x, &mut fk);
    let row = |p: &[f64], r: usize, f: &[f64]| -> f64 {
        p[r * m..(r + 1) * m]
            .iter()
            .zip(f)
            .map(|(a, b)| a * b)
            .sum()
    };
    for k in 0..len {
        record(k, &x, &fk);
        if k + 1 == len {
            break;
        }
        // The linear step plus P₀ f[k] (fixed over the passes), then P₁ f[k+1] per pass.
        stepper.step(k, inputs, &x, &mut xl);
        for (r, v) in xl.iter_mut().enumerate() {
            *v += row(&nl.p0, r, &fk);
        }
        f1.copy_from_slice(&fk);
        for _ in 0..3 {
            for (r, xr) in x.iter_mut().enumerate() {
                *xr = xl[r] + row(&nl.p1, r, &f1);
            }
            nl.forces(&x, &mut f1);
        }
        std::mem::swap(&mut fk, &mut f1);
    }
}

#[cfg(test)]
mod tests {
    use super::intersample_peak;

    /// A tone at 3/8 of the sample rate whose samples all miss its crests by π/8: the
    /// sampled peak is cos(π/8) = 0.924 of the amplitude, the interpolated one within 1 % of
    /// it (the analytic peak); with an offset the magnitude of offset + x is what counts.
    #[test]
    fn intersample_peak_finds_the_crest_between_samples() {
        let (f, amp) = (0.375, 1.0);
        let pi = std::f64::consts::PI;
        let x: Vec<f64> = (0..2000)
            .map(|k| amp * (2.0 * pi * f * k as f64 + pi / 8.0).sin())
            .collect();
        let sampled = x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let (peak, at) = intersample_peak(&x, 0.0, 0.5).unwrap();
        assert!(
            (sampled - (pi / 8.0).cos() * amp).abs() < 1e-12,
            "{sampled}"
        );
        assert!((peak / amp - 1.0).abs() < 0.01, "{peak}");
        assert!(at > 0.0 && at < 2000.0);
        let (shifted, _) = intersample_peak(&x, 2.0, 1.0).unwrap();
        assert!((shifted / (2.0 + amp) - 1.0).abs() < 0.005, "{shifted}");
        assert!(intersample_peak(&x, 0.0, 1.5).is_none());
    }

    use super::*;

    fn m151() -> VehicleFile {
        toml::from_str(include_str!("../../fixtures/m151.toml")).unwrap()
    }

    #[test]
    fn slow_drive_is_followed_and_symmetric_drive_does_not_roll() {
        let v = m151();
        let plant = RigPlant::new(&v, &ActuatorParams::default(), 500.0).unwrap();
        let len = 2500;
        let w = 2.0 * std::f64::consts::PI * 0.5;
        let d: Vec<f64> = (0..len)
            .map(|k| 0.01 * (w * k as f64 / 500.0).sin() * (1.0 - (-(k as f64) / 200.0).exp()))
            .collect();
        let r = plant.play(&vec![d.clone(); 4]).unwrap();
        // The position loop follows a slow drive with the lag of its velocity gain:
        // |x − d| ≈ |d| ω / K_v (first order in ω / K_v) once the start has died out.
        let bound = 1.2 * 0.01 * w / ActuatorParams::default().loop_gain;
        for i in 0..4 {
            for (k, dk) in d.iter().enumerate().skip(1000) {
                let e = (r.displacement[i][k] - dk).abs();
                assert!(e < bound, "{e} > {bound}");
            }
        }
        let roll = &r.body.iter().find(|(n, _)| n == "roll").unwrap().1;
        assert!(roll.iter().all(|v| v.abs() < 1e-12));
        assert!(r.limits.is_empty());
    }

    #[test]
    fn limits_are_flagged_not_clipped() {
        let v = m151();
        let plant = RigPlant::new(&v, &ActuatorParams::default(), 500.0).unwrap();
        let len = 2000;
        // A 0.2 m drive on fl only: beyond the 0.125 m stroke.
        let fl: Vec<f64> = (0..len)
            .map(|k| 0.2 * (1.0 - (-(k as f64) / 100.0).exp()))
            .collect();
        let mut drive = vec![vec![0.0; len]; 4];
        drive[0] = fl;
        let r = plant.play(&drive).unwrap();
        let hit = r
            .limits
            .iter()
            .find(|h| h.corner == "fl" && h.limit == LimitKind::Stroke)
            .expect("stroke flagged");
        assert!(hit.peak > 0.19, "not clipped: peak {}", hit.peak);
        assert!(r.displacement[0].iter().any(|&x| x > 0.19));
        assert!(!r
            .limits
            .iter()
            .any(|h| h.corner == "fr" && h.limit == LimitKind::Stroke));
    }

    /// A limit crossed only between the samples is flagged (`between_samples`, no sample
    /// beyond it): a 37.5 Hz drive at 100 Hz, whose piston motion is a sampled tone of 3/8
    /// the rate, with the stroke set between its largest sample and its amplitude (from a
    /// least-squares fit of the tone to the steady samples, independent of the
    /// interpolation); the reported peak is within 1 % of that amplitude.
    #[test]
    fn a_limit_crossed_between_samples_is_flagged() {
        let v = m151();
        let (rate, f) = (100.0, 37.5);
        let w = 2.0 * std::f64::consts::PI * f / rate;
        let len = 400;
        let play = |phase: f64, act: &ActuatorParams| {
            let plant = RigPlant::new(&v, act, rate).unwrap();
            let fl: Vec<f64> = (0..len)
                .map(|k| {
                    // Faded in and out over half a second, as a rig drive is.
                    let ramp = (k.min(len - 1 - k) as f64 / 50.0).min(1.0);
                    0.01 * ramp * (w * k as f64 + phase).sin()
                })
                .collect();
            let mut drive = vec![vec![0.0; len]; 4];
            drive[0] = fl;
            plant.play(&drive).unwrap()
        };
        // The tone's amplitude from the steady samples 200..360 (whole periods of 8).
        let amplitude = |x: &[f64]| {
            let (mut sc, mut ss) = (0.0, 0.0);
            let range = 200..360;
            let n = range.len() as f64;
            for k in range {
                sc += x[k] * (w * k as f64).cos();
                ss += x[k] * (w * k as f64).sin();
            }
            2.0 * (sc * sc + ss * ss).sqrt() / n
        };
        let loose = ActuatorParams {
            stroke: 1.0,
            ..ActuatorParams::default()
        };
        let (phase, sampled, amp) = [0.0, std::f64::consts::PI / 8.0, std::f64::consts::PI / 16.0]
            .into_iter()
            .map(|phase| {
                let r = play(phase, &loose);
                let x = &r.displacement[0];
                let sampled = x[200..360].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                (phase, sampled, amplitude(x))
            })
            .fold(
                (0.0, 1.0, 1.0),
                |b, c| if c.1 / c.2 < b.1 / b.2 { c } else { b },
            );
        assert!(
            sampled < 0.97 * amp,
            "samples within 3 % of the crest: {sampled} of {amp}"
        );
        let act = ActuatorParams {
            stroke: 0.5 * (sampled + amp),
            ..ActuatorParams::default()
        };
        let r = play(phase, &act);
        let hit = r
            .limits
            .iter()
            .find(|h| h.corner == "fl" && h.limit == LimitKind::Stroke)
            .expect("the breach between samples is flagged");
        assert!(hit.between_samples && hit.samples == 0, "{hit:?}");
        assert!((hit.peak / amp - 1.0).abs() < 0.01, "{} vs {amp}", hit.peak);
        assert!(r.limits.iter().all(|h| h.corner == "fl"), "{:?}", r.limits);
    }

    /// Column accessor of a committed numeric CSV (header skipped).
    fn csv_columns(text: &str) -> impl Fn(usize) -> Vec<f64> {
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        move |c: usize| rows.iter().map(|r| r[c]).collect()
    }

    /// The committed SciPy solution (tests/reference/terrain_rig_plant.py: DOP853,
    /// rtol 1e-10) of the same rig equations for analytic drives, sampled at 500 Hz.
    #[test]
    fn rig_plant_matches_scipy_reference() {
        let col = csv_columns(include_str!("../../tests/data/terrain_rig_plant.csv"));
        let drive: Vec<Vec<f64>> = (1..5).map(&col).collect();
        let plant = RigPlant::new(&m151(), &ActuatorParams::default(), 500.0).unwrap();
        let r = plant.play(&drive).unwrap();
        let rel = |a: &[f64], b: &[f64]| {
            let e: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
            let n: f64 = b.iter().map(|y| y * y).sum();
            (e / n).sqrt()
        };
        for i in 0..4 {
            let e = rel(&r.acceleration[i], &col(5 + i));
            assert!(e < 1e-3, "a corner {i}: {e}");
        }
        let body = |n: &str| &r.body.iter().find(|(m, _)| m == n).unwrap().1;
        for (name, c) in [("bounce", 9), ("pitch", 10), ("roll", 11), ("seat_az", 12)] {
            let e = rel(body(name), &col(c));
            assert!(e < 1e-3, "{name}: {e}");
        }
    }

    /// Non-linear keys whose forces stay zero (a bump stop far beyond the travel) take the
    /// non-linear path and must give the linear plant's response bit for bit.
    #[test]
    fn inactive_non_linear_keys_reproduce_the_linear_plant_exactly() {
        let lin = m151();
        let mut v = m151();
        for c in &mut v.corners {
            c.bumpstop_rate = Some(1e6);
            c.bumpstop_clearance = Some(1.0);
        }
        let act = ActuatorParams::default();
        let (pl, pn) = (
            RigPlant::new(&lin, &act, 500.0).unwrap(),
            RigPlant::new(&v, &act, 500.0).unwrap(),
        );
        assert!(!pl.is_nonlinear() && pn.is_nonlinear());
        let drive: Vec<Vec<f64>> = (0..4)
            .map(|i| {
                (0..1500)
                    .map(|k| 0.01 * (0.03 * k as f64 + i as f64).sin())
                    .collect()
            })
            .collect();
        let (a, b) = (pl.play(&drive).unwrap(), pn.play(&drive).unwrap());
        assert_eq!(a, b);
    }

    /// Relative r.m.s. errors of the non-linear and of the linear plant against a committed
    /// SciPy solution at `rate`: (worst spindle acceleration, worst body channel, best
    /// linear-plant channel).
    fn non_linear_errors(text: &str, rate: f64) -> (f64, f64, f64) {
        let col = csv_columns(text);
        let drive: Vec<Vec<f64>> = (1..5).map(&col).collect();
        let v: VehicleFile =
            toml::from_str(include_str!("../../tests/data/rig_plant_nonlinear.toml")).unwrap();
        let plant = RigPlant::new(&v, &ActuatorParams::default(), rate).unwrap();
        assert!(plant.is_nonlinear());
        let lin = RigPlant::new(&m151(), &ActuatorParams::default(), rate).unwrap();
        let (r, rl) = (plant.play(&drive).unwrap(), lin.play(&drive).unwrap());
        let rel = |a: &[f64], b: &[f64]| {
            let e: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
            let n: f64 = b.iter().map(|y| y * y).sum();
            (e / n).sqrt()
        };
        let body =
            |r: &RigResponse, n: &str| r.body.iter().find(|(m, _)| m == n).unwrap().1.clone();
        let (mut spindle, mut bodyw, mut linear_best) = (0.0_f64, 0.0_f64, f64::INFINITY);
        for i in 0..4 {
            spindle = spindle.max(rel(&r.acceleration[i], &col(5 + i)));
            linear_best = linear_best.min(rel(&rl.acceleration[i], &col(5 + i)));
        }
        for (name, c) in [("bounce", 9), ("pitch", 10), ("roll", 11), ("seat_az", 12)] {
            bodyw = bodyw.max(rel(&body(&r, name), &col(c)));
            linear_best = linear_best.min(rel(&body(&rl, name), &col(c)));
        }
        (spindle, bodyw, linear_best)
    }

    /// The committed SciPy solutions (tests/reference/rig_plant_nonlinear.py: DOP853,
    /// rtol 1e-10, max step 0.2 ms) of the rig equations with progressive springs, engaged
    /// bump stops and asymmetric dampers, for analytic drives sampled at 500 Hz and 1 kHz.
    /// The scheme is second order (the forces are held linear over a step), so the error
    /// falls about fourfold from 500 Hz to 1 kHz.
    #[test]
    fn non_linear_rig_matches_scipy_reference() {
        let (s5, b5, l5) = non_linear_errors(
            include_str!("../../tests/data/rig_plant_nonlinear.csv"),
            500.0,
        );
        let (s1, b1, l1) = non_linear_errors(
            include_str!("../../tests/data/rig_plant_nonlinear_1k.csv"),
            1000.0,
        );
        eprintln!(
            "non-linear rig vs SciPy, relative r.m.s.: 500 Hz spindle {s5:.2e} body {b5:.2e} \
             (linear plant {l5:.2e}); 1 kHz spindle {s1:.2e} body {b1:.2e} (linear {l1:.2e})"
        );
        assert!(s5 < 3e-3 && b5 < 3.5e-4, "500 Hz: {s5} {b5}");
        assert!(s1 < 8e-4 && b1 < 8e-5, "1 kHz: {s1} {b1}");
        // Second order: halving the step cuts the error at least threefold.
        assert!(s1 < s5 / 3.0 && b1 < b5 / 3.0);
        // The reference is genuinely non-linear: the linear plant misses it widely.
        assert!(l5 > 10.0 * s5 && l1 > 10.0 * s1, "linear {l5} {l1}");
    }
}
