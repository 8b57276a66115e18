//! The vehicle file (`CONTRACT.md` §1): the data types, as read from and written to TOML.
//!
//! Field names are the contract's. Optional non-linear corner keys default to "absent"
//! (linear corner) and are omitted on output when absent. The terrain keys `unsprung_mass`,
//! `tire_stiffness` and `tire_damping` are optional too (a rig-only vehicle needs none of
//! them) and likewise omitted when absent; the terrain path requires them
//! ([`super::Vehicle::check_terrain_keys`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A whole vehicle file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// Free-text name.
    pub name: String,
    /// The sprung mass.
    pub body: Body,
    /// One per suspended wheel spindle (at least two).
    #[serde(rename = "corner")]
    pub corners: Vec<Corner>,
    /// Optional instrumented body points.
    #[serde(rename = "sensor", default, skip_serializing_if = "Vec::is_empty")]
    pub sensors: Vec<Sensor>,
    /// What `roadsim fit` may change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitSpec>,
}

impl VehicleFile {
    /// The first corner key that the terrain path needs and the file leaves out, as
    /// `corner.<name>.<key>` ([`TERRAIN_KEYS`], corners in file order).
    pub fn missing_terrain_key(&self) -> Option<String> {
        self.corners.iter().find_map(|c| {
            TERRAIN_KEYS
                .iter()
                .zip(c.terrain_values())
                .find(|(_, v)| v.is_none())
                .map(|(key, _)| format!("corner.{}.{key}", c.name))
        })
    }
}

impl Corner {
    /// The terrain keys' values, in [`TERRAIN_KEYS`] order.
    pub fn terrain_values(&self) -> [Option<f64>; 3] {
        [self.unsprung_mass, self.tire_stiffness, self.tire_damping]
    }
}

/// The corner keys that only the terrain path needs, in the order they are checked.
pub const TERRAIN_KEYS: [&str; 3] = ["unsprung_mass", "tire_stiffness", "tire_damping"];

/// The message of a missing terrain key ([`VehicleFile::missing_terrain_key`]).
pub const TERRAIN_KEYS_NEEDED: &str =
    "missing: the terrain path needs unsprung_mass, tire_stiffness and tire_damping on every corner";

/// The rigid sprung body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Sprung mass, kg.
    pub mass: f64,
    /// Roll inertia about the CG, kg m².
    pub ixx: f64,
    /// Pitch inertia about the CG, kg m².
    pub iyy: f64,
    /// CG position from the reference point (front axle centre), m, forward +.
    pub cg_x: f64,
    /// CG lateral position, m, left +.
    pub cg_y: f64,
}

/// One suspended wheel spindle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Corner {
    /// Name, `[a-z0-9_]+`, unique.
    pub name: String,
    /// Spindle position from the reference point, m, forward +.
    pub x: f64,
    /// Spindle lateral position, m, left +.
    pub y: f64,
    /// Suspension rate at the spindle, N/m.
    pub spring: f64,
    /// Damping coefficient, N s/m (the bump / compression rate when `damper_rebound` is set).
    pub damper: f64,
    /// Unsprung mass, kg (terrain path; optional for rig-only files: the rig plant then
    /// counts the actuator's moving mass alone, 0 kg unsprung).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unsprung_mass: Option<f64>,
    /// Tire radial stiffness, N/m (terrain path only; optional for rig-only files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tire_stiffness: Option<f64>,
    /// Tire damping, N s/m (terrain path only; optional for rig-only files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tire_damping: Option<f64>,
    /// Progressive spring: cubic term, N/m³ (force = spring δ + spring_cubic δ³).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spring_cubic: Option<f64>,
    /// Bump-stop clearance in compression from static equilibrium, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bumpstop_clearance: Option<f64>,
    /// Bump-stop rate once the clearance is used up, N/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bumpstop_rate: Option<f64>,
    /// Rebound (extension) damping rate, N s/m; `damper` is then the bump rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damper_rebound: Option<f64>,
    /// Progressive tire: cubic term, N/m³ (terrain path only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tire_cubic: Option<f64>,
}

/// An instrumented body point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// Name, `[a-z0-9_]+`, unique.
    pub name: String,
    /// Position from the reference point, m, forward +.
    pub x: f64,
    /// Lateral position, m, left +.
    pub y: f64,
}

/// The `[fit]` table.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    /// Parameter names or globs that the fit may change.
    #[serde(default)]
    pub free: Vec<String>,
    /// `[low, high]` per name or glob; the most specific match wins.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bounds: BTreeMap<String, [f64; 2]>,
    /// parameter = parameter it must equal.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub tie: BTreeMap<String, String>,
}
