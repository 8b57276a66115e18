//! Profile-likelihood confidence intervals (Bates & Watts 1988 §6.1; Venables & Ripley,
//! MASS §8.4, R's `confint.nls`).
//!
//! For parameter `j` the profile t statistic is
//! `τ(v) = sign(v − θ̂ⱼ) √(S̃(v) − S(θ̂)) / s`, with `S = Σ rᵢ²` (twice the cost), `S̃(v)` the
//! minimum of `S` with `θⱼ` pinned at `v` and the other parameters refitted (within their
//! bounds), and `s² = S(θ̂) / (m − k)` the fit's residual variance. The 95 % profile
//! interval is `{v : |τ(v)| ≤ t₀.₉₇₅(m − k)}`. For a model linear in its parameters `τ` is
//! linear in `v` and the interval is exactly the Student-t interval `θ̂ⱼ ± t · se`; for a
//! non-linear model it follows the cost surface itself (asymmetric where the model bends),
//! without the quadratic approximation behind the standard error.
//!
//! Each end is found from the Student-t end by secant steps on `|τ| − t` (exact in one step
//! for a linear model), bracketing, then Illinois regula falsi, safeguarded: bisection while
//! the inner end of the bracket is on a flat part of the profile, and the secant of the last
//! two fits where τ rises steeply past one (a kink, where regula falsi keeps a far end and
//! creeps). A trial point where the model cannot be evaluated is not tried again: later
//! trials stop halfway to it. Every pinned fit starts from
//! the nearest solution already found, moved along the profile trace (the other parameters
//! as functions of the pinned one: first the fit's covariance slope `Σᵢⱼ / Σⱼⱼ`, then the
//! secant of the last two solutions) when that start has the lower cost: along a valley
//! of the cost, such as a scaling of masses, inertias, springs and dampers together, the
//! trace is a straight line the pinned fit then need not walk. An end that would pass a
//! parameter bound, where the model cannot be evaluated, or that the fit budget does not
//! reach, is reported as such ([`EndKind`]) rather than invented.

use super::lm::{minimize, LmSettings, LmStatus};
use super::problem::{JacobianSink, LeastSquaresProblem};
use super::IdentError;

/// A problem with parameter `index` pinned at `value`: the other `n − 1` parameters are free.
#[derive(Debug)]
pub struct Pinned<'a, P> {
    inner: &'a P,
    index: usize,
    value: f64,
    lower: Vec<f64>,
    upper: Vec<f64>,
    scale: Vec<f64>,
}

/// `v` without entry `index`.
fn without(v: &[f64], index: usize) -> Vec<f64> {
    v.iter()
        .enumerate()
        .filter(|(i, _)| *i != index)
        .map(|(_, x)| *x)
        .collect()
}

impl<'a, P: LeastSquaresProblem> Pinned<'a, P> {
    /// Pins parameter `index` of `inner` at `value` (physical units).
    pub fn new(inner: &'a P, index: usize, value: f64) -> Result<Self, IdentError> {
        let n = inner.n_params();
        if index >= n || n < 2 {
            return Err(IdentError::Invalid(format!(
                "cannot pin parameter {index} of a problem with {n} parameters"
            )));
        }
        Ok(Self {
            inner,
            index,
            value,
            lower: without(inner.lower(), index),
            upper: without(inner.upper(), index),
            scale: without(inner.scale(), index),
        })
    }

    /// The full parameter vector for the free ones `q`.
    pub fn full(&self, q: &[f64]) -> Vec<f64> {
        let mut p = Vec::with_capacity(q.len() + 1);
        p.extend_from_slice(&q[..self.index.min(q.len())]);
        p.push(self.value);
        p.extend_from_slice(&q[self.index.min(q.len())..]);
        p
    }

    /// The free parameters of a full vector `p`.
    pub fn reduce(&self, p: &[f64]) -> Vec<f64> {
        without(p, self.index)
    }
}

/// Forwards Jacobian rows without one column.
struct DropColumn<'s> {
    sink: &'s mut dyn JacobianSink,
    index: usize,
    n: usize,
    buf: Vec<f64>,
}

impl JacobianSink for DropColumn<'_> {
    fn push(&mut self, r: &[f64], jac: &[f64]) {
        self.buf.clear();
        for row in jac.chunks(self.n) {
            for (j, v) in row.iter().enumerate() {
                if j != self.index {
                    self.buf.push(*v);
                }
            }
        }
        self.sink.push(r, &self.buf);
    }

    fn push_columns(&mut self, r: &[f64], cols: &[&[f64]], weight: f64) {
        let kept: Vec<&[f64]> = cols
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != self.index)
            .map(|(_, c)| *c)
            .collect();
        self.sink.push_columns(r, &kept, weight);
    }
}

impl<P: LeastSquaresProblem> LeastSquaresProblem for Pinned<'_, P> {
    fn n_params(&self) -> usize {
        self.inner.n_params() - 1
    }
    fn n_residuals(&self) -> usize {
        self.inner.n_residuals()
    }
    fn lower(&self) -> &[f64] {
        &self.lower
    }
    fn upper(&self) -> &[f64] {
        &self.upper
    }
    fn scale(&self) -> &[f64] {
        &self.scale
    }
    fn residuals(&self, q: &[f64], r: &mut [f64]) -> Result<(), IdentError> {
        self.inner.residuals(&self.full(q), r)
    }
    fn linearize(&self, q: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
        let n = self.inner.n_params();
        let mut drop = DropColumn {
            sink,
            index: self.index,
            n,
            buf: Vec::with_capacity(128 * n),
        };
        self.inner.linearize(&self.full(q), &mut drop)
    }
}

/// Validated settings of [`profile_interval`].
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileSettings {
    /// An end is accepted when `| |τ| − t | ≤ tolerance · t`.
    pub tolerance: f64,
    /// Most pinned fits per end.
    pub max_fits: usize,
    /// Solver settings of the pinned fits (tight tolerances: `τ²` is a small difference of
    /// two costs).
    pub solver: LmSettings,
}

impl Default for ProfileSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            max_fits: 30,
            solver: LmSettings {
                ftol: 1e-13,
                xtol: 1e-13,
                gtol: 1e-15,
                ..LmSettings::default()
            },
        }
    }
}

impl ProfileSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), IdentError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 0.5) {
            return Err(IdentError::Invalid(format!(
                "profile tolerance must be in (0, 0.5), got {}",
                self.tolerance
            )));
        }
        if self.max_fits < 2 {
            return Err(IdentError::Invalid(
                "profile max_fits must be at least 2".into(),
            ));
        }
        self.solver.validate()
    }
}

/// How one end of a profile interval was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndKind {
    /// `|τ|` reaches `t` at the end (the normal case).
    Crossed,
    /// `|τ|` stays below `t` up to the parameter's bound: the interval is cut at the bound.
    AtBound,
    /// The model could not be evaluated beyond the end: the value is the farthest point
    /// reached, a lower limit of the end.
    NotReached,
    /// No crossing was found within [`ProfileSettings::max_fits`] pinned fits: the value is
    /// the farthest point reached with `|τ| < t`, a lower limit of the end.
    OutOfFits,
}

impl EndKind {
    /// The spelling in `fit.json` (`crossed`, `at_bound`, `not_reached`, `out_of_fits`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Crossed => "crossed",
            Self::AtBound => "at_bound",
            Self::NotReached => "not_reached",
            Self::OutOfFits => "out_of_fits",
        }
    }
}

/// One end of a profile interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileEnd {
    /// Parameter value at the end (physical units).
    pub value: f64,
    /// How it was found.
    pub kind: EndKind,
}

/// The profile interval of one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileInterval {
    /// Lower end.
    pub lower: ProfileEnd,
    /// Upper end.
    pub upper: ProfileEnd,
    /// Pinned fits evaluated, with `(v, τ(v))` of each, in order.
    pub trace: Vec<(f64, f64)>,
    /// Model evaluations.
    pub evaluations: u64,
    /// The smallest cost met by a pinned fit, when below the fit's own: the fit was not at
    /// the minimum (its intervals are then suspect).
    pub lower_cost: Option<f64>,
    /// Pinned fits that stopped before converging (iteration limit or stall): their cost is
    /// only an upper bound of the profile's, so an end may come too early.
    pub unconverged: usize,
}

/// The point reached on one side: value, |τ| and the refitted free parameters.
#[derive(Clone)]
struct Point {
    v: f64,
    tau: f64,
    q: Vec<f64>,
}

/// Computes the profile interval of parameter `index` of `problem` at the fit `p_hat`
/// (cost `cost_hat = ½ S(θ̂)`) with `dof = m − k` degrees of freedom and critical value
/// `t_crit` (e.g. `t₀.₉₇₅(dof)`); `se` is the parameter's standard error, which sets the
/// first trial ends `θ̂ ± t · se` (any positive guess works; the scale is used when it is
/// not finite). `slope`, when given, holds `dθᵢ/dθ_index` of every parameter along the
/// profile trace at the fit (`Σᵢ,index / Σindex,index` of the covariance; entry `index` is
/// ignored): the first pinned fits start there.
#[allow(clippy::too_many_arguments)]
pub fn profile_interval<P: LeastSquaresProblem>(
    problem: &P,
    p_hat: &[f64],
    cost_hat: f64,
    index: usize,
    dof: usize,
    t_crit: f64,
    se: f64,
    slope: Option<&[f64]>,
    settings: &ProfileSettings,
) -> Result<ProfileInterval, IdentError> {
    settings.validate()?;
    let n = problem.n_params();
    if p_hat.len() != n || index >= n {
        return Err(IdentError::Invalid(format!(
            "profile of parameter {index}: expected {n} parameter values, got {}",
            p_hat.len()
        )));
    }
    if dof == 0 || !(cost_hat.is_finite() && cost_hat > 0.0) {
        return Err(IdentError::Invalid(
            "profile interval: the fit has no residual degrees of freedom or a zero cost".into(),
        ));
    }
    if !(t_crit.is_finite() && t_crit > 0.0) {
        return Err(IdentError::Invalid(format!(
            "profile interval: critical value must be positive, got {t_crit}"
        )));
    }
    let slope = match slope {
        Some(s) if s.len() == n && s.iter().all(|v| v.is_finite()) => without(s, index),
        Some(s) => {
            return Err(IdentError::Invalid(format!(
                "profile of parameter {index}: the trace slope needs {n} finite values, got {}",
                s.len()
            )))
        }
        None => vec![0.0; n - 1],
    };
    let s2 = 2.0 * cost_hat / dof as f64;
    // The first trial ends: θ̂ ± t·se, but within half the parameter's magnitude (or its
    // scale) of θ̂ — an error bar of many times the value means the data hardly fix it, and
    // a first trial that far out leaves a bracket of many orders of magnitude to close.
    let magnitude = p_hat[index].abs().max(problem.scale()[index].abs());
    let first = if se.is_finite() && se > 0.0 {
        (t_crit * se).min(0.5 * magnitude)
    } else {
        0.1 * problem.scale()[index].abs().max(f64::MIN_POSITIVE)
    };
    let mut out = ProfileInterval {
        lower: ProfileEnd {
            value: p_hat[index],
            kind: EndKind::NotReached,
        },
        upper: ProfileEnd {
            value: p_hat[index],
            kind: EndKind::NotReached,
        },
        trace: Vec::new(),
        evaluations: 0,
        lower_cost: None,
        unconverged: 0,
    };
    for side in [-1.0, 1.0] {
        let end = profile_end(
            problem,
            p_hat,
            cost_hat,
            index,
            s2,
            t_crit,
            side * first,
            &slope,
            settings,
            &mut out,
        )?;
        if side < 0.0 {
            out.lower = end;
        } else {
            out.upper = end;
        }
    }
    Ok(out)
}

/// Walks from `θ̂` by `step` (signed) until `|τ| = t`.
#[allow(clippy::too_many_arguments)]
fn profile_end<P: LeastSquaresProblem>(
    problem: &P,
    p_hat: &[f64],
    cost_hat: f64,
    index: usize,
    s2: f64,
    t: f64,
    step: f64,
    slope: &[f64],
    settings: &ProfileSettings,
    out: &mut ProfileInterval,
) -> Result<ProfileEnd, IdentError> {
    let theta = p_hat[index];
    let bound = if step > 0.0 {
        problem.upper()[index]
    } else {
        problem.lower()[index]
    };
    let q_hat = without(p_hat, index);
    let mut inner = Point {
        v: theta,
        tau: 0.0,
        q: q_hat,
    };
    let mut outer: Option<Point> = None;
    // The trace slope dq/dv, and the last solution found (for the secant that replaces it).
    let mut slope = slope.to_vec();
    let mut last = inner.clone();
    let mut resid = vec![0.0; problem.n_residuals()];
    let mut v = theta + step;
    let mut fits = 0;
    // The failed trial point nearest θ̂: the model could not be evaluated there, so no
    // later trial goes that far again (they stop halfway to it).
    let mut wall: Option<f64> = None;
    // The last two fits' (v, τ), for the secant steps once the bracket is found.
    let mut recent: [Option<(f64, f64)>; 2] = [None, None];
    // Failures came back to within rounding of the inner point.
    let mut stuck = false;
    // Illinois: the bracket ends' values of |τ| − t, the retained end's halved each time
    // the same end is kept again.
    let (mut g_inner, mut g_outer) = (-t, 0.0_f64);
    let mut kept_inner = 0usize;
    let mut kept_outer = 0usize;
    // Bracket widths after the last two bracketed fits (0: none yet).
    let mut widths = [0.0_f64; 2];
    let past = |v: f64| if step > 0.0 { v > bound } else { v < bound };
    while fits < settings.max_fits {
        if past(v) {
            v = bound;
        }
        if let Some(w) = wall {
            if (v - w) * step >= 0.0 {
                v = 0.5 * (inner.v + w);
            }
        }
        fits += 1;
        let near = match &outer {
            Some(o) if (v - o.v).abs() < (v - inner.v).abs() => o,
            _ => &inner,
        };
        let pinned = Pinned::new(problem, index, v)?;
        let (start, evaluated) = trace_start(&pinned, near, v, &slope, &mut resid);
        out.evaluations += evaluated;
        let fit = match minimize(&pinned, &start, &settings.solver) {
            Ok(f) => f,
            Err(IdentError::ModelFailure(_) | IdentError::StartFailure(_)) => {
                if wall.is_none_or(|w| (v - w) * step < 0.0) {
                    wall = Some(v);
                }
                // the model cannot be evaluated here: treat as beyond reach, come back
                match &outer {
                    Some(o) => v = 0.5 * (inner.v + o.v),
                    None => v = 0.5 * (inner.v + v),
                }
                if (v - inner.v).abs() <= 1e-12 * theta.abs().max(step.abs()) {
                    stuck = true;
                    break;
                }
                continue;
            }
            Err(e) => return Err(e),
        };
        out.evaluations += fit.evaluations;
        if fit.status != LmStatus::Converged {
            out.unconverged += 1;
        }
        // A lower cost that would read as |τ| ≥ 0.01 (not the solvers' rounding).
        if fit.cost < cost_hat - 0.5e-4 * s2 {
            out.lower_cost = Some(out.lower_cost.map_or(fit.cost, |c: f64| c.min(fit.cost)));
        }
        let tau = (2.0 * (fit.cost - cost_hat)).max(0.0).sqrt() / s2.sqrt();
        out.trace.push((v, (v - theta).signum() * tau));
        let here = Point {
            v,
            tau,
            q: fit.params,
        };
        if here.v != last.v {
            for ((s, a), b) in slope.iter_mut().zip(&here.q).zip(&last.q) {
                *s = (a - b) / (here.v - last.v);
            }
        }
        last = here.clone();
        recent = [recent[1], Some((v, tau))];
        if (tau - t).abs() <= settings.tolerance * t {
            return Ok(ProfileEnd {
                value: v,
                kind: EndKind::Crossed,
            });
        }
        if tau < t {
            if v == bound {
                return Ok(ProfileEnd {
                    value: bound,
                    kind: EndKind::AtBound,
                });
            }
            g_inner = here.tau - t;
            inner = here;
            kept_outer += 1;
            kept_inner = 0;
            if kept_outer >= 2 {
                g_outer *= 0.5;
            }
        } else {
            g_outer = here.tau - t;
            outer = Some(here);
            kept_inner += 1;
            kept_outer = 0;
            if kept_inner >= 2 {
                g_inner *= 0.5;
            }
        }
        v = match &outer {
            None => {
                // secant through (θ̂, 0) and the inner point, aimed slightly past t so the
                // next point brackets; at least 10 % farther, at most 4 times
                let grow = if inner.tau > 0.0 {
                    (1.02 * t / inner.tau).clamp(1.1, 4.0)
                } else {
                    4.0
                };
                theta + (inner.v - theta) * grow
            }
            Some(o) => {
                let (ga, gb) = (g_inner, g_outer);
                let width = (o.v - inner.v).abs();
                // A fitted inner point (not θ̂ itself) with τ ≈ 0 is on a flat part, where
                // regula falsi would creep from it: bisect.
                let flat = inner.tau < 0.01 * t && (kept_outer >= 1 || inner.v != theta);
                // Where τ rises steeply past a flat part (a kink of the profile), regula
                // falsi keeps a far bracket end and creeps; the secant of the last two fits,
                // both on the rising part, converges superlinearly. It is taken when it stays
                // inside the bracket and at most halves the last step (Brent's safeguard).
                let secant = match recent {
                    [Some((v0, t0)), Some((v1, t1))]
                        if t0 > 0.01 * t && t1 > 0.01 * t && t1 != t0 && v1 != v0 =>
                    {
                        let x = v1 - (t1 - t) * (v1 - v0) / (t1 - t0);
                        let inside = (x - inner.v) * (x - o.v) < 0.0;
                        (inside && (x - v1).abs() <= 0.5 * (v1 - v0).abs()).then_some(x)
                    }
                    _ => None,
                };
                let x = if let Some(x) = secant {
                    x
                } else if flat || (widths[0] > 0.0 && width > 0.5 * widths[0]) {
                    // Regula falsi creeps where the profile is flat and then rises steeply
                    // (a parameter the data fix only through the other parameters' bounds):
                    // bisect there, and whenever two fits have not halved the bracket.
                    0.5 * (inner.v + o.v)
                } else {
                    inner.v - ga * (o.v - inner.v) / (gb - ga)
                };
                widths = [widths[1], width];
                if width <= 1e-13 * theta.abs().max(step.abs()) {
                    return Ok(ProfileEnd {
                        value: x,
                        kind: EndKind::Crossed,
                    });
                }
                x
            }
        };
    }
    Ok(ProfileEnd {
        value: inner.v,
        // Not reached when a failed evaluation is what stopped the walk before any trial
        // passed t; with a bracket, the fit budget ran out.
        kind: if stuck || (wall.is_some() && outer.is_none()) {
            EndKind::NotReached
        } else {
            EndKind::OutOfFits
        },
    })
}

/// The start of the pinned fit at `v`: the known solution `near` moved along the trace
/// slope to `v` (within the bounds) when that has the lower cost, else `near` itself; with
/// the number of model evaluations spent choosing.
fn trace_start<P: LeastSquaresProblem>(
    pinned: &Pinned<'_, P>,
    near: &Point,
    v: f64,
    slope: &[f64],
    resid: &mut [f64],
) -> (Vec<f64>, u64) {
    let dv = v - near.v;
    let moved: Vec<f64> = near
        .q
        .iter()
        .zip(slope)
        .zip(pinned.lower().iter().zip(pinned.upper()))
        .map(|((q, s), (lo, hi))| (q + s * dv).clamp(*lo, *hi))
        .collect();
    if moved == near.q {
        return (moved, 0);
    }
    let mut cost = |q: &[f64]| match pinned.residuals(q, resid) {
        Ok(()) => {
            let c: f64 = resid.iter().map(|r| r * r).sum();
            if c.is_finite() {
                c
            } else {
                f64::INFINITY
            }
        }
        Err(_) => f64::INFINITY,
    };
    if cost(&moved) < cost(&near.q) {
        (moved, 2)
    } else {
        (near.q.clone(), 2)
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::ident::linearization::{Accumulator, Reduction};
    use crate::ident::lm::tests::ExpDecay;
    use crate::ident::stats::fit_statistics;

    /// `n_residuals`, `lower`, `upper` and `scale` of a test problem with fields `x`, `lo`,
    /// `hi` and `scale`.
    macro_rules! data_accessors {
        () => {
            fn n_residuals(&self) -> usize {
                self.x.len()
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
        };
    }

    /// y = a + b x + c x² with a fixed pseudo-random perturbation: linear in the
    /// parameters.
    struct Quadratic {
        x: Vec<f64>,
        y: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        scale: Vec<f64>,
    }

    impl LeastSquaresProblem for Quadratic {
        fn n_params(&self) -> usize {
            3
        }
        data_accessors!();
        fn residuals(&self, p: &[f64], r: &mut [f64]) -> Result<(), IdentError> {
            for i in 0..self.x.len() {
                let x = self.x[i];
                r[i] = p[0] + p[1] * x + p[2] * x * x - self.y[i];
            }
            Ok(())
        }
        fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
            for i in 0..self.x.len() {
                let x = self.x[i];
                sink.push(
                    &[p[0] + p[1] * x + p[2] * x * x - self.y[i]],
                    &[1.0, x, x * x],
                );
            }
            Ok(())
        }
    }

    fn fit_and_stats<P: LeastSquaresProblem>(
        prob: &P,
        p0: &[f64],
    ) -> (Vec<f64>, f64, crate::ident::stats::FitStatistics) {
        let tight = ProfileSettings::default().solver;
        let out = minimize(prob, p0, &tight).unwrap();
        let mut acc = Accumulator::new(prob.scale(), Reduction::Qr);
        prob.linearize(&out.params, &mut acc).unwrap();
        let lin = acc.finish().unwrap();
        let names: Vec<String> = (0..prob.n_params()).map(|j| format!("p{j}")).collect();
        let st = fit_statistics(
            &lin,
            prob.scale(),
            &out.params,
            prob.lower(),
            prob.upper(),
            &names,
        );
        (out.params, out.cost, st)
    }

    /// The profile interval of parameter `j` at the fit `(p, cost, st)`, default settings.
    fn profile_of<P: LeastSquaresProblem>(
        prob: &P,
        p: &[f64],
        cost: f64,
        j: usize,
        st: &crate::ident::stats::FitStatistics,
    ) -> ProfileInterval {
        let se = st.params[j].std_error.unwrap();
        profile_interval(
            prob,
            p,
            cost,
            j,
            st.dof,
            st.t95,
            se,
            None,
            &ProfileSettings::default(),
        )
        .unwrap()
    }

    /// For a model linear in its parameters the profile interval is the Student-t interval
    /// (whose standard errors `stats` checks against the textbook formulas), found with one
    /// pinned fit per end.
    #[test]
    fn linear_model_profile_equals_student_t_interval() {
        let x: Vec<f64> = (0..40).map(|i| i as f64 * 0.25 - 3.0).collect();
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, x)| 1.5 - 0.8 * x + 0.3 * x * x + 0.2 * (((i * 37) % 11) as f64 - 5.0) / 5.0)
            .collect();
        let inf = f64::INFINITY;
        let prob = Quadratic {
            x,
            y,
            lo: vec![-inf; 3],
            hi: vec![inf; 3],
            scale: vec![1.0, 0.5, 0.1],
        };
        let (p, cost, st) = fit_and_stats(&prob, &[0.0, 0.0, 0.0]);
        for j in 0..3 {
            let se = st.params[j].std_error.unwrap();
            let ci = st.params[j].ci95.unwrap();
            let prof = profile_interval(
                &prob,
                &p,
                cost,
                j,
                st.dof,
                st.t95,
                se,
                None,
                &ProfileSettings::default(),
            )
            .unwrap();
            assert_eq!(prof.lower.kind, EndKind::Crossed);
            assert_eq!(prof.upper.kind, EndKind::Crossed);
            assert_eq!(prof.trace.len(), 2, "{:?}", prof.trace);
            let half = ci[1] - p[j];
            assert!(
                (prof.lower.value - ci[0]).abs() < 1e-6 * half,
                "{prof:?} vs {ci:?}"
            );
            assert!(
                (prof.upper.value - ci[1]).abs() < 1e-6 * half,
                "{prof:?} vs {ci:?}"
            );
        }
    }

    /// A non-linear problem with few noisy points (tests/reference/ident_profile.py: scipy
    /// least_squares on each pinned problem, brentq for |τ| = t): the profile ends agree with
    /// scipy's to 1e-4 of the half-width, and for the decay rate they are clearly asymmetric
    /// and unlike the Student-t ends.
    #[test]
    fn nonlinear_profile_matches_scipy_reference() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ident_profile.json");
        let text = std::fs::read_to_string(path).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let arr = |k: &str| -> Vec<f64> {
            v[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let inf = f64::INFINITY;
        let mut prob = ExpDecay::new([1.0, 1.0, 0.0], [-inf; 3], [inf; 3]);
        prob.t = arr("t");
        prob.y = arr("y");
        let (p, cost, st) = fit_and_stats(&prob, &[1.0, 1.0, 0.0]);
        assert!((st.t95 - v["t95"].as_f64().unwrap()).abs() < 1e-10);
        assert!((2.0 * cost / v["sum_sq"].as_f64().unwrap() - 1.0).abs() < 1e-10);
        for j in 0..3 {
            let r = &v["parameters"][j];
            let want_value = r["value"].as_f64().unwrap();
            assert!((p[j] - want_value).abs() < 1e-8 * want_value.abs());
            let want_se = r["std_error"].as_f64().unwrap();
            let se = st.params[j].std_error.unwrap();
            assert!((se / want_se - 1.0).abs() < 1e-7);
            let want: Vec<f64> = r["profile_ci95"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let prof = profile_interval(
                &prob,
                &p,
                cost,
                j,
                st.dof,
                st.t95,
                se,
                None,
                &ProfileSettings::default(),
            )
            .unwrap();
            let half = st.t95 * se;
            for (got, want) in [(prof.lower, want[0]), (prof.upper, want[1])] {
                assert_eq!(got.kind, EndKind::Crossed);
                assert!(
                    (got.value - want).abs() < 1e-4 * half,
                    "p{j}: {} vs scipy {want}",
                    got.value
                );
            }
            if j == 1 {
                let (lo, hi) = (p[1] - prof.lower.value, prof.upper.value - p[1]);
                assert!(
                    hi / lo > 1.15,
                    "decay rate profile not asymmetric: {lo} {hi}"
                );
                let ci = st.params[1].ci95.unwrap();
                assert!((prof.lower.value - ci[0]).abs() > 0.1 * half);
            }
        }
    }

    /// A bound inside the interval cuts it (reported as such), and pinning checks its index.
    #[test]
    fn bound_inside_the_interval_cuts_it() {
        let x: Vec<f64> = (0..40).map(|i| i as f64 * 0.25 - 3.0).collect();
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, x)| 1.5 - 0.8 * x + 0.3 * x * x + 0.2 * (((i * 37) % 11) as f64 - 5.0) / 5.0)
            .collect();
        let inf = f64::INFINITY;
        let mut prob = Quadratic {
            x,
            y,
            lo: vec![-inf; 3],
            hi: vec![inf; 3],
            scale: vec![1.0, 0.5, 0.1],
        };
        let (p, cost, st) = fit_and_stats(&prob, &[0.0, 0.0, 0.0]);
        let ci = st.params[0].ci95.unwrap();
        let cut = p[0] + 0.5 * (ci[1] - p[0]);
        prob.hi[0] = cut;
        let prof = profile_of(&prob, &p, cost, 0, &st);
        assert_eq!(
            prof.upper,
            ProfileEnd {
                value: cut,
                kind: EndKind::AtBound
            }
        );
        assert_eq!(prof.lower.kind, EndKind::Crossed);
        assert!(Pinned::new(&prob, 3, 0.0).is_err());
        let pin = Pinned::new(&prob, 1, 7.0).unwrap();
        assert_eq!(pin.full(&[1.0, 2.0]), vec![1.0, 7.0, 2.0]);
        assert_eq!(pin.reduce(&[1.0, 7.0, 2.0]), vec![1.0, 2.0]);
    }

    /// y = a·b·x: only the product is identifiable, and the bounds of b fix a.
    struct Product {
        x: Vec<f64>,
        y: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        scale: Vec<f64>,
        /// The model cannot be evaluated for a above this.
        fail_above: f64,
        /// Nor for a at or below this.
        fail_at_or_below: f64,
        /// The model is y = (a·b)^power·x.
        power: i32,
    }

    impl LeastSquaresProblem for Product {
        fn n_params(&self) -> usize {
            2
        }
        data_accessors!();
        fn residuals(&self, p: &[f64], r: &mut [f64]) -> Result<(), IdentError> {
            if p[0] > self.fail_above || p[0] <= self.fail_at_or_below {
                return Err(IdentError::ModelFailure("a is out of range".into()));
            }
            for i in 0..self.x.len() {
                r[i] = (p[0] * p[1]).powi(self.power) * self.x[i] - self.y[i];
            }
            Ok(())
        }
        fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
            if p[0] > self.fail_above || p[0] <= self.fail_at_or_below {
                return Err(IdentError::ModelFailure("a is out of range".into()));
            }
            let k = f64::from(self.power);
            let ab = p[0] * p[1];
            let dk = k * ab.powi(self.power - 1);
            for i in 0..self.x.len() {
                let x = self.x[i];
                let r = ab.powi(self.power) * x - self.y[i];
                sink.push(&[r], &[dk * p[1] * x, dk * p[0] * x]);
            }
            Ok(())
        }
    }

    fn product(fail_above: f64) -> Product {
        let x: Vec<f64> = (1..=30).map(|i| 0.1 * i as f64).collect();
        let y = x
            .iter()
            .enumerate()
            .map(|(i, x)| 3.0 * x + 0.05 * (((i * 37) % 11) as f64 - 5.0) / 5.0)
            .collect();
        Product {
            x,
            y,
            lo: vec![0.01, 0.5],
            hi: vec![100.0, 2.0],
            scale: vec![1.0, 1.0],
            fail_above,
            fail_at_or_below: f64::NEG_INFINITY,
            power: 1,
        }
    }

    /// A flat profile: with b ∈ [0.5, 2] and only a·b = c identified, the profile of a is
    /// flat from c/2 to c/0.5 and then linear (b at its bound), so the ends are exactly
    /// a = (c ∓ t s / √Σx²) / b_bound with c = Σxy / Σx² and s² = S_min / dof. Before the
    /// trace start and the bisection safeguard the walk ran out of fits inside the flat part;
    /// the rank-deficient normal matrix is reduced by QR (its Cholesky factor fails).
    #[test]
    fn flat_profile_ends_where_the_bounds_of_the_others_bind() {
        let prob = product(f64::INFINITY);
        let (p, cost, st) = fit_and_stats(&prob, &[1.0, 1.0]);
        let sxx: f64 = prob.x.iter().map(|x| x * x).sum();
        let sxy: f64 = prob.x.iter().zip(&prob.y).map(|(x, y)| x * y).sum();
        let c = sxy / sxx;
        assert!((p[0] * p[1] - c).abs() < 1e-9 * c, "{p:?} vs c = {c}");
        let s_min: f64 = prob
            .x
            .iter()
            .zip(&prob.y)
            .map(|(x, y)| (y - c * x).powi(2))
            .sum();
        let s = (s_min / st.dof as f64).sqrt();
        let d = st.t95 * s / sxx.sqrt();
        let (lo, hi) = ((c - d) / 2.0, (c + d) / 0.5);
        let prof = profile_of(&prob, &p, cost, 0, &st);
        assert_eq!(prof.lower.kind, EndKind::Crossed, "{prof:?}");
        assert_eq!(prof.upper.kind, EndKind::Crossed, "{prof:?}");
        assert!((prof.lower.value - lo).abs() < 1e-4 * d, "{prof:?} vs {lo}");
        assert!((prof.upper.value - hi).abs() < 1e-4 * d, "{prof:?} vs {hi}");
        assert!(prof.lower_cost.is_none(), "{prof:?}");
    }

    /// The flat-then-steep profile again, y = (a·b)³·x, with a's lower bound at 0 where the
    /// model cannot be evaluated (a mass is "must be positive"), and b's range narrow, so that
    /// beyond the flat part τ rises, curving, by many times t within a short distance (the
    /// ends are a = (c ∓ t s / √Σx²)^⅓ / b_bound) — the profile of the M151's mass
    /// when masses, inertias, springs and dampers are all free. The walk must not return to
    /// the failing bound once it failed there, and must not creep from the flat side of the
    /// bracket (bisection there, secant steps where τ rises): the M151's profile spent its 30
    /// fits that way and reported the end as not reached.
    #[test]
    fn steep_end_past_a_failing_bound_is_crossed_in_few_fits() {
        let mut prob = product(f64::INFINITY);
        prob.lo = vec![0.0, 0.1];
        prob.hi = vec![100.0, 20.0];
        prob.fail_at_or_below = 0.0;
        prob.power = 3;
        let (p, cost, st) = fit_and_stats(&prob, &[5.0, 0.288]);
        let sxx: f64 = prob.x.iter().map(|x| x * x).sum();
        let sxy: f64 = prob.x.iter().zip(&prob.y).map(|(x, y)| x * y).sum();
        let c = sxy / sxx;
        let s_min: f64 = prob
            .x
            .iter()
            .zip(&prob.y)
            .map(|(x, y)| (y - c * x).powi(2))
            .sum();
        let d = st.t95 * (s_min / st.dof as f64).sqrt() / sxx.sqrt();
        let (lo, hi) = ((c - d).cbrt() / 20.0, (c + d).cbrt() / 0.1);
        // An unidentifiable a: its standard error is unbounded, so the first trials are half
        // its value away.
        // The walk as it was used 29 fits on the lower end here, six of them failing at
        // a = 0 and seven creeping from the flat side; it now needs 16 (one failing).
        let settings = ProfileSettings {
            max_fits: 20,
            ..ProfileSettings::default()
        };
        let prof =
            profile_interval(&prob, &p, cost, 0, st.dof, st.t95, 1e9, None, &settings).unwrap();
        assert_eq!(prof.lower.kind, EndKind::Crossed, "{prof:?}");
        assert_eq!(prof.upper.kind, EndKind::Crossed, "{prof:?}");
        assert!((prof.lower.value - lo).abs() < 1e-4 * d, "{prof:?} vs {lo}");
        assert!((prof.upper.value - hi).abs() < 1e-4 * d, "{prof:?} vs {hi}");
    }

    /// Where the pinned fit cannot even start (the model fails there), the end is reported
    /// as not reached — a lower limit short of the failure — instead of failing the profile.
    #[test]
    fn failing_model_beyond_an_end_is_not_reached() {
        let edge = 2.5;
        let prob = product(edge);
        let (p, cost, st) = fit_and_stats(&prob, &[1.0, 2.0]);
        assert!(p[0] < edge);
        let prof = profile_of(&prob, &p, cost, 0, &st);
        assert_eq!(prof.upper.kind, EndKind::NotReached, "{prof:?}");
        assert!(
            prof.upper.value <= edge && prof.upper.value > p[0],
            "{prof:?}"
        );
        assert_eq!(prof.lower.kind, EndKind::Crossed, "{prof:?}");
    }
}
