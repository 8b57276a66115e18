//! Sensitivity of a scalar performance index (the ride-comfort index J = a_w) to physical
//! parameters, and comfort-optimal design — the study the 1971 TACOM paper proposes once an
//! accurate vehicle model exists.
//!
//! The layer is split like argmin: *problems* ([`problem`]: an index of a parameter vector,
//! optionally with its gradient, and a design problem with constraints) are separate from the
//! *methods* that use them ([`local`]: elasticities, one-at-a-time sweeps and acceptable
//! intervals; [`sobol`]: Saltelli-sampled Sobol indices with bootstrap intervals;
//! [`morris`]: elementary effects; [`design`]: SQP with clarabel QP steps), and [`vehicle`]
//! adapts the ride model to the problem traits. [`study`] runs the whole study that
//! `roadsim sensitivity` reports. Independent evaluations run in parallel (rayon); progress
//! is reported through the [`Progress`] trait (the CLI draws a bar, the library never prints).

use thiserror::Error;

pub mod design;
pub mod local;
pub mod morris;
mod noise;
pub mod problem;
pub mod sobol;
pub mod study;
pub mod vehicle;

pub use problem::{Bounds, Index, IndexWithGradient};

/// Errors of the `sensitivity` layer.
#[derive(Debug, Error)]
pub enum SensitivityError {
    /// An invalid argument or input, with a one-line description.
    #[error("{0}")]
    Invalid(String),
    /// An evaluation of the index failed at a parameter vector.
    #[error("evaluating the index at {at}: {msg}")]
    Evaluation {
        /// The parameter vector, formatted `name=value, ...`.
        at: String,
        /// What went wrong.
        msg: String,
    },
    /// The index is not finite at a parameter vector.
    #[error("the index is not finite at {at}")]
    NonFinite {
        /// The parameter vector, formatted.
        at: String,
    },
    /// A parameter range is empty or not finite.
    #[error("parameter {name}: range [{lo}, {hi}] is empty or not finite")]
    BadRange {
        /// Parameter name.
        name: String,
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// A sample count option is out of range.
    #[error("{option} = {value} is out of range ({expected})")]
    SampleCount {
        /// The option.
        option: &'static str,
        /// The value given.
        value: usize,
        /// What is allowed.
        expected: &'static str,
    },
    /// The design optimisation could not proceed.
    #[error("optimisation: {0}")]
    Optimization(String),
    /// An error of the comfort layer.
    #[error(transparent)]
    Comfort(#[from] crate::comfort::ComfortError),
}

/// Progress of a long computation (the CLI shows a bar; library callers may ignore it).
pub trait Progress: Sync {
    /// A new stage with `total` units of work begins.
    fn start(&self, stage: &str, total: u64);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// The current stage is finished.
    fn finish(&self);
}

/// A [`Progress`] that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _stage: &str, _total: u64) {}
    fn advance(&self, _n: u64) {}
    fn finish(&self) {}
}
