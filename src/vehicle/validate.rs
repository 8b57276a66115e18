//! Validation of the vehicle file (`CONTRACT.md` §1). Every error is one line naming the file
//! and the dotted key, e.g. `m151.toml: key `corner.fl.spring`: must be positive, got -1`.
//!
//! Keys are checked against the schema on the raw TOML table first (so that unknown, missing
//! and mistyped keys are reported by their full path), then values, then the `[fit]` table
//! through the parameter registry ([`super::params`]).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use toml::{Table, Value};

use super::file::VehicleFile;
use super::params::{self, Pattern};
use super::{Vehicle, VehicleError};

fn key_err(path: &Path, key: impl Into<String>, msg: impl Into<String>) -> VehicleError {
    VehicleError::Key {
        path: path.to_path_buf(),
        key: key.into(),
        msg: msg.into(),
    }
}

/// Expected kind of a value.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Str,
    Real,
}

const BODY_KEYS: [(&str, bool); 5] = [
    ("mass", true),
    ("ixx", true),
    ("iyy", true),
    ("cg_x", true),
    ("cg_y", true),
];

/// Corner keys other than `name`: (key, required).
pub(crate) const CORNER_KEYS: [(&str, bool); 12] = [
    ("x", true),
    ("y", true),
    ("spring", true),
    ("damper", true),
    ("unsprung_mass", false),
    ("tire_stiffness", false),
    ("tire_damping", false),
    ("spring_cubic", false),
    ("bumpstop_clearance", false),
    ("bumpstop_rate", false),
    ("damper_rebound", false),
    ("tire_cubic", false),
];

const SENSOR_KEYS: [(&str, bool); 2] = [("x", true), ("y", true)];

/// Parses the TOML text and checks every key against the schema; integers are widened to
/// reals. Returns the deserialised data (values are checked by [`check_values`]).
pub fn parse(text: &str, path: &Path) -> Result<VehicleFile, VehicleError> {
    let mut table: Table = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| {
            let end = s.start.min(text.len());
            text.as_bytes()[..end]
                .iter()
                .filter(|&&b| b == b'\n')
                .count()
                + 1
        });
        let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
        VehicleError::Syntax {
            path: path.to_path_buf(),
            msg: match line {
                Some(l) => format!("TOML syntax error at line {l}: {msg}"),
                None => format!("TOML syntax error: {msg}"),
            },
        }
    })?;
    check_schema(&mut table, path)?;
    Value::Table(table)
        .try_into::<VehicleFile>()
        .map_err(|e| VehicleError::Syntax {
            path: path.to_path_buf(),
            msg: e.message().split_whitespace().collect::<Vec<_>>().join(" "),
        })
}

fn check_schema(top: &mut Table, path: &Path) -> Result<(), VehicleError> {
    for key in top.keys() {
        if !["name", "body", "corner", "sensor", "fit"].contains(&key.as_str()) {
            return Err(key_err(path, key.as_str(), "unknown key"));
        }
    }
    check_scalar(top, "name", "name", Kind::Str, true, path)?;
    match top.get_mut("body") {
        Some(Value::Table(body)) => check_table(body, "body", &BODY_KEYS, false, path)?,
        Some(_) => return Err(key_err(path, "body", "must be a table [body]")),
        None => return Err(key_err(path, "body", "missing")),
    }
    check_array(top, "corner", &CORNER_KEYS, true, path)?;
    check_array(top, "sensor", &SENSOR_KEYS, false, path)?;
    if let Some(fit) = top.get_mut("fit") {
        let Value::Table(fit) = fit else {
            return Err(key_err(path, "fit", "must be a table [fit]"));
        };
        for key in fit.keys() {
            if !["free", "bounds", "tie"].contains(&key.as_str()) {
                return Err(key_err(path, format!("fit.{key}"), "unknown key"));
            }
        }
        if let Some(free) = fit.get("free") {
            let Value::Array(items) = free else {
                return Err(key_err(path, "fit.free", "must be an array of names"));
            };
            if items.iter().any(|v| !v.is_str()) {
                return Err(key_err(path, "fit.free", "every entry must be a string"));
            }
        }
        if let Some(bounds) = fit.get_mut("bounds") {
            let Value::Table(bounds) = bounds else {
                return Err(key_err(
                    path,
                    "fit.bounds",
                    "must be a table of [low, high]",
                ));
            };
            for (name, v) in bounds.iter_mut() {
                let key = format!("fit.bounds.\"{name}\"");
                let Value::Array(pair) = v else {
                    return Err(key_err(path, key, "must be an array [low, high]"));
                };
                if pair.len() != 2 {
                    return Err(key_err(
                        path,
                        key,
                        "must have exactly two numbers [low, high]",
                    ));
                }
                for item in pair.iter_mut() {
                    widen(item);
                    if !item.is_float() {
                        return Err(key_err(path, key, "bounds must be numbers"));
                    }
                }
            }
        }
        if let Some(tie) = fit.get("tie") {
            let Value::Table(tie) = tie else {
                return Err(key_err(path, "fit.tie", "must be a table of name = name"));
            };
            for (name, v) in tie {
                if !v.is_str() {
                    return Err(key_err(
                        path,
                        format!("fit.tie.\"{name}\""),
                        "must be the name of the parameter it equals",
                    ));
                }
            }
        }
    }
    Ok(())
}

fn widen(v: &mut Value) {
    if let Value::Integer(i) = v {
        *v = Value::Float(*i as f64);
    }
}

fn check_scalar(
    table: &mut Table,
    key: &str,
    full: &str,
    kind: Kind,
    required: bool,
    path: &Path,
) -> Result<(), VehicleError> {
    match table.get_mut(key) {
        None if required => Err(key_err(path, full, "missing")),
        None => Ok(()),
        Some(v) => {
            widen(v);
            let ok = match kind {
                Kind::Str => v.is_str(),
                Kind::Real => v.is_float(),
            };
            if ok {
                Ok(())
            } else {
                Err(key_err(
                    path,
                    full,
                    match kind {
                        Kind::Str => "must be a string",
                        Kind::Real => "must be a number",
                    },
                ))
            }
        }
    }
}

fn check_table(
    table: &mut Table,
    prefix: &str,
    keys: &[(&str, bool)],
    named: bool,
    path: &Path,
) -> Result<(), VehicleError> {
    for key in table.keys() {
        let known = keys.iter().any(|(k, _)| k == key) || (named && key == "name");
        if !known {
            return Err(key_err(path, format!("{prefix}.{key}"), "unknown key"));
        }
    }
    for &(k, required) in keys {
        check_scalar(
            table,
            k,
            &format!("{prefix}.{k}"),
            Kind::Real,
            required,
            path,
        )?;
    }
    Ok(())
}

fn check_array(
    top: &mut Table,
    key: &str,
    keys: &[(&str, bool)],
    required: bool,
    path: &Path,
) -> Result<(), VehicleError> {
    let items = match top.get_mut(key) {
        None if required => return Err(key_err(path, key, "missing (at least two [[corner]])")),
        None => return Ok(()),
        Some(Value::Array(items)) => items,
        Some(_) => return Err(key_err(path, key, format!("must be an array [[{key}]]"))),
    };
    for (i, item) in items.iter_mut().enumerate() {
        let Value::Table(t) = item else {
            return Err(key_err(path, format!("{key}[{i}]"), "must be a table"));
        };
        check_scalar(
            t,
            "name",
            &format!("{key}[{i}].name"),
            Kind::Str,
            true,
            path,
        )?;
        let name = t.get("name").and_then(Value::as_str).unwrap_or_default();
        let prefix = if is_valid_name(name) {
            format!("{key}.{name}")
        } else {
            format!("{key}[{i}]")
        };
        check_table(t, &prefix, keys, true, path)?;
    }
    Ok(())
}

/// True for a valid corner or sensor name: `[a-z0-9_]+`.
pub fn is_valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
}

fn positive(path: &Path, key: String, v: f64) -> Result<(), VehicleError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(key_err(
            path,
            key,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

fn non_negative(path: &Path, key: String, v: f64) -> Result<(), VehicleError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(key_err(
            path,
            key,
            format!("must be non-negative and finite, got {v}"),
        ))
    }
}

fn finite(path: &Path, key: String, v: f64) -> Result<(), VehicleError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(key_err(path, key, format!("must be finite, got {v}")))
    }
}

/// Checks values: names, positivity, finiteness, corner count and support of the body.
pub fn check_values(file: &VehicleFile, path: &Path) -> Result<(), VehicleError> {
    let b = &file.body;
    positive(path, "body.mass".into(), b.mass)?;
    positive(path, "body.ixx".into(), b.ixx)?;
    positive(path, "body.iyy".into(), b.iyy)?;
    finite(path, "body.cg_x".into(), b.cg_x)?;
    finite(path, "body.cg_y".into(), b.cg_y)?;
    if file.corners.len() < 2 {
        return Err(key_err(
            path,
            "corner",
            format!(
                "at least two [[corner]] are needed, got {}",
                file.corners.len()
            ),
        ));
    }
    let mut seen = BTreeSet::new();
    for (i, c) in file.corners.iter().enumerate() {
        if !is_valid_name(&c.name) {
            return Err(key_err(
                path,
                format!("corner[{i}].name"),
                format!("malformed name \"{}\" (expected [a-z0-9_]+)", c.name),
            ));
        }
        if !seen.insert(c.name.as_str()) {
            return Err(key_err(
                path,
                format!("corner[{i}].name"),
                format!("duplicate corner name \"{}\"", c.name),
            ));
        }
        let k = |f: &str| format!("corner.{}.{f}", c.name);
        finite(path, k("x"), c.x)?;
        finite(path, k("y"), c.y)?;
        positive(path, k("spring"), c.spring)?;
        positive(path, k("damper"), c.damper)?;
        for (key, value) in super::file::TERRAIN_KEYS.iter().zip(c.terrain_values()) {
            if let Some(v) = value {
                positive(path, k(key), v)?;
            }
        }
        if let Some(v) = c.spring_cubic {
            non_negative(path, k("spring_cubic"), v)?;
        }
        if let Some(v) = c.tire_cubic {
            non_negative(path, k("tire_cubic"), v)?;
        }
        if let Some(v) = c.damper_rebound {
            positive(path, k("damper_rebound"), v)?;
        }
        match (c.bumpstop_clearance, c.bumpstop_rate) {
            (Some(cl), Some(r)) => {
                non_negative(path, k("bumpstop_clearance"), cl)?;
                non_negative(path, k("bumpstop_rate"), r)?;
            }
            (Some(_), None) => {
                return Err(key_err(
                    path,
                    k("bumpstop_rate"),
                    "missing (bumpstop_clearance is set)",
                ))
            }
            (None, Some(_)) => {
                return Err(key_err(
                    path,
                    k("bumpstop_clearance"),
                    "missing (bumpstop_rate is set)",
                ))
            }
            (None, None) => {}
        }
    }
    let mut seen = BTreeSet::new();
    for (i, s) in file.sensors.iter().enumerate() {
        if !is_valid_name(&s.name) {
            return Err(key_err(
                path,
                format!("sensor[{i}].name"),
                format!("malformed name \"{}\" (expected [a-z0-9_]+)", s.name),
            ));
        }
        if !seen.insert(s.name.as_str()) {
            return Err(key_err(
                path,
                format!("sensor[{i}].name"),
                format!("duplicate sensor name \"{}\"", s.name),
            ));
        }
        finite(path, format!("sensor.{}.x", s.name), s.x)?;
        finite(path, format!("sensor.{}.y", s.name), s.y)?;
    }
    check_columns(file, path)?;
    super::model::check_support(file).map_err(|msg| key_err(path, "corner", msg))?;
    Ok(())
}

/// The fixed column names of the time-series files (`CONTRACT.md` §2).
const FIXED_COLUMNS: [&str; 7] = [
    "t",
    "bounce",
    "pitch",
    "roll",
    "bounce_acc",
    "pitch_acc",
    "roll_acc",
];

/// Column prefixes generated per corner: `u_` (spindle displacement), `a_` (spindle
/// acceleration), `d_` (rig drive), `lift_` (terrain lift-off flag).
const CORNER_PREFIXES: [&str; 4] = ["u_", "a_", "d_", "lift_"];

/// Column suffixes generated per sensor: `_z` (displacement), `_az` (acceleration).
const SENSOR_SUFFIXES: [&str; 2] = ["_z", "_az"];

/// Every column name that the vehicle's commands read or write must be unique: the fixed
/// columns, `u_`/`a_`/`d_`/`lift_<corner>` and `<sensor>_z`/`<sensor>_az`. Legal names can
/// collide (corner `z` and sensor `u` both give `u_z`); the error names both keys.
fn check_columns(file: &VehicleFile, path: &Path) -> Result<(), VehicleError> {
    let mut owners: BTreeMap<String, String> = FIXED_COLUMNS
        .iter()
        .map(|c| (c.to_string(), "the fixed columns".to_string()))
        .collect();
    let mut add = |column: String, key: String, what: String| {
        if let Some(first) = owners.get(&column) {
            return Err(key_err(
                path,
                &key,
                format!("{what} gives column `{column}`, which {first} gives too"),
            ));
        }
        owners.insert(column, format!("{what} (`{key}`)"));
        Ok(())
    };
    for (i, c) in file.corners.iter().enumerate() {
        for p in CORNER_PREFIXES {
            add(
                format!("{p}{}", c.name),
                format!("corner[{i}].name"),
                format!("corner \"{}\"", c.name),
            )?;
        }
    }
    for (i, s) in file.sensors.iter().enumerate() {
        for suffix in SENSOR_SUFFIXES {
            add(
                format!("{}{suffix}", s.name),
                format!("sensor[{i}].name"),
                format!("sensor \"{}\"", s.name),
            )?;
        }
    }
    Ok(())
}

/// Checks that every corner sets the terrain keys ([`super::file::TERRAIN_KEYS`]); the error
/// names the file and the first missing key, e.g. `corner.fl.tire_stiffness`.
pub fn check_terrain_keys(file: &VehicleFile, path: &Path) -> Result<(), VehicleError> {
    match file.missing_terrain_key() {
        Some(key) => Err(key_err(path, key, super::file::TERRAIN_KEYS_NEEDED)),
        None => Ok(()),
    }
}

/// Checks the `[fit]` table through the registry.
pub fn check_fit(v: &Vehicle) -> Result<(), VehicleError> {
    let Some(fit) = v.fit() else { return Ok(()) };
    let path = v.path();
    for (i, pat) in fit.free.iter().enumerate() {
        params::expand(v, pat).map_err(|msg| key_err(path, format!("fit.free[{i}]"), msg))?;
    }
    for (pat, &[lo, hi]) in &fit.bounds {
        let key = format!("fit.bounds.\"{pat}\"");
        let ids = params::expand(v, pat).map_err(|msg| key_err(path, &key, msg))?;
        if lo.is_nan() || hi.is_nan() {
            return Err(key_err(path, key, "bounds must not be NaN"));
        }
        if lo > hi {
            return Err(key_err(
                path,
                key,
                format!("bounds reversed: low {lo} > high {hi}"),
            ));
        }
        // The start value must lie inside the bound that applies to it (the most specific).
        for id in ids {
            let winner = params::bound_pattern(v, id);
            if winner.as_deref() != Some(pat.as_str()) {
                continue;
            }
            let x = v.get(id);
            if x < lo || x > hi {
                return Err(key_err(
                    path,
                    key,
                    format!(
                        "bounds [{lo}, {hi}] exclude the start value {x} of {}",
                        v.param_name(id)
                    ),
                ));
            }
        }
    }
    let mut tie_graph = Vec::new();
    for (follower, leader) in &fit.tie {
        let key = format!("fit.tie.\"{follower}\"");
        let f = exact(v, follower).map_err(|msg| key_err(path, &key, msg))?;
        let l = exact(v, leader).map_err(|msg| key_err(path, &key, format!("tied to {msg}")))?;
        if f == l {
            return Err(key_err(path, key, "a parameter cannot be tied to itself"));
        }
        tie_graph.push((f, l));
    }
    // Cycles: follow each chain; it must end within len steps.
    for &(f, _) in &tie_graph {
        let mut cur = f;
        for step in 0..=tie_graph.len() {
            match tie_graph.iter().find(|(a, _)| *a == cur) {
                Some(&(_, next)) => cur = next,
                None => break,
            }
            if step == tie_graph.len() {
                return Err(key_err(
                    path,
                    format!("fit.tie.\"{}\"", v.param_name(f)),
                    "ties form a cycle",
                ));
            }
        }
    }
    // A tie group is one parameter: one kind, bounds that overlap (start values are checked
    // where the ties are used, params::FreeSet::resolve).
    for &(f, l) in &tie_graph {
        let (fname, lname) = (v.param_name(f), v.param_name(l));
        let key = format!("fit.tie.\"{fname}\"");
        if f.unit() != l.unit() {
            return Err(key_err(
                path,
                key,
                format!(
                    "cannot tie {fname} ({}) to {lname} ({}): tied parameters must be of one \
                     kind",
                    f.unit(),
                    l.unit()
                ),
            ));
        }
    }
    let mut roots: Vec<params::ParamId> = tie_graph.iter().map(|&(f, _)| v.tie_root(f)).collect();
    roots.sort();
    roots.dedup();
    for root in roots {
        let b = v.group_bounds(root);
        if b.lo <= b.hi {
            continue;
        }
        let group = v.tie_group(root);
        let describe = |p: params::ParamId| {
            let own = v.bounds(p);
            match params::bound_pattern(v, p) {
                Some(pat) => format!("{} {own} (fit.bounds.\"{pat}\")", v.param_name(p)),
                None => format!("{} {own} (default)", v.param_name(p)),
            }
        };
        let members: Vec<String> = group.iter().map(|&p| describe(p)).collect();
        let tie_key = group
            .iter()
            .find(|&&p| p != root)
            .map_or(v.param_name(root), |&p| v.param_name(p));
        return Err(key_err(
            path,
            format!("fit.tie.\"{tie_key}\""),
            format!(
                "the bounds of the tied parameters {} do not overlap (a tie group is fitted \
                 within the intersection of its members' bounds)",
                members.join(", ")
            ),
        ));
    }
    Ok(())
}

fn exact(v: &Vehicle, name: &str) -> Result<params::ParamId, String> {
    match Pattern::parse(name)? {
        p if p.is_glob() => Err(format!("`{name}` must be a parameter name, not a glob")),
        _ => v
            .param(name)
            .map_err(|_| format!("unknown parameter `{name}`")),
    }
}
