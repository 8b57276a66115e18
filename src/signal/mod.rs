//! Signal processing: continuous-time transfer functions and their exact discretisation,
//! the paper's double integrator G2(s), Welch PSD, shaping-filter design, seeded noise and the
//! statistics that validate it.

use thiserror::Error;

pub mod double_integration;
pub mod interp;
pub mod lti;
pub mod noise;
pub mod sampling;
pub mod shape;
pub mod stats;
pub mod tf;
pub mod welch;

pub use double_integration::DoubleIntegrator;
pub use tf::{DiscreteFilter, StateSpace, TransferFunction};
pub use welch::Welch;

/// Errors of the `signal` layer. Each `Display` is one line.
#[derive(Debug, Error)]
pub enum SignalError {
    /// An invalid argument or input, with a one-line description.
    #[error("{0}")]
    Invalid(String),
    /// Transfer-function coefficients that do not define a proper system.
    #[error("invalid transfer function: {0}")]
    TransferFunction(String),
    /// A filter that must be stable has a pole with a non-negative real part.
    #[error("the filter is unstable: pole {re} {im:+}j rad/s has a non-negative real part")]
    Unstable {
        /// Real part of the offending pole, rad/s.
        re: f64,
        /// Imaginary part, rad/s.
        im: f64,
    },
    /// A record too short for the operation.
    #[error("{what} needs at least {needed} samples, got {got}")]
    TooShort {
        /// What needed the samples.
        what: &'static str,
        /// Minimum number of samples.
        needed: usize,
        /// Number given.
        got: usize,
    },
    /// A NaN or infinite sample.
    #[error("{what} has a non-finite value at sample {index}")]
    NonFinite {
        /// Which signal.
        what: &'static str,
        /// Zero-based sample index.
        index: usize,
    },
    /// An iterative algorithm (root finding, Schur decomposition, fit) did not converge.
    #[error("{0} did not converge")]
    NoConvergence(&'static str),
}
