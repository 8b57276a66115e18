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
