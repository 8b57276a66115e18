//! The paper's approximate double integrator `G2(s) = K s² / (s + a)⁴` (technique 1):
//! acceleration in, displacement control signal out.
//!
//! Above the corner `a` (rad/s) G2 approaches the ideal double integrator `K/s²`; below it the
//! `s²` suppresses the DC offset and drift that make a true double integration unstable. The
//! low- and high-frequency asymptotes `K ω²/a⁴` and `K/ω²` cross at `ω = a`, i.e. at
//! `a / 2π` Hz (0.636 Hz for the paper's a = 4 rad/s).
//!
//! The paper's accuracy check plays the displacement back (the rig reproduces it), takes its
//! second derivative (the laboratory acceleration) and correlates it with the field
//! acceleration; [`accuracy_check`] does that in the 0.5–50 Hz band.

use std::f64::consts::PI;

use rustfft::{num_complex::Complex, FftPlanner};

use super::stats::correlation_coefficient;
use super::tf::TransferFunction;
use super::SignalError;

/// The double integrator `G2(s) = K s² / (s + a)⁴`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoubleIntegrator {
    /// Gain K (dimensionless multiplier of s²/(s+a)⁴, so displacement in m for m/s² in).
    pub k: f64,
    /// Corner a, rad/s.
    pub a: f64,
}

impl Default for DoubleIntegrator {
    /// The paper's K = 1, a = 4 rad/s.
    fn default() -> Self {
        Self { k: 1.0, a: 4.0 }
    }
}

/// A Bode table: frequency, magnitude, magnitude in dB and phase in degrees.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bode {
    /// Frequency, Hz.
    pub f: Vec<f64>,
    /// |H(j2πf)| (for G2: m per m/s², i.e. s²).
    pub magnitude: Vec<f64>,
    /// 20 log10 |H|, dB.
    pub magnitude_db: Vec<f64>,
    /// ∠H, degrees, unwrapped.
    pub phase_deg: Vec<f64>,
}

/// `points` frequencies logarithmically spaced from `fmin` to `fmax` (Hz), both included.
pub fn log_grid(fmin: f64, fmax: f64, points: usize) -> Result<Vec<f64>, SignalError> {
    if !(fmin.is_finite() && fmax.is_finite() && fmin > 0.0 && fmax > fmin) {
        return Err(SignalError::Invalid(format!(
            "frequency range must satisfy 0 < fmin < fmax, got fmin {fmin}, fmax {fmax}"
        )));
    }
    if !(2..=1_000_000).contains(&points) {
        return Err(SignalError::Invalid(format!(
            "need 2 to 1000000 frequency points, got {points}"
        )));
    }
    let (l0, l1) = (fmin.log10(), fmax.log10());
    Ok((0..points)
        .map(|i| {
            if i == 0 {
                fmin
            } else if i + 1 == points {
                fmax
            } else {
                10f64.powf(l0 + (l1 - l0) * i as f64 / (points - 1) as f64)
            }
        })
        .collect())
}

/// The Bode table of `tf` at the frequencies `f` (Hz).
pub fn bode(tf: &TransferFunction, f: &[f64]) -> Bode {
    let (magnitude, phase_deg) = tf.freq_response(f);
    let magnitude_db = magnitude.iter().map(|m| 20.0 * m.log10()).collect();
    Bode {
        f: f.to_vec(),
        magnitude,
        magnitude_db,
        phase_deg,
    }
}

impl DoubleIntegrator {
    /// A validated double integrator: K finite and non-zero, a finite and positive (rad/s).
    pub fn new(k: f64, a: f64) -> Result<Self, SignalError> {
        if !(k.is_finite() && k != 0.0) {
            return Err(SignalError::Invalid(format!(
                "double integrator gain K must be finite and non-zero, got {k}"
            )));
        }
        if !(a.is_finite() && a > 0.0) {
            return Err(SignalError::Invalid(format!(
                "double integrator corner a must be positive (rad/s), got {a}"
            )));
        }
        Ok(Self { k, a })
    }

    /// `K s² / (s + a)⁴` as a transfer function.
    pub fn transfer_function(&self) -> Result<TransferFunction, SignalError> {
        let a = self.a;
        TransferFunction::new(
            vec![self.k, 0.0, 0.0],
            vec![1.0, 4.0 * a, 6.0 * a * a, 4.0 * a.powi(3), a.powi(4)],
        )
    }

    /// The frequency (Hz) where the asymptotes `K ω²/a⁴` and `K/ω²` cross: `a / 2π`.
    pub fn asymptote_crossing_hz(&self) -> f64 {
        self.a / (2.0 * PI)
    }

    /// Low-frequency asymptote `K ω² / a⁴` at `f` Hz.
    pub fn low_asymptote(&self, f_hz: f64) -> f64 {
        let w = 2.0 * PI * f_hz;
        self.k.abs() * w * w / self.a.powi(4)
    }

    /// High-frequency asymptote `K / ω²` at `f` Hz (the ideal double integrator times K).
    pub fn high_asymptote(&self, f_hz: f64) -> f64 {
        let w = 2.0 * PI * f_hz;
        self.k.abs() / (w * w)
    }

    /// Bode table of G2 at `f` (Hz), in closed form: |G2| = |K| ω² / (ω² + a²)², taken
    /// through its logarithm so that no intermediate over- or underflows (K = 1e300 at 50 Hz
    /// gives 1.01e295, 1e60 Hz 2.5e-122), and ∠G2 = 180° (0° for K < 0: the sign's ±180°
    /// that starts the phase within half a turn) − 4 atan(ω/a), unwrapped (the phase
    /// [`bode`] gives).
    ///
    /// A frequency where |G2| itself under- or overflows `f64` (0 or infinity, e.g. at 1e-300
    /// Hz or with K = 1e-320) is an error naming it.
    pub fn bode(&self, f: &[f64]) -> Result<Bode, SignalError> {
        let base = if self.k < 0.0 { 0.0 } else { 180.0 };
        let mut b = Bode {
            f: f.to_vec(),
            magnitude: Vec::with_capacity(f.len()),
            magnitude_db: Vec::with_capacity(f.len()),
            phase_deg: Vec::with_capacity(f.len()),
        };
        for &fi in f {
            let w = 2.0 * PI * fi;
            let ln_mag = self.ln_gain(w);
            b.magnitude.push(ln_mag.exp());
            b.magnitude_db.push(20.0 * ln_mag / std::f64::consts::LN_10);
            b.phase_deg.push(base - 4.0 * w.atan2(self.a).to_degrees());
        }
        let bad = (0..b.f.len()).find(|&i| {
            !(b.magnitude_db[i].is_finite() && b.phase_deg[i].is_finite() && b.magnitude[i] > 0.0)
        });
        if let Some(i) = bad {
            return Err(SignalError::Invalid(format!(
                "|G2| at {} Hz is not representable (|G2| = {}); narrow --fmin/--fmax or scale \
                 --k",
                b.f[i], b.magnitude[i]
            )));
        }
        Ok(b)
    }

    /// ln |G2(jω)| = ln|K| + 2 ln ω − 4 ln |jω + a| (ω in rad/s), finite wherever ω > 0
    /// even when |G2| itself is not representable.
    fn ln_gain(&self, w: f64) -> f64 {
        self.k.abs().ln() + 2.0 * w.ln() - 4.0 * w.hypot(self.a).ln()
    }

    /// The relative error of the displacement's r.m.s. that sampling every `dt` s causes for
    /// the acceleration record `accel` ([`super::sampling::rms_gain_error`]; G2's quadruple
    /// pole at −a has died away after 30/a s).
    pub fn sampling_error(&self, accel: &[f64], dt: f64) -> Result<f64, SignalError> {
        let filt = self.transfer_function()?.discretize(dt)?;
        super::sampling::rms_gain_error(
            |u| filt.filter_vec(u),
            |f| self.ln_gain(2.0 * PI * f).exp(),
            30.0 / self.a,
            accel,
            dt,
        )
    }

    /// Plays an acceleration record (m/s², sampled every `dt` s, from rest) through G2, giving
    /// the displacement control signal (m).
    pub fn integrate(&self, accel: &[f64], dt: f64) -> Result<Vec<f64>, SignalError> {
        let filt = self.transfer_function()?.discretize(dt)?;
        let mut y = filt.filter_vec(accel)?;
        // −0.0 (from rest) written as 0.
        for v in &mut y {
            *v += 0.0;
        }
        Ok(y)
    }
}

/// The paper's accuracy check of a double integration.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyCheck {
    /// Correlation coefficient between the band-limited original acceleration and the
    /// band-limited second derivative of the displacement, over the trimmed record.
    pub correlation: f64,
    /// Band, Hz.
    pub band_hz: (f64, f64),
    /// First sample used (the start is trimmed by the integrator's settling time).
    pub start: usize,
    /// One past the last sample used.
    pub end: usize,
    /// The band-limited original acceleration (m/s²), whole record.
    pub original: Vec<f64>,
    /// The band-limited second derivative of the displacement (m/s²), whole record.
    pub reconstructed: Vec<f64>,
}

/// Band-limits `x` (sampled every `dt`) to `band` Hz and multiplies its spectrum by
/// `(j2πf)^order`: an FFT over the record zero-padded to twice its length.
pub fn band_derivative(
    x: &[f64],
    dt: f64,
    band: (f64, f64),
    order: u32,
) -> Result<Vec<f64>, SignalError> {
    let n = x.len();
    if n < 4 {
        return Err(SignalError::Invalid(format!(
            "need at least 4 samples, got {n}"
        )));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(SignalError::Invalid(format!(
            "sample interval must be positive, got {dt}"
        )));
    }
    let nfft = (2 * n).next_power_of_two();
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .map(|&v| Complex::new(v, 0.0))
        .chain(std::iter::repeat(Complex::new(0.0, 0.0)))
        .take(nfft)
        .collect();
    let mut planner = FftPlanner::new();
    planner.plan_fft_forward(nfft).process(&mut buf);
    let df = 1.0 / (nfft as f64 * dt);
    for (i, b) in buf.iter_mut().enumerate() {
        let signed = if i <= nfft / 2 {
            i as f64
        } else {
            i as f64 - nfft as f64
        };
        let f = signed * df;
        if f.abs() < band.0 || f.abs() > band.1 {
            *b = Complex::new(0.0, 0.0);
        } else {
            let jw = Complex::new(0.0, 2.0 * PI * f);
            *b *= jw.powu(order);
        }
    }
    planner.plan_fft_inverse(nfft).process(&mut buf);
    Ok(buf[..n].iter().map(|c| c.re / nfft as f64).collect())
}

/// The paper's accuracy check: differentiate the displacement `disp` twice, band-limit it and
/// the original acceleration `accel` to `band` (Hz, e.g. (0.5, 50)) and return their
/// correlation coefficient. The first `settle_s` seconds (the integrator's transient from
/// rest) and the last `settle_s` seconds (the band-limiting's edge effects) are left out.
pub fn accuracy_check(
    accel: &[f64],
    disp: &[f64],
    dt: f64,
    band: (f64, f64),
    settle_s: f64,
) -> Result<AccuracyCheck, SignalError> {
    if accel.len() != disp.len() {
        return Err(SignalError::Invalid(format!(
            "acceleration ({}) and displacement ({}) lengths differ",
            accel.len(),
            disp.len()
        )));
    }
    if !(band.0.is_finite() && band.1.is_finite() && band.0 >= 0.0 && band.1 > band.0) {
        return Err(SignalError::Invalid(format!(
            "band must satisfy 0 <= low < high, got {} to {} Hz",
            band.0, band.1
        )));
    }
    let original = band_derivative(accel, dt, band, 0)?;
    let reconstructed = band_derivative(disp, dt, band, 2)?;
    let trim = if settle_s.is_finite() && settle_s > 0.0 {
        (settle_s / dt).ceil() as usize
    } else {
        0
    };
    let n = accel.len();
    if 2 * trim + 16 > n {
        return Err(SignalError::Invalid(format!(
            "record of {n} samples is too short for a settling time of {settle_s} s"
        )));
    }
    let (start, end) = (trim, n - trim);
    let correlation = correlation_coefficient(&original[start..end], &reconstructed[start..end])?;
    Ok(AccuracyCheck {
        correlation,
        band_hz: band,
        start,
        end,
        original,
        reconstructed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asymptotes_cross_at_a_over_two_pi() {
        let g = DoubleIntegrator::default();
        let fc = g.asymptote_crossing_hz();
        assert!((fc - std::f64::consts::FRAC_2_PI).abs() < 1e-15); // 4/(2π) = 0.6366 Hz
        assert!((g.low_asymptote(fc) - g.high_asymptote(fc)).abs() < 1e-15);
        // |G2| tends to the asymptotes: at f = fc/1000 and 1000 fc within 0.4 %.
        let tf = g.transfer_function().unwrap();
        let lo = tf.response_at(fc / 1000.0).norm();
        let hi = tf.response_at(fc * 1000.0).norm();
        assert!((lo / g.low_asymptote(fc / 1000.0) - 1.0).abs() < 1e-5);
        assert!((hi / g.high_asymptote(fc * 1000.0) - 1.0).abs() < 5e-6);
        // At the crossing |G2| = a² / |ja + a|⁴ = 1/(4a²), 6 dB below both asymptotes.
        assert!((tf.response_at(fc).norm() - 1.0 / 64.0).abs() < 1e-15);
        assert!(DoubleIntegrator::new(1.0, 0.0).is_err());
        assert!(DoubleIntegrator::new(f64::NAN, 4.0).is_err());
    }

    /// The closed-form Bode table equals the transfer function's response where that is
    /// representable, and stays exact where the polynomial evaluation over- or underflows
    /// (K = 1e300 at 50 Hz read "|G2| = inf", 1e60 Hz "NaN"); the grid holds fmin and fmax
    /// exactly (50 Hz came out 49.99999999999999).
    #[test]
    fn bode_is_closed_form_and_the_grid_holds_its_ends() {
        for (k, a) in [(1.0, 4.0), (-2.5, 0.7), (1e-3, 50.0)] {
            let g = DoubleIntegrator::new(k, a).unwrap();
            let f = log_grid(0.01, 100.0, 301).unwrap();
            let b = g.bode(&f).unwrap();
            let tf = bode(&g.transfer_function().unwrap(), &f);
            for i in 0..f.len() {
                assert!((b.magnitude[i] / tf.magnitude[i] - 1.0).abs() < 1e-13);
                assert!((b.magnitude_db[i] - tf.magnitude_db[i]).abs() < 1e-12);
                assert!(
                    (b.phase_deg[i] - tf.phase_deg[i]).abs() < 1e-10,
                    "{k} {a} {i}"
                );
            }
        }
        let f = log_grid(50.0, 100.0, 2).unwrap();
        assert_eq!(f, vec![50.0, 100.0]);
        let b = DoubleIntegrator::new(1e300, 4.0).unwrap().bode(&f).unwrap();
        for (i, &fi) in f.iter().enumerate() {
            let w: f64 = 2.0 * PI * fi;
            let exact = 1e300 * (w * w / (w * w + 16.0).powi(2));
            assert!(
                (b.magnitude[i] / exact - 1.0).abs() < 1e-13,
                "{} vs {exact}",
                b.magnitude[i]
            );
        }
        let far = log_grid(1e60, 1e76, 2).unwrap();
        let b = DoubleIntegrator::default().bode(&far).unwrap();
        let w = 2.0 * PI * 1e60;
        assert!(
            (b.magnitude[0] * w * w - 1.0).abs() < 1e-13,
            "{}",
            b.magnitude[0]
        );
        assert!((b.phase_deg[0] + 180.0).abs() < 1e-12);
        assert!(DoubleIntegrator::new(1e-320, 4.0)
            .unwrap()
            .bode(&f)
            .is_err());
    }

    /// The sampling-error estimate against a sampled sine's exact steady-state displacement
    /// (|G2(j2πf)|·A/√2 r.m.s., skipping the start-up): 50 Hz at 200 Hz reads 6.8 % low, at
    /// 128 Hz 22 %; the estimate matches to 1e-4 (Welch leakage to the neighbouring bins); at 2 kHz the
    /// error is under 1 %.
    #[test]
    fn sampling_error_matches_a_sampled_sine() {
        let g = DoubleIntegrator::default();
        for (fs, f) in [(200.0, 50.0), (128.0, 50.0), (2000.0, 50.0)] {
            let dt = 1.0 / fs;
            let n = (20.0 * fs) as usize;
            let a: Vec<f64> = (0..n)
                .map(|k| (2.0 * PI * f * k as f64 * dt).sin())
                .collect();
            let d = g.integrate(&a, dt).unwrap();
            // Whole cycles, clear of the start-up and of the one-sided last interval.
            let tail = &d[n / 2 - 4..n - 4];
            let rms = (tail.iter().map(|v| v * v).sum::<f64>() / tail.len() as f64).sqrt();
            let w = 2.0 * PI * f;
            let exact = w * w / (w * w + 16.0).powi(2) / 2f64.sqrt();
            let actual = rms / exact - 1.0;
            let estimate = g.sampling_error(&a, dt).unwrap();
            assert!(
                (estimate - actual).abs() < 3e-3,
                "{fs}: {estimate} vs {actual}"
            );
            assert_eq!(actual.abs() > 0.01, fs < 1000.0, "{fs}: {actual}");
        }
    }

    /// With a pole so slow (a = 1e-9 rad/s) that G2's response to a unit sample does not die
    /// away within the longest response evaluated, no estimate is made (0): the transform of
    /// the cut response is not G2's gain, and the estimate read 6.7e6 % high. The same record
    /// at a = 4 rad/s is estimated (50 Hz at 200 Hz: several per cent low).
    #[test]
    fn sampling_error_of_an_unsettled_filter_is_not_estimated() {
        let (fs, f) = (200.0, 50.0);
        let dt = 1.0 / fs;
        let a: Vec<f64> = (0..4000)
            .map(|k| (2.0 * PI * f * k as f64 * dt).sin())
            .collect();
        let slow = DoubleIntegrator::new(1.0, 1e-9).unwrap();
        assert_eq!(slow.sampling_error(&a, dt).unwrap(), 0.0);
        let e = DoubleIntegrator::default().sampling_error(&a, dt).unwrap();
        assert!(e < -0.05, "{e}");
    }

    /// A pure sine in the band: the reconstructed acceleration is K s⁴/(s+a)⁴ applied to it,
    /// so the correlation is cos(∠) = cos(4 atan(a/ω)).
    #[test]
    fn accuracy_check_of_a_sine_matches_phase_of_s4_over_s_plus_a_4() {
        let g = DoubleIntegrator::default();
        let fs = 500.0;
        let dt = 1.0 / fs;
        // 5 Hz with an integer number of periods over the trimmed window.
        let f = 5.0;
        let w = 2.0 * PI * f;
        let n = (60.0 * fs) as usize;
        let a: Vec<f64> = (0..n).map(|k| (w * k as f64 * dt).sin()).collect();
        let d = g.integrate(&a, dt).unwrap();
        let check = accuracy_check(&a, &d, dt, (0.5, 50.0), 10.0).unwrap();
        let expect = (4.0 * (4.0 / w).atan()).cos();
        assert!(
            (check.correlation - expect).abs() < 2e-3,
            "{} vs {expect}",
            check.correlation
        );
    }
}
