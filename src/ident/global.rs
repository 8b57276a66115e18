//! Optional global start (`--starts N`): seeded candidates in a box around the start, the
//! best one refined by a Nelder–Mead simplex (an argmin [`Solver`], so argmin's executor owns
//! the loop) on a cheap problem — normally the fit problem on a shortened record — to find
//! the basin; the Levenberg–Marquardt polish then runs on the full problem.
//!
//! Points are clamped into the bounds; a model failure counts as infinite cost.

use argmin::core::{Error as ArgminError, Executor, IterState, Problem, Solver, State, KV};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::lm::Borrowed;
use super::problem::{half_sum_sq, LeastSquaresProblem};
use super::IdentError;

/// Settings of the global start.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalSettings {
    /// Candidate points (including the start).
    pub starts: usize,
    /// Seed (ChaCha8).
    pub seed: u64,
    /// Relative half-width of the candidate box around the start (0.5: ±50 %).
    pub spread: f64,
    /// Nelder–Mead iterations.
    pub iterations: u64,
}

impl Default for GlobalSettings {
    fn default() -> Self {
        Self {
            starts: 16,
            seed: 1,
            spread: 0.5,
            iterations: 400,
        }
    }
}

/// Result of the global start.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalOutcome {
    /// Best point found (physical units).
    pub best: Vec<f64>,
    /// Its cost on the cheap problem.
    pub cost: f64,
    /// Cost evaluations used.
    pub evaluations: u64,
}

fn cost_at<P: LeastSquaresProblem>(p: &P, x: &[f64], buf: &mut [f64]) -> Result<f64, IdentError> {
    match p.residuals(x, buf) {
        Ok(()) => {
            let c = half_sum_sq(buf);
            Ok(if c.is_finite() { c } else { f64::INFINITY })
        }
        Err(IdentError::ModelFailure(_)) => Ok(f64::INFINITY),
        Err(e) => Err(e),
    }
}

/// Nelder–Mead (Lagarias et al. 1998 coefficients 1, 2, ½, ½) in scaled coordinates.
#[derive(Debug)]
pub struct NelderMead {
    simplex: Vec<(Vec<f64>, f64)>,
    scale: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The bounds in physical units: scaled points are clamped again after un-scaling, whose
    /// rounding could otherwise leave a bound by an ulp (31000.000000000004 > 31000).
    lo_phys: Vec<f64>,
    hi_phys: Vec<f64>,
    buf: Vec<f64>,
    /// Cost evaluations.
    pub evaluations: u64,
}

type NmState = IterState<Vec<f64>, (), (), (), (), f64>;

impl NelderMead {
    fn eval<P: LeastSquaresProblem>(&mut self, p: &P, x: &mut [f64]) -> Result<f64, IdentError> {
        for ((v, lo), hi) in x.iter_mut().zip(&self.lo).zip(&self.hi) {
            *v = v.clamp(*lo, *hi);
        }
        let phys = self.physical(x);
        self.evaluations += 1;
        cost_at(p, &phys, &mut self.buf)
    }
    fn sort(&mut self) {
        self.simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    }
    /// A scaled point in physical units, within the physical bounds.
    fn physical(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(&self.scale)
            .zip(self.lo_phys.iter().zip(&self.hi_phys))
            .map(|((a, s), (lo, hi))| (a * s).clamp(*lo, *hi))
            .collect()
    }
    fn best_physical(&self) -> Vec<f64> {
        self.simplex
            .first()
            .map(|(x, _)| self.physical(x))
            .unwrap_or_default()
    }
}

fn err(e: IdentError) -> ArgminError {
    ArgminError::new(e)
}

impl<P: LeastSquaresProblem> Solver<Borrowed<'_, P>, NmState> for NelderMead {
    fn name(&self) -> &str {
        "Nelder-Mead"
    }

    fn init(
        &mut self,
        problem: &mut Problem<Borrowed<'_, P>>,
        state: NmState,
    ) -> Result<(NmState, Option<KV>), ArgminError> {
        let p = problem
            .problem
            .as_ref()
            .ok_or_else(|| err(IdentError::Solver("no problem".into())))?
            .0;
        let x0 = state
            .get_param()
            .cloned()
            .ok_or_else(|| err(IdentError::Invalid("no start".into())))?;
        let n = x0.len();
        self.buf = vec![0.0; p.n_residuals()];
        let mut x = x0.clone();
        let f0 = self.eval(p, &mut x).map_err(err)?;
        self.simplex = vec![(x, f0)];
        for j in 0..n {
            let mut xj = x0.clone();
            xj[j] *= 1.1;
            if xj[j] == 0.0 {
                xj[j] = 0.1;
            }
            let fj = self.eval(p, &mut xj).map_err(err)?;
            self.simplex.push((xj, fj));
        }
        self.sort();
        let best = self.best_physical();
        let f = self.simplex[0].1;
        Ok((state.param(best).cost(f), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<Borrowed<'_, P>>,
        state: NmState,
    ) -> Result<(NmState, Option<KV>), ArgminError> {
        let p = problem
            .problem
            .as_ref()
            .ok_or_else(|| err(IdentError::Solver("no problem".into())))?
            .0;
        let n = self.simplex.len() - 1;
        let mut centroid = vec![0.0; n];
        for (x, _) in &self.simplex[..n] {
            for j in 0..n {
                centroid[j] += x[j] / n as f64;
            }
        }
        let worst = self.simplex[n].clone();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (worst.0[j] - centroid[j]))
                .collect()
        };
        let mut xr = along(-1.0);
        let fr = self.eval(p, &mut xr).map_err(err)?;
        if fr < self.simplex[0].1 {
            let mut xe = along(-2.0);
            let fe = self.eval(p, &mut xe).map_err(err)?;
            self.simplex[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < self.simplex[n - 1].1 {
            self.simplex[n] = (xr, fr);
        } else {
            let t = if fr < worst.1 { -0.5 } else { 0.5 };
            let mut xc = along(t);
            let fc = self.eval(p, &mut xc).map_err(err)?;
            if fc < worst.1.min(fr) {
                self.simplex[n] = (xc, fc);
            } else {
                // shrink towards the best
                let best = self.simplex[0].0.clone();
                for i in 1..=n {
                    let mut xs: Vec<f64> = (0..n)
                        .map(|j| best[j] + 0.5 * (self.simplex[i].0[j] - best[j]))
                        .collect();
                    let fs = self.eval(p, &mut xs).map_err(err)?;
                    self.simplex[i] = (xs, fs);
                }
            }
        }
        self.sort();
        let best = self.best_physical();
        let f = self.simplex[0].1;
        Ok((state.param(best).cost(f), None))
    }
}

/// Runs the global start on `problem` (normally a cheap version of the fit) from `p0`.
pub fn global_start<P: LeastSquaresProblem>(
    problem: &P,
    p0: &[f64],
    settings: &GlobalSettings,
) -> Result<GlobalOutcome, IdentError> {
    let n = p0.len();
    let (lo, hi, scale) = (problem.lower(), problem.upper(), problem.scale());
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut buf = vec![0.0; problem.n_residuals()];
    let mut best = p0.to_vec();
    let mut best_cost = cost_at(problem, p0, &mut buf)?;
    let mut evaluations = 1;
    for _ in 1..settings.starts.max(1) {
        let cand: Vec<f64> = (0..n)
            .map(|j| {
                let w = settings.spread * scale[j];
                (p0[j] + rng.random_range(-1.0..=1.0) * w).clamp(lo[j], hi[j])
            })
            .collect();
        let c = cost_at(problem, &cand, &mut buf)?;
        evaluations += 1;
        if c < best_cost {
            best_cost = c;
            best = cand;
        }
    }
    let x0: Vec<f64> = best.iter().zip(scale).map(|(a, s)| a / s).collect();
    let solver = NelderMead {
        simplex: Vec::new(),
        scale: scale.to_vec(),
        lo: lo.iter().zip(scale).map(|(a, s)| a / s).collect(),
        hi: hi.iter().zip(scale).map(|(a, s)| a / s).collect(),
        lo_phys: lo.to_vec(),
        hi_phys: hi.to_vec(),
        buf: Vec::new(),
        evaluations: 0,
    };
    let iters = settings.iterations;
    let res = Executor::new(Borrowed(problem), solver)
        .configure(|s| s.param(x0).max_iters(iters))
        .run()
        .map_err(|e| match e.downcast::<IdentError>() {
            Ok(ie) => ie,
            Err(o) => IdentError::Solver(o.to_string()),
        })?;
    evaluations += res.solver().evaluations;
    let nm_best = res.solver().best_physical();
    let nm_cost = res.solver().simplex.first().map_or(f64::INFINITY, |s| s.1);
    if nm_cost < best_cost {
        best = nm_best;
        best_cost = nm_cost;
    }
    Ok(GlobalOutcome {
        best,
        cost: best_cost,
        evaluations,
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::ident::lm::tests::ExpDecay;

    #[test]
    fn nelder_mead_reduces_cost_towards_the_minimum() {
        let inf = f64::INFINITY;
        let prob = ExpDecay::new([2.0, 0.7, 0.5], [-inf, 0.01, -inf], [inf; 3]);
        let p0 = [1.0, 2.0, 0.0];
        let out = global_start(
            &prob,
            &p0,
            &GlobalSettings {
                starts: 8,
                iterations: 600,
                ..GlobalSettings::default()
            },
        )
        .unwrap();
        let mut buf = vec![0.0; prob.n_residuals()];
        let c0 = cost_at(&prob, &p0, &mut buf).unwrap();
        assert!(out.cost < 1e-6 * c0, "{} vs {c0}", out.cost);
        assert!((out.best[1] - 0.7).abs() < 1e-2, "{:?}", out.best);
    }

    /// The best point never leaves the bounds, not even by the ulp that un-scaling can add:
    /// with the optimum (2.0) beyond the upper bound 1.9 and the scale 0.9, 1.9 / 0.9 · 0.9 is
    /// 1.9000000000000001, which the start used to return.
    #[test]
    fn the_global_start_stays_inside_the_bounds_after_unscaling() {
        let inf = f64::INFINITY;
        let (hi, s) = (std::hint::black_box(1.9f64), std::hint::black_box(0.9f64));
        assert!(hi / s * s > hi);
        let mut prob = ExpDecay::new([2.0, 0.7, 0.5], [-inf, 0.01, -inf], [1.9, inf, inf]);
        prob.scale = vec![0.9, 1.0, 1.0];
        let out = global_start(
            &prob,
            &[1.0, 1.0, 0.0],
            &GlobalSettings {
                starts: 8,
                iterations: 600,
                ..GlobalSettings::default()
            },
        )
        .unwrap();
        assert!(out.best[0] <= 1.9, "{:?}", out.best);
        assert!(out.best[0] > 1.89, "{:?}", out.best);
    }
}
