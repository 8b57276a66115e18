//! The crate-wide error type: one variant per layer, each wrapping that layer's typed error.

use thiserror::Error;

/// Any error roadsim can return. Its `Display` is a single line naming what was wrong
/// (file, column, row or key where there is one).
#[derive(Debug, Error)]
pub enum Error {
    /// Reading or writing files.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// Signal processing and filter design.
    #[error(transparent)]
    Signal(#[from] crate::signal::SignalError),
    /// Vehicle files, parameters and the ride model.
    #[error(transparent)]
    Vehicle(#[from] crate::vehicle::VehicleError),
    /// The simulated road simulator and drive iteration.
    #[error(transparent)]
    Rig(#[from] crate::rig::RigError),
    /// Parameter identification.
    #[error(transparent)]
    Ident(#[from] crate::ident::IdentError),
    /// Ride-comfort evaluation.
    #[error(transparent)]
    Comfort(#[from] crate::comfort::ComfortError),
    /// Sensitivity studies and design optimisation.
    #[error(transparent)]
    Sensitivity(#[from] crate::sensitivity::SensitivityError),
    /// Rendering reports.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// A request that is well-formed on the command line but cannot be carried out.
    #[error("{0}")]
    Invalid(String),
    /// A command line that is wrong by itself, whatever the files hold: an option value out
    /// of its range, or options that contradict each other (the `roadsim` command exits 2
    /// for it, as for its parser's own usage errors).
    #[error("{0}")]
    Usage(String),
}

/// Shorthand for `std::result::Result<T, roadsim::Error>`.
pub type Result<T> = std::result::Result<T, Error>;
