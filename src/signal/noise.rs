//! Seeded white noise through a shaping filter (the paper's technique 2).
//!
//! Each channel draws independent Gaussian samples of variance `rate / 2` — a sampled white
//! noise of one-sided PSD 1 unit²/Hz, the paper's `S_nn = 1` — from its own ChaCha8 stream
//! (`ChaCha8Rng::seed_from_u64(seed)` with stream = channel index), and plays them through
//! the discretised `H(s)`, so the output's one-sided PSD is `|H(j2πf)|²` (up to the cubic
//! hold's droop near Nyquist, see [`super::tf`]). Same seed, same samples, on any machine;
//! channels are generated in parallel.
//!
//! By default the filter runs over a warm-up of ten slowest-pole time constants before the
//! first returned sample, so the record is stationary from its start; a warm-up of zero gives
//! a record that starts from rest.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use super::tf::TransferFunction;
use super::SignalError;

/// Settings of [`filtered_noise`].
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSettings {
    /// Record duration, s.
    pub duration_s: f64,
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// Random seed.
    pub seed: u64,
    /// Number of independent channels.
    pub channels: usize,
    /// Warm-up, s; `None`: ten time constants of the slowest pole (at most 600 s).
    pub warmup_s: Option<f64>,
}

/// A filtered-noise record.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseRecord {
    /// Time, s, from 0.
    pub t: Vec<f64>,
    /// One output per channel (the filter's unit, e.g. m).
    pub channels: Vec<Vec<f64>>,
    /// Warm-up actually used, s.
    pub warmup_s: f64,
}

/// White Gaussian noise of one-sided PSD 1 unit²/Hz at `rate_hz` (variance `rate_hz / 2`):
/// `len` samples of channel `channel` of `seed`.
pub fn white_noise(
    seed: u64,
    channel: u64,
    len: usize,
    rate_hz: f64,
) -> Result<Vec<f64>, SignalError> {
    let normal = Normal::new(0.0, (rate_hz / 2.0).sqrt())
        .map_err(|e| SignalError::Invalid(format!("noise distribution: {e}")))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(channel);
    Ok((0..len).map(|_| normal.sample(&mut rng)).collect())
}

/// The default warm-up for `tf`: 10 / min |Re(pole)|, capped at 600 s (0 for a gain).
pub fn default_warmup(tf: &TransferFunction) -> Result<f64, SignalError> {
    let poles = tf.poles()?;
    let slowest = poles.iter().map(|p| -p.re).fold(f64::INFINITY, f64::min);
    Ok(if poles.is_empty() {
        0.0
    } else {
        (10.0 / slowest).min(600.0)
    })
}

impl NoiseSettings {
    /// Checks the settings that do not depend on the filter (rate, duration, channels,
    /// warm-up; 16 to 5e8 samples); returns the record length, samples.
    pub fn validate(&self) -> Result<usize, SignalError> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(SignalError::Invalid(format!(
                "rate must be positive (Hz), got {}",
                self.rate_hz
            )));
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(SignalError::Invalid(format!(
                "duration must be positive (s), got {}",
                self.duration_s
            )));
        }
        if self.channels == 0 {
            return Err(SignalError::Invalid("need at least one channel".into()));
        }
        let samples = (self.duration_s * self.rate_hz).round();
        if samples > MAX_SAMPLES as f64 {
            return Err(SignalError::Invalid(format!(
                "duration × rate gives {samples:.3e} samples, more than the 5e8 supported"
            )));
        }
        let len = samples as usize;
        if len < 16 {
            return Err(SignalError::TooShort {
                what: "a noise record (duration × rate)",
                needed: 16,
                got: len,
            });
        }
        if let Some(w) = self.warmup_s {
            if !(w.is_finite() && w >= 0.0) {
                return Err(SignalError::Invalid(format!(
                    "warm-up must be non-negative (s), got {w}"
                )));
            }
            self.warmup_samples(len, w)?;
        }
        Ok(len)
    }

    /// The warm-up in samples for a record of `len` samples, checking that the two together
    /// stay within the 5e8 samples supported.
    fn warmup_samples(&self, len: usize, warmup_s: f64) -> Result<usize, SignalError> {
        let skip = (warmup_s * self.rate_hz).round();
        if skip + len as f64 > MAX_SAMPLES as f64 {
            return Err(SignalError::Invalid(format!(
                "warm-up {warmup_s} s and duration × rate give {:.3e} samples, more than the \
                 5e8 supported",
                skip + len as f64
            )));
        }
        Ok(skip as usize)
    }
}

/// Most samples a channel may have, warm-up included (4 GB of f64 per buffer).
const MAX_SAMPLES: usize = 500_000_000;

/// Seeded white noise through `tf` (see the module documentation). `tf` must be stable.
pub fn filtered_noise(
    tf: &TransferFunction,
    s: &NoiseSettings,
) -> Result<NoiseRecord, SignalError> {
    let len = s.validate()?;
    if let Some(p) = tf.poles()?.iter().find(|p| p.re >= 0.0) {
        return Err(SignalError::Unstable { re: p.re, im: p.im });
    }
    let warmup_s = match s.warmup_s {
        Some(w) => w,
        None => default_warmup(tf)?,
    };
    let skip = s.warmup_samples(len, warmup_s)?;
    let dt = 1.0 / s.rate_hz;
    let filter = tf.discretize(dt)?;
    let channels = (0..s.channels)
        .into_par_iter()
        .map(|c| {
            let u = white_noise(s.seed, c as u64, len + skip, s.rate_hz)?;
            let mut y = vec![0.0; u.len()];
            filter.filter(&u, &mut y)?;
            y.drain(..skip);
            Ok(y)
        })
        .collect::<Result<Vec<_>, SignalError>>()?;
    Ok(NoiseRecord {
        t: (0..len).map(|k| k as f64 * dt).collect(),
        channels,
        warmup_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::stats::{correlation_coefficient, mean, variance};

    #[test]
    fn white_noise_has_unit_one_sided_psd_variance_and_is_reproducible() {
        let rate = 1000.0;
        let x = white_noise(7, 0, 400_000, rate).unwrap();
        let v = variance(&x);
        // Standard error of a variance estimate: sqrt(2/N) ≈ 0.22 %; allow 4.5 sigma.
        assert!((v / (rate / 2.0) - 1.0).abs() < 0.01, "{v}");
        assert!(mean(&x).abs() < 4.5 * (v / 4e5).sqrt());
        assert_eq!(x[..100], white_noise(7, 0, 100, rate).unwrap()[..]);
        let y = white_noise(7, 1, 400_000, rate).unwrap();
        assert!(correlation_coefficient(&x, &y).unwrap().abs() < 4.5 / (4e5f64).sqrt());
    }

    /// Output variance of a first-order lag k/(s + p) driven by one-sided PSD 1:
    /// ∫₀^∞ k²/((2πf)² + p²) df = k² / (4p).
    #[test]
    fn first_order_output_variance_matches_closed_form() {
        let (k, p) = (3.0, 20.0);
        let tf = TransferFunction::new(vec![k], vec![1.0, p]).unwrap();
        let s = NoiseSettings {
            duration_s: 400.0,
            rate_hz: 2000.0,
            seed: 3,
            channels: 2,
            warmup_s: None,
        };
        let rec = filtered_noise(&tf, &s).unwrap();
        let expect = k * k / (4.0 * p);
        for ch in &rec.channels {
            let v = variance(ch);
            // ~ 800 000 samples with correlation time 1/p = 0.05 s: about 8000 independent
            // blocks, relative standard error ~ sqrt(2/8000) ≈ 1.6 %; allow 5 %.
            assert!((v / expect - 1.0).abs() < 0.05, "{v} vs {expect}");
        }
        let again = filtered_noise(&tf, &s).unwrap();
        assert_eq!(rec, again);
        assert!(filtered_noise(
            &TransferFunction::new(vec![1.0], vec![1.0, -1.0]).unwrap(),
            &s
        )
        .is_err());
    }
}
