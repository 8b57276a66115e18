//! Ride comfort: ISO 2631-1:1997 frequency weightings and evaluation values, and the
//! absorbed-power ride metric.
//!
//! - [`weighting`]: Wk, Wd, We, Wc, Wf, Wj from Annex A as continuous transfer functions,
//!   discretised exactly (cubic hold, [`crate::signal::lti::CubicHold`]);
//! - [`metrics`]: a_w, VDV, MTVV, crest factor, Annex C comfort reaction, the seat's point
//!   vibration total value;
//! - [`absorbed`]: absorbed power (Pradko–Lee, vertical).

use thiserror::Error;

pub mod absorbed;
pub mod filter;
pub mod metrics;
pub mod weighting;

pub use absorbed::{absorbed_power, ABSORBED_POWER_LIMIT_W};
pub use metrics::{comfort_label, evaluate, point_vibration_total, ComfortReport, SeatAxis};
pub use weighting::Weighting;

/// Errors of the `comfort` layer.
#[derive(Debug, Error)]
pub enum ComfortError {
    /// An invalid argument or input, with a one-line description.
    #[error("{0}")]
    Invalid(String),
    /// The signal is too short to evaluate.
    #[error("signal has {samples} samples, at least {needed} are needed")]
    TooShort {
        /// Samples given.
        samples: usize,
        /// Samples needed.
        needed: usize,
    },
    /// The signal contains NaN or infinity.
    #[error("signal has a non-finite value at sample {index} (0-based)")]
    NonFinite {
        /// Index of the first bad sample.
        index: usize,
    },
}

/// A signal-layer failure (a discretisation or spectrum of a weighting) as the comfort
/// layer's one-line error.
impl From<crate::signal::SignalError> for ComfortError {
    fn from(e: crate::signal::SignalError) -> Self {
        Self::Invalid(e.to_string())
    }
}
