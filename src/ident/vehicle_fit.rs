//! The vehicle fit as a [`LeastSquaresProblem`]: residuals are every measured response
//! channel of every experiment, weighted by that channel's noise level, and the Jacobian comes
//! from the ride model's forward sensitivities ([`crate::vehicle::model::Simulator`]).
//!
//! A vehicle with non-linear corner keys (`spring_cubic`, `bumpstop_clearance`,
//! `bumpstop_rate`, `damper_rebound`, even when they are zero or equal to `damper`) is
//! simulated by the non-linear integrator ([`crate::vehicle::nonlinear`]), for which there
//! are no sensitivity equations: its Jacobian is central differences of the whole
//! simulation, step [`NONLINEAR_FD_STEP`] relative (one-sided at a bound), the parameter
//! points run in parallel. With those keys even a zero term has a non-zero derivative
//! (`∂F/∂spring_cubic = −δ³`), and a free `damper` is then the bump rate alone, so the
//! linear sensitivities would be wrong there, not just approximate.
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

use rayon::prelude::*;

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

/// Largest factor on a record's rate a fit integrates the non-linear model at: every
/// evaluation costs that many times the record's, and a record whose stops need more is
/// one the cubic reconstruction of its inputs limits anyway (a helper's 200 Hz
/// record of stops 60 times the springs, resolved at 32 times, stayed 5 % off its exact
/// response; its fit took 454 s at 64 times and was no better).
pub const MAX_FIT_RATE_FACTOR: usize = 16;

/// Receives one channel's model response: `(channel index, values)`.
type ChannelVisitor<'a> = dyn FnMut(usize, &[f64]) -> Result<(), IdentError> + 'a;

/// Relative step of the central differences that give the Jacobian of a fit with
/// non-linear corners: `h = NONLINEAR_FD_STEP · max(|p|, scale)`. The simulation is smooth in
/// its parameters apart from the kinks of bump-stop contact and of the asymmetric damper,
/// so the truncation error is about `h²` relative and the rounding error about `1e-16 / h`,
/// both near 1e-10 here.
pub const NONLINEAR_FD_STEP: f64 = 1e-6;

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
    /// Linear model: one simulator (with the free groups' sensitivities) per experiment.
    /// Empty for the non-linear model.
    work: Vec<Mutex<Workspace>>,
    /// Whether the non-linear integrator (and a difference Jacobian) is used.
    nonlinear: bool,
    /// Non-linear model: per experiment, the factor on the record's rate it is integrated
    /// at, and the record's inputs at that rate (empty for factor 1). See
    /// [`VehicleFitProblem::set_rate_factors`].
    rates: Vec<(usize, Option<crate::vehicle::nonlinear::RefinedInputs>)>,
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
    /// The error for a response that is not finite at residual `index` (experiments and
    /// channels stacked, as [`Self::residuals`] lays them out).
    fn not_finite(&self, v: &Vehicle, index: usize) -> IdentError {
        let mut at = index;
        for (e, exp) in self.experiments.iter().enumerate() {
            let len = exp.len().max(1);
            if at < len * exp.channels.len() {
                return self.not_finite_at(v, e, at / len, at % len);
            }
            at -= len * exp.channels.len();
        }
        IdentError::ModelFailure(format!(
            "the response of the model of {} is not finite",
            v.path().display()
        ))
    }

    /// The error for a response that is not finite in channel `c` of experiment `e` from
    /// sample `k`: the vehicle file, the record, the channel and the time, and the free
    /// parameters' values, so that the cause can be found.
    fn not_finite_at(&self, v: &Vehicle, e: usize, c: usize, k: usize) -> IdentError {
        let exp = &self.experiments[e];
        let params: Vec<String> = self
            .free
            .names()
            .iter()
            .zip(self.free.values(v))
            .map(|(n, x)| format!("{n} = {x:e}"))
            .collect();
        IdentError::ModelFailure(format!(
            "{}: the response of the model of {} is not finite in {} from t = {} s, at {} (a \
             bump stop or spring too stiff for the record's rate, or a parameter far from \
             physical values)",
            exp.label,
            v.path().display(),
            exp.channels[c].name(v),
            k as f64 * exp.dt,
            params.join(", ")
        ))
    }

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
        let nonlinear = vehicle.has_nonlinear_keys();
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
            if nonlinear {
                // The argument checks only (the integrator builds its own matrices).
                Simulator::new(vehicle, exp.dt, len, &exp.channels, &[]).map_err(vehicle_err)?;
            } else {
                let sim = Simulator::new(vehicle, exp.dt, len, &exp.channels, &groups)
                    .map_err(vehicle_err)?;
                let outputs = vec![0.0; sim.outputs_len()];
                work.push(Mutex::new(Workspace { sim, outputs }));
            }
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
        let n_exp = experiments.len();
        Ok(Self {
            base: vehicle.clone(),
            free,
            experiments,
            inv_sigma,
            lower,
            upper,
            scale,
            n_res,
            rates: vec![(1, None); n_exp],
            work,
            nonlinear,
        })
    }

    /// The factors on each record's rate the non-linear model is integrated at (all 1 for a
    /// linear model, which is exact at the record's rate).
    pub fn rate_factors(&self) -> Vec<usize> {
        self.rates.iter().map(|(f, _)| *f).collect()
    }

    /// Integrates the non-linear model of experiment `e` at `factors[e]` times its record's
    /// rate, its inputs from the record's cubic Hermite interpolant
    /// ([`crate::vehicle::nonlinear::simulate_refined`]): a stiff bump stop needs a finer
    /// step than the record's, and a fit at too coarse a step soaks the integration error
    /// up into the parameters (0.5–3 % at 200 Hz). No effect on a linear model.
    pub fn set_rate_factors(&mut self, factors: &[usize]) -> Result<(), IdentError> {
        if factors.len() != self.experiments.len() {
            return Err(IdentError::Invalid(format!(
                "expected {} rate factors, got {}",
                self.experiments.len(),
                factors.len()
            )));
        }
        if !self.nonlinear {
            return Ok(());
        }
        for ((rate, exp), &f) in self.rates.iter_mut().zip(&self.experiments).zip(factors) {
            let f = f.max(1);
            if rate.0 != f {
                let u: Vec<&[f64]> = exp.u.iter().map(Vec::as_slice).collect();
                let fine =
                    (f > 1).then(|| crate::vehicle::nonlinear::refined_inputs(&u, exp.dt, f));
                *rate = (f, fine);
            }
        }
        Ok(())
    }

    /// How finely the non-linear model must be integrated at `p` for each experiment
    /// ([`crate::vehicle::nonlinear::simulate_resolved`]: the coarsest factor on the record's
    /// rate whose solution agrees with its refinement, at most [`MAX_FIT_RATE_FACTOR`]);
    /// `None` for a linear model.
    pub fn needed_resolution(
        &self,
        p: &[f64],
    ) -> Result<Option<Vec<crate::vehicle::nonlinear::Resolution>>, IdentError> {
        if !self.nonlinear {
            return Ok(None);
        }
        let v = self.vehicle_at(p)?;
        self.experiments
            .par_iter()
            .map(|exp| {
                let u: Vec<&[f64]> = exp.u.iter().map(Vec::as_slice).collect();
                crate::vehicle::nonlinear::simulate_resolved_within(
                    &v,
                    exp.dt,
                    &u,
                    &exp.channels,
                    MAX_FIT_RATE_FACTOR,
                )
                .map(|(_, r)| r)
                .map_err(|e| IdentError::ModelFailure(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
    }

    /// Whether the fit uses the non-linear integrator and a difference Jacobian (module
    /// docs).
    pub fn is_nonlinear(&self) -> bool {
        self.nonlinear
    }

    /// Runs the model of experiment `e` for vehicle `v` and hands each channel's response to
    /// `f(channel, values)`.
    fn with_outputs(
        &self,
        v: &Vehicle,
        e: usize,
        f: &mut ChannelVisitor<'_>,
    ) -> Result<(), IdentError> {
        let exp = &self.experiments[e];
        let u: Vec<&[f64]> = exp.u.iter().map(Vec::as_slice).collect();
        if self.nonlinear {
            let out = match &self.rates[e].1 {
                Some(fine) => {
                    crate::vehicle::nonlinear::simulate_refined(v, exp.dt, fine, &exp.channels)
                }
                None => crate::vehicle::nonlinear::simulate(v, exp.dt, &u, &exp.channels),
            }
            .map_err(|e| IdentError::ModelFailure(e.to_string()))?;
            for (c, y) in out.iter().enumerate() {
                f(c, y)?;
            }
            return Ok(());
        }
        let w = self
            .work
            .get(e)
            .ok_or_else(|| IdentError::Solver("no workspace for the experiment".into()))?;
        let mut w = w
            .lock()
            .map_err(|_| IdentError::Solver("workspace lock poisoned".into()))?;
        let ws = &mut *w;
        ws.sim
            .run(v, &u, &mut ws.outputs, None)
            .map_err(|e| IdentError::ModelFailure(e.to_string()))?;
        let len = exp.len();
        for (c, y) in ws.outputs.chunks(len).enumerate() {
            f(c, y)?;
        }
        Ok(())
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
        self.predict_vehicle(&v)
    }

    fn predict_vehicle(&self, v: &Vehicle) -> Result<Vec<Vec<Vec<f64>>>, IdentError> {
        let mut out = Vec::with_capacity(self.experiments.len());
        for e in 0..self.experiments.len() {
            let mut chans = Vec::new();
            self.with_outputs(v, e, &mut |_, y| {
                chans.push(y.to_vec());
                Ok(())
            })?;
            out.push(chans);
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
        for (e, (exp, inv)) in self.experiments.iter().zip(&self.inv_sigma).enumerate() {
            self.with_outputs(&v, e, &mut |c, yh| {
                let len = yh.len();
                let dst = r
                    .get_mut(off..off + len)
                    .ok_or_else(|| IdentError::Solver("residual buffer too short".into()))?;
                for ((d, a), b) in dst.iter_mut().zip(yh).zip(&exp.measured[c]) {
                    *d = (a - b) * inv[c];
                }
                off += len;
                Ok(())
            })?;
        }
        if let Some(i) = r[..off].iter().position(|v| !v.is_finite()) {
            return Err(self.not_finite(&v, i));
        }
        Ok(())
    }

    /// Rows stream experiment by experiment, and within one in blocks of
    /// [`crate::vehicle::model::STREAM_BLOCK`] samples, channel by channel: the Jacobian is
    /// never held for the whole record (memory: groups × channels × block, whatever the
    /// record length).
    ///
    /// With non-linear corners the rows come experiment by experiment, channel by channel,
    /// each channel's whole record at once.
    fn linearize(&self, p: &[f64], sink: &mut dyn JacobianSink) -> Result<(), IdentError> {
        if self.nonlinear {
            return self.linearize_by_differences(p, sink);
        }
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

impl VehicleFitProblem {
    /// The Jacobian of the non-linear model by central differences (module docs): column j
    /// is `(ŷ(p + h e_j) − ŷ(p − h e_j)) / 2h`, the two points cut to the bounds (unless the
    /// bounds pin the parameter), a side where the model is invalid replaced by `p` itself.
    fn linearize_by_differences(
        &self,
        p: &[f64],
        sink: &mut dyn JacobianSink,
    ) -> Result<(), IdentError> {
        let nominal = self.predict(p)?;
        let columns: Vec<Vec<Vec<Vec<f64>>>> = (0..p.len())
            .into_par_iter()
            .map(|j| {
                let h = NONLINEAR_FD_STEP * p[j].abs().max(self.scale[j]);
                // Within the bounds; bounds that pin the parameter do not pin its derivative
                // (the linear fit reports it at its bound too), so then both sides are used.
                let (mut lo, mut hi) =
                    ((p[j] - h).max(self.lower[j]), (p[j] + h).min(self.upper[j]));
                if hi <= lo {
                    (lo, hi) = (p[j] - h, p[j] + h);
                }
                // A side where the model cannot be evaluated (e.g. a body no longer
                // supported; bounds below the valid range are cut to it, `Vehicle::bounds`)
                // falls back to the point itself (`None`: the nominal response), a one-sided
                // difference.
                let side = |v: f64| {
                    let mut q = p.to_vec();
                    q[j] = v;
                    match self.predict(&q) {
                        Ok(y) => Ok((Some(y), v)),
                        Err(_) if v != p[j] => Ok((None, p[j])),
                        Err(e) => Err(e),
                    }
                };
                let ((ya, lo), (yb, hi)) = (side(lo)?, side(hi)?);
                let (ya, yb) = (
                    ya.as_ref().unwrap_or(&nominal),
                    yb.as_ref().unwrap_or(&nominal),
                );
                let width = hi - lo;
                if width <= 0.0 || width.is_nan() {
                    return Err(IdentError::ModelFailure(format!(
                        "{}: the model cannot be evaluated on either side of {}",
                        self.free.names()[j],
                        p[j]
                    )));
                }
                Ok(ya
                    .iter()
                    .zip(yb)
                    .map(|(ea, eb)| {
                        ea.iter()
                            .zip(eb)
                            .map(|(ca, cb)| {
                                ca.iter().zip(cb).map(|(x, y)| (y - x) / width).collect()
                            })
                            .collect()
                    })
                    .collect())
            })
            .collect::<Result<_, IdentError>>()?;
        let mut rbuf = Vec::new();
        let mut cols: Vec<&[f64]> = Vec::with_capacity(p.len());
        for (e, (exp, inv)) in self.experiments.iter().zip(&self.inv_sigma).enumerate() {
            for (c, y) in exp.measured.iter().enumerate() {
                rbuf.clear();
                rbuf.extend(nominal[e][c].iter().zip(y).map(|(a, m)| (a - m) * inv[c]));
                if let Some(k) = rbuf.iter().position(|v| !v.is_finite()) {
                    return Err(self.not_finite_at(&self.vehicle_at(p)?, e, c, k));
                }
                cols.clear();
                cols.extend(columns.iter().map(|col| col[e][c].as_slice()));
                sink.push_columns(&rbuf, &cols, inv[c]);
            }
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

    /// A problem whose measured channels are 0.9 times the model's own response at `v`.
    fn scaled_truth_problem(
        v: &Vehicle,
        free: FreeSet,
        dt: f64,
        u: &[Vec<f64>],
        channels: &[Channel],
    ) -> VehicleFitProblem {
        let truth = crate::vehicle::model::simulate(
            v,
            dt,
            &u.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            channels,
        )
        .unwrap();
        let exp = Experiment {
            label: "synthetic".into(),
            dt,
            u: u.to_vec(),
            channels: channels.to_vec(),
            measured: truth
                .iter()
                .map(|c| c.iter().map(|v| v * 0.9).collect())
                .collect(),
        };
        let sigma = vec![exp.channel_rms()];
        VehicleFitProblem::new(v, free, vec![exp], &sigma).unwrap()
    }

    /// The difference Jacobian of the non-linear path against the exact forward
    /// sensitivities: with zero-effect non-linear keys (`spring_cubic = 0`, each
    /// `damper_rebound` tied to its `damper`) the model is the linear one, so every column —
    /// springs, a damper with its tied rebound rate, CG and inertia — must equal the linear
    /// problem's. Measured agreement 6e-9 to 7e-8 relative to the column's largest entry (the
    /// sensitivities' own agreement with differences of the discrete simulation).
    #[test]
    fn difference_jacobian_of_the_nonlinear_path_matches_the_sensitivities() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut keyed = text.replace(
            "damper = 2400.0\n",
            "damper = 2400.0\ndamper_rebound = 2400.0\nspring_cubic = 0.0\n",
        );
        keyed.push_str(
            "\"corner.*.damper_rebound\" = [100.0, 20000.0]\n[fit.tie]\n\
             \"corner.fl.damper_rebound\" = \"corner.fl.damper\"\n",
        );
        let linear = fixture();
        let nonlinear = Vehicle::from_toml(&keyed, std::path::Path::new("keyed.toml")).unwrap();
        assert!(nonlinear.corners()[0].damper_rebound.is_some());
        let names = [
            "corner.*.spring".to_string(),
            "corner.fl.damper".to_string(),
            "body.cg_x".to_string(),
            "body.iyy".to_string(),
        ];
        let dt = 0.002;
        let len = 600;
        let u = inputs(4, len, dt);
        let channels = vec![Channel::Bounce, Channel::RollAcc, Channel::SensorAz(0)];
        let problem = |v: &Vehicle| {
            let free = FreeSet::resolve(v, Some(&names)).unwrap();
            scaled_truth_problem(v, free, dt, &u, &channels)
        };
        let (lin, nl) = (problem(&linear), problem(&nonlinear));
        assert!(!lin.is_nonlinear() && nl.is_nonlinear());
        assert_eq!(lin.free().names(), nl.free().names());
        let p: Vec<f64> = lin.free().params.iter().map(|q| q.start * 1.05).collect();
        let n = p.len();
        let (mut a, mut b) = (DenseJacobian::new(n), DenseJacobian::new(n));
        lin.linearize(&p, &mut a).unwrap();
        nl.linearize(&p, &mut b).unwrap();
        // Rows: the linear path streams blocks, the difference path whole channels; compare
        // the residual-vector order of both (channel-major).
        let order = |d: &DenseJacobian, blocked: bool| -> Vec<usize> {
            let block = if blocked {
                crate::vehicle::model::STREAM_BLOCK
            } else {
                len
            };
            let mut perm = vec![0; d.r.len()];
            let mut i = 0;
            for b0 in (0..len).step_by(block) {
                for c in 0..channels.len() {
                    for k in b0..(b0 + block).min(len) {
                        perm[c * len + k] = i;
                        i += 1;
                    }
                }
            }
            perm
        };
        let (pa, pb) = (order(&a, true), order(&b, false));
        for i in 0..a.r.len() {
            let (x, y) = (a.r[pa[i]], b.r[pb[i]]);
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                "residual {i}: {x} vs {y}"
            );
        }
        for j in 0..n {
            let norm = (0..a.r.len()).fold(0.0f64, |m, i| m.max(a.jac[i * n + j].abs()));
            let err = (0..a.r.len()).fold(0.0f64, |m, i| {
                m.max((a.jac[pa[i] * n + j] - b.jac[pb[i] * n + j]).abs())
            });
            assert!(
                norm > 0.0 && err <= 3e-7 * norm,
                "column {j}: {err} vs {norm}"
            );
        }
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
        let prob = scaled_truth_problem(&v, free, dt, &u, &channels);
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
