//! Not-a-knot cubic spline refinement of a uniformly sampled record: the reference
//! reconstruction between samples against which the models' local cubic interpolant (the
//! 4-point Lagrange windows of [`super::lti`]) is measured. For band-limited content the
//! spline's error is several times smaller than the local cubic's (about 0.023 (2π f/fs)⁴ for
//! the local cubic's derivative), so the difference of the two estimates the local cubic's
//! error (see [`crate::vehicle::model::interpolation_error`]).

use super::SignalError;

/// The not-a-knot cubic spline through `x` (uniform samples) at `factor` times the rate:
/// `(len − 1)·factor + 1` values, the samples themselves kept exactly. Needs at least four
/// samples and `factor ≥ 1`.
pub fn refine(x: &[f64], factor: usize) -> Result<Vec<f64>, SignalError> {
    let n = x.len();
    if n < 4 {
        return Err(SignalError::Invalid(format!(
            "a not-a-knot spline needs at least 4 samples, got {n}"
        )));
    }
    if factor == 0 {
        return Err(SignalError::Invalid(
            "refinement factor must be at least 1".into(),
        ));
    }
    let m = second_derivatives(x);
    let mut out = Vec::with_capacity((n - 1) * factor + 1);
    for i in 0..n - 1 {
        out.push(x[i]);
        for j in 1..factor {
            let s = j as f64 / factor as f64;
            let r = 1.0 - s;
            out.push(
                r * x[i]
                    + s * x[i + 1]
                    + ((r * r * r - r) * m[i] + (s * s * s - s) * m[i + 1]) / 6.0,
            );
        }
    }
    out.push(x[n - 1]);
    Ok(out)
}

/// The spline's second derivatives at the samples (per sample², unit spacing): interior
/// equations `M[i−1] + 4 M[i] + M[i+1] = 6 (x[i+1] − 2 x[i] + x[i−1])`, and not-a-knot ends
/// (the third derivative continuous at the second and the last but one sample), which give
/// `M[1]` and `M[n−2]` directly; the rest by the Thomas algorithm.
fn second_derivatives(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let d = |i: usize| 6.0 * (x[i + 1] - 2.0 * x[i] + x[i - 1]);
    let mut m = vec![0.0; n];
    // Not-a-knot at 1: M0 = 2 M1 − M2, so the equation at 1 reads 6 M1 = d(1).
    m[1] = d(1) / 6.0;
    m[n - 2] = d(n - 2) / 6.0;
    // M[i−1] + 4 M[i] + M[i+1] = d(i) for i = 2 ..= n − 3 (M[1], M[n−2] moved to the right
    // side): forward elimination, then back substitution.
    let (lo, hi) = (2, n - 3);
    if lo <= hi {
        let mut c = vec![0.0; n];
        for i in lo..=hi {
            let mut rhs = d(i);
            if i == lo {
                rhs -= m[1];
            }
            if i == hi {
                rhs -= m[n - 2];
            }
            let (below, carry) = if i == lo {
                (0.0, 0.0)
            } else {
                (c[i - 1], m[i - 1])
            };
            let denom = 4.0 - below;
            c[i] = 1.0 / denom;
            m[i] = (rhs - carry) / denom;
        }
        for i in (lo..hi).rev() {
            m[i] -= c[i] * m[i + 1];
        }
    }
    m[0] = 2.0 * m[1] - m[2];
    m[n - 1] = 2.0 * m[n - 2] - m[n - 3];
    m
}

#[cfg(test)]
mod tests {
    /// A cubic is reproduced exactly (not-a-knot splines are exact for cubics), and the
    /// samples are kept.
    #[test]
    fn cubics_are_reproduced_and_samples_kept() {
        let f = |t: f64| 0.3 - 1.2 * t + 0.05 * t * t + 0.002 * t * t * t;
        for n in [4, 5, 6, 9, 40] {
            let x: Vec<f64> = (0..n).map(|i| f(i as f64)).collect();
            let y = super::refine(&x, 4).unwrap();
            assert_eq!(y.len(), (n - 1) * 4 + 1);
            for (j, v) in y.iter().enumerate() {
                let t = j as f64 / 4.0;
                assert!(
                    (v - f(t)).abs() < 1e-12 * (1.0 + f(t).abs()),
                    "n {n}, t {t}: {v}"
                );
            }
            for i in 0..n {
                assert_eq!(y[4 * i], x[i]);
            }
        }
        assert!(super::refine(&[1.0, 2.0, 3.0], 2).is_err());
        assert!(super::refine(&[1.0; 8], 0).is_err());
    }

    /// A sine at 0.1 of the rate between its samples: the spline's error against the analytic
    /// sine is within its known bound (5/384) h⁴ max|x⁗| away from the ends.
    #[test]
    fn band_limited_content_is_reconstructed_to_the_spline_bound() {
        let w = 2.0 * std::f64::consts::PI * 0.1;
        let x: Vec<f64> = (0..400).map(|i| (w * i as f64).sin()).collect();
        let y = super::refine(&x, 8).unwrap();
        let bound = 5.0 / 384.0 * w.powi(4);
        for (j, v) in y.iter().enumerate().skip(8 * 20).take(8 * 360) {
            let t = j as f64 / 8.0;
            assert!((v - (w * t).sin()).abs() <= bound, "t {t}");
        }
    }
}
