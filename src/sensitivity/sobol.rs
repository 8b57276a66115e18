//! Global (variance-based) sensitivity: Sobol first-order and total indices.
//!
//! Sampling (Saltelli 2002/2010): two base matrices A and B of N points each from one
//! Owen-scrambled Sobol sequence of dimension 2d (`sobol_burley`; A uses dimensions 0..d,
//! B dimensions d..2d), and for every parameter i the matrix AB_i — A with column i taken
//! from B: N (d + 2) evaluations in all. Estimators (Saltelli et al. 2010, *Comput. Phys.
//! Commun.* 181, table 2):
//!
//! ```text
//! S_i  = (1/N) Σ f(B) (f(AB_i) − f(A)) / V          (Saltelli 2010)
//! ST_i = (1/2N) Σ (f(A) − f(AB_i))² / V             (Jansen 1999)
//! ```
//!
//! with V the variance of all f(A) and f(B). 95 % intervals are percentile bootstrap
//! intervals over the N sample rows (ChaCha8 seeded: same seed, same intervals).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::problem::{evaluate_all, Bounds, Index};
use super::{Progress, SensitivityError};

/// Options of a Sobol study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SobolSettings {
    /// Base sample size N (a power of two keeps the Sobol balance); 2 ≤ N < 65 536.
    pub samples: usize,
    /// Bootstrap resamples for the intervals, 10 to 100 000.
    pub bootstrap: usize,
    /// Scrambling and bootstrap seed.
    pub seed: u64,
}

impl Default for SobolSettings {
    fn default() -> Self {
        Self {
            samples: 512,
            bootstrap: 500,
            seed: 1,
        }
    }
}

impl SobolSettings {
    /// Checks the options against the dimension `d`.
    pub fn validate(&self, d: usize) -> Result<(), SensitivityError> {
        if !(2..65_536).contains(&self.samples) {
            return Err(SensitivityError::SampleCount {
                option: "sobol samples",
                value: self.samples,
                expected: "2 to 65535",
            });
        }
        if d == 0 || 2 * d > sobol_burley::NUM_DIMENSIONS as usize {
            return Err(SensitivityError::SampleCount {
                option: "parameters for a Sobol study",
                value: d,
                expected: "1 to 128",
            });
        }
        // Fewer than 10 resamples give no interval worth the name (0 gave [S, S]).
        if !(10..=100_000).contains(&self.bootstrap) {
            return Err(SensitivityError::SampleCount {
                option: "bootstrap resamples",
                value: self.bootstrap,
                expected: "10 to 100000",
            });
        }
        Ok(())
    }
}

/// The Sobol indices of one parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SobolIndex {
    /// Parameter name.
    pub name: String,
    /// First-order index S_i.
    pub s1: f64,
    /// Total index ST_i.
    pub st: f64,
    /// 95 % bootstrap interval of S_i.
    pub s1_ci95: [f64; 2],
    /// 95 % bootstrap interval of ST_i.
    pub st_ci95: [f64; 2],
}

/// The result of a Sobol study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SobolResult {
    /// One entry per parameter, in the index's order.
    pub indices: Vec<SobolIndex>,
    /// Mean of J over A and B.
    pub mean: f64,
    /// Variance of J over A and B.
    pub variance: f64,
    /// Model evaluations, N (d + 2).
    pub evaluations: usize,
}

/// The Saltelli design in physical units: rows A (N), then B (N), then AB_1 .. AB_d (N each).
pub fn saltelli_points(
    bounds: &Bounds,
    settings: &SobolSettings,
) -> Result<Vec<Vec<f64>>, SensitivityError> {
    let d = bounds.len();
    settings.validate(d)?;
    let n = settings.samples;
    let seed = (settings.seed ^ (settings.seed >> 32)) as u32;
    let unit = |row: usize, dim: usize| -> f64 {
        // Centre of the f32 cell: keeps points strictly inside (0, 1).
        (sobol_burley::sample(row as u32, dim as u32, seed) as f64) + 0.5 / 16_777_216.0
    };
    let mut a = Vec::with_capacity(n);
    let mut b = Vec::with_capacity(n);
    for row in 0..n {
        let ua: Vec<f64> = (0..d).map(|j| unit(row, j)).collect();
        let ub: Vec<f64> = (0..d).map(|j| unit(row, d + j)).collect();
        let mut pa = vec![0.0; d];
        let mut pb = vec![0.0; d];
        bounds.from_unit(&ua, &mut pa);
        bounds.from_unit(&ub, &mut pb);
        a.push(pa);
        b.push(pb);
    }
    let mut points = Vec::with_capacity(n * (d + 2));
    points.extend(a.iter().cloned());
    points.extend(b.iter().cloned());
    for i in 0..d {
        for row in 0..n {
            let mut p = a[row].clone();
            p[i] = b[row][i];
            points.push(p);
        }
    }
    Ok(points)
}

/// Estimates (S_i, ST_i) for all i from the evaluations over the sample rows `rows`
/// (`fab[i]` holds f(AB_i)). Zero variance gives zero indices.
///
/// First order: Saltelli et al. (2010), `S_i = mean(f_B (f_ABi − f_A)) / V`, with `f_B`
/// centred on the rows' mean. Both forms estimate the same thing (`f_ABi − f_A` has mean
/// zero), but uncentred the estimate's variance grows with `mean² / V`: an index whose mean is
/// four times its spread (a comfort index of 0.71 ± 0.16 m/s²) had bootstrap intervals five
/// times too wide, reaching above 1. Centred, the indices and their intervals do not change
/// when a constant is added to f, as indices of variance must not. Total: Jansen's
/// `ST_i = mean((f_A − f_ABi)²) / 2V`, which is translation-invariant already.
pub fn estimate(fa: &[f64], fb: &[f64], fab: &[Vec<f64>], rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
    let m = rows.len() as f64;
    let mean = rows.iter().map(|&r| fa[r] + fb[r]).sum::<f64>() / (2.0 * m);
    let var = rows
        .iter()
        .map(|&r| (fa[r] - mean).powi(2) + (fb[r] - mean).powi(2))
        .sum::<f64>()
        / (2.0 * m - 1.0);
    if var <= 0.0 {
        return (vec![0.0; fab.len()], vec![0.0; fab.len()]);
    }
    let s1 = fab
        .iter()
        .map(|f| {
            rows.iter()
                .map(|&r| (fb[r] - mean) * (f[r] - fa[r]))
                .sum::<f64>()
                / m
                / var
        })
        .collect();
    let st = fab
        .iter()
        .map(|f| rows.iter().map(|&r| (fa[r] - f[r]).powi(2)).sum::<f64>() / (2.0 * m) / var)
        .collect();
    (s1, st)
}

fn percentile_interval(mut v: Vec<f64>) -> [f64; 2] {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (v.len() - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        let j = (i + 1).min(v.len() - 1);
        v[i] * (1.0 - f) + v[j] * f
    };
    [q(0.025), q(0.975)]
}

/// Runs a Sobol study of `index` over `bounds` (uniform distributions).
pub fn sobol_indices<I: Index + ?Sized>(
    index: &I,
    bounds: &Bounds,
    settings: &SobolSettings,
    progress: &dyn Progress,
) -> Result<SobolResult, SensitivityError> {
    let d = bounds.len();
    if index.names().len() != d {
        return Err(SensitivityError::Invalid(format!(
            "index has {} parameters but the bounds have {d}",
            index.names().len()
        )));
    }
    let points = saltelli_points(bounds, settings)?;
    progress.start("Sobol (Saltelli sampling)", points.len() as u64);
    let f = evaluate_all(index, &points, progress)?;
    progress.finish();
    Ok(indices_from_evaluations(index.names(), &f, d, settings))
}

/// The indices from evaluations laid out as [`saltelli_points`] lays out the points.
pub fn indices_from_evaluations(
    names: &[String],
    f: &[f64],
    d: usize,
    settings: &SobolSettings,
) -> SobolResult {
    let n = settings.samples;
    let fa = &f[..n];
    let fb = &f[n..2 * n];
    let fab: Vec<Vec<f64>> = (0..d)
        .map(|i| f[(2 + i) * n..(3 + i) * n].to_vec())
        .collect();
    let all: Vec<usize> = (0..n).collect();
    let (s1, st) = estimate(fa, fb, &fab, &all);
    let mut boot_s1 = vec![Vec::with_capacity(settings.bootstrap); d];
    let mut boot_st = vec![Vec::with_capacity(settings.bootstrap); d];
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut rows = vec![0usize; n];
    for _ in 0..settings.bootstrap {
        for r in rows.iter_mut() {
            *r = rng.random_range(0..n);
        }
        let (b1, bt) = estimate(fa, fb, &fab, &rows);
        for i in 0..d {
            boot_s1[i].push(b1[i]);
            boot_st[i].push(bt[i]);
        }
    }
    let mean = (fa.iter().sum::<f64>() + fb.iter().sum::<f64>()) / (2 * n) as f64;
    let variance =
        fa.iter().chain(fb).map(|v| (v - mean).powi(2)).sum::<f64>() / (2 * n - 1) as f64;
    let indices = (0..d)
        .map(|i| SobolIndex {
            name: names[i].clone(),
            s1: s1[i],
            st: st[i],
            s1_ci95: if settings.bootstrap > 0 {
                percentile_interval(std::mem::take(&mut boot_s1[i]))
            } else {
                [s1[i], s1[i]]
            },
            st_ci95: if settings.bootstrap > 0 {
                percentile_interval(std::mem::take(&mut boot_st[i]))
            } else {
                [st[i], st[i]]
            },
        })
        .collect();
    SobolResult {
        indices,
        mean,
        variance,
        evaluations: f.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensitivity::problem::{ishigami_indices, Ishigami};
    use crate::sensitivity::NoProgress;

    /// Resample counts that give no interval (0 gave the zero-width [S, S]) and absurd ones
    /// are errors naming the option.
    #[test]
    fn bootstrap_counts_outside_10_to_100000_are_errors() {
        let ok = SobolSettings::default();
        assert!(ok.validate(3).is_ok());
        for b in [0, 9, 100_001] {
            let s = SobolSettings { bootstrap: b, ..ok };
            let e = s.validate(3).unwrap_err().to_string();
            assert!(
                e.contains("bootstrap resamples") && e.contains("10 to 100000"),
                "{e}"
            );
        }
        assert!(SobolSettings {
            bootstrap: 10,
            ..ok
        }
        .validate(3)
        .is_ok());
    }

    /// Ishigami (a = 7, b = 0.1) against the analytic indices S = (0.3139, 0.4424, 0),
    /// ST = (0.5576, 0.4424, 0.2437).
    #[test]
    fn ishigami_indices_match_analytic_values() {
        let f = Ishigami::new(7.0, 0.1);
        let settings = SobolSettings {
            samples: 8192,
            bootstrap: 200,
            seed: 7,
        };
        let r = sobol_indices(&f, &f.bounds(), &settings, &NoProgress).unwrap();
        let (s1, st) = ishigami_indices(7.0, 0.1);
        assert!((s1[0] - 0.3139).abs() < 1e-3 && (st[2] - 0.2437).abs() < 1e-3);
        for i in 0..3 {
            let got = &r.indices[i];
            assert!(
                (got.s1 - s1[i]).abs() < 0.02,
                "S{} {} vs {}",
                i + 1,
                got.s1,
                s1[i]
            );
            assert!(
                (got.st - st[i]).abs() < 0.02,
                "ST{} {} vs {}",
                i + 1,
                got.st,
                st[i]
            );
            // The bootstrap intervals cover the truth (up to the bias of a finite N).
            assert!(got.s1_ci95[0] - 0.01 <= s1[i] && s1[i] <= got.s1_ci95[1] + 0.01);
            assert!(got.st_ci95[0] - 0.01 <= st[i] && st[i] <= got.st_ci95[1] + 0.01);
            assert!(got.s1_ci95[1] - got.s1_ci95[0] < 0.1);
        }
        assert_eq!(r.evaluations, 8192 * 5);
    }

    /// Ishigami plus a constant. Sobol indices are ratios of variances, so the offset must
    /// change nothing: not the indices, and not their bootstrap intervals (to rounding). The
    /// uncentred first-order estimator fails this: an offset of 100 (about 27 standard
    /// deviations of f) moves its S1 and widens its intervals.
    #[test]
    fn a_constant_offset_changes_neither_indices_nor_intervals() {
        struct Offset(Ishigami, f64);
        impl Index for Offset {
            fn names(&self) -> &[String] {
                self.0.names()
            }
            fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
                Ok(self.0.evaluate(p)? + self.1)
            }
        }
        let settings = SobolSettings {
            samples: 2048,
            bootstrap: 200,
            seed: 11,
        };
        let f = Ishigami::new(7.0, 0.1);
        let bounds = f.bounds();
        let plain =
            sobol_indices(&Offset(f.clone(), 0.0), &bounds, &settings, &NoProgress).unwrap();
        let shifted = sobol_indices(&Offset(f, 100.0), &bounds, &settings, &NoProgress).unwrap();
        for (a, b) in plain.indices.iter().zip(&shifted.indices) {
            for (x, y) in [
                (a.s1, b.s1),
                (a.st, b.st),
                (a.s1_ci95[0], b.s1_ci95[0]),
                (a.s1_ci95[1], b.s1_ci95[1]),
                (a.st_ci95[0], b.st_ci95[0]),
                (a.st_ci95[1], b.st_ci95[1]),
            ] {
                assert!((x - y).abs() < 1e-9, "{}: {x} vs {y}", a.name);
            }
            assert!(
                b.s1_ci95[1] - b.s1_ci95[0] < 0.2,
                "{}: {:?}",
                b.name,
                b.s1_ci95
            );
        }
    }

    #[test]
    fn same_seed_same_result_and_bad_counts_are_errors() {
        let f = Ishigami::new(7.0, 0.1);
        let s = SobolSettings {
            samples: 64,
            bootstrap: 20,
            seed: 3,
        };
        let a = sobol_indices(&f, &f.bounds(), &s, &NoProgress).unwrap();
        let b = sobol_indices(&f, &f.bounds(), &s, &NoProgress).unwrap();
        assert_eq!(a, b);
        let bad = SobolSettings { samples: 1, ..s };
        assert!(sobol_indices(&f, &f.bounds(), &bad, &NoProgress).is_err());
    }
}
