//! Drive-signal iteration, as today's road simulators do it (MTS RPC-style "remote
//! parameter control"): identify the rig, invert it, and correct the drive until the recorded
//! spindle accelerations reproduce the field targets.
//!
//! 1. Play a seeded random drive ([`super::frf::random_drive`]) and estimate the FRF matrix
//!    H (drive → spindle acceleration) with the H1 estimator ([`super::frf::estimate_h1`]).
//!    H is formed as `−ω²` times the H1 estimate from drive to spindle *displacement* (the
//!    same spindle's displacement transducer; exact, since the acceleration is the
//!    displacement's second derivative): the displacement FRF is flat, while the ω² slope of
//!    an acceleration FRF biases the lowest Welch lines through Hann leakage (by about 30 %
//!    at 1 Hz with 0.5 Hz lines).
//! 2. Form the regularised inverse K ≈ H⁻¹ ([`super::frf::Frf::regularised_inverse`]).
//! 3. Start from `d₀ = w · K target`, then iterate `d_{k+1} = d_k + β w · K (target −
//!    response_k)`, playing each drive on the rig from rest. `w` ([`drive_window`]) fades the
//!    drive in and out over [`IterationSettings::fade_s`] (0.5 s by default): the inverse of an acceleration FRF is a non-causal double
//!    integrator whose output need not be zero at the start, and the rig must start from
//!    rest (a drive starting away from zero would be a step).
//!
//! Each iteration reports the r.m.s. error `‖achieved − target‖ / ‖target‖` over all corners
//! and the paper's figure of merit, the (Pearson) correlation coefficient between field and
//! laboratory spindle acceleration at each corner (the worst corner is reported). The
//! tolerance applies to every corner: the iteration is judged by the worst corner's own
//! relative error (the overall error is never larger), so that one corner with a large
//! target cannot hide the others. The loop — owned by [`iterate`], the problem
//! ([`DriveIterator`]) being separate — stops with [`IterationStatus::Converged`] when the
//! worst corner's error is at most the tolerance, with [`IterationStatus::Stalled`] when it
//! failed to decrease twice in a row, or with [`IterationStatus::MaxIterations`]. The best
//! drive seen (lowest worst-corner error) is returned; when it reaches the tolerance but
//! exceeds an actuator limit (which the simulated rig flags but does not enforce, as a real
//! rig's interlocks would) the status is [`IterationStatus::LimitsExceeded`].

use serde::Serialize;

use super::frf::{estimate_h1, random_drive, Frf, InverseFrf};
use super::plant::{RigPlant, RigResponse};
use super::RigError;

/// Settings of drive iteration (validated by [`IterationSettings::validate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationSettings {
    /// Largest number of drives played after the initial one (0: the initial drive only,
    /// the regularised inverse FRF applied to the target).
    pub max_iterations: usize,
    /// Stop when every corner's relative r.m.s. error is at most this (0 < tol < 1).
    pub tolerance: f64,
    /// Iteration gain β (0 < β ≤ 1).
    pub gain: f64,
    /// Relative Tikhonov regularisation α of the inverse (≥ 0).
    pub regularisation: f64,
    /// Correction band, Hz; `None`: 0.5 Hz to min(50 Hz, 0.4 × rate).
    pub band: Option<(f64, f64)>,
    /// FRF Welch segment length (samples); `None`: the power of two nearest rate / 0.5 Hz.
    pub frf_segment: Option<usize>,
    /// Number of Welch averages (segments at 50 % overlap) of the FRF estimate (≥ 4).
    pub frf_averages: usize,
    /// R.m.s. of the random identification drive, m.
    pub frf_drive_rms: f64,
    /// Seed of the random identification drive.
    pub seed: u64,
    /// Length of the half-cosine fades at the start and end of the drive corrections, s
    /// (> 0; [`drive_window`]): the rig starts and ends at rest. Inside the fades the drive
    /// cannot follow the target, so a target that does not fade in and out itself keeps an
    /// error there.
    pub fade_s: f64,
}

impl Default for IterationSettings {
    fn default() -> Self {
        Self {
            max_iterations: 10,
            tolerance: 0.01,
            gain: 0.9,
            regularisation: 1e-3,
            band: None,
            frf_segment: None,
            frf_averages: 40,
            frf_drive_rms: 0.005,
            seed: 1971,
            fade_s: 0.5,
        }
    }
}

impl IterationSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), RigError> {
        let bad = |name: &'static str, msg: String| Err(RigError::Setting { name, msg });
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return bad(
                "tolerance",
                format!("must be in (0, 1), got {}", self.tolerance),
            );
        }
        if !(self.gain > 0.0 && self.gain <= 1.0) {
            return bad("gain", format!("must be in (0, 1], got {}", self.gain));
        }
        if !(self.regularisation.is_finite() && self.regularisation >= 0.0) {
            return bad(
                "regularisation",
                format!("must be non-negative, got {}", self.regularisation),
            );
        }
        if let Some((lo, hi)) = self.band {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
                return bad("band", format!("need 0 < low < high, got {lo}..{hi} Hz"));
            }
        }
        if self.frf_averages < 4 {
            return bad(
                "frf_averages",
                format!("must be at least 4, got {}", self.frf_averages),
            );
        }
        if !(self.fade_s.is_finite() && self.fade_s > 0.0) {
            return bad("fade", format!("must be positive (s), got {}", self.fade_s));
        }
        if !(self.frf_drive_rms.is_finite() && self.frf_drive_rms > 0.0) {
            return bad(
                "frf_drive_rms",
                format!("must be positive, got {}", self.frf_drive_rms),
            );
        }
        Ok(())
    }

    /// The fade ([`IterationSettings::fade_s`]) in samples at `rate` (Hz) for a record of
    /// `len` samples: from one sample to half the record, else an error naming `fade`.
    pub fn fade_samples(&self, rate: f64, len: usize) -> Result<usize, RigError> {
        let fade = (self.fade_s * rate).round();
        if fade < 1.0 || 2.0 * fade > len as f64 {
            return Err(RigError::Setting {
                name: "fade",
                msg: format!(
                    "must be between one sample and half the record ({} to {} s), got {} s",
                    1.0 / rate,
                    0.5 * len as f64 / rate,
                    self.fade_s
                ),
            });
        }
        Ok(fade as usize)
    }

    /// Checks the correction band against the sample rate `rate` (Hz): its top must lie
    /// below the Nyquist frequency, where the record holds nothing to correct.
    pub fn validate_at(&self, rate: f64) -> Result<(), RigError> {
        self.validate()?;
        let (_, hi) = self.band_at(rate);
        if hi >= 0.5 * rate {
            return Err(RigError::Setting {
                name: "band",
                msg: format!(
                    "the top {hi} Hz is not below the Nyquist frequency {} Hz of the {rate} Hz \
                     target",
                    0.5 * rate
                ),
            });
        }
        Ok(())
    }

    /// The correction band at `rate` Hz.
    pub fn band_at(&self, rate: f64) -> (f64, f64) {
        self.band.unwrap_or((0.5, (0.4 * rate).min(50.0)))
    }

    /// The FRF segment length at `rate` Hz.
    pub fn segment_at(&self, rate: f64) -> usize {
        self.frf_segment
            .unwrap_or_else(|| ((rate / 0.5).log2().round().exp2() as usize).max(64))
    }
}

/// How drive iteration ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IterationStatus {
    /// The error reached the tolerance.
    Converged,
    /// The iteration budget ran out first.
    MaxIterations,
    /// The error failed to decrease twice in a row.
    Stalled,
    /// The error reached the tolerance, but the drive exceeds an actuator limit (stroke,
    /// velocity or force), so a real rig could not play it.
    LimitsExceeded,
}

impl IterationStatus {
    /// The name used in `rig.json` (`converged`, `max_iterations`, `stalled`,
    /// `limits_exceeded`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::MaxIterations => "max_iterations",
            Self::Stalled => "stalled",
            Self::LimitsExceeded => "limits_exceeded",
        }
    }
}

/// Serialised as [`IterationStatus::as_str`], the one place the names are spelled.
impl serde::Serialize for IterationStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// One played drive.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationRecord {
    /// ‖achieved − target‖ / ‖target‖ over all corners.
    pub rms_error: f64,
    /// Worst-corner correlation coefficient between target and achieved acceleration.
    pub correlation: f64,
    /// Correlation coefficient per corner.
    pub corner_correlation: Vec<f64>,
    /// Relative r.m.s. error per corner.
    pub corner_rms_error: Vec<f64>,
}

impl IterationRecord {
    /// The corner (index) with the largest relative r.m.s. error, and that error (what the
    /// tolerance applies to; NaN counts as largest). `(0, 0.0)` without corners.
    pub fn worst(&self) -> (usize, f64) {
        self.corner_rms_error
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, 0.0),
                |a, (i, e)| if e.is_nan() || e > a.1 { (i, e) } else { a },
            )
    }

    /// The largest relative r.m.s. error of any corner ([`IterationRecord::worst`]).
    pub fn worst_error(&self) -> f64 {
        self.worst().1
    }
}

/// Relative r.m.s. error and correlation of `achieved` against `target` (per corner and
/// overall).
pub fn compare(target: &[Vec<f64>], achieved: &[Vec<f64>]) -> IterationRecord {
    let mut num = 0.0;
    let mut den = 0.0;
    let mut corr = Vec::with_capacity(target.len());
    let mut cerr = Vec::with_capacity(target.len());
    for (t, a) in target.iter().zip(achieved) {
        let e2: f64 = t.iter().zip(a).map(|(t, a)| (a - t) * (a - t)).sum();
        let t2: f64 = t.iter().map(|t| t * t).sum();
        num += e2;
        den += t2;
        cerr.push(if t2 > 0.0 {
            (e2 / t2).sqrt()
        } else {
            f64::INFINITY
        });
        corr.push(pearson(t, a));
    }
    IterationRecord {
        rms_error: if den > 0.0 {
            (num / den).sqrt()
        } else {
            f64::INFINITY
        },
        correlation: corr.iter().cloned().fold(f64::INFINITY, f64::min),
        corner_correlation: corr,
        corner_rms_error: cerr,
    }
}

/// Pearson correlation coefficient (0 when either record is constant).
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return 0.0;
    }
    let ma = a[..n].iter().sum::<f64>() / n as f64;
    let mb = b[..n].iter().sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a[..n].iter().zip(&b[..n]) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa > 0.0 && sbb > 0.0 {
        // √saa √sbb, not √(saa sbb): the product underflows for records of 1e-100.
        sab / (saa.sqrt() * sbb.sqrt())
    } else {
        0.0
    }
}

/// The drive-iteration problem: the rig, its identified inverse, the target, and the
/// current drive with its response. One [`DriveIterator::step`] is one correction and play.
#[derive(Debug, Clone)]
pub struct DriveIterator<'a> {
    plant: &'a RigPlant,
    inverse: InverseFrf,
    target: Vec<Vec<f64>>,
    gain: f64,
    window: Vec<f64>,
    /// The current drive per actuator, m.
    pub drive: Vec<Vec<f64>>,
    /// The rig's response to the current drive.
    pub response: RigResponse,
    /// Its comparison with the target.
    pub record: IterationRecord,
}

impl<'a> DriveIterator<'a> {
    /// Plays the initial drive `d₀ = w · K target`, `w` fading over `fade` samples at each
    /// end.
    pub fn new(
        plant: &'a RigPlant,
        inverse: InverseFrf,
        target: Vec<Vec<f64>>,
        gain: f64,
        fade: usize,
    ) -> Result<Self, RigError> {
        let len = target.first().map_or(0, Vec::len);
        let window = drive_window(len, fade);
        let mut drive = inverse.apply(&target);
        for d in &mut drive {
            for (d, w) in d.iter_mut().zip(&window) {
                *d *= w;
            }
        }
        let response = plant.play(&drive)?;
        let record = compare(&target, &response.acceleration);
        Ok(Self {
            plant,
            inverse,
            target,
            gain,
            window,
            drive,
            response,
            record,
        })
    }

    /// One iteration: `d ← d + β w · K (target − response)`, then plays it.
    pub fn step(&mut self) -> Result<(), RigError> {
        let err: Vec<Vec<f64>> = self
            .target
            .iter()
            .zip(&self.response.acceleration)
            .map(|(t, a)| t.iter().zip(a).map(|(t, a)| t - a).collect())
            .collect();
        let corr = self.inverse.apply(&err);
        for (d, c) in self.drive.iter_mut().zip(&corr) {
            for ((d, c), w) in d.iter_mut().zip(c).zip(&self.window) {
                *d += self.gain * w * c;
            }
        }
        self.response = self.plant.play(&self.drive)?;
        self.record = compare(&self.target, &self.response.acceleration);
        Ok(())
    }
}

/// The outcome of drive iteration.
#[derive(Debug, Clone)]
pub struct DriveIteration {
    /// How it ended.
    pub status: IterationStatus,
    /// One record per played drive (the initial one first).
    pub history: Vec<IterationRecord>,
    /// Index into `history` of the returned (best) drive.
    pub best: usize,
    /// The best drive per actuator, m.
    pub drive: Vec<Vec<f64>>,
    /// The rig's response to it.
    pub response: RigResponse,
    /// The FRF estimate used.
    pub frf: Frf,
}

/// Identifies the rig's FRF from a random drive (see the module documentation).
pub fn identify(plant: &RigPlant, settings: &IterationSettings) -> Result<Frf, RigError> {
    let rate = plant.rate();
    settings.validate_at(rate)?;
    let seg = settings.segment_at(rate);
    let len = seg * (settings.frf_averages + 1) / 2;
    let band = settings.band_at(rate);
    let hi = (band.1 * 1.5).min(0.45 * rate);
    let drive = random_drive(
        plant.len(),
        len,
        rate,
        (band.0 / 2.0, hi),
        settings.frf_drive_rms,
        settings.seed,
    );
    let resp = plant.play(&drive)?;
    let mut frf = estimate_h1(&drive, &resp.displacement, seg, rate)?;
    for (h, f) in frf.h.iter_mut().zip(&frf.freqs) {
        let w2 = (2.0 * std::f64::consts::PI * f).powi(2);
        *h *= rustfft::num_complex::Complex::new(-w2, 0.0);
    }
    Ok(frf)
}

/// The fade-in / fade-out window applied to drive corrections: half-cosine over `taper`
/// samples at each end, 1 in between.
pub fn drive_window(len: usize, taper: usize) -> Vec<f64> {
    let nt = taper.min(len / 2);
    (0..len)
        .map(|k| {
            let e = k.min(len - 1 - k);
            if e < nt {
                0.5 - 0.5 * (std::f64::consts::PI * e as f64 / nt as f64).cos()
            } else {
                1.0
            }
        })
        .collect()
}

/// Runs drive iteration on `plant` towards `target` (spindle acceleration per actuator,
/// m/s², sampled at the plant's rate).
pub fn iterate(
    plant: &RigPlant,
    target: &[Vec<f64>],
    settings: &IterationSettings,
) -> Result<DriveIteration, RigError> {
    settings.validate()?;
    let m = plant.len();
    if target.len() != m {
        return Err(RigError::Setting {
            name: "target",
            msg: format!("expected {m} target channels, got {}", target.len()),
        });
    }
    let len = target[0].len();
    if len < 16 || target.iter().any(|t| t.len() != len) {
        return Err(RigError::Setting {
            name: "target",
            msg: "target channels must have equal length of at least 16 samples".into(),
        });
    }
    for (name, t) in plant.names().iter().zip(target) {
        if t.iter().any(|v| !v.is_finite()) {
            return Err(RigError::Setting {
                name: "target",
                msg: format!("a_{name} has non-finite values"),
            });
        }
        if t.iter().all(|v| *v == 0.0) {
            return Err(RigError::Setting {
                name: "target",
                msg: format!("a_{name} is identically zero"),
            });
        }
    }
    let fade = settings.fade_samples(plant.rate(), len)?;
    let frf = identify(plant, settings)?;
    let inverse = frf.regularised_inverse(settings.regularisation, settings.band_at(plant.rate()));
    let mut it = DriveIterator::new(plant, inverse, target.to_vec(), settings.gain, fade)?;
    let mut history = vec![it.record.clone()];
    let mut best = (0, it.drive.clone(), it.response.clone());
    let mut worse = 0;
    let mut status = IterationStatus::MaxIterations;
    if it.record.worst_error() <= settings.tolerance {
        status = IterationStatus::Converged;
    } else {
        for _ in 0..settings.max_iterations {
            let previous = it.record.worst_error();
            it.step()?;
            history.push(it.record.clone());
            let now = it.record.worst_error();
            if now < history[best.0].worst_error() {
                best = (history.len() - 1, it.drive.clone(), it.response.clone());
            }
            if now <= settings.tolerance {
                status = IterationStatus::Converged;
                break;
            }
            worse = if now >= previous { worse + 1 } else { 0 };
            if worse >= 2 {
                status = IterationStatus::Stalled;
                break;
            }
        }
    }
    if status == IterationStatus::Converged && !best.2.limits.is_empty() {
        status = IterationStatus::LimitsExceeded;
    }
    Ok(DriveIteration {
        status,
        history,
        best: best.0,
        drive: best.1,
        response: best.2,
        frf,
    })
}
