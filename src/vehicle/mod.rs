//! The vehicle: its file, the parameter registry, the rig-mode ride model with its parameter
//! sensitivities, and the non-linear corner laws.
//!
//! # How to use it
//!
//! ```no_run
//! use roadsim::vehicle::{Vehicle, model::{Channel, Simulator}, params::{FreeSet, ParamId}};
//! # fn main() -> Result<(), roadsim::vehicle::VehicleError> {
//! # let text = String::new(); let path = std::path::Path::new("v.toml");
//! # let (u_fl, u_fr, u_rl, u_rr) = (vec![0.0; 100], vec![0.0; 100], vec![0.0; 100], vec![0.0; 100]);
//! // 1. Read (io reads the text; the path is only for messages). Every CONTRACT §1 check runs.
//! let mut vehicle = Vehicle::from_toml(&text, path)?;
//! // 2. Parameters by contract name; the [fit] table (or a --free override) resolved.
//! let free = FreeSet::resolve(&vehicle, None)?;          // or Some(&["corner.*.spring".into()])
//! let p = vehicle.param("corner.fl.spring")?;            // ParamId
//! vehicle.set(p, 31000.0)?;
//! // 3. Simulate (rig mode), with the Jacobian of every output w.r.t. the free parameters.
//! let channels = Channel::all(&vehicle);
//! let mut sim = Simulator::new(&vehicle, 0.002, 100, &channels, &free.groups())?;
//! let mut y = vec![0.0; sim.outputs_len()];
//! let mut jac = vec![0.0; sim.jacobian_len()];
//! sim.run(&vehicle, &[&u_fl, &u_fr, &u_rl, &u_rr], &mut y, Some(&mut jac))?;
//! // 4. Write back.
//! let text_out = vehicle.to_toml();
//! # let _ = text_out; Ok(()) }
//! ```
//!
//! * [`file`](mod@file): the serde data types of the file.
//! * [`validate`]: key and value checks (one-line errors naming the key and the file).
//! * [`params`]: parameter names, globs, bounds, ties, [`params::FreeSet`].
//! * [`model`]: [`model::Channel`], the rig-mode linear model and the allocation-free
//!   [`model::Simulator`] with forward sensitivities (see [`sensitivity`]).
//! * [`nonlinear`]: progressive springs, bump stops and asymmetric dampers.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::signal::SignalError;

pub mod file;
pub(crate) mod kernels;
pub(crate) mod kink;
mod modal;
pub mod model;
pub mod nonlinear;
pub mod params;
pub mod road;
pub mod sensitivity;
pub mod terrain;
pub mod tire;
pub mod validate;

pub use file::VehicleFile;

/// Errors of the `vehicle` layer. Every `Display` is one line.
#[derive(Debug, Error)]
pub enum VehicleError {
    /// The vehicle file is not valid TOML.
    #[error("{path}: {msg}")]
    Syntax {
        /// The vehicle file.
        path: PathBuf,
        /// What went wrong (with the line).
        msg: String,
    },
    /// A key of the vehicle file is unknown, missing, of the wrong type or has a bad value.
    #[error("{path}: key `{key}`: {msg}")]
    Key {
        /// The vehicle file.
        path: PathBuf,
        /// The dotted key, e.g. `corner.fl.spring` or `fit.bounds."corner.*.damper"`.
        key: String,
        /// What is wrong with it.
        msg: String,
    },
    /// A parameter name or glob that does not resolve (e.g. from `--free`).
    #[error("{context}: {msg}")]
    Parameter {
        /// Where the name came from (file and key, or a command-line option).
        context: String,
        /// What is wrong.
        msg: String,
    },
    /// A parameter value that the model cannot accept (e.g. a non-positive spring rate).
    #[error("parameter {name}: {msg}")]
    Value {
        /// The parameter's contract name.
        name: String,
        /// What is wrong.
        msg: String,
    },
    /// Inputs to a simulation that do not fit the vehicle or the prepared simulator.
    #[error("{0}")]
    Input(String),
    /// A channel name that the vehicle does not have.
    #[error("unknown channel `{name}` (expected one of: {expected})")]
    Channel {
        /// The offending name.
        name: String,
        /// The channels the vehicle has.
        expected: String,
    },
    /// The model could not be built or integrated.
    #[error("model: {0}")]
    Model(String),
    /// A discretisation failure from the signal layer.
    #[error(transparent)]
    Signal(#[from] SignalError),
    /// An invalid argument or input, with a one-line description.
    #[error("{0}")]
    Invalid(String),
    /// The terrain path: profiles, tires, road generation.
    #[error(transparent)]
    Terrain(#[from] terrain::TerrainError),
}

/// A validated vehicle: the file's data plus the path it came from (for messages).
///
/// Construct with [`Vehicle::from_toml`] or [`Vehicle::new`]; change values only through the
/// parameter registry ([`Vehicle::set`]), which keeps it valid.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    file: VehicleFile,
    path: PathBuf,
}

impl Vehicle {
    /// Parses and validates a vehicle file's `text`; `path` is used only in error messages.
    ///
    /// Checks every rule of `CONTRACT.md` §1: unknown or missing keys, wrong types, names
    /// (`[a-z0-9_]+`, unique), non-positive masses, inertias and rates, at least two corners that
    /// support the body, and the `[fit]` table (unknown parameter names, globs matching
    /// nothing, reversed bounds or bounds excluding the start value, ties to unknown
    /// parameters, in cycles, between parameters of different kinds or with bounds that do
    /// not overlap), and that the generated column names (`u_<corner>`,
    /// `<sensor>_z`, ...) are unique. Integers are accepted where reals are expected.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, VehicleError> {
        let file = validate::parse(text, path)?;
        Self::new(file, path)
    }

    /// Validates already-deserialised file data (all value checks of [`Vehicle::from_toml`]).
    pub fn new(file: VehicleFile, path: &Path) -> Result<Self, VehicleError> {
        validate::check_values(&file, path)?;
        let v = Self {
            file,
            path: path.to_path_buf(),
        };
        validate::check_fit(&v)?;
        Ok(v)
    }

    /// The vehicle file text (`fitted_vehicle.toml`), with the current parameter values.
    pub fn to_toml(&self) -> String {
        // Serialising plain data of strings, reals and tables cannot fail; fall back to an
        // empty document rather than panicking.
        toml::to_string(&self.file).unwrap_or_default()
    }

    /// The underlying file data.
    pub fn file(&self) -> &VehicleFile {
        &self.file
    }

    /// The path the vehicle was read from (for messages).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The free-text name.
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// The sprung body.
    pub fn body(&self) -> &file::Body {
        &self.file.body
    }

    /// The corners, in file order (the order of inputs `u_<corner>` everywhere).
    pub fn corners(&self) -> &[file::Corner] {
        &self.file.corners
    }

    /// The sensors, in file order.
    pub fn sensors(&self) -> &[file::Sensor] {
        &self.file.sensors
    }

    /// The `[fit]` table, if any.
    pub fn fit(&self) -> Option<&file::FitSpec> {
        self.file.fit.as_ref()
    }

    /// Index of the corner called `name`.
    pub fn corner_index(&self, name: &str) -> Option<usize> {
        self.file.corners.iter().position(|c| c.name == name)
    }

    /// Index of the sensor called `name`.
    pub fn sensor_index(&self, name: &str) -> Option<usize> {
        self.file.sensors.iter().position(|s| s.name == name)
    }

    /// The input column names `u_<corner>`, in corner order.
    pub fn input_columns(&self) -> Vec<String> {
        self.file
            .corners
            .iter()
            .map(|c| format!("u_{}", c.name))
            .collect()
    }

    /// True when no corner sets a non-linear key with an effect (cubic spring ≠ 0, bump stop
    /// with rate ≠ 0, rebound rate ≠ bump rate): the rig-mode model is then exactly linear.
    pub fn is_linear(&self) -> bool {
        self.file.corners.iter().all(nonlinear::corner_is_linear)
    }

    /// True when any corner carries a non-linear key (`spring_cubic`, `bumpstop_clearance`,
    /// `bumpstop_rate`, `damper_rebound`), whatever its value. Such a vehicle may be linear
    /// at its own values ([`Vehicle::is_linear`]) yet not at its neighbours': a free `damper`
    /// is then the bump rate alone (`damper_rebound` stays), and a zero cubic term has a
    /// non-zero derivative. Derivatives must then come from the non-linear model.
    pub fn has_nonlinear_keys(&self) -> bool {
        self.file.corners.iter().any(|c| {
            c.spring_cubic.is_some()
                || c.bumpstop_clearance.is_some()
                || c.bumpstop_rate.is_some()
                || c.damper_rebound.is_some()
        })
    }

    /// Checks that every corner has the keys the terrain path needs (`unsprung_mass`,
    /// `tire_stiffness`, `tire_damping`, optional in the file because a rig-only vehicle does
    /// not use them); the error is one line naming the file and the missing key.
    pub fn check_terrain_keys(&self) -> Result<(), VehicleError> {
        validate::check_terrain_keys(&self.file, &self.path)
    }

    /// Mutable access to the file data for the registry (crate-internal: keeps validity).
    pub(crate) fn file_mut(&mut self) -> &mut VehicleFile {
        &mut self.file
    }
}
