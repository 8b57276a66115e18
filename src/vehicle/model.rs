//! The rig-mode ride model: a rigid sprung body on n ≥ 2 corners, driven by the spindle
//! displacements u (what a road simulator's actuators impose), and its exact simulation.
//!
//! # Derivation (ISO 8855 signs, as in `CONTRACT.md`)
//!
//! Generalised coordinates `q = (z, θ, φ)`: bounce of the CG (m, up +), pitch (rad, positive
//! nose-down, rotation about +y) and roll (rad, positive right-side-down, rotation about +x),
//! all deviations from static equilibrium, small angles. A body point at `(a, b)` relative to
//! the CG moves vertically by `z − a θ + b φ = gᵀ q` with `g = (1, −a, b)`.
//!
//! Corner i sits at `(a_i, b_i) = (x_i − cg_x, y_i − cg_y)`; its suspension extension is
//! `δ_i = g_iᵀ q − u_i` and it pushes the body up with `F_i = −k_i δ_i − c_i δ̇_i` (spring rate
//! `k_i`, damper rate `c_i`, both at the spindle). By virtual work `δW = Σ F_i g_iᵀ δq`, the
//! generalised force is `Q = Σ g_i F_i`: the vertical sum; a pitch moment `−Σ a_i F_i` (an
//! upward force ahead of the CG lifts the nose: negative pitch); a roll moment `Σ b_i F_i` (an
//! upward force on the left lifts the left: positive roll). With `M = diag(m, I_yy, I_xx)`
//! (principal axes; products of inertia neglected) and gravity balanced at equilibrium:
//!
//! ```text
//!   M q̈ + C q̇ + K q = B_k u + B_c u̇,
//!   K = Σ k_i g_i g_iᵀ,  C = Σ c_i g_i g_iᵀ,  B_k = [k_1 g_1 … k_n g_n],  B_c = [c_1 g_1 … c_n g_n].
//! ```
//!
//! In state form `x = (q, q̇)`: `ẋ = A x + B u + E u̇` with `A = [0 I; −M⁻¹K −M⁻¹C]`,
//! `B = [0; M⁻¹B_k]`, `E = [0; M⁻¹B_c]`.
//!
//! **Outputs** (`CONTRACT.md` §2): displacements `sᵀ q` and accelerations `sᵀ q̈` with
//! `q̈ = M⁻¹(−K q − C q̇ + B_k u + B_c u̇)` evaluated at the sample (the feed-through of u and
//! u̇), `s = e_z, e_θ, e_φ` at the CG and `s = g(sensor)` at a sensor. `u̇` at a sample is the
//! slope of the input reconstruction there (below): the sixth-order central difference, the
//! derivative of the degree-6 interpolant through the 7 samples nearest at the first and last
//! three samples.
//!
//! **Start state**: rest at static equilibrium under the first sample, `K q₀ = B_k u[0]`,
//! `q̇₀ = 0` (for `u[0] = 0`, the origin).
//!
//! **Degenerate geometries**: when every corner has `a_i = 0` (or `b_i = 0`) the pitch (roll)
//! degree of freedom is neither stiffened nor excited (e.g. a two-corner half car on the
//! centre line): it stays at 0 and is excluded from the equilibrium solve. Any other
//! geometry whose stiffness matrix is singular (corners on one line off the CG) is rejected
//! when the vehicle is read.
//!
//! # Discretisation
//!
//! The input enters only through the generalised force `F(t) = B_k u(t) + B_c u̇(t)`. Between
//! samples k and k + 1, u is the cubic Hermite interpolant of the samples and the slopes
//! `u̇_k`, `u̇_{k+1}` (sixth-order central differences, so the
//! reconstruction uses u[k−3 ..= k+4]) and u̇ its exact derivative, so `F` is a cubic in
//! `σ = (t − t_k)/h` with coefficients linear in the features `(u_k, u̇_k, u_{k+1}, u̇_{k+1})`;
//! the state is propagated exactly (Van Loan block exponential of size 6 + 12, independent of
//! the corner count): `x[k+1] = Φ x[k] + W (u_k, u̇_k, u_{k+1}, u̇_{k+1})` — a 6×6 recursion
//! plus four taps per corner, every interval alike (the ends only change the slopes'
//! stencils). A naive finite difference of u would delay u̇ by half a sample and bias every
//! damper estimate by several tenths of a percent at 500 Hz; a first-order hold
//! mis-represents band-limited inputs by `0.125 (2π f/fs)²`. For a sine the reconstruction's
//! largest error is about `0.0026 (2π f/fs)⁴` of the amplitude on u and `0.013 (2π f/fs)⁴` on
//! u̇ (as good as a not-a-knot spline's, and 8–10 times smaller than the 4-point Lagrange
//! cubic's `0.022` and `0.12` that this model used before): 4e-4 and 2e-3 for 20 Hz at
//! 200 Hz.
//!
//! **Measured accuracy** against scipy DOP853 (rtol 1e-11) on analytic sums of sines up to
//! 19.7 Hz sampled at 500 Hz (`tests/reference/vehicle_rk.py`, test
//! `linear_model_matches_scipy_reference`): relative r.m.s. error 1.3e-8 to 2.4e-8 on
//! bounce, pitch, roll and the sensor displacement, 2.1e-7 to 6.9e-7 on the accelerations
//! (whose feed-through uses u̇ at the samples); on every third sample (166.7 Hz) 1.1e-6 to
//! 2.1e-6 and 1.5e-4 to 6.1e-4 (the Lagrange cubic: 1.4e-7 to 2.6e-7 and 1.9e-5 to 7.5e-5 at
//! 500 Hz, up to 4.5e-3 at 166.7 Hz). The same model fed with a naive backward difference of
//! u as the damper velocity is off by 7.7e-3 on bounce (test
//! `simulator_agrees_with_generic_cubic_hold_and_beats_naive_difference`, which also checks
//! the simulator against the generic [`crate::signal::lti::CubicHold`] on the same input) —
//! a half-sample phase lag of the damper force that a fit would absorb into biased damper
//! rates.
//!
//! Forward sensitivities ([`super::sensitivity`]) use the augmented block-triangular system
//! `ṡ_p = A s_p + A_p x + B_p u + E_p u̇` discretised the same way.

use nalgebra::{DMatrix, Matrix3, Vector3};
use rayon::prelude::*;

use super::file::{Corner, VehicleFile};
use super::kernels::{self, madd, Isa};
use super::params::ParamId;
use super::sensitivity::{self, GroupDerivative};
use super::{Vehicle, VehicleError};

/// A response channel of `CONTRACT.md` §2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Channel {
    /// `bounce`: CG vertical displacement, m.
    Bounce,
    /// `pitch`: rad, nose-down +.
    Pitch,
    /// `roll`: rad, right-side-down +.
    Roll,
    /// `bounce_acc`: m/s².
    BounceAcc,
    /// `pitch_acc`: rad/s².
    PitchAcc,
    /// `roll_acc`: rad/s².
    RollAcc,
    /// `<sensor>_z`: vertical displacement of sensor i (file order), m.
    SensorZ(usize),
    /// `<sensor>_az`: vertical acceleration of sensor i, m/s².
    SensorAz(usize),
}

impl Channel {
    /// Every channel of the vehicle: the six CG channels, then `_z`, `_az` per sensor.
    pub fn all(vehicle: &Vehicle) -> Vec<Channel> {
        let mut out = vec![
            Self::Bounce,
            Self::Pitch,
            Self::Roll,
            Self::BounceAcc,
            Self::PitchAcc,
            Self::RollAcc,
        ];
        for i in 0..vehicle.sensors().len() {
            out.push(Self::SensorZ(i));
            out.push(Self::SensorAz(i));
        }
        out
    }

    /// The column name (`bounce`, …, `seat_az`).
    pub fn name(&self, vehicle: &Vehicle) -> String {
        let sensor = |i: usize| vehicle.sensors().get(i).map_or("?", |s| s.name.as_str());
        match self {
            Self::Bounce => "bounce".into(),
            Self::Pitch => "pitch".into(),
            Self::Roll => "roll".into(),
            Self::BounceAcc => "bounce_acc".into(),
            Self::PitchAcc => "pitch_acc".into(),
            Self::RollAcc => "roll_acc".into(),
            Self::SensorZ(i) => format!("{}_z", sensor(*i)),
            Self::SensorAz(i) => format!("{}_az", sensor(*i)),
        }
    }

    /// Parses a column name for this vehicle.
    pub fn parse(name: &str, vehicle: &Vehicle) -> Result<Channel, VehicleError> {
        Self::all(vehicle)
            .into_iter()
            .find(|c| c.name(vehicle) == name)
            .ok_or_else(|| VehicleError::Channel {
                name: name.to_string(),
                expected: Self::all(vehicle)
                    .iter()
                    .map(|c| c.name(vehicle))
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Parses a comma-separated list (e.g. `--channels bounce,seat_az`); empty items are
    /// skipped; duplicates are an error.
    pub fn parse_list(list: &str, vehicle: &Vehicle) -> Result<Vec<Channel>, VehicleError> {
        let mut out: Vec<Channel> = Vec::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let c = Self::parse(item, vehicle)?;
            if out.contains(&c) {
                return Err(VehicleError::Input(format!(
                    "channel `{item}` is listed twice"
                )));
            }
            out.push(c);
        }
        if out.is_empty() {
            return Err(VehicleError::Input("the channel list is empty".into()));
        }
        Ok(out)
    }

    /// True for the acceleration channels.
    pub fn is_acceleration(&self) -> bool {
        matches!(
            self,
            Self::BounceAcc | Self::PitchAcc | Self::RollAcc | Self::SensorAz(_)
        )
    }

    /// Unit of the channel (for labels).
    pub fn unit(&self) -> &'static str {
        match self {
            Self::Bounce | Self::SensorZ(_) => "m",
            Self::Pitch | Self::Roll => "rad",
            Self::BounceAcc | Self::SensorAz(_) => "m/s²",
            Self::PitchAcc | Self::RollAcc => "rad/s²",
        }
    }
}

/// The assembled linear rig-mode model of a vehicle (see the module docs for the maths).
#[derive(Debug, Clone, PartialEq)]
pub struct RigModel {
    /// Diagonal of M: (m, I_yy, I_xx) in kg, kg m², kg m².
    pub mass: [f64; 3],
    /// Stiffness K (N/m, N/rad, N m/rad).
    pub k: Matrix3<f64>,
    /// Damping C.
    pub c: Matrix3<f64>,
    /// B_k (3 × corners): k_i g_i.
    pub bk: DMatrix<f64>,
    /// B_c (3 × corners): c_i g_i.
    pub bc: DMatrix<f64>,
    /// Geometry vectors g_i = (1, −a_i, b_i) of the corners.
    pub g: Vec<Vector3<f64>>,
    /// Geometry vectors of the sensors.
    pub sensors: Vec<Vector3<f64>>,
    /// Degrees of freedom (bounce, pitch, roll) that the corners stiffen (see module docs).
    pub active: [bool; 3],
}

impl RigModel {
    /// Assembles the model from the vehicle's current values.
    pub fn new(vehicle: &Vehicle) -> Self {
        Self::from_file(vehicle.file())
    }

    fn from_file(f: &VehicleFile) -> Self {
        let b = &f.body;
        let n = f.corners.len();
        let geo = |x: f64, y: f64| Vector3::new(1.0, -(x - b.cg_x), y - b.cg_y);
        let g: Vec<Vector3<f64>> = f.corners.iter().map(|c| geo(c.x, c.y)).collect();
        let mut k = Matrix3::zeros();
        let mut c = Matrix3::zeros();
        let mut bk = DMatrix::zeros(3, n);
        let mut bc = DMatrix::zeros(3, n);
        for (i, (corner, gi)) in f.corners.iter().zip(&g).enumerate() {
            k += gi * gi.transpose() * corner.spring;
            c += gi * gi.transpose() * corner.damper;
            for r in 0..3 {
                bk[(r, i)] = corner.spring * gi[r];
                bc[(r, i)] = corner.damper * gi[r];
            }
        }
        let active = [
            true,
            g.iter().any(|gi| gi[1] != 0.0),
            g.iter().any(|gi| gi[2] != 0.0),
        ];
        Self {
            mass: [b.mass, b.iyy, b.ixx],
            k,
            c,
            bk,
            bc,
            g,
            sensors: f.sensors.iter().map(|s| geo(s.x, s.y)).collect(),
            active,
        }
    }

    /// Number of corners (inputs).
    pub fn corners(&self) -> usize {
        self.g.len()
    }

    /// The continuous-time state space `(A, B, E)` of `ẋ = A x + B u + E u̇`, x = (q, q̇).
    pub fn state_space(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let n = self.corners();
        let mut a = DMatrix::zeros(6, 6);
        let mut b = DMatrix::zeros(6, n);
        let mut e = DMatrix::zeros(6, n);
        for r in 0..3 {
            a[(r, r + 3)] = 1.0;
            let mi = 1.0 / self.mass[r];
            for c in 0..3 {
                a[(r + 3, c)] = -self.k[(r, c)] * mi;
                a[(r + 3, c + 3)] = -self.c[(r, c)] * mi;
            }
            for c in 0..n {
                b[(r + 3, c)] = self.bk[(r, c)] * mi;
                e[(r + 3, c)] = self.bc[(r, c)] * mi;
            }
        }
        (a, b, e)
    }

    /// The columns `[0; M⁻¹ g_i]` (6 × corners) through which a force `f_i` (N) between
    /// corner i's spindle and the body enters `ẋ = A x + …` (the non-linear corner forces).
    pub(crate) fn force_columns(&self) -> DMatrix<f64> {
        DMatrix::from_fn(6, self.corners(), |r, i| {
            if r < 3 {
                0.0
            } else {
                self.g[i][r - 3] / self.mass[r - 3]
            }
        })
    }

    /// The frequency of the fastest body mode, Hz: the largest |λ| of the state matrix A
    /// over 2π (for an underdamped mode its undamped natural frequency).
    pub fn highest_mode_hz(&self) -> f64 {
        let (a, _, _) = self.state_space();
        a.complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
            / std::f64::consts::TAU
    }

    /// Static equilibrium `q₀` (bounce m, pitch rad, roll rad) under constant spindle
    /// displacements `u0` (m, corner order): `K q₀ = B_k u0` on the active degrees of freedom.
    pub fn equilibrium(&self, u0: &[f64]) -> Result<Vector3<f64>, VehicleError> {
        if u0.len() != self.corners() {
            return Err(VehicleError::Input(format!(
                "equilibrium needs {} spindle displacements, got {}",
                self.corners(),
                u0.len()
            )));
        }
        let mut rhs = Vector3::zeros();
        for (i, &ui) in u0.iter().enumerate().take(self.corners()) {
            for r in 0..3 {
                rhs[r] += self.bk[(r, i)] * ui;
            }
        }
        solve_active(&self.k, self.active, &rhs)
    }
}

/// Solves `K q = rhs` on the active degrees of freedom (others 0).
pub(crate) fn solve_active(
    k: &Matrix3<f64>,
    active: [bool; 3],
    rhs: &Vector3<f64>,
) -> Result<Vector3<f64>, VehicleError> {
    let idx: Vec<usize> = (0..3).filter(|&i| active[i]).collect();
    let m = idx.len();
    let sub = DMatrix::from_fn(m, m, |r, c| k[(idx[r], idx[c])]);
    let b = DMatrix::from_fn(m, 1, |r, _| rhs[idx[r]]);
    let sol = sub
        .cholesky()
        .map(|ch| ch.solve(&b))
        .ok_or_else(|| VehicleError::Model("the stiffness matrix is singular".into()))?;
    let mut out = Vector3::zeros();
    for (r, &i) in idx.iter().enumerate() {
        out[i] = sol[(r, 0)];
    }
    Ok(out)
}

/// Checks that the corners support the body: the stiffness on the active degrees of freedom
/// must be positive definite (scaled to unit diagonal, smallest eigenvalue > 1e-9). When the
/// geometry itself supports the body (all rates equal) but the file's rates do not, the
/// rates are named instead: their spread makes the stiffness numerically singular.
pub(crate) fn check_support(file: &VehicleFile) -> Result<(), String> {
    if supported(file) {
        return Ok(());
    }
    let mut even = file.clone();
    for c in &mut even.corners {
        c.spring = 1.0;
    }
    if !supported(&even) {
        return Err(
            "the corners do not support the body (they lie on one line that does not pass \
             through the CG, so the body could rotate freely about it)"
                .into(),
        );
    }
    let by_rate = |a: &&Corner, b: &&Corner| a.spring.total_cmp(&b.spring);
    let (lo, hi) = match (
        file.corners.iter().min_by(by_rate),
        file.corners.iter().max_by(by_rate),
    ) {
        (Some(lo), Some(hi)) => (lo, hi),
        _ => return Err("the vehicle has no corners".into()),
    };
    Err(format!(
        "the spring rates span too wide a range (corner.{}.spring = {} to corner.{}.spring = \
         {}): the stiffness matrix is numerically singular",
        lo.name, lo.spring, hi.name, hi.spring
    ))
}

/// Whether the stiffness of `file` on its active degrees of freedom is positive definite
/// (scaled to unit diagonal, smallest eigenvalue > 1e-9).
fn supported(file: &VehicleFile) -> bool {
    let m = RigModel::from_file(file);
    let idx: Vec<usize> = (0..3).filter(|&i| m.active[i]).collect();
    let d: Vec<f64> = idx.iter().map(|&i| m.k[(i, i)].sqrt()).collect();
    let sub = DMatrix::from_fn(idx.len(), idx.len(), |r, c| {
        m.k[(idx[r], idx[c])] / (d[r] * d[c])
    });
    sub.iter().all(|v| v.is_finite()) && sub.symmetric_eigenvalues().iter().all(|&l| l > 1e-9)
}

/// The 1-norm ‖A‖₁ of a matrix: its largest column sum of magnitudes.
pub(crate) fn norm1(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// The Van Loan integrals of `ẋ = A x + G f(σ)` with `f` a cubic in σ = (t − t_k)/h:
/// returns `Φ = e^{Ah}` and `Γ_j = ∫₀¹ e^{Ah(1−σ)} G h σʲ dσ`, j = 0..3.
///
/// Evaluated by scaling and squaring: at `h' = h / 2^s` with `‖A h'‖₁ ≤ 1/2` the Taylor
/// series `Φ = Σ (Ah')^m / m!`, `Γ_j = Σ (Ah')^m G h' j! / (m + j + 1)!` converge to
/// rounding in at most 24 terms; then `s` doublings of the interval,
/// `Φ(2h) = Φ(h)²` and `Γ_j(2h) = 2^{−j} [Φ(h) Γ_j(h) + Σ_{i≤j} C(j,i) Γ_i(h)]` (the two
/// halves of the interval); each doubling adds rounding, about 1e-8 relative after the 32
/// of a system as stiff as ‖A h‖₁ = 1e9. This is the block-exponential of Van Loan (1978) without
/// forming the (n + 4r)-square block matrix; test `van_loan_matches_the_block_exponential`
/// checks it against nalgebra's Padé exponential of that matrix.
pub(crate) fn van_loan(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    h: f64,
) -> Result<(DMatrix<f64>, [DMatrix<f64>; 4]), VehicleError> {
    let n = a.nrows();
    if a.iter().chain(g.iter()).any(|v| !v.is_finite()) || !h.is_finite() {
        return Err(VehicleError::Model("non-finite model matrices".into()));
    }
    let norm1 = norm1(a) * h;
    let mut s = 0u32;
    while norm1 / 2f64.powi(s as i32) > 0.5 && s < 1000 {
        s += 1;
    }
    let hs = h / 2f64.powi(s as i32);
    let ah = a * hs;
    // Taylor terms: T_m = (Ah)^m; Φ = Σ T_m / m!, Γ_j = Σ T_m G h j!/(m+j+1)!.
    let gh = g * hs;
    let mut phi = DMatrix::identity(n, n);
    let fact = [1.0, 1.0, 2.0, 6.0];
    let mut gam: [DMatrix<f64>; 4] =
        std::array::from_fn(|j| &gh / ((1..=j + 1).product::<usize>() as f64) * fact[j]);
    let mut term = DMatrix::identity(n, n); // (Ah)^m / m!
    let mut tg = gh.clone(); // (Ah)^m G h
    let mut mfact = 1.0; // m!
    for m in 1..=30usize {
        term = &ah * &term / m as f64;
        tg = &ah * &tg;
        mfact *= m as f64;
        phi += &term;
        let mut small = term.amax() <= 1e-18 * phi.amax();
        for (j, gj) in gam.iter_mut().enumerate() {
            // j! / (m + j + 1)!
            let c = fact[j] / ((m + 1..=m + j + 1).map(|x| x as f64).product::<f64>() * mfact);
            let add = &tg * c;
            small &= add.amax() <= 1e-18 * gj.amax().max(f64::MIN_POSITIVE);
            *gj += add;
        }
        if small {
            break;
        }
    }
    for _ in 0..s {
        let binom = [
            [1.0, 0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0, 0.0],
            [1.0, 2.0, 1.0, 0.0],
            [1.0, 3.0, 3.0, 1.0],
        ];
        let next: [DMatrix<f64>; 4] = std::array::from_fn(|j| {
            let mut acc = &phi * &gam[j];
            for (i, gi) in gam.iter().enumerate().take(j + 1) {
                acc += gi * binom[j][i];
            }
            acc / f64::from(1u32 << j)
        });
        gam = next;
        phi = &phi * &phi;
    }
    if phi
        .iter()
        .chain(gam.iter().flat_map(|m| m.iter()))
        .any(|v| !v.is_finite())
    {
        return Err(VehicleError::Model(
            "matrix exponential overflowed (model too fast for the sample rate)".into(),
        ));
    }
    Ok((phi, gam))
}

/// The reference evaluation of [`van_loan`]: nalgebra's Padé exponential of the
/// (n + 4r)-square Van Loan block matrix.
#[cfg(test)]
pub(crate) fn van_loan_block(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    h: f64,
) -> (DMatrix<f64>, [DMatrix<f64>; 4]) {
    let n = a.nrows();
    let r = g.ncols();
    let size = n + 4 * r;
    let mut big = DMatrix::zeros(size, size);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    big.view_mut((0, n), (n, r)).copy_from(&(g * h));
    for blk in 0..3 {
        for i in 0..r {
            big[(n + blk * r + i, n + (blk + 1) * r + i)] = 1.0;
        }
    }
    let ex = big.exp();
    let fact = [1.0, 1.0, 2.0, 6.0];
    let phi = ex.view((0, 0), (n, n)).into_owned();
    let gam = std::array::from_fn(|j| ex.view((0, n + j * r), (n, r)).into_owned() * fact[j]);
    (phi, gam)
}

/// The cubic Hermite basis of an interval of length `h` (s) in σ = (t − t_k)/h, for the
/// features `(u_k, u̇_k, u_{k+1}, u̇_{k+1})` (u̇ in u/s): `u(σ) = Σ_f c[f][j] σʲ · feature_f`.
pub(crate) fn hermite_coefficients(h: f64) -> [[f64; 4]; 4] {
    [
        [1.0, 0.0, -3.0, 2.0],
        [0.0, h, -2.0 * h, h],
        [0.0, 0.0, 3.0, -2.0],
        [0.0, 0.0, -h, h],
    ]
}

/// Tap weights of an interval for force inputs `F = fk u + fc u̇` (`fk`, `fc`: r × n), with
/// u the cubic Hermite interpolant of the features `(u_k, u̇_k, u_{k+1}, u̇_{k+1})` and u̇ its
/// derivative; flattened row-major as rows × (4 n) with column `tap * n + corner` (taps in
/// that feature order), rows `rows`.
pub(crate) fn tap_weights(
    gam: &[DMatrix<f64>; 4],
    fk: &DMatrix<f64>,
    fc: &DMatrix<f64>,
    h: f64,
    rows: std::ops::Range<usize>,
) -> Vec<f64> {
    let n = fk.ncols();
    let nr = rows.len();
    let l = hermite_coefficients(h);
    let mut flat = vec![0.0; nr * 4 * n];
    for tap in 0..4 {
        let mut w = DMatrix::zeros(gam[0].nrows(), n);
        for j in 0..4 {
            let ck = l[tap][j];
            let cc = if j < 3 {
                (j + 1) as f64 * l[tap][j + 1] / h
            } else {
                0.0
            };
            w += &gam[j] * (fk * ck + fc * cc);
        }
        for (ri, r) in rows.clone().enumerate() {
            for c in 0..n {
                flat[ri * 4 * n + tap * n + c] = w[(r, c)];
            }
        }
    }
    flat
}

/// Samples in a slope stencil: the derivative at the sample of the degree-6 interpolant
/// through the 7 samples around it.
const SLOPE_POINTS: usize = 7;

/// The sixth-order central difference `(−u[k−3] + 9u[k−2] − 45u[k−1] + 45u[k+1] − 9u[k+2] +
/// u[k+3]) / 60` (times 1/h): the slope of the degree-6 interpolant through u[k−3..=k+3] at
/// its middle sample.
const CENTRAL_SLOPE: [f64; 6] = [
    -1.0 / 60.0,
    9.0 / 60.0,
    -45.0 / 60.0,
    45.0 / 60.0,
    -9.0 / 60.0,
    1.0 / 60.0,
];

/// The input slopes u̇ at the samples that the hold interpolates (see the module docs): at
/// every sample the derivative of the degree-6 Lagrange interpolant through the 7 samples
/// nearest to it — the sixth-order central difference inside ([`CENTRAL_SLOPE`]), the window
/// shifted inwards at the first and last three samples (the whole record when it is shorter
/// than 7 samples).
#[derive(Debug, Clone)]
pub(crate) struct SlopeWeights {
    len: usize,
    /// `(k, window start, weights)` of the samples whose window is not centred.
    ends: Vec<(usize, usize, [f64; SLOPE_POINTS])>,
}

impl SlopeWeights {
    /// Weights for records of `len` ≥ 2 samples.
    pub(crate) fn new(len: usize) -> Self {
        let w = SLOPE_POINTS.min(len);
        let centred = |k: usize| w == SLOPE_POINTS && k >= 3 && k + 3 < len;
        let ends = (0..len)
            .filter(|&k| !centred(k))
            .map(|k| {
                let start = k.saturating_sub(3).min(len - w);
                (k, start, node_derivative(w, k - start))
            })
            .collect();
        Self { len, ends }
    }

    /// `given` when there is one (slopes from elsewhere, e.g. a coarser record's
    /// interpolant), else [`SlopeWeights::slopes`], into `out`.
    pub(crate) fn slopes_or_given(
        &self,
        u: &[f64],
        dt: f64,
        given: Option<&[f64]>,
        out: &mut [f64],
    ) {
        match given {
            Some(m) => out.copy_from_slice(m),
            None => self.slopes(u, dt, out),
        }
    }

    /// `out[k]` = u̇ at sample k of `u` (`len` samples at interval `dt`, s), in u's unit per s.
    pub(crate) fn slopes(&self, u: &[f64], dt: f64, out: &mut [f64]) {
        let len = self.len;
        let inv = 1.0 / dt;
        if len >= SLOPE_POINTS {
            // Antisymmetric: three differences, weights scaled by 1/dt (plain arithmetic,
            // left to right, so every path that calls this rounds alike).
            let w = [
                CENTRAL_SLOPE[3] * inv,
                CENTRAL_SLOPE[4] * inv,
                CENTRAL_SLOPE[5] * inv,
            ];
            central_slopes(&w, u, &mut out[3..len - 3]);
        }
        for (k, start, wt) in &self.ends {
            let mut acc = 0.0;
            for (i, wi) in wt.iter().enumerate().take(SLOPE_POINTS.min(len)) {
                acc += wi * u[start + i];
            }
            out[*k] = acc * inv;
        }
    }
}

/// `dst[i] = w₀ (u[i+4] − u[i+2]) + w₁ (u[i+5] − u[i+1]) + w₂ (u[i+6] − u[i])` for every `i` of
/// `dst` (`u` holds `dst.len() + 6` values): with 256-bit vectors when the CPU has AVX2. The
/// arithmetic has no multiply–add, so every instruction set rounds it alike.
#[inline]
fn central_slopes(w: &[f64; 3], u: &[f64], dst: &mut [f64]) {
    #[inline(always)]
    fn go(w: &[f64; 3], u: &[f64], dst: &mut [f64]) {
        let cnt = dst.len();
        let (a, b, c) = (&u[0..cnt], &u[1..cnt + 1], &u[2..cnt + 2]);
        let (d, e, f) = (&u[4..cnt + 4], &u[5..cnt + 5], &u[6..cnt + 6]);
        for i in 0..cnt {
            dst[i] = w[0] * (d[i] - c[i]) + w[1] * (e[i] - b[i]) + w[2] * (f[i] - a[i]);
        }
    }
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn go_avx2(w: &[f64; 3], u: &[f64], dst: &mut [f64]) {
        go(w, u, dst)
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        return unsafe { go_avx2(w, u, dst) };
    }
    go(w, u, dst)
}

/// The derivative at node `at` of the Lagrange interpolant through the `w` unit-spaced nodes
/// 0..w, as weights on the node values (zero-padded to [`SLOPE_POINTS`]).
fn node_derivative(w: usize, at: usize) -> [f64; SLOPE_POINTS] {
    let mut out = [0.0; SLOPE_POINTS];
    let x = |i: usize| i as f64;
    for (i, o) in out.iter_mut().enumerate().take(w) {
        *o = if i == at {
            (0..w)
                .filter(|&m| m != i)
                .map(|m| 1.0 / (x(i) - x(m)))
                .sum()
        } else {
            let num: f64 = (0..w)
                .filter(|&m| m != i && m != at)
                .map(|m| x(at) - x(m))
                .product();
            let den: f64 = (0..w).filter(|&m| m != i).map(|m| x(i) - x(m)).product();
            num / den
        };
    }
    out
}

/// The inputs and their slopes sample-major, `w[k·2n + c] = u[c][k]` and `w[k·2n + n + c] =
/// u̇[c][k]`, so that interval k's features (u_k, u̇_k, u_{k+1}, u̇_{k+1}) are the contiguous
/// `w[2nk .. 2n(k + 2)]` (for the per-sample paths, [`step_mv`] and [`out_mv`]).
/// `slopes`, when given, replace the ones from the samples (one per corner and sample).
pub(crate) fn interleaved_inputs(u: &[&[f64]], dt: f64, slopes: Option<&[&[f64]]>) -> Vec<f64> {
    let n = u.len();
    let len = u.first().map_or(0, |c| c.len());
    let sw = SlopeWeights::new(len);
    let mut slope = vec![0.0; len];
    let mut w = vec![0.0; 2 * n * len];
    for (c, col) in u.iter().enumerate() {
        sw.slopes_or_given(col, dt, slopes.map(|m| m[c]), &mut slope);
        for k in 0..len {
            w[k * 2 * n + c] = col[k];
            w[k * 2 * n + n + c] = slope[k];
        }
    }
    w
}

/// Whether the simulation kernels use fused multiply–add with 256-bit vectors (AVX2 + FMA,
/// detected at run time on x86-64; never on other targets). Results differ from the plain
/// kernels in the last bits only; on one machine every path uses the same kernels, so its
/// results are repeatable bit for bit.
#[inline]
pub(crate) fn fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The index of the first NaN or infinite value of `v`, scanning branch-free blocks (the
/// early-exit `position` does not vectorise and cost a tenth of a simulation). A value is
/// NaN or infinite exactly when its exponent field is all ones, i.e. when adding one unit of
/// the exponent's last bit to that field carries into the sign bit: integer and, add and
/// or, which vectorise (256-bit with AVX2, detected at run time).
pub(crate) fn first_non_finite(v: &[f64]) -> Option<usize> {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    const ONE: u64 = 0x0010_0000_0000_0000;
    #[inline(always)]
    fn any_bad(block: &[f64]) -> bool {
        block
            .iter()
            .fold(0u64, |acc, x| acc | ((x.to_bits() & EXP) + ONE))
            >> 63
            == 1
    }
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn any_bad_avx2(block: &[f64]) -> bool {
        any_bad(block)
    }
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    for (b, block) in v.chunks(1024).enumerate() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only called when AVX2 was detected.
        let bad = if avx2 {
            unsafe { any_bad_avx2(block) }
        } else {
            any_bad(block)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let bad = any_bad(block);
        if bad {
            return block
                .iter()
                .position(|x| !x.is_finite())
                .map(|i| b * 1024 + i);
        }
    }
    None
}

/// The consecutive `N`-element arrays of `m` (a trailing remainder is ignored).
#[inline(always)]
fn arrays<const N: usize>(m: &[f64]) -> impl Iterator<Item = &[f64; N]> {
    m.chunks_exact(N).filter_map(|c| c.try_into().ok())
}

/// `acc += M z` for a column-major 6-row `m` (columns beyond `z` ignored).
#[inline(always)]
fn acc6<const FMA: bool>(acc: &mut [f64; 6], m: &[f64], z: &[f64]) {
    for (col, &zj) in arrays::<6>(m).zip(z) {
        for r in 0..6 {
            acc[r] = madd::<FMA>(col[r], zj, acc[r]);
        }
    }
}

/// `acc += M x` for a column-major 6 × 6 `m`, with two accumulators (even and odd columns)
/// so that the loop-carried dependency chain of a recursion is three multiply-adds long.
#[inline(always)]
fn acc6x6<const FMA: bool>(acc: [f64; 6], m: &[f64], x: &[f64; 6]) -> [f64; 6] {
    let mut a0 = acc;
    let mut a1 = [0.0; 6];
    for (pair, xp) in arrays::<12>(m).zip(x.chunks_exact(2)) {
        for r in 0..6 {
            a0[r] = madd::<FMA>(pair[r], xp[0], a0[r]);
            a1[r] = madd::<FMA>(pair[6 + r], xp[1], a1[r]);
        }
    }
    std::array::from_fn(|r| a0[r] + a1[r])
}

/// The state recursion over a chunk: for `i < steps` stores `x` into `xr[·][i]` and steps
/// `x ← w_i + Φ x` with [`acc6x6`] (`w_i = wr[·][i]`, `phi` column-major 6 × 6, so the
/// per-sample paths agree bit for bit); when `steps` is one short of the rows' length the
/// final state is stored too. Φ is copied into a local array and the rows are cut to one
/// known length, so that the state stays in registers and the loop needs no bounds checks.
#[inline(always)]
fn recurse6<const FMA: bool>(
    phi: &[f64],
    wr: [&[f64]; 6],
    xr: [&mut [f64]; 6],
    steps: usize,
    x: &mut [f64; 6],
) {
    let p: [f64; 36] = std::array::from_fn(|i| phi[i]);
    let [x0r, x1r, x2r, x3r, x4r, x5r] = xr;
    let cnt = x0r.len();
    let steps = steps.min(cnt);
    let (x1r, x2r, x3r, x4r, x5r) = (
        &mut x1r[..cnt],
        &mut x2r[..cnt],
        &mut x3r[..cnt],
        &mut x4r[..cnt],
        &mut x5r[..cnt],
    );
    let [w0, w1, w2, w3, w4, w5] = wr.map(|w| &w[..cnt]);
    let mut s = *x;
    for i in 0..steps {
        x0r[i] = s[0];
        x1r[i] = s[1];
        x2r[i] = s[2];
        x3r[i] = s[3];
        x4r[i] = s[4];
        x5r[i] = s[5];
        let w = [w0[i], w1[i], w2[i], w3[i], w4[i], w5[i]];
        s = acc6x6::<FMA>(w, &p, &s);
    }
    if steps < cnt {
        for (row, v) in [x0r, x1r, x2r, x3r, x4r, x5r].into_iter().zip(s) {
            row[steps] = v;
        }
    }
    *x = s;
}

/// The modal recursion over a chunk, with [`recurse6`]'s conventions: for `i < steps`
/// stores `s` into `sr[r·SS + i]` and steps `s ← M s + f_i` (`f_i = fr[r·FS + i]`, rows
/// `r < 6`), `M` the three 2 × 2 blocks `bl` (row-major); when `steps < cnt` the final state
/// is stored at `i = steps` too. Per block `M s = diag ⊙ s + off ⊙ (s with each pair
/// swapped)`; two samples per turn, `s₂ = M² s + (M f₀ + f₁)` on the serial path (two
/// multiply-adds for two samples) and `s₁ = M s + f₀` beside it.
///
/// With `FMA` (only ever set on CPUs with AVX2 and FMA) this runs
/// [`modal_recurse_avx2`], the same arithmetic with the state in registers.
#[inline(always)]
fn modal_recurse<const FMA: bool, const FS: usize, const SS: usize>(
    bl: &[[f64; 4]; 3],
    fr: &[f64],
    sr: &mut [f64],
    (cnt, steps): (usize, usize),
    state: &mut [f64; 6],
) {
    assert!(cnt <= FS && cnt <= SS && fr.len() >= 5 * FS + cnt && sr.len() >= 5 * SS + cnt);
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: `FMA` is only set on CPUs with AVX2 and FMA (`Isa::Avx2`, `Isa::Avx512`);
        // the lengths are checked above.
        unsafe { modal_recurse_avx2::<FS, SS>(bl, fr, sr, (cnt, steps), state) };
        return;
    }
    modal_recurse_portable::<FMA>(bl, (fr, FS), (sr, SS), (cnt, steps), state);
}

/// The 2 × 2 blocks of `M²`.
fn blocks_squared(bl: &[[f64; 4]; 3]) -> [[f64; 4]; 3] {
    bl.map(|[a, p, q, d]| [a * a + p * q, p * (a + d), q * (a + d), q * p + d * d])
}

/// The portable [`modal_recurse`] (row strides given at run time).
#[inline(always)]
fn modal_recurse_portable<const FMA: bool>(
    bl: &[[f64; 4]; 3],
    (fr, fs): (&[f64], usize),
    (sr, ss): (&mut [f64], usize),
    (cnt, steps): (usize, usize),
    state: &mut [f64; 6],
) {
    let pick = |m: &[[f64; 4]; 3], i: usize, j: usize| {
        [m[0][i], m[0][j], m[1][i], m[1][j], m[2][i], m[2][j]]
    };
    let bl2 = blocks_squared(bl);
    let (diag, off) = (pick(bl, 0, 3), pick(bl, 1, 2));
    let (diag2, off2) = (pick(&bl2, 0, 3), pick(&bl2, 1, 2));
    let mv = |d: &[f64; 6], o: &[f64; 6], x: &[f64; 6], f: &[f64; 6]| -> [f64; 6] {
        let t: [f64; 6] = std::array::from_fn(|r| madd::<FMA>(d[r], x[r], f[r]));
        let sw = [x[1], x[0], x[3], x[2], x[5], x[4]];
        std::array::from_fn(|r| madd::<FMA>(o[r], sw[r], t[r]))
    };
    let steps = steps.min(cnt);
    let f = |i: usize| -> [f64; 6] { std::array::from_fn(|r| fr[r * fs + i]) };
    let mut s = *state;
    let mut i = 0;
    while i + 1 < steps {
        let (f0, f1) = (f(i), f(i + 1));
        let g = mv(&diag, &off, &f0, &f1);
        let s1 = mv(&diag, &off, &s, &f0);
        for r in 0..6 {
            sr[r * ss + i] = s[r];
            sr[r * ss + i + 1] = s1[r];
        }
        s = mv(&diag2, &off2, &s, &g);
        i += 2;
    }
    if i < steps {
        for r in 0..6 {
            sr[r * ss + i] = s[r];
        }
        s = mv(&diag, &off, &s, &f(i));
        i += 1;
    }
    if i < cnt {
        for r in 0..6 {
            sr[r * ss + i] = s[r];
        }
    }
    *state = s;
}

/// [`modal_recurse`] with fused multiply–add and the state in two vector registers
/// (`(s₀, s₁, s₂, s₃)`, `(s₄, s₅)`): the same operations element by element as
/// [`modal_recurse_portable`], so the same result bit for bit. Rows are read and written
/// two samples at a time, at compile-time strides (two pointers and one index in the loop).
///
/// # Safety
/// The CPU must support AVX2 and FMA; `cnt ≤ FS, SS`, `fr` holds `5·FS + cnt` values and
/// `sr` `5·SS + cnt`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn modal_recurse_avx2<const FS: usize, const SS: usize>(
    bl: &[[f64; 4]; 3],
    fr: &[f64],
    sr: &mut [f64],
    (cnt, steps): (usize, usize),
    state: &mut [f64; 6],
) {
    use std::arch::x86_64::*;
    let bl2 = blocks_squared(bl);
    // Lanes (s₀ s₁ s₂ s₃) and (s₄ s₅): diag = (b₀₀, b₁₁, …), off = (b₀₁, b₁₀, …).
    let lanes = |m: &[[f64; 4]; 3], i: usize, j: usize| {
        (
            _mm256_setr_pd(m[0][i], m[0][j], m[1][i], m[1][j]),
            _mm_setr_pd(m[2][i], m[2][j]),
        )
    };
    let (d_lo, d_hi) = lanes(bl, 0, 3);
    let (o_lo, o_hi) = lanes(bl, 1, 2);
    let (d2_lo, d2_hi) = lanes(&bl2, 0, 3);
    let (o2_lo, o2_hi) = lanes(&bl2, 1, 2);
    // M x + f per element: fma(off, swap(x), fma(diag, x, f)), as the portable kernel.
    let mv_lo = |d: __m256d, o: __m256d, x: __m256d, f: __m256d| {
        _mm256_fmadd_pd(o, _mm256_permute_pd::<0b0101>(x), _mm256_fmadd_pd(d, x, f))
    };
    let mv_hi = |d: __m128d, o: __m128d, x: __m128d, f: __m128d| {
        _mm_fmadd_pd(o, _mm_permute_pd::<0b01>(x), _mm_fmadd_pd(d, x, f))
    };
    let steps = steps.min(cnt);
    let (fp, sp) = (fr.as_ptr(), sr.as_mut_ptr());
    let mut lo = _mm256_loadu_pd(state.as_ptr());
    let mut hi = _mm_loadu_pd(state.as_ptr().add(4));
    let mut i = 0;
    while i + 1 < steps {
        // SAFETY (all pointer accesses): r·FS + i + 1 < 5·FS + cnt and likewise for SS.
        let r: [__m128d; 6] = std::array::from_fn(|q| _mm_loadu_pd(fp.add(q * FS + i)));
        let f0_lo = _mm256_set_m128d(_mm_unpacklo_pd(r[2], r[3]), _mm_unpacklo_pd(r[0], r[1]));
        let f1_lo = _mm256_set_m128d(_mm_unpackhi_pd(r[2], r[3]), _mm_unpackhi_pd(r[0], r[1]));
        let (f0_hi, f1_hi) = (_mm_unpacklo_pd(r[4], r[5]), _mm_unpackhi_pd(r[4], r[5]));
        let g_lo = mv_lo(d_lo, o_lo, f0_lo, f1_lo);
        let g_hi = mv_hi(d_hi, o_hi, f0_hi, f1_hi);
        let n1_lo = mv_lo(d_lo, o_lo, lo, f0_lo);
        let n1_hi = mv_hi(d_hi, o_hi, hi, f0_hi);
        // Row r gets (s_r, s₁_r) at samples (i, i + 1).
        let a = _mm256_unpacklo_pd(lo, n1_lo); // (s₀ s₁₀ | s₂ s₁₂)
        let b = _mm256_unpackhi_pd(lo, n1_lo); // (s₁ s₁₁ | s₃ s₁₃)
        _mm_storeu_pd(sp.add(i), _mm256_castpd256_pd128(a));
        _mm_storeu_pd(sp.add(SS + i), _mm256_castpd256_pd128(b));
        _mm_storeu_pd(sp.add(2 * SS + i), _mm256_extractf128_pd::<1>(a));
        _mm_storeu_pd(sp.add(3 * SS + i), _mm256_extractf128_pd::<1>(b));
        _mm_storeu_pd(sp.add(4 * SS + i), _mm_unpacklo_pd(hi, n1_hi));
        _mm_storeu_pd(sp.add(5 * SS + i), _mm_unpackhi_pd(hi, n1_hi));
        lo = mv_lo(d2_lo, o2_lo, lo, g_lo);
        hi = mv_hi(d2_hi, o2_hi, hi, g_hi);
        i += 2;
    }
    _mm256_storeu_pd(state.as_mut_ptr(), lo);
    _mm_storeu_pd(state.as_mut_ptr().add(4), hi);
    // The odd last step, if any, and the final store: the portable kernel from sample i.
    modal_recurse_portable::<true>(
        bl,
        (&fr[i..], FS),
        (&mut sr[i..], SS),
        (cnt - i, steps - i),
        state,
    );
}

/// `acc += M z` for a column-major 3-row `m`.
#[inline(always)]
fn acc3<const FMA: bool>(acc: &mut [f64; 3], m: &[f64], z: &[f64]) {
    for (col, &zj) in arrays::<3>(m).zip(z) {
        for r in 0..3 {
            acc[r] = madd::<FMA>(col[r], zj, acc[r]);
        }
    }
}

/// [`step_mv`] kernel.
#[inline(always)]
fn step_k<const FMA: bool>(m: &[f64], win: &[f64], x: &[f64; 6]) -> [f64; 6] {
    let nw = win.len() * 6;
    let mut acc = [0.0; 6];
    acc6::<FMA>(&mut acc, &m[..nw], win);
    acc6x6::<FMA>(acc, &m[nw..], x)
}

/// [`out_mv`] kernel.
#[inline(always)]
fn out_k<const FMA: bool>(m: &[f64], u: &[f64], ud: &[f64], x: &[f64; 6]) -> [f64; 3] {
    let n = u.len();
    let mut acc = [0.0; 3];
    acc3::<FMA>(&mut acc, &m[..3 * n], u);
    acc3::<FMA>(&mut acc, &m[3 * n..6 * n], ud);
    acc3::<FMA>(&mut acc, &m[6 * n..], x);
    acc
}

/// [`step_k`] compiled with AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn step_fma(m: &[f64], win: &[f64], x: &[f64; 6]) -> [f64; 6] {
    step_k::<true>(m, win, x)
}

/// [`out_k`] compiled with AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn out_fma(m: &[f64], u: &[f64], ud: &[f64], x: &[f64; 6]) -> [f64; 3] {
    out_k::<true>(m, u, ud, x)
}

/// `[W | Φ] (features, x)` for a column-major 6-row matrix: the interval's feature columns
/// `(u_k, u̇_k, u_{k+1}, u̇_{k+1})` first, then the six state columns (so the state enters
/// the accumulation last). Same arithmetic as the [`Simulator`] loop (see
/// [`fma_available`]).
#[inline]
pub(crate) fn step_mv(m: &[f64], win: &[f64], x: &[f64; 6]) -> [f64; 6] {
    #[cfg(target_arch = "x86_64")]
    if fma_available() {
        // SAFETY: the CPU supports AVX2 and FMA (checked at run time).
        return unsafe { step_fma(m, win, x) };
    }
    step_k::<false>(m, win, x)
}

/// `[B | E | A] (u, u̇, x)` for a column-major 3-row matrix (same arithmetic as the
/// [`Simulator`] loop).
#[inline]
pub(crate) fn out_mv(m: &[f64], u: &[f64], ud: &[f64], x: &[f64; 6]) -> [f64; 3] {
    #[cfg(target_arch = "x86_64")]
    if fma_available() {
        // SAFETY: the CPU supports AVX2 and FMA (checked at run time).
        return unsafe { out_fma(m, u, ud, x) };
    }
    out_k::<false>(m, u, ud, x)
}

/// Discretises the base model at `dt` into the column-major step matrix `[W | Φ]`
/// (6 × (4n + 6), W on the features (u_k, u̇_k, u_{k+1}, u̇_{k+1})) and the acceleration
/// matrix `M⁻¹[B_k B_c −K −C]` (3 × (2n + 6)); returns A. Shared by every simulation path, so
/// that they all discretise alike.
pub(crate) fn base_matrices(
    model: &RigModel,
    dt: f64,
    bstep: &mut Vec<f64>,
    bout: &mut [f64],
) -> Result<DMatrix<f64>, VehicleError> {
    let n = model.corners();
    let (a, _, _) = model.state_space();
    let mut bq = DMatrix::zeros(6, 3);
    for r in 0..3 {
        bq[(r + 3, r)] = 1.0 / model.mass[r];
    }
    let (phi, gam) = van_loan(&a, &bq, dt)?;
    let w = tap_weights(&gam, &model.bk, &model.bc, dt, 0..6);
    bstep.resize(6 * (6 + 4 * n), 0.0);
    for r in 0..6 {
        for j in 0..6 {
            bstep[(4 * n + j) * 6 + r] = phi[(r, j)];
        }
        for t in 0..4 * n {
            bstep[t * 6 + r] = w[r * 4 * n + t];
        }
    }
    for r in 0..3 {
        let mi = 1.0 / model.mass[r];
        for j in 0..6 {
            bout[(2 * n + j) * 3 + r] = a[(r + 3, j)];
        }
        for c in 0..n {
            bout[c * 3 + r] = model.bk[(r, c)] * mi;
            bout[(n + c) * 3 + r] = model.bc[(r, c)] * mi;
        }
    }
    Ok(a)
}

/// An allocation-free simulator of the linear rig-mode model with forward sensitivities.
///
/// Prepared once for a vehicle structure (corner and sensor count), a sample interval, a
/// record length, a channel list and a list of parameter groups; then [`Simulator::run`]
/// evaluates any vehicle of the same structure without allocating per sample (only the
/// per-run discretisation — small matrix exponentials — allocates).
///
/// Layouts (both channel-major, as a residual vector would be stacked):
/// * outputs: `outputs[ch * len + k]` for channel `ch` of the list, sample `k`;
/// * Jacobian: `jacobian[(p * channels + ch) * len + k]` = ∂ output / ∂ group p — i.e. a
///   column-major `(channels·len) × groups` matrix whose rows match `outputs`.
///
/// A group is a list of parameters that move together (a free parameter and its tied
/// followers, [`super::params::FreeSet::groups`]); use `vec![id]` for a single parameter.
/// Parameters without an effect on the rig-mode model (tire, unsprung mass) have zero
/// sensitivity; vehicles with non-linear corner keys are refused (see [`super::nonlinear`]).
///
/// Implementation: per sample the state update is `x ← [W | Φ] (features, x)` and every
/// group's `s ← [W_p | Φ_p] (features, x) + Φ s`, both in the body's modal basis when it is
/// accurate (`z = T⁻¹ x`, `vehicle::modal`; else the physical one), the features being the
/// interval's `(u_k, u̇_k, u_{k+1}, u̇_{k+1})` with u̇ the record's slopes, computed once per run
/// (block-triangular: x never depends on s, so each block of samples runs the state pass
/// first and then the groups, in parallel with rayon, each writing its own Jacobian rows;
/// results do not depend on the thread count).
/// Everything without a sample-to-sample dependency — the slopes u̇, the window forcing, the
/// accelerations, the outputs, the sensitivity forcing and output sensitivities — runs
/// time-vectorised over chunks of 128 samples (AVX-512 or AVX2 with fused multiply–add where
/// the CPU has them, detected at run time); only the recursions are serial:
/// * the state and the sensitivity recursions run in the modal basis (three 2 × 2 blocks),
///   two samples per turn (`s₂ = M² s + (M f₀ + f₁)` on the serial path), the state in two
///   vector registers (AVX2); in the physical basis, a dense 6 × 6 product with its columns
///   split over two accumulators;
/// * the output channels come straight from (u, u̇, z), a tile of up to four channels at a
///   time with the selections and `T` folded into the matrices (q and q̈ themselves are
///   formed only for the sensitivity pass).
///
/// Output sensitivities are computed a tile of up to four channels at a time, with the
/// channel selection folded into the matrices; the direct part of ∂q̈,
/// `[∂A_l | ∂B_l | ∂E_l] (x, u, u̇)`, is written in physical sources as `Λ q̈ + M⁻¹ ∂F`, a
/// multiple of q̈ for a mass or inertia plus the derivative of the generalised forces, and
/// `∂F` is split by its rank (one for a spring or a damper, which moves one corner force)
/// into signals ψ with few terms (a spring's is its corner's deflection), so that an
/// acceleration channel needs 6 + rank (+ the q̈ rows of Λ) sources instead of 12 + 2n.
#[derive(Debug, Clone)]
pub struct Simulator {
    n: usize,
    n_sensors: usize,
    len: usize,
    dt: f64,
    channels: Vec<Channel>,
    groups: Vec<Vec<ParamId>>,
    sw: SlopeWeights,
    // workspace, sized at construction
    /// Base step matrix `[W | Φ]`, column-major 6 × (4n + 6).
    bstep: Vec<f64>,
    /// Base acceleration matrix, column-major 3 × (6 + 2n).
    bout: Vec<f64>,
    /// The window part of `bstep` in the recursion's basis, `T⁻¹ W` (6 × 4n).
    bstep_z: Vec<f64>,
    /// `bout` with its state columns in the recursion's basis, `[B_k B_c A_l T]`.
    bout_z: Vec<f64>,
    /// The output tiles' matrices of the state pass ([`BasePass`]'s `out_m`).
    bout_m: Vec<f64>,
    /// State trajectory of a block: 6 rows of the state in the recursion's basis, then the
    /// 6 rows of the physical state (q, q̇) (rows of [`BLOCK`]); q̈ likewise (3 rows).
    xs: Vec<f64>,
    qdds: Vec<f64>,
    /// The input slopes u̇ of the record (n rows of `len`, [`SlopeWeights`]).
    slopes: Vec<f64>,
    /// Window forcing of a chunk (6 × [`CHUNK`]).
    wf: Vec<f64>,
    /// Per-group matrices and scratch.
    gdata: Vec<GroupData>,
    gscratch: Vec<f64>,
    /// Per-group sensitivity states, carried from block to block.
    gstate: Vec<[f64; 6]>,
    /// A streamed Jacobian block (groups × channels × [`BLOCK`]).
    jblock: Vec<f64>,
    /// Tests only: use the dense physical-basis recursion even when the modal one is
    /// available.
    #[cfg(test)]
    force_dense: bool,
}

impl Simulator {
    /// Prepares a simulator for vehicles shaped like `vehicle`, sample interval `dt` (s),
    /// records of `len` ≥ 4 samples, the output `channels` and parameter `groups`.
    pub fn new(
        vehicle: &Vehicle,
        dt: f64,
        len: usize,
        channels: &[Channel],
        groups: &[Vec<ParamId>],
    ) -> Result<Self, VehicleError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(VehicleError::Input(format!(
                "sample interval must be positive and finite, got {dt}"
            )));
        }
        if len < 4 {
            return Err(VehicleError::Input(format!(
                "a record needs at least 4 samples, got {len}"
            )));
        }
        let n = vehicle.corners().len();
        let n_sensors = vehicle.sensors().len();
        for ch in channels {
            if let Channel::SensorZ(i) | Channel::SensorAz(i) = ch {
                if *i >= n_sensors {
                    return Err(VehicleError::Input(format!(
                        "channel refers to sensor {i}, the vehicle has {n_sensors}"
                    )));
                }
            }
        }
        for g in groups {
            for &p in g {
                if vehicle.get(p).is_nan() {
                    return Err(VehicleError::Input(format!(
                        "parameter {} is not a parameter of this vehicle",
                        vehicle.param_name(p)
                    )));
                }
            }
        }
        let ng = groups.len();
        let cs = 6 + 4 * n;
        let co = 6 + 2 * n;
        let rows = BLOCK;
        Ok(Self {
            n,
            n_sensors,
            len,
            dt,
            channels: channels.to_vec(),
            groups: groups.to_vec(),
            sw: SlopeWeights::new(len),
            bstep: vec![0.0; 6 * cs],
            bout: vec![0.0; 3 * co],
            bstep_z: vec![0.0; 24 * n],
            bout_z: vec![0.0; 3 * co],
            bout_m: vec![0.0; channels.len() * co],
            xs: vec![0.0; 12 * rows],
            qdds: vec![0.0; 3 * rows],
            slopes: vec![0.0; n * len],
            wf: vec![0.0; 6 * CHUNK],
            gdata: vec![GroupData::default(); ng],
            gscratch: vec![0.0; ng * GROUP_SCRATCH],
            gstate: vec![[0.0; 6]; ng],
            jblock: vec![0.0; ng * channels.len() * BLOCK],
            #[cfg(test)]
            force_dense: false,
        })
    }

    /// Length of the `outputs` slice [`Simulator::run`] expects: channels × len.
    pub fn outputs_len(&self) -> usize {
        self.channels.len() * self.len
    }

    /// Length of the `jacobian` slice: groups × channels × len.
    pub fn jacobian_len(&self) -> usize {
        self.groups.len() * self.channels.len() * self.len
    }

    /// The channel list.
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// The parameter groups.
    pub fn groups(&self) -> &[Vec<ParamId>] {
        &self.groups
    }

    /// Record length (samples).
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the record length is zero (never: construction requires ≥ 4).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sample interval, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    fn check(
        &self,
        vehicle: &Vehicle,
        u: &[&[f64]],
        outputs: &[f64],
        jacobian: Option<&[f64]>,
    ) -> Result<(), VehicleError> {
        let (n, len) = (self.n, self.len);
        if vehicle.corners().len() != n || vehicle.sensors().len() != self.n_sensors {
            return Err(VehicleError::Input(format!(
                "vehicle has {} corners and {} sensors, the simulator was prepared for {n} and {}",
                vehicle.corners().len(),
                vehicle.sensors().len(),
                self.n_sensors
            )));
        }
        if !vehicle.is_linear() {
            return Err(VehicleError::Model(
                "the vehicle has non-linear corners; use vehicle::nonlinear::simulate".into(),
            ));
        }
        if u.len() != n {
            return Err(VehicleError::Input(format!(
                "expected {n} spindle input channels, got {}",
                u.len()
            )));
        }
        for (col, c) in u.iter().zip(vehicle.corners()) {
            if col.len() != len {
                return Err(VehicleError::Input(format!(
                    "input u_{} has {} samples, expected {len}",
                    c.name,
                    col.len()
                )));
            }
            if let Some(k) = first_non_finite(col) {
                return Err(VehicleError::Input(format!(
                    "input u_{} is not finite at sample {k}",
                    c.name
                )));
            }
        }
        if outputs.len() != self.outputs_len() {
            return Err(VehicleError::Input(format!(
                "outputs buffer has {} values, expected {}",
                outputs.len(),
                self.outputs_len()
            )));
        }
        if let Some(j) = jacobian {
            if j.len() != self.jacobian_len() {
                return Err(VehicleError::Input(format!(
                    "jacobian buffer has {} values, expected {}",
                    j.len(),
                    self.jacobian_len()
                )));
            }
        }
        Ok(())
    }

    /// Simulates `vehicle` (same structure as at construction, linear corners) driven by the
    /// spindle displacements `u[corner][k]` (m), from rest at static equilibrium under `u[·][0]`;
    /// writes the channels into `outputs` and, when given, the sensitivities of every channel
    /// to every parameter group into `jacobian` (layouts in the type docs).
    pub fn run(
        &mut self,
        vehicle: &Vehicle,
        u: &[&[f64]],
        outputs: &mut [f64],
        jacobian: Option<&mut [f64]>,
    ) -> Result<(), VehicleError> {
        self.check(vehicle, u, outputs, jacobian.as_deref())?;
        match jacobian {
            Some(j) => self.run_impl(vehicle, u, None, outputs, Jac::Full(j)),
            None => self.run_impl(vehicle, u, None, outputs, Jac::None),
        }
    }

    /// [`Simulator::run`] without sensitivities, with the input slopes u̇ at the samples given
    /// (m/s, one slice of `len` per corner) instead of taken from the samples: e.g. the
    /// exact slopes of a coarser record's interpolant ([`super::nonlinear::refined_inputs`]).
    pub(crate) fn run_with_slopes(
        &mut self,
        vehicle: &Vehicle,
        u: &[&[f64]],
        slopes: &[&[f64]],
        outputs: &mut [f64],
    ) -> Result<(), VehicleError> {
        self.check(vehicle, u, outputs, None)?;
        if slopes.len() != u.len() || slopes.iter().any(|m| m.len() != self.len) {
            return Err(VehicleError::Input(format!(
                "expected {} slope channels of {} samples",
                u.len(),
                self.len
            )));
        }
        self.run_impl(vehicle, u, Some(slopes), outputs, Jac::None)
    }

    /// Like [`Simulator::run`] with the sensitivities, but hands the Jacobian to `sink` in
    /// consecutive blocks of samples instead of filling a `groups × channels × len` buffer:
    /// the memory is a few thousand samples × groups × channels whatever the record length
    /// (for accumulating normal equations or a QR factorisation as the samples stream).
    /// The values are the same as [`Simulator::run`]'s, bit for bit.
    pub fn run_streaming(
        &mut self,
        vehicle: &Vehicle,
        u: &[&[f64]],
        outputs: &mut [f64],
        sink: &mut dyn FnMut(&JacobianBlock<'_>),
    ) -> Result<(), VehicleError> {
        self.check(vehicle, u, outputs, None)?;
        self.run_impl(vehicle, u, None, outputs, Jac::Stream(sink))
    }

    fn run_impl(
        &mut self,
        vehicle: &Vehicle,
        u: &[&[f64]],
        slopes: Option<&[&[f64]]>,
        outputs: &mut [f64],
        mut jac: Jac<'_>,
    ) -> Result<(), VehicleError> {
        let (n, len, dt) = (self.n, self.len, self.dt);
        let ng = self.groups.len();
        let isa = Isa::detect();

        // Base discretisation.
        let model = RigModel::new(vehicle);
        let a = base_matrices(&model, dt, &mut self.bstep, &mut self.bout)?;
        let u0: Vec<f64> = u.iter().map(|c| c[0]).collect();
        let q0 = model.equilibrium(&u0)?;
        for (c, col) in u.iter().enumerate() {
            let dst = &mut self.slopes[c * len..(c + 1) * len];
            self.sw.slopes_or_given(col, dt, slopes.map(|m| m[c]), dst);
        }

        // Channel selection vectors: (s, acceleration?, sensor?).
        let sel: Vec<Sel> = self
            .channels
            .iter()
            .map(|ch| match *ch {
                Channel::Bounce => ([1.0, 0.0, 0.0], false, false),
                Channel::Pitch => ([0.0, 1.0, 0.0], false, false),
                Channel::Roll => ([0.0, 0.0, 1.0], false, false),
                Channel::BounceAcc => ([1.0, 0.0, 0.0], true, false),
                Channel::PitchAcc => ([0.0, 1.0, 0.0], true, false),
                Channel::RollAcc => ([0.0, 0.0, 1.0], true, false),
                Channel::SensorZ(i) | Channel::SensorAz(i) => {
                    let g = model.sensors.get(i).copied().unwrap_or_else(Vector3::zeros);
                    ([g[0], g[1], g[2]], matches!(ch, Channel::SensorAz(_)), true)
                }
            })
            .collect();
        let with_jac = !matches!(jac, Jac::None) && ng > 0;
        let tiles = out_tiles(&sel);
        let need_acc = sel.iter().any(|s| s.1);
        let phi: [f64; 36] = std::array::from_fn(|i| self.bstep[24 * n + i]);

        // The recursions' basis: modal when it is accurate (else physical), shared by the
        // state and the sensitivity recursions.
        let a6 = nalgebra::Matrix6::from_fn(|r, c| a[(r, c)]);
        let phi6 = nalgebra::Matrix6::from_fn(|r, c| phi[c * 6 + r]);
        let modal = super::modal::modal_form(&model, &a6, &phi6);
        #[cfg(test)]
        let modal = modal.filter(|_| !self.force_dense);
        let (t, tinv, rec) = match modal {
            Some(m) => (m.t, m.tinv, Recursion::Modal(m.blocks)),
            None => {
                let id: [[f64; 6]; 6] =
                    std::array::from_fn(|r| std::array::from_fn(|c| f64::from(u8::from(r == c))));
                (id, id, Recursion::Dense(phi))
            }
        };
        // The state pass in that basis, z = T⁻¹ x: forcing T⁻¹ W, accelerations A_l T on z,
        // positions q = T_q z.
        let w4 = 4 * n;
        self.bstep_z.resize(6 * w4, 0.0);
        for (dst, src) in self
            .bstep_z
            .chunks_exact_mut(6)
            .zip(self.bstep.chunks_exact(6))
        {
            for (d, ti) in dst.iter_mut().zip(&tinv) {
                *d = ti.iter().zip(src).map(|(a, b)| a * b).sum();
            }
        }
        self.bout_z.copy_from_slice(&self.bout);
        let state_col = |m: &[f64], r: usize, c: usize| -> f64 {
            (0..6).map(|j| m[(2 * n + j) * 3 + r] * t[j][c]).sum()
        };
        for c in 0..6 {
            for r in 0..3 {
                self.bout_z[(2 * n + c) * 3 + r] = state_col(&self.bout, r, c);
            }
        }
        let tx: [f64; 36] = std::array::from_fn(|i| t[i % 6][i / 6]);
        self.bout_m.clear();
        for tile in &tiles {
            let k = if tile.acc { 2 * n + 6 } else { 6 };
            let rows = tile.chans.len();
            let o = self.bout_m.len();
            self.bout_m.resize(o + rows * k, 0.0);
            // Entry (q, c) of the matrix the selections act on: [M⁻¹B_k | M⁻¹B_c | A_l T] or T_q.
            let src = |q: usize, c: usize| {
                if tile.acc {
                    self.bout_z[c * 3 + q]
                } else {
                    t[q][c]
                }
            };
            for (r, &ci) in tile.chans.iter().enumerate() {
                let sc = sel[ci].0;
                for c in 0..k {
                    self.bout_m[o + c * rows + r] = (0..3).map(|q| sc[q] * src(q, c)).sum();
                }
            }
        }
        let base = BasePass {
            len,
            need_acc,
            need_q: with_jac,
            tiles: &tiles,
            out_m: &self.bout_m,
            u,
            slopes: &self.slopes,
            wrm: &self.bstep_z,
            rec: &rec,
            tx: &tx,
            arm: &self.bout_z,
        };

        // The groups' matrices, in the same basis.
        if with_jac {
            let al: [[f64; 6]; 3] = std::array::from_fn(|r| std::array::from_fn(|j| a[(r + 3, j)]));
            let prepared: Result<Vec<()>, VehicleError> = self
                .gdata
                .par_iter_mut()
                .zip(self.groups.par_iter())
                .map(|(gd, group)| {
                    let d = GroupDerivative::new(&model, vehicle, group);
                    let p = sensitivity::discretise(&model, &a, &d, dt, &q0, &u0)?;
                    gd.set(&p, &d, (&t, &tinv), (&al, &model.mass), (&sel, &tiles));
                    Ok(())
                })
                .collect();
            prepared?;
        }
        let nch = self.channels.len();
        for (gs, gd) in self.gstate.iter_mut().zip(&self.gdata) {
            *gs = gd.s0;
        }

        // Block by block: the state pass, then every group (independent given the state)
        // in parallel.
        let x0 = [q0[0], q0[1], q0[2], 0.0, 0.0, 0.0];
        let mut x: [f64; 6] = std::array::from_fn(|r| (0..6).map(|j| tinv[r][j] * x0[j]).sum());
        let mut b0 = 0;
        while b0 < len {
            let b1 = (b0 + BLOCK).min(len);
            base.run(
                isa,
                &mut x,
                b0..b1,
                outputs,
                BaseBuffers {
                    xs: &mut self.xs,
                    qdds: &mut self.qdds,
                    wf: &mut self.wf,
                },
            );
            if with_jac {
                let ctx = GroupPass {
                    n,
                    len,
                    u,
                    xs: &self.xs,
                    slopes: &self.slopes,
                    qdds: &self.qdds,
                    rec: &rec,
                    tiles: &tiles,
                };
                let jobs = self
                    .gdata
                    .iter()
                    .zip(self.gstate.iter_mut())
                    .zip(self.gscratch.chunks_mut(GROUP_SCRATCH));
                match &mut jac {
                    Jac::Full(j) => {
                        let mut batch: Vec<GroupJob<'_>> = jobs
                            .zip(j.chunks_mut(nch * len))
                            .map(|(((gd, st), scratch), jg)| {
                                let out = Out {
                                    data: &mut jg[b0..],
                                    stride: len,
                                };
                                GroupJob::new(gd, st, out, scratch)
                            })
                            .collect();
                        run_groups(&mut batch, |b| ctx.run(isa, b, b0..b1));
                    }
                    Jac::Stream(sink) => {
                        let mut batch: Vec<GroupJob<'_>> = jobs
                            .zip(self.jblock.chunks_mut(nch * BLOCK))
                            .map(|(((gd, st), scratch), jb)| {
                                let out = Out {
                                    data: jb,
                                    stride: BLOCK,
                                };
                                GroupJob::new(gd, st, out, scratch)
                            })
                            .collect();
                        run_groups(&mut batch, |b| ctx.run(isa, b, b0..b1));
                        drop(batch);
                        sink(&JacobianBlock {
                            start: b0,
                            len: b1 - b0,
                            channels: nch,
                            record: len,
                            data: &self.jblock,
                            outputs,
                        });
                    }
                    Jac::None => {}
                }
            }
            b0 = b1;
        }
        Ok(())
    }
}

/// Runs `f` on every group job: in parallel with rayon when the current pool has more than
/// one thread, else in order on this thread (a one-thread pool would only add a hand-off and
/// a wake-up per block). The results do not depend on which.
fn run_groups<F>(batch: &mut [GroupJob<'_>], f: F)
where
    F: Fn(&mut [GroupJob<'_>]) + Sync + Send,
{
    if rayon::current_num_threads() > 1 {
        batch.par_chunks_mut(1).for_each(f);
    } else {
        batch.chunks_mut(1).for_each(f);
    }
}

/// Where [`Simulator::run_impl`] puts the sensitivities.
enum Jac<'a> {
    None,
    Full(&'a mut [f64]),
    Stream(&'a mut dyn FnMut(&JacobianBlock<'_>)),
}

/// A block of consecutive samples of the Jacobian, from [`Simulator::run_streaming`].
#[derive(Debug, Clone, Copy)]
pub struct JacobianBlock<'a> {
    /// First sample of the block.
    pub start: usize,
    /// Number of samples.
    pub len: usize,
    channels: usize,
    record: usize,
    data: &'a [f64],
    outputs: &'a [f64],
}

impl JacobianBlock<'_> {
    /// The simulated channel `channel` at the block's samples (already final when the block
    /// is handed over).
    pub fn output(&self, channel: usize) -> &[f64] {
        let o = channel * self.record + self.start;
        &self.outputs[o..o + self.len]
    }

    /// ∂ channel `channel` (index in the simulator's channel list) / ∂ group `group` at the
    /// block's samples (`len` values; channel unit per parameter unit).
    pub fn column(&self, group: usize, channel: usize) -> &[f64] {
        let o = (group * self.channels + channel) * BLOCK;
        &self.data[o..o + self.len]
    }
}

impl GroupData {
    /// Fills the matrices from a group's discretisation `p` and derivatives `d` in the basis
    /// `t` (inverse `tinv`); `al` are the acceleration rows of A and `mass` the diagonal of
    /// M; `out` the channels' selections and their tiles.
    fn set(
        &mut self,
        p: &sensitivity::Prepared,
        d: &GroupDerivative,
        (t, tinv): (&[[f64; 6]; 6], &[[f64; 6]; 6]),
        (al, mass): (&[[f64; 6]; 3], &[f64; 3]),
        out: (&[Sel], &[OutTile]),
    ) {
        let n = d.dbk.ncols();
        let w4 = 4 * n;
        // The base state enters in the recursion's basis too (x = T z): Φ_p T.
        let fold = |m: &[f64; 6]| -> [f64; 6] {
            std::array::from_fn(|c| (0..6).map(|j| m[j] * t[j][c]).sum())
        };
        let phi_pt: [[f64; 6]; 6] = std::array::from_fn(|j| fold(&p.phi_p[j]));
        let fk = &mut self.forcing;
        fk.resize(6 * (w4 + 6), 0.0);
        for r in 0..6 {
            for c in 0..w4 + 6 {
                let mut acc = 0.0;
                for (j, ti) in tinv[r].iter().enumerate() {
                    let v = if c < w4 {
                        p.w[j * w4 + c]
                    } else {
                        phi_pt[j][c - w4]
                    };
                    acc += ti * v;
                }
                fk[c * 6 + r] = acc;
            }
        }
        // The accelerations' state rows in the recursion's basis, A_l T.
        let alt: [[f64; 3]; 6] = std::array::from_fn(|c| {
            std::array::from_fn(|r| al[r].iter().zip(t).map(|(a, tj)| a * tj[c]).sum())
        });
        self.s0 = std::array::from_fn(|r| (0..6).map(|j| tinv[r][j] * p.s0[j]).sum());
        // The direct part of ∂q̈ in physical sources ([`direct_split`]); each ψ_k keeps only
        // the non-zero terms of b_k.
        let (lam, a_k, b_k) = direct_split(d, mass);
        let rank = a_k.len();
        self.psi_src.clear();
        self.psi_coef.clear();
        self.psi_len.clear();
        for b in &b_k {
            let before = self.psi_src.len();
            for (c, &v) in b.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                self.psi_src.push(c);
                self.psi_coef.push(v);
            }
            self.psi_len.push(self.psi_src.len() - before);
        }
        // The channels' rows: sel · T_q on s̃ for positions, sel · [A_l T | a_1 … a_r] on
        // (s̃, ψ) for accelerations, then, on the rows of q (positions) or q̈ (accelerations)
        // that some channel of the tile needs, sel_r Λ_r (accelerations) and ∂sel_r for
        // sensor channels when the parameter moves the sensors.
        let (sel, tiles) = out;
        let moves = d.dsel != [0.0; 3];
        self.out_m.clear();
        self.out_t.clear();
        for tile in tiles {
            let geo = moves && tile.sensor;
            let kb = if tile.acc { 6 + rank } else { 6 };
            let extra = |ci: usize, q: usize| -> f64 {
                let (sc, _, sensor) = sel[ci];
                let own = if tile.acc { sc[q] * lam[q] } else { 0.0 };
                own + if geo && sensor { d.dsel[q] } else { 0.0 }
            };
            let mask: [bool; 3] =
                std::array::from_fn(|q| tile.chans.iter().any(|&ci| extra(ci, q) != 0.0));
            let k = kb + mask.iter().filter(|m| **m).count();
            let rows = tile.chans.len();
            let off = self.out_m.len();
            self.out_m.resize(off + rows * k, 0.0);
            let m = &mut self.out_m[off..];
            for (r, &ci) in tile.chans.iter().enumerate() {
                let sc = sel[ci].0;
                for c in 0..kb {
                    m[c * rows + r] = (0..3)
                        .map(|q| {
                            sc[q]
                                * match (tile.acc, c) {
                                    (true, 0..6) => alt[c][q],
                                    (true, _) => a_k[c - 6][q],
                                    (false, _) => t[q][c],
                                }
                        })
                        .sum();
                }
                for (j, q) in (0..3).filter(|&q| mask[q]).enumerate() {
                    m[(kb + j) * rows + r] = extra(ci, q);
                }
            }
            self.out_t.push((off, mask));
        }
    }
}

/// The direct part of ∂q̈: `Λ` (the q̈ multiples) and the rank split `(a_k, b_k)` of
/// `M⁻¹ ∂F` on (q, q̇, u, u̇) (see [`direct_split`]).
type DirectSplit = ([f64; 3], Vec<[f64; 3]>, Vec<Vec<f64>>);

/// The direct part `[∂A_l | ∂B_l | ∂E_l] (x, u, u̇)` of ∂q̈ for the group derivative `d` and
/// the body masses `mass`, in physical sources: with `M⁻¹F = q̈` (F the generalised forces,
/// `F = −K q − C q̇ + B_k u + B_c u̇`) it is `Λ q̈ + M⁻¹ ∂F (x, u, u̇)`, `Λ = −diag(∂m / m)`,
/// `∂F = [−∂K | −∂C | ∂B_k | ∂B_c]`. A mass or inertia needs q̈ alone; `M⁻¹ ∂F = Σ_k a_k b_kᵀ`
/// ([`low_rank`]) has the rank of the corner forces the parameter moves (one for a spring or
/// a damper) and sparse `b_k` (a spring's ψ is its corner's deflection: q and one u), so an
/// acceleration channel needs 6 + rank sources.
fn direct_split(d: &GroupDerivative, mass: &[f64; 3]) -> DirectSplit {
    let n = d.dbk.ncols();
    let lam: [f64; 3] = std::array::from_fn(|r| -d.dmass[r] / mass[r]);
    let df = DMatrix::from_fn(3, 6 + 2 * n, |r, c| {
        let v = if c < 3 {
            -d.dk[(r, c)]
        } else if c < 6 {
            -d.dc[(r, c - 3)]
        } else if c < 6 + n {
            d.dbk[(r, c - 6)]
        } else {
            d.dbc[(r, c - 6 - n)]
        };
        v / mass[r]
    });
    let (a_k, b_k) = low_rank(&df);
    (lam, a_k, b_k)
}

/// A channel's selection: (vector on q or q̈, acceleration?, sensor?).
type Sel = ([f64; 3], bool, bool);

/// Most channels of one output tile.
const TILE: usize = 4;

/// Output channels of one kind (positions or accelerations) whose sensitivities one
/// kernel call computes, up to [`TILE`].
#[derive(Debug, Clone)]
struct OutTile {
    /// Acceleration channels (else positions).
    acc: bool,
    /// Channel indices in the simulator's list.
    chans: Vec<usize>,
    /// Whether a sensor channel is among them.
    sensor: bool,
}

/// The channels `sel` in tiles: positions first, then accelerations, [`TILE`] at a time.
fn out_tiles(sel: &[Sel]) -> Vec<OutTile> {
    let mut tiles = Vec::new();
    for acc in [false, true] {
        let chans: Vec<usize> = (0..sel.len()).filter(|&i| sel[i].1 == acc).collect();
        for c in chans.chunks(TILE) {
            tiles.push(OutTile {
                acc,
                chans: c.to_vec(),
                sensor: c.iter().any(|&i| sel[i].2),
            });
        }
    }
    tiles
}

/// `D = Σ_k a_k b_kᵀ` for a 3 × K matrix `D`, with as few terms as its rank: Gram–Schmidt
/// on the rows with pivoting (the largest remaining row first), stopping when what remains
/// is below 1e-13 of the largest row (at the level of rounding). At full rank it returns the
/// rows themselves, `a_k = e_k`, `b_k = D_k` (no rounding at all); no terms for `D = 0`.
fn low_rank(d: &DMatrix<f64>) -> (Vec<[f64; 3]>, Vec<Vec<f64>>) {
    let mut rest: Vec<Vec<f64>> = (0..3.min(d.nrows()))
        .map(|r| d.row(r).iter().copied().collect())
        .collect();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let top = rest.iter().map(|r| norm(r)).fold(0.0, f64::max);
    if top == 0.0 || !top.is_finite() || rest.len() < 3 {
        return (Vec::new(), Vec::new());
    }
    let (mut a, mut b): (Vec<[f64; 3]>, Vec<Vec<f64>>) = (Vec::new(), Vec::new());
    while a.len() < 3 {
        let (p, np) = rest
            .iter()
            .map(|r| norm(r))
            .enumerate()
            .fold((0, 0.0), |m, (i, x)| if x > m.1 { (i, x) } else { m });
        if np <= 1e-13 * top {
            return (a, b);
        }
        let bk: Vec<f64> = rest[p].iter().map(|x| x / np).collect();
        let ak: [f64; 3] =
            std::array::from_fn(|q| rest[q].iter().zip(&bk).map(|(x, y)| x * y).sum());
        for (q, r) in rest.iter_mut().enumerate() {
            for (x, y) in r.iter_mut().zip(&bk) {
                *x -= ak[q] * y;
            }
        }
        a.push(ak);
        b.push(bk);
    }
    let a = (0..3).map(|r| std::array::from_fn(|q| f64::from(u8::from(q == r))));
    let b = (0..3).map(|r| d.row(r).iter().copied().collect());
    (a.collect(), b.collect())
}

/// `out[chans[r]·stride + base + i] = Σ_j m[j·R + r] rows[j][i]` with `R = chans.len()`
/// (at most [`TILE`]).
#[inline(always)]
fn tile_gemm<const FMA: bool, const L: usize>(
    m: &[f64],
    rows: &[&[f64]],
    out: &mut [f64],
    (chans, stride, base): (&[usize], usize, usize),
    cnt: usize,
) {
    #[inline(always)]
    fn go<const FMA: bool, const R: usize, const L: usize>(
        m: &[f64],
        rows: &[&[f64]],
        out: &mut [f64],
        (chans, stride, base): (&[usize], usize, usize),
        cnt: usize,
    ) {
        let offs: [usize; R] = std::array::from_fn(|r| chans[r] * stride + base);
        match R {
            1 => kernels::gemm_at::<FMA, R, L, 4>(m, rows, out, &offs, cnt),
            2 | 3 => kernels::gemm_at::<FMA, R, L, 2>(m, rows, out, &offs, cnt),
            _ => kernels::gemm_at::<FMA, R, L, 1>(m, rows, out, &offs, cnt),
        }
    }
    let at = (chans, stride, base);
    match chans.len() {
        1 => go::<FMA, 1, L>(m, rows, out, at, cnt),
        2 => go::<FMA, 2, L>(m, rows, out, at, cnt),
        3 => go::<FMA, 3, L>(m, rows, out, at, cnt),
        _ => go::<FMA, TILE, L>(m, rows, out, at, cnt),
    }
}

/// Samples per chunk of the time-vectorised passes (their scratch stays in L1/L2).
const CHUNK: usize = 128;

/// Samples per block: the state pass and then every group's pass run block by block, so
/// trajectories and a streamed Jacobian block take `BLOCK` samples of memory, not `len`.
const BLOCK: usize = 4 * CHUNK;

/// Samples per block of [`Simulator::run_streaming`] (the last block may be shorter).
pub const STREAM_BLOCK: usize = BLOCK;

/// The matrices of one group's sensitivity pass.
#[derive(Debug, Clone, Default)]
struct GroupData {
    /// Forcing `T⁻¹ [W_p | Φ_p T]` (column-major 6 × (4n + 6)) on the features and the
    /// base state z, in the recursion's basis.
    forcing: Vec<f64>,
    /// Start state in the recursion's basis.
    s0: [f64; 6],
    /// The signals ψ_k = b_kᵀ (x, u, u̇) of the direct part of ∂q̈ (see [`low_rank`]), by
    /// their non-zero terms: source indices (x = (q, q̇) 0..6, u 6..6 + n, u̇ 6 + n..6 + 2n)
    /// and coefficients, one ψ after another, `psi_len[k]` terms for ψ_k.
    psi_src: Vec<usize>,
    psi_coef: Vec<f64>,
    psi_len: Vec<usize>,
    /// The output tiles' matrices (column-major, rows × sources), one after another.
    out_m: Vec<f64>,
    /// Per output tile: offset into `out_m`, and which rows of q (positions) or q̈
    /// (accelerations) are extra sources.
    out_t: Vec<(usize, [bool; 3])>,
}

/// The recursion matrix of the sensitivity states.
#[derive(Debug, Clone, PartialEq)]
enum Recursion {
    /// Three 2 × 2 blocks (modal basis, [`super::modal`]).
    Modal([[f64; 4]; 3]),
    /// Dense Φ, column-major 6 × 6 (physical basis).
    Dense([f64; 36]),
}

/// `R` mutable rows `[r·stride + off .. + cnt]` of `buf`.
#[inline(always)]
fn rows_mut<const R: usize>(
    buf: &mut [f64],
    stride: usize,
    off: usize,
    cnt: usize,
) -> [&mut [f64]; R] {
    let mut rest = buf;
    std::array::from_fn(|_| {
        let taken = std::mem::take(&mut rest);
        let (head, tail) = taken.split_at_mut(stride.min(taken.len()));
        rest = tail;
        &mut head[off..off + cnt]
    })
}

/// Read-only data of the state pass.
struct BasePass<'a> {
    len: usize,
    need_acc: bool,
    /// Whether the physical state x = (q, q̇) and q̈ are wanted (by the sensitivity pass).
    need_q: bool,
    /// The output channels in tiles, and their matrices one after another (column-major
    /// rows × sources): `sel · T_q` on z for positions, `sel · [M⁻¹B_k | M⁻¹B_c | A_l T]`
    /// on (u, u̇, z) for accelerations.
    tiles: &'a [OutTile],
    out_m: &'a [f64],
    u: &'a [&'a [f64]],
    /// The input slopes, n rows of `len` ([`SlopeWeights`]).
    slopes: &'a [f64],
    /// Window matrix `T⁻¹ W`, column-major 6 × 4n (the recursion's basis).
    wrm: &'a [f64],
    /// The state recursion (modal blocks, or Φ when the basis is physical).
    rec: &'a Recursion,
    /// The basis `T`, column-major 6 × 6 (x = T z).
    tx: &'a [f64; 36],
    /// Acceleration matrix `M⁻¹[B_k B_c] | A_l T`, column-major 3 × (2n + 6).
    arm: &'a [f64],
}

/// Buffers of the state pass: the state `xs` (6 rows in the recursion's basis, then the 6
/// rows of the physical state x = (q, q̇)) and q̈ `qdds` (3 rows) of a block (rows [`BLOCK`]
/// long); the window forcing `wf` (6 rows of [`CHUNK`]).
struct BaseBuffers<'a> {
    xs: &'a mut [f64],
    qdds: &'a mut [f64],
    wf: &'a mut [f64],
}

/// The window forcing `W (u_k, u̇_k, u_{k+1}, u̇_{k+1}) [+ extra rows]` of the `cnt`
/// intervals from interval `start` (`slopes`: n rows of `len`), into `out[r·stride + i]`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn window_forcing<const FMA: bool, const L: usize>(
    u: &[&[f64]],
    slopes: &[f64],
    w: &[f64],
    extra: &[&[f64]],
    start: usize,
    out: &mut [f64],
    stride: usize,
    cnt: usize,
) {
    let n = u.len();
    let len = slopes.len() / n.max(1);
    let slope = |c: usize, k: usize| &slopes[c * len + k..(c + 1) * len];
    let mut rows = kernels::Rows::new();
    for c in u.iter() {
        rows.push(&c[start..]);
    }
    for c in 0..n {
        rows.push(slope(c, start));
    }
    for c in u.iter() {
        rows.push(&c[start + 1..]);
    }
    for c in 0..n {
        rows.push(slope(c, start + 1));
    }
    for e in extra {
        rows.push(e);
    }
    kernels::gemm::<FMA, 6, L, 1>(w, rows.as_slice(), out, stride, 0, cnt);
}

impl BasePass<'_> {
    /// Runs samples `span` from state `x` (updated); trajectories go to row offset
    /// `k − span.start` of rows [`BLOCK`] long.
    fn run(&self, isa: Isa, x: &mut [f64; 6], span: Span, outputs: &mut [f64], b: BaseBuffers<'_>) {
        match isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx512` is only detected on CPUs with AVX-512F, AVX2 and FMA.
            Isa::Avx512 => unsafe { self.run_avx512(x, span, outputs, b) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx2` is only detected on CPUs with AVX2 and FMA.
            Isa::Avx2 => unsafe { self.run_avx2(x, span, outputs, b) },
            _ => self.run_k::<false, 4>(x, span, outputs, b),
        }
    }

    /// # Safety
    /// The CPU must support AVX-512F, AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn run_avx512(
        &self,
        x: &mut [f64; 6],
        span: Span,
        outputs: &mut [f64],
        b: BaseBuffers<'_>,
    ) {
        self.run_k::<true, 16>(x, span, outputs, b)
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2(
        &self,
        x: &mut [f64; 6],
        span: Span,
        outputs: &mut [f64],
        b: BaseBuffers<'_>,
    ) {
        self.run_k::<true, 8>(x, span, outputs, b)
    }

    #[inline(always)]
    fn run_k<const FMA: bool, const L: usize>(
        &self,
        state: &mut [f64; 6],
        span: Span,
        outputs: &mut [f64],
        b: BaseBuffers<'_>,
    ) {
        let len = self.len;
        let st = BLOCK;
        let mut x = *state;
        let mut k0 = span.start;
        while k0 < span.end {
            let k1 = (k0 + CHUNK).min(span.end);
            let cnt = k1 - k0;
            let off = k0 - span.start;
            // Window forcing of the intervals k0..kend.
            let kend = k1.min(len - 1);
            if kend > k0 {
                window_forcing::<FMA, L>(
                    self.u,
                    self.slopes,
                    self.wrm,
                    &[],
                    k0,
                    b.wf,
                    CHUNK,
                    kend - k0,
                );
            }
            // The state recursion (the only serial part): a step from every sample but the last.
            {
                let steps = if k1 == len { cnt - 1 } else { cnt };
                match self.rec {
                    Recursion::Modal(bl) => {
                        let (f, s) = (&b.wf[..], &mut b.xs[off..]);
                        modal_recurse::<FMA, CHUNK, BLOCK>(bl, f, s, (cnt, steps), &mut x);
                    }
                    Recursion::Dense(phi) => {
                        let xr = rows_mut::<6>(b.xs, st, off, cnt);
                        let wr: [&[f64]; 6] =
                            std::array::from_fn(|r| &b.wf[r * CHUNK..r * CHUNK + cnt]);
                        recurse6::<FMA>(phi, wr, xr, steps, &mut x);
                    }
                }
            }
            // The physical state x = T z (in the physical basis T = I: a copy), for the
            // groups.
            if self.need_q {
                let (zs, qs) = b.xs.split_at_mut(6 * st);
                match self.rec {
                    Recursion::Modal(_) => {
                        let mut rows = kernels::Rows::new();
                        for r in 0..6 {
                            rows.push(&zs[r * st + off..r * st + off + cnt]);
                        }
                        kernels::gemm::<FMA, 6, L, 1>(self.tx, rows.as_slice(), qs, st, off, cnt);
                    }
                    Recursion::Dense(_) => {
                        for r in 0..6 {
                            qs[r * st + off..r * st + off + cnt]
                                .copy_from_slice(&zs[r * st + off..r * st + off + cnt]);
                        }
                    }
                }
            }
            // Accelerations q̈ for the groups, and the output channels straight from the
            // state and the inputs, a tile of channels at a time.
            let xs: &[f64] = b.xs;
            // The sources (u, u̇, z) of an acceleration, or z alone.
            let sources = |inputs: bool| {
                let mut rows = kernels::Rows::new();
                if inputs {
                    for uc in self.u {
                        rows.push(&uc[k0..k1]);
                    }
                    for c in 0..self.u.len() {
                        rows.push(&self.slopes[c * len + k0..c * len + k1]);
                    }
                }
                for r in 0..6 {
                    rows.push(&xs[r * st + off..r * st + off + cnt]);
                }
                rows
            };
            if self.need_q && self.need_acc {
                let rows = sources(true);
                kernels::gemm::<FMA, 3, L, 1>(self.arm, rows.as_slice(), b.qdds, st, off, cnt);
            }
            let mut moff = 0;
            for tile in self.tiles {
                let rows = sources(tile.acc);
                let rows = rows.as_slice();
                let size = tile.chans.len() * rows.len();
                let m = &self.out_m[moff..moff + size];
                tile_gemm::<FMA, L>(m, rows, outputs, (&tile.chans[..], len, k0), cnt);
                moff += size;
            }
            k0 = k1;
        }
        *state = x;
    }
}

/// Read-only data of the sensitivity pass (the state pass's full trajectories).
struct GroupPass<'a> {
    n: usize,
    len: usize,
    u: &'a [&'a [f64]],
    xs: &'a [f64],
    /// The input slopes, n rows of `len`.
    slopes: &'a [f64],
    qdds: &'a [f64],
    rec: &'a Recursion,
    /// The output channels in tiles (each group's [`GroupData::out_m`] follows them).
    tiles: &'a [OutTile],
}

/// Scratch of one group's pass: forcing and state rows of [`CHUNK`].
const GROUP_SCRATCH: usize = 12 * CHUNK;

/// A range of samples.
type Span = std::ops::Range<usize>;

/// Where a group pass writes: channel rows `stride` apart.
struct Out<'a> {
    data: &'a mut [f64],
    stride: usize,
}

/// One group's share of a sensitivity pass.
struct GroupJob<'a> {
    g: &'a GroupData,
    /// Sensitivity state in the recursion's basis, carried between blocks.
    s: &'a mut [f64; 6],
    out: Out<'a>,
    /// Forcing and state rows of a chunk.
    f: &'a mut [f64],
    sv: &'a mut [f64],
}

impl<'a> GroupJob<'a> {
    fn new(g: &'a GroupData, s: &'a mut [f64; 6], out: Out<'a>, scratch: &'a mut [f64]) -> Self {
        let (f, sv) = scratch.split_at_mut(6 * CHUNK);
        Self { g, s, out, f, sv }
    }
}

impl GroupPass<'_> {
    /// Runs a batch of groups (one, as [`run_groups`] hands them out) over samples `span`
    /// (within one block), chunk by chunk: the forcing, the recursion, ψ and the output
    /// tiles of each group. Channel `ci`'s sensitivity at sample k goes to
    /// `out.data[ci·out.stride + k − span.start]`.
    fn run(&self, isa: Isa, batch: &mut [GroupJob<'_>], span: Span) {
        match isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx512` is only detected on CPUs with AVX-512F, AVX2 and FMA.
            Isa::Avx512 => unsafe { self.run_avx512(batch, span) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx2` is only detected on CPUs with AVX2 and FMA.
            Isa::Avx2 => unsafe { self.run_avx2(batch, span) },
            _ => self.run_k::<false, 4>(batch, span),
        }
    }

    /// # Safety
    /// The CPU must support AVX-512F, AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn run_avx512(&self, batch: &mut [GroupJob<'_>], span: Span) {
        self.run_k::<true, 16>(batch, span)
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2(&self, batch: &mut [GroupJob<'_>], span: Span) {
        self.run_k::<true, 8>(batch, span)
    }

    #[inline(always)]
    fn run_k<const FMA: bool, const L: usize>(&self, batch: &mut [GroupJob<'_>], span: Span) {
        let (n, len) = (self.n, self.len);
        let t0 = span.start;
        let xrow = |r: usize, a: usize, b: usize| &self.xs[r * BLOCK + a - t0..r * BLOCK + b - t0];
        let mut k0 = span.start;
        while k0 < span.end {
            let k1 = (k0 + CHUNK).min(span.end);
            let cnt = k1 - k0;
            // Forcing: window and state terms of the intervals k0..kend.
            let kend = k1.min(len - 1);
            let state =
                |k: usize, c: usize| -> [&[f64]; 6] { std::array::from_fn(|r| xrow(r, k, k + c)) };
            if kend > k0 {
                for job in batch.iter_mut() {
                    let (g, f) = (job.g, &mut *job.f);
                    window_forcing::<FMA, L>(
                        self.u,
                        self.slopes,
                        &g.forcing,
                        &state(k0, kend - k0),
                        k0,
                        f,
                        CHUNK,
                        kend - k0,
                    );
                }
            }
            // The recursion (serial in the samples; batches run one group after another).
            for job in batch.iter_mut() {
                let steps = if k1 == len { cnt - 1 } else { cnt };
                match self.rec {
                    Recursion::Modal(bl) => {
                        let (f, sv) = (&job.f[..], &mut job.sv[..]);
                        modal_recurse::<FMA, CHUNK, CHUNK>(bl, f, sv, (cnt, steps), job.s);
                    }
                    Recursion::Dense(phi) => {
                        let f: [&[f64]; 6] =
                            std::array::from_fn(|r| &job.f[r * CHUNK..r * CHUNK + cnt]);
                        let sv = rows_mut::<6>(job.sv, CHUNK, 0, cnt);
                        recurse6::<FMA>(phi, f, sv, steps, job.s);
                    }
                }
            }
            // Output sensitivities, a tile of channels at a time: sel · T_q s̃ for positions,
            // sel · (A_l T s̃ + Σ a_k ψ_k + Λ q̈) for accelerations, plus the sensor geometry
            // terms ∂sel · q or ∂sel · q̈ where the parameter moves sensors.
            let source = |c: usize| -> &[f64] {
                if c < 6 {
                    xrow(6 + c, k0, k1)
                } else if c < 6 + n {
                    &self.u[c - 6][k0..k1]
                } else {
                    let c = c - 6 - n;
                    &self.slopes[c * len + k0..c * len + k1]
                }
            };
            for job in batch.iter_mut() {
                let g = job.g;
                let rank = g.psi_len.len();
                if self.tiles.iter().any(|t| t.acc) {
                    // ψ_k from its non-zero terms, into the forcing rows (free by now).
                    let mut at = 0;
                    for (k, &nk) in g.psi_len.iter().enumerate() {
                        let mut rows = kernels::Rows::new();
                        for &c in &g.psi_src[at..at + nk] {
                            rows.push(source(c));
                        }
                        let m = &g.psi_coef[at..at + nk];
                        let f = &mut *job.f;
                        kernels::gemm::<FMA, 1, L, 4>(m, rows.as_slice(), f, CHUNK, k * CHUNK, cnt);
                        at += nk;
                    }
                }
                let (sv, psi): (&[f64], &[f64]) = (job.sv, job.f);
                for (tile, &(moff, mask)) in self.tiles.iter().zip(&g.out_t) {
                    let mut rows = kernels::Rows::new();
                    for r in 0..6 {
                        rows.push(&sv[r * CHUNK..r * CHUNK + cnt]);
                    }
                    let rq = (0..3).filter(|&r| mask[r]);
                    if tile.acc {
                        for k in 0..rank {
                            rows.push(&psi[k * CHUNK..k * CHUNK + cnt]);
                        }
                        for r in rq {
                            rows.push(&self.qdds[r * BLOCK + k0 - t0..r * BLOCK + k1 - t0]);
                        }
                    } else {
                        for r in rq {
                            rows.push(xrow(6 + r, k0, k1));
                        }
                    }
                    let rows = rows.as_slice();
                    let m = &g.out_m[moff..moff + tile.chans.len() * rows.len()];
                    let at = (&tile.chans[..], job.out.stride, k0 - t0);
                    tile_gemm::<FMA, L>(m, rows, job.out.data, at, cnt);
                }
            }
            k0 = k1;
        }
    }
}

/// Simulates `vehicle` (linear or non-linear corners) at sample interval `dt` (s) driven by
/// `u[corner][k]` (m), from rest at static equilibrium; returns one vector per channel.
pub fn simulate(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
) -> Result<Vec<Vec<f64>>, VehicleError> {
    simulate_with_slopes(vehicle, dt, u, None, channels)
}

/// [`simulate`] with the input slopes at the samples given (m/s, one slice per corner;
/// `None`: from the samples, [`SlopeWeights`]), e.g. the exact slopes of a coarser record's
/// interpolant ([`super::nonlinear::refined_inputs`]).
pub(crate) fn simulate_with_slopes(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    slopes: Option<&[&[f64]]>,
    channels: &[Channel],
) -> Result<Vec<Vec<f64>>, VehicleError> {
    if !vehicle.is_linear() {
        return super::nonlinear::simulate_with_slopes(vehicle, dt, u, slopes, channels);
    }
    let len = u.first().map_or(0, |c| c.len());
    let mut sim = Simulator::new(vehicle, dt, len, channels, &[])?;
    let mut out = vec![0.0; sim.outputs_len()];
    match slopes {
        Some(m) => sim.run_with_slopes(vehicle, u, m, &mut out)?,
        None => sim.run(vehicle, u, &mut out, None)?,
    }
    Ok(out.chunks(len).map(<[f64]>::to_vec).collect())
}

/// [`interpolation_error`] above which the commands warn (relative r.m.s., worst channel).
pub const INTERPOLATION_WARNING: f64 = 1e-3;

/// Rate factor of the reference run of [`interpolation_error`].
const REFERENCE_FACTOR: usize = 4;

/// Most samples per channel of the reference run of [`interpolation_error`].
const MAX_REFERENCE_SAMPLES: usize = 20_000_000;

/// An estimate of the error the reconstruction of the inputs between samples leaves in each
/// channel of a linear vehicle's response (relative r.m.s.), `None` for a vehicle with
/// non-linear corners, a record too long to check or shorter than 8 samples.
///
/// [`simulate`] is exact for the record's cubic Hermite interpolant between samples (slopes
/// of sixth order at the samples, module docs); a band-limited record is not piecewise
/// cubic, and content near Nyquist leaves the damper forces (u̇) and so the accelerations off
/// by about `0.0045 (2π f/fs)⁴` of that content's share. The estimate compares the response
/// with the one driven by the record's degree-7 local interpolant
/// ([`crate::signal::interp::refine`], error `∝ (2π f/fs)⁸`) at four times the rate, on the
/// record's samples. `response` is [`simulate`]'s result for the same arguments (the caller
/// has it already).
pub fn interpolation_error(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
    response: &[Vec<f64>],
) -> Result<Option<Vec<f64>>, VehicleError> {
    let len = u.first().map_or(0, |c| c.len());
    if !vehicle.is_linear()
        || len < 8
        || (len.saturating_sub(1)) * REFERENCE_FACTOR >= MAX_REFERENCE_SAMPLES
    {
        return Ok(None);
    }
    if response.len() != channels.len() || response.iter().any(|c| c.len() != len) {
        return Err(VehicleError::Input(format!(
            "expected {} response channels of {len} samples",
            channels.len()
        )));
    }
    // Constant inputs are reconstructed exactly (and a static response's accelerations are
    // rounding, whose relative difference would read 1).
    let constant = u.iter().all(|c| {
        let scale = c.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        c.iter().all(|x| (x - c[0]).abs() <= 1e-12 * scale)
    });
    if constant {
        return Ok(Some(vec![0.0; channels.len()]));
    }
    let fine_u = u
        .iter()
        .map(|c| crate::signal::interp::refine(c, REFERENCE_FACTOR))
        .collect::<Result<Vec<_>, _>>()?;
    let fine_u: Vec<&[f64]> = fine_u.iter().map(Vec::as_slice).collect();
    let fine = simulate(vehicle, dt / REFERENCE_FACTOR as f64, &fine_u, channels)?;
    Ok(Some(
        response
            .iter()
            .zip(&fine)
            .map(|(c, f)| {
                let on_record: Vec<f64> = f.iter().step_by(REFERENCE_FACTOR).copied().collect();
                super::nonlinear::relative_rms(c, &on_record)
            })
            .collect(),
    ))
}

/// Outputs and their parameter sensitivities from [`simulate_with_sensitivities`].
#[derive(Debug, Clone, PartialEq)]
pub struct Sensitivities {
    /// `outputs[channel][k]` (SI units of each channel).
    pub outputs: Vec<Vec<f64>>,
    /// `jacobian[group][channel][k]` = ∂ output / ∂ parameter group (channel unit per
    /// parameter unit).
    pub jacobian: Vec<Vec<Vec<f64>>>,
}

/// Simulates the linear model with the sensitivities of every channel to every parameter
/// group (allocating convenience wrapper around [`Simulator`]).
pub fn simulate_with_sensitivities(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
    groups: &[Vec<ParamId>],
) -> Result<Sensitivities, VehicleError> {
    let len = u.first().map_or(0, |c| c.len());
    let mut sim = Simulator::new(vehicle, dt, len, channels, groups)?;
    let mut out = vec![0.0; sim.outputs_len()];
    let mut jac = vec![0.0; sim.jacobian_len()];
    sim.run(vehicle, u, &mut out, Some(&mut jac))?;
    let nch = channels.len();
    let outputs = out.chunks(len).map(<[f64]>::to_vec).collect();
    let jacobian = (0..groups.len())
        .map(|g| {
            (0..nch)
                .map(|c| jac[(g * nch + c) * len..(g * nch + c + 1) * len].to_vec())
                .collect()
        })
        .collect();
    Ok(Sensitivities { outputs, jacobian })
}

/// The response of a simulated record (what `roadsim simulate` writes).
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// Time, s (the record's).
    pub t: Vec<f64>,
    /// The spindle inputs `(u_<corner>, values)`, m.
    pub inputs: Vec<(String, Vec<f64>)>,
    /// The simulated channels.
    pub channels: Vec<Channel>,
    /// Their column names.
    pub names: Vec<String>,
    /// Their values, parallel to `names` (SI units of each channel).
    pub values: Vec<Vec<f64>>,
    /// For a vehicle with non-linear corners, how its step was resolved
    /// ([`super::nonlinear::simulate_resolved`]); `None` for a linear one (exact).
    pub resolution: Option<super::nonlinear::Resolution>,
}

/// Drives the model (linear or non-linear corners) with a record's `u_<corner>` columns from
/// rest at static equilibrium at its first sample; returns the requested channels.
/// A missing input column is an error naming the file and the column.
pub fn simulate_series(
    vehicle: &Vehicle,
    series: &crate::io::TimeSeries,
    channels: &[Channel],
) -> Result<Response, VehicleError> {
    let names = vehicle.input_columns();
    let mut u: Vec<&[f64]> = Vec::with_capacity(names.len());
    for name in &names {
        let col = series.column(name).ok_or_else(|| {
            VehicleError::Input(format!(
                "{}: missing column `{name}`",
                series.path.display()
            ))
        })?;
        u.push(col);
    }
    // A model failure is the vehicle's (its values), seen under this file's inputs.
    let resolved = if vehicle.is_linear() {
        simulate(vehicle, series.dt, &u, channels).map(|v| (v, None))
    } else {
        super::nonlinear::simulate_resolved(vehicle, series.dt, &u, channels)
            .map(|(v, r)| (v, Some(r)))
    };
    let (values, resolution) = resolved.map_err(|e| match e {
        VehicleError::Model(msg) => VehicleError::Invalid(format!(
            "{}: model: {msg} (inputs from {})",
            vehicle.path().display(),
            series.path.display()
        )),
        e => VehicleError::Input(format!("{}: {e}", series.path.display())),
    })?;
    for (ch, v) in channels.iter().zip(&values) {
        if let Some(k) = first_non_finite(v) {
            return Err(VehicleError::Invalid(format!(
                "{}: the response {} is not finite from t = {} s (is the sampling interval {} s \
                 too long for the model, or the input too large?)",
                series.path.display(),
                ch.name(vehicle),
                series.t.get(k).copied().unwrap_or(f64::NAN),
                series.dt
            )));
        }
    }
    Ok(Response {
        t: series.t.clone(),
        inputs: names
            .into_iter()
            .zip(u.iter().map(|c| c.to_vec()))
            .collect(),
        channels: channels.to_vec(),
        names: channels.iter().map(|c| c.name(vehicle)).collect(),
        values,
        resolution,
    })
}

/// Simulates the linear model and returns the state `(q, q̇)` at every sample (bounce m,
/// pitch rad, roll rad and their rates), from rest at static equilibrium under `u[·][0]`.
/// Allocates the result; for repeated runs use [`Simulator`].
pub fn simulate_states(
    vehicle: &Vehicle,
    dt: f64,
    u: &[&[f64]],
) -> Result<Vec<[f64; 6]>, VehicleError> {
    let n = vehicle.corners().len();
    let len = u.first().map_or(0, |c| c.len());
    let mut sim = Simulator::new(vehicle, dt, len, &[], &[])?;
    // Validates inputs and the vehicle.
    sim.run(vehicle, u, &mut [], None)?;
    let m = RigModel::new(vehicle);
    let mut bstep = Vec::new();
    let mut bout = vec![0.0; 3 * (6 + 2 * n)];
    base_matrices(&m, dt, &mut bstep, &mut bout)?;
    let u0: Vec<f64> = u.iter().map(|c| c[0]).collect();
    let q0 = m.equilibrium(&u0)?;
    let mut x = [q0[0], q0[1], q0[2], 0.0, 0.0, 0.0];
    let w = interleaved_inputs(u, dt, None);
    let mut out = Vec::with_capacity(len);
    for k in 0..len {
        out.push(x);
        if k + 1 < len {
            x = step_mv(&bstep, &w[2 * n * k..2 * n * (k + 2)], &x);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// NaN and both infinities are found at any position (block edges included) and nothing
    /// else is (the largest finite values, subnormals, −0).
    #[test]
    fn first_non_finite_finds_every_kind_at_any_position() {
        let mut v: Vec<f64> = (0..3000)
            .map(|i| match i % 5 {
                0 => f64::MAX,
                1 => -f64::MAX,
                2 => f64::MIN_POSITIVE / 8.0, // subnormal
                3 => -0.0,
                _ => -1.5e300,
            })
            .collect();
        assert_eq!(first_non_finite(&v), None);
        assert_eq!(first_non_finite(&[]), None);
        for at in [0, 1, 1023, 1024, 1025, 2999] {
            for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let keep = v[at];
                v[at] = bad;
                assert_eq!(first_non_finite(&v), Some(at), "{bad} at {at}");
                v[2999.min(at + 7)] = f64::NAN; // a later one does not matter
                assert_eq!(first_non_finite(&v), Some(at));
                v[2999.min(at + 7)] = 1.0;
                v[at] = keep;
            }
        }
    }

    /// The slopes are exact for polynomials of degree 6 (the window's degree) at every sample,
    /// the shifted end windows included, and for degree len − 1 on records shorter than 7; the
    /// Hermite hold built on them then reproduces cubics exactly between samples.
    #[test]
    fn slopes_are_exact_for_polynomials_of_the_window_degree() {
        let dt = 0.002;
        for len in [4usize, 5, 6, 7, 8, 13, 40] {
            let deg = (SLOPE_POINTS - 1).min(len - 1) as i32;
            let t0 = 0.013;
            let f = |t: f64| {
                (0..=deg)
                    .map(|p| (0.7 - 0.1 * p as f64) * (t / 0.03).powi(p))
                    .sum::<f64>()
            };
            let df = |t: f64| {
                (1..=deg)
                    .map(|p| (0.7 - 0.1 * p as f64) * p as f64 * (t / 0.03).powi(p - 1) / 0.03)
                    .sum::<f64>()
            };
            let u: Vec<f64> = (0..len).map(|k| f(t0 + k as f64 * dt)).collect();
            let mut m = vec![0.0; len];
            SlopeWeights::new(len).slopes(&u, dt, &mut m);
            for (k, mk) in m.iter().enumerate() {
                let want = df(t0 + k as f64 * dt);
                assert!(
                    (mk - want).abs() < 1e-8 * (1.0 + want.abs()),
                    "len {len}, k {k}: {mk} vs {want}"
                );
            }
        }
        // Inside, the weights are the sixth-order central difference.
        let w = node_derivative(SLOPE_POINTS, 3);
        for (node, c) in [0, 1, 2, 4, 5, 6].into_iter().zip(CENTRAL_SLOPE) {
            assert!(
                (w[node] - c).abs() < 1e-15,
                "node {node}: {} vs {c}",
                w[node]
            );
        }
        assert!(w[3].abs() < 1e-15);
        // A cubic through Hermite: values between samples exact.
        let cubic = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t + 3.0 * t * t * t;
        let u: Vec<f64> = (0..10).map(|k| cubic(k as f64 * 0.1)).collect();
        let mut m = vec![0.0; 10];
        SlopeWeights::new(10).slopes(&u, 0.1, &mut m);
        let c = hermite_coefficients(0.1);
        let f = [u[4], m[4], u[5], m[5]];
        let s = 0.3;
        let v: f64 = (0..4)
            .map(|i| (c[i][0] + s * (c[i][1] + s * (c[i][2] + s * c[i][3]))) * f[i])
            .sum();
        assert!((v - cubic(0.43)).abs() < 1e-12, "{v}");
    }

    fn m151() -> Vehicle {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml");
        let text = std::fs::read_to_string(&p).expect("fixture");
        Vehicle::from_toml(&text, &p).expect("valid fixture")
    }

    fn inputs(n: usize, len: usize, dt: f64) -> Vec<Vec<f64>> {
        (0..n)
            .map(|c| {
                (0..len)
                    .map(|k| {
                        let t = k as f64 * dt;
                        0.01 * (2.0 * std::f64::consts::PI * (1.1 + 0.6 * c as f64) * t).sin()
                            + 0.002 * (2.0 * std::f64::consts::PI * 9.0 * t + c as f64).cos()
                    })
                    .collect()
            })
            .collect()
    }

    /// Any channel subset, in any order (positions and accelerations mixed, so the output
    /// tiles are made differently), gives the same outputs and sensitivities as the full
    /// list, for parameters that do and do not move the sensors.
    #[test]
    fn channel_subsets_in_any_order_match_the_full_list() {
        let v = m151();
        let dt = 2e-3;
        let len = BLOCK + 300;
        let u = inputs(4, len, dt);
        let u: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
        let names = ["body.cg_x", "corner.fl.spring", "body.mass", "corner.rr.y"];
        let groups: Vec<Vec<ParamId>> = names.iter().map(|n| vec![v.param(n).unwrap()]).collect();
        let run = |channels: &[Channel]| {
            let mut sim = Simulator::new(&v, dt, len, channels, &groups).unwrap();
            let mut out = vec![0.0; sim.outputs_len()];
            let mut jac = vec![0.0; sim.jacobian_len()];
            sim.run(&v, &u, &mut out, Some(&mut jac)).unwrap();
            (out, jac)
        };
        let all = Channel::all(&v);
        let (out, jac) = run(&all);
        let pick = [
            Channel::SensorAz(0),
            Channel::Bounce,
            Channel::PitchAcc,
            Channel::SensorZ(0),
            Channel::Roll,
        ];
        let (out_s, jac_s) = run(&pick);
        let mut nonzero = vec![0; groups.len()];
        for (ci, ch) in pick.iter().enumerate() {
            let full = all.iter().position(|c| c == ch).unwrap();
            assert!(
                out_s[ci * len..][..len] == out[full * len..][..len],
                "{ch:?}"
            );
            for (g, nz) in nonzero.iter_mut().enumerate() {
                let a = &jac_s[(g * pick.len() + ci) * len..][..len];
                let b = &jac[(g * all.len() + full) * len..][..len];
                assert!(a == b, "{} / {ch:?}", names[g]);
                *nz += usize::from(b.iter().any(|x| *x != 0.0));
            }
        }
        // Every parameter moves most of the picked channels (roll is symmetric in cg_x).
        assert!(nonzero.iter().all(|&c| c >= 4), "{nonzero:?}");
    }

    /// The direct part of ∂q̈ in physical sources, `Λ q̈ + Σ a_k b_kᵀ (x, u, u̇)`, equals the
    /// closed form `[∂A_l | ∂B_l | ∂E_l]` (with ∂M⁻¹ = −M⁻¹ ∂M M⁻¹, the module docs of
    /// `sensitivity`) for every rig-mode parameter of the M151, to rounding; a mass or inertia
    /// needs one row of q̈ and no ψ, a spring or damper one ψ of four terms (its corner's
    /// deflection or deflection rate).
    #[test]
    fn direct_part_splits_exactly_into_few_sources() {
        let v = m151();
        let model = RigModel::new(&v);
        let n = model.corners();
        let (a, _, _) = model.state_space();
        let mut names: Vec<String> = ["mass", "iyy", "ixx", "cg_x", "cg_y"]
            .iter()
            .map(|f| format!("body.{f}"))
            .collect();
        for c in v.corners() {
            for f in ["spring", "damper", "x", "y"] {
                names.push(format!("corner.{}.{f}", c.name));
            }
        }
        for name in &names {
            let d = GroupDerivative::new(&model, &v, &[v.param(name).unwrap()]);
            let minv: [f64; 3] = std::array::from_fn(|r| 1.0 / model.mass[r]);
            let dminv: [f64; 3] = std::array::from_fn(|r| -d.dmass[r] * minv[r] * minv[r]);
            // Closed form: ∂(M⁻¹ [−K −C B_k B_c]) and the model's [A_l | M⁻¹B_k | M⁻¹B_c].
            let full = |r: usize, c: usize| -> (f64, f64) {
                let (m, dm) = match c {
                    0..3 => (-model.k[(r, c)], -d.dk[(r, c)]),
                    3..6 => (-model.c[(r, c - 3)], -d.dc[(r, c - 3)]),
                    _ if c < 6 + n => (model.bk[(r, c - 6)], d.dbk[(r, c - 6)]),
                    _ => (model.bc[(r, c - 6 - n)], d.dbc[(r, c - 6 - n)]),
                };
                (dminv[r] * m + minv[r] * dm, minv[r] * m)
            };
            let (lam, ak, bk) = direct_split(&d, &model.mass);
            let mut top: f64 = 0.0;
            let mut err: f64 = 0.0;
            for r in 0..3 {
                for c in 0..6 + 2 * n {
                    let (want, q) = full(r, c);
                    if c < 6 {
                        assert_eq!(q, a[(r + 3, c)], "{name}: A_l");
                    }
                    let got =
                        lam[r] * q + ak.iter().zip(&bk).map(|(a, b)| a[r] * b[c]).sum::<f64>();
                    top = top.max(want.abs());
                    err = err.max((got - want).abs());
                }
            }
            assert!(
                top > 0.0 && err <= 1e-13 * top,
                "{name}: {err:e} of {top:e}"
            );
            let terms: Vec<usize> = bk
                .iter()
                .map(|b| b.iter().filter(|x| **x != 0.0).count())
                .collect();
            let field = name.rsplit('.').next().unwrap();
            match field {
                "mass" | "iyy" | "ixx" => {
                    assert!(terms.is_empty(), "{name}: {terms:?}");
                    assert_eq!(lam.iter().filter(|x| **x != 0.0).count(), 1, "{name}");
                }
                "spring" | "damper" => {
                    assert_eq!(terms, [4], "{name}");
                    assert_eq!(lam, [0.0; 3], "{name}");
                }
                _ => assert!(!terms.is_empty() && terms.len() <= 3, "{name}: {terms:?}"),
            }
        }
    }

    /// The low-rank split of ∂q̈'s direct part: rank one, two and three, and zero, each
    /// reproducing the matrix to rounding; full rank keeps the rows themselves.
    #[test]
    fn low_rank_split_has_the_rank_and_reproduces_the_matrix() {
        let g = [1.0, -1.2, 0.7];
        let h: Vec<f64> = (0..14).map(|c| ((c * 7 % 5) as f64 - 2.0) * 1e-3).collect();
        let e: Vec<f64> = (0..14).map(|c| if c == 6 { 1.0 } else { 0.0 }).collect();
        let outer = |a: &[f64; 3], b: &[f64]| DMatrix::from_fn(3, 14, |r, c| a[r] * b[c]);
        let one = outer(&g, &h);
        let two = &one + outer(&[0.0, 2.0, 1.0], &e);
        let three = &two + outer(&[1.0, 0.0, 0.0], &[0.5; 14]);
        for (d, rank) in [
            (one, 1),
            (two, 2),
            (three.clone(), 3),
            (DMatrix::zeros(3, 14), 0),
        ] {
            let (a, b) = low_rank(&d);
            assert_eq!(a.len(), rank);
            let top = d.amax().max(1e-300);
            for r in 0..3 {
                for c in 0..14 {
                    let v: f64 = a.iter().zip(&b).map(|(ak, bk)| ak[r] * bk[c]).sum();
                    assert!(
                        (v - d[(r, c)]).abs() <= 1e-15 * top,
                        "rank {rank}: ({r}, {c})"
                    );
                }
            }
        }
        let (_, b) = low_rank(&three);
        for (r, row) in b.iter().enumerate() {
            assert!(row.iter().zip(three.row(r).iter()).all(|(x, y)| x == y));
        }
    }

    /// A stiff system (‖A h‖₁ = 1e9, like the rig's oil column): the interval is halved just
    /// until ‖A h'‖₁ ≤ 1/2 (32 times). Before, the count was capped wrongly and ran to 60
    /// halvings, and the slow mode's Φ and Γ came out 1e-3 off; now 2e-8 and 1e-8 against
    /// the closed forms of a diagonal A (the doublings cost about that much at this
    /// stiffness, which is why the rig plant keeps the Padé block exponential of
    /// `signal::lti`).
    #[test]
    fn van_loan_scales_stiff_systems_far_enough() {
        let (fast, slow, h) = (1e12, 3.0, 1e-3);
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-fast, -slow]));
        let g = DMatrix::identity(2, 2);
        let (phi, gam) = van_loan(&a, &g, h).unwrap();
        for (i, lam) in [fast, slow].into_iter().enumerate() {
            let x = lam * h;
            let e = (-x).exp();
            let g0 = (1.0 - e) / lam;
            let g1 = h * (1.0 / x - (1.0 - e) / (x * x));
            let (ep, e0, e1) = (
                (phi[(i, i)] - e).abs(),
                (gam[0][(i, i)] - g0).abs() / g0,
                (gam[1][(i, i)] - g1).abs() / g1,
            );
            assert!(
                ep <= 1e-7 && e0 <= 1e-7 && e1 <= 1e-7,
                "λ {lam:e}: {ep:e} {e0:e} {e1:e}"
            );
        }
    }

    /// The scaled Taylor evaluation agrees with the Padé exponential of the Van Loan block
    /// matrix, at sample rates from 5 kHz down to 20 Hz (where scaling and squaring work).
    #[test]
    fn van_loan_matches_the_block_exponential() {
        let m = RigModel::new(&m151());
        let (a, _, _) = m.state_space();
        let mut bq = DMatrix::zeros(6, 3);
        for r in 0..3 {
            bq[(r + 3, r)] = 1.0 / m.mass[r];
        }
        for h in [2e-4, 1e-3, 2e-3, 1e-2, 5e-2] {
            let (phi, gam) = van_loan(&a, &bq, h).unwrap();
            let (phi_r, gam_r) = van_loan_block(&a, &bq, h);
            let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).amax() / y.amax();
            assert!(rel(&phi, &phi_r) < 1e-13, "h {h}: Φ {}", rel(&phi, &phi_r));
            for j in 0..4 {
                assert!(
                    rel(&gam[j], &gam_r[j]) < 1e-12,
                    "h {h}: Γ{j} {}",
                    rel(&gam[j], &gam_r[j])
                );
            }
        }
    }

    /// The AVX2 modal recursion is the portable one bit for bit, for odd and even chunk
    /// lengths, with and without the final step.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_modal_recursion_matches_the_portable_one_bit_for_bit() {
        if !fma_available() {
            return;
        }
        let bl = [
            [0.99, 0.013, -0.021, 0.985],
            [0.97, -0.04, 0.05, 0.96],
            [0.9, 0.0, 0.0, 0.7],
        ];
        const S: usize = 128;
        for cnt in [1usize, 2, 3, 7, 8, 128] {
            for steps in [cnt, cnt - 1] {
                let f: Vec<f64> = (0..6 * S).map(|i| ((i * 17) as f64).sin()).collect();
                let run = |avx: bool| {
                    let mut out = vec![f64::NAN; 6 * S];
                    let mut s = [0.3, -0.2, 0.1, 0.7, -0.5, 0.25];
                    if avx {
                        // SAFETY: checked above; the rows hold `S ≥ cnt` values each.
                        unsafe {
                            modal_recurse_avx2::<S, S>(&bl, &f, &mut out, (cnt, steps), &mut s)
                        };
                    } else {
                        modal_recurse_portable::<true>(
                            &bl,
                            (&f, S),
                            (&mut out, S),
                            (cnt, steps),
                            &mut s,
                        );
                    }
                    (out, s)
                };
                let (a, b) = (run(true), run(false));
                let bits = |v: &(Vec<f64>, [f64; 6])| -> Vec<u64> {
                    v.0.iter().chain(&v.1).map(|x| x.to_bits()).collect()
                };
                assert_eq!(bits(&a), bits(&b), "cnt {cnt} steps {steps}");
                for r in 0..6 {
                    assert!(
                        a.0[r * S..r * S + cnt].iter().all(|x| x.is_finite()),
                        "cnt {cnt}"
                    );
                    assert!(
                        a.0[r * S + cnt..(r + 1) * S].iter().all(|x| x.is_nan()),
                        "cnt {cnt}"
                    );
                }
            }
        }
    }

    /// The streamed Jacobian equals the buffered one bit for bit, and both (and the outputs)
    /// equal the physical-basis (dense) recursion to rounding.
    #[test]
    fn streamed_and_modal_sensitivities_match_buffered_and_dense() {
        let v = m151();
        let dt = 2e-3;
        let len = 3 * BLOCK + 77;
        let u = inputs(4, len, dt);
        let u: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
        let channels = Channel::all(&v);
        let names = [
            "body.mass",
            "body.cg_x",
            "corner.fl.spring",
            "corner.rr.damper",
        ];
        let groups: Vec<Vec<ParamId>> = names.iter().map(|n| vec![v.param(n).unwrap()]).collect();
        let mut sim = Simulator::new(&v, dt, len, &channels, &groups).unwrap();
        let mut out = vec![0.0; sim.outputs_len()];
        let mut jac = vec![0.0; sim.jacobian_len()];
        sim.run(&v, &u, &mut out, Some(&mut jac)).unwrap();
        let nch = channels.len();
        let mut streamed = vec![f64::NAN; jac.len()];
        let mut out2 = vec![0.0; out.len()];
        let mut blocks = 0;
        sim.run_streaming(&v, &u, &mut out2, &mut |b| {
            blocks += 1;
            for g in 0..groups.len() {
                for c in 0..nch {
                    let o = (g * nch + c) * len + b.start;
                    streamed[o..o + b.len].copy_from_slice(b.column(g, c));
                }
            }
        })
        .unwrap();
        assert_eq!(blocks, 4);
        assert_eq!(out, out2);
        assert!(jac
            .iter()
            .zip(&streamed)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        // The same model through the dense recursion: an independent basis.
        let model = RigModel::new(&v);
        let (a, _, _) = model.state_space();
        let a6 = nalgebra::Matrix6::from_fn(|r, c| a[(r, c)]);
        let mut bstep = Vec::new();
        let mut bout = vec![0.0; 3 * 14];
        base_matrices(&model, dt, &mut bstep, &mut bout).unwrap();
        let phi6 = nalgebra::Matrix6::from_fn(|r, c| bstep[24 * 4 + c * 6 + r]);
        assert!(super::super::modal::modal_form(&model, &a6, &phi6).is_some());
        let mut dense = Simulator::new(&v, dt, len, &channels, &groups).unwrap();
        dense.force_dense = true;
        let mut jd = vec![0.0; jac.len()];
        dense.run(&v, &u, &mut out2, Some(&mut jd)).unwrap();
        // (largest |a − b|, largest |b|) over one channel's samples.
        let gap = |a: &[f64], b: &[f64]| {
            let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = a
                .iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            (err, scale)
        };
        // The outputs too: the modal state pass against the physical-basis one.
        for c in 0..nch {
            let r = c * len..(c + 1) * len;
            let (err, scale) = gap(&out[r.clone()], &out2[r]);
            assert!(err <= 1e-12 * scale, "channel {c}: {err} of {scale}");
        }
        for g in 0..groups.len() {
            for c in 0..nch {
                let r = (g * nch + c) * len..(g * nch + c + 1) * len;
                let (err, scale) = gap(&jac[r.clone()], &jd[r]);
                assert!(
                    err <= 1e-9 * scale,
                    "group {g} channel {c}: {err} of {scale}"
                );
            }
        }
    }
}
