//! The fit study behind `roadsim fit` (and the demo): validate the request, fit, compute the
//! statistics and every number of `fit.json` (`CONTRACT.md`).
//!
//! Bad requests are errors before any fitting: no free parameters, a free parameter that no
//! measured channel can see (its Jacobian column is zero at the start, e.g. a tire stiffness
//! in rig mode), bounds that exclude the start value, an experiment without response columns.

use std::time::Instant;

use serde::Serialize;

use crate::io::TimeSeries;
use crate::vehicle::model::{Channel, RigModel};
use crate::vehicle::params::FreeSet;
use crate::vehicle::Vehicle;

use super::global::{global_start, GlobalSettings};
use super::linearization::{Accumulator, Reduction};
use super::lm::{minimize, IterRecord, LmSettings, LmStatus};
use super::problem::LeastSquaresProblem;
use super::profile::{profile_interval, EndKind, ProfileSettings};
use super::stats::{fit_statistics, FitStatistics};
use super::vehicle_fit::{Experiment, VehicleFitProblem, Weighting};
use super::IdentError;

/// Most reweightings of the noise weighting (each a refit from the previous solution).
const NOISE_REWEIGHTS: usize = 5;
/// The noise weighting stops when no channel's noise level changed by more than this
/// fraction.
const NOISE_TOLERANCE: f64 = 1e-3;

/// What to fit and how.
#[derive(Debug, Clone, PartialEq)]
pub struct FitRequest {
    /// Free parameter names/globs overriding `[fit].free` (`None`: the file's list).
    pub free: Option<Vec<String>>,
    /// Where `free` came from, for error messages (`--free`, or a manifest's key).
    pub free_origin: String,
    /// Solver settings.
    pub settings: LmSettings,
    /// Channel weighting.
    pub weighting: Weighting,
    /// Global-start candidates (`--starts N`; 0 or 1: start from the file's values).
    pub starts: usize,
    /// Seed of the global start.
    pub seed: u64,
    /// Free parameters (exact names) that also get a profile-likelihood interval
    /// (`profile_ci95` in `fit.json`, see [`super::profile`]).
    pub profile: Vec<String>,
}

impl Default for FitRequest {
    fn default() -> Self {
        Self {
            free: None,
            free_origin: "--free".into(),
            settings: LmSettings::default(),
            weighting: Weighting::Rms,
            starts: 0,
            seed: 1,
            profile: Vec::new(),
        }
    }
}

/// `dθᵢ/dθⱼ` along the profile trace of parameter `j` at the fit, from the covariance
/// (`Σᵢⱼ / Σⱼⱼ`; zero for parameters without error bars), over all `n` parameters; `None`
/// when `j` has no covariance entry.
fn trace_slope(st: &FitStatistics, j: usize, n: usize) -> Option<Vec<f64>> {
    let a = st.corr_index.iter().position(|&i| i == j)?;
    let row = st.covariance.get(a)?;
    let var = *row.get(a)?;
    if !(var.is_finite() && var > 0.0) {
        return None;
    }
    let mut slope = vec![0.0; n];
    for (b, &i) in st.corr_index.iter().enumerate() {
        if let (Some(s), Some(c)) = (slope.get_mut(i), row.get(b)) {
            *s = c / var;
        }
    }
    Some(slope)
}

/// One parameter of `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamResult {
    /// Contract name.
    pub name: String,
    /// Start value (SI).
    pub initial: f64,
    /// Fitted value (SI).
    pub value: f64,
    /// Standard error (SI); `null` when it cannot be computed (see `at_bound`, warnings).
    pub std_error: Option<f64>,
    /// 95 % Student-t interval; `null` when it cannot be computed.
    pub ci95: Option<[f64; 2]>,
    /// True when the value sits on a bound (no error bar; a warning says why).
    pub at_bound: bool,
    /// 95 % profile-likelihood interval, only for parameters named in the request's
    /// `profile` list (an addition to the contract's keys; absent otherwise). An end that
    /// meets a bound is the bound, and a warning says so.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile_ci95: Option<[f64; 2]>,
    /// How each end of `profile_ci95` was found: `crossed` (the profile statistic reaches
    /// the t quantile there), `at_bound` (cut at the parameter's bound), `not_reached` (the
    /// model cannot be evaluated beyond it) or `out_of_fits` (the cost hardly rises within
    /// the fit budget); the last two are lower limits of the end. Present with
    /// `profile_ci95`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile_ends: Option<[&'static str; 2]>,
}

/// One channel of one experiment in `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelResult {
    /// Channel (column) name.
    pub name: String,
    /// Index of the data file (order of `--data`).
    pub experiment: usize,
    /// ‖y − ŷ‖ / ‖y − mean y‖ (MATLAB's NRMSE normalisation).
    pub nrmse: f64,
    /// 100 (1 − nrmse), as MATLAB's `compare`.
    pub fit_percent: f64,
    /// The channel's weight scale σ (units of the channel; residuals are divided by it): the
    /// r.m.s. of the measured channel about its mean, or with `--weighting noise` its
    /// estimated noise level (r.m.s. residual of the first fit). An addition to the contract's
    /// keys.
    pub sigma: f64,
    /// Lag-1 autocorrelation of the channel's residual `y − ŷ` (about 0 for white noise; near
    /// 1 for low-passed sensor noise or a model error). An addition to the contract's keys.
    pub residual_lag1: Option<f64>,
    /// Integrated autocorrelation time of the residual, in samples
    /// ([`super::stats::residual_whiteness`]; 1 for white noise). An addition.
    pub residual_tau: Option<f64>,
}

/// The correlation matrix block of `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correlation {
    /// Parameters in the matrix (those with error bars).
    pub names: Vec<String>,
    /// Row-major correlation matrix.
    pub matrix: Vec<Vec<f64>>,
}

/// `fit.json` exactly as the contract specifies.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitJson {
    /// `converged`, `max_iterations` or `stalled`.
    pub status: LmStatus,
    /// ½ Σ (weighted residual)².
    pub cost: f64,
    /// Solver iterations.
    pub iterations: u64,
    /// Model evaluations (residual and Jacobian).
    pub evaluations: u64,
    /// Wall-clock time of the fit, s.
    pub wall_time_s: f64,
    /// How the Jacobian was computed: `sensitivities` (the linear model's forward
    /// sensitivity equations) or `differences` (central differences of the non-linear
    /// simulation, for vehicles with non-linear corner keys).
    pub jacobian: &'static str,
    /// Parameters.
    pub parameters: Vec<ParamResult>,
    /// Fit quality per channel.
    pub channels: Vec<ChannelResult>,
    /// Parameter correlations.
    pub correlation: Correlation,
    /// Plain-language warnings.
    pub warnings: Vec<String>,
    /// By about how much `std_error`, `ci95` and `profile_ci95` understate the estimates'
    /// real spread because the residuals are correlated in time: √(Σ w τ / Σ w) over the
    /// channels, each channel's residual autocorrelation time τ weighted by its share w of
    /// the cost (1 for white residuals; the intervals assume independent residuals). A
    /// warning says so above [`SE_INFLATION_WARNING`]. An addition to the contract's keys.
    pub se_inflation: f64,
    /// For a `roadsim batch` job: the fingerprint of its inputs and settings
    /// ([`super::batch::job_fingerprint`]); a resumed batch refits a job whose fingerprint
    /// changed. Absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_job: Option<String>,
    /// A fit with non-linear corners: per experiment, the factor on the record's rate the
    /// model was integrated at (the coarsest that agrees with its refinement to
    /// [`crate::vehicle::nonlinear::RESOLVED_TOLERANCE`] at the start and at the fitted
    /// parameters). Absent for a linear model, which is exact at the record's rate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_factors: Option<Vec<usize>>,
}

/// Everything a fit produces: the JSON, the fitted vehicle and the data for reports.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The contract's `fit.json`.
    pub json: FitJson,
    /// The vehicle with the fitted values.
    pub fitted: Vehicle,
    /// Accepted iterations (cost and step size); with the noise weighting, those of the
    /// noise-weighted refits (the costs of the first, r.m.s.-weighted fit are in other units).
    pub history: Vec<IterRecord>,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Per experiment: sample interval (s), channel names and units, measured, initial and
    /// fitted responses (`[c][k]`).
    pub traces: Vec<Traces>,
    /// Singular values of the weighted, scaled Jacobian at the solution.
    pub singular_values: Vec<f64>,
    /// The weight scale σ of every channel (`sigma[e][c]`, units of the channel) that the
    /// final cost and the statistics use.
    pub sigma: Vec<Vec<f64>>,
}

/// Measured and modelled responses of one experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Traces {
    /// Experiment label (file).
    pub label: String,
    /// Sample interval, s.
    pub dt: f64,
    /// Channel names.
    pub names: Vec<String>,
    /// Channel units.
    pub units: Vec<String>,
    /// Measured values.
    pub measured: Vec<Vec<f64>>,
    /// Model at the start values.
    pub initial: Vec<Vec<f64>>,
    /// Model at the fitted values.
    pub fitted: Vec<Vec<f64>>,
}

/// Builds an experiment from a validated time series: every input column `u_<corner>` is
/// required, and every response column of `CONTRACT.md` §2 that the file has is used.
pub fn experiment_from_series(
    vehicle: &Vehicle,
    ts: &TimeSeries,
) -> Result<Experiment, IdentError> {
    let label = ts.path.display().to_string();
    let mut u = Vec::with_capacity(vehicle.corners().len());
    for col in vehicle.input_columns() {
        let c = ts.column(&col).ok_or_else(|| {
            IdentError::Invalid(format!("{label}: missing required column `{col}`"))
        })?;
        u.push(c.to_vec());
    }
    if u.iter().flatten().all(|&v| v == 0.0) {
        return Err(IdentError::Invalid(format!(
            "{label}: every spindle input ({}) is zero: the rig did not move, so the record \
             identifies nothing",
            vehicle.input_columns().join(", ")
        )));
    }
    let mut channels = Vec::new();
    let mut measured = Vec::new();
    for ch in Channel::all(vehicle) {
        if let Some(c) = ts.column(&ch.name(vehicle)) {
            channels.push(ch);
            measured.push(c.to_vec());
        }
    }
    if channels.is_empty() {
        let names: Vec<String> = Channel::all(vehicle)
            .iter()
            .map(|c| c.name(vehicle))
            .collect();
        return Err(IdentError::Invalid(format!(
            "{label}: no response column to fit (expected one or more of: {})",
            names.join(", ")
        )));
    }
    Ok(Experiment {
        label,
        dt: ts.dt,
        u,
        channels,
        measured,
    })
}

/// ‖y − ŷ‖ / ‖y − mean y‖.
pub fn nrmse(y: &[f64], yh: &[f64]) -> f64 {
    let n = y.len().max(1) as f64;
    let m = y.iter().sum::<f64>() / n;
    let num: f64 = y.iter().zip(yh).map(|(a, b)| (a - b) * (a - b)).sum();
    let den: f64 = y.iter().map(|a| (a - m) * (a - m)).sum();
    if den > 0.0 {
        (num / den).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Fits `vehicle`'s free parameters to the experiments (see the module documentation).
pub fn fit_vehicle(
    vehicle: &Vehicle,
    experiments: Vec<Experiment>,
    request: &FitRequest,
) -> Result<FitOutcome, IdentError> {
    let started = Instant::now();
    // Empty items (e.g. `--free ""`) are dropped; an empty list means no free parameters.
    let list: Option<Vec<String>> = request.free.as_ref().map(|l| {
        l.iter()
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect()
    });
    let free = FreeSet::resolve_from(vehicle, list.as_deref(), &request.free_origin)
        .map_err(|e| IdentError::Invalid(e.to_string()))?;
    let mut profile_index = Vec::with_capacity(request.profile.len());
    for name in request
        .profile
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
    {
        let j = free.names().iter().position(|n| n == name).ok_or_else(|| {
            IdentError::Invalid(format!(
                "--profile: {name} is not a free parameter (free: {})",
                free.names().join(", ")
            ))
        })?;
        if !profile_index.contains(&j) {
            profile_index.push(j);
        }
    }
    let sigma: Vec<Vec<f64>> = experiments.iter().map(Experiment::channel_rms).collect();
    let mut problem = VehicleFitProblem::new(vehicle, free, experiments, &sigma)?;
    let p_start: Vec<f64> = problem.free().params.iter().map(|p| p.start).collect();
    // Every free parameter must be visible in some measured channel (checked on the first
    // 2500 samples, and on the whole records if that looks blind).
    let short: Vec<Experiment> = problem
        .experiments()
        .iter()
        .map(|e| truncate(e, 2500))
        .collect();
    let quick = VehicleFitProblem::new(problem.base(), problem.free().clone(), short, &sigma)?;
    let mut blind = invisible(&quick, &p_start)?;
    if blind.is_some() {
        blind = invisible(&problem, &p_start)?;
    }
    if let Some(j) = blind {
        let names: Vec<String> = problem.experiments()[0]
            .channels
            .iter()
            .map(|c| c.name(vehicle))
            .collect();
        return Err(IdentError::Invalid(format!(
            "free parameter {} has no effect on any measured channel ({}); fix it or \
             measure a channel that responds to it",
            problem.free().params[j].name,
            names.join(", ")
        )));
    }
    let mut evaluations = 0;
    let mut warnings = rate_warnings(problem.base(), problem.experiments());
    let (notes, reconstruction) = interpolation_warnings(problem.base(), problem.experiments())?;
    warnings.extend(notes);
    // Non-linear corners: integrated as finely as the start needs (checked again at the end).
    if let Some(res) = problem.needed_resolution(&p_start)? {
        let factors: Vec<usize> = res.iter().map(|r| r.factor).collect();
        problem.set_rate_factors(&factors)?;
    }
    let mut p0 = p_start.clone();
    if request.starts > 1 {
        // The basin search runs on the first 1500 samples of every record.
        let short: Vec<Experiment> = problem
            .experiments()
            .iter()
            .map(|e| truncate(e, 1500))
            .collect();
        let coarse = VehicleFitProblem::new(problem.base(), problem.free().clone(), short, &sigma)?;
        let g = global_start(
            &coarse,
            &p_start,
            &GlobalSettings {
                starts: request.starts,
                seed: request.seed,
                ..GlobalSettings::default()
            },
        )?;
        evaluations += g.evaluations;
        p0 = g.best;
    }
    let mut out = minimize(&problem, &p0, &request.settings)?;
    evaluations += out.evaluations;
    let mut iterations = out.iterations;
    let mut history = out.history.clone();
    let mut sigma = sigma;
    if request.weighting == Weighting::Noise {
        // Iterated feasible generalized least squares: each channel weighted by its noise
        // level, estimated by its r.m.s. residual at the previous fit (the first one
        // r.m.s.-weighted), refitted until the levels settle. The history keeps the refits
        // only, so that every cost in it (and the initial cost) is in the final weights' units.
        history.clear();
        for _ in 0..NOISE_REWEIGHTS {
            let noise = problem.residual_rms(&out.params)?;
            let change = noise
                .iter()
                .flatten()
                .zip(sigma.iter().flatten())
                .map(|(a, b)| (a / b - 1.0).abs())
                .fold(0.0, f64::max);
            let experiments = problem.experiments().to_vec();
            let base = problem.base().clone();
            let free = problem.free().clone();
            let factors = problem.rate_factors();
            problem = VehicleFitProblem::new(&base, free, experiments, &noise)?;
            problem.set_rate_factors(&factors)?;
            sigma = noise;
            let polish = minimize(&problem, &out.params, &request.settings)?;
            evaluations += polish.evaluations;
            iterations += polish.iterations;
            history.extend(polish.history.iter().copied());
            out = polish;
            if change < NOISE_TOLERANCE {
                break;
            }
        }
    }
    // Non-linear corners: the fitted parameters may engage the stops harder than the start
    // did; refit from them as finely as they need (a few times at most, within the same
    // iteration limit).
    let mut needed = problem.needed_resolution(&out.params)?;
    for _ in 0..MAX_RATE_REFITS {
        let Some(res) = &needed else {
            break;
        };
        let used = problem.rate_factors();
        let left = request.settings.max_iterations.saturating_sub(iterations);
        if left == 0 || res.iter().zip(&used).all(|(r, &f)| r.factor <= f) {
            break;
        }
        let factors: Vec<usize> = res
            .iter()
            .zip(&used)
            .map(|(r, &f)| r.factor.max(f))
            .collect();
        problem.set_rate_factors(&factors)?;
        let settings = LmSettings {
            max_iterations: left,
            ..request.settings.clone()
        };
        let refit = minimize(&problem, &out.params, &settings)?;
        evaluations += refit.evaluations;
        iterations += refit.iterations;
        history.extend(refit.history.iter().copied());
        out = refit;
        needed = problem.needed_resolution(&out.params)?;
    }
    let rate_factors = needed.map(|res| {
        let used = problem.rate_factors();
        for ((exp, r), &f) in problem.experiments().iter().zip(&res).zip(&used) {
            if r.factor > f {
                warnings.push(format!(
                    "{}: the fitted parameters need {} times the record's rate to resolve the \
                     non-linear corners, but the iteration limit ended the fit at {f} times: \
                     a larger --max-iterations refits at the finer rate",
                    exp.label, r.factor
                ));
            } else if !r.resolved {
                warnings.push(format!(
                    "{}: the non-linear corners are not resolved at {} times the record's \
                     rate, the most a fit integrates at (the solution still differs from \
                     its refinement by {:.2e} relative r.m.s.): the fitted parameters \
                     carry that integration error, and stops this stiff are limited by \
                     the reconstruction of the inputs between samples too; a faster \
                     record helps",
                    exp.label, r.factor, r.estimated_error
                ));
            }
        }
        used
    });
    if out.status == LmStatus::MaxIterations {
        warnings.push(format!(
            "the solver stopped at the iteration limit ({}) before converging",
            request.settings.max_iterations
        ));
    } else if out.status == LmStatus::Stalled {
        warnings.push(
            "the solver stalled: no step reduced the cost further (the result may not be a \
             minimum)"
                .into(),
        );
    }
    // Statistics from the reduction at the solution (recomputed with Householder QR if the
    // solver's is not at the returned point).
    let lin = match out.linearization.take() {
        Some(l) => l,
        None => {
            let mut acc = Accumulator::new(problem.scale(), Reduction::Qr);
            problem.linearize(&out.params, &mut acc)?;
            evaluations += 1;
            acc.finish()?
        }
    };
    let names = problem.free().names();
    let st = fit_statistics(
        &lin,
        problem.scale(),
        &out.params,
        problem.lower(),
        problem.upper(),
        &names,
    );
    warnings.extend(st.warnings.iter().cloned());
    let mut profile_ci = vec![None; names.len()];
    let mut profile_ends = vec![None; names.len()];
    for &j in &profile_index {
        let se = match st.params[j].std_error {
            Some(se) if !st.params[j].at_bound => se,
            _ => {
                warnings.push(format!(
                    "no profile interval for {}: it is at a bound or has no error bar",
                    names[j]
                ));
                continue;
            }
        };
        let slope = trace_slope(&st, j, names.len());
        let prof = match profile_interval(
            &problem,
            &out.params,
            out.cost,
            j,
            st.dof,
            st.t95,
            se,
            slope.as_deref(),
            &ProfileSettings::default(),
        ) {
            Ok(p) => p,
            Err(e) => {
                // The fit stands; only this interval is lost.
                warnings.push(format!("no profile interval for {}: {e}", names[j]));
                continue;
            }
        };
        evaluations += prof.evaluations;
        for (end, side) in [(prof.lower, "lower"), (prof.upper, "upper")] {
            match end.kind {
                EndKind::Crossed => {}
                EndKind::AtBound => warnings.push(format!(
                    "the profile interval of {} reaches its {side} bound {}: it is cut there",
                    names[j], end.value
                )),
                EndKind::NotReached => warnings.push(format!(
                    "the {side} end of the profile interval of {} was not found (the model \
                     could not be evaluated beyond {}): that end is a lower limit",
                    names[j], end.value
                )),
                EndKind::OutOfFits => warnings.push(format!(
                    "the {side} end of the profile interval of {} was not found within {} \
                     pinned fits (the cost hardly rises up to {}): that end is a lower limit, \
                     and {} is likely not identifiable from these data",
                    names[j],
                    ProfileSettings::default().max_fits,
                    end.value,
                    names[j]
                )),
            }
        }
        if prof.lower_cost.is_some() {
            warnings.push(format!(
                "profiling {} found a lower cost than the fit's: the fit did not reach the \
                 minimum, so its error bars are suspect",
                names[j]
            ));
        }
        if prof.unconverged > 0 {
            warnings.push(format!(
                "{} of the pinned fits profiling {} stopped before converging: the profile \
                 interval may be too narrow",
                prof.unconverged, names[j]
            ));
        }
        profile_ci[j] = Some([prof.lower.value, prof.upper.value]);
        profile_ends[j] = Some([prof.lower.kind.as_str(), prof.upper.kind.as_str()]);
    }
    // Student-t intervals past the bounds (a negative mass, say): the linearisation behind
    // them does not hold that far.
    let beyond: Vec<&str> = (0..names.len())
        .filter(|&j| {
            st.params[j]
                .ci95
                .is_some_and(|[lo, hi]| lo < problem.lower()[j] || hi > problem.upper()[j])
        })
        .map(|j| names[j].as_str())
        .collect();
    if !beyond.is_empty() {
        warnings.push(format!(
            "the 95 % Student-t intervals (ci95) of {} reach beyond their bounds (for a mass, \
             inertia or rate, below zero): the linearisation behind them does not hold that \
             far; --profile gives intervals that follow the cost within the bounds",
            beyond.join(", ")
        ));
    }
    let parameters: Vec<ParamResult> = (0..names.len())
        .map(|j| ParamResult {
            name: names[j].clone(),
            initial: p_start[j],
            value: out.params[j],
            std_error: st.params[j].std_error,
            ci95: st.params[j].ci95,
            at_bound: st.params[j].at_bound,
            profile_ci95: profile_ci[j],
            profile_ends: profile_ends[j],
        })
        .collect();
    let initial_pred = problem.predict(&p_start)?;
    let fitted_pred = problem.predict(&out.params)?;
    evaluations += 2;
    let mut channels = Vec::new();
    let mut traces = Vec::new();
    let mut initial_cost = 0.0;
    // Σ w τ and Σ w over the channels (the residual autocorrelation, cost-weighted).
    let mut inflation = (0.0, 0.0);
    // The reconstruction error and the residuals, weighted as the cost weights them:
    // (Σ N (e/σ)², Σ (r/σ)², N, the worst channel's (relative error, name)).
    let mut bias = (0.0, 0.0, 0usize, None::<(f64, String)>);
    for (e, exp) in problem.experiments().iter().enumerate() {
        for (c, ch) in exp.channels.iter().enumerate() {
            let w = sigma[e][c];
            let y = &exp.measured[c];
            let nr = nrmse(y, &fitted_pred[e][c]);
            let resid: Vec<f64> = y
                .iter()
                .zip(&fitted_pred[e][c])
                .map(|(a, b)| a - b)
                .collect();
            let white = super::stats::residual_whiteness(&resid);
            if let (Some(errors), true) = (&reconstruction[e], w > 0.0) {
                let (rel, abs) = errors[c];
                bias.0 += resid.len() as f64 * (abs / w).powi(2);
                bias.1 += resid.iter().map(|r| (r / w).powi(2)).sum::<f64>();
                bias.2 += resid.len();
                if bias.3.as_ref().is_none_or(|(x, _)| rel > *x) {
                    bias.3 = Some((rel, format!("{} of {}", ch.name(vehicle), exp.label)));
                }
            }
            if let (Some((tau, _)), true) = (white, w > 0.0) {
                let share = resid.iter().map(|r| (r / w).powi(2)).sum::<f64>();
                inflation.0 += share * tau;
                inflation.1 += share;
            }
            channels.push(ChannelResult {
                name: ch.name(vehicle),
                experiment: e,
                nrmse: nr,
                fit_percent: 100.0 * (1.0 - nr),
                sigma: w,
                residual_lag1: white.map(|(_, r1)| r1),
                residual_tau: white.map(|(tau, _)| tau),
            });
            if w > 0.0 {
                initial_cost += 0.5
                    * y.iter()
                        .zip(&initial_pred[e][c])
                        .map(|(a, b)| ((a - b) / w).powi(2))
                        .sum::<f64>();
            }
        }
        traces.push(Traces {
            label: exp.label.clone(),
            dt: exp.dt,
            names: exp.channels.iter().map(|c| c.name(vehicle)).collect(),
            units: exp.channels.iter().map(|c| c.unit().to_string()).collect(),
            measured: exp.measured.clone(),
            initial: initial_pred[e].clone(),
            fitted: fitted_pred[e].clone(),
        });
    }
    warnings.extend(poor_fit_warnings(
        &channels,
        problem.experiments(),
        &fitted_pred,
    ));
    // bias_j / se_j ≤ ‖W^½ e‖ / s for every parameter (Cauchy–Schwarz on the least-squares
    // solution's rows), s² the residual variance std_error uses.
    let dof = bias.2.saturating_sub(names.len());
    if let (Some((rel, worst)), true) = (&bias.3, dof > 0 && bias.1 > 0.0) {
        let bound = (bias.0 / (bias.1 / dof as f64)).sqrt();
        if bound > RECONSTRUCTION_BIAS_WARNING {
            warnings.push(format!(
                "the reconstruction of the inputs between samples leaves the model's response \
                 about {rel:.1e} off ({worst}; an estimate for smooth inputs), which may bias the \
                 fitted parameters by up to {bound:.1} standard errors (a bound: the error over \
                 the residual noise) that std_error does not hold, the dampers most; a faster \
                 record helps"
            ));
        }
    }
    let se_inflation = if inflation.1 > 0.0 {
        (inflation.0 / inflation.1).sqrt()
    } else {
        1.0
    };
    if se_inflation > SE_INFLATION_WARNING {
        warnings.push(whiteness_warning(&channels, se_inflation));
    }
    let fitted = problem.vehicle_at(&out.params)?;
    let json = FitJson {
        status: out.status,
        cost: out.cost,
        iterations,
        evaluations,
        wall_time_s: started.elapsed().as_secs_f64(),
        jacobian: if problem.is_nonlinear() {
            "differences"
        } else {
            "sensitivities"
        },
        parameters,
        channels,
        correlation: Correlation {
            names: st.corr_index.iter().map(|&j| names[j].clone()).collect(),
            matrix: st.correlation.clone(),
        },
        warnings,
        batch_job: None,
        rate_factors,
        se_inflation,
    };
    Ok(FitOutcome {
        json,
        fitted,
        history,
        initial_cost,
        traces,
        singular_values: st.singular_values,
        sigma,
    })
}

/// Most refits of a non-linear fit at a finer integration rate than it started with.
const MAX_RATE_REFITS: usize = 3;

/// `se_inflation` above which `fit.json` warns that the intervals are too narrow.
pub const SE_INFLATION_WARNING: f64 = 1.25;

/// The warning that the residuals are correlated in time, naming the channels with the
/// longest correlation.
fn whiteness_warning(channels: &[ChannelResult], factor: f64) -> String {
    let mut worst: Vec<(&ChannelResult, f64, f64)> = channels
        .iter()
        .filter_map(|c| Some((c, c.residual_tau?, c.residual_lag1?)))
        .collect();
    worst.sort_by(|a, b| b.1.total_cmp(&a.1));
    let named: Vec<String> = worst
        .iter()
        .take(3)
        .map(|(c, tau, lag1)| {
            format!(
                "{} (experiment {}: lag-1 autocorrelation {lag1:.2}, τ {tau:.1} samples)",
                c.name, c.experiment
            )
        })
        .collect();
    format!(
        "the residuals are correlated in time, most in {}: std_error, ci95 and profile_ci95 \
         assume independent residuals and understate the estimates' spread, by a factor of \
         about {factor:.2} here (se_inflation; widen them by it). Low-passed or filtered \
         sensor noise does this, and so does a model error (dynamics the model lacks)",
        named.join(", ")
    )
}

/// Channels whose `fit_percent` is below this get a warning.
pub const POOR_FIT_PERCENT: f64 = 50.0;

/// A fitted channel whose r.m.s. (about its mean) is below this fraction of the measured
/// one counts as one the model predicts almost nothing of.
const QUIET_FRACTION: f64 = 0.01;

/// Warnings naming the channels the fitted model explains poorly (`fit_percent` below
/// [`POOR_FIT_PERCENT`]): the solver may have converged, but a fit like this usually means
/// a units mistake (mm for m, degrees for radians), a mislabelled column or swapped inputs.
/// Channels of which the model predicts almost nothing (r.m.s. under [`QUIET_FRACTION`] of
/// the record's) are named apart: most often the drive does not excite them (roll under
/// in-phase inputs), so they hold only noise.
fn poor_fit_warnings(
    channels: &[ChannelResult],
    experiments: &[Experiment],
    fitted: &[Vec<Vec<f64>>],
) -> Vec<String> {
    let several = experiments.len() > 1;
    let spread = |v: &[f64]| -> f64 {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
    };
    let (mut quiet, mut poor) = (Vec::new(), Vec::new());
    // `channels` lists every experiment's channels in order: pair each with its records.
    let records = experiments
        .iter()
        .zip(fitted)
        .flat_map(|(e, f)| e.measured.iter().zip(f).map(move |(y, yh)| (e, y, yh)));
    for (c, (e, y, yh)) in channels.iter().zip(records) {
        if !(c.fit_percent.is_nan() || c.fit_percent < POOR_FIT_PERCENT) {
            continue;
        }
        let file = if several {
            format!(" of {}", e.label)
        } else {
            String::new()
        };
        // A response far from the data reads as a fit percent of many digits: compact.
        let pct = if c.fit_percent.abs() < 1e6 {
            format!("{:.1}", c.fit_percent)
        } else {
            format!("{:.2e}", c.fit_percent)
        };
        let label = format!("{}{file} ({pct} %)", c.name);
        if spread(yh) < QUIET_FRACTION * spread(y) {
            quiet.push(label);
        } else {
            poor.push(label);
        }
    }
    let mut out = Vec::new();
    if !poor.is_empty() {
        out.push(format!(
            "the fitted model explains little of {} (fit_percent below {POOR_FIT_PERCENT}): \
             check the units and names of those columns and of the u_ inputs (a units \
             mistake, a mislabelled column, swapped corners or an offset such as gravity in an \
             acceleration look like this)",
            poor.join(", ")
        ));
    }
    if !quiet.is_empty() {
        out.push(format!(
            "the fitted model predicts almost none of {} (its r.m.s. is under {} % of the \
             record's): a channel the drive does not excite (roll under in-phase inputs) \
             holds only noise — with --weighting rms such a channel inflates every error bar \
             (use --weighting noise or drop the column) — or its unit is far off (mm for m)",
            quiet.join(", "),
            100.0 * QUIET_FRACTION
        ));
    }
    out
}

/// Samples per period of the highest body mode below which a record is warned of.
const MODE_SAMPLES: f64 = 10.0;

/// Warnings for records sampled too slowly for the start vehicle: below [`MODE_SAMPLES`]
/// times its highest body mode (|λ| of the rig-mode state matrix over 2π) the samples
/// resolve the body's motion poorly (below twice it, not at all) — typically `t` written in
/// milliseconds, which makes a 5 kHz record read as 5 Hz.
fn rate_warnings(vehicle: &Vehicle, experiments: &[Experiment]) -> Vec<String> {
    let top = RigModel::new(vehicle).highest_mode_hz();
    experiments
        .iter()
        .filter(|e| top.is_finite() && 1.0 / e.dt < MODE_SAMPLES * top)
        .map(|e| {
            format!(
                "{}: the sample rate {:.4} Hz is below {MODE_SAMPLES} times the start \
                 vehicle's highest body mode ({top:.2} Hz), so the records resolve the body's \
                 motion poorly: is t in seconds?",
                e.label,
                1.0 / e.dt
            )
        })
        .collect()
}

/// Bound on the reconstruction bias, in standard errors, above which a fit warns.
pub const RECONSTRUCTION_BIAS_WARNING: f64 = 2.0;

/// Per experiment and channel, the start vehicle's reconstruction error
/// ([`crate::vehicle::model::interpolation_error`]): `(relative, absolute r.m.s.)`.
type Reconstruction = Vec<Option<Vec<(f64, f64)>>>;

/// Warnings for records whose content near Nyquist leaves the start vehicle's response off
/// through the reconstruction of the inputs between samples by more than
/// [`crate::vehicle::model::INTERPOLATION_WARNING`]
/// ([`crate::vehicle::model::interpolation_error`]): a bias of that order in the fitted
/// parameters, which `std_error` does not hold (a helper found the dampers 5e-4 to 7e-4 high
/// on 20 Hz content at 200 Hz, 1.2 to 6 standard errors, with the former Lagrange hold);
/// and the errors themselves, for the bound on that bias in standard errors once the
/// residuals are known (`None` for a non-linear vehicle or a record too long to check).
fn interpolation_warnings(
    vehicle: &Vehicle,
    experiments: &[Experiment],
) -> Result<(Vec<String>, Reconstruction), IdentError> {
    let mut out = Vec::new();
    let mut errors_all = Vec::with_capacity(experiments.len());
    if !vehicle.is_linear() {
        return Ok((out, vec![None; experiments.len()]));
    }
    let model = |err: crate::vehicle::VehicleError| IdentError::ModelFailure(err.to_string());
    for e in experiments {
        let u: Vec<&[f64]> = e.u.iter().map(Vec::as_slice).collect();
        let response =
            crate::vehicle::model::simulate(vehicle, e.dt, &u, &e.channels).map_err(model)?;
        let errors =
            crate::vehicle::model::interpolation_error(vehicle, e.dt, &u, &e.channels, &response)
                .map_err(model)?;
        let worst = errors.as_ref().and_then(|v| {
            v.iter()
                .zip(&e.channels)
                .map(|(&x, c)| (x, *c))
                .max_by(|a, b| a.0.total_cmp(&b.0))
        });
        if let Some((x, c)) =
            worst.filter(|(x, _)| *x > crate::vehicle::model::INTERPOLATION_WARNING)
        {
            out.push(format!(
                "{}: its content near the Nyquist frequency leaves the model's response about \
                 {x:.1e} off ({}; an estimate for smooth inputs) through the reconstruction of \
                 the inputs between samples, so the fitted parameters carry a bias of about \
                 that order (the dampers most) that std_error does not hold; a faster record \
                 helps",
                e.label,
                c.name(vehicle)
            ));
        }
        errors_all.push(errors.map(|v| {
            v.iter()
                .zip(&response)
                .map(|(&rel, y)| {
                    let rms = (y.iter().map(|x| x * x).sum::<f64>() / y.len().max(1) as f64).sqrt();
                    (rel, rel * rms)
                })
                .collect()
        }));
    }
    Ok((out, errors_all))
}

/// The first free parameter whose Jacobian column vanishes at `p`, if any.
fn invisible(problem: &VehicleFitProblem, p: &[f64]) -> Result<Option<usize>, IdentError> {
    let vis = problem.visibility(p)?;
    let rel: Vec<f64> = vis
        .iter()
        .zip(problem.scale())
        .map(|(v, s)| v * s)
        .collect();
    let max_rel = rel.iter().cloned().fold(0.0, f64::max);
    Ok(rel.iter().position(|r| r.is_nan() || *r <= 1e-9 * max_rel))
}

/// The first `len` samples of an experiment.
fn truncate(e: &Experiment, len: usize) -> Experiment {
    let cut = |v: &Vec<f64>| v[..len.min(v.len())].to_vec();
    Experiment {
        label: e.label.clone(),
        dt: e.dt,
        u: e.u.iter().map(cut).collect(),
        channels: e.channels.clone(),
        measured: e.measured.iter().map(cut).collect(),
    }
}

/// Reads a vehicle file and data files through [`crate::io`] and fits (the library entry of
/// `roadsim fit`, `roadsim batch` and the demo).
pub fn fit_files(
    vehicle: &std::path::Path,
    data: &[std::path::PathBuf],
    request: &FitRequest,
) -> crate::Result<FitOutcome> {
    let text = crate::io::read_text(vehicle)?;
    let v = Vehicle::from_toml(&text, vehicle)?;
    if data.is_empty() {
        return Err(IdentError::Invalid("no data files given".into()).into());
    }
    let required = v.input_columns();
    let req: Vec<&str> = required.iter().map(String::as_str).collect();
    // The response channels are optional, but a typo in one must not drop it silently.
    let responses: Vec<String> = Channel::all(&v).iter().map(|c| c.name(&v)).collect();
    let rec: Vec<&str> = responses.iter().map(String::as_str).collect();
    let mut experiments = Vec::with_capacity(data.len());
    let mut notes = Vec::new();
    for path in data {
        let ts = crate::io::read_timeseries_with(path, &req, &rec)?;
        notes.extend(near_misses(&ts, &required, &responses));
        experiments.push(experiment_from_series(&v, &ts)?);
    }
    let mut out = fit_vehicle(&v, experiments, request)?;
    out.json.warnings.extend(notes);
    Ok(out)
}

/// Warnings for the columns of `ts` that are neither inputs nor response channels but are
/// within two edits of a response channel the file lacks (e.g. `seat_acc` for `seat_az`):
/// ignored, as the contract says of other columns, but most likely a typo.
fn near_misses(ts: &crate::io::TimeSeries, inputs: &[String], responses: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    // Read columns and those ignored for what they hold (a misspelt channel with a dropout).
    for name in ts.names.iter().chain(&ts.ignored) {
        if inputs.contains(name) || responses.contains(name) {
            continue;
        }
        let close = responses
            .iter()
            .filter(|r| ts.column(r).is_none())
            .map(|r| (strsim::levenshtein(name, r), r))
            .filter(|(d, _)| *d <= 2)
            .min_by_key(|(d, _)| *d);
        if let Some((_, r)) = close {
            out.push(format!(
                "{}: column `{name}` is not a response channel of this vehicle and was ignored; \
                 did you mean `{r}`?",
                ts.path.display()
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A channel the model predicts almost nothing of (roll under in-phase inputs: the record
    /// is sensor noise) is named apart from one it predicts wrongly (a units or labelling
    /// mistake), and a well-fitted channel in neither.
    #[test]
    fn poor_fits_are_told_apart_from_unexcited_channels() {
        let n = 400;
        let signal: Vec<f64> = (0..n).map(|k| (0.05 * k as f64).sin()).collect();
        let noise: Vec<f64> = (0..n)
            .map(|k| 1e-4 * (((k * 7919) % 101) as f64 / 50.0 - 1.0))
            .collect();
        let wrong: Vec<f64> = signal.iter().map(|v| -v).collect();
        let exp = Experiment {
            label: "run.csv".into(),
            dt: 0.01,
            u: vec![vec![0.0; n]; 2],
            channels: vec![Channel::Bounce, Channel::Pitch, Channel::Roll],
            measured: vec![signal.clone(), signal.clone(), noise.clone()],
        };
        let fitted = vec![vec![signal.clone(), wrong.clone(), vec![0.0; n]]];
        let ch = |name: &str, measured: &[f64], fit: &[f64]| {
            let nr = nrmse(measured, fit);
            ChannelResult {
                name: name.into(),
                experiment: 0,
                nrmse: nr,
                fit_percent: 100.0 * (1.0 - nr),
                sigma: 1.0,
                residual_lag1: None,
                residual_tau: None,
            }
        };
        let channels = vec![
            ch("bounce", &signal, &signal),
            ch("pitch", &signal, &wrong),
            ch("roll", &noise, &fitted[0][2]),
        ];
        let w = poor_fit_warnings(&channels, &[exp], &fitted);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].starts_with("the fitted model explains little of pitch (")
                && !w[0].contains("roll")
                && !w[0].contains("bounce"),
            "{}",
            w[0]
        );
        assert!(
            w[1].starts_with("the fitted model predicts almost none of roll (")
                && w[1].contains("--weighting noise"),
            "{}",
            w[1]
        );
    }
}
