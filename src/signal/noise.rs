//! Seeded white noise through a shaping filter (the paper's technique 2).
//!
//! Each channel draws independent Gaussian samples of variance `rate / 2` — a sampled white
//! noise of one-sided PSD 1 unit²/Hz, the paper's `S_nn = 1` — from its own ChaCha8 stream
//! (`ChaCha8Rng::seed_from_u64(seed)` with stream = channel index), and plays them through
//! the discretised `H(s)`, so the output's one-sided PSD is `|H(j2πf)|²` up to the Nyquist
//! frequency. The discretisation's cubic hold alone would droop there (to about half the
//! power at 0.3–0.5 fs: it interpolates the samples with a cubic kernel whose spectrum falls
//! off, see [`held_response`]); a 65-tap symmetric FIR fitted to the ratio
//! `|H| / |H_d|` ([`droop_equaliser`]) shapes the white samples first. Same seed, same
//! samples, on any machine; channels are generated in parallel.
//!
//! By default the filter runs over a warm-up of ten slowest-pole time constants before the
//! first returned sample, so the record is stationary from its start; a warm-up of zero gives
//! a record that starts from rest.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use super::tf::{TransferFunction, C64};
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
    /// Plain-language warnings (e.g. where the output PSD cannot follow `|H|²`).
    pub warnings: Vec<String>,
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

/// Longest default warm-up, s.
pub const MAX_WARMUP_S: f64 = 600.0;

/// The warm-up ten time constants of the slowest pole take, 10 / min |Re(pole)| (s; 0 for
/// a gain), before [`default_warmup`] caps it at [`MAX_WARMUP_S`].
pub fn full_warmup(tf: &TransferFunction) -> Result<f64, SignalError> {
    let poles = tf.poles()?;
    let slowest = poles.iter().map(|p| -p.re).fold(f64::INFINITY, f64::min);
    Ok(if poles.is_empty() {
        0.0
    } else {
        10.0 / slowest
    })
}

/// The default warm-up for `tf`: [`full_warmup`] capped at [`MAX_WARMUP_S`].
pub fn default_warmup(tf: &TransferFunction) -> Result<f64, SignalError> {
    Ok(full_warmup(tf)?.min(MAX_WARMUP_S))
}

impl NoiseSettings {
    /// Checks the settings that do not depend on the filter (rate, duration, channels,
    /// warm-up; 16 to 5e8 samples, warm-up included, and at most 5e7 output values, samples ×
    /// channels); returns the record length, samples.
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
        let values = samples * self.channels as f64;
        if values > MAX_VALUES as f64 {
            return Err(SignalError::Invalid(format!(
                "duration × rate × channels gives {values:.3e} output values, more than the \
                 5e7 supported (each takes about 150 bytes of memory until written)"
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

/// Half-length `M` of the symmetric FIR (2M + 1 taps) that equalises the cubic hold's droop.
pub const EQUALISER_HALF: usize = 32;

/// Largest gain the equaliser is fitted to (twice the hold's own droop at Nyquist, where
/// `K(π) ≈ 0.6`). Near the Nyquist frequency a filter's response to sampled input is real
/// (its images cancel the imaginary part), so for a slowly rolling-off `H` (a first-order
/// lag) `|H_d|` falls far below `|H|` there; matching that would boost the noise at Nyquist
/// many times over.
pub const EQUALISER_MAX_GAIN: f64 = 2.0;

/// Aliases `m = −MAX_ALIAS ..= MAX_ALIAS` summed in [`held_response`].
pub const MAX_ALIAS: i32 = 200;

/// `K(θ) = ∫ φ(x) e^{−jθx} dx` of the 4-point cubic Lagrange interpolation kernel `φ` that
/// the filter's hold applies to the samples ([`super::lti`]), `θ = ωT` (rad per sample).
/// `φ` is even, with `φ(x) = (x² − 1)(x − 2)/2` on [0, 1] and `−(x − 1)(x − 2)(x − 3)/6` on
/// [1, 2], so `K` is real: `2 ∫₀² φ(x) cos(θx) dx`, integrated in closed form. `K(0) = 1`, and
/// `Σ_m K(θ + 2πm) = 1` (the kernel interpolates).
pub fn hold_kernel(theta: f64) -> f64 {
    // Cubic pieces as (offset, coefficients of p(x) = c0 + c1 x + c2 x² + c3 x³).
    const PIECES: [(f64, f64, [f64; 4]); 2] = [
        // (x² − 1)(x − 2)/2 = (x³ − 2x² − x + 2)/2
        (0.0, 1.0, [1.0, -0.5, -1.0, 0.5]),
        // −(x − 1)(x − 2)(x − 3)/6 = −(x³ − 6x² + 11x − 6)/6
        (1.0, 2.0, [1.0, -11.0 / 6.0, 1.0, -1.0 / 6.0]),
    ];
    let mut total = 0.0;
    for (a, b, c) in PIECES {
        let p = |x: f64| c[0] + x * (c[1] + x * (c[2] + x * c[3]));
        if theta.abs() < 1e-3 {
            // Gauss–Legendre, 4 nodes (exact for degree 7; cos is within 1e-13 of its
            // degree-4 Taylor polynomial here).
            const X: [f64; 4] = [
                -0.861_136_311_594_052_6,
                -0.339_981_043_584_856_3,
                0.339_981_043_584_856_3,
                0.861_136_311_594_052_6,
            ];
            const W: [f64; 4] = [
                0.347_854_845_137_453_9,
                0.652_145_154_862_546_1,
                0.652_145_154_862_546_1,
                0.347_854_845_137_453_9,
            ];
            let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
            for (x, w) in X.iter().zip(W) {
                let t = mid + half * x;
                total += half * w * p(t) * (theta * t).cos();
            }
        } else {
            // ∫ p cos(θx) = p S/θ + p′ C/θ² − p″ S/θ³ − p‴ C/θ⁴, S = sin θx, C = cos θx.
            let d1 = |x: f64| c[1] + x * (2.0 * c[2] + x * 3.0 * c[3]);
            let d2 = |x: f64| 2.0 * c[2] + 6.0 * c[3] * x;
            let d3 = 6.0 * c[3];
            let anti = |x: f64| {
                let (sn, cs) = (theta * x).sin_cos();
                p(x) * sn / theta + d1(x) * cs / theta.powi(2)
                    - d2(x) * sn / theta.powi(3)
                    - d3 * cs / theta.powi(4)
            };
            total += anti(b) - anti(a);
        }
    }
    2.0 * total
}

/// The response of the filter's discretisation to sampled input at `theta = ωT` (rad per
/// sample, 0 ≤ θ ≤ π): the hold reconstructs the samples with the kernel `φ`, and the state
/// is propagated exactly, so `H_d(θ) = Σ_m H(j(θ + 2πm)/T) K(θ + 2πm)`. The feed-through
/// `D` of a proper `H` contributes exactly `D` (`Σ_m K = 1`); the strictly proper rest
/// decays, and `|m| ≤` [`MAX_ALIAS`] is summed.
pub fn held_response(tf: &TransferFunction, dt: f64, theta: f64) -> C64 {
    let d = if tf.num.len() == tf.den.len() {
        tf.num[0] / tf.den[0]
    } else {
        0.0
    };
    let mut sum = C64::new(d, 0.0);
    for m in -MAX_ALIAS..=MAX_ALIAS {
        let th = theta + 2.0 * std::f64::consts::PI * f64::from(m);
        let k = hold_kernel(th);
        let h = tf.eval(C64::new(0.0, th / dt)) - d;
        sum += h * k;
    }
    sum
}

/// The symmetric FIR `e[−M..=M]` (`M` = [`EQUALISER_HALF`]) whose response
/// `E(θ) = e₀ + 2 Σ e_m cos mθ` fits `|H(jθ/T)| / |H_d(θ)|` by least squares on 0 ≤ θ ≤ π:
/// white noise through `e` and then the discretised filter has the one-sided PSD
/// `|E|² |H_d|² ≈ |H|²` up to the Nyquist frequency, where the hold alone droops (to about
/// half the power at 0.3–0.5 fs). Returns the taps `e[−M], …, e[M]`.
pub fn droop_equaliser(tf: &TransferFunction, dt: f64) -> Result<Vec<f64>, SignalError> {
    const GRID: usize = 1024;
    let m = EQUALISER_HALF;
    let mut a = nalgebra::DMatrix::zeros(GRID, m + 1);
    let mut r = nalgebra::DVector::zeros(GRID);
    for i in 0..GRID {
        let theta = std::f64::consts::PI * (i as f64 + 0.5) / GRID as f64;
        let hd = held_response(tf, dt, theta).norm();
        let h = tf.eval(C64::new(0.0, theta / dt)).norm();
        // Where the response under- or overflows leave the hold alone (ratio 1).
        let ratio = if hd > 0.0 && h.is_finite() && hd.is_finite() {
            h / hd
        } else {
            1.0
        };
        r[i] = if ratio.is_finite() {
            ratio.min(EQUALISER_MAX_GAIN)
        } else {
            1.0
        };
        a[(i, 0)] = 1.0;
        for j in 1..=m {
            a[(i, j)] = 2.0 * (j as f64 * theta).cos();
        }
    }
    let c = a
        .svd(true, true)
        .solve(&r, 1e-12)
        .map_err(|e| SignalError::Invalid(format!("droop equaliser: {e}")))?;
    let mut taps = vec![0.0; 2 * m + 1];
    for j in 0..=m {
        taps[m + j] = c[j];
        taps[m - j] = c[j];
    }
    Ok(taps)
}

/// The band edge (fraction of the Nyquist frequency) up to which [`equalisation_shortfall`]
/// checks the output PSD.
pub const CHECKED_BAND: f64 = 0.96;

/// Largest deviation (dB) of the output PSD from `|H|²` that [`equalisation_shortfall`]
/// tolerates.
pub const SHORTFALL_DB: f64 = 1.0;

/// Where the equalised output PSD `|E H_d|²` misses `|H|²` by more than [`SHORTFALL_DB`]
/// below [`CHECKED_BAND`] of the Nyquist frequency: `(first frequency, worst deviation in
/// dB, its frequency)`, Hz. A filter that rolls off as `1/s` (one more pole than zeros) has
/// a held response whose aliases cancel towards Nyquist, so no equaliser within
/// [`EQUALISER_MAX_GAIN`] matches it there.
pub fn equalisation_shortfall(
    tf: &TransferFunction,
    dt: f64,
    taps: &[f64],
) -> Option<(f64, f64, f64)> {
    const GRID: usize = 240;
    let m = taps.len() / 2;
    let mut first = None;
    let mut worst = (0.0_f64, 0.0_f64);
    for i in 1..=GRID {
        let theta = std::f64::consts::PI * CHECKED_BAND * i as f64 / GRID as f64;
        let h = tf.eval(C64::new(0.0, theta / dt)).norm();
        // E(θ) = e₀ + 2 Σ e_m cos mθ (symmetric taps).
        let e = taps[m]
            + 2.0
                * (1..=m)
                    .map(|j| taps[m + j] * (j as f64 * theta).cos())
                    .sum::<f64>();
        let got = (e * held_response(tf, dt, theta)).norm();
        if !(h > 0.0 && h.is_finite() && got.is_finite()) {
            continue;
        }
        let db = 20.0 * (got / h).log10();
        let f = theta / (std::f64::consts::TAU * dt);
        if db.abs() > SHORTFALL_DB && first.is_none() {
            first = Some(f);
        }
        if db.abs() > worst.0.abs() {
            worst = (db, f);
        }
    }
    first.map(|f| (f, worst.0, worst.1))
}

/// Most samples a channel may have, warm-up included (4 GB of f64 per buffer).
const MAX_SAMPLES: usize = 500_000_000;

/// Largest number of output values (samples × channels): the record is held in memory
/// until it is written (about 150 bytes per value with the CSV encoding).
const MAX_VALUES: usize = 50_000_000;

/// Checks that the record and its squares (variance, PSD, histograms) are finite normal
/// numbers: a filter gain near the ends of `f64` (`num` of 1e160 or 1e-300) overflows them,
/// or underflows the variance to zero.
fn check_representable(channels: &[Vec<f64>]) -> Result<(), SignalError> {
    let mut peak = 0.0f64;
    for v in channels.iter().flatten() {
        if !v.is_finite() {
            return Err(SignalError::Invalid(
                "key num: the filtered noise overflows f64: the filter's gain is too large \
                 (scale num down and the output up afterwards)"
                    .into(),
            ));
        }
        peak = peak.max(v.abs());
    }
    let square = peak * peak;
    if !square.is_finite() || square < f64::MIN_POSITIVE {
        let (what, gain, scale) = if square.is_finite() {
            ("underflows", "small", "up")
        } else {
            ("overflows", "large", "down")
        };
        return Err(SignalError::Invalid(format!(
            "key num: the filtered noise peaks at {peak:e}, whose square {what} f64: the \
             filter's gain is too {gain} (scale num {scale} and the output back afterwards)"
        )));
    }
    Ok(())
}

/// Seeded white noise through `tf` (see the module documentation). `tf` must be stable.
pub fn filtered_noise(
    tf: &TransferFunction,
    s: &NoiseSettings,
) -> Result<NoiseRecord, SignalError> {
    let len = s.validate()?;
    if tf.num.iter().all(|&c| c == 0.0) {
        return Err(SignalError::Invalid(
            "key num: the numerator is zero, so the filter passes nothing".into(),
        ));
    }
    if let Some(p) = tf.poles()?.iter().find(|p| p.re >= 0.0) {
        return Err(SignalError::Unstable { re: p.re, im: p.im });
    }
    // The default warm-up: `default_warmup`, from the full one it is cut from.
    let full = full_warmup(tf)?;
    let warmup_s = s.warmup_s.unwrap_or(full.min(MAX_WARMUP_S));
    let skip = s.warmup_samples(len, warmup_s)?;
    let dt = 1.0 / s.rate_hz;
    let filter = tf.discretize(dt)?;
    let eq = droop_equaliser(tf, dt)?;
    let channels = (0..s.channels)
        .into_par_iter()
        .map(|c| {
            let w = white_noise(s.seed, c as u64, len + skip + eq.len() - 1, s.rate_hz)?;
            let u: Vec<f64> = w
                .windows(eq.len())
                .map(|win| win.iter().zip(&eq).map(|(a, b)| a * b).sum())
                .collect();
            let mut y = vec![0.0; u.len()];
            filter.filter(&u, &mut y)?;
            y.drain(..skip);
            // −0.0 (from rest) written as 0.
            for v in &mut y {
                *v += 0.0;
            }
            Ok(y)
        })
        .collect::<Result<Vec<_>, SignalError>>()?;
    check_representable(&channels)?;
    let mut warnings: Vec<String> = equalisation_shortfall(tf, dt, &eq)
        .map(|(from, db, at)| {
            format!(
                "the output PSD misses |H|² by more than {SHORTFALL_DB} dB from {from:.4} Hz \
                 ({db:+.1} dB at {at:.4} Hz, Nyquist {:.4} Hz): a filter that rolls off this \
                 slowly cannot be matched near Nyquist by a sampled record; a higher --rate \
                 moves the shortfall above the band of interest",
                0.5 / dt
            )
        })
        .into_iter()
        .collect();
    if s.warmup_s.is_none() && full > warmup_s {
        // The slowest mode's share of the stationary variance still missing at the start.
        let deficit = (-20.0 * warmup_s / full).exp();
        warnings.push(format!(
            "the default warm-up is cut to {warmup_s} s, short of the {full:.4e} s (ten time \
             constants) the filter's slowest pole (|Re p| = {:.4e} rad/s) needs: the record \
             starts up to {:.0} % below its stationary variance; --warmup S sets a longer one",
            10.0 / full,
            100.0 * deficit
        ));
    }
    Ok(NoiseRecord {
        t: (0..len).map(|k| k as f64 * dt).collect(),
        channels,
        warmup_s,
        warnings,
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

    /// The response of a sample sequence through the discretised filter, by its impulse
    /// response: `Σ_k y[k] e^{−jθk}` for the output `y` of `input` placed from sample 8 of a
    /// record long enough for the response to decay.
    fn measured_response(tf: &TransferFunction, dt: f64, input: &[f64], theta: f64) -> C64 {
        let n = 8192;
        let mut u = vec![0.0; n];
        u[8..8 + input.len()].copy_from_slice(input);
        let y = tf.discretize(dt).unwrap().filter_vec(&u).unwrap();
        y.iter()
            .enumerate()
            .fold(C64::new(0.0, 0.0), |acc, (k, v)| {
                acc + C64::from_polar(*v, -theta * (k as f64 - 8.0))
            })
    }

    fn eq6_at(fs: f64) -> (TransferFunction, f64) {
        (crate::signal::shape::paper_eq6(), 1.0 / fs)
    }

    /// The hold's response to sampled input, `Σ_m H(j(θ + 2πm)/T) K(θ + 2πm)`, against the
    /// discretised filter's own impulse response (an independent route: the filter's matrices
    /// against the kernel's closed-form transform): agreement to 1.6e-9 of |H_d| (measured)
    /// from 0.01 π to 0.99 π at 200 Hz, and `K(0) = 1`, `Σ_m K(θ + 2πm) = 1`.
    #[test]
    fn held_response_matches_the_filters_impulse_response() {
        assert!((hold_kernel(0.0) - 1.0).abs() < 1e-15);
        for theta in [0.3, 1.7, 3.0] {
            // The terms fall like 1/m², so 2000 a side leave about 1e-4.
            let total: f64 = (-2000..=2000)
                .map(|m| hold_kernel(theta + 2.0 * std::f64::consts::PI * f64::from(m)))
                .sum();
            assert!((total - 1.0).abs() < 1e-4, "{theta}: {total}");
        }
        let (tf, dt) = eq6_at(200.0);
        let mut worst = 0.0f64;
        for i in 1..100 {
            let theta = std::f64::consts::PI * i as f64 / 100.0;
            let a = held_response(&tf, dt, theta);
            let b = measured_response(&tf, dt, &[1.0], theta);
            worst = worst.max((a - b).norm() / b.norm());
        }
        assert!(worst < 2e-9, "{worst}");
    }

    /// Equaliser and filter together: |E H_d| equals |H| to 0.2 % (measured, 200 Hz and 1 kHz)
    /// up to 0.95 of the Nyquist frequency, measured through the filter's impulse response;
    /// the hold alone is down to 0.76 of |H| there (0.58 in power).
    #[test]
    fn equalised_response_is_flat_to_nyquist() {
        for fs in [200.0, 1000.0] {
            let (tf, dt) = eq6_at(fs);
            let eq = droop_equaliser(&tf, dt).unwrap();
            let (mut worst, mut droop) = (0.0f64, 1.0f64);
            for i in 1..=95 {
                let theta = std::f64::consts::PI * i as f64 / 100.0;
                let h = tf.eval(C64::new(0.0, theta / dt)).norm();
                // The taps sit at samples −M..M around sample 8 + M.
                let m = EQUALISER_HALF as f64;
                let y = measured_response(&tf, dt, &eq, theta) * C64::from_polar(1.0, theta * -m);
                worst = worst.max((y.norm() / h - 1.0).abs());
                droop = droop.min(measured_response(&tf, dt, &[1.0], theta).norm() / h);
            }
            assert!(worst < 5e-3, "{fs} Hz: {worst}");
            assert!(droop < 0.8, "{fs} Hz: {droop}");
        }
    }

    /// A first-order lag (one more pole than zeros) cannot be matched near Nyquist: its held
    /// response's aliases cancel there. The shortfall is found, starts above 0.3 fs, and its
    /// worst value agrees (to 0.1 dB) with the response measured through the filter's own
    /// impulse response; eq. 6 (1/s² tail) has none at 200 Hz and 1 kHz.
    #[test]
    fn shortfall_near_nyquist_is_found_for_a_first_order_tail_only() {
        let fs = 1000.0;
        let dt = 1.0 / fs;
        let w = std::f64::consts::TAU * 100.0;
        let lag = TransferFunction::new(vec![w], vec![1.0, w]).unwrap();
        let eq = droop_equaliser(&lag, dt).unwrap();
        let (from, db, at) = equalisation_shortfall(&lag, dt, &eq).unwrap();
        assert!(
            from > 0.3 * fs && from < at && at <= 0.48 * fs,
            "{from} {db} {at}"
        );
        assert!(db < -3.0, "{db}");
        let theta = std::f64::consts::TAU * at * dt;
        let m = EQUALISER_HALF as f64;
        let y = measured_response(&lag, dt, &eq, theta) * C64::from_polar(1.0, theta * -m);
        let h = lag.eval(C64::new(0.0, theta / dt)).norm();
        assert!((20.0 * (y.norm() / h).log10() - db).abs() < 0.1, "{db}");
        for fs in [200.0, 1000.0] {
            let (tf, dt) = eq6_at(fs);
            let eq = droop_equaliser(&tf, dt).unwrap();
            assert_eq!(equalisation_shortfall(&tf, dt, &eq), None, "{fs}");
        }
        let settings = NoiseSettings {
            duration_s: 1.0,
            rate_hz: fs,
            seed: 1,
            channels: 1,
            warmup_s: Some(0.0),
        };
        let rec = filtered_noise(&lag, &settings).unwrap();
        assert_eq!(rec.warnings.len(), 1);
        assert!(
            rec.warnings[0].contains("misses |H|²"),
            "{}",
            rec.warnings[0]
        );
        // From rest: the first sample is +0, not −0.
        assert!(rec.channels[0]
            .iter()
            .all(|v| *v != 0.0 || v.is_sign_positive()));
        let (tf, _) = eq6_at(fs);
        assert!(filtered_noise(&tf, &settings).unwrap().warnings.is_empty());
        let zero = TransferFunction::new(vec![0.0], vec![1.0, 2.0]).unwrap();
        let e = filtered_noise(&zero, &settings).unwrap_err().to_string();
        assert!(e.contains("key num") && e.contains("zero"), "{e}");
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

    /// A pole too slow for the default warm-up: the record cannot start stationary, and the
    /// warning says by how much. For 1/(s + p) started from rest the variance after T is
    /// (1 − e^{−2pT}) of the stationary 1/(4p) (p = 0.001 rad/s, T = 600 s: 30 % short; the
    /// mean x(0)² over 300 seeds was 0.66 of 1/(4p)). Explicit warm-ups are not warned of.
    #[test]
    fn a_default_warm_up_cut_short_is_warned_of() {
        let p = 1e-3;
        let tf = TransferFunction::new(vec![1.0], vec![1.0, p]).unwrap();
        let mut s = NoiseSettings {
            duration_s: 2.0,
            rate_hz: 10.0,
            seed: 0,
            channels: 1,
            warmup_s: None,
        };
        let rec = filtered_noise(&tf, &s).unwrap();
        assert_eq!(rec.warmup_s, MAX_WARMUP_S);
        let deficit = (-2.0 * p * MAX_WARMUP_S).exp();
        let w: Vec<&String> = rec
            .warnings
            .iter()
            .filter(|w| w.contains("warm-up"))
            .collect();
        assert_eq!(w.len(), 1, "{:?}", rec.warnings);
        assert!(
            w[0].contains("cut to 600 s") && w[0].contains("1.0000e4 s"),
            "{}",
            w[0]
        );
        assert!(
            w[0].contains(&format!("up to {:.0} %", 100.0 * deficit)),
            "{}",
            w[0]
        );
        s.warmup_s = Some(600.0);
        let rec = filtered_noise(&tf, &s).unwrap();
        assert!(
            rec.warnings.iter().all(|w| !w.contains("warm-up")),
            "{:?}",
            rec.warnings
        );
        // A filter that settles within the cap is not warned of.
        let fast = TransferFunction::new(vec![1.0], vec![1.0, 1.0]).unwrap();
        s.warmup_s = None;
        let rec = filtered_noise(&fast, &s).unwrap();
        assert!(
            rec.warnings.iter().all(|w| !w.contains("warm-up")),
            "{:?}",
            rec.warnings
        );
    }
}
