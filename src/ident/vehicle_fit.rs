//! The vehicle fit as a [`LeastSquaresProblem`]: residuals are every measured response
//! channel of every experiment, weighted by that channel's noise level, and the Jacobian comes
//! from the ride model's forward sensitivities ([`crate::vehicle::model::Simulator`]).
//!
//! Residual of channel `c`, sample `k` of experiment `e`: `r = (ŷ − y) / σ_{e,c}`, with `σ`
//! the channel's weight scale — by default ([`Weighting::Rms`]) the r.m.s. of the measured
//! channel about its mean, so that channels in different units (m, rad, m/s²) count alike;
//! with [`Weighting::Noise`] a noise level estimated from the residual of a previous fit
//! (iterated, see [`super::study`]). Several experiments (data files) share one cost.
//!
//! The parameters are the independent free parameters of a [`FreeSet`]: tied followers move
//! with their leader (the Jacobian column is the group's sensitivity); everything else stays
//! fixed at the file's values.

use std::sync::Mutex;

use crate::vehicle::model::{Channel, Simulator};
use crate::vehicle::params::FreeSet;
use crate::vehicle::Vehicle;

use super::problem::{JacobianSink, LeastSquaresProblem};
use super::IdentError;

/// How channels are weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Weighting {
    /// `σ` = r.m.s. of the measured channel about its mean.
    #[default]
    Rms,
    /// `σ` = the channel's noise level, estimated by its r.m.s. residual: after a first,
    /// r.m.s.-weighted fit the problem is refitted with these weights, and the levels
    /// re-estimated, until they change by less than 0.1 % (iterated feasible generalized
    /// least squares — the efficient estimator, with calibrated error bars, when channels
    /// have different noise-to-signal ratios).
    Noise,
}

/// One experiment: the spindle inputs and the measured response channels of one data file.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Label for reports and errors (normally the file path).
    pub label: String,
    /// Sample interval, s.
    pub dt: f64,
    /// Spindle displacement per corner (vehicle order), m.
    pub u: Vec<Vec<f64>>,
    /// Measured channels.
    pub channels: Vec<Channel>,
    /// Measured values, parallel to `channels` (units of the channel).
    pub measured: Vec<Vec<f64>>,
}

impl Experiment {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.u.first().map_or(0, Vec::len)
    }
    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The r.m.s. of each measured channel about its mean.
    pub fn channel_rms(&self) -> Vec<f64> {
        self.measured
            .iter()
            .map(|y| {
                let n = y.len().max(1) as f64;
                let m = y.iter().sum::<f64>() / n;
                let rms = (y.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n).sqrt();
                // A channel constant to rounding (e.g. 0.001 in every row, whose r.m.s. about
                // the mean is ~1e-19) is constant: 0, which the fit rejects by name.
                let size = y.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
                if rms <= 1e-12 * size {
                    0.0
                } else {
                    rms
                }
            })
            .collect()
    }
}

struct Workspace {
    sim: Simulator,
    outputs: Vec<f64>,
}

/// The vehicle fit problem (see the module documentation).
pub struct VehicleFitProblem {
    base: Vehicle,
    free: FreeSet,
    experiments: Vec<Experiment>,
    /// 1/σ per experiment and channel.
    inv_sigma: Vec<Vec<f64>>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    scale: Vec<f64>,
    n_res: usize,
    work: Vec<Mutex<Workspace>>,
}

impl std::fmt::Debug for VehicleFitProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VehicleFitProblem")
            .field("free", &self.free.names())
            .field("experiments", &self.experiments.len())
            .field("residuals", &self.n_res)
            .finish()
    }
}

fn vehicle_err(e: crate::vehicle::VehicleError) -> IdentError {
    IdentError::Invalid(e.to_string())
}

impl VehicleFitProblem {
    /// Sets up the problem. `sigma[e][c]` is the weight scale of channel c of experiment e
    /// (must be positive and finite).
    pub fn new(
        vehicle: &Vehicle,
        free: FreeSet,
        experiments: Vec<Experiment>,
        sigma: &[Vec<f64>],
    ) -> Result<Self, IdentError> {
        if experiments.is_empty() {
            return Err(IdentError::Invalid("no experiments to fit".into()));
        }
        if free.is_empty() {
            return Err(IdentError::Invalid("no free parameters".into()));
        }
        if !vehicle.is_linear() {
            return Err(IdentError::Invalid(format!(
                "{}: the fit supports linear corners only (remove the non-linear corner keys)",
                vehicle.path().display()
            )));
        }
        let groups = free.groups();
        let mut work = Vec::with_capacity(experiments.len());
        let mut inv_sigma = Vec::with_capacity(experiments.len());
        let mut n_res = 0;
        for (e, exp) in experiments.iter().enumerate() {
            let len = exp.len();
            if exp.channels.is_empty() || exp.channels.len() != exp.measured.len() {
                return Err(IdentError::Invalid(format!(
                    "{}: no measured response channels",
                    exp.label
                )));
            }
            if exp.u.len() != vehicle.corners().len()
                || exp.u.iter().chain(&exp.measured).any(|c| c.len() != len)
            {
                return Err(IdentError::Invalid(format!(
                    "{}: inputs and channels must have one column per corner and equal lengths",
                    exp.label
                )));
            }
            let sig = sigma
                .get(e)
                .ok_or_else(|| IdentError::Invalid(format!("{}: no channel weights", exp.label)))?;
            if sig.len() != exp.channels.len() {
                return Err(IdentError::Invalid(format!(
                    "{}: expected {} channel weights, got {}",
                    exp.label,
                    exp.channels.len(),
                    sig.len()
                )));
            }
            let mut inv = Vec::with_capacity(sig.len());
            for (c, &s) in sig.iter().enumerate() {
                if !(s.is_finite() && s > 0.0) {
                    return Err(IdentError::Invalid(format!(
                        "{}: channel {} is constant (or its noise level is zero), it cannot be \
                         weighted",
                        exp.label,
                        exp.channels[c].name(vehicle)
                    )));
                }
                inv.push(1.0 / s);
            }
            inv_sigma.push(inv);
            let sim = Simulator::new(vehicle, exp.dt, len, &exp.channels, &groups)
                .map_err(vehicle_err)?;
            let outputs = vec![0.0; sim.outputs_len()];
            work.push(Mutex::new(Workspace { sim, outputs }));
            n_res += len * exp.channels.len();
        }
        let mut lower = Vec::with_capacity(free.len());
        let mut upper = Vec::with_capacity(free.len());
        let mut scale = Vec::with_capacity(free.len());
        for p in &free.params {
            let (lo, hi) = (p.bounds.lo, p.bounds.hi);
            if !(lo <= p.start && p.start <= hi) {
                return Err(IdentError::Invalid(format!(
                    "{}: the bounds [{lo}, {hi}] of {} exclude its start value {}",
                    vehicle.path().display(),
                    p.name,
                    p.start
                )));
            }
            lower.push(lo);
            upper.push(hi);
            let s = if p.start != 0.0 {
                p.start.abs()
            } else if (hi - lo).is_finite() && hi > lo {
                0.5 * (hi - lo)
            } else {
                1.0
            };
            scale.push(s);
        }
        Ok(Self {
            base: vehicle.clone(),
            free,
            experiments,
            inv_sigma,
            lower,
            upper,
            scale,
            n_res,
            work,
        })
    }

    /// The free set.
    pub fn free(&self) -> &FreeSet {
        &self.free
    }
    /// The experiments.
    pub fn experiments(&self) -> &[Experiment] {
        &self.experiments
    }
    /// The base vehicle (fixed parameters, start values of the free ones).
    pub fn base(&self) -> &Vehicle {
        &self.base
    }
    /// The vehicle with the free parameters set to `p`.
    pub fn vehicle_at(&self, p: &[f64]) -> Result<Vehicle, IdentError> {
        let mut v = self.base.clone();
        self.free
            .apply(&mut v, p)
            .map_err(|e| IdentError::ModelFailure(e.to_string()))?;
        Ok(v)
    }

    /// Model outputs at `p`: `out[e][c][k]`.
    pub fn predict(&self, p: &[f64]) -> Result<Vec<Vec<Vec<f64>>>, IdentError> {
        let v = self.vehicle_at(p)?;
        let mut out = Vec::with_capacity(self.experiments.len());
        for (exp, w) in self.experiments.iter().zip(&self.work) {
            let mut w = w
                .lock()
                .map_err(|_| IdentError::Solver("workspace lock poisoned".into()))?;
            let ws = &mut *w;
            let u: Vec<&[f64]> = exp.u.iter().map(Vec::as_slice).collect();
            ws.sim
                .run(&v, &u, &mut ws.outputs, None)
                .map_err(|e| IdentError::ModelFailure(e.to_string()))?;
            let len = exp.len();
            out.push(ws.outputs.chunks(len).map(<[f64]>::to_vec).collect());
        }
        Ok(out)
    }

    /// The weighted-residual r.m.s. of every channel at `p` (for the noise weighting), in
    /// units of the channel: `rms[e][c]`.
    pub fn residual_rms(&self, p: &[f64]) -> Result<Vec<Vec<f64>>, IdentError> {
        let pred = self.predict(p)?;
        Ok(pred
            .iter()
            .zip(&self.experiments)
            .map(|(pe, exp)| {
                pe.iter()
                    .zip(&exp.measured)
                    .map(|(yh, y)| {
                        let s: f64 = yh.iter().zip(y).map(|(a, b)| (a - b) * (a - b)).sum();
                        (s / y.len().max(1) as f64).sqrt()
                    })
                    .collect()
            })
            .collect())
    }

    /// Norms of the Jacobian columns at `p` (physical units): zero means that no measured
    /// channel sees the parameter.
    pub fn visibility(&self, p: &[f64]) -> Result<Vec<f64>, IdentError> {
        let mut sink = ColumnNorms {
            sq: vec![0.0; self.free.len()],
        };
        self.linearize(p, &mut sink)?;
        Ok(sink.sq.iter().map(|v| v.sqrt()).collect())
    }
}

struct ColumnNorms {
    sq: Vec<f64>,
}

impl JacobianSink for ColumnNorms {
    fn push(&mut self, r: &[f64], jac: &[f64]) {
        let n = self.sq.len();
        for i in 0..r.len() {
            for (j, s) in self.sq.iter_mut().enumerate() {
                let v = jac[i * n + j];
                *s += v * v;
            }
        }
    }
}

impl LeastSquaresProblem for VehicleFitProblem {
    fn n_params(&self) -> usize {
        self.free.len()
    }
    fn n_residuals(&self) -> usize {
        self.n_res
    }
    fn lower(&self) -> &[f64] {
        &self.lower
    }
    fn upper(&self) -> &[f64] {
        &self.upper
    }
    fn scale(&self) -> &[f64] {
        &self.scale
    }

    fn residuals(&self, p: &[f64], r: &mut [f64]) -> Result<(), IdentError> {
        let v = self.vehicle_at(p)?;
        let mut off = 0;
        for ((exp, w), inv) in self.experiments.iter().zip(&self.work).zip(&self.inv_sigma) {
            let mut w = w
                .lock()
                .map_err(|_| IdentError::Solver("workspace lock poisoned".into()))?;
            let ws = &mut *w;
            let u: Vec<&[f64]> = exp.u.iter().map(Vec::as_slice).collect();
            ws.sim
                .run(&v, &u, &mut ws.outputs, None)
                .map_err(|e| IdentError::ModelFailure(e.to_string()))?;
            let len = exp.len();
            for (c, y) in exp.measured.iter().enumerate() {
                let yh = &ws.outputs[c * len..(c + 1) * len];
                let dst = r
                    .get_mut(off..off + len)
                    .ok_or_else(|| IdentError::Solver("residual buffer too short".into()))?;
                for ((d, a), b) in dst.iter_mut().zip(yh).zip(y) {
                    *d = (a - b) * inv[c];
                }
                off += len;
            }
        }
        if r[..off].iter().any(|v| !v.is_finite()) {
            return Err(IdentError::ModelFailure(
                "the model response is not finite".into(),
            ));
        }
        Ok(())
    }

    /// Rows stream experiment by experiment, and within one in blocks of
    /// [`crate::vehicle::model::STREAM_BLOCK`] samples, channel by channel: the Jacobian is
    /// never held for the whole record (memory: groups × channels × block, whatever the
    /// record length).
    fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
        let v = self.vehicle_at(p)?;
        let n = self.free.len();
        let mut rbuf = Vec::new();
        for ((exp, w), inv) in self.experiments.iter().zip(&self.work).zip(&self.inv_sigma) {
            let mut w = w
                .lock()
                .map_err(|_| IdentError::Solver("workspace lock poisoned".into()))?;
            let ws = &mut *w;
            let u: Vec<&[f64]> = exp.u.iter().map(Vec::as_slice).collect();
            ws.sim
                .run_streaming(&v, &u, &mut ws.outputs, &mut |b| {
                    rbuf.resize(b.len, 0.0);
                    let mut cols: Vec<&[f64]> = Vec::with_capacity(n);
                    for (c, y) in exp.measured.iter().enumerate() {
                        let yb = &y[b.start..b.start + b.len];
                        for ((rk, a), m) in rbuf.iter_mut().zip(b.output(c)).zip(yb) {
                            *rk = (a - m) * inv[c];
                        }
                        cols.clear();
                        cols.extend((0..n).map(|j| b.column(j, c)));
                        sink.push_columns(&rbuf, &cols, inv[c]);
                    }
                })
                .map_err(|e| IdentError::ModelFailure(e.to_string()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::ident::problem::DenseJacobian;

    fn fixture() -> Vehicle {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        Vehicle::from_toml(&text, &path).unwrap()
    }

    fn inputs(n_corners: usize, len: usize, dt: f64) -> Vec<Vec<f64>> {
        (0..n_corners)
            .map(|c| {
                (0..len)
                    .map(|k| {
                        let t = k as f64 * dt;
                        0.01 * (1.3 * t + c as f64).sin() * (1.0 - (-3.0 * t).exp())
                            + 0.003
                                * (2.0 * std::f64::consts::PI * (4.0 + c as f64) * t).sin()
                                * t.min(1.0)
                    })
                    .collect()
            })
            .collect()
    }

    /// The streamed Jacobian (forward sensitivities, weights, ties) equals central differences
    /// of the residual vector.
    #[test]
    fn jacobian_matches_central_differences_of_residuals() {
        let v = fixture();
        let free = FreeSet::resolve(
            &v,
            Some(&[
                "corner.*.spring".to_string(),
                "corner.fl.damper".to_string(),
                "body.cg_x".to_string(),
                "body.iyy".to_string(),
            ]),
        )
        .unwrap();
        let dt = 0.002;
        let len = 800;
        let u = inputs(4, len, dt);
        let channels = vec![Channel::Bounce, Channel::PitchAcc, Channel::SensorAz(0)];
        let truth = crate::vehicle::model::simulate(
            &v,
            dt,
            &u.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            &channels,
        )
        .unwrap();
        let exp = Experiment {
            label: "synthetic".into(),
            dt,
            u,
            channels,
            measured: truth
                .iter()
                .map(|c| c.iter().map(|v| v * 0.9).collect())
                .collect(),
        };
        let sigma = vec![exp.channel_rms()];
        let prob = VehicleFitProblem::new(&v, free, vec![exp], &sigma).unwrap();
        let p: Vec<f64> = prob.free().params.iter().map(|q| q.start * 1.05).collect();
        let n = p.len();
        let mut dense = DenseJacobian::new(n);
        prob.linearize(&p, &mut dense).unwrap();
        let m = prob.n_residuals();
        assert_eq!(dense.r.len(), m);
        let mut r0 = vec![0.0; m];
        prob.residuals(&p, &mut r0).unwrap();
        // Streamed rows come block by block, channel by channel: map them to the residual
        // vector's channel-major order.
        let block = crate::vehicle::model::STREAM_BLOCK;
        assert!(len > block, "the test must span several blocks");
        let mut perm = Vec::with_capacity(m);
        for b0 in (0..len).step_by(block) {
            for c in 0..3 {
                perm.extend((b0..(b0 + block).min(len)).map(|k| c * len + k));
            }
        }
        assert_eq!(perm.len(), m);
        for (i, b) in dense.r.iter().enumerate() {
            let a = r0[perm[i]];
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0));
        }
        for j in 0..n {
            let h = 1e-5 * p[j].abs();
            let (mut pp, mut pm) = (p.clone(), p.clone());
            pp[j] += h;
            pm[j] -= h;
            let (mut rp, mut rm) = (vec![0.0; m], vec![0.0; m]);
            prob.residuals(&pp, &mut rp).unwrap();
            prob.residuals(&pm, &mut rm).unwrap();
            let mut err = 0.0f64;
            let mut norm = 0.0f64;
            for i in 0..m {
                let fd = (rp[perm[i]] - rm[perm[i]]) / (2.0 * h);
                err = err.max((fd - dense.jac[i * n + j]).abs());
                norm = norm.max(fd.abs());
            }
            assert!(err <= 1e-5 * norm, "param {j}: {err} vs {norm}");
        }
    }
}
