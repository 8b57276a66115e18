//! The quadratic sub-problems of the SQP method, solved with clarabel.
//!
//! Both are small and dense (a handful of parameters, a few dozen constraint rows):
//!
//! - the *step* problem `min ½ dᵀBd + gᵀd + ρ t  s.t.  c + A d ≤ t·1, t ≥ 0, lo ≤ d ≤ hi`,
//!   whose elastic variable t keeps it feasible when the linearised constraints are not;
//! - the *projection* problem (B = I, g = 0): the minimum-norm correction onto the
//!   linearised constraints, used for second-order corrections and the feasibility polish.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};

use crate::sensitivity::SensitivityError;

/// A solved sub-problem.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct QpSolution {
    /// The step (unit-box scale).
    pub d: Vec<f64>,
    /// The multiplier of each constraint row (≥ 0).
    pub lambda: Vec<f64>,
    /// The elastic variable t: how far the linearised constraints had to be relaxed.
    pub elastic: f64,
}

/// The dense data of one sub-problem.
pub(super) struct Qp<'a> {
    /// Hessian approximation, n×n, symmetric positive definite.
    pub hessian: &'a [Vec<f64>],
    /// Linear term, n.
    pub gradient: &'a [f64],
    /// Constraint row values c (row r holds when c_r + A_r d ≤ 0).
    pub values: &'a [f64],
    /// Constraint row gradients A, one row of n per value.
    pub jacobian: &'a [Vec<f64>],
    /// Lower bounds of d.
    pub lower: &'a [f64],
    /// Upper bounds of d.
    pub upper: &'a [f64],
    /// Penalty on the elastic variable.
    pub rho: f64,
}

impl Qp<'_> {
    /// Solves the sub-problem; `Ok(None)` when clarabel cannot (numerical trouble), an error
    /// only for a malformed set-up.
    pub(super) fn solve(&self) -> Result<Option<QpSolution>, SensitivityError> {
        let n = self.gradient.len();
        let m = self.values.len();
        let nv = n + 1; // d, t
                        // P: upper triangle of blockdiag(B, 0).
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        for (r, row) in self.hessian.iter().enumerate().take(n) {
            for (c, &v) in row.iter().enumerate().take(n).skip(r) {
                if v != 0.0 {
                    pi.push(r);
                    pj.push(c);
                    pv.push(v);
                }
            }
        }
        let p = CscMatrix::new_from_triplets(nv, nv, pi, pj, pv);
        let mut q = self.gradient.to_vec();
        q.push(self.rho);
        // Rows: m linearised constraints, n upper bounds, n lower bounds, t ≥ 0.
        let rows = m + 2 * n + 1;
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut rhs = Vec::with_capacity(rows);
        for (r, (row, &c)) in self.jacobian.iter().zip(self.values).enumerate() {
            for (i, &v) in row.iter().enumerate().take(n) {
                if v != 0.0 {
                    ai.push(r);
                    aj.push(i);
                    av.push(v);
                }
            }
            ai.push(r);
            aj.push(n);
            av.push(-1.0);
            rhs.push(-c);
        }
        for i in 0..n {
            ai.push(m + i);
            aj.push(i);
            av.push(1.0);
            rhs.push(self.upper[i]);
        }
        for i in 0..n {
            ai.push(m + n + i);
            aj.push(i);
            av.push(-1.0);
            rhs.push(-self.lower[i]);
        }
        ai.push(m + 2 * n);
        aj.push(n);
        av.push(-1.0);
        rhs.push(0.0);
        let a = CscMatrix::new_from_triplets(rows, nv, ai, aj, av);
        let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(rows)];
        let settings = DefaultSettings {
            verbose: false,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &q, &a, &rhs, &cones, settings)
            .map_err(|e| SensitivityError::Optimization(format!("QP set-up: {e}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            _ => return Ok(None),
        }
        let x = &solver.solution.x;
        let d: Vec<f64> = (0..n)
            .map(|i| x[i].clamp(self.lower[i], self.upper[i]))
            .collect();
        let lambda = solver.solution.z[..m].iter().map(|v| v.max(0.0)).collect();
        Ok(Some(QpSolution {
            d,
            lambda,
            elastic: x[n].max(0.0),
        }))
    }
}

/// The n×n identity.
pub(super) fn identity(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½(d₀² + d₁²) − d₀ − d₁ s.t. d₀ + d₁ ≤ 1: d = (½, ½), λ = ½ (∇: d − 1 + λ = 0).
    #[test]
    fn step_problem_matches_the_hand_solution() {
        let b = identity(2);
        let qp = Qp {
            hessian: &b,
            gradient: &[-1.0, -1.0],
            values: &[-1.0],
            jacobian: &[vec![1.0, 1.0]],
            lower: &[-10.0, -10.0],
            upper: &[10.0, 10.0],
            rho: 1e4,
        };
        let s = qp.solve().unwrap().unwrap();
        assert!(
            (s.d[0] - 0.5).abs() < 1e-7 && (s.d[1] - 0.5).abs() < 1e-7,
            "{s:?}"
        );
        assert!((s.lambda[0] - 0.5).abs() < 1e-7, "{s:?}");
        assert!(s.elastic < 1e-7);
    }

    /// Contradictory rows (d ≤ −1 and −d ≤ −1) are relaxed by the elastic variable: t = 1.
    #[test]
    fn elastic_variable_relaxes_inconsistent_rows() {
        let b = identity(1);
        let qp = Qp {
            hessian: &b,
            gradient: &[0.0],
            values: &[1.0, 1.0],
            jacobian: &[vec![1.0], vec![-1.0]],
            lower: &[-10.0],
            upper: &[10.0],
            rho: 1e3,
        };
        let s = qp.solve().unwrap().unwrap();
        assert!(
            (s.elastic - 1.0).abs() < 1e-6 && s.d[0].abs() < 1e-6,
            "{s:?}"
        );
    }
}
