//! Comfort-optimal design: minimise the comfort index over chosen parameters within their
//! bounds, subject to suspension working space (peak or r.m.s. deflection at every corner
//! under a limit) and road holding (r.m.s. dynamic tire load under a fraction of the static
//! load at every corner).
//!
//! The problem ([`DesignModel`]: parameters → index, travel and tire loads) is separate from
//! the solver ([`optimize`]), a sequential quadratic programming method:
//!
//! - variables scaled to the unit box, z = (p − lo)/(hi − lo); objective f = J/J(p0),
//!   constraints g_j = value_j / limit_j − 1 ≤ 0;
//! - a peak deflection is a maximum over samples, max_k |d_k(z)| — not differentiable where
//!   the maximising sample changes. It is treated as the semi-infinite constraint it is:
//!   every sample is its own smooth constraint ±d_k/limit − 1 ≤ 0, and at each iterate the
//!   QP carries the near-peak ones (the largest local maxima of |d| within [`LOBE_BAND`] of
//!   the peak, each with [`NEIGHBOURS`] samples a side, plus every sample that carried a
//!   multiplier in the last QP). So the step sees every piece of the max it can land on, the
//!   multipliers of the pieces combine their gradients (an element of the generalised
//!   gradient of the peak), and the exact peak over all samples is what the merit function
//!   and the feasibility test use;
//! - gradients by finite differences of the model's responses (central, or second-order
//!   one-sided next to a bound), 2n model runs per iteration, in parallel; the sample
//!   pieces are differentiated at their fixed sample index, where they are smooth. The
//!   model's noise is estimated once at the start (Moré & Wild's difference table); a noisy
//!   model gets the step that balances noise and truncation error, and a KKT floor below
//!   which it ends `noise_limited` rather than iterating on noise;
//! - each step solves the QP `min ½ dᵀBd + ∇fᵀd + ρ t  s.t.  c + A d ≤ t, t ≥ 0, box and
//!   trust region on d` with clarabel (`qp`; the elastic variable t keeps it feasible);
//!   B is a damped (Powell) BFGS approximation of the Lagrangian Hessian; steps are
//!   accepted by an Armijo line search on the ℓ1 merit function f + μ Σ max(0, g_j), with a
//!   second-order correction (minimum-norm projection onto the constraints linearised with
//!   the trial point's values) before backtracking;
//! - convergence: the scaled KKT residual (projected Lagrangian gradient and
//!   complementarity, relative to 1 + ‖∇f‖∞) under `tolerance` *and* every exact constraint
//!   within `feasibility` of its limit. A first-order point that misses the feasibility
//!   tolerance gets a feasibility polish (minimum-norm step onto the linearised constraints
//!   with a small margin) and is checked again.
//!
//! [`pareto_front`] repeats the optimisation over a range of travel limits to give the
//! comfort–travel trade-off curve, monotone by construction (`pareto`).

use std::collections::{BTreeMap, BTreeSet};

use rayon::prelude::*;
use serde::Serialize;

use super::noise::{central_step, multiples, noise_level, NOISE_POINTS, NOISE_SPACING};
use super::problem::{describe, Bounds};
use super::{Progress, SensitivityError};

mod pareto;
mod qp;
mod starts;

pub use pareto::{pareto_front, ParetoPoint};
use qp::{identity, Qp, QpSolution};
pub use starts::{
    optimize_from_starts, start_points, MultiStartResult, StartOutcome, StartSettings, MAX_STARTS,
};

/// What a design evaluation returns.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignResponse {
    /// The comfort index J (m/s²).
    pub index: f64,
    /// Peak |suspension deflection| per corner, m.
    pub travel_peak: Vec<f64>,
    /// R.m.s. suspension deflection per corner, m.
    pub travel_rms: Vec<f64>,
    /// R.m.s. dynamic tire load over static load, per corner (empty if the model has no
    /// tires, e.g. rig mode).
    pub tire_load_ratio: Vec<f64>,
    /// The signed suspension deflection of every corner at every sample, m, whose largest
    /// magnitude is `travel_peak`. The optimiser then treats each sample as a smooth
    /// constraint of its own; empty when the model gives only the peaks, which are then
    /// taken as smooth functions of the parameters.
    pub travel_samples: Vec<Vec<f64>>,
}

/// A design problem: the model evaluated at a parameter vector.
///
/// The optimiser differentiates the responses by finite differences, so they should be
/// continuous in the parameters at the scale of [`SqpSettings::fd_step`]: a response with
/// small jumps (e.g. a fixed-step integration across a contact discontinuity) limits the
/// KKT residual that can be reached to about jump / step.
pub trait DesignModel: Sync {
    /// Parameter names.
    fn names(&self) -> &[String];
    /// Corner names (for the constraint names).
    fn corners(&self) -> &[String];
    /// Evaluates the design at `p` (physical units).
    fn respond(&self, p: &[f64]) -> Result<DesignResponse, SensitivityError>;
}

/// Which travel measure the working-space constraint limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TravelMeasure {
    /// Peak |deflection|.
    Peak,
    /// R.m.s. deflection.
    Rms,
}

/// The constraint limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignLimits {
    /// Suspension working space: the travel measure must stay under this, m.
    pub travel: f64,
    /// Which measure.
    pub measure: TravelMeasure,
    /// Road holding: r.m.s. dynamic tire load / static load must stay under this.
    pub tire_load_fraction: f64,
}

impl DesignLimits {
    fn validate(&self) -> Result<(), SensitivityError> {
        if !(self.travel.is_finite() && self.travel > 0.0) {
            return Err(SensitivityError::Invalid(format!(
                "travel limit must be positive, got {} m",
                self.travel
            )));
        }
        if !(self.tire_load_fraction.is_finite() && self.tire_load_fraction > 0.0) {
            return Err(SensitivityError::Invalid(format!(
                "tire load fraction must be positive, got {}",
                self.tire_load_fraction
            )));
        }
        Ok(())
    }
}

/// Solver settings (validated by [`optimize`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpSettings {
    /// Iteration limit (SQP steps, including feasibility polishes).
    pub max_iterations: usize,
    /// Converged when the scaled KKT residual — the ∞-norm of the Lagrangian gradient
    /// projected on the unit box and of the complementarity λ_r·max(0, −g_r), relative to
    /// 1 + ‖∇f‖∞ for f = J/J(p0) on the unit box — is below this (and the constraints hold
    /// to `feasibility`). In (0, 0.1).
    pub tolerance: f64,
    /// Largest constraint violation accepted at convergence, relative to the limits:
    /// value ≤ limit·(1 + feasibility), exact (the peak over all samples). In (0, 0.1).
    pub feasibility: f64,
    /// Initial trust-region radius (unit-box scale), in (0, 1].
    pub trust_radius: f64,
    /// Finite-difference step (unit-box scale), in (0, 0.01]; raised for a model whose
    /// responses are noisy at this scale (see [`optimize`]).
    pub fd_step: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iterations: 40,
            tolerance: 1e-6,
            feasibility: 1e-6,
            trust_radius: 0.3,
            fd_step: 1e-6,
        }
    }
}

impl SqpSettings {
    /// Checks every field against its range (an error naming the setting).
    pub fn validate(&self) -> Result<(), SensitivityError> {
        let bad = |what: &str, v: f64, range: &str| {
            Err(SensitivityError::Invalid(format!(
                "SQP setting {what} = {v} is out of range {range}"
            )))
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "(≥ 1)");
        }
        if !(self.tolerance > 0.0 && self.tolerance < 0.1) {
            return bad("tolerance", self.tolerance, "(0, 0.1)");
        }
        if !(self.feasibility > 0.0 && self.feasibility < 0.1) {
            return bad("feasibility", self.feasibility, "(0, 0.1)");
        }
        if !(self.trust_radius > 0.0 && self.trust_radius <= 1.0) {
            return bad("trust_radius", self.trust_radius, "(0, 1]");
        }
        if !(self.fd_step > 0.0 && self.fd_step <= 0.01) {
            return bad("fd_step", self.fd_step, "(0, 0.01]");
        }
        Ok(())
    }
}

/// How the optimisation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DesignStatus {
    /// The KKT residual is under the tolerance and every constraint holds to the
    /// feasibility tolerance (exactly evaluated).
    Converged,
    /// Feasible, and the KKT residual is under the floor the model's noise allows
    /// (`kkt_floor`, from the estimated `noise`) but not under `tolerance`: first-order
    /// optimal as far as the model's responses resolve (e.g. a fixed-step simulation
    /// across a discontinuity, whose responses jump slightly with the parameters).
    NoiseLimited,
    /// The iteration limit was reached before convergence (the last iterate is reported;
    /// `max_violation` says whether it is feasible).
    MaxIterations,
    /// No further progress (the trust region collapsed) at a feasible point that is not
    /// first-order optimal.
    Stalled,
    /// No point within the feasibility tolerance was found: the linearised constraints
    /// cannot be met within the bounds, or progress stopped at an infeasible point (the
    /// best compromise is reported).
    Infeasible,
}

impl DesignStatus {
    /// The status's name in `optimize.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::NoiseLimited => "noise_limited",
            Self::MaxIterations => "max_iterations",
            Self::Stalled => "stalled",
            Self::Infeasible => "infeasible",
        }
    }
}

/// Serialised as [`DesignStatus::as_str`], the one place the names are spelled.
impl Serialize for DesignStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// One optimised parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignParameter {
    /// Name.
    pub name: String,
    /// Start value.
    pub initial: f64,
    /// Optimum.
    pub value: f64,
    /// Bounds `[lo, hi]`.
    pub bounds: [f64; 2],
    /// True when the optimum is at a bound (within 0.1 % of the range).
    pub at_bound: bool,
}

/// One sample of a peak constraint that carries a multiplier at the optimum (a piece of
/// the max the optimum rests on).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeakSample {
    /// Sample index in the response.
    pub sample: usize,
    /// The signed deflection there, m.
    pub deflection: f64,
    /// Its Lagrange multiplier (of ±d_k/limit − 1 ≤ 0).
    pub multiplier: f64,
}

/// One constraint at the optimum.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstraintValue {
    /// Name, e.g. `travel_peak.fl` or `tire_load.rr`.
    pub name: String,
    /// Value (m, or the load ratio).
    pub value: f64,
    /// Limit.
    pub limit: f64,
    /// Active: within 0.1 % of the limit, or violated.
    pub active: bool,
    /// Lagrange multiplier of the normalised constraint value/limit − 1 ≤ 0 (for a peak:
    /// the sum over its samples).
    pub multiplier: f64,
    /// For a peak constraint, the samples carrying a multiplier (empty for smooth
    /// constraints).
    pub samples: Vec<PeakSample>,
}

/// The result of [`optimize`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignResult {
    /// How it ended.
    pub status: DesignStatus,
    /// SQP iterations (steps, including feasibility polishes).
    pub iterations: usize,
    /// Model evaluations.
    pub evaluations: usize,
    /// J at the start, m/s².
    pub index_initial: f64,
    /// J at the optimum, m/s².
    pub index: f64,
    /// Scaled KKT residual at the returned point (see [`SqpSettings::tolerance`]).
    pub kkt_residual: f64,
    /// Largest relative constraint violation max(0, value/limit − 1) at the returned point.
    pub max_violation: f64,
    /// Estimated relative noise of the model's responses (non-smoothness at the scale of
    /// the finite differences; about 1e-15 for a smooth model), see [`optimize`].
    pub noise: f64,
    /// The finite-difference step used (unit-box scale).
    pub fd_step: f64,
    /// The KKT residual the noise allows (status `noise_limited` below it).
    pub kkt_floor: f64,
    /// The parameters.
    pub parameters: Vec<DesignParameter>,
    /// Every constraint at the optimum.
    pub constraints: Vec<ConstraintValue>,
}

impl DesignResult {
    /// The optimum parameter vector.
    pub fn optimum(&self) -> Vec<f64> {
        self.parameters.iter().map(|p| p.value).collect()
    }
}

/// Near-peak local maxima of |d| within this fraction of the limit below the peak are
/// carried as constraint pieces.
pub const LOBE_BAND: f64 = 0.05;

/// At most this many local maxima (the largest) per peak constraint.
const MAX_LOBES: usize = 12;

/// Samples on each side of a local maximum carried with it. As the design moves, a lobe's
/// maximum moves in time; with one neighbour the QP lost it after a sample and crept along
/// the constraint (the identified M151's design: 94 SQP iterations; with two, 15 to the same
/// optimum; with four the 8-corner truck fared worse).
pub const NEIGHBOURS: usize = 2;

/// Penalty on the elastic variable of the step QP (the objective is O(1)).
const RHO: f64 = 1e4;

/// Row multipliers above this are carried to the next iterate's piece set and reported.
const LAMBDA_CARRY: f64 = 1e-7;

/// Feasibility polishes allowed per optimisation.
const MAX_POLISHES: usize = 8;

/// A constraint piece: a smooth function whose maximum (over the pieces of a constraint)
/// is the constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Piece {
    /// Constraint j as a whole (smooth).
    Whole(usize),
    /// Sample k of peak constraint j, with the sign of the deflection there.
    Sample {
        /// Constraint (= corner).
        j: usize,
        /// Sample.
        k: usize,
        /// The deflection is negative (the piece is −d_k).
        negative: bool,
    },
}

impl Piece {
    fn constraint(self) -> usize {
        match self {
            Piece::Whole(j) | Piece::Sample { j, .. } => j,
        }
    }
}

/// One evaluated point.
#[derive(Debug, Clone)]
struct Point {
    z: Vec<f64>,
    f: f64,
    g: Vec<f64>,
    resp: DesignResponse,
    /// For a finite-difference point: the deflection samples (corner, sample) the pieces
    /// read, with `resp.travel_samples` emptied (corners × samples per point would hold
    /// 2n whole records at once); `None` keeps the whole record.
    kept: Option<BTreeMap<(usize, usize), f64>>,
}

impl Point {
    fn violation(&self) -> f64 {
        self.g.iter().fold(0.0_f64, |a, v| a.max(*v))
    }
    fn merit(&self, mu: f64) -> f64 {
        self.f + mu * self.g.iter().map(|v| v.max(0.0)).sum::<f64>()
    }
    /// The point with only the deflection samples `keep` (corner, sample) of its records.
    fn keeping(mut self, keep: &BTreeSet<(usize, usize)>) -> Self {
        let samples = std::mem::take(&mut self.resp.travel_samples);
        self.kept = Some(
            keep.iter()
                .filter_map(|&(j, k)| samples.get(j).and_then(|s| s.get(k)).map(|&v| ((j, k), v)))
                .collect(),
        );
        self
    }
}

/// One finite-difference column: the derivative of a value v along z_i is
/// (ca·v(a) + cb·v(b) + c0·v(base)) / h.
#[derive(Debug, Clone)]
struct FdColumn {
    a: Point,
    b: Point,
    ca: f64,
    cb: f64,
    c0: f64,
}

/// The finite-difference responses around a point.
#[derive(Debug, Clone)]
struct Derivatives {
    h: f64,
    cols: Vec<FdColumn>,
    gf: Vec<f64>,
}

struct Scaled<'a, M: DesignModel + ?Sized> {
    model: &'a M,
    bounds: &'a Bounds,
    limits: DesignLimits,
    j0: f64,
    /// Number of constraints (fixed by the start point).
    m: usize,
}

impl<M: DesignModel + ?Sized> Scaled<'_, M> {
    fn physical(&self, z: &[f64]) -> Vec<f64> {
        let mut p = vec![0.0; z.len()];
        self.bounds.from_unit(z, &mut p);
        p
    }
    fn travel<'r>(&self, r: &'r DesignResponse) -> &'r [f64] {
        match self.limits.measure {
            TravelMeasure::Peak => &r.travel_peak,
            TravelMeasure::Rms => &r.travel_rms,
        }
    }
    fn constraint_values(&self, r: &DesignResponse) -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = self
            .travel(r)
            .iter()
            .map(|&t| (t, self.limits.travel))
            .collect();
        v.extend(
            r.tire_load_ratio
                .iter()
                .map(|&t| (t, self.limits.tire_load_fraction)),
        );
        v
    }
    fn names(&self, r: &DesignResponse) -> Vec<String> {
        let prefix = match self.limits.measure {
            TravelMeasure::Peak => "travel_peak",
            TravelMeasure::Rms => "travel_rms",
        };
        let c = self.model.corners();
        let mut v: Vec<String> = (0..self.travel(r).len())
            .map(|i| format!("{prefix}.{}", c.get(i).map_or("?", String::as_str)))
            .collect();
        v.extend(
            (0..r.tire_load_ratio.len())
                .map(|i| format!("tire_load.{}", c.get(i).map_or("?", String::as_str))),
        );
        v
    }
    /// Whether the peak constraints are handled sample by sample.
    fn sampled(&self, r: &DesignResponse) -> bool {
        self.limits.measure == TravelMeasure::Peak
            && !r.travel_samples.is_empty()
            && r.travel_samples.len() == r.travel_peak.len()
            && r.travel_samples.iter().all(|s| !s.is_empty())
    }
    fn eval(&self, z: &[f64]) -> Result<Point, SensitivityError> {
        let p = self.physical(z);
        let resp = self.model.respond(&p)?;
        let f = resp.index / self.j0;
        let g: Vec<f64> = self
            .constraint_values(&resp)
            .iter()
            .map(|(v, l)| v / l - 1.0)
            .collect();
        if !f.is_finite() || g.iter().any(|v| !v.is_finite()) {
            return Err(SensitivityError::NonFinite {
                at: describe(self.model.names(), &p),
            });
        }
        if self.m != usize::MAX && g.len() != self.m {
            return Err(SensitivityError::Invalid(format!(
                "the design model returned {} constraints at {}, {} at the start",
                g.len(),
                describe(self.model.names(), &p),
                self.m
            )));
        }
        Ok(Point {
            z: z.to_vec(),
            f,
            g,
            resp,
            kept: None,
        })
    }
    /// The normalised value of a piece at a point.
    fn piece_value(&self, x: &Point, piece: Piece) -> Result<f64, SensitivityError> {
        match piece {
            Piece::Whole(j) => x.g.get(j).copied(),
            Piece::Sample { j, k, negative } => match &x.kept {
                Some(kept) => kept.get(&(j, k)),
                None => x.resp.travel_samples.get(j).and_then(|s| s.get(k)),
            }
            .map(|&d| (if negative { -d } else { d }) / self.limits.travel - 1.0),
        }
        .ok_or_else(|| {
            SensitivityError::Invalid(
                "the design model returned deflection records of varying length".into(),
            )
        })
    }
    /// Finite-difference responses around `x`, in parallel: central where the step fits in
    /// the unit box, else second-order one-sided into the box. The points keep the
    /// deflection samples of [`Self::pieces`]`(x, extra)` only: every piece the caller
    /// linearises or differentiates at `x` is among them when `extra` holds the pieces it
    /// carries (the previous linearisation's).
    fn derivatives(
        &self,
        x: &Point,
        h: f64,
        extra: &[Piece],
    ) -> Result<Derivatives, SensitivityError> {
        let n = x.z.len();
        let keep: BTreeSet<(usize, usize)> = self
            .pieces(x, extra)
            .into_iter()
            .filter_map(|p| match p {
                Piece::Sample { j, k, .. } => Some((j, k)),
                Piece::Whole(_) => None,
            })
            .collect();
        let cols: Vec<FdColumn> = (0..n)
            .into_par_iter()
            .map(|i| {
                let zi = x.z[i];
                let at = |offset: f64| {
                    let mut z = x.z.clone();
                    z[i] = (zi + offset).clamp(0.0, 1.0);
                    Ok::<Point, SensitivityError>(self.eval(&z)?.keeping(&keep))
                };
                if zi - h >= 0.0 && zi + h <= 1.0 {
                    Ok(FdColumn {
                        a: at(h)?,
                        b: at(-h)?,
                        ca: 0.5,
                        cb: -0.5,
                        c0: 0.0,
                    })
                } else if zi - h < 0.0 {
                    Ok(FdColumn {
                        a: at(h)?,
                        b: at(2.0 * h)?,
                        ca: 2.0,
                        cb: -0.5,
                        c0: -1.5,
                    })
                } else {
                    Ok(FdColumn {
                        a: at(-h)?,
                        b: at(-2.0 * h)?,
                        ca: -2.0,
                        cb: 0.5,
                        c0: 1.5,
                    })
                }
            })
            .collect::<Result<_, SensitivityError>>()?;
        let gf = cols
            .iter()
            .map(|c| (c.ca * c.a.f + c.cb * c.b.f + c.c0 * x.f) / h)
            .collect();
        Ok(Derivatives { h, cols, gf })
    }
    /// The gradient of a piece at the point `x` the derivatives were taken around.
    fn piece_gradient(
        &self,
        x: &Point,
        d: &Derivatives,
        piece: Piece,
    ) -> Result<Vec<f64>, SensitivityError> {
        let v0 = self.piece_value(x, piece)?;
        d.cols
            .iter()
            .map(|c| {
                let va = self.piece_value(&c.a, piece)?;
                let vb = self.piece_value(&c.b, piece)?;
                Ok((c.ca * va + c.cb * vb + c.c0 * v0) / d.h)
            })
            .collect()
    }
    /// The pieces the QP carries at `x`: every smooth constraint whole; for each sampled
    /// peak, its largest local maxima within [`LOBE_BAND`] of the peak with their
    /// neighbours; and `carry` (pieces with a multiplier at the previous iterate).
    fn pieces(&self, x: &Point, carry: &[Piece]) -> Vec<Piece> {
        let mut set = BTreeSet::new();
        let sampled = self.sampled(&x.resp);
        let nt = self.travel(&x.resp).len();
        for j in 0..x.g.len() {
            match x.resp.travel_samples.get(j) {
                Some(s) if sampled && j < nt => lobes(s, j, self.limits.travel, &mut set),
                _ => {
                    set.insert(Piece::Whole(j));
                }
            }
        }
        set.extend(carry.iter().copied());
        set.into_iter().collect()
    }
}

/// Inserts the largest local maxima of |s| within [`LOBE_BAND`]·limit of the peak (at most
/// [`MAX_LOBES`]), each with its neighbours, as pieces of constraint j.
fn lobes(s: &[f64], j: usize, limit: f64, out: &mut BTreeSet<Piece>) {
    let peak = s.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let floor = peak - LOBE_BAND * limit;
    let last = s.len().saturating_sub(1);
    let mut maxima: Vec<(f64, usize)> = (0..s.len())
        .filter(|&k| {
            let v = s[k].abs();
            v >= floor && (k == 0 || v >= s[k - 1].abs()) && (k == last || v >= s[k + 1].abs())
        })
        .map(|k| (s[k].abs(), k))
        .collect();
    maxima.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    maxima.truncate(MAX_LOBES);
    for (_, k) in maxima {
        let negative = s[k] < 0.0;
        for kk in k.saturating_sub(NEIGHBOURS)..=(k + NEIGHBOURS).min(last) {
            out.insert(Piece::Sample { j, k: kk, negative });
        }
    }
}

/// Sums the row multipliers of each constraint.
fn per_constraint(lambda: &[f64], pieces: &[Piece], m: usize) -> Vec<f64> {
    let mut out = vec![0.0; m];
    for (l, p) in lambda.iter().zip(pieces) {
        if let Some(v) = out.get_mut(p.constraint()) {
            *v += l.max(0.0);
        }
    }
    out
}

/// The scaled first-order (KKT) residual at `z` for row values `c`, gradients `a` and
/// multipliers `lambda` (≥ 0), over 1 + ‖∇f‖∞: the largest of
/// - per parameter, the Lagrangian gradient r_i = ∂f/∂z_i + Σ λ_r ∂c_r/∂z_i less the best
///   bound multiplier: r_i > 0 is balanced by the lower bound z_i ≥ 0 with complementarity
///   r_i·z_i, r_i < 0 by the upper bound with |r_i|·(1 − z_i), so the residual is
///   |r_i|·min(1, distance to that bound);
/// - the complementarity λ_r·max(0, −c_r) of every row.
fn kkt_residual(z: &[f64], gf: &[f64], c: &[f64], a: &[Vec<f64>], lambda: &[f64]) -> f64 {
    let scale = 1.0 + gf.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()));
    let mut r = 0.0_f64;
    for (i, (&zi, &gfi)) in z.iter().zip(gf).enumerate() {
        let gl = gfi
            + lambda
                .iter()
                .zip(a)
                .map(|(l, row)| l * row.get(i).copied().unwrap_or(0.0))
                .sum::<f64>();
        let distance = if gl > 0.0 { zi } else { 1.0 - zi };
        r = r.max(gl.abs() * distance.clamp(0.0, 1.0));
    }
    for (l, cr) in lambda.iter().zip(c) {
        r = r.max(l * (-cr).max(0.0));
    }
    r / scale
}

/// The linearisation of the pieces at a point.
struct Linear {
    pieces: Vec<Piece>,
    c: Vec<f64>,
    a: Vec<Vec<f64>>,
}

impl<M: DesignModel + ?Sized> Scaled<'_, M> {
    fn linearise(
        &self,
        x: &Point,
        d: &Derivatives,
        pieces: Vec<Piece>,
    ) -> Result<Linear, SensitivityError> {
        let c = pieces
            .iter()
            .map(|&p| self.piece_value(x, p))
            .collect::<Result<_, _>>()?;
        let a = pieces
            .iter()
            .map(|&p| self.piece_gradient(x, d, p))
            .collect::<Result<_, _>>()?;
        Ok(Linear { pieces, c, a })
    }

    /// The minimum-norm step from `base` (within the unit box) onto the linearised pieces
    /// `c + A d ≤ −margin`, evaluated.
    fn project(
        &self,
        base: &[f64],
        c: &[f64],
        a: &[Vec<f64>],
        margin: f64,
    ) -> Result<Option<Point>, SensitivityError> {
        let n = base.len();
        let target: Vec<f64> = c.iter().map(|v| v + margin).collect();
        let lower: Vec<f64> = base.iter().map(|z| -z).collect();
        let upper: Vec<f64> = base.iter().map(|z| 1.0 - z).collect();
        let eye = identity(n);
        let zero = vec![0.0; n];
        let qp = Qp {
            hessian: &eye,
            gradient: &zero,
            values: &target,
            jacobian: a,
            lower: &lower,
            upper: &upper,
            rho: 1e6,
        };
        let Some(s) = qp.solve()? else {
            return Ok(None);
        };
        let z: Vec<f64> = base
            .iter()
            .zip(&s.d)
            .map(|(a, b)| (a + b).clamp(0.0, 1.0))
            .collect();
        Ok(Some(self.eval(&z)?))
    }
}

/// What one optimisation run keeps between iterations.
struct State {
    x: Point,
    /// The feasible point of lowest index seen so far (the start, when feasible): the result
    /// when the run ends on an infeasible point (the penalty iteration may pass through
    /// infeasible points on its way).
    best_feasible: Option<Point>,
    d: Derivatives,
    /// Finite-difference step in use (unit-box scale).
    h: f64,
    /// KKT residual the model's noise allows (see [`noise_floor`]).
    floor: f64,
    b: Vec<Vec<f64>>,
    mu: f64,
    radius: f64,
    carry: Vec<Piece>,
    evaluations: usize,
}

/// Minimises the index of `model` from `p0` within `bounds` under `limits`.
pub fn optimize<M: DesignModel + ?Sized>(
    model: &M,
    p0: &[f64],
    bounds: &Bounds,
    limits: &DesignLimits,
    settings: &SqpSettings,
    progress: &dyn Progress,
) -> Result<DesignResult, SensitivityError> {
    limits.validate()?;
    settings.validate()?;
    let n = p0.len();
    if n == 0 || bounds.len() != n || model.names().len() != n {
        return Err(SensitivityError::Invalid(format!(
            "{n} start values, {} bounds, {} parameter names",
            bounds.len(),
            model.names().len()
        )));
    }
    for (i, &v) in p0.iter().enumerate() {
        if !(v >= bounds.lo[i] && v <= bounds.hi[i]) {
            return Err(SensitivityError::Invalid(format!(
                "start value {} = {v} is outside its bounds [{}, {}]",
                model.names()[i],
                bounds.lo[i],
                bounds.hi[i]
            )));
        }
    }
    let r0 = model.respond(p0)?;
    if !(r0.index.is_finite() && r0.index > 0.0) {
        return Err(SensitivityError::NonFinite {
            at: describe(model.names(), p0),
        });
    }
    let mut prob = Scaled {
        model,
        bounds,
        limits: *limits,
        j0: r0.index,
        m: usize::MAX,
    };
    let z0: Vec<f64> = (0..n)
        .map(|i| ((p0[i] - bounds.lo[i]) / (bounds.hi[i] - bounds.lo[i])).clamp(0.0, 1.0))
        .collect();
    let x = prob.eval(&z0)?;
    prob.m = x.g.len();
    let noise = prob.noise(&x)?;
    let (h, floor) = noise_floor(noise, settings);
    let d = prob.derivatives(&x, h, &[])?;
    let mut st = State {
        best_feasible: None,
        x,
        d,
        h,
        floor,
        b: identity(n),
        mu: 1.0,
        radius: settings.trust_radius,
        carry: Vec::new(),
        evaluations: 2 + 2 * NOISE_POINTS + 2 * n,
    };
    progress.start("design optimisation (SQP)", settings.max_iterations as u64);
    let (mut status, iterations, mut lin, mut lambda, mut kkt) =
        sqp_loop(&prob, &mut st, settings, progress)?;
    progress.finish();
    st.remember(settings.feasibility);
    if st.x.violation() > settings.feasibility {
        if let Some(best) = st.best_feasible.take() {
            // Stopped on an infeasible point after passing a feasible one: report that.
            st.d = prob.derivatives(&best, st.h, &[])?;
            st.evaluations += 2 * n;
            lin = prob.linearise(&best, &st.d, prob.pieces(&best, &[]))?;
            st.x = best;
            (lambda, kkt) = full_box_multipliers(&st, &lin)
                .unwrap_or_else(|| (vec![0.0; lin.c.len()], f64::INFINITY));
            if status == DesignStatus::Infeasible {
                status = DesignStatus::Stalled;
            }
        }
    }
    let mut result = assemble(&prob, p0, &st, status, iterations, &lin, &lambda, kkt);
    result.noise = noise;
    result.fd_step = st.h;
    result.kkt_floor = st.floor;
    Ok(result)
}

/// The SQP iteration; returns (status, iterations, the final linearisation, its row
/// multipliers, the KKT residual) with `st.x` the final point.
type LoopOutcome = (DesignStatus, usize, Linear, Vec<f64>, f64);

#[allow(clippy::needless_range_loop)] // the BFGS update reads best with indices
fn sqp_loop<M: DesignModel + ?Sized>(
    prob: &Scaled<'_, M>,
    st: &mut State,
    settings: &SqpSettings,
    progress: &dyn Progress,
) -> Result<LoopOutcome, SensitivityError> {
    let n = st.x.z.len();
    let mut iterations = 0;
    let mut polishes = 0;
    loop {
        st.remember(settings.feasibility);
        let lin = prob.linearise(&st.x, &st.d, prob.pieces(&st.x, &st.carry))?;
        let lower: Vec<f64> = st.x.z.iter().map(|z| (-z).max(-st.radius)).collect();
        let upper: Vec<f64> = st.x.z.iter().map(|z| (1.0 - z).min(st.radius)).collect();
        let qp = Qp {
            hessian: &st.b,
            gradient: &st.d.gf,
            values: &lin.c,
            jacobian: &lin.a,
            lower: &lower,
            upper: &upper,
            rho: RHO,
        }
        .solve()?;
        let violation = st.x.violation();
        let Some(QpSolution { d, lambda, elastic }) = qp else {
            // Numerical trouble in the QP: retry in a smaller trust region.
            let kkt = f64::INFINITY;
            if st.radius < 1e-10 || iterations >= settings.max_iterations {
                let s = if iterations >= settings.max_iterations {
                    DesignStatus::MaxIterations
                } else if violation <= settings.feasibility {
                    DesignStatus::Stalled
                } else {
                    DesignStatus::Infeasible
                };
                let m = lin.c.len();
                return Ok((s, iterations, lin, vec![0.0; m], kkt));
            }
            st.radius *= 0.25;
            iterations += 1;
            progress.advance(1);
            continue;
        };
        let mut kkt = kkt_residual(&st.x.z, &st.d.gf, &lin.c, &lin.a, &lambda);
        let mut lambda = lambda;
        // Where the trust region binds, the QP multipliers carry its multipliers too: the
        // first-order test also tries those of the QP over the whole box.
        if st.radius < 1.0 && kkt > settings.tolerance {
            if let Some((lam_full, kkt_full)) = full_box_multipliers(st, &lin) {
                if kkt_full < kkt {
                    kkt = kkt_full;
                    lambda = lam_full;
                }
            }
        }
        if kkt <= settings.tolerance && violation <= settings.feasibility {
            return Ok((DesignStatus::Converged, iterations, lin, lambda, kkt));
        }
        if kkt <= st.floor && violation <= settings.feasibility {
            return Ok((DesignStatus::NoiseLimited, iterations, lin, lambda, kkt));
        }
        if iterations >= settings.max_iterations {
            if violation > settings.feasibility {
                // Final feasibility polish: end on a feasible point if a minimum-norm
                // correction onto the linearised constraints reaches one.
                if let Some(lin) = final_polish(prob, st, &lin, settings)? {
                    let (lambda, kkt) = full_box_multipliers(st, &lin)
                        .unwrap_or_else(|| (vec![0.0; lin.c.len()], f64::INFINITY));
                    return Ok((DesignStatus::MaxIterations, iterations, lin, lambda, kkt));
                }
            }
            let (lambda, kkt) = full_box_multipliers(st, &lin).unwrap_or((lambda, kkt));
            return Ok((DesignStatus::MaxIterations, iterations, lin, lambda, kkt));
        }
        let step_norm = d.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        // Locally infeasible: the linearised constraints cannot be met within the box
        // and the step has vanished.
        if elastic > 0.5 * settings.feasibility
            && step_norm < settings.tolerance
            && violation > settings.feasibility
        {
            return Ok((DesignStatus::Infeasible, iterations, lin, lambda, kkt));
        }
        if st.radius < 1e-10 {
            let s = if violation <= settings.feasibility {
                DesignStatus::Stalled
            } else {
                DesignStatus::Infeasible
            };
            let (lambda, kkt) = full_box_multipliers(st, &lin).unwrap_or((lambda, kkt));
            return Ok((s, iterations, lin, lambda, kkt));
        }
        iterations += 1;
        progress.advance(1);
        // Feasibility polish: first-order optimal but a constraint misses the tolerance.
        if kkt <= settings.tolerance.max(st.floor) && polishes < MAX_POLISHES {
            polishes += 1;
            let mut polished = None;
            for margin in [0.25, 1.0, 4.0] {
                let Some(xp) =
                    prob.project(&st.x.z, &lin.c, &lin.a, margin * settings.feasibility)?
                else {
                    continue;
                };
                st.evaluations += 1;
                if xp.violation() < violation {
                    polished = Some(xp);
                    break;
                }
            }
            if let Some(xp) = polished {
                st.d = prob.derivatives(&xp, st.h, &lin.pieces)?;
                st.evaluations += 2 * n;
                st.x = xp;
                st.carry = carried(&lin.pieces, &lambda);
                continue;
            }
        }
        let lam_j = per_constraint(&lambda, &lin.pieces, st.x.g.len());
        st.mu = st
            .mu
            .max(2.0 * lam_j.iter().fold(0.0_f64, |a, v| a.max(*v)))
            .min(1e8);
        let (found, used) = line_search(prob, &st.x, &st.d.gf, st.mu, &lin, &d)?;
        st.evaluations += used;
        let Some((xn, full)) = found else {
            st.radius = 0.25 * step_norm.min(st.radius);
            continue;
        };
        if full && step_norm >= 0.5 * st.radius {
            st.radius = (2.0 * st.radius).min(1.0);
        }
        let dn = prob.derivatives(&xn, st.h, &lin.pieces)?;
        st.evaluations += 2 * n;
        // Damped BFGS update of the Lagrangian Hessian, with the pieces (fixed samples) of
        // this QP differentiated at both points.
        let grad_l = |x: &Point, dv: &Derivatives| -> Result<Vec<f64>, SensitivityError> {
            let mut gl = dv.gf.clone();
            for (&l, &p) in lambda.iter().zip(&lin.pieces) {
                if l > 0.0 {
                    let gp = prob.piece_gradient(x, dv, p)?;
                    for i in 0..n {
                        gl[i] += l * gp[i];
                    }
                }
            }
            Ok(gl)
        };
        let gl_old = grad_l(&st.x, &st.d)?;
        let gl_new = grad_l(&xn, &dn)?;
        let s: Vec<f64> = xn.z.iter().zip(&st.x.z).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = gl_new.iter().zip(&gl_old).map(|(a, b)| a - b).collect();
        bfgs_update(&mut st.b, &s, &y);
        st.carry = carried(&lin.pieces, &lambda);
        st.x = xn;
        st.d = dn;
    }
}

impl State {
    /// Keeps `x` as the best feasible point when it is feasible and lowers the index.
    fn remember(&mut self, feasibility: f64) {
        if self.x.violation() <= feasibility
            && self.best_feasible.as_ref().is_none_or(|b| self.x.f < b.f)
        {
            self.best_feasible = Some(self.x.clone());
        }
    }
}

/// Projects `st.x` onto the linearised constraints (margins of ¼, 1 and 4 times the
/// feasibility tolerance); on reaching a feasible point, moves there and returns its
/// linearisation.
fn final_polish<M: DesignModel + ?Sized>(
    prob: &Scaled<'_, M>,
    st: &mut State,
    lin: &Linear,
    settings: &SqpSettings,
) -> Result<Option<Linear>, SensitivityError> {
    for margin in [0.25, 1.0, 4.0] {
        let Some(xp) = prob.project(&st.x.z, &lin.c, &lin.a, margin * settings.feasibility)? else {
            continue;
        };
        st.evaluations += 1;
        if xp.violation() <= settings.feasibility {
            let d = prob.derivatives(&xp, st.h, &lin.pieces)?;
            st.evaluations += 2 * xp.z.len();
            let pieces = prob.pieces(&xp, &lin.pieces);
            let new = prob.linearise(&xp, &d, pieces)?;
            st.x = xp;
            st.d = d;
            return Ok(Some(new));
        }
    }
    Ok(None)
}

/// The multipliers and KKT residual at the current point from the step QP over the whole
/// unit box (no trust region), for a run that ends while the trust region binds (whose
/// QP multipliers then include the trust region's). `None` if that QP fails.
fn full_box_multipliers(st: &State, lin: &Linear) -> Option<(Vec<f64>, f64)> {
    let lower: Vec<f64> = st.x.z.iter().map(|z| -z).collect();
    let upper: Vec<f64> = st.x.z.iter().map(|z| 1.0 - z).collect();
    let s = Qp {
        hessian: &st.b,
        gradient: &st.d.gf,
        values: &lin.c,
        jacobian: &lin.a,
        lower: &lower,
        upper: &upper,
        rho: RHO,
    }
    .solve()
    .ok()??;
    let kkt = kkt_residual(&st.x.z, &st.d.gf, &lin.c, &lin.a, &s.lambda);
    Some((s.lambda, kkt))
}

/// The finite-difference step and the KKT floor for a model with relative noise `noise`.
///
/// The step is [`central_step`] on the unit box (the third derivative of the normalised
/// problem taken as 1), never below `settings.fd_step` nor above 0.05. The floor is 3ε/h:
/// the noise part of the gradient error (ε/h for noise of standard deviation ε) at three
/// standard deviations, the KKT residual below which the noise makes further progress
/// meaningless (for a smooth model it is far below any tolerance).
fn noise_floor(noise: f64, settings: &SqpSettings) -> (f64, f64) {
    let h = central_step(noise, settings.fd_step, 0.05);
    (h, 3.0 * noise / h)
}

impl<M: DesignModel + ?Sized> Scaled<'_, M> {
    /// The relative noise of the model's responses at `x`, estimated as in Moré & Wild
    /// (2011, "Estimating computational noise"): the objective and every constraint at
    /// [`NOISE_POINTS`] equally spaced points along a diagonal from `x` (into the box), and
    /// from their k-th differences Δᵏ the level σ_k = (γ_k · mean (Δᵏ)²)^½ with
    /// γ_k = (k!)²/(2k)!, averaged over k = 4…6, at two spacings δ and 4δ
    /// ([`noise_level`]: a response is noisy when the two levels agree). The largest over
    /// the responses; f is J/J(p0) and g relative to the limit,
    /// so the estimate is relative.
    fn noise(&self, x: &Point) -> Result<f64, SensitivityError> {
        let reach = 4.0 * NOISE_SPACING * NOISE_POINTS as f64;
        let dir: Vec<f64> =
            x.z.iter()
                .enumerate()
                .map(|(i, &z)| {
                    let s = if i % 2 == 0 { 1.0 } else { -1.0 };
                    // Into the box.
                    if z + s * reach > 1.0 || z + s * reach < 0.0 {
                        -s
                    } else {
                        s
                    }
                })
                .collect();
        let rest: Vec<Point> = multiples()
            .par_iter()
            .map(|&k| {
                let z: Vec<f64> =
                    x.z.iter()
                        .zip(&dir)
                        .map(|(z, d)| (z + d * NOISE_SPACING * k).clamp(0.0, 1.0))
                        .collect();
                // Only f and g are read: the records are dropped at once.
                Ok::<Point, SensitivityError>(self.eval(&z)?.keeping(&BTreeSet::new()))
            })
            .collect::<Result<_, _>>()?;
        let value = |p: &Point, c: usize| if c == 0 { p.f } else { p.g[c - 1] };
        let mut worst = 0.0_f64;
        for c in 0..=x.g.len() {
            let r: Vec<f64> = rest.iter().map(|p| value(p, c)).collect();
            worst = worst.max(noise_level(value(x, c), &r));
        }
        Ok(worst)
    }
}

/// The pieces with a multiplier (carried to the next iterate's QP).
fn carried(pieces: &[Piece], lambda: &[f64]) -> Vec<Piece> {
    pieces
        .iter()
        .zip(lambda)
        .filter(|(_, &l)| l > LAMBDA_CARRY)
        .map(|(&p, _)| p)
        .collect()
}

/// Armijo line search on the ℓ1 merit function (weight `mu`) from `x` along `d`: the full
/// step, then the full step with a second-order correction, then halved steps. Returns the
/// accepted point, whether it is a full step, and the model evaluations used.
fn line_search<M: DesignModel + ?Sized>(
    prob: &Scaled<'_, M>,
    x: &Point,
    gf: &[f64],
    mu: f64,
    lin: &Linear,
    d: &[f64],
) -> Result<(Option<(Point, bool)>, usize), SensitivityError> {
    let m = x.g.len();
    // Directional derivative of the merit function along d (from the linearisation).
    let mut lin_j = vec![f64::NEG_INFINITY; m];
    for ((&p, &c), row) in lin.pieces.iter().zip(&lin.c).zip(&lin.a) {
        let v = c + row.iter().zip(d).map(|(a, b)| a * b).sum::<f64>();
        if let Some(l) = lin_j.get_mut(p.constraint()) {
            *l = l.max(v);
        }
    }
    let dir = gf.iter().zip(d).map(|(a, b)| a * b).sum::<f64>()
        + mu * lin_j
            .iter()
            .zip(&x.g)
            .map(|(l, g)| l.max(0.0) - g.max(0.0))
            .sum::<f64>();
    let dir = dir.min(0.0);
    let phi0 = x.merit(mu);
    let at = |alpha: f64| -> Vec<f64> {
        x.z.iter()
            .zip(d)
            .map(|(a, b)| (a + alpha * b).clamp(0.0, 1.0))
            .collect()
    };
    let mut evaluations = 1;
    let full = prob.eval(&at(1.0))?;
    if full.merit(mu) <= phi0 + 1e-4 * dir {
        return Ok((Some((full, true)), evaluations));
    }
    // Second-order correction: the constraints linearised with the trial point's values
    // (and the current gradients), projected onto from the trial point.
    let ct: Vec<f64> = lin
        .pieces
        .iter()
        .map(|&p| prob.piece_value(&full, p))
        .collect::<Result<_, _>>()?;
    if let Some(soc) = prob.project(&full.z, &ct, &lin.a, 0.0)? {
        evaluations += 1;
        if soc.merit(mu) <= phi0 + 1e-4 * dir {
            return Ok((Some((soc, true)), evaluations));
        }
    }
    let mut alpha = 0.5;
    while alpha >= 1e-3 {
        let xt = prob.eval(&at(alpha))?;
        evaluations += 1;
        if xt.merit(mu) <= phi0 + 1e-4 * alpha * dir {
            return Ok((Some((xt, false)), evaluations));
        }
        alpha *= 0.5;
    }
    Ok((None, evaluations))
}

/// Damped (Powell) BFGS update of `b` with step `s` and gradient change `y`.
#[allow(clippy::needless_range_loop)] // dense rank-two update reads best with indices
fn bfgs_update(b: &mut [Vec<f64>], s: &[f64], y: &[f64]) {
    let n = s.len();
    let bs: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| b[i][j] * s[j]).sum())
        .collect();
    let sbs: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
    let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
    if sbs <= 1e-16 {
        return;
    }
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r: Vec<f64> = (0..n)
        .map(|i| theta * y[i] + (1.0 - theta) * bs[i])
        .collect();
    let sr: f64 = s.iter().zip(&r).map(|(a, b)| a * b).sum();
    if sr <= 1e-16 {
        return;
    }
    for i in 0..n {
        for j in 0..n {
            b[i][j] += r[i] * r[j] / sr - bs[i] * bs[j] / sbs;
        }
    }
}

/// The result at the final point.
#[allow(clippy::too_many_arguments)]
fn assemble<M: DesignModel + ?Sized>(
    prob: &Scaled<'_, M>,
    p0: &[f64],
    st: &State,
    status: DesignStatus,
    iterations: usize,
    lin: &Linear,
    lambda: &[f64],
    kkt: f64,
) -> DesignResult {
    let x = &st.x;
    let n = x.z.len();
    let p = prob.physical(&x.z);
    let lam_j = per_constraint(lambda, &lin.pieces, x.g.len());
    let names = prob.names(&x.resp);
    let constraints = prob
        .constraint_values(&x.resp)
        .into_iter()
        .zip(names)
        .zip(&x.g)
        .enumerate()
        .map(|(j, (((value, limit), name), gj))| {
            let multiplier = lam_j.get(j).copied().unwrap_or(0.0);
            let samples = lin
                .pieces
                .iter()
                .zip(lambda)
                .filter_map(|(&piece, &l)| match piece {
                    Piece::Sample { j: pj, k, .. } if pj == j && l > LAMBDA_CARRY => {
                        Some(PeakSample {
                            sample: k,
                            deflection: x
                                .resp
                                .travel_samples
                                .get(j)
                                .and_then(|s| s.get(k))
                                .copied()
                                .unwrap_or(f64::NAN),
                            multiplier: l,
                        })
                    }
                    _ => None,
                })
                .collect();
            ConstraintValue {
                name,
                value,
                limit,
                // Within 0.1 % of the limit (or past it). A multiplier alone does not make a
                // constraint active: a slack one's multiplier is the solver's residue (6e-6 on
                // a constraint 13 % under its limit was reported active).
                active: *gj > -1e-3,
                multiplier,
                samples,
            }
        })
        .collect();
    let parameters = (0..n)
        .map(|i| DesignParameter {
            name: prob.model.names()[i].clone(),
            initial: p0[i],
            value: p[i],
            bounds: [prob.bounds.lo[i], prob.bounds.hi[i]],
            at_bound: x.z[i] < 1e-3 || x.z[i] > 1.0 - 1e-3,
        })
        .collect();
    DesignResult {
        status,
        iterations,
        evaluations: st.evaluations,
        index_initial: prob.j0,
        index: x.resp.index,
        kkt_residual: kkt,
        max_violation: x.violation(),
        noise: 0.0,
        fd_step: st.h,
        kkt_floor: st.floor,
        parameters,
        constraints,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensitivity::NoProgress;

    /// A design of parameters `x`, `y` on one corner `c` whose responses are `respond`.
    pub(super) struct Analytic(
        pub Vec<String>,
        pub Vec<String>,
        pub fn(&[f64]) -> DesignResponse,
    );
    impl Analytic {
        pub(super) fn new(respond: fn(&[f64]) -> DesignResponse) -> Self {
            Self(vec!["x".into(), "y".into()], vec!["c".into()], respond)
        }
    }
    impl DesignModel for Analytic {
        fn names(&self) -> &[String] {
            &self.0
        }
        fn corners(&self) -> &[String] {
            &self.1
        }
        fn respond(&self, p: &[f64]) -> Result<DesignResponse, SensitivityError> {
            Ok((self.2)(p))
        }
    }

    /// J = 1 + (x − 2)² + (y − 1)², "travel" x + y ≤ 2 → optimum (1.5, 0.5), J = 1.5,
    /// constraint active with multiplier 1 (in J units: ∂J/∂x = −1 = −λ).
    fn quadratic(p: &[f64]) -> DesignResponse {
        let (x, y) = (p[0], p[1]);
        DesignResponse {
            index: 1.0 + (x - 2.0).powi(2) + (y - 1.0).powi(2),
            travel_peak: vec![x + y],
            travel_rms: vec![0.5 * (x + y)],
            tire_load_ratio: vec![0.1 * x],
            travel_samples: Vec::new(),
        }
    }

    #[test]
    fn sqp_finds_the_constrained_optimum_of_a_quadratic() {
        let m = Analytic::new(quadratic);
        let bounds = Bounds::new(&m.0, vec![0.0, 0.0], vec![3.0, 3.0]).unwrap();
        let limits = DesignLimits {
            travel: 2.0,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 1.0,
        };
        let r = optimize(
            &m,
            &[0.2, 0.2],
            &bounds,
            &limits,
            &SqpSettings::default(),
            &NoProgress,
        )
        .unwrap();
        assert_eq!(r.status, DesignStatus::Converged, "{r:?}");
        let p = r.optimum();
        assert!(
            (p[0] - 1.5).abs() < 1e-3 && (p[1] - 0.5).abs() < 1e-3,
            "{p:?}"
        );
        assert!((r.index - 1.5).abs() < 1e-5);
        assert!(r.constraints[0].active && !r.constraints[1].active);
        // With the travel limit loose the unconstrained optimum (2, 1) is found.
        let loose = DesignLimits {
            travel: 5.0,
            ..limits
        };
        let r = optimize(
            &m,
            &[0.2, 0.2],
            &bounds,
            &loose,
            &SqpSettings::default(),
            &NoProgress,
        )
        .unwrap();
        let p = r.optimum();
        assert!(
            (p[0] - 2.0).abs() < 1e-3 && (p[1] - 1.0).abs() < 1e-3,
            "{p:?}"
        );
        // Pareto front: J*(T) = 1 + (3 − T)²/2 for T ≤ 3.
        let front = pareto_front(
            &m,
            &[0.2, 0.2],
            &bounds,
            &limits,
            &[1.0, 2.0, 2.5],
            &SqpSettings::default(),
            &NoProgress,
        )
        .unwrap();
        for pt in front {
            let exact = 1.0 + (3.0 - pt.travel_limit).powi(2) / 2.0;
            assert!((pt.index - exact).abs() < 1e-4, "{pt:?} vs {exact}");
        }
    }

    /// A non-smooth "peak" constraint: c = max(x + y/2, x/5 + y) ≤ 1.5 with
    /// J = 1 + (x − 2)² + (y − 2)². The optimum is the kink of the max, x = 5/6, y = 4/3,
    /// J = 1 + 65/36, where both pieces are active with positive multipliers.
    struct Kink(Vec<String>, Vec<String>, bool);
    impl DesignModel for Kink {
        fn names(&self) -> &[String] {
            &self.0
        }
        fn corners(&self) -> &[String] {
            &self.1
        }
        fn respond(&self, p: &[f64]) -> Result<DesignResponse, SensitivityError> {
            let (x, y) = (p[0], p[1]);
            let peak = (x + 0.5 * y).max(0.2 * x + y);
            Ok(DesignResponse {
                index: 1.0 + (x - 2.0).powi(2) + (y - 2.0).powi(2),
                travel_peak: vec![peak],
                travel_rms: vec![0.5 * peak],
                tire_load_ratio: vec![],
                travel_samples: if self.2 {
                    vec![vec![x + 0.5 * y, 0.2 * x + y]]
                } else {
                    Vec::new()
                },
            })
        }
    }

    /// The kink of a sampled peak: converged to the default (tight) tolerances, the exact
    /// peak within 1e-6 of the limit, and both samples active with the multipliers of the
    /// hand solution: ∇J + μ₁∇c₁ + μ₂∇c₂ = 0 gives μ₁ = 62/27, μ₂ = 5/27 (physical), i.e.
    /// λ = μ·1.5/J(p0) for the normalised problem.
    #[test]
    fn sqp_converges_onto_the_kink_of_a_peak_constraint() {
        let m = Kink(vec!["x".into(), "y".into()], vec!["c".into()], true);
        let bounds = Bounds::new(&m.0, vec![0.0, 0.0], vec![3.0, 3.0]).unwrap();
        let limits = DesignLimits {
            travel: 1.5,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 1.0,
        };
        let settings = SqpSettings::default();
        let r = optimize(&m, &[0.2, 0.2], &bounds, &limits, &settings, &NoProgress).unwrap();
        assert_eq!(r.status, DesignStatus::Converged, "{r:?}");
        assert!(r.kkt_residual <= settings.tolerance);
        let p = r.optimum();
        assert!(
            (p[0] - 5.0 / 6.0).abs() < 1e-5 && (p[1] - 4.0 / 3.0).abs() < 1e-5,
            "{p:?}"
        );
        assert!((r.index - (1.0 + 65.0 / 36.0)).abs() < 1e-5, "{}", r.index);
        let c = &r.constraints[0];
        assert!(c.value <= 1.5 * (1.0 + settings.feasibility), "{c:?}");
        assert!(c.active);
        let j0 = r.index_initial;
        let expect = [62.0 / 27.0 * 1.5 / j0, 5.0 / 27.0 * 1.5 / j0];
        assert_eq!(c.samples.len(), 2, "{c:?}");
        for s in &c.samples {
            assert!(
                (s.multiplier - expect[s.sample]).abs() < 1e-4 * expect[s.sample].max(1.0),
                "{s:?} vs {expect:?}"
            );
        }
        assert!((c.multiplier - expect[0] - expect[1]).abs() < 1e-4);
    }

    /// The piece set of a sampled record: the largest local maxima within the band, with
    /// their neighbours, signed.
    #[test]
    fn lobes_are_the_near_peak_local_maxima_with_neighbours() {
        let s = [0.0, 0.5, 0.98, 0.6, -0.2, -0.99, -1.0, -0.3, 0.7, 0.2];
        let mut set = BTreeSet::new();
        lobes(&s, 3, 1.0, &mut set);
        let got: Vec<(usize, bool)> = set
            .iter()
            .map(|p| match p {
                Piece::Sample { j, k, negative } => {
                    assert_eq!(*j, 3);
                    (*k, *negative)
                }
                Piece::Whole(_) => panic!("whole piece"),
            })
            .collect();
        // Peak 1.0 at k = 6 (negative), the maximum 0.98 at k = 2 is within 0.05; 0.7 is not.
        // Each with two neighbours a side (sample 4 in both: slack as the positive piece).
        assert_eq!(
            got,
            vec![
                (0, false),
                (1, false),
                (2, false),
                (3, false),
                (4, false),
                (4, true),
                (5, true),
                (6, true),
                (7, true),
                (8, true)
            ]
        );
    }

    /// Statuses tell the truth: an impossible limit (x + y ≤ −1 with x, y ≥ 0) ends
    /// `infeasible` with the violation reported; one iteration on the kink ends
    /// `max_iterations`; a zero feasibility tolerance is rejected.
    #[test]
    fn statuses_report_infeasibility_and_the_iteration_limit() {
        let m = Analytic::new(quadratic);
        let bounds = Bounds::new(&m.0, vec![0.0, 0.0], vec![3.0, 3.0]).unwrap();
        let settings = SqpSettings::default();
        let tight = DesignLimits {
            travel: 0.5,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 1.0,
        };
        // x + y ≤ 0.5 cannot hold for x, y ∈ [1, 3].
        let high = Bounds::new(&m.0, vec![1.0, 1.0], vec![3.0, 3.0]).unwrap();
        let r = optimize(&m, &[2.0, 2.0], &high, &tight, &settings, &NoProgress).unwrap();
        assert_eq!(r.status, DesignStatus::Infeasible, "{r:?}");
        // The least violation within the box: x = y = 1, x + y = 2 against 0.5.
        assert!((r.max_violation - 3.0).abs() < 1e-6, "{r:?}");
        let short = SqpSettings {
            max_iterations: 1,
            ..settings
        };
        let kink = Kink(vec!["x".into(), "y".into()], vec!["c".into()], true);
        let kink_limits = DesignLimits {
            travel: 1.5,
            ..tight
        };
        let r = optimize(
            &kink,
            &[0.2, 0.2],
            &bounds,
            &kink_limits,
            &short,
            &NoProgress,
        )
        .unwrap();
        assert_eq!(r.status, DesignStatus::MaxIterations, "{r:?}");
        assert!(r.kkt_residual > settings.tolerance);
        assert_eq!(r.iterations, 1);
        assert!(optimize(
            &m,
            &[0.2, 0.2],
            &bounds,
            &tight,
            &SqpSettings {
                feasibility: 0.0,
                ..settings
            },
            &NoProgress
        )
        .is_err());
    }

    /// The quadratic with deterministic pseudo-random noise (relative 1e-5) on J and on
    /// the travel: the noise is found, the step raised, and the run ends first-order optimal
    /// to the reported floor (`noise_limited`, or `converged` if the measured residual
    /// happens to reach the tolerance), feasible to 1e-6, near the smooth optimum (1.5, 0.5).
    #[test]
    fn noisy_model_ends_noise_limited_and_feasible() {
        fn noisy(p: &[f64]) -> DesignResponse {
            let (x, y) = (p[0], p[1]);
            // A hash of (x, y) (the common `fract(sin(·) · 43758.5453)`): uniform,
            // zero mean, standard deviation 1e-5, uncorrelated between nearby points.
            let u = ((12.9898e3 * x + 78.233e3 * y).sin() * 43758.5453).rem_euclid(1.0);
            let noise = 1e-5 * 12.0_f64.sqrt() * (u - 0.5);
            DesignResponse {
                index: (1.0 + (x - 2.0).powi(2) + (y - 1.0).powi(2)) * (1.0 + noise),
                travel_peak: vec![(x + y) * (1.0 - noise)],
                travel_rms: vec![0.5 * (x + y)],
                tire_load_ratio: vec![],
                travel_samples: Vec::new(),
            }
        }
        let m = Analytic::new(noisy);
        let bounds = Bounds::new(&m.0, vec![0.0, 0.0], vec![3.0, 3.0]).unwrap();
        let limits = DesignLimits {
            travel: 2.0,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 1.0,
        };
        let settings = SqpSettings::default();
        let r = optimize(&m, &[0.2, 0.2], &bounds, &limits, &settings, &NoProgress).unwrap();
        // Relative noise of f = J(1 + n)/J(p0) at the start: std(n) = 1e-5 (the
        // constraint's is smaller).
        assert!(r.noise > 1e-5 / 3.0 && r.noise < 3.0 * 1e-5, "{r:?}");
        assert!(r.fd_step > settings.fd_step && r.kkt_floor > settings.tolerance);
        assert!(
            matches!(
                r.status,
                DesignStatus::NoiseLimited | DesignStatus::Converged
            ),
            "{r:?}"
        );
        assert!(r.kkt_residual <= r.kkt_floor.max(settings.tolerance));
        assert!(r.max_violation <= settings.feasibility, "{r:?}");
        let p = r.optimum();
        assert!(
            (p[0] - 1.5).abs() < 1e-3 && (p[1] - 0.5).abs() < 1e-3,
            "{p:?}"
        );
    }

    /// A smooth but strongly curved response (a fast sine, whose differences at the
    /// estimate's spacings are far above rounding) is not mistaken for noise: the
    /// two-spacing test classes it smooth, the step stays small, the run converges.
    #[test]
    fn curved_smooth_model_is_not_noise() {
        fn wavy(p: &[f64]) -> DesignResponse {
            let (x, y) = (p[0], p[1]);
            DesignResponse {
                index: 1.0 + (x - 2.0).powi(2) + (y - 1.0).powi(2) + 1e-3 * (300.0 * x).sin(),
                travel_peak: vec![x + y],
                travel_rms: vec![0.5 * (x + y)],
                tire_load_ratio: vec![],
                travel_samples: Vec::new(),
            }
        }
        let m = Analytic::new(wavy);
        let bounds = Bounds::new(&m.0, vec![0.0, 0.0], vec![3.0, 3.0]).unwrap();
        let limits = DesignLimits {
            travel: 2.0,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 1.0,
        };
        let settings = SqpSettings::default();
        let r = optimize(&m, &[1.2, 0.6], &bounds, &limits, &settings, &NoProgress).unwrap();
        assert!(r.noise < 1e-12, "{r:?}");
        assert!(r.fd_step < 1e-4, "{r:?}");
        assert_eq!(r.status, DesignStatus::Converged, "{r:?}");
    }

    /// A long sampled record: d_k = x·sin(0.01 k) + y·cos(0.013 k) over 20 000 samples.
    fn record(p: &[f64]) -> DesignResponse {
        let (x, y) = (p[0], p[1]);
        let rec: Vec<f64> = (0..20_000)
            .map(|k| x * (0.01 * k as f64).sin() + y * (0.013 * k as f64).cos())
            .collect();
        let peak = rec.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        DesignResponse {
            index: 1.0 + x * x + y * y,
            travel_peak: vec![peak],
            travel_rms: vec![0.5 * peak],
            tire_load_ratio: vec![],
            travel_samples: vec![rec],
        }
    }

    /// The finite-difference points keep only the samples of the pieces (the lobes near the
    /// peak and the carried pieces), not 2n whole records, and the piece gradients are the
    /// analytic ones: ∂d_k/∂z = (range)·(sin 0.01k, cos 0.013k).
    #[test]
    fn derivative_points_keep_only_the_samples_of_the_pieces() {
        let m = Analytic::new(record);
        let bounds = Bounds::new(&m.0, vec![0.0, 0.0], vec![2.0, 4.0]).unwrap();
        let prob = Scaled {
            model: &m,
            bounds: &bounds,
            limits: DesignLimits {
                travel: 1.0,
                measure: TravelMeasure::Peak,
                tire_load_fraction: 1.0,
            },
            j0: 1.0,
            m: usize::MAX,
        };
        let x = prob.eval(&[0.3, 0.2]).unwrap();
        // A carried piece far from the peak must be kept too.
        let far = Piece::Sample {
            j: 0,
            k: 7,
            negative: false,
        };
        let d = prob.derivatives(&x, 1e-6, &[far]).unwrap();
        let pieces = prob.pieces(&x, &[far]);
        let samples = pieces
            .iter()
            .filter(|p| matches!(p, Piece::Sample { .. }))
            .count();
        let per_lobe = 2 * NEIGHBOURS + 1;
        assert!(
            samples > per_lobe && samples <= per_lobe * MAX_LOBES + 1,
            "{samples}"
        );
        for c in &d.cols {
            for pt in [&c.a, &c.b] {
                assert!(pt.resp.travel_samples.is_empty());
                assert_eq!(pt.kept.as_ref().map(BTreeMap::len), Some(samples));
            }
        }
        for &p in &pieces {
            let Piece::Sample { k, negative, .. } = p else {
                continue;
            };
            let g = prob.piece_gradient(&x, &d, p).unwrap();
            let sign = if negative { -1.0 } else { 1.0 };
            let kf = k as f64;
            let exact = [2.0 * (0.01 * kf).sin(), 4.0 * (0.013 * kf).cos()];
            for (gi, ei) in g.iter().zip(exact) {
                assert!((gi - sign * ei).abs() < 1e-6, "{p:?}: {g:?} vs {exact:?}");
            }
        }
    }
}
