//! Parameter identification: the fit of the ride model to rig records.
//!
//! - [`problem`]: the least-squares problem trait (residuals and a streamed Jacobian),
//!   separate from any solver, as in argmin;
//! - [`linearization`]: streaming QR / normal-equation reduction of the Jacobian (memory
//!   independent of the record length);
//! - [`subproblem`]: the box- and trust-region-constrained step (clarabel);
//! - [`lm`]: the bounded trust-region Levenberg–Marquardt argmin solver;
//! - [`stats`] and [`tdist`]: standard errors, Student-t intervals, correlations and
//!   identifiability warnings;
//! - [`profile`]: profile-likelihood intervals for chosen parameters.

use thiserror::Error;

pub mod batch;
pub mod global;
pub mod linearization;
pub mod lm;
pub mod problem;
pub mod profile;
pub mod stats;
pub mod study;
pub mod subproblem;
pub mod tdist;
pub mod vehicle_fit;

/// Errors of the `ident` layer.
#[derive(Debug, Error)]
pub enum IdentError {
    /// An invalid argument or input, with a one-line description.
    #[error("{0}")]
    Invalid(String),
    /// The model cannot be evaluated at a parameter vector (unstable, non-finite): solvers
    /// reject such trial points.
    #[error("model evaluation failed: {0}")]
    ModelFailure(String),
    /// A numerical solver failed.
    #[error("solver failure: {0}")]
    Solver(String),
    /// The model cannot be evaluated (or linearised) at the solver's starting point.
    #[error("the model cannot be evaluated at the initial parameters: {0}")]
    StartFailure(String),
}
