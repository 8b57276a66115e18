//! The ride model as a sensitivity problem: J(p) = a_w, the ISO 2631-1 Wk-weighted r.m.s.
//! vertical acceleration (m/s²) at a body sensor of the rig-mode model driven by an
//! excitation's spindle displacements.
//!
//! Gradient: with a = a(t; p) the sensor acceleration and W the (linear) weighting,
//! J² = mean((W∗a)²), so ∂J/∂p = mean((W∗a)(W∗∂a/∂p)) / J, where ∂a/∂p comes from the
//! model's forward sensitivities ([`crate::vehicle::model::Simulator`]).
//!
//! Speed: for a linear vehicle the weighting commutes with the model (both LTI, both from
//! rest), so the excitation is weighted once, `W∗(u − u[0])`, and every evaluation simulates
//! the model on the weighted input: its sensor acceleration *is* W∗a. Non-linear corners
//! fall back to weighting the simulated acceleration.
//!
//! Two studies: [`vehicle_study`] of a rig test (the body driven by a fixed spindle motion,
//! [`ComfortIndex`]) and [`terrain_study`] of a road test ([`TerrainDesign`]: every parameter
//! vector is driven over the road again, through its tires and unsprung masses, so tire and
//! unsprung parameters and the body's feedback on the spindle motion are in J; gradient by
//! central differences).

use std::sync::{Arc, Mutex};

use crate::comfort::filter::DiscreteFilter;
use crate::comfort::Weighting;
use crate::vehicle::model::{self, Channel, Simulator};
use crate::vehicle::params::ParamId;
use crate::vehicle::road::{self, RoadClass, RoadSettings};
use crate::vehicle::terrain::{Profile, TerrainModel, TerrainSettings};
use crate::vehicle::Vehicle;

use super::problem::{describe, Bounds, Index, IndexWithGradient};
use super::SensitivityError;

/// Spindle displacements driving the model: one record per corner (vehicle order), m.
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    /// Sample interval, s.
    pub dt: f64,
    /// `u[corner][k]`, m.
    pub u: Vec<Vec<f64>>,
}

impl Excitation {
    /// Checks the excitation against the vehicle (one record per corner, equal lengths of
    /// at least 16 samples, finite).
    pub fn validate(&self, vehicle: &Vehicle) -> Result<(), SensitivityError> {
        let n = vehicle.corners().len();
        if self.u.len() != n {
            return Err(SensitivityError::Invalid(format!(
                "excitation has {} spindle records, the vehicle has {n} corners",
                self.u.len()
            )));
        }
        let len = self.len();
        if len < 16 || self.u.iter().any(|c| c.len() != len) {
            return Err(SensitivityError::Invalid(
                "excitation records must have equal lengths of at least 16 samples".into(),
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(SensitivityError::Invalid(format!(
                "excitation sample interval must be positive, got {}",
                self.dt
            )));
        }
        for (c, rec) in vehicle.corners().iter().zip(&self.u) {
            if let Some(k) = rec.iter().position(|v| !v.is_finite()) {
                return Err(SensitivityError::Invalid(format!(
                    "excitation u_{} is not finite at sample {k}",
                    c.name
                )));
            }
        }
        Ok(())
    }

    /// Samples per record.
    pub fn len(&self) -> usize {
        self.u.first().map_or(0, Vec::len)
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The comfort index of a vehicle at a sensor under an excitation, as a function of chosen
/// parameters.
#[derive(Debug, Clone)]
pub struct ComfortIndex {
    vehicle: Vehicle,
    params: Vec<ParamId>,
    names: Vec<String>,
    sensor: Channel,
    sensor_name: String,
    dt: f64,
    /// W∗(u − u[0]) for linear vehicles, else the raw excitation.
    drive: Vec<Vec<f64>>,
    /// The raw excitation.
    raw: Vec<Vec<f64>>,
    /// The weighting, applied to the simulated acceleration when the vehicle is non-linear.
    post: Option<DiscreteFilter>,
    /// Non-linear corners: the factor on the excitation's rate the model is integrated at
    /// (as finely as the nominal design needs, [`crate::vehicle::nonlinear::simulate_resolved`])
    /// and the excitation at that rate; `None` at the excitation's own rate.
    fine: Option<crate::vehicle::nonlinear::RefinedInputs>,
    /// Reusable simulators (explicit workspaces: one per concurrent evaluation, so the hot
    /// loop of a study allocates nothing per model run).
    pool: SimulatorPool,
}

/// Simulators with their output buffers, shared by the clones of an index.
type SimulatorPool = Arc<Mutex<Vec<(Simulator, Vec<f64>)>>>;

impl ComfortIndex {
    /// Prepares the index for `params` of `vehicle` at the sensor called `sensor`.
    pub fn new(
        vehicle: &Vehicle,
        params: &[ParamId],
        sensor: &str,
        excitation: &Excitation,
    ) -> Result<Self, SensitivityError> {
        excitation.validate(vehicle)?;
        let idx = vehicle
            .sensors()
            .iter()
            .position(|s| s.name == sensor)
            .ok_or_else(|| {
                let have: Vec<&str> = vehicle.sensors().iter().map(|s| s.name.as_str()).collect();
                SensitivityError::Invalid(format!(
                    "{}: no sensor `{sensor}` (the vehicle has: {})",
                    vehicle.path().display(),
                    if have.is_empty() {
                        "none".to_string()
                    } else {
                        have.join(", ")
                    }
                ))
            })?;
        let w = Weighting::Wk.discretize(excitation.dt)?;
        let (drive, post) = if !vehicle.has_nonlinear_keys() {
            let mut drive = Vec::with_capacity(excitation.u.len());
            for rec in &excitation.u {
                let u0 = rec[0];
                let shifted: Vec<f64> = rec.iter().map(|v| v - u0).collect();
                drive.push(w.apply(&shifted)?);
            }
            (drive, None)
        } else {
            (excitation.u.clone(), Some(w))
        };
        // Non-linear corners: a stiff stop needs a finer step than the excitation's, so the
        // model runs as finely as the nominal design needs (a_w 0.3 % off at 200 Hz before).
        let fine = if vehicle.has_nonlinear_keys() {
            let u: Vec<&[f64]> = excitation.u.iter().map(Vec::as_slice).collect();
            let sensor = [Channel::SensorAz(idx)];
            let (_, res) =
                crate::vehicle::nonlinear::simulate_resolved(vehicle, excitation.dt, &u, &sensor)
                    .map_err(|e| SensitivityError::Evaluation {
                    at: "the nominal design".into(),
                    msg: e.to_string(),
                })?;
            (res.factor > 1)
                .then(|| crate::vehicle::nonlinear::refined_inputs(&u, excitation.dt, res.factor))
        } else {
            None
        };
        Ok(Self {
            vehicle: vehicle.clone(),
            params: params.to_vec(),
            names: params.iter().map(|&p| vehicle.param_name(p)).collect(),
            sensor: Channel::SensorAz(idx),
            sensor_name: sensor.to_string(),
            dt: excitation.dt,
            drive,
            raw: excitation.u.clone(),
            post,
            fine,
            pool: Arc::new(Mutex::new(Vec::new())),
        })
    }

    /// The parameter ids, in order.
    pub fn params(&self) -> &[ParamId] {
        &self.params
    }

    /// The nominal parameter values (the vehicle's).
    pub fn nominal(&self) -> Vec<f64> {
        self.params.iter().map(|&p| self.vehicle.get(p)).collect()
    }

    /// The sensor's name.
    pub fn sensor(&self) -> &str {
        &self.sensor_name
    }

    /// The sweep / sampling ranges: `[fit.bounds]` where the vehicle file gives bounds for the
    /// parameter, else nominal ± 50 % (± 0.1 m for a position at zero), end by end (an
    /// infinite bound keeps the ± 50 % end). A bound at
    /// which the parameter is invalid — 0 for a mass, inertia or rate, whose `[fit.bounds]`
    /// are cut to their open lower end 0 ([`Vehicle::bounds`]) — moves to 95 % of the way
    /// from the nominal value to it (the rule of the road test's infeasible ends), so that a
    /// damper bounded `[0, 20000]` at 2400 N s/m is swept from 120.
    pub fn ranges(&self) -> Result<Bounds, SensitivityError> {
        let mut lo = Vec::with_capacity(self.params.len());
        let mut hi = Vec::with_capacity(self.params.len());
        for &p in &self.params {
            let b = self.vehicle.bounds(p);
            let v = self.vehicle.get(p);
            // Only positions can be zero; they get ± 0.1 m.
            let half = if v == 0.0 { 0.1 } else { 0.5 * v.abs() };
            let (mut l, mut h) = (v - half, v + half);
            if has_explicit_bounds(&self.vehicle, p) {
                // A finite end of the file's bounds replaces the default one (a half-infinite
                // `[5000, inf]` keeps its 5000; the infinite end stays at ± 50 %).
                let valid = |x: f64| self.vehicle.clone().set(p, x).is_ok();
                let inside = |end: f64| {
                    if valid(end) {
                        end
                    } else {
                        v + 0.95 * (end - v)
                    }
                };
                if b.lo.is_finite() {
                    l = inside(b.lo);
                }
                if b.hi.is_finite() {
                    h = inside(b.hi);
                }
            }
            lo.push(l);
            hi.push(h);
        }
        Bounds::new(&self.names, lo, hi)
    }

    /// The vehicle with `p` applied.
    pub fn vehicle_at(&self, p: &[f64]) -> Result<Vehicle, SensitivityError> {
        if p.len() != self.params.len() {
            return Err(SensitivityError::Invalid(format!(
                "expected {} parameter values, got {}",
                self.params.len(),
                p.len()
            )));
        }
        let mut v = self.vehicle.clone();
        for (&id, &x) in self.params.iter().zip(p) {
            v.set(id, x).map_err(|e| SensitivityError::Evaluation {
                at: describe(&self.names, p),
                msg: e.to_string(),
            })?;
        }
        Ok(v)
    }

    /// The (unweighted) sensor acceleration at `p` under the raw excitation, m/s².
    pub fn acceleration(&self, p: &[f64]) -> Result<Vec<f64>, SensitivityError> {
        let v = self.vehicle_at(p)?;
        let mut out = self.simulate_raw(&v, p, &[self.sensor])?;
        Ok(out.pop().unwrap_or_default())
    }

    /// The factor on the excitation's rate the model is integrated at (1 but for a vehicle
    /// with non-linear corners whose nominal design the excitation's rate does not resolve).
    pub fn rate_factor(&self) -> usize {
        self.fine
            .as_ref()
            .map_or(1, crate::vehicle::nonlinear::RefinedInputs::factor)
    }

    /// `channels` of vehicle `v` (at parameters `p`, for errors) under the raw excitation,
    /// at [`ComfortIndex::rate_factor`] times its rate.
    fn simulate_raw(
        &self,
        v: &Vehicle,
        p: &[f64],
        channels: &[Channel],
    ) -> Result<Vec<Vec<f64>>, SensitivityError> {
        let out = match &self.fine {
            Some(fine) => crate::vehicle::nonlinear::simulate_refined(v, self.dt, fine, channels),
            None => {
                let u: Vec<&[f64]> = self.raw.iter().map(Vec::as_slice).collect();
                crate::vehicle::model::simulate(v, self.dt, &u, channels)
            }
        };
        out.map_err(|e| self.evaluation_error(p, e))
    }

    /// `channels` of vehicle `v` (at parameters `p`, for errors) driven by `u` at the
    /// excitation's rate.
    fn simulate_on(
        &self,
        v: &Vehicle,
        p: &[f64],
        u: &[Vec<f64>],
        channels: &[Channel],
    ) -> Result<Vec<Vec<f64>>, SensitivityError> {
        let u: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
        crate::vehicle::model::simulate(v, self.dt, &u, channels)
            .map_err(|e| self.evaluation_error(p, e))
    }

    /// A model run that failed at `p`.
    fn evaluation_error(&self, p: &[f64], e: crate::vehicle::VehicleError) -> SensitivityError {
        SensitivityError::Evaluation {
            at: describe(&self.names, p),
            msg: e.to_string(),
        }
    }

    /// The sample interval of the excitation, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The Wk-weighted sensor acceleration at `p`, m/s².
    pub fn weighted_acceleration(&self, p: &[f64]) -> Result<Vec<f64>, SensitivityError> {
        let v = self.vehicle_at(p)?;
        match &self.post {
            // Linear: the model driven by the weighted excitation.
            None => {
                let mut out = self.simulate_on(&v, p, &self.drive, &[self.sensor])?;
                Ok(out.pop().unwrap_or_default())
            }
            Some(w) => {
                let mut out = self.simulate_raw(&v, p, &[self.sensor])?;
                Ok(w.apply(&out.pop().unwrap_or_default())?)
            }
        }
    }
}

fn has_explicit_bounds(vehicle: &Vehicle, id: ParamId) -> bool {
    crate::vehicle::params::bound_pattern(vehicle, id).is_some()
}

fn mean_square(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>() / a.len().max(1) as f64
}

impl ComfortIndex {
    /// J from a pooled simulator (linear vehicles).
    fn evaluate_pooled(&self, p: &[f64]) -> Result<f64, SensitivityError> {
        let v = self.vehicle_at(p)?;
        let at = || describe(&self.names, p);
        let len = self.drive.first().map_or(0, Vec::len);
        let pooled = self.pool.lock().ok().and_then(|mut q| q.pop());
        let (mut sim, mut out) = match pooled {
            Some(s) => s,
            None => {
                let sim = Simulator::new(&v, self.dt, len, &[self.sensor], &[]).map_err(|e| {
                    SensitivityError::Evaluation {
                        at: at(),
                        msg: e.to_string(),
                    }
                })?;
                let out = vec![0.0; sim.outputs_len()];
                (sim, out)
            }
        };
        let u: Vec<&[f64]> = self.drive.iter().map(Vec::as_slice).collect();
        let r = sim.run(&v, &u, &mut out, None);
        let j = mean_square(&out).sqrt();
        if let Ok(mut q) = self.pool.lock() {
            q.push((sim, out));
        }
        r.map_err(|e| SensitivityError::Evaluation {
            at: at(),
            msg: e.to_string(),
        })?;
        Ok(j)
    }
}

impl Index for ComfortIndex {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
        if self.post.is_none() {
            self.evaluate_pooled(p)
        } else {
            Ok(mean_square(&self.weighted_acceleration(p)?).sqrt())
        }
    }
}

impl IndexWithGradient for ComfortIndex {
    fn evaluate_with_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>), SensitivityError> {
        if self.post.is_some() {
            // Non-linear corners have no sensitivity equations: central differences of J.
            let j = self.evaluate(p)?;
            let g = super::local::central_differences(self, p, NONLINEAR_GRADIENT_STEP)?;
            return Ok((j, g));
        }
        let v = self.vehicle_at(p)?;
        let at = || describe(&self.names, p);
        let len = self.drive.first().map_or(0, Vec::len);
        let groups: Vec<Vec<ParamId>> = self.params.iter().map(|&id| vec![id]).collect();
        let mut sim = Simulator::new(&v, self.dt, len, &[self.sensor], &groups).map_err(|e| {
            SensitivityError::Evaluation {
                at: at(),
                msg: e.to_string(),
            }
        })?;
        let mut out = vec![0.0; sim.outputs_len()];
        let mut jac = vec![0.0; sim.jacobian_len()];
        let u: Vec<&[f64]> = self.drive.iter().map(Vec::as_slice).collect();
        sim.run(&v, &u, &mut out, Some(&mut jac))
            .map_err(|e| SensitivityError::Evaluation {
                at: at(),
                msg: e.to_string(),
            })?;
        let j = mean_square(&out).sqrt();
        let grad = (0..self.params.len())
            .map(|g| {
                let s = &jac[g * len..(g + 1) * len];
                let cross = out.iter().zip(s).map(|(a, b)| a * b).sum::<f64>() / len as f64;
                if j > 0.0 {
                    cross / j
                } else {
                    0.0
                }
            })
            .collect();
        Ok((j, grad))
    }
    fn gradient_evaluations(&self) -> usize {
        if self.post.is_some() {
            2 * self.params.len()
        } else {
            0
        }
    }
}

/// Relative step of the central differences that give the rig-test gradient of a vehicle
/// with non-linear corner keys ([`Vehicle::has_nonlinear_keys`]), for which there are no
/// sensitivity equations. The rig-mode simulation is smooth in its parameters to rounding
/// (the fixed-step integrator has no step control to make it rough), apart from the kinks of
/// bump-stop contact and the asymmetric damper, so a small step is accurate: truncation about
/// `h²`, rounding about `1e-16 / h`, both near 1e-10 relative.
pub const NONLINEAR_GRADIENT_STEP: f64 = 1e-6;

/// Rig-mode design evaluation: the comfort index at the sensor and the suspension deflection
/// at every corner (body point over the corner minus spindle displacement) of the rig-mode
/// model driven by the excitation. The rig prescribes the spindles, so there are no tire
/// loads: the road-holding constraint needs the terrain path ([`TerrainDesign`]).
#[derive(Debug, Clone)]
pub struct RigDesign {
    index: ComfortIndex,
    raw: Vec<Vec<f64>>,
    weighting: DiscreteFilter,
    corners: Vec<String>,
}

impl RigDesign {
    /// Prepares the evaluation (see [`ComfortIndex::new`]).
    pub fn new(
        vehicle: &Vehicle,
        params: &[ParamId],
        sensor: &str,
        excitation: &Excitation,
    ) -> Result<Self, SensitivityError> {
        let index = ComfortIndex::new(vehicle, params, sensor, excitation)?;
        Ok(Self {
            index,
            raw: excitation.u.clone(),
            weighting: Weighting::Wk.discretize(excitation.dt)?,
            corners: vehicle.corners().iter().map(|c| c.name.clone()).collect(),
        })
    }

    /// The comfort index of the same vehicle and excitation.
    pub fn comfort_index(&self) -> &ComfortIndex {
        &self.index
    }
}

/// Deflections `z_body(corner) − u_corner` from the body motion at the CG: per corner the
/// peak |deflection|, the r.m.s. deflection and the signed record, m. Both are deviations
/// from the static equilibrium under zero spindle displacement, so a static offset of the
/// spindles that the body follows rigidly (level, pitch or roll; the rig run starts at
/// equilibrium under its first sample) leaves the deflection unchanged, while a warp is a
/// real static deflection; it used to subtract the first sample from u but not from the
/// body, which shifted every deflection by that offset.
type Deflections = (Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

fn deflections(
    v: &Vehicle,
    u: &[Vec<f64>],
    bounce: &[f64],
    pitch: &[f64],
    roll: &[f64],
) -> Deflections {
    let b = v.body();
    let mut peak = Vec::with_capacity(u.len());
    let mut rms = Vec::with_capacity(u.len());
    let mut records = Vec::with_capacity(u.len());
    for (c, uc) in v.corners().iter().zip(u) {
        let (lx, ly) = (c.x - b.cg_x, c.y - b.cg_y);
        let rec: Vec<f64> = uc
            .iter()
            .zip(bounce.iter().zip(pitch.iter().zip(roll)))
            .map(|(uk, (bk, (pk, rk)))| bk - lx * pk + ly * rk - uk)
            .collect();
        peak.push(rec.iter().fold(0.0_f64, |a, d| a.max(d.abs())));
        rms.push((rec.iter().map(|d| d * d).sum::<f64>() / rec.len().max(1) as f64).sqrt());
        records.push(rec);
    }
    (peak, rms, records)
}

impl super::design::DesignModel for RigDesign {
    fn names(&self) -> &[String] {
        self.index.names()
    }
    fn corners(&self) -> &[String] {
        &self.corners
    }
    fn respond(&self, p: &[f64]) -> Result<super::design::DesignResponse, SensitivityError> {
        let v = self.index.vehicle_at(p)?;
        let ch = [
            Channel::Bounce,
            Channel::Pitch,
            Channel::Roll,
            self.index.sensor,
        ];
        let out = self.index.simulate_raw(&v, p, &ch)?;
        let (bounce, pitch, roll, az) = match out.as_slice() {
            [b, pi, r, a] => (b, pi, r, a),
            _ => {
                return Err(SensitivityError::Invalid(
                    "the model returned an unexpected number of channels".into(),
                ))
            }
        };
        let aw = self.weighting.apply(az)?;
        let (travel_peak, travel_rms, travel_samples) =
            deflections(&v, &self.raw, bounce, pitch, roll);
        Ok(super::design::DesignResponse {
            index: mean_square(&aw).sqrt(),
            travel_peak,
            travel_rms,
            tire_load_ratio: Vec::new(),
            travel_samples,
        })
    }
}

/// The sensitivity study of a vehicle's comfort index at `sensor` under `excitation`, for
/// `params` over their ranges ([`ComfortIndex::ranges`]).
pub fn vehicle_study(
    vehicle: &Vehicle,
    params: &[ParamId],
    sensor: &str,
    excitation: &Excitation,
    settings: &super::study::StudySettings,
    progress: &dyn super::Progress,
) -> Result<super::study::StudyReport, SensitivityError> {
    let index = ComfortIndex::new(vehicle, params, sensor, excitation)?;
    let mut report = super::study::run_study(
        &index,
        &index.nominal(),
        &index.ranges()?,
        sensor,
        settings,
        progress,
    )?;
    report.rate_factor = vehicle.has_nonlinear_keys().then(|| index.rate_factor());
    Ok(report)
}

/// The result of [`design_study`] (`optimize.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DesignStudy {
    /// The sensor of the comfort index.
    pub sensor: String,
    /// The travel measure constrained.
    pub travel_measure: crate::sensitivity::design::TravelMeasure,
    /// The travel limit used, m.
    pub travel_limit: f64,
    /// The road-holding limit (r.m.s. dynamic / static tire load); not applied in rig mode.
    pub tire_load_fraction: f64,
    /// Whether tire loads were constrained (terrain path) or not (rig mode).
    pub road_holding_constrained: bool,
    /// The nominal design's largest travel measure, m.
    pub nominal_travel: f64,
    /// The optimisation (of the best start).
    pub result: crate::sensitivity::design::DesignResult,
    /// Which start gave `result` (0: the nominal design; see
    /// [`crate::sensitivity::design::optimize_from_starts`]).
    pub best_start: usize,
    /// Every start's outcome (one, the nominal design, unless more were asked for).
    pub starts: Vec<crate::sensitivity::design::StartOutcome>,
    /// Names of the active constraints at the optimum.
    pub active_constraints: Vec<String>,
    /// The comfort–travel trade-off.
    pub pareto: Vec<crate::sensitivity::design::ParetoPoint>,
    /// The vehicle file with the optimum applied (TOML).
    #[serde(skip)]
    pub optimized_vehicle: String,
}

/// Where a design is evaluated.
#[derive(Debug, Clone, Copy)]
pub enum DesignSource<'a> {
    /// Rig mode on a spindle excitation: working-space constraint only.
    Rig(&'a Excitation),
    /// The terrain path over a profile: working space and road holding.
    Terrain {
        /// The profile.
        profile: &'a Profile,
        /// Speed and rate of the traverse.
        settings: &'a TerrainSettings,
    },
}

/// Comfort-optimal design of `params` within their ranges ([`ComfortIndex::ranges`]; on the
/// terrain path [`TerrainDesign::ranges`]) on `source` (rig mode: travel only; terrain path:
/// travel and tire loads), the travel limit defaulting (NaN) to the
/// nominal design's travel; plus the Pareto front over `pareto_points` travel limits from
/// 60 % to 140 % of it.
#[allow(clippy::too_many_arguments)]
pub fn design_study(
    vehicle: &Vehicle,
    params: &[ParamId],
    sensor: &str,
    source: DesignSource<'_>,
    limits: &crate::sensitivity::design::DesignLimits,
    pareto_points: usize,
    settings: &crate::sensitivity::design::SqpSettings,
    starts: &crate::sensitivity::design::StartSettings,
    progress: &dyn super::Progress,
) -> Result<DesignStudy, SensitivityError> {
    match source {
        DesignSource::Rig(excitation) => {
            let model = RigDesign::new(vehicle, params, sensor, excitation)?;
            run_design(
                &model,
                model.comfort_index(),
                model.comfort_index().ranges()?,
                sensor,
                limits,
                pareto_points,
                settings,
                starts,
                progress,
            )
        }
        DesignSource::Terrain {
            profile,
            settings: ts,
        } => {
            let model = TerrainDesign::new(vehicle, params, sensor, profile, ts)?;
            run_design(
                &model,
                model.comfort_index(),
                model.ranges()?,
                sensor,
                limits,
                pareto_points,
                settings,
                starts,
                progress,
            )
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run_design<M: crate::sensitivity::design::DesignModel>(
    model: &M,
    index: &ComfortIndex,
    bounds: Bounds,
    sensor: &str,
    limits: &crate::sensitivity::design::DesignLimits,
    pareto_points: usize,
    settings: &crate::sensitivity::design::SqpSettings,
    starts: &crate::sensitivity::design::StartSettings,
    progress: &dyn super::Progress,
) -> Result<DesignStudy, SensitivityError> {
    use crate::sensitivity::design::{optimize_from_starts, pareto_front, TravelMeasure};
    let p0 = index.nominal();
    let r0 = model.respond(&p0)?;
    let travel0 = match limits.measure {
        TravelMeasure::Peak => &r0.travel_peak,
        TravelMeasure::Rms => &r0.travel_rms,
    }
    .iter()
    .fold(0.0_f64, |a, &b| a.max(b));
    let travel = if limits.travel.is_nan() {
        travel0
    } else {
        limits.travel
    };
    let lim = crate::sensitivity::design::DesignLimits { travel, ..*limits };
    let multi = optimize_from_starts(model, &p0, &bounds, &lim, settings, starts, progress)?;
    let result = multi.result;
    let pareto = if pareto_points >= 2 {
        let t: Vec<f64> = (0..pareto_points)
            .map(|k| travel * (0.6 + 0.8 * k as f64 / (pareto_points - 1) as f64))
            .collect();
        pareto_front(
            model,
            &result.optimum(),
            &bounds,
            &lim,
            &t,
            settings,
            progress,
        )?
    } else {
        Vec::new()
    };
    let optimized_vehicle = index.vehicle_at(&result.optimum())?.to_toml();
    Ok(DesignStudy {
        sensor: sensor.into(),
        travel_measure: limits.measure,
        travel_limit: travel,
        tire_load_fraction: limits.tire_load_fraction,
        road_holding_constrained: !r0.tire_load_ratio.is_empty(),
        nominal_travel: travel0,
        active_constraints: result
            .constraints
            .iter()
            .filter(|c| c.active)
            .map(|c| c.name.clone())
            .collect(),
        result,
        best_start: multi.best,
        starts: multi.starts,
        pareto,
        optimized_vehicle,
    })
}

/// The spindle excitation of the terrain path: the vehicle driven over `profile`
/// (`roadsim terrain`), its spindle displacements `u_<corner>` as the rig's control signal.
pub fn terrain_excitation(
    vehicle: &Vehicle,
    profile: &Profile,
    settings: &TerrainSettings,
) -> Result<Excitation, SensitivityError> {
    vehicle
        .check_terrain_keys()
        .map_err(|e| SensitivityError::Invalid(e.to_string()))?;
    let terr = |e: crate::vehicle::terrain::TerrainError| SensitivityError::Invalid(e.to_string());
    let rec = TerrainModel::new(vehicle.file())
        .map_err(terr)?
        .traverse(profile, settings)
        .map_err(terr)?;
    Ok(Excitation {
        dt: 1.0 / settings.rate,
        u: rec.u,
    })
}

/// An ISO 8608 road profile of class `class` (`"A"` … `"H"`), `length` m long, sampled
/// every `dx` m, independent tracks, seeded.
pub fn iso8608_profile(
    class: &str,
    length: f64,
    dx: f64,
    seed: u64,
) -> Result<Profile, SensitivityError> {
    let terr = |e: crate::vehicle::terrain::TerrainError| SensitivityError::Invalid(e.to_string());
    let c = RoadClass::parse(class).map_err(terr)?;
    road::generate(&RoadSettings::new(c, length, dx, seed)).map_err(terr)
}

/// Relative step of the terrain path's central-difference gradient ([`TerrainDesign`])
/// before [`TerrainDesign::calibrate_step`] sizes it for the road and vehicle at hand.
///
/// The fixed-step traverse moves J in steps of about 1e-5 relative as a parameter changes
/// (each touchdown's damping-force jump falls between different sub-steps), so a difference
/// over a relative step h carries an elasticity error of about 1e-5 / h: 5 % at h = 1e-3 on
/// the Belgian block, 0.5 % here. The truncation error of a central difference, O(h²), is
/// about 2e-4 of the elasticity at this step on the smooth reference road of the tests.
pub const TERRAIN_GRADIENT_STEP: f64 = 1e-2;

/// Relative spacing of [`TerrainDesign::calibrate_step`]'s noise points: wide enough that
/// the diagonal's points straddle touchdowns (the roughness is a sum of sparse jumps, and at
/// 1e-5 the finer points could miss them all and pass for smooth), still far too narrow for
/// J's smooth variation to show in the fourth differences.
const ROAD_NOISE_SPACING: f64 = 1e-4;

/// Smallest and largest gradient step [`TerrainDesign::calibrate_step`] picks (relative).
const ROAD_STEP_RANGE: (f64, f64) = (1e-5, 5e-2);

/// The terrain path as a design model and as a comfort index: for each parameter vector the
/// vehicle is driven over the profile (tire and unsprung dynamics included, so tire,
/// unsprung and body parameters all change the spindle motion); the comfort index comes from
/// the rig-mode model driven by the resulting spindle motion (the paper's terrain → spindle
/// → rig chain; the body sees only the spindles), the travel from body and spindle motion,
/// and the road holding from the tire contact forces: r.m.s. of (force − static load) over
/// the static load.
///
/// As an [`Index`], J(p) is that chain's a_w, the index of a road test. (The fixed-spindle
/// index of a rig test on the nominal traverse's spindle motion is a [`ComfortIndex`] on
/// [`terrain_excitation`].) Its gradient is by central differences with relative step
/// [`TerrainDesign::step`] ([`TERRAIN_GRADIENT_STEP`] until [`TerrainDesign::calibrate_step`]
/// or [`TerrainDesign::set_step`] changes it): the traverse's tires lift off, a non-smooth
/// non-linearity that forward sensitivities would not follow.
#[derive(Debug, Clone)]
pub struct TerrainDesign {
    index: ComfortIndex,
    profile: Profile,
    settings: TerrainSettings,
    weighting: DiscreteFilter,
    corners: Vec<String>,
    /// Relative step of the gradient's central differences.
    step: f64,
}

/// One evaluation of the terrain chain.
struct TerrainRun {
    vehicle: Vehicle,
    record: crate::vehicle::terrain::SpindleRecord,
    statics: Vec<f64>,
    /// a_w of the sensor, m/s².
    index: f64,
}

impl TerrainDesign {
    /// Prepares the evaluation; the wrapped [`ComfortIndex`] (names, nominal values, ranges)
    /// is the fixed-spindle index on the nominal traverse.
    pub fn new(
        vehicle: &Vehicle,
        params: &[ParamId],
        sensor: &str,
        profile: &Profile,
        settings: &TerrainSettings,
    ) -> Result<Self, SensitivityError> {
        let excitation = terrain_excitation(vehicle, profile, settings)?;
        let index = ComfortIndex::new(vehicle, params, sensor, &excitation)?;
        Ok(Self {
            index,
            profile: profile.clone(),
            settings: *settings,
            weighting: Weighting::Wk.discretize(excitation.dt)?,
            corners: vehicle.corners().iter().map(|c| c.name.clone()).collect(),
            step: TERRAIN_GRADIENT_STEP,
        })
    }

    /// Traverses one [`TerrainDesign::calibrate_step`] runs: J at the nominal point and at
    /// the noise estimate's points.
    pub const CALIBRATION_RUNS: usize = 2 * super::noise::NOISE_POINTS + 1;

    /// The relative step of the gradient's central differences.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// Sets the relative gradient step (positive, at most 0.5).
    pub fn set_step(&mut self, step: f64) -> Result<(), SensitivityError> {
        if !(step.is_finite() && step > 0.0 && step <= 0.5) {
            return Err(SensitivityError::Invalid(format!(
                "road-test gradient step must be in (0, 0.5], got {step}"
            )));
        }
        self.step = step;
        Ok(())
    }

    /// Sizes the gradient step for this road and vehicle from the noise of J at the nominal
    /// point, and returns that relative noise: J at 15 points along a diagonal (every
    /// parameter moved by ±k·1e-4 of its value, k = 1…15, alternating
    /// signs, and the same at 4× the spacing), the Moré & Wild difference-table estimate on
    /// J/J₀ (`sensitivity::noise`), and the step `(3ε)^⅓` that balances noise against
    /// truncation, kept within 1e-5 … 5e-2. A road that lifts no tire gives ε at rounding
    /// level and the step 1e-5; the Belgian block's touchdowns give ε ≈ 3e-6 … 5e-6 and a
    /// step ≈ 0.02. Costs [`TerrainDesign::CALIBRATION_RUNS`] traverses, run in parallel.
    pub fn calibrate_step(&mut self) -> Result<f64, SensitivityError> {
        use super::noise::{central_step, multiples, noise_level};
        use rayon::prelude::*;
        let p0 = self.index.nominal();
        let j0 = self.evaluate(&p0)?;
        let rest: Vec<f64> = multiples()
            .par_iter()
            .map(|&k| {
                let p: Vec<f64> = p0
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| {
                        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                        let scale = if v == 0.0 { 1.0 } else { v.abs() };
                        v + sign * ROAD_NOISE_SPACING * k * scale
                    })
                    .collect();
                Ok(self.evaluate(&p)? / j0)
            })
            .collect::<Result<_, SensitivityError>>()?;
        let noise = noise_level(1.0, &rest);
        let (lo, hi) = ROAD_STEP_RANGE;
        self.step = central_step(noise.max(f64::EPSILON), lo, hi);
        Ok(noise)
    }

    /// The fixed-spindle comfort index (rig mode on the nominal traverse's spindle motion).
    pub fn comfort_index(&self) -> &ComfortIndex {
        &self.index
    }

    /// The sweep / sampling ranges of the road test: the [`ComfortIndex::ranges`], each end
    /// at which the wheels cannot carry the body (a static tire load would have to be
    /// negative even with a wheel hanging, e.g. `body.cg_x` well beyond an axle; see
    /// [`crate::vehicle::tire::static_ground_loads`]) moved in to 95 % of the way from the
    /// nominal value to that feasibility boundary (found by bisection, the other parameters
    /// nominal).
    pub fn ranges(&self) -> Result<Bounds, SensitivityError> {
        let mut b = self.index.ranges()?;
        let p0 = self.index.nominal();
        let feasible = |i: usize, x: f64| {
            let mut p = p0.clone();
            p[i] = x;
            self.index
                .vehicle_at(&p)
                .is_ok_and(|v| TerrainModel::new(v.file()).is_ok())
        };
        for (i, (lo, hi)) in b.lo.iter_mut().zip(b.hi.iter_mut()).enumerate() {
            for end in [lo, hi] {
                if feasible(i, *end) {
                    continue;
                }
                // Invariant: `inside` feasible, `outside` not.
                let (mut inside, mut outside) = (p0[i], *end);
                for _ in 0..60 {
                    let mid = 0.5 * (inside + outside);
                    if feasible(i, mid) {
                        inside = mid;
                    } else {
                        outside = mid;
                    }
                }
                *end = p0[i] + 0.95 * (inside - p0[i]);
            }
        }
        Bounds::new(self.index.names(), b.lo, b.hi)
    }

    /// The traverse and the sensor's a_w at `p`.
    fn run(&self, p: &[f64]) -> Result<TerrainRun, SensitivityError> {
        let vehicle = self.index.vehicle_at(p)?;
        let at = || describe(self.index.names(), p);
        let terr = |e: crate::vehicle::terrain::TerrainError| SensitivityError::Evaluation {
            at: at(),
            msg: e.to_string(),
        };
        let tm = TerrainModel::new(vehicle.file()).map_err(terr)?;
        let statics: Vec<f64> = tm.tires().map(|t| t.static_force).collect();
        let record = tm.traverse(&self.profile, &self.settings).map_err(terr)?;
        let u: Vec<&[f64]> = record.u.iter().map(Vec::as_slice).collect();
        let mut az =
            model::simulate(&vehicle, self.index.dt, &u, &[self.index.sensor]).map_err(|e| {
                SensitivityError::Evaluation {
                    at: at(),
                    msg: e.to_string(),
                }
            })?;
        let aw = self.weighting.apply(&az.pop().unwrap_or_default())?;
        Ok(TerrainRun {
            vehicle,
            record,
            statics,
            index: mean_square(&aw).sqrt(),
        })
    }
}

impl Index for TerrainDesign {
    fn names(&self) -> &[String] {
        self.index.names()
    }
    fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
        Ok(self.run(p)?.index)
    }
}

impl IndexWithGradient for TerrainDesign {
    /// `(J, ∂J/∂p)`, the gradient by central differences with relative step
    /// [`TerrainDesign::step`] (2d traverses, in parallel).
    fn evaluate_with_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>), SensitivityError> {
        let j = self.evaluate(p)?;
        let g = super::local::central_differences(self, p, self.step)?;
        Ok((j, g))
    }
    fn gradient_evaluations(&self) -> usize {
        2 * self.index.names().len()
    }
}

impl super::design::DesignModel for TerrainDesign {
    fn names(&self) -> &[String] {
        self.index.names()
    }
    fn corners(&self) -> &[String] {
        &self.corners
    }
    fn respond(&self, p: &[f64]) -> Result<super::design::DesignResponse, SensitivityError> {
        let TerrainRun {
            vehicle: v,
            record: rec,
            statics,
            index,
        } = self.run(p)?;
        let (travel_peak, travel_rms, travel_samples) =
            deflections(&v, &rec.u, &rec.bounce, &rec.pitch, &rec.roll);
        let tire_load_ratio = rec
            .tire_force
            .iter()
            .zip(&statics)
            .map(|(f, &s)| {
                let ms = f.iter().map(|x| (x - s).powi(2)).sum::<f64>() / f.len().max(1) as f64;
                ms.sqrt() / s
            })
            .collect();
        Ok(super::design::DesignResponse {
            index,
            travel_peak,
            travel_rms,
            tire_load_ratio,
            travel_samples,
        })
    }
}

/// The sensitivity study of the terrain path ([`TerrainDesign`] as the index): every
/// evaluation drives the vehicle over `profile` again, so tire and unsprung parameters, and
/// the body's feedback on the spindle motion, are in J. Nominal values as [`vehicle_study`],
/// ranges from [`TerrainDesign::ranges`]. The gradient step is `step` (relative) or, when
/// `None`, sized by [`TerrainDesign::calibrate_step`]; the check differences
/// (`elasticity_fd`) use half of it instead of `settings.fd_step` (a step below the
/// traverse's roughness would only show noise). The report carries the step and, when
/// calibrated, the noise estimate; its evaluations include the calibration's.
#[allow(clippy::too_many_arguments)]
pub fn terrain_study(
    vehicle: &Vehicle,
    params: &[ParamId],
    sensor: &str,
    profile: &Profile,
    terrain: &TerrainSettings,
    settings: &super::study::StudySettings,
    step: Option<f64>,
    progress: &dyn super::Progress,
) -> Result<super::study::StudyReport, SensitivityError> {
    let mut design = TerrainDesign::new(vehicle, params, sensor, profile, terrain)?;
    let noise = match step {
        Some(h) => {
            design.set_step(h)?;
            None
        }
        None => Some(design.calibrate_step()?),
    };
    let settings = super::study::StudySettings {
        fd_step: design.step() / 2.0,
        ..settings.clone()
    };
    let mut report = super::study::run_study(
        &design,
        &design.comfort_index().nominal(),
        &design.ranges()?,
        sensor,
        &settings,
        progress,
    )?;
    if noise.is_some() {
        report.evaluations += TerrainDesign::CALIBRATION_RUNS;
    }
    report.gradient_step = Some(design.step());
    report.index_noise = noise;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensitivity::local::{
        acceptable_interval, central_differences, elasticities, sweeps,
    };
    use crate::sensitivity::NoProgress;
    use std::f64::consts::PI;
    use std::path::Path;

    fn m151() -> Vehicle {
        Vehicle::from_toml(
            include_str!("../../fixtures/m151.toml"),
            Path::new("fixtures/m151.toml"),
        )
        .unwrap()
    }

    fn excitation(fs: f64, seconds: f64) -> Excitation {
        let n = (fs * seconds) as usize;
        let track = |t: f64, side: f64| -> f64 {
            [
                (1.1, 0.012),
                (2.3, 0.006),
                (4.7, 0.003),
                (9.0, 0.0012),
                (17.0, 0.0005),
            ]
            .iter()
            .enumerate()
            .map(|(i, (f, a))| a * (2.0 * PI * f * t + side * (1.0 + i as f64)).sin())
            .sum()
        };
        let lag = 2.159 / 10.0;
        let col = |side: f64, lag: f64| -> Vec<f64> {
            (0..n).map(|k| track(k as f64 / fs - lag, side)).collect()
        };
        Excitation {
            dt: 1.0 / fs,
            u: vec![col(0.0, 0.0), col(0.7, 0.0), col(0.0, lag), col(0.7, lag)],
        }
    }

    /// A half-infinite `[fit.bounds]` keeps its finite end (helper h31: `[5000, inf]` was
    /// swept over ± 50 %, the 5000 dropped without a word); the infinite end stays at ± 50 %.
    /// (The more specific name wins over the fixture's `corner.*.spring` bounds.)
    #[test]
    fn a_half_infinite_bound_keeps_its_finite_end() {
        let text = include_str!("../../fixtures/m151.toml").to_string()
            + "\"corner.fl.spring\" = [5000.0, inf]\n\"corner.fr.spring\" = [-inf, 40000.0]\n";
        let v = Vehicle::from_toml(&text, Path::new("half.toml")).unwrap();
        let names = ["corner.fl.spring", "corner.fr.spring", "corner.rl.spring"];
        let params: Vec<ParamId> = names.iter().map(|n| v.param(n).unwrap()).collect();
        let index = ComfortIndex::new(&v, &params, "seat", &excitation(200.0, 2.0)).unwrap();
        let b = index.ranges().unwrap();
        let k: Vec<f64> = params.iter().map(|&p| v.get(p)).collect();
        assert_eq!((b.lo[0], b.hi[0]), (5000.0, 1.5 * k[0]));
        // −inf for a rate is cut to its open end 0 (`Vehicle::bounds`), then 95 % of the way.
        assert_eq!((b.lo[1], b.hi[1]), (k[1] + 0.95 * (0.0 - k[1]), 40000.0));
        // The fixture's finite glob bounds, [5000, 200000].
        assert_eq!((b.lo[2], b.hi[2]), (5000.0, 200000.0));
    }

    fn index() -> ComfortIndex {
        let v = m151();
        let params: Vec<ParamId> = v
            .fit()
            .unwrap()
            .free
            .iter()
            .flat_map(|p| v.expand(p, "test").unwrap())
            .collect();
        ComfortIndex::new(&v, &params, "seat", &excitation(200.0, 12.0)).unwrap()
    }

    /// Elasticities from the model's forward sensitivities against central differences of J.
    #[test]
    fn elasticities_match_central_differences() {
        let idx = index();
        let p0 = idx.nominal();
        let (j0, g, e) = elasticities(&idx, &p0).unwrap();
        let fd = central_differences(&idx, &p0, 1e-5).unwrap();
        for i in 0..p0.len() {
            let efd = fd[i] * p0[i] / j0;
            assert!(
                (e[i] - efd).abs() < 1e-4 * (1.0 + e[i].abs()),
                "{}: {} vs {} (gradient {})",
                idx.names()[i],
                e[i],
                efd,
                g[i]
            );
        }
    }

    /// Prefiltering the excitation (W commutes with the linear model) gives the same J as
    /// weighting the simulated acceleration.
    #[test]
    fn prefiltered_index_equals_weighted_response() {
        let idx = index();
        let p0 = idx.nominal();
        let a = idx.acceleration(&p0).unwrap();
        let aw = Weighting::Wk
            .discretize(idx.dt())
            .unwrap()
            .apply(&a)
            .unwrap();
        let direct = mean_square(&aw).sqrt();
        let j = idx.evaluate(&p0).unwrap();
        assert!((j / direct - 1.0).abs() < 1e-3, "{j} vs {direct}");
    }

    /// The ends of the acceptable interval against a direct evaluation at (and just beyond)
    /// each end.
    #[test]
    fn acceptable_interval_ends_hold_under_direct_evaluation() {
        let idx = index();
        let p0 = idx.nominal();
        let ranges = idx.ranges().unwrap();
        let sw = sweeps(&idx, &p0, &ranges, 11, &NoProgress).unwrap();
        let j0 = idx.evaluate(&p0).unwrap();
        let limit = 1.05 * j0;
        let mut checked = 0;
        for i in 0..p0.len() {
            let Some([lo, hi]) = acceptable_interval(&idx, &p0, i, &sw[i], limit, 1e-3).unwrap()
            else {
                continue;
            };
            assert!(lo <= p0[i] && p0[i] <= hi);
            for (end, outward, bound) in [(lo, -1.0, ranges.lo[i]), (hi, 1.0, ranges.hi[i])] {
                let mut p = p0.clone();
                p[i] = end;
                assert!(
                    idx.evaluate(&p).unwrap() <= limit,
                    "{} at {end}",
                    idx.names()[i]
                );
                if end != bound {
                    // Just beyond the end (0.1 % of the nominal value) J exceeds the limit.
                    p[i] = end + outward * 1e-3 * p0[i].abs();
                    assert!(
                        idx.evaluate(&p).unwrap() > limit,
                        "{} beyond {end}",
                        idx.names()[i]
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked >= 2, "only {checked} interior ends");
    }

    /// The road-test step follows the road: over the Belgian block, whose wheels lift and
    /// land, J is rough at the 1e-6 level (measured 2.7e-6 for these parameters; the design
    /// SQP's own estimate over other parameters is 4.5e-6) and the step comes out at 0.02,
    /// the order that a 41-point sweep had suggested by hand; a smooth road is in
    /// `tests/comfort.rs` (noise at rounding, step 1e-5). Steps outside (0, 0.5] are refused.
    #[test]
    fn road_step_is_sized_from_the_noise_of_the_index() {
        let v = m151();
        let params: Vec<ParamId> = [
            "corner.fl.tire_stiffness",
            "corner.rl.unsprung_mass",
            "body.mass",
        ]
        .iter()
        .map(|n| v.param(n).unwrap())
        .collect();
        let table = crate::io::read_table_with(
            Path::new("fixtures/belgian_block.csv"),
            &["x"],
            Profile::COLUMNS,
        )
        .unwrap();
        let profile = Profile::from_table(&table).unwrap();
        let settings = TerrainSettings::new(10.0, 200.0).unwrap();
        let mut d = TerrainDesign::new(&v, &params, "seat", &profile, &settings).unwrap();
        assert_eq!(d.step(), TERRAIN_GRADIENT_STEP);
        let noise = d.calibrate_step().unwrap();
        assert!((5e-7..2e-5).contains(&noise), "noise {noise}");
        let h = (3.0 * noise).cbrt();
        assert_eq!(d.step(), h);
        assert!((1e-2..4e-2).contains(&h), "step {h}");
        // What the step is for: differences at h and h/2 agree to the few thousandths that
        // this road allows, and smaller steps, where the roughness dominates, do worse.
        let p0 = d.comfort_index().nominal();
        let j0 = d.evaluate(&p0).unwrap();
        let spread = |h: f64| {
            let a = central_differences(&d, &p0, h).unwrap();
            let b = central_differences(&d, &p0, h / 2.0).unwrap();
            a.iter()
                .zip(&b)
                .zip(&p0)
                .map(|((a, b), p)| ((a - b) * p / j0).abs())
                .fold(0.0, f64::max)
        };
        // Measured: 0.0032 at h, and over 1e-3 … 5e-3 from 0.0035 to 0.015 (the spread is
        // itself rough, so the smaller steps are compared by their worst).
        let at_h = spread(h);
        let smaller = [4.0, 8.0, 16.0].map(|k| spread(h / k));
        assert!(at_h < 5e-3, "elasticity spread {at_h} at h = {h}");
        assert!(
            smaller.iter().any(|&s| s > 2.0 * at_h),
            "spread {at_h} at h vs {smaller:?} at h/4, h/8, h/16"
        );
        for bad in [0.0, -1e-3, 0.6, f64::NAN] {
            assert!(d.set_step(bad).is_err(), "{bad}");
        }
        d.set_step(2e-2).unwrap();
        assert_eq!(d.step(), 2e-2);
    }

    /// Road-test ranges stop where a tire would have to pull: `body.cg_x` in [−3, 1] m
    /// (through both axles) is clipped to 95 % of the way to the CG positions where the rear
    /// (resp. front) tires carry nothing — a rear sprung load per corner of
    /// `−W cg_x / (2 L)` against the rear unsprung weight gives `cg_x = 2 L m_u,r / m`, and
    /// likewise `x_r − 2 L m_u,f / m` behind — while a range inside them is kept.
    #[test]
    fn terrain_ranges_stop_where_the_tires_would_pull() {
        let mut f = m151().file().clone();
        let bounds = f.fit.as_mut().unwrap();
        bounds.free = vec!["body.cg_x".into(), "body.iyy".into()];
        bounds.bounds.insert("body.cg_x".into(), [-3.0, 1.0]);
        let v = Vehicle::new(f, Path::new("m151-wide.toml")).unwrap();
        let params = vec![v.param("body.cg_x").unwrap(), v.param("body.iyy").unwrap()];
        let x: Vec<f64> = (0..401).map(|i| i as f64 * 0.05).collect();
        let profile = Profile::both("flat.csv", x.clone(), vec![0.0; x.len()]).unwrap();
        let settings = TerrainSettings::new(10.0, 200.0).unwrap();
        let d = TerrainDesign::new(&v, &params, "seat", &profile, &settings).unwrap();
        let r = d.ranges().unwrap();
        let (l, m, x0) = (2.159, 1050.0, -1.02);
        let hi = x0 + 0.95 * (2.0 * l * 60.0 / m - x0);
        let lo = x0 + 0.95 * (-l - 2.0 * l * 55.0 / m - x0);
        assert!((r.hi[0] - hi).abs() < 1e-9, "{} vs {hi}", r.hi[0]);
        assert!((r.lo[0] - lo).abs() < 1e-9, "{} vs {lo}", r.lo[0]);
        assert_eq!((r.lo[1], r.hi[1]), (200.0, 8000.0));
    }

    /// A rate bounded from 0 (where it is invalid) is swept from 95 % of the way from its
    /// nominal value to 0, and the sweep evaluates there (it failed at 0 before).
    #[test]
    fn a_range_from_zero_starts_inside_the_valid_values() {
        let mut f = m151().file().clone();
        let fit = f.fit.as_mut().unwrap();
        fit.free = vec!["corner.fl.damper".into(), "body.iyy".into()];
        fit.bounds.insert("corner.*.damper".into(), [0.0, 20000.0]);
        fit.bounds.insert("body.iyy".into(), [-5.0, 8000.0]);
        let v = Vehicle::new(f, Path::new("m151-zero.toml")).unwrap();
        let params = vec![
            v.param("corner.fl.damper").unwrap(),
            v.param("body.iyy").unwrap(),
        ];
        let (c0, i0) = (v.get(params[0]), v.get(params[1]));
        let idx = ComfortIndex::new(&v, &params, "seat", &excitation(200.0, 4.0)).unwrap();
        let r = idx.ranges().unwrap();
        assert!(
            (r.lo[0] - 0.05 * c0).abs() < 1e-9 * c0,
            "{} vs {}",
            r.lo[0],
            0.05 * c0
        );
        assert!(
            (r.lo[1] - 0.05 * i0).abs() < 1e-9 * i0,
            "{} vs {}",
            r.lo[1],
            0.05 * i0
        );
        assert_eq!((r.hi[0], r.hi[1]), (20000.0, 8000.0));
        let sw = sweeps(&idx, &idx.nominal(), &r, 5, &NoProgress).unwrap();
        assert!(sw
            .iter()
            .all(|s| s.values[0] > 0.0 && s.index.iter().all(|j| j.is_finite() && *j > 0.0)));
    }
}
