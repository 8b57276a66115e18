//! How much a record's filtered r.m.s. loses to sampling.
//!
//! roadsim's filters (the comfort weightings, G2, the shaping filters) run a sampled record
//! through a continuous-time system exactly for the record's cubic interpolant between
//! samples ([`super::lti::CubicHold`]). A band-limited record is not piecewise cubic, and
//! the interpolant attenuates content near the Nyquist frequency: about
//! `0.023 (2π f/fs)⁴` at low f/fs, but 3 % at 0.2 fs and 14 % at 0.3 fs for the Wk
//! weighting. [`rms_gain_error`] estimates the resulting relative error of the output's
//! r.m.s. from the record's own spectrum: the sampled filter's gain |H_d(f)| — the discrete
//! Fourier transform of its response to a unit sample, which holds every effect of the
//! interpolation and of the images the sampled output folds back — against the exact
//! |H(j2πf)|, weighted by the record's Welch PSD:
//!
//! ```text
//!   e = sqrt(Σ_k S(f_k) |H_d(f_k)|² / Σ_k S(f_k) |H(j2πf_k)|²) − 1   (k ≥ 1, below Nyquist)
//! ```
//!
//! Exact for a stationary record (and for a sine on a bin, in the limit of a long record);
//! the commands warn when |e| exceeds [`WARN_FRACTION`].

use rustfft::{num_complex::Complex, FftPlanner};

use super::welch::Welch;
use super::SignalError;

/// Relative r.m.s. error beyond which the commands warn.
pub const WARN_FRACTION: f64 = 0.01;

/// Longest unit-sample response evaluated, samples.
const MAX_IMPULSE: usize = 1 << 22;

/// Welch segment of the record's spectrum, samples (at most; shorter records use their
/// largest power of two, at least 16).
const SEGMENT: usize = 4096;

/// The relative error of the r.m.s. of `filter(x)` against the exact continuous filter of
/// gain `exact(f)` (f in Hz), for a record `x` sampled every `dt` s (module docs).
/// `filter` runs the sampled filter on a record from rest; `settle_s` is a time after which
/// its response to a unit sample has died away (e.g. 30 / min |Re pole|). 0 when the record
/// has no content away from DC, and when that response outlasts the longest evaluated (2²²
/// samples): its transform would not be the filter's gain (G2 with `a` = 1e-9 rad/s read
/// 6.7e6 % high), so no estimate is made.
pub fn rms_gain_error<E: From<SignalError>>(
    filter: impl Fn(&[f64]) -> Result<Vec<f64>, E>,
    exact: impl Fn(f64) -> f64,
    settle_s: f64,
    x: &[f64],
    dt: f64,
) -> Result<f64, E> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(SignalError::Invalid(format!(
            "sample interval must be positive and finite, got {dt}"
        ))
        .into());
    }
    if x.len() < 16 {
        return Ok(0.0);
    }
    let segment = SEGMENT.min(1 << x.len().ilog2());
    let settle = if settle_s.is_finite() && settle_s > 0.0 {
        (settle_s / dt).ceil()
    } else {
        0.0
    };
    if settle > (MAX_IMPULSE - 64) as f64 {
        return Ok(0.0);
    }
    let settle = settle as usize;
    let len = (settle + 64)
        .next_power_of_two()
        .clamp(segment, MAX_IMPULSE);
    // The unit sample sits a few samples in, where the interpolant is the interior one.
    let mut unit = vec![0.0; len];
    unit[8] = 1.0;
    let h = filter(&unit)?;
    let mut spectrum: Vec<Complex<f64>> = h.iter().map(|&v| Complex::new(v, 0.0)).collect();
    FftPlanner::new()
        .plan_fft_forward(len)
        .process(&mut spectrum);
    let psd = Welch::new(segment)?.psd(x, 1.0 / dt)?;
    let step = len / segment;
    let (mut sampled, mut ideal) = (0.0, 0.0);
    for (k, (&f, &s)) in psd.f.iter().zip(&psd.psd).enumerate().skip(1) {
        if k == segment / 2 {
            break;
        }
        sampled += s * spectrum[k * step].norm_sqr();
        ideal += s * exact(f).powi(2);
    }
    Ok(if ideal > 0.0 && sampled.is_finite() {
        (sampled / ideal).sqrt() - 1.0
    } else {
        0.0
    })
}

/// The one-line warning of an r.m.s. `error` ([`rms_gain_error`]) of `what` (e.g. "a_w"),
/// filtered by `filter` at `rate_hz`.
pub fn warning(what: &str, filter: &str, error: f64, rate_hz: f64) -> String {
    format!(
        "{what} reads about {:.1} % {} (estimated from the record's spectrum): at {} Hz the \
         record's content reaches near Nyquist, where the sampled {filter} loses accuracy \
         between samples (a sample rate of five times the highest frequency of interest keeps \
         it under 1 %)",
        100.0 * error.abs(),
        if error < 0.0 { "low" } else { "high" },
        crate::io::ten_digits(rate_hz)
    )
}
