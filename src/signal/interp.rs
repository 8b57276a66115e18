//! High-order local interpolation of a uniformly sampled record: the reference
//! reconstruction between samples against which the models' cubic Hermite hold
//! ([`crate::vehicle::model`]: slopes of sixth order at the samples) is measured. Between
//! samples k and k + 1 the record is the degree-7 Lagrange polynomial through the eight
//! samples k − 3 … k + 4 (the window shifted inwards at the ends). For band-limited content
//! its error falls as `(2π f/fs)⁸` — about 2e-5 of the amplitude for 20 Hz at 200 Hz
//! against the hold's 4e-4 — so the difference of the two estimates the hold's error (see
//! [`crate::vehicle::model::interpolation_error`]).

use super::SignalError;

/// Samples of each local interpolating polynomial.
const POINTS: usize = 8;

/// `x` (uniform samples) at `factor` times the rate through the degree-7 local Lagrange
/// interpolants of the module docs: `(len − 1)·factor + 1` values, the samples themselves
/// kept exactly. Needs at least 8 samples and `factor ≥ 1`.
pub fn refine(x: &[f64], factor: usize) -> Result<Vec<f64>, SignalError> {
    let n = x.len();
    if n < POINTS {
        return Err(SignalError::Invalid(format!(
            "the degree-7 interpolation needs at least {POINTS} samples, got {n}"
        )));
    }
    if factor == 0 {
        return Err(SignalError::Invalid(
            "refinement factor must be at least 1".into(),
        ));
    }
    // Basis weights at the fractional positions σ = j / factor of every window placement:
    // the node of sample k sits at offset `k − start` in the window.
    let basis = |at: f64| -> [f64; POINTS] {
        std::array::from_fn(|i| {
            (0..POINTS)
                .filter(|&m| m != i)
                .map(|m| (at - m as f64) / (i as f64 - m as f64))
                .product()
        })
    };
    let mut out = Vec::with_capacity((n - 1) * factor + 1);
    let mut cache: Option<(usize, Vec<[f64; POINTS]>)> = None;
    for k in 0..n - 1 {
        let start = k.saturating_sub(3).min(n - POINTS);
        let offset = k - start;
        if cache.as_ref().map(|c| c.0) != Some(offset) {
            let w = (1..factor)
                .map(|j| basis(offset as f64 + j as f64 / factor as f64))
                .collect();
            cache = Some((offset, w));
        }
        out.push(x[k]);
        if let Some((_, weights)) = &cache {
            for w in weights {
                out.push(
                    w.iter()
                        .zip(&x[start..start + POINTS])
                        .map(|(a, b)| a * b)
                        .sum(),
                );
            }
        }
    }
    out.push(x[n - 1]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    /// A degree-7 polynomial is reproduced to rounding everywhere, the ends included, and the
    /// samples are kept exactly.
    #[test]
    fn degree_seven_polynomials_are_reproduced_and_samples_kept() {
        let f = |t: f64| {
            let t = t / 10.0;
            0.3 - 1.2 * t + 0.05 * t.powi(2) + 0.2 * t.powi(3) - 0.1 * t.powi(5) + 0.03 * t.powi(7)
        };
        for n in [8, 9, 12, 40] {
            let x: Vec<f64> = (0..n).map(|i| f(i as f64)).collect();
            let y = super::refine(&x, 4).unwrap();
            assert_eq!(y.len(), (n - 1) * 4 + 1);
            for (j, v) in y.iter().enumerate() {
                let t = j as f64 / 4.0;
                assert!((v - f(t)).abs() < 1e-11, "n {n}, t {t}: {v} vs {}", f(t));
            }
            for i in 0..n {
                assert_eq!(y[4 * i], x[i]);
            }
        }
        assert!(super::refine(&[1.0; 7], 2).is_err());
        assert!(super::refine(&[1.0; 8], 0).is_err());
    }

    /// A sine at 0.1 of the rate: inside the record the error is within the centred
    /// interpolant's bound `|Π (σ − o_m)| / 8! · ω⁸`, largest at σ = 1/2 with the nodes at
    /// −3 … 4: `(3.5 · 2.5 · 1.5 · 0.5)² / 8! · ω⁸`.
    #[test]
    fn band_limited_content_is_reconstructed_to_the_degree_seven_bound() {
        let w = 2.0 * std::f64::consts::PI * 0.1;
        let x: Vec<f64> = (0..400).map(|i| (w * i as f64).sin()).collect();
        let y = super::refine(&x, 8).unwrap();
        let bound = (3.5_f64 * 2.5 * 1.5 * 0.5).powi(2) / 40320.0 * w.powi(8);
        let mut worst = 0.0_f64;
        for (j, v) in y.iter().enumerate().skip(8 * 4).take(8 * 390) {
            let t = j as f64 / 8.0;
            let e = (v - (w * t).sin()).abs();
            assert!(e <= bound, "t {t}: {e} > {bound}");
            worst = worst.max(e);
        }
        // Not loose either: the bound is reached within a factor of two.
        assert!(worst > 0.5 * bound, "{worst} vs {bound}");
    }
}
