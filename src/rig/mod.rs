//! The road simulator ("shaker rig") as a simulated plant, and drive-signal iteration.
//!
//! - [`actuator`]: one position-controlled servo-hydraulic actuator per spindle (servo-valve,
//!   oil column, piston; documented bandwidth and limits).
//! - [`plant`]: the actuators coupled to the vehicle's sprung body through its suspension;
//!   playing a drive records spindle and body responses and flags (never clips) limits.
//! - [`frf`]: random drive, H1 estimate of the FRF matrix, regularised inverse.
//! - [`iteration`]: RPC-style drive iteration to reproduce field spindle accelerations.
//! - [`target`]: field-like spindle-acceleration targets synthesised with the terrain path.

use thiserror::Error;

pub mod actuator;
pub mod frf;
pub mod iteration;
pub mod plant;
pub mod target;

pub use actuator::ActuatorParams;
pub use iteration::{iterate, DriveIteration, IterationSettings, IterationStatus};
pub use plant::{LimitHit, LimitKind, RigPlant, RigResponse};

/// Errors of the `rig` layer.
#[derive(Debug, Error)]
pub enum RigError {
    /// An invalid argument or input, with a one-line description.
    #[error("{0}")]
    Invalid(String),
    /// A bad setting or input record, naming it.
    #[error("rig {name}: {msg}")]
    Setting {
        /// The setting or input.
        name: &'static str,
        /// What is wrong.
        msg: String,
    },
    /// A vehicle the rig model cannot carry.
    #[error("rig vehicle: {0}")]
    Vehicle(String),
    /// The terrain path (used to synthesise targets) failed.
    #[error(transparent)]
    Terrain(#[from] crate::vehicle::terrain::TerrainError),
    /// The discretisation failed.
    #[error(transparent)]
    Signal(#[from] crate::signal::SignalError),
}
