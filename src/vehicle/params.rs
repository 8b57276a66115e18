//! The parameter registry: every numeric field of a vehicle by its contract name, globs,
//! bounds, ties, and the resolution of a free list into independent parameters.
//!
//! # Names
//! `body.mass`, `body.ixx`, `body.iyy`, `body.cg_x`, `body.cg_y`, and `corner.<name>.<field>`
//! for every numeric corner field: `x`, `y`, `spring`, `damper`, and — only on corners whose
//! file sets them — the terrain keys `unsprung_mass`, `tire_stiffness`, `tire_damping` and
//! the optional non-linear keys `spring_cubic`, `bumpstop_clearance`, `bumpstop_rate`,
//! `damper_rebound`, `tire_cubic` (a name or glob for a field no corner sets is unknown /
//! matches nothing). Units are those of the file (SI). [`ParamId`] is the typed handle; its
//! order (body fields, then corners in file order, fields in the order above) is the canonical
//! order of every list this module returns.
//!
//! # Globs
//! A pattern is dot-separated segments; a segment `*` matches exactly one name segment (so
//! `corner.*.spring` matches every corner's spring and `corner.*.*` every corner field, while
//! `*` alone matches nothing). A pattern that matches no parameter is an error.
//!
//! # Bounds: "most specific match wins"
//! Of all `[fit.bounds]` patterns matching a parameter, the one with the fewest `*` segments
//! wins; among those with equally many, the one whose first `*` comes latest (the longest
//! literal prefix, so `corner.fl.*` beats `corner.*.spring`); an exact name always wins. A
//! parameter no pattern matches has the default bounds: `(0, +∞)` for fields that must be
//! positive (masses, inertias, rates — the lower bound is exclusive: [`Vehicle::set`] rejects
//! 0), `[0, +∞)` for the non-negative non-linear fields, and `(−∞, +∞)` for positions.
//!
//! # Ties
//! `[fit.tie] "a" = "b"` makes `a` always equal `b` (chains resolve to their root; cycles and
//! self-ties are errors). The root and everything tied to it form a *tie group*, which moves
//! as one parameter:
//! * its members must be of one physical kind ([`Unit`]: a length cannot equal a damper
//!   rate), or the file is rejected, and must start equal (to rounding, 1e-9 relative), or
//!   [`FreeSet::resolve`] (the fit) is an error — a file whose tied values differ, such as an
//!   `optimized_vehicle.toml` (the design study moves parameters one by one), still loads;
//! * if any member is free (named in the free list, directly or by a glob), the whole group
//!   is free: the root is the independent parameter (its name is the one reported) and every
//!   other member follows it; if none is free, the whole group stays at its common value;
//! * the group's bounds are the intersection of its members' own bounds
//!   ([`Vehicle::group_bounds`]), so a fitted value keeps every member inside its own bounds
//!   (a file whose tied members' bounds do not overlap is rejected).
//!
//! Ties are a constraint of the fit; `roadsim sensitivity` studies the parameters it is
//! given one at a time.

use std::fmt;

use super::{Vehicle, VehicleError};

/// A field of the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BodyField {
    /// `body.mass`, kg.
    Mass,
    /// `body.ixx`, roll inertia, kg m².
    Ixx,
    /// `body.iyy`, pitch inertia, kg m².
    Iyy,
    /// `body.cg_x`, m.
    CgX,
    /// `body.cg_y`, m.
    CgY,
}

/// A numeric field of a corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CornerField {
    /// `x`, m.
    X,
    /// `y`, m.
    Y,
    /// `spring`, N/m.
    Spring,
    /// `damper`, N s/m.
    Damper,
    /// `unsprung_mass`, kg.
    UnsprungMass,
    /// `tire_stiffness`, N/m.
    TireStiffness,
    /// `tire_damping`, N s/m.
    TireDamping,
    /// `spring_cubic`, N/m³ (optional).
    SpringCubic,
    /// `bumpstop_clearance`, m (optional).
    BumpstopClearance,
    /// `bumpstop_rate`, N/m (optional).
    BumpstopRate,
    /// `damper_rebound`, N s/m (optional).
    DamperRebound,
    /// `tire_cubic`, N/m³ (optional).
    TireCubic,
}

impl BodyField {
    /// Every body field, in canonical order.
    pub const ALL: [BodyField; 5] = [Self::Mass, Self::Ixx, Self::Iyy, Self::CgX, Self::CgY];
    /// The field's key.
    pub fn key(self) -> &'static str {
        match self {
            Self::Mass => "mass",
            Self::Ixx => "ixx",
            Self::Iyy => "iyy",
            Self::CgX => "cg_x",
            Self::CgY => "cg_y",
        }
    }
    fn positive(self) -> bool {
        matches!(self, Self::Mass | Self::Ixx | Self::Iyy)
    }
}

impl CornerField {
    /// Whether the field belongs to the tire or the unsprung mass, which only the terrain
    /// path models (a rig drives the spindles, so they do not enter the rig-mode model).
    pub fn is_terrain_only(self) -> bool {
        matches!(
            self,
            Self::UnsprungMass | Self::TireStiffness | Self::TireDamping | Self::TireCubic
        )
    }

    /// Every corner field, in canonical order.
    pub const ALL: [CornerField; 12] = [
        Self::X,
        Self::Y,
        Self::Spring,
        Self::Damper,
        Self::UnsprungMass,
        Self::TireStiffness,
        Self::TireDamping,
        Self::SpringCubic,
        Self::BumpstopClearance,
        Self::BumpstopRate,
        Self::DamperRebound,
        Self::TireCubic,
    ];
    /// The field's key.
    pub fn key(self) -> &'static str {
        match self {
            Self::X => "x",
            Self::Y => "y",
            Self::Spring => "spring",
            Self::Damper => "damper",
            Self::UnsprungMass => "unsprung_mass",
            Self::TireStiffness => "tire_stiffness",
            Self::TireDamping => "tire_damping",
            Self::SpringCubic => "spring_cubic",
            Self::BumpstopClearance => "bumpstop_clearance",
            Self::BumpstopRate => "bumpstop_rate",
            Self::DamperRebound => "damper_rebound",
            Self::TireCubic => "tire_cubic",
        }
    }
    /// Value constraint: 0 = any finite, 1 = non-negative, 2 = positive.
    fn sign(self) -> u8 {
        match self {
            Self::X | Self::Y => 0,
            Self::SpringCubic | Self::BumpstopClearance | Self::BumpstopRate | Self::TireCubic => 1,
            _ => 2,
        }
    }
}

/// The physical kind (unit class) of a parameter: only parameters of one kind can be tied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Unit {
    /// kg: `body.mass`, `corner.*.unsprung_mass`.
    Mass,
    /// kg m²: `body.ixx`, `body.iyy`.
    Inertia,
    /// m: `body.cg_x`, `body.cg_y`, `corner.*.x`, `corner.*.y`, `corner.*.bumpstop_clearance`.
    Length,
    /// N/m: `corner.*.spring`, `corner.*.tire_stiffness`, `corner.*.bumpstop_rate`.
    Stiffness,
    /// N s/m: `corner.*.damper`, `corner.*.damper_rebound`, `corner.*.tire_damping`.
    Damping,
    /// N/m³: `corner.*.spring_cubic`, `corner.*.tire_cubic`.
    Cubic,
}

impl fmt::Display for Unit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Mass => "a mass, kg",
            Self::Inertia => "an inertia, kg m²",
            Self::Length => "a length, m",
            Self::Stiffness => "a stiffness, N/m",
            Self::Damping => "a damping rate, N s/m",
            Self::Cubic => "a cubic rate, N/m³",
        })
    }
}

impl ParamId {
    /// Value constraint: 0 = any finite, 1 = non-negative, 2 = positive.
    fn sign(self) -> u8 {
        match self {
            Self::Body(f) => u8::from(f.positive()) * 2,
            Self::Corner { field, .. } => field.sign(),
        }
    }

    /// The parameter's physical kind.
    pub fn unit(self) -> Unit {
        match self {
            Self::Body(BodyField::Mass) => Unit::Mass,
            Self::Body(BodyField::Ixx | BodyField::Iyy) => Unit::Inertia,
            Self::Body(BodyField::CgX | BodyField::CgY) => Unit::Length,
            Self::Corner { field, .. } => match field {
                CornerField::UnsprungMass => Unit::Mass,
                CornerField::X | CornerField::Y | CornerField::BumpstopClearance => Unit::Length,
                CornerField::Spring | CornerField::TireStiffness | CornerField::BumpstopRate => {
                    Unit::Stiffness
                }
                CornerField::Damper | CornerField::DamperRebound | CornerField::TireDamping => {
                    Unit::Damping
                }
                CornerField::SpringCubic | CornerField::TireCubic => Unit::Cubic,
            },
        }
    }
}

/// A parameter of a vehicle (a typed, validated name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ParamId {
    /// A body field.
    Body(BodyField),
    /// A field of the corner with index `corner` (file order).
    Corner {
        /// Corner index.
        corner: usize,
        /// Field.
        field: CornerField,
    },
}

/// A parsed name or glob (dot-separated segments, `*` = any one segment).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pattern {
    segments: Vec<String>,
}

impl Pattern {
    /// Parses a pattern; segments must be `[a-z0-9_]+` or `*`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let segments: Vec<String> = text.split('.').map(str::to_string).collect();
        for s in &segments {
            if s != "*" && !super::validate::is_valid_name(s) {
                return Err(format!(
                    "malformed parameter name `{text}` (segments are [a-z0-9_]+ or *)"
                ));
            }
        }
        Ok(Self { segments })
    }
    /// True when some segment is `*`.
    pub fn is_glob(&self) -> bool {
        self.segments.iter().any(|s| s == "*")
    }
    /// True when the pattern matches the dotted `name`.
    pub fn matches(&self, name: &str) -> bool {
        let mut parts = name.split('.');
        for seg in &self.segments {
            match parts.next() {
                Some(p) if seg == "*" || seg == p => {}
                _ => return false,
            }
        }
        parts.next().is_none()
    }
    /// Specificity key: larger is more specific (fewest `*`, then latest first `*`).
    pub fn specificity(&self) -> (usize, usize) {
        let stars = self.segments.iter().filter(|s| *s == "*").count();
        let first = self
            .segments
            .iter()
            .position(|s| s == "*")
            .unwrap_or(self.segments.len());
        (usize::MAX - stars, first)
    }
}

/// Bounds `[lo, hi]` of a parameter (SI units of the parameter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lower bound (exclusive at 0 for positive fields, see the module docs).
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

impl Vehicle {
    /// Every parameter of the vehicle in canonical order (optional corner fields, terrain keys
    /// included, only where set).
    pub fn parameters(&self) -> Vec<ParamId> {
        let mut out: Vec<ParamId> = BodyField::ALL.iter().map(|&f| ParamId::Body(f)).collect();
        for (i, c) in self.corners().iter().enumerate() {
            for &field in &CornerField::ALL {
                if optional_value(c, field).is_some() {
                    out.push(ParamId::Corner { corner: i, field });
                }
            }
        }
        out
    }

    /// The contract name of a parameter, e.g. `corner.fl.spring`.
    pub fn param_name(&self, id: ParamId) -> String {
        match id {
            ParamId::Body(f) => format!("body.{}", f.key()),
            ParamId::Corner { corner, field } => format!(
                "corner.{}.{}",
                self.corners().get(corner).map_or("?", |c| c.name.as_str()),
                field.key()
            ),
        }
    }

    /// The parameter called `name` (an exact name, not a glob).
    pub fn param(&self, name: &str) -> Result<ParamId, VehicleError> {
        self.parameters()
            .into_iter()
            .find(|&id| self.param_name(id) == name)
            .ok_or_else(|| VehicleError::Parameter {
                context: self.path().display().to_string(),
                msg: format!("unknown parameter `{name}`"),
            })
    }

    /// The current value of a parameter (SI). An optional corner field that is not set, or an
    /// id of another vehicle, reads as NaN.
    pub fn get(&self, id: ParamId) -> f64 {
        match id {
            ParamId::Body(f) => {
                let b = self.body();
                match f {
                    BodyField::Mass => b.mass,
                    BodyField::Ixx => b.ixx,
                    BodyField::Iyy => b.iyy,
                    BodyField::CgX => b.cg_x,
                    BodyField::CgY => b.cg_y,
                }
            }
            ParamId::Corner { corner, field } => self
                .corners()
                .get(corner)
                .and_then(|c| optional_value(c, field))
                .unwrap_or(f64::NAN),
        }
    }

    /// Sets a parameter, checking the value (finite; positive for masses, inertias and rates;
    /// non-negative for the non-linear fields) and that the body stays supported.
    pub fn set(&mut self, id: ParamId, value: f64) -> Result<(), VehicleError> {
        let name = self.param_name(id);
        let bad = |msg: String| VehicleError::Value {
            name: name.clone(),
            msg,
        };
        if !value.is_finite() {
            return Err(bad(format!("must be finite, got {value}")));
        }
        let sign = id.sign();
        if sign == 2 && value <= 0.0 {
            return Err(bad(format!("must be positive, got {value}")));
        }
        if sign == 1 && value < 0.0 {
            return Err(bad(format!("must be non-negative, got {value}")));
        }
        let old = self.get(id);
        if old.is_nan() {
            return Err(bad("is not set in this vehicle".into()));
        }
        self.write(id, value);
        if matches!(
            id,
            ParamId::Body(BodyField::CgX | BodyField::CgY)
                | ParamId::Corner {
                    field: CornerField::X | CornerField::Y,
                    ..
                }
        ) {
            if let Err(msg) = super::model::check_support(self.file()) {
                self.write(id, old);
                return Err(bad(msg));
            }
        }
        Ok(())
    }

    fn write(&mut self, id: ParamId, value: f64) {
        let file = self.file_mut();
        match id {
            ParamId::Body(f) => {
                let b = &mut file.body;
                match f {
                    BodyField::Mass => b.mass = value,
                    BodyField::Ixx => b.ixx = value,
                    BodyField::Iyy => b.iyy = value,
                    BodyField::CgX => b.cg_x = value,
                    BodyField::CgY => b.cg_y = value,
                }
            }
            ParamId::Corner { corner, field } => {
                if let Some(c) = file.corners.get_mut(corner) {
                    match field {
                        CornerField::X => c.x = value,
                        CornerField::Y => c.y = value,
                        CornerField::Spring => c.spring = value,
                        CornerField::Damper => c.damper = value,
                        CornerField::UnsprungMass => c.unsprung_mass = Some(value),
                        CornerField::TireStiffness => c.tire_stiffness = Some(value),
                        CornerField::TireDamping => c.tire_damping = Some(value),
                        CornerField::SpringCubic => c.spring_cubic = Some(value),
                        CornerField::BumpstopClearance => c.bumpstop_clearance = Some(value),
                        CornerField::BumpstopRate => c.bumpstop_rate = Some(value),
                        CornerField::DamperRebound => c.damper_rebound = Some(value),
                        CornerField::TireCubic => c.tire_cubic = Some(value),
                    }
                }
            }
        }
    }

    /// Sets a parameter by name (see [`Vehicle::set`]).
    pub fn set_by_name(&mut self, name: &str, value: f64) -> Result<(), VehicleError> {
        let id = self.param(name)?;
        self.set(id, value)
    }

    /// Expands a name or glob into the parameters it matches, in canonical order.
    /// `context` names the source in the error (e.g. `--free`).
    pub fn expand(&self, pattern: &str, context: &str) -> Result<Vec<ParamId>, VehicleError> {
        expand(self, pattern).map_err(|msg| VehicleError::Parameter {
            context: context.to_string(),
            msg,
        })
    }

    /// The bounds that apply to a parameter: the most specific matching `[fit.bounds]` entry,
    /// or the default (module docs), cut to the parameter's valid range — a declared lower
    /// bound below 0 for a positive or non-negative field becomes 0, so that a fit that wants
    /// an invalid value ends at (and reports) that bound instead of creeping towards it.
    pub fn bounds(&self, id: ParamId) -> Bounds {
        let sign = id.sign();
        let floor = if sign == 0 { f64::NEG_INFINITY } else { 0.0 };
        let winner = bound_pattern(self, id);
        if let (Some(w), Some(fit)) = (winner, self.fit()) {
            if let Some(&[lo, hi]) = fit.bounds.get(&w) {
                return Bounds {
                    lo: lo.max(floor),
                    hi,
                };
            }
        }
        Bounds {
            lo: floor,
            hi: f64::INFINITY,
        }
    }

    /// The tie group of `root` ([`Vehicle::tie_root`]): the root first, then every parameter
    /// tied to it (directly or through a chain), in canonical order.
    pub fn tie_group(&self, root: ParamId) -> Vec<ParamId> {
        let mut out = vec![root];
        out.extend(
            self.parameters()
                .into_iter()
                .filter(|&p| p != root && self.tie_root(p) == root),
        );
        out
    }

    /// The bounds of a tie group: the intersection of its members' own bounds
    /// ([`Vehicle::bounds`]), so that a fit inside them keeps every member inside its own.
    /// Empty (`lo > hi`) when they do not overlap, which the file validation rejects.
    pub fn group_bounds(&self, root: ParamId) -> Bounds {
        self.tie_group(root)
            .into_iter()
            .map(|p| self.bounds(p))
            .fold(
                Bounds {
                    lo: f64::NEG_INFINITY,
                    hi: f64::INFINITY,
                },
                |a, b| Bounds {
                    lo: a.lo.max(b.lo),
                    hi: a.hi.min(b.hi),
                },
            )
    }

    /// The root a parameter is tied to through `[fit.tie]` (itself when untied).
    pub fn tie_root(&self, id: ParamId) -> ParamId {
        let mut cur = id;
        let Some(fit) = self.fit() else { return id };
        for _ in 0..=fit.tie.len() {
            let name = self.param_name(cur);
            match fit.tie.get(&name).and_then(|l| self.param(l).ok()) {
                Some(next) => cur = next,
                None => return cur,
            }
        }
        cur
    }
}

fn optional_value(c: &super::file::Corner, field: CornerField) -> Option<f64> {
    match field {
        CornerField::X => Some(c.x),
        CornerField::Y => Some(c.y),
        CornerField::Spring => Some(c.spring),
        CornerField::Damper => Some(c.damper),
        CornerField::UnsprungMass => c.unsprung_mass,
        CornerField::TireStiffness => c.tire_stiffness,
        CornerField::TireDamping => c.tire_damping,
        CornerField::SpringCubic => c.spring_cubic,
        CornerField::BumpstopClearance => c.bumpstop_clearance,
        CornerField::BumpstopRate => c.bumpstop_rate,
        CornerField::DamperRebound => c.damper_rebound,
        CornerField::TireCubic => c.tire_cubic,
    }
}

/// Expands a name or glob; the error message says why it matched nothing.
pub fn expand(v: &Vehicle, pattern: &str) -> Result<Vec<ParamId>, String> {
    let pat = Pattern::parse(pattern)?;
    let ids: Vec<ParamId> = v
        .parameters()
        .into_iter()
        .filter(|&id| pat.matches(&v.param_name(id)))
        .collect();
    if ids.is_empty() {
        Err(if pat.is_glob() {
            format!("glob `{pattern}` matches no parameter")
        } else {
            format!("unknown parameter `{pattern}`")
        })
    } else {
        Ok(ids)
    }
}

/// The `[fit.bounds]` pattern that applies to `id` (most specific match), if any.
pub fn bound_pattern(v: &Vehicle, id: ParamId) -> Option<String> {
    let fit = v.fit()?;
    let name = v.param_name(id);
    let mut best: Option<((usize, usize), &String)> = None;
    for key in fit.bounds.keys() {
        let Ok(p) = Pattern::parse(key) else { continue };
        if !p.matches(&name) {
            continue;
        }
        let s = p.specificity();
        // BTreeMap order makes ties between equal specificity deterministic (first key wins).
        if best.is_none_or(|(b, _)| s > b) {
            best = Some((s, key));
        }
    }
    best.map(|(_, k)| k.clone())
}

/// Tied parameters must start equal (to rounding, 1e-9 relative): the error names the file
/// and the `[fit.tie]` key.
fn check_tied_values(vehicle: &Vehicle) -> Result<(), VehicleError> {
    let Some(fit) = vehicle.fit() else {
        return Ok(());
    };
    for (follower, leader) in &fit.tie {
        let (Ok(f), Ok(l)) = (vehicle.param(follower), vehicle.param(leader)) else {
            continue;
        };
        let (xf, xl) = (vehicle.get(f), vehicle.get(l));
        if (xf - xl).abs() > 1e-9 * xf.abs().max(xl.abs()) {
            return Err(VehicleError::Key {
                path: vehicle.path().to_path_buf(),
                key: format!("fit.tie.\"{follower}\""),
                msg: format!(
                    "{follower} = {xf} but {leader}, which it is tied to, = {xl}: tied \
                     parameters must start equal"
                ),
            });
        }
    }
    Ok(())
}

/// One independent free parameter of a [`FreeSet`].
#[derive(Debug, Clone, PartialEq)]
pub struct FreeParam {
    /// The parameter.
    pub id: ParamId,
    /// Its contract name.
    pub name: String,
    /// Its start value (SI).
    pub start: f64,
    /// The bounds that apply: the parameter's own (most specific match), intersected with
    /// those of its followers ([`Vehicle::group_bounds`]).
    pub bounds: Bounds,
    /// Tied followers that always take this parameter's value.
    pub followers: Vec<ParamId>,
}

/// The resolution of a free list (`[fit].free` or an override such as `--free`) into
/// independent parameters (each with its bounds and tied followers): one per tie group with
/// a free member (module docs, "Ties").
///
/// Use [`FreeSet::groups`] as the parameter list of [`super::model::Simulator`]: the
/// sensitivity of a group is the derivative with respect to the common value of the leader
/// and its followers, i.e. the Jacobian column of the independent parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeSet {
    /// The independent parameters, in canonical order.
    pub params: Vec<FreeParam>,
}

impl FreeSet {
    /// Resolves `free` (names or globs; `None`: the file's `[fit].free`) for `vehicle`.
    /// Errors: unknown names, globs matching nothing, an empty result, or tied parameters
    /// whose values differ (module docs, "Ties").
    pub fn resolve(vehicle: &Vehicle, free: Option<&[String]>) -> Result<Self, VehicleError> {
        Self::resolve_from(vehicle, free, "--free")
    }

    /// [`FreeSet::resolve`] with `origin` naming where `free` came from in errors (`--free`,
    /// a manifest key).
    pub fn resolve_from(
        vehicle: &Vehicle,
        free: Option<&[String]>,
        origin: &str,
    ) -> Result<Self, VehicleError> {
        let (list, context): (Vec<String>, String) = match free {
            Some(l) => (l.to_vec(), origin.into()),
            None => (
                vehicle.fit().map(|f| f.free.clone()).unwrap_or_default(),
                format!("{}: key `fit.free`", vehicle.path().display()),
            ),
        };
        let mut ids = Vec::new();
        for pat in &list {
            ids.extend(vehicle.expand(pat, &context)?);
        }
        check_tied_values(vehicle)?;
        ids.sort();
        ids.dedup();
        // A tie group moves together: any free member frees the whole group, represented by
        // its root; every other member follows the root.
        let mut roots: Vec<ParamId> = ids.iter().map(|&id| vehicle.tie_root(id)).collect();
        roots.sort();
        roots.dedup();
        if roots.is_empty() {
            return Err(VehicleError::Parameter {
                context,
                msg: if free.is_some() {
                    "no free parameters".into()
                } else {
                    "no free parameters (list them in [fit].free or give --free)".into()
                },
            });
        }
        let params = roots
            .into_iter()
            .map(|id| FreeParam {
                id,
                name: vehicle.param_name(id),
                start: vehicle.get(id),
                bounds: vehicle.group_bounds(id),
                followers: vehicle.tie_group(id).into_iter().skip(1).collect(),
            })
            .collect();
        Ok(Self { params })
    }

    /// Number of independent parameters.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// True when there are none (never, for a resolved set).
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// The names of the independent parameters.
    pub fn names(&self) -> Vec<String> {
        self.params.iter().map(|p| p.name.clone()).collect()
    }

    /// The current values of the independent parameters in `vehicle`.
    pub fn values(&self, vehicle: &Vehicle) -> Vec<f64> {
        self.params.iter().map(|p| vehicle.get(p.id)).collect()
    }

    /// Sets the independent parameters (and their followers) to `values`.
    pub fn apply(&self, vehicle: &mut Vehicle, values: &[f64]) -> Result<(), VehicleError> {
        if values.len() != self.params.len() {
            return Err(VehicleError::Input(format!(
                "expected {} parameter values, got {}",
                self.params.len(),
                values.len()
            )));
        }
        for (p, &x) in self.params.iter().zip(values) {
            vehicle.set(p.id, x)?;
            for &f in &p.followers {
                vehicle.set(f, x)?;
            }
        }
        Ok(())
    }

    /// The parameter groups (leader first, then followers) for [`super::model::Simulator`].
    pub fn groups(&self) -> Vec<Vec<ParamId>> {
        self.params
            .iter()
            .map(|p| {
                std::iter::once(p.id)
                    .chain(p.followers.iter().copied())
                    .collect()
            })
            .collect()
    }
}

impl fmt::Display for Bounds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{}, {}]", self.lo, self.hi)
    }
}
