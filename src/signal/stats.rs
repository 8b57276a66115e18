//! Statistics that validate control signals (the paper's histograms, probability densities,
//! auto- and cross-correlation).

use std::f64::consts::PI;

use rustfft::{num_complex::Complex, FftPlanner};

use super::SignalError;

/// A histogram with equal-width bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Bin edges (`bins + 1` values), in the data's unit.
    pub edges: Vec<f64>,
    /// Bin centres.
    pub centres: Vec<f64>,
    /// Counts per bin.
    pub counts: Vec<u64>,
    /// Probability density per bin (counts / (total · width)), 1/unit; values outside the range
    /// count in the total.
    pub density: Vec<f64>,
}

fn check_finite(what: &'static str, x: &[f64]) -> Result<(), SignalError> {
    if x.is_empty() {
        return Err(SignalError::TooShort {
            what,
            needed: 1,
            got: 0,
        });
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(SignalError::NonFinite { what, index });
    }
    Ok(())
}

/// Arithmetic mean.
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Population variance (divides by N).
pub fn variance(x: &[f64]) -> f64 {
    let m = mean(x);
    if x.is_empty() {
        return 0.0;
    }
    x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64
}

/// Histogram of `x` over `[lo, hi]` with `bins` equal bins (the last bin includes `hi`, as in
/// numpy.histogram).
pub fn histogram(x: &[f64], bins: usize, lo: f64, hi: f64) -> Result<Histogram, SignalError> {
    check_finite("histogram data", x)?;
    if bins == 0 {
        return Err(SignalError::Invalid(
            "histogram needs at least one bin".into(),
        ));
    }
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(SignalError::Invalid(format!(
            "histogram range must satisfy lo < hi, got {lo} to {hi}"
        )));
    }
    let width = (hi - lo) / bins as f64;
    let edges: Vec<f64> = (0..=bins).map(|i| lo + width * i as f64).collect();
    let centres = edges.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
    let mut counts = vec![0u64; bins];
    for &v in x {
        if v < lo || v > hi {
            continue;
        }
        let i = (((v - lo) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    let total = x.len() as f64;
    let density = counts.iter().map(|&c| c as f64 / (total * width)).collect();
    Ok(Histogram {
        edges,
        centres,
        counts,
        density,
    })
}

/// The Gaussian probability density with mean `mu` and standard deviation `sigma` at `x`.
pub fn gaussian_pdf(x: f64, mu: f64, sigma: f64) -> f64 {
    let z = (x - mu) / sigma;
    (-0.5 * z * z).exp() / (sigma * (2.0 * PI).sqrt())
}

/// Cross-covariance `R_xy[τ] = (1/N) Σ_k (x[k+τ] - x̄)(y[k] - ȳ)` for τ = -max_lag ..= max_lag
/// (biased estimator, mean removed), computed by FFT. Returns the 2·max_lag+1 values.
pub fn cross_covariance(x: &[f64], y: &[f64], max_lag: usize) -> Result<Vec<f64>, SignalError> {
    check_finite("first signal", x)?;
    check_finite("second signal", y)?;
    if x.len() != y.len() {
        return Err(SignalError::Invalid(format!(
            "signals have different lengths {} and {}",
            x.len(),
            y.len()
        )));
    }
    let n = x.len();
    if max_lag >= n {
        return Err(SignalError::Invalid(format!(
            "maximum lag {max_lag} must be below the record length {n}"
        )));
    }
    let nfft = (n + max_lag + 1).next_power_of_two();
    let (mx, my) = (mean(x), mean(y));
    let pad = |s: &[f64], m: f64| -> Vec<Complex<f64>> {
        let mut v: Vec<Complex<f64>> = s.iter().map(|&a| Complex::new(a - m, 0.0)).collect();
        v.resize(nfft, Complex::new(0.0, 0.0));
        v
    };
    let (mut fx, mut fy) = (pad(x, mx), pad(y, my));
    let mut planner = FftPlanner::new();
    let fwd = planner.plan_fft_forward(nfft);
    fwd.process(&mut fx);
    fwd.process(&mut fy);
    for (a, b) in fx.iter_mut().zip(&fy) {
        *a *= b.conj();
    }
    planner.plan_fft_inverse(nfft).process(&mut fx);
    let scale = 1.0 / (nfft as f64 * n as f64);
    // fx[τ] holds Σ_k x[k+τ] y[k] (circularly; no wrap since nfft >= n + max_lag).
    let out = (0..=2 * max_lag)
        .map(|i| {
            let lag = i as isize - max_lag as isize;
            let idx = if lag >= 0 {
                lag as usize
            } else {
                (nfft as isize + lag) as usize
            };
            fx[idx].re * scale
        })
        .collect();
    Ok(out)
}

/// Normalised autocorrelation `ρ_xx[τ] = R_xx[τ] / R_xx[0]` for τ = 0 ..= max_lag.
pub fn autocorrelation(x: &[f64], max_lag: usize) -> Result<Vec<f64>, SignalError> {
    let r = cross_covariance(x, x, max_lag)?;
    let r0 = r[max_lag];
    if r0 <= 0.0 {
        return Err(SignalError::Invalid("signal is constant".into()));
    }
    Ok(r[max_lag..].iter().map(|v| v / r0).collect())
}

/// Normalised cross-correlation `ρ_xy[τ] = R_xy[τ] / (σ_x σ_y)` for τ = -max_lag ..= max_lag.
pub fn cross_correlation(x: &[f64], y: &[f64], max_lag: usize) -> Result<Vec<f64>, SignalError> {
    let r = cross_covariance(x, y, max_lag)?;
    let (sx, sy) = (variance(x).sqrt(), variance(y).sqrt());
    if sx == 0.0 || sy == 0.0 {
        return Err(SignalError::Invalid("signal is constant".into()));
    }
    Ok(r.iter().map(|v| v / (sx * sy)).collect())
}

/// Pearson correlation coefficient of two equally long signals.
pub fn correlation_coefficient(x: &[f64], y: &[f64]) -> Result<f64, SignalError> {
    check_finite("first signal", x)?;
    check_finite("second signal", y)?;
    if x.len() != y.len() {
        return Err(SignalError::Invalid(format!(
            "signals have different lengths {} and {}",
            x.len(),
            y.len()
        )));
    }
    let (mx, my) = (mean(x), mean(y));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (&a, &b) in x.iter().zip(y) {
        let (da, db) = (a - mx, b - my);
        sxy += da * db;
        sxx += da * da;
        syy += db * db;
    }
    if sxx == 0.0 || syy == 0.0 {
        return Err(SignalError::Invalid(
            "correlation of a constant signal is undefined".into(),
        ));
    }
    // √sxx √syy, not √(sxx syy): the product underflows for signals of 1e-100.
    Ok(sxy / (sxx.sqrt() * syy.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_and_density_integrate_to_one() {
        let x: Vec<f64> = (0..1000).map(|i| i as f64 / 999.0).collect();
        let h = histogram(&x, 10, 0.0, 1.0).unwrap();
        assert_eq!(h.counts.iter().sum::<u64>(), 1000);
        assert_eq!(h.counts, vec![100; 10]);
        let integral: f64 = h.density.iter().map(|d| d * 0.1).sum();
        assert!((integral - 1.0).abs() < 1e-12);
        assert!(histogram(&x, 0, 0.0, 1.0).is_err());
        assert!(histogram(&[f64::NAN], 3, 0.0, 1.0).is_err());
    }

    #[test]
    fn gaussian_pdf_closed_form() {
        assert!((gaussian_pdf(0.0, 0.0, 1.0) - 0.398_942_280_401_432_7).abs() < 1e-15);
        assert!((gaussian_pdf(3.0, 1.0, 2.0) - 0.120_985_362_259_571_6).abs() < 1e-15);
    }

    /// Direct sums against the FFT estimator, and a sine's autocorrelation cos(ωτ).
    #[test]
    fn correlations_match_direct_sums() {
        let n = 400;
        let x: Vec<f64> = (0..n)
            .map(|k| (0.3 * k as f64).sin() + 0.1 * (k % 7) as f64)
            .collect();
        let y: Vec<f64> = (0..n).map(|k| (0.3 * k as f64 + 0.5).cos()).collect();
        let r = cross_covariance(&x, &y, 20).unwrap();
        let (mx, my) = (mean(&x), mean(&y));
        for lag in -20isize..=20 {
            let mut s = 0.0;
            for k in 0..n as isize {
                let j = k + lag;
                if (0..n as isize).contains(&j) {
                    s += (x[j as usize] - mx) * (y[k as usize] - my);
                }
            }
            let got = r[(lag + 20) as usize];
            assert!((got - s / n as f64).abs() < 1e-12, "lag {lag}");
        }
        let w = 2.0 * PI / 50.0;
        let s: Vec<f64> = (0..100_000).map(|k| (w * k as f64).sin()).collect();
        let rho = autocorrelation(&s, 60).unwrap();
        for (lag, &v) in rho.iter().enumerate() {
            // Biased estimator: (1 - τ/N) cos(ωτ).
            let e = (1.0 - lag as f64 / 100_000.0) * (w * lag as f64).cos();
            assert!((v - e).abs() < 1e-4, "lag {lag}: {v} vs {e}");
        }
        let c = correlation_coefficient(&x, &x.iter().map(|v| 3.0 * v + 1.0).collect::<Vec<_>>())
            .unwrap();
        assert!((c - 1.0).abs() < 1e-14);
        assert!(correlation_coefficient(&[1.0, 1.0], &[1.0, 2.0]).is_err());
    }
}
