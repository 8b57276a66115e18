//! The computational noise of a model response, estimated as in Moré & Wild (2011,
//! "Estimating computational noise", SIAM J. Sci. Comput. 33(3)): the response at
//! [`NOISE_POINTS`] equally spaced points along a direction, and from the k-th differences
//! Δᵏ of that sequence the level σ_k = (γ_k · mean (Δᵏ)²)^½ with γ_k = (k!)²/(2k)!, averaged
//! over k = 4…6 ([`difference_noise`]).
//!
//! This is done at two spacings, δ and 4δ: noise gives about the same level at both, while
//! the smooth part of a strongly curved response grows like the spacing to the k-th power.
//! A response counts as noisy when the two levels agree within a factor [`NOISE_RATIO`] (its
//! noise is then the level at 4δ, which sees more of sparse jumps), else as smooth (no noise).
//! The sizing of a central-difference step from the estimate is [`central_step`].

/// Points per spacing of the noise estimate (2 × this model evaluations).
pub(crate) const NOISE_POINTS: usize = 15;

/// Spacing of the noise estimate's points (in the caller's scaled variables).
pub(crate) const NOISE_SPACING: f64 = 1e-5;

/// Largest ratio of the noise levels at spacings 4δ and δ for a response to count as noisy
/// (smooth: ≥ 4⁴ = 256).
const NOISE_RATIO: f64 = 16.0;

/// The multiples of [`NOISE_SPACING`] at which the caller evaluates the response, in the
/// order [`noise_level`] expects: `1, 4, 2, 8, …, NOISE_POINTS, 4 NOISE_POINTS`.
pub(crate) fn multiples() -> Vec<f64> {
    (1..=NOISE_POINTS)
        .flat_map(|k| [k as f64, 4.0 * k as f64])
        .collect()
}

/// The noise level of a response from its value at the start `f0` and at the
/// [`multiples`] of the spacing (`rest`, in that order): the level at 4δ when the levels at
/// δ and 4δ agree within [`NOISE_RATIO`], else 0 (smooth).
pub(crate) fn noise_level(f0: f64, rest: &[f64]) -> f64 {
    let fine: Vec<f64> = std::iter::once(f0)
        .chain(rest.iter().step_by(2).copied())
        .collect();
    let coarse: Vec<f64> = std::iter::once(f0)
        .chain(rest.iter().skip(1).step_by(2).copied())
        .collect();
    let (na, nb) = (difference_noise(&fine), difference_noise(&coarse));
    if nb <= NOISE_RATIO * na {
        nb
    } else {
        0.0
    }
}

/// The central-difference step for a response with noise `noise` in variables where its
/// third derivative is of order one: central differences have error ≈ ε/h + h²M/6, which
/// the step (3ε)^⅓ balances (for a smooth model ε is rounding, ~1e-14, and the step the
/// classic ~3e-5), kept within `[min, max]`.
pub(crate) fn central_step(noise: f64, min: f64, max: f64) -> f64 {
    (3.0 * noise).cbrt().clamp(min, max.max(min))
}

/// The noise level of an equally spaced sequence (see the module documentation).
pub(crate) fn difference_noise(seq: &[f64]) -> f64 {
    let mut diff = seq.to_vec();
    let (mut sum, mut count) = (0.0, 0);
    let mut gamma = 1.0_f64;
    for k in 1..=6_usize {
        diff = diff.windows(2).map(|w| w[1] - w[0]).collect();
        // γ_k = (k!)²/(2k)! = γ_{k−1} · k² / ((2k − 1)·2k).
        gamma *= (k * k) as f64 / ((2 * k - 1) * 2 * k) as f64;
        if diff.is_empty() {
            break;
        }
        if k >= 4 {
            let ms = diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64;
            sum += (gamma * ms).sqrt();
            count += 1;
        }
    }
    if count > 0 {
        sum / count as f64
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The noise estimate: a smooth sequence gives (nearly) nothing; a trend plus Gaussian
    /// noise of standard deviation σ gives σ within the factor of ~3 Moré & Wild report for
    /// difference-table estimates from a handful of points.
    #[test]
    fn difference_table_estimates_the_noise_level() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let smooth: Vec<f64> = (0..8).map(|k| (0.3 + 1e-4 * k as f64).exp()).collect();
        assert!(
            difference_noise(&smooth) < 1e-14,
            "{}",
            difference_noise(&smooth)
        );
        let sigma = 1e-5;
        let normal = Normal::new(0.0, sigma).unwrap();
        for seed in 0..5 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let noisy: Vec<f64> = smooth.iter().map(|v| v + normal.sample(&mut rng)).collect();
            let est = difference_noise(&noisy);
            assert!(est > sigma / 3.0 && est < 3.0 * sigma, "seed {seed}: {est}");
        }
    }
}
