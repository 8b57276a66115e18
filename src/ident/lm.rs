//! A bounded trust-region Levenberg–Marquardt solver, written as an argmin [`Solver`] so that
//! argmin's [`Executor`] owns the loop, the iteration limit, observers and termination.
//!
//! One iteration (Moré 1978, with bounds):
//! 1. the Jacobian at the current point is reduced to `R, c` ([`super::linearization`]) in
//!    scaled parameters `x = p / scale`;
//! 2. the step solves `min ½‖Rδ + c‖²` subject to the box and `‖Dδ‖ ≤ Δ`
//!    ([`super::subproblem::solve_step`], clarabel), with `D` the running maximum of the
//!    Jacobian's column norms (Moré's scaling, invariant to parameter units);
//! 3. the trial point is evaluated; a model failure (unstable, non-finite) or a ratio
//!    `ρ = actual / predicted reduction` below 1e-4 rejects it (Δ shrinks by 4 and the step is
//!    re-solved, up to `max_rejections` times) — rejected points are never returned;
//! 4. Δ grows (×2, at least 3‖Dδ‖) when ρ > 0.75.
//!
//! Termination: [`LmStatus::Converged`] when the relative actual and predicted reductions are
//! both below `ftol`, or the relative step below `xtol`, or the projected scaled gradient below
//! `gtol`; [`LmStatus::MaxIterations`] from argmin's limit; [`LmStatus::Stalled`] when no
//! acceptable step can be found.

use argmin::core::{
    Error as ArgminError, Executor, IterState, Problem, Solver, State, TerminationReason, KV,
};

use super::linearization::{Accumulator, Linearization, Reduction};
use super::problem::{half_sum_sq, LeastSquaresProblem};
use super::subproblem::{scaled_norm, solve_step, StepKind};
use super::IdentError;

/// The argmin state type of the solver (parameters and gradient in physical units).
pub type LmState = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

/// Reason given to argmin when no acceptable step exists.
const STALLED: &str = "stalled: no acceptable step";

/// How a fit ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LmStatus {
    /// A convergence test was met.
    Converged,
    /// The iteration limit was reached first.
    MaxIterations,
    /// No acceptable step could be found (trust region collapsed).
    Stalled,
}

impl LmStatus {
    /// The contract's spelling (`converged`, `max_iterations`, `stalled`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::MaxIterations => "max_iterations",
            Self::Stalled => "stalled",
        }
    }
}

/// Serialised as [`LmStatus::as_str`], the one place the names are spelled.
impl serde::Serialize for LmStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// Validated solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LmSettings {
    /// Iteration limit (accepted steps plus failed iterations).
    pub max_iterations: u64,
    /// Relative cost-reduction tolerance.
    pub ftol: f64,
    /// Relative step tolerance (scaled).
    pub xtol: f64,
    /// Projected-gradient tolerance (scaled, relative to the cost).
    pub gtol: f64,
    /// Initial trust radius as a multiple of `‖D x₀‖`.
    pub initial_radius: f64,
    /// Rejected trials allowed within one iteration before declaring a stall.
    pub max_rejections: usize,
    /// Jacobian reduction used for the steps.
    pub reduction: Reduction,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            ftol: 1.5e-8,
            xtol: 1.5e-8,
            gtol: 1e-12,
            initial_radius: 1.0,
            max_rejections: 12,
            reduction: Reduction::Gram,
        }
    }
}

impl LmSettings {
    /// Checks the settings (finite positive tolerances, at least one iteration).
    pub fn validate(&self) -> Result<(), IdentError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(IdentError::Invalid(format!(
                    "solver setting {name} must be positive and finite, got {v}"
                )))
            }
        };
        pos("ftol", self.ftol)?;
        pos("xtol", self.xtol)?;
        pos("gtol", self.gtol)?;
        pos("initial_radius", self.initial_radius)?;
        if self.max_iterations == 0 || self.max_rejections == 0 {
            return Err(IdentError::Invalid(
                "solver settings max_iterations and max_rejections must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// One accepted iteration, for reports.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct IterRecord {
    /// Cost after the step.
    pub cost: f64,
    /// Scaled step length `‖Dδ‖`.
    pub step: f64,
    /// Trust radius after the update.
    pub radius: f64,
}

/// Adapter that lets argmin's [`Problem`] hold a borrowed least-squares problem.
#[derive(Debug)]
pub struct Borrowed<'a, P>(pub &'a P);

/// The solver (see the module documentation).
#[derive(Debug)]
pub struct TrustRegionLm {
    settings: LmSettings,
    scale: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The bounds in physical units: a scaled bound maps back to the physical one only to
    /// rounding, so [`Self::physical`] clamps into these.
    bounds: Vec<(f64, f64)>,
    x: Vec<f64>,
    d: Vec<f64>,
    radius: f64,
    lin: Option<Linearization>,
    lin_is_current: bool,
    acc: Option<Accumulator>,
    resid: Vec<f64>,
    trial: Vec<f64>,
    /// Accepted iterations so far.
    pub history: Vec<IterRecord>,
    /// Residual evaluations (trial points).
    pub residual_evaluations: u64,
    /// Jacobian evaluations.
    pub jacobian_evaluations: u64,
}

impl TrustRegionLm {
    /// A solver with validated settings.
    pub fn new(settings: LmSettings) -> Result<Self, IdentError> {
        settings.validate()?;
        Ok(Self {
            settings,
            scale: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            bounds: Vec::new(),
            x: Vec::new(),
            d: Vec::new(),
            radius: 0.0,
            lin: None,
            lin_is_current: true,
            acc: None,
            resid: Vec::new(),
            trial: Vec::new(),
            history: Vec::new(),
            residual_evaluations: 0,
            jacobian_evaluations: 0,
        })
    }

    fn physical(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(&self.scale)
            .zip(&self.bounds)
            .map(|((v, s), &(lo, hi))| (v * s).clamp(lo, hi))
            .collect()
    }

    fn linearize<P: LeastSquaresProblem>(
        &mut self,
        problem: &mut Problem<Borrowed<'_, P>>,
        p: &[f64],
    ) -> Result<Linearization, IdentError> {
        self.jacobian_evaluations += 1;
        let acc = self
            .acc
            .get_or_insert_with(|| Accumulator::new(&self.scale, self.settings.reduction));
        acc.reset();
        let res = problem.problem("jacobian_count", |op| Ok(op.0.linearize(p, acc)));
        match res {
            Ok(r) => r?,
            Err(e) => return Err(IdentError::Solver(e.to_string())),
        }
        match acc.finish() {
            Err(IdentError::ModelFailure(_))
                if self.settings.reduction == Reduction::Gram && acc.all_finite() =>
            {
                // A rank-deficient Jacobian (parameters the data cannot tell apart): its
                // normal matrix has no Cholesky factor, Householder QR still reduces it.
                self.jacobian_evaluations += 1;
                let mut qr = Accumulator::new(&self.scale, Reduction::Qr);
                let res = problem.problem("jacobian_count", |op| Ok(op.0.linearize(p, &mut qr)));
                match res {
                    Ok(r) => r?,
                    Err(e) => return Err(IdentError::Solver(e.to_string())),
                }
                qr.finish()
            }
            r => r,
        }
    }

    /// Projected scaled gradient norm at the current point.
    fn projected_gradient(&self, lin: &Linearization) -> f64 {
        let g = lin.gradient();
        g.iter()
            .enumerate()
            .map(|(j, &gj)| {
                let at_lo = self.x[j] <= self.lo[j] && gj > 0.0;
                let at_hi = self.x[j] >= self.hi[j] && gj < 0.0;
                if at_lo || at_hi {
                    0.0
                } else {
                    (gj / self.d[j].max(f64::MIN_POSITIVE)).powi(2)
                }
            })
            .sum::<f64>()
            .sqrt()
    }
}

fn to_argmin(e: IdentError) -> ArgminError {
    ArgminError::new(e)
}

impl<P: LeastSquaresProblem> Solver<Borrowed<'_, P>, LmState> for TrustRegionLm {
    fn name(&self) -> &str {
        "bounded trust-region Levenberg-Marquardt"
    }

    fn init(
        &mut self,
        problem: &mut Problem<Borrowed<'_, P>>,
        state: LmState,
    ) -> Result<(LmState, Option<KV>), ArgminError> {
        let (n, m, scale, lower, upper) = {
            let op = problem
                .problem
                .as_ref()
                .ok_or_else(|| to_argmin(IdentError::Solver("no problem".into())))?;
            let q = op.0;
            (
                q.n_params(),
                q.n_residuals(),
                q.scale().to_vec(),
                q.lower().to_vec(),
                q.upper().to_vec(),
            )
        };
        let p0 = state
            .get_param()
            .cloned()
            .ok_or_else(|| to_argmin(IdentError::Invalid("no initial parameters".into())))?;
        if p0.len() != n || scale.len() != n || lower.len() != n || upper.len() != n {
            return Err(to_argmin(IdentError::Invalid(
                "parameter, scale and bound vectors differ in length".into(),
            )));
        }
        if scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(to_argmin(IdentError::Invalid(
                "parameter scales must be positive and finite".into(),
            )));
        }
        for j in 0..n {
            if !(lower[j] <= p0[j] && p0[j] <= upper[j]) {
                return Err(to_argmin(IdentError::Invalid(format!(
                    "initial value {} of parameter {j} is outside its bounds [{}, {}]",
                    p0[j], lower[j], upper[j]
                ))));
            }
        }
        self.scale = scale;
        self.lo = lower.iter().zip(&self.scale).map(|(v, s)| v / s).collect();
        self.hi = upper.iter().zip(&self.scale).map(|(v, s)| v / s).collect();
        self.bounds = lower.iter().copied().zip(upper.iter().copied()).collect();
        self.x = p0.iter().zip(&self.scale).map(|(v, s)| v / s).collect();
        self.resid = vec![0.0; m];
        let lin = match self.linearize(problem, &p0) {
            Ok(l) => l,
            Err(IdentError::ModelFailure(msg)) => {
                return Err(to_argmin(IdentError::StartFailure(msg)))
            }
            Err(e) => return Err(to_argmin(e)),
        };
        self.d = lin.col_norms.iter().map(|v| v.max(1e-12)).collect();
        let dx = scaled_norm(&self.x, &self.d);
        self.radius = self.settings.initial_radius * if dx > 0.0 { dx } else { 1.0 };
        let cost = lin.cost();
        let grad: Vec<f64> = lin
            .gradient()
            .iter()
            .zip(&self.scale)
            .map(|(g, s)| g / s)
            .collect();
        let done =
            self.projected_gradient(&lin) <= self.settings.gtol * cost.max(f64::MIN_POSITIVE);
        self.lin = Some(lin);
        let mut state = state.param(p0).cost(cost).gradient(grad);
        if done {
            state = state.terminate_with(TerminationReason::SolverConverged);
        }
        Ok((state, None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<Borrowed<'_, P>>,
        state: LmState,
    ) -> Result<(LmState, Option<KV>), ArgminError> {
        let Some(lin) = self.lin.take() else {
            return Err(to_argmin(IdentError::Solver(
                "solver not initialised".into(),
            )));
        };
        let n = self.x.len();
        let cost = lin.cost();
        for _ in 0..self.settings.max_rejections {
            let lo: Vec<f64> = (0..n).map(|j| self.lo[j] - self.x[j]).collect();
            let hi: Vec<f64> = (0..n).map(|j| self.hi[j] - self.x[j]).collect();
            let (delta, kind) = match solve_step(&lin.r, &lin.c, &lo, &hi, &self.d, self.radius) {
                Ok(dk) => dk,
                Err(_) => {
                    self.radius *= 0.25;
                    continue;
                }
            };
            let pred = -lin.model_change(&delta);
            let step = scaled_norm(&delta, &self.d);
            if pred.is_nan() || pred <= 1e-15 * cost {
                // No predicted decrease: a (constrained) stationary point.
                self.lin = Some(lin);
                return Ok((
                    state.terminate_with(TerminationReason::SolverConverged),
                    None,
                ));
            }
            self.trial.clear();
            for (j, dj) in delta.iter().enumerate() {
                // Interior-point steps approach an active bound only to the tolerance: snap.
                let mut v = (self.x[j] + dj).clamp(self.lo[j], self.hi[j]);
                let tol = 1e-10 * v.abs().max(1.0);
                if v - self.lo[j] <= tol {
                    v = self.lo[j];
                } else if self.hi[j] - v <= tol {
                    v = self.hi[j];
                }
                self.trial.push(v);
            }
            let p_trial = self.physical(&self.trial);
            self.residual_evaluations += 1;
            let resid = &mut self.resid;
            let eval = problem
                .problem("cost_count", |op| Ok(op.0.residuals(&p_trial, resid)))
                .map_err(|e| IdentError::Solver(e.to_string()))
                .map_err(to_argmin)?;
            let new_cost = match eval {
                Ok(()) => {
                    let c = half_sum_sq(&self.resid);
                    if c.is_finite() {
                        Some(c)
                    } else {
                        None
                    }
                }
                Err(IdentError::ModelFailure(_)) => None,
                Err(e) => return Err(to_argmin(e)),
            };
            let Some(new_cost) = new_cost else {
                self.radius = 0.25 * step.min(self.radius);
                continue;
            };
            let actual = cost - new_cost;
            let rho = actual / pred;
            if rho < 0.25 {
                self.radius = 0.25 * step.min(self.radius);
            } else if rho > 0.75 {
                self.radius = (2.0 * self.radius).max(3.0 * step);
            }
            if rho <= 1e-4 {
                if self.radius <= 1e-14 * scaled_norm(&self.x, &self.d).max(1e-300) {
                    break;
                }
                continue;
            }
            // A full Gauss–Newton step whose predicted reduction is below ftol is the last
            // one: accept it (it was evaluated and decreased the cost) without a new
            // Jacobian; the reduction kept for statistics is then the one a negligible step
            // before the solution.
            if kind == StepKind::GaussNewton && pred <= self.settings.ftol * cost {
                self.x.clone_from(&self.trial);
                self.history.push(IterRecord {
                    cost: new_cost,
                    step,
                    radius: self.radius,
                });
                self.lin = Some(lin);
                self.lin_is_current = false;
                let mut kv = KV::new();
                kv.insert("step", step.into());
                kv.insert("radius", self.radius.into());
                kv.insert("rho", rho.into());
                let st = state
                    .param(p_trial)
                    .cost(new_cost)
                    .terminate_with(TerminationReason::SolverConverged);
                return Ok((st, Some(kv)));
            }
            // Accept: linearize at the new point (a failure there rejects the step too).
            let new_lin = match self.linearize(problem, &p_trial) {
                Ok(l) => l,
                Err(IdentError::ModelFailure(_)) => {
                    self.radius = 0.25 * step.min(self.radius);
                    continue;
                }
                Err(e) => return Err(to_argmin(e)),
            };
            let xnorm = scaled_norm(&self.x, &self.d);
            self.x.clone_from(&self.trial);
            for (dj, cn) in self.d.iter_mut().zip(&new_lin.col_norms) {
                *dj = dj.max(*cn);
            }
            let new_cost = new_lin.cost();
            let small_f =
                actual.abs() <= self.settings.ftol * cost && pred <= self.settings.ftol * cost;
            let small_x = step <= self.settings.xtol * (xnorm + self.settings.xtol);
            let small_g = self.projected_gradient(&new_lin)
                <= self.settings.gtol * new_cost.max(f64::MIN_POSITIVE);
            self.history.push(IterRecord {
                cost: new_cost,
                step,
                radius: self.radius,
            });
            let grad: Vec<f64> = new_lin
                .gradient()
                .iter()
                .zip(&self.scale)
                .map(|(g, s)| g / s)
                .collect();
            self.lin = Some(new_lin);
            self.lin_is_current = true;
            let mut kv = KV::new();
            kv.insert("step", step.into());
            kv.insert("radius", self.radius.into());
            kv.insert("rho", rho.into());
            let mut st = state.param(p_trial).cost(new_cost).gradient(grad);
            if small_f || small_x || small_g {
                st = st.terminate_with(TerminationReason::SolverConverged);
            }
            return Ok((st, Some(kv)));
        }
        self.lin = Some(lin);
        Ok((
            state.terminate_with(TerminationReason::SolverExit(STALLED.into())),
            None,
        ))
    }
}

/// The outcome of [`minimize`].
#[derive(Debug, Clone)]
pub struct LmOutcome {
    /// How the solver ended.
    pub status: LmStatus,
    /// Best parameters (physical units).
    pub params: Vec<f64>,
    /// Cost `½ Σ r²` at `params`.
    pub cost: f64,
    /// Iterations counted by argmin.
    pub iterations: u64,
    /// Model evaluations (residual-only trial points plus Jacobian evaluations).
    pub evaluations: u64,
    /// Accepted iterations.
    pub history: Vec<IterRecord>,
    /// The Jacobian reduction (scaled by the problem's `scale`) at `params`, or — when
    /// `linearization_is_current` is false — at the point one Gauss–Newton step before it, a
    /// step whose predicted cost reduction was below `ftol` (negligible for statistics).
    pub linearization: Option<Linearization>,
    /// See `linearization`.
    pub linearization_is_current: bool,
}

/// Minimises `problem` from `p0` with argmin's executor driving [`TrustRegionLm`].
pub fn minimize<P: LeastSquaresProblem>(
    problem: &P,
    p0: &[f64],
    settings: &LmSettings,
) -> Result<LmOutcome, IdentError> {
    let solver = TrustRegionLm::new(settings.clone())?;
    let max_iters = settings.max_iterations;
    let result = Executor::new(Borrowed(problem), solver)
        .configure(|s| s.param(p0.to_vec()).max_iters(max_iters))
        .run()
        .map_err(|e| match e.downcast::<IdentError>() {
            Ok(ie) => ie,
            Err(other) => IdentError::Solver(other.to_string()),
        })?;
    let state = result.state();
    let status = match state.get_termination_reason() {
        Some(TerminationReason::SolverConverged) | Some(TerminationReason::TargetCostReached) => {
            LmStatus::Converged
        }
        Some(TerminationReason::MaxItersReached) => LmStatus::MaxIterations,
        _ => LmStatus::Stalled,
    };
    let params = state
        .get_best_param()
        .or(state.get_param())
        .cloned()
        .ok_or_else(|| IdentError::Solver("solver returned no parameters".into()))?;
    let cost = state.get_best_cost();
    let solver = result.solver();
    // The solver's current point is always its best (steps are accepted only on decrease).
    let linearization = match (&solver.lin, state.get_param()) {
        (Some(l), Some(p)) if *p == params => Some(l.clone()),
        _ => None,
    };
    let linearization_is_current = solver.lin_is_current;
    Ok(LmOutcome {
        linearization,
        linearization_is_current,
        status,
        params,
        cost,
        iterations: state.get_iter(),
        evaluations: solver.residual_evaluations + solver.jacobian_evaluations,
        history: solver.history.clone(),
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
pub(crate) mod tests {
    use super::*;
    use crate::ident::problem::JacobianSink;

    /// Both status enums serialise as their `as_str` names (the contract's spellings).
    #[test]
    fn statuses_serialise_as_their_contract_names() {
        for (st, name) in [
            (LmStatus::Converged, "converged"),
            (LmStatus::MaxIterations, "max_iterations"),
            (LmStatus::Stalled, "stalled"),
        ] {
            assert_eq!(serde_json::to_value(st).unwrap(), name);
            assert_eq!(st.as_str(), name);
        }
        for (st, name) in [
            (crate::rig::IterationStatus::Converged, "converged"),
            (crate::rig::IterationStatus::MaxIterations, "max_iterations"),
            (crate::rig::IterationStatus::Stalled, "stalled"),
            (
                crate::rig::IterationStatus::LimitsExceeded,
                "limits_exceeded",
            ),
        ] {
            assert_eq!(serde_json::to_value(st).unwrap(), name);
            assert_eq!(st.as_str(), name);
        }
    }

    /// y = a exp(-b t) + c sampled, exact data: the solver recovers (a, b, c).
    pub struct ExpDecay {
        pub t: Vec<f64>,
        pub y: Vec<f64>,
        pub lo: Vec<f64>,
        pub hi: Vec<f64>,
        pub scale: Vec<f64>,
    }

    impl ExpDecay {
        pub fn new(truth: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Self {
            let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.05).collect();
            let y = t
                .iter()
                .map(|&t| truth[0] * (-truth[1] * t).exp() + truth[2])
                .collect();
            Self {
                t,
                y,
                lo: lo.to_vec(),
                hi: hi.to_vec(),
                scale: vec![1.0, 1.0, 1.0],
            }
        }
    }

    impl LeastSquaresProblem for ExpDecay {
        fn n_params(&self) -> usize {
            3
        }
        fn n_residuals(&self) -> usize {
            self.t.len()
        }
        fn lower(&self) -> &[f64] {
            &self.lo
        }
        fn upper(&self) -> &[f64] {
            &self.hi
        }
        fn scale(&self) -> &[f64] {
            &self.scale
        }
        fn residuals(&self, p: &[f64], r: &mut [f64]) -> Result<(), IdentError> {
            for (i, (&t, &y)) in self.t.iter().zip(&self.y).enumerate() {
                r[i] = p[0] * (-p[1] * t).exp() + p[2] - y;
            }
            Ok(())
        }
        fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
            for (&t, &y) in self.t.iter().zip(&self.y) {
                let e = (-p[1] * t).exp();
                sink.push(&[p[0] * e + p[2] - y], &[e, -p[0] * t * e, 1.0]);
            }
            Ok(())
        }
    }

    #[test]
    fn recovers_exponential_decay_exactly() {
        let inf = f64::INFINITY;
        let prob = ExpDecay::new([2.0, 0.7, 0.5], [-inf; 3], [inf; 3]);
        for reduction in [Reduction::Qr, Reduction::Gram] {
            let s = LmSettings {
                reduction,
                ..LmSettings::default()
            };
            let out = minimize(&prob, &[1.0, 2.0, 0.0], &s).unwrap();
            assert_eq!(out.status, LmStatus::Converged);
            for (v, t) in out.params.iter().zip([2.0, 0.7, 0.5]) {
                assert!((v - t).abs() < 1e-8, "{:?}", out.params);
            }
            assert!(out.cost < 1e-18);
        }
    }

    /// With the offset bounded below its true value the solution sits on the bound, and the
    /// other two parameters satisfy the reduced optimality condition (checked against a
    /// one-dimensional brute-force minimisation over b with a solved linearly).
    #[test]
    fn active_bound_is_respected_and_optimal() {
        let inf = f64::INFINITY;
        let prob = ExpDecay::new([2.0, 0.7, 0.5], [-inf, 0.0, 0.8], [inf, inf, 2.0]);
        let tight = LmSettings {
            ftol: 1e-15,
            xtol: 1e-15,
            ..LmSettings::default()
        };
        let out = minimize(&prob, &[1.0, 2.0, 1.0], &tight).unwrap();
        assert_eq!(out.status, LmStatus::Converged);
        assert_eq!(out.params[2], 0.8);
        // brute force: c fixed at 0.8, for each b the best a is linear LS.
        let cost_at = |b: f64| {
            let (mut num, mut den) = (0.0, 0.0);
            for (&t, &y) in prob.t.iter().zip(&prob.y) {
                let e = (-b * t).exp();
                num += e * (y - 0.8);
                den += e * e;
            }
            let a = num / den;
            let c: f64 = prob
                .t
                .iter()
                .zip(&prob.y)
                .map(|(&t, &y)| (a * (-b * t).exp() + 0.8 - y).powi(2))
                .sum();
            (0.5 * c, a)
        };
        let (mut lo, mut hi) = (0.1, 3.0);
        for _ in 0..200 {
            let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
            if cost_at(m1).0 < cost_at(m2).0 {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        let b = 0.5 * (lo + hi);
        assert!((out.params[1] - b).abs() < 1e-6, "{} vs {b}", out.params[1]);
        assert!((out.params[0] - cost_at(b).1).abs() < 1e-6);
        assert!((out.cost - cost_at(b).0).abs() < 1e-10);
    }

    /// A problem that fails (model "unstable") for p[1] < 0.3: steps into that region are
    /// rejected, the returned point is never there.
    struct Guarded(ExpDecay);
    impl LeastSquaresProblem for Guarded {
        fn n_params(&self) -> usize {
            3
        }
        fn n_residuals(&self) -> usize {
            self.0.n_residuals()
        }
        fn lower(&self) -> &[f64] {
            self.0.lower()
        }
        fn upper(&self) -> &[f64] {
            self.0.upper()
        }
        fn scale(&self) -> &[f64] {
            self.0.scale()
        }
        fn residuals(&self, p: &[f64], r: &mut [f64]) -> Result<(), IdentError> {
            if p[1] < 0.3 {
                return Err(IdentError::ModelFailure("unstable".into()));
            }
            self.0.residuals(p, r)
        }
        fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
            if p[1] < 0.3 {
                return Err(IdentError::ModelFailure("unstable".into()));
            }
            self.0.linearize(p, sink)
        }
    }

    #[test]
    fn unstable_trial_points_are_rejected() {
        let inf = f64::INFINITY;
        // truth b = 0.35 near the failure edge; a start that overshoots towards small b.
        let prob = Guarded(ExpDecay::new([2.0, 0.35, 0.5], [-inf; 3], [inf; 3]));
        let settings = LmSettings {
            initial_radius: 100.0,
            ..LmSettings::default()
        };
        let out = minimize(&prob, &[5.0, 3.0, -2.0], &settings).unwrap();
        assert!(out.params[1] >= 0.3);
        assert_eq!(out.status, LmStatus::Converged);
        assert!((out.params[1] - 0.35).abs() < 1e-8);
    }

    #[test]
    fn iteration_limit_is_reported() {
        let inf = f64::INFINITY;
        let prob = ExpDecay::new([2.0, 0.7, 0.5], [-inf; 3], [inf; 3]);
        let s = LmSettings {
            max_iterations: 2,
            ..LmSettings::default()
        };
        let out = minimize(&prob, &[1.0, 2.0, 0.0], &s).unwrap();
        assert_eq!(out.status, LmStatus::MaxIterations);
        assert_eq!(out.iterations, 2);
    }

    #[test]
    fn start_outside_bounds_is_an_error() {
        let prob = ExpDecay::new([2.0, 0.7, 0.5], [0.0; 3], [1.0; 3]);
        let err = minimize(&prob, &[2.0, 0.5, 0.5], &LmSettings::default()).unwrap_err();
        assert!(err.to_string().contains("outside its bounds"), "{err}");
    }
}
