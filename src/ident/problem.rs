//! The non-linear least-squares problem, separate from any solver (argmin's design).
//!
//! A problem maps a parameter vector `p` (physical units) to weighted residuals
//! `r(p) ∈ ℝᵐ`; the cost is `½ Σ rᵢ²`. It also streams the Jacobian `∂r/∂p` row by row into a
//! [`JacobianSink`], so that a solver may accumulate a QR factorisation (or the normal
//! equations) as it goes instead of storing the full `m × n` matrix.
//!
//! Problems report a model that cannot be evaluated at `p` (unstable, non-finite) with
//! [`IdentError::ModelFailure`]; solvers then reject the trial point, never return it.

use super::IdentError;

/// Receives residual rows with their Jacobian rows, in order.
pub trait JacobianSink {
    /// Adds `r.len()` residuals and their Jacobian rows: `jac` is row-major,
    /// `r.len() × n_params`, in physical parameter units.
    fn push(&mut self, r: &[f64], jac: &[f64]);

    /// Adds `r.len()` residuals whose Jacobian rows are given column-wise: entry `(i, j)` is
    /// `weight * cols[j][i]` (physical units). Sinks that can use contiguous columns (the
    /// normal equations: one dot product per pair of columns) override this; the default
    /// converts to rows.
    fn push_columns(&mut self, r: &[f64], cols: &[&[f64]], weight: f64) {
        const CHUNK: usize = 128;
        let n = cols.len();
        let mut rows = vec![0.0; CHUNK * n];
        let mut k0 = 0;
        while k0 < r.len() {
            let m = CHUNK.min(r.len() - k0);
            for (j, c) in cols.iter().enumerate() {
                for i in 0..m {
                    rows[i * n + j] = weight * c.get(k0 + i).copied().unwrap_or(f64::NAN);
                }
            }
            self.push(&r[k0..k0 + m], &rows[..m * n]);
            k0 += m;
        }
    }
}

/// A bounded, scaled non-linear least-squares problem.
pub trait LeastSquaresProblem {
    /// Number of parameters `n`.
    fn n_params(&self) -> usize;
    /// Number of residuals `m`.
    fn n_residuals(&self) -> usize;
    /// Lower bounds (physical units; `-∞` for none), length `n`.
    fn lower(&self) -> &[f64];
    /// Upper bounds (physical units; `+∞` for none), length `n`.
    fn upper(&self) -> &[f64];
    /// Typical magnitude of each parameter (physical units, positive): the solver works in
    /// `p / scale` so that e.g. N/m and metres mix well.
    fn scale(&self) -> &[f64];
    /// Writes the residuals at `p` into `r` (length `m`).
    fn residuals(&self, p: &[f64], r: &mut [f64]) -> Result<(), IdentError>;
    /// Streams the residuals and the Jacobian at `p` into `sink`, `m` rows in total, in an
    /// order the problem documents (sinks that accumulate normal equations or a QR
    /// factorisation do not depend on it).
    fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError>;
}

/// A sink that keeps the whole Jacobian (row-major) and the residuals: for tests and small
/// problems.
#[derive(Debug, Clone, Default)]
pub struct DenseJacobian {
    /// Number of columns.
    pub n: usize,
    /// Residuals, in push order.
    pub r: Vec<f64>,
    /// Jacobian rows, row-major `r.len() × n`.
    pub jac: Vec<f64>,
}

impl DenseJacobian {
    /// An empty dense sink for `n` parameters.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            ..Self::default()
        }
    }
}

impl JacobianSink for DenseJacobian {
    fn push(&mut self, r: &[f64], jac: &[f64]) {
        self.r.extend_from_slice(r);
        self.jac.extend_from_slice(jac);
    }
}

/// Half the sum of squares.
pub fn half_sum_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}
