//! The comfort–travel trade-off: the optimal index over a range of travel limits.
//!
//! The exact front J*(T) is non-increasing in the limit T (a design feasible under a limit
//! is feasible under every looser one), but a local optimiser can land in a worse local
//! optimum at one limit. So the front is computed by two warm-started sweeps — tight to
//! loose and loose to tight, each point starting from its neighbour's optimum — keeping
//! the better result at every limit, and then repaired: wherever a looser limit came out
//! worse than the next tighter one, it is optimised again from the tighter one's
//! (feasible) optimum. A point that ends uncertified (iteration limit, stall) at a feasible
//! design is restarted once from there.

use serde::Serialize;

use super::{optimize, DesignLimits, DesignModel, DesignResult, DesignStatus, SqpSettings};
use crate::sensitivity::problem::Bounds;
use crate::sensitivity::{Progress, SensitivityError};

/// One point of the comfort–travel trade-off.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParetoPoint {
    /// The travel limit, m.
    pub travel_limit: f64,
    /// The optimal index under it, m/s².
    pub index: f64,
    /// The largest travel measure at that optimum, m.
    pub travel: f64,
    /// How that optimisation ended.
    pub status: DesignStatus,
    /// Its largest relative constraint violation max(0, value/limit − 1).
    pub max_violation: f64,
    /// Whether every constraint holds to the solver's feasibility tolerance.
    pub feasible: bool,
    /// The optimum parameter vector (physical units).
    pub parameters: Vec<f64>,
}

/// Feasible beats infeasible; then the lower index (feasible) or the smaller violation.
pub(super) fn better(a: &DesignResult, b: &DesignResult, feasibility: f64) -> bool {
    let (fa, fb) = (
        a.max_violation <= feasibility,
        b.max_violation <= feasibility,
    );
    match (fa, fb) {
        (true, false) => true,
        (false, true) => false,
        (true, true) => a.index < b.index,
        (false, false) => a.max_violation < b.max_violation,
    }
}

/// The comfort–travel Pareto front: the optimum index for each travel limit in
/// `travel_limits` (other limits as in `limits`), sorted by limit, monotone (see the
/// module documentation): among feasible points a looser limit never has a larger index.
pub fn pareto_front<M: DesignModel + ?Sized>(
    model: &M,
    p0: &[f64],
    bounds: &Bounds,
    limits: &DesignLimits,
    travel_limits: &[f64],
    settings: &SqpSettings,
    progress: &dyn Progress,
) -> Result<Vec<ParetoPoint>, SensitivityError> {
    if let Some(t) = travel_limits.iter().find(|t| !(t.is_finite() && **t > 0.0)) {
        return Err(SensitivityError::Invalid(format!(
            "Pareto travel limits must be positive, got {t} m"
        )));
    }
    let mut order: Vec<f64> = travel_limits.to_vec();
    order.sort_by(f64::total_cmp);
    order.dedup();
    let k = order.len();
    if k == 0 {
        return Ok(Vec::new());
    }
    let run = |start: &[f64], t: f64| {
        let lim = DesignLimits {
            travel: t,
            ..*limits
        };
        optimize(model, start, bounds, &lim, settings, progress)
    };
    // Tight to loose.
    let mut forward: Vec<DesignResult> = Vec::with_capacity(k);
    for (i, &t) in order.iter().enumerate() {
        let start = if i == 0 {
            p0.to_vec()
        } else {
            forward[i - 1].optimum()
        };
        forward.push(run(&start, t)?);
    }
    // Loose to tight.
    let mut backward: Vec<Option<DesignResult>> = vec![None; k];
    let mut start = p0.to_vec();
    for i in (0..k).rev() {
        let r = run(&start, order[i])?;
        start = r.optimum();
        backward[i] = Some(r);
    }
    let mut best: Vec<DesignResult> = forward
        .into_iter()
        .zip(backward)
        .map(|(f, b)| match b {
            Some(b) if better(&b, &f, settings.feasibility) => b,
            _ => f,
        })
        .collect();
    // Repair: a looser limit must not be worse than a feasible tighter one.
    for i in 1..k {
        let (tight, loose) = (&best[i - 1], &best[i]);
        let tight_feasible = tight.max_violation <= settings.feasibility;
        let worse = loose.max_violation > settings.feasibility || loose.index > tight.index;
        if tight_feasible && worse {
            let r = run(&tight.optimum(), order[i])?;
            if better(&r, &best[i], settings.feasibility) {
                best[i] = r;
            }
        }
    }
    // A point left uncertified (iteration limit or stall) at a feasible design is
    // restarted from there once (fresh Hessian and trust region); the restart is kept
    // unless it is worse.
    for (i, &t) in order.iter().enumerate() {
        let b = &best[i];
        let uncertified = matches!(
            b.status,
            DesignStatus::MaxIterations | DesignStatus::Stalled
        );
        if uncertified && b.max_violation <= settings.feasibility {
            let r = run(&b.optimum(), t)?;
            let slack = 1e-12 * b.index.abs();
            if r.max_violation <= settings.feasibility && r.index <= b.index + slack {
                best[i] = r;
            }
        }
    }
    Ok(order
        .iter()
        .zip(best)
        .map(|(&t, r)| ParetoPoint {
            travel_limit: t,
            index: r.index,
            travel: r
                .constraints
                .iter()
                .filter(|c| c.name.starts_with("travel"))
                .fold(0.0_f64, |a, c| a.max(c.value)),
            status: r.status,
            max_violation: r.max_violation,
            feasible: r.max_violation <= settings.feasibility,
            parameters: r.optimum(),
        })
        .collect())
}
