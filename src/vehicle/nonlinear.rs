//! Non-linear corners in rig mode: progressive springs, bump stops and asymmetric dampers.
//!
//! # Corner law
//! With the extension `δ = gᵀq − u` (m, from static equilibrium) and its rate `δ̇`, corner i
//! pushes the body up with
//!
//! ```text
//!   F = −k δ − c δ̇ + f(δ, δ̇),
//!   f = −k₃ δ³                                  (spring_cubic k₃ ≥ 0, N/m³)
//!       + k_b · max(0, −δ − d_b)                (bump stop: rate k_b, clearance d_b in compression)
//!       − (c_r − c) · max(δ̇, 0)                 (rebound rate c_r in extension, bump rate c)
//! ```
//!
//! so that `f ≡ 0` — the linear model — when `k₃ = 0`, `k_b = 0` (or the stop is never
//! reached) and `c_r = c`.
//!
//! # Integrator
//! The non-linear force enters as an extra generalised force `Q(t) = Σ g_i f_i` on top of the
//! exact linear discretisation of [`super::model`] (an exponential integrator):
//!
//! ```text
//!   x[k+1] = Φ x[k] + Σ W_tap u[k+o]  +  (Γ₀ − Γ₁) Q[k] + Γ₁ Q[k+1],
//!   Γ_j = ∫₀¹ e^{Ah(1−σ)} [0; M⁻¹] h σʲ dσ,
//! ```
//!
//! i.e. Q linear in time over the step, with `Q[k+1]` from a predictor (Q constant) and two
//! corrector passes. A step across which a bump stop engages or releases, or a damper
//! changes between its bump and rebound rates, adds the exact effect of the kink within the
//! step (`vehicle::kink`: the force's hinge about its linear interpolation, located at the
//! crossing of the switch). When every corner is linear `Q ≡ 0` and the scheme is exactly
//! the linear one (the same `Φ`, `W` and hold). The linear simulator evaluates it in the
//! body's modal basis, this integrator in the physical one, so the two agree to rounding
//! (5e-14 of each channel's peak; the test checks 1e-12).
//!
//! The scheme is second order in h, kinks included, and its error is a smooth function of
//! the parameters. Without the kink correction the error of a kink's step depended on where
//! in the step the kink fell: it was first order there, it did not fall steadily as the
//! rate rose (a stiff stop read 3.1e-4, 2.1e-4, 2.9e-4, 7.6e-5 at 16 to 128 times 500 Hz; now
//! 1.9e-3, 5.0e-4, 1.6e-4, 6.7e-5), and the parameter derivatives of J that the sensitivity
//! study takes by differences wandered by 1–2 % (they now converge steadily, checked against
//! DOP853 differences in `tests/vehicle.rs`). On `tests/data/vehicle_rk_nonlinear.*` (all
//! three non-linearities active, bump stops engaged; test `nonlinear_matches_scipy_reference`)
//! at 500 Hz the relative r.m.s. error against scipy DOP853 is 2.6e-4 to 3.2e-4 on
//! displacements and 5.3e-4 to 5.7e-4 on accelerations, 6.5e-5 to 1.4e-4 at 1 kHz (the
//! linear model is off by 0.56 to 0.70). Those are 1.5 to 2 times the uncorrected step's:
//! over a whole contact the uncorrected kinks' errors largely cancelled the smooth part's
//! (the trapezoidal error of `a·max(0, σ)` integrates to zero over an episode), a
//! cancellation that came with the wandering and that grazing contacts break.
//!
//! The start state is static equilibrium under `u[0]`, solved by Newton's method on
//! `K q − B_k u[0] − Σ g_i f_i(δ_i, 0) = 0`.

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::file::Corner;
use super::kink::KinkCorrection;
use super::model::{self, Channel, RigModel};
use super::{Vehicle, VehicleError};

/// True when the corner's non-linear keys have no effect (absent, zero, or rebound = bump).
pub fn corner_is_linear(c: &Corner) -> bool {
    c.spring_cubic.is_none_or(|v| v == 0.0)
        && c.bumpstop_rate.is_none_or(|v| v == 0.0)
        && c.damper_rebound.is_none_or(|v| v == c.damper)
}

/// The non-linear part `f(δ, δ̇)` of a corner's force on the body (N, up +) at extension
/// `delta` (m) and extension rate `rate` (m/s); see the module docs.
pub fn extra_force(c: &Corner, delta: f64, rate: f64) -> f64 {
    let mut f = 0.0;
    if let Some(k3) = c.spring_cubic {
        f -= k3 * delta * delta * delta;
    }
    if let (Some(kb), Some(db)) = (c.bumpstop_rate, c.bumpstop_clearance) {
        let pen = -delta - db;
        if pen > 0.0 {
            f += kb * pen;
        }
    }
    if let Some(cr) = c.damper_rebound {
        if rate > 0.0 {
            f -= (cr - c.damper) * rate;
        }
    }
    f
}

/// The full force of a corner on the body (N, up +): `−k δ − c δ̇ + f(δ, δ̇)`.
pub fn corner_force(c: &Corner, delta: f64, rate: f64) -> f64 {
    -c.spring * delta - c.damper * rate + extra_force(c, delta, rate)
}

/// ∂f/∂δ at rest (for the equilibrium Newton iteration).
fn extra_stiffness(c: &Corner, delta: f64) -> f64 {
    let mut d = 0.0;
    if let Some(k3) = c.spring_cubic {
        d -= 3.0 * k3 * delta * delta;
    }
    if let (Some(kb), Some(db)) = (c.bumpstop_rate, c.bumpstop_clearance) {
        if -delta - db > 0.0 {
            d -= kb;
        }
    }
    d
}

/// Generalised non-linear force of the corners at extensions and rates `ext` (of
/// [`extensions`]).
fn generalised(corners: &[Corner], g: &[Vector3<f64>], ext: &[(f64, f64)]) -> [f64; 3] {
    let mut q = [0.0; 3];
    for ((c, gi), &(delta, rate)) in corners.iter().zip(g).zip(ext) {
        let f = extra_force(c, delta, rate);
        if f != 0.0 {
            for r in 0..3 {
                q[r] += gi[r] * f;
            }
        }
    }
    q
}

/// The corners' extensions and their rates `(δ_i, δ̇_i)` at state `x` with inputs (u, u̇).
fn extensions(g: &[Vector3<f64>], x: &[f64; 6], (u, ud): (&[f64], &[f64]), out: &mut [(f64, f64)]) {
    for (i, (gi, o)) in g.iter().zip(out.iter_mut()).enumerate() {
        *o = (
            gi[0] * x[0] + gi[1] * x[1] + gi[2] * x[2] - u[i],
            gi[0] * x[3] + gi[1] * x[4] + gi[2] * x[5] - ud[i],
        );
    }
}

/// Static equilibrium of the non-linear model under `u0` (Newton, from the linear solution).
pub fn equilibrium(vehicle: &Vehicle, u0: &[f64]) -> Result<Vector3<f64>, VehicleError> {
    if u0.len() != vehicle.corners().len() || u0.iter().any(|v| !v.is_finite()) {
        return Err(VehicleError::Input(format!(
            "equilibrium needs {} finite spindle displacements, got {}",
            vehicle.corners().len(),
            u0.len()
        )));
    }
    let m = RigModel::new(vehicle);
    let mut q = m.equilibrium(u0)?;
    let corners = vehicle.corners();
    let scale = 1e-12 * (1.0 + u0.iter().fold(0.0_f64, |a, v| a.max(v.abs())));
    for _ in 0..100 {
        let mut r = m.k * q;
        let mut jac: Matrix3<f64> = m.k;
        for (i, c) in corners.iter().enumerate() {
            let gi = m.g[i];
            r[0] -= m.bk[(0, i)] * u0[i];
            r[1] -= m.bk[(1, i)] * u0[i];
            r[2] -= m.bk[(2, i)] * u0[i];
            let delta = gi.dot(&q) - u0[i];
            r -= gi * extra_force(c, delta, 0.0);
            jac -= gi * gi.transpose() * extra_stiffness(c, delta);
        }
        let dq = model::solve_active(&jac, m.active, &r).map_err(|_| {
            VehicleError::Model(
                "static equilibrium of the non-linear corners: the tangent stiffness is \
                 singular at the first sample's inputs (are the spring_cubic and bumpstop_rate \
                 values plausible?)"
                    .into(),
            )
        })?;
        q -= dq;
        if dq.amax() <= scale {
            return Ok(q);
        }
    }
    Err(VehicleError::Model(
        "static equilibrium of the non-linear corners did not converge".into(),
    ))
}

/// Relative r.m.s. difference between a solution and the one at twice the rate (on the
/// record's samples) that [`simulate_resolved`] accepts.
pub const RESOLVED_TOLERANCE: f64 = 1e-3;

/// Largest factor on the record's rate [`simulate_resolved`] tries.
pub const MAX_RATE_FACTOR: usize = 64;

/// Most samples per channel [`simulate_resolved`] simulates at a raised rate.
const MAX_RESOLVED_SAMPLES: usize = 20_000_000;

/// How [`simulate_resolved`] resolved a record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolution {
    /// The rate the result was computed at, as a multiple of the record's (1: the record's).
    pub factor: usize,
    /// The result's largest relative r.m.s. difference over the channels from the solution
    /// at twice its rate: an estimate of its error.
    pub estimated_error: f64,
    /// Whether that estimate is within [`RESOLVED_TOLERANCE`] (else the factor reached
    /// [`MAX_RATE_FACTOR`] or the sample limit).
    pub resolved: bool,
}

/// [`simulate`] with the step checked: the fixed step of the record's interval is first
/// order where a bump stop engages or a damper changes rate, and a stiff stop (a rate a
/// hundred times the spring's) can leave a 500 Hz solution 30 % off. So the record is also
/// simulated at twice the rate — its inputs the same cubic Hermite interpolant the
/// discretisation assumes between samples ([`refined_inputs`]) — and compared on the record's samples; while
/// they differ by more than [`RESOLVED_TOLERANCE`] (relative r.m.s., the worst channel) the
/// rate doubles again, up to [`MAX_RATE_FACTOR`]. The result is the coarsest solution that
/// agrees with its refinement, on the record's samples (so a vehicle the record resolves,
/// and every linear one, gives exactly [`simulate`]'s result).
pub fn simulate_resolved(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
) -> Result<(Vec<Vec<f64>>, Resolution), VehicleError> {
    simulate_resolved_within(vehicle, dt, u, channels, MAX_RATE_FACTOR)
}

/// [`simulate_resolved`] trying factors up to `max_factor` (a power of two, at most
/// [`MAX_RATE_FACTOR`]; e.g. a fit, which runs the model hundreds of times, caps it lower).
pub fn simulate_resolved_within(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
    max_factor: usize,
) -> Result<(Vec<Vec<f64>>, Resolution), VehicleError> {
    let max_factor = max_factor.clamp(1, MAX_RATE_FACTOR);
    let mut prev = simulate(vehicle, dt, u, channels)?;
    let len = u.first().map_or(0, |c| c.len());
    let mut factor = 1;
    let mut estimate = 0.0;
    if vehicle.is_linear() {
        return Ok((
            prev,
            Resolution {
                factor,
                estimated_error: 0.0,
                resolved: true,
            },
        ));
    }
    while 2 * factor <= max_factor && (len - 1) * 2 * factor < MAX_RESOLVED_SAMPLES {
        let finer = 2 * factor;
        let fine = refined_inputs(u, dt, finer);
        let on_record = simulate_refined(vehicle, dt, &fine, channels)?;
        estimate = prev
            .iter()
            .zip(&on_record)
            .map(|(a, b)| relative_rms(a, b))
            .fold(0.0, f64::max);
        if estimate <= RESOLVED_TOLERANCE {
            return Ok((
                prev,
                Resolution {
                    factor,
                    estimated_error: estimate,
                    resolved: true,
                },
            ));
        }
        prev = on_record;
        factor = finer;
    }
    Ok((
        prev,
        Resolution {
            factor,
            estimated_error: estimate,
            resolved: false,
        },
    ))
}

/// A record's inputs at a multiple of its rate, for [`simulate_refined`]: the samples and
/// slopes of the cubic Hermite interpolant the discretisation assumes between the record's
/// samples (its own samples and slopes kept exactly), so that the finer run integrates the
/// same input, only in finer steps.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedInputs {
    factor: usize,
    u: Vec<Vec<f64>>,
    slopes: Vec<Vec<f64>>,
}

impl RefinedInputs {
    /// The factor on the record's rate.
    pub fn factor(&self) -> usize {
        self.factor
    }

    /// The inputs at the finer rate, one vector per corner (m).
    pub fn inputs(&self) -> &[Vec<f64>] {
        &self.u
    }
}

/// The record's inputs `u` (interval `dt`, s) at `factor` (≥ 1) times its rate.
pub fn refined_inputs(u: &[&[f64]], dt: f64, factor: usize) -> RefinedInputs {
    let factor = factor.max(1);
    let (u, slopes) = u.iter().map(|c| refine(c, dt, factor)).unzip();
    RefinedInputs { factor, u, slopes }
}

/// [`simulate`] at [`RefinedInputs::factor`] times the rate of a record of interval `dt`
/// (s), driven by its [`refined_inputs`] `fine`; the result on the record's samples. A
/// vehicle whose corners are linear runs on [`model::Simulator`]'s vectorised path, and then
/// gives the record-rate result to rounding (the exact discretisation of the same input).
pub fn simulate_refined(
    vehicle: &Vehicle,
    dt: f64,
    fine: &RefinedInputs,
    channels: &[Channel],
) -> Result<Vec<Vec<f64>>, VehicleError> {
    let factor = fine.factor;
    let u: Vec<&[f64]> = fine.u.iter().map(Vec::as_slice).collect();
    let m: Vec<&[f64]> = fine.slopes.iter().map(Vec::as_slice).collect();
    let out = model::simulate_with_slopes(vehicle, dt / factor as f64, &u, Some(&m), channels)?;
    if factor == 1 {
        return Ok(out);
    }
    Ok(out
        .iter()
        .map(|c| c.iter().step_by(factor).copied().collect())
        .collect())
}

/// ‖a − b‖ / ‖b‖ (0 when b is zero).
pub(crate) fn relative_rms(a: &[f64], b: &[f64]) -> f64 {
    let (d, n) = a.iter().zip(b).fold((0.0, 0.0), |(d, n), (x, y)| {
        (d + (x - y) * (x - y), n + y * y)
    });
    if n > 0.0 {
        (d / n).sqrt()
    } else {
        0.0
    }
}

/// `x` (samples `dt` apart, s) at `factor` times its rate: the values and slopes (per s) of
/// the cubic Hermite interpolant the discretisation assumes between samples (slopes of
/// [`model::SlopeWeights`]); the original samples and slopes are kept exactly.
fn refine(x: &[f64], dt: f64, factor: usize) -> (Vec<f64>, Vec<f64>) {
    let len = x.len();
    let mut m = vec![0.0; len];
    model::SlopeWeights::new(len).slopes(x, dt, &mut m);
    let c = model::hermite_coefficients(dt);
    let fine = (len - 1) * factor + 1;
    // The basis values and derivatives at the interior fractions s = j / factor, the same
    // for every interval.
    let basis: Vec<([f64; 4], [f64; 4])> = (1..factor)
        .map(|j| {
            let s = j as f64 / factor as f64;
            (
                std::array::from_fn(|i| c[i][0] + s * (c[i][1] + s * (c[i][2] + s * c[i][3]))),
                std::array::from_fn(|i| c[i][1] + s * (2.0 * c[i][2] + s * 3.0 * c[i][3])),
            )
        })
        .collect();
    let (mut out, mut slope) = (Vec::with_capacity(fine), Vec::with_capacity(fine));
    for k in 0..len - 1 {
        let f = [x[k], m[k], x[k + 1], m[k + 1]];
        out.push(x[k]);
        slope.push(m[k]);
        for (bv, bd) in &basis {
            let (mut v, mut d) = (0.0, 0.0);
            for i in 0..4 {
                v += bv[i] * f[i];
                d += bd[i] * f[i];
            }
            out.push(v);
            slope.push(d / dt);
        }
    }
    out.push(x[len - 1]);
    slope.push(m[len - 1]);
    (out, slope)
}

/// Simulates the rig-mode model with non-linear corners (module docs) at interval `dt` (s)
/// driven by `u[corner][k]` (m) from rest at static equilibrium; one vector per channel.
/// For linear corners the result equals [`model::Simulator`]'s exactly.
pub fn simulate(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
) -> Result<Vec<Vec<f64>>, VehicleError> {
    simulate_with_slopes(vehicle, dt, u, None, channels)
}

/// [`simulate`] with the input slopes given (`None`: from the samples, [`model::SlopeWeights`]).
pub(crate) fn simulate_with_slopes(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    slopes: Option<&[&[f64]]>,
    channels: &[Channel],
) -> Result<Vec<Vec<f64>>, VehicleError> {
    let n = vehicle.corners().len();
    let len = u.first().map_or(0, |c| c.len());
    // Reuse the simulator's argument checks.
    model::Simulator::new(vehicle, dt, len, channels, &[])?;
    if u.len() != n || u.iter().any(|c| c.len() != len) {
        return Err(VehicleError::Input(format!(
            "expected {n} spindle input channels of {len} samples"
        )));
    }
    for (c, col) in u.iter().enumerate() {
        if let Some(k) = model::first_non_finite(col) {
            return Err(VehicleError::Input(format!(
                "input u_{} is not finite at sample {k}",
                vehicle.corners()[c].name
            )));
        }
    }
    // Sample-major (u_k, u̇_k) per sample: interval k's features are w[2nk..2n(k+2)].
    let w = model::interleaved_inputs(u, dt, slopes);
    let feat = |k: usize| &w[2 * n * k..2 * n * (k + 1)];
    let m = RigModel::new(vehicle);
    let mut bstep = Vec::new();
    let mut bout = vec![0.0; 3 * (6 + 2 * n)];
    let a = model::base_matrices(&m, dt, &mut bstep, &mut bout)?;
    let mut bq = DMatrix::zeros(6, 3);
    for r in 0..3 {
        bq[(r + 3, r)] = 1.0 / m.mass[r];
    }
    let (_, gam) = model::van_loan(&a, &bq, dt)?;
    // P0 = Γ0 − Γ1 (applied to Q[k]), P1 = Γ1 (applied to Q[k+1]); 6 × 3.
    let p0: [[f64; 3]; 6] =
        std::array::from_fn(|r| std::array::from_fn(|c| gam[0][(r, c)] - gam[1][(r, c)]));
    let p1: [[f64; 3]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| gam[1][(r, c)]));
    let u0: Vec<f64> = u.iter().map(|c| c[0]).collect();
    let q0 = if vehicle.is_linear() {
        m.equilibrium(&u0)?
    } else {
        equilibrium(vehicle, &u0)?
    };
    let mut x = [q0[0], q0[1], q0[2], 0.0, 0.0, 0.0];
    let corners = vehicle.corners();
    let mut out = vec![vec![0.0; len]; channels.len()];
    let minv: [f64; 3] = std::array::from_fn(|r| 1.0 / m.mass[r]);
    // The corners' extensions at the step's start and (the estimate of) its end.
    let (mut ext0, mut ext1) = (vec![(0.0, 0.0); n], vec![(0.0, 0.0); n]);
    extensions(&m.g, &x, feat(0).split_at(n), &mut ext0);
    let mut qk = generalised(corners, &m.g, &ext0);
    let kinks = KinkCorrection::new(&a, &m.force_columns(), dt, corners);
    let mut kink = [0.0; 6];
    let sel: Vec<([f64; 3], bool)> = channels.iter().map(|ch| selector(ch, &m)).collect();
    for k in 0..len {
        let lin = model::out_mv(&bout, &feat(k)[..n], &feat(k)[n..], &x);
        let qdd: [f64; 3] = std::array::from_fn(|r| lin[r] + minv[r] * qk[r]);
        let qv = [x[0], x[1], x[2]];
        for (ci, &(s, acc)) in sel.iter().enumerate() {
            let v = if acc { &qdd } else { &qv };
            out[ci][k] = s[0] * v[0] + s[1] * v[1] + s[2] * v[2];
        }
        if k + 1 == len {
            break;
        }
        let xl = model::step_mv(&bstep, &w[2 * n * k..2 * n * (k + 2)], &x);
        let (u1, ud1) = feat(k + 1).split_at(n);
        // Predictor: Q constant over the step.
        // Then two corrector passes with Q linear in time; Q is re-evaluated at the result.
        // Each corrector pass also corrects for the kinks the step crosses (at the previous
        // pass's end state; none in the predictor, none needed after the last).
        let mut q1 = qk;
        kink.fill(0.0);
        for pass in 0..3 {
            x = std::array::from_fn(|r| {
                let mut acc = xl[r];
                for c in 0..3 {
                    acc += p0[r][c] * qk[c] + p1[r][c] * q1[c];
                }
                acc + kink[r]
            });
            extensions(&m.g, &x, (u1, ud1), &mut ext1);
            q1 = generalised(corners, &m.g, &ext1);
            if let Some(kc) = kinks.as_ref().filter(|_| pass < 2) {
                kink.fill(0.0);
                kc.add(&ext0, &ext1, &mut kink);
            }
        }
        qk = q1;
        std::mem::swap(&mut ext0, &mut ext1);
    }
    Ok(out)
}

fn selector(ch: &Channel, m: &RigModel) -> ([f64; 3], bool) {
    let sensor = |i: usize| {
        let g = m.sensors.get(i).copied().unwrap_or_else(Vector3::zeros);
        [g[0], g[1], g[2]]
    };
    match *ch {
        Channel::Bounce => ([1.0, 0.0, 0.0], false),
        Channel::Pitch => ([0.0, 1.0, 0.0], false),
        Channel::Roll => ([0.0, 0.0, 1.0], false),
        Channel::BounceAcc => ([1.0, 0.0, 0.0], true),
        Channel::PitchAcc => ([0.0, 1.0, 0.0], true),
        Channel::RollAcc => ([0.0, 0.0, 1.0], true),
        Channel::SensorZ(i) => (sensor(i), false),
        Channel::SensorAz(i) => (sensor(i), true),
    }
}
