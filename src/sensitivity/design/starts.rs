//! Multi-start design (`roadsim optimize --starts N`).
//!
//! The SQP of [`optimize`] is local: from the nominal design it reaches the optimum of that
//! design's basin, and a design space with several local optima (common once constraints
//! are active at different corners) may hold better ones. A multi-start design runs the SQP
//! from the nominal design and from `N − 1` more starts — a seeded Latin hypercube over the
//! design ranges (each parameter's range cut in `N − 1` equal strata, one start in each,
//! the strata of the parameters paired at random) — and keeps the best end: the feasible one
//! (every constraint within the feasibility tolerance) of lowest J, else the least
//! infeasible; ties go to the earlier start, so the nominal start wins them. Starts run one
//! after another (each SQP already evaluates its gradients in parallel), so the result does
//! not depend on the thread count.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::pareto::better;
use super::{optimize, DesignLimits, DesignModel, DesignResult, DesignStatus, SqpSettings};
use crate::sensitivity::problem::Bounds;
use crate::sensitivity::{Progress, SensitivityError};

/// Most starts of one design (each is a whole SQP run).
pub const MAX_STARTS: usize = 1000;

/// How many starts, and the seed of the extra ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartSettings {
    /// Starts, the nominal design included: 1 (the nominal design only) to [`MAX_STARTS`].
    pub starts: usize,
    /// Seed of the Latin hypercube (ChaCha8).
    pub seed: u64,
}

impl Default for StartSettings {
    fn default() -> Self {
        Self { starts: 1, seed: 1 }
    }
}

/// Where one start's SQP ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StartOutcome {
    /// The start design (physical units, in parameter order).
    pub start: Vec<f64>,
    /// How its SQP ended; `null` when the model could not be evaluated there (`error`).
    pub status: Option<DesignStatus>,
    /// J at its end, m/s² (`null` with `error`).
    pub index: Option<f64>,
    /// Its largest relative constraint violation (`null` with `error`).
    pub max_violation: Option<f64>,
    /// The end design (physical units; empty with `error`).
    pub end: Vec<f64>,
    /// Why the SQP could not run from this start.
    pub error: Option<String>,
}

/// The result of [`optimize_from_starts`].
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStartResult {
    /// Which start gave the best end (0: the nominal design).
    pub best: usize,
    /// The best end's optimisation.
    pub result: DesignResult,
    /// Every start's outcome, in order.
    pub starts: Vec<StartOutcome>,
}

/// The starts: `p0` first, then `settings.starts − 1` points of a seeded Latin hypercube
/// over `bounds` (module docs).
pub fn start_points(
    p0: &[f64],
    bounds: &Bounds,
    settings: &StartSettings,
) -> Result<Vec<Vec<f64>>, SensitivityError> {
    if settings.starts == 0 || settings.starts > MAX_STARTS {
        return Err(SensitivityError::Invalid(format!(
            "starts must be 1 to {MAX_STARTS}, got {}",
            settings.starts
        )));
    }
    if bounds.len() != p0.len() {
        return Err(SensitivityError::Invalid(format!(
            "{} start values, {} bounds",
            p0.len(),
            bounds.len()
        )));
    }
    let extra = settings.starts - 1;
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut out = vec![p0.to_vec()];
    out.extend((0..extra).map(|_| vec![0.0; p0.len()]));
    for i in 0..p0.len() {
        let mut strata: Vec<usize> = (0..extra).collect();
        strata.shuffle(&mut rng);
        let (lo, hi) = (bounds.lo[i], bounds.hi[i]);
        for (s, start) in strata.into_iter().zip(out.iter_mut().skip(1)) {
            let u = (s as f64 + rng.random::<f64>()) / extra as f64;
            start[i] = (lo + u * (hi - lo)).clamp(lo, hi);
        }
    }
    Ok(out)
}

/// [`optimize`] from every start of [`start_points`], keeping the best end (module docs).
/// A start other than the nominal one at which the model cannot be evaluated is recorded
/// with its error; an error at the nominal start is returned.
pub fn optimize_from_starts<M: DesignModel + ?Sized>(
    model: &M,
    p0: &[f64],
    bounds: &Bounds,
    limits: &DesignLimits,
    settings: &SqpSettings,
    starts: &StartSettings,
    progress: &dyn Progress,
) -> Result<MultiStartResult, SensitivityError> {
    let points = start_points(p0, bounds, starts)?;
    let mut best: Option<(usize, DesignResult)> = None;
    let mut outcomes = Vec::with_capacity(points.len());
    for (k, start) in points.into_iter().enumerate() {
        match optimize(model, &start, bounds, limits, settings, progress) {
            Ok(r) => {
                outcomes.push(StartOutcome {
                    start,
                    status: Some(r.status),
                    index: Some(r.index),
                    max_violation: Some(r.max_violation),
                    end: r.optimum(),
                    error: None,
                });
                let replace = best
                    .as_ref()
                    .is_none_or(|(_, b)| better(&r, b, settings.feasibility));
                if replace {
                    best = Some((k, r));
                }
            }
            Err(e @ (SensitivityError::Evaluation { .. } | SensitivityError::NonFinite { .. }))
                if k > 0 =>
            {
                outcomes.push(StartOutcome {
                    start,
                    status: None,
                    index: None,
                    max_violation: None,
                    end: Vec::new(),
                    error: Some(e.to_string()),
                });
            }
            Err(e) => return Err(e),
        }
    }
    match best {
        Some((best, result)) => Ok(MultiStartResult {
            best,
            result,
            starts: outcomes,
        }),
        None => Err(SensitivityError::Invalid("no start was optimised".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensitivity::design::tests::Analytic;
    use crate::sensitivity::design::{DesignResponse, TravelMeasure};
    use crate::sensitivity::NoProgress;

    /// Two basins: J = 2 + (x² − 1)² + 0.3 x + (y − 0.5)² on [−2, 2] × [0, 1], travel x + 3
    /// (never binding under the limit 10). Its stationary points in x solve
    /// 4x(x² − 1) + 0.3 = 0: a local minimum near x = +0.96 (J ≈ 2.29) and the global one
    /// near x = −1.04 (J ≈ 1.69).
    fn two_basins(p: &[f64]) -> DesignResponse {
        let (x, y) = (p[0], p[1]);
        DesignResponse {
            index: 2.0 + (x * x - 1.0).powi(2) + 0.3 * x + (y - 0.5).powi(2),
            travel_peak: vec![x + 3.0],
            travel_rms: vec![0.5 * (x + 3.0)],
            tire_load_ratio: vec![0.1],
            travel_samples: Vec::new(),
        }
    }

    /// The root of 4x(x² − 1) + 0.3 near `x` (Newton on the cubic), and J there.
    fn stationary(mut x: f64) -> (f64, f64) {
        for _ in 0..50 {
            x -= (4.0 * x * (x * x - 1.0) + 0.3) / (12.0 * x * x - 4.0);
        }
        (x, 2.0 + (x * x - 1.0).powi(2) + 0.3 * x)
    }

    fn setup() -> (Analytic, Bounds, DesignLimits) {
        let m = Analytic::new(two_basins);
        let bounds = Bounds::new(&m.0, vec![-2.0, 0.0], vec![2.0, 1.0]).unwrap();
        let limits = DesignLimits {
            travel: 10.0,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 1.0,
        };
        (m, bounds, limits)
    }

    #[test]
    fn starts_find_the_global_optimum_the_nominal_start_misses() {
        let (m, bounds, limits) = setup();
        let settings = SqpSettings::default();
        let (x_local, j_local) = stationary(1.0);
        let (x_global, j_global) = stationary(-1.0);
        // From the nominal start alone: the local optimum of its basin.
        let one = optimize_from_starts(
            &m,
            &[1.5, 0.9],
            &bounds,
            &limits,
            &settings,
            &StartSettings::default(),
            &NoProgress,
        )
        .unwrap();
        assert_eq!((one.best, one.starts.len()), (0, 1));
        assert!((one.result.optimum()[0] - x_local).abs() < 1e-4, "{one:?}");
        assert!((one.result.index - j_local).abs() < 1e-8);
        // Eight starts: the global optimum, and the result is the best of their ends.
        let many = optimize_from_starts(
            &m,
            &[1.5, 0.9],
            &bounds,
            &limits,
            &settings,
            &StartSettings { starts: 8, seed: 3 },
            &NoProgress,
        )
        .unwrap();
        assert_eq!(many.starts.len(), 8);
        assert!(many.best > 0);
        let p = many.result.optimum();
        assert!(
            (p[0] - x_global).abs() < 1e-4 && (p[1] - 0.5).abs() < 1e-4,
            "{p:?}"
        );
        assert!((many.result.index - j_global).abs() < 1e-8);
        let lowest = many
            .starts
            .iter()
            .filter_map(|s| s.index)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(lowest, many.result.index);
        assert_eq!(many.starts[0].index, Some(one.result.index));
        // Both basins are reached by some start.
        assert!(many
            .starts
            .iter()
            .any(|s| (s.end[0] - x_local).abs() < 1e-4));
    }

    #[test]
    fn starts_are_a_seeded_latin_hypercube_in_the_bounds() {
        let (_, bounds, _) = setup();
        let s = StartSettings {
            starts: 11,
            seed: 7,
        };
        let pts = start_points(&[1.5, 0.9], &bounds, &s).unwrap();
        assert_eq!(pts.len(), 11);
        assert_eq!(pts[0], vec![1.5, 0.9]);
        for i in 0..2 {
            let (lo, hi) = (bounds.lo[i], bounds.hi[i]);
            let mut strata: Vec<usize> = pts[1..]
                .iter()
                .map(|p| ((p[i] - lo) / (hi - lo) * 10.0).floor() as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..10).collect::<Vec<_>>(), "parameter {i}");
        }
        assert_eq!(pts, start_points(&[1.5, 0.9], &bounds, &s).unwrap());
        let other = start_points(&[1.5, 0.9], &bounds, &StartSettings { seed: 8, ..s }).unwrap();
        assert_ne!(pts, other);
        for bad in [0, MAX_STARTS + 1] {
            let e = start_points(
                &[1.5, 0.9],
                &bounds,
                &StartSettings {
                    starts: bad,
                    seed: 1,
                },
            );
            assert!(matches!(e, Err(SensitivityError::Invalid(_))));
        }
    }
}
