//! Local sensitivity: elasticities, one-at-a-time sweeps and acceptable intervals.

use rayon::prelude::*;
use serde::Serialize;

use super::problem::{describe, evaluate_all, Bounds, Index, IndexWithGradient};
use super::{Progress, SensitivityError};

/// Elasticities `e_i = (∂J/∂p_i)(p_i / J)` at `p` from the index's gradient; returns
/// `(J, ∂J/∂p, e)`.
pub fn elasticities<I: IndexWithGradient + ?Sized>(
    index: &I,
    p: &[f64],
) -> Result<(f64, Vec<f64>, Vec<f64>), SensitivityError> {
    let (j, g) = index.evaluate_with_gradient(p)?;
    if j == 0.0 || (j.is_finite() && j < 1e-150) {
        // Elasticities divide by J: a body the excitation does not move (a constant or a
        // vanishingly small input) has none.
        return Err(SensitivityError::Invalid(format!(
            "the index is {j:e} at {}: the excitation does not move the body (a constant or \
             negligible input?), so relative sensitivities are undefined",
            describe(index.names(), p)
        )));
    }
    if !j.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return Err(SensitivityError::NonFinite {
            at: describe(index.names(), p),
        });
    }
    let e = g.iter().zip(p).map(|(gi, pi)| gi * pi / j).collect();
    Ok((j, g, e))
}

/// The gradient of J at `p` by central differences with relative step `rel_step`
/// (absolute `rel_step` for a zero parameter), all 2d evaluations in parallel.
pub fn central_differences<I: Index + ?Sized>(
    index: &I,
    p: &[f64],
    rel_step: f64,
) -> Result<Vec<f64>, SensitivityError> {
    (0..p.len())
        .into_par_iter()
        .map(|i| {
            let h = if p[i] == 0.0 {
                rel_step
            } else {
                rel_step * p[i].abs()
            };
            let mut plus = p.to_vec();
            let mut minus = p.to_vec();
            plus[i] += h;
            minus[i] -= h;
            Ok((index.evaluate(&plus)? - index.evaluate(&minus)?) / (2.0 * h))
        })
        .collect()
}

/// A one-at-a-time sweep of one parameter (the others at nominal).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    /// Parameter values (increasing, the nominal value included).
    pub values: Vec<f64>,
    /// J at each value.
    pub index: Vec<f64>,
}

/// The sweep grid of one parameter: `points` evenly spaced values over `[lo, hi]`, with the
/// interior grid point nearest to the nominal value replaced by the nominal value when it lies
/// inside (so every sweep has `points` values, increasing, and passes through the nominal).
pub fn sweep_grid(lo: f64, hi: f64, nominal: f64, points: usize) -> Vec<f64> {
    let n = points.max(2);
    let mut v: Vec<f64> = (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect();
    if nominal > lo && nominal < hi && n > 2 {
        let step = (hi - lo) / (n - 1) as f64;
        let k = (((nominal - lo) / step).round() as usize).clamp(1, n - 2);
        v[k] = nominal;
    }
    v
}

/// Sweeps every parameter over its range with `points` grid points (all evaluations in
/// parallel).
pub fn sweeps<I: Index + ?Sized>(
    index: &I,
    nominal: &[f64],
    ranges: &Bounds,
    points: usize,
    progress: &dyn Progress,
) -> Result<Vec<Sweep>, SensitivityError> {
    if !(2..=10_000).contains(&points) {
        return Err(SensitivityError::SampleCount {
            option: "sweep points",
            value: points,
            expected: "2 to 10000",
        });
    }
    let grids: Vec<Vec<f64>> = (0..nominal.len())
        .map(|i| sweep_grid(ranges.lo[i], ranges.hi[i], nominal[i], points))
        .collect();
    let mut pts = Vec::new();
    for (i, g) in grids.iter().enumerate() {
        for &v in g {
            let mut p = nominal.to_vec();
            p[i] = v;
            pts.push(p);
        }
    }
    progress.start("one-at-a-time sweeps", pts.len() as u64);
    let f = evaluate_all(index, &pts, progress)?;
    progress.finish();
    let mut out = Vec::with_capacity(grids.len());
    let mut at = 0;
    for g in grids {
        let n = g.len();
        out.push(Sweep {
            values: g,
            index: f[at..at + n].to_vec(),
        });
        at += n;
    }
    Ok(out)
}

/// Locates, by bisection, the boundary J = `limit` between an acceptable value `inside`
/// (J ≤ limit) and an unacceptable value `outside` (J > limit) of parameter `i`, until the
/// bracket is narrower than `tol` (absolute); returns the acceptable end of the bracket.
pub fn bisect_boundary<I: Index + ?Sized>(
    index: &I,
    nominal: &[f64],
    i: usize,
    mut inside: f64,
    mut outside: f64,
    limit: f64,
    tol: f64,
) -> Result<f64, SensitivityError> {
    let mut p = nominal.to_vec();
    for _ in 0..200 {
        if (outside - inside).abs() <= tol {
            break;
        }
        let mid = 0.5 * (inside + outside);
        p[i] = mid;
        let j = index.evaluate(&p)?;
        if !j.is_finite() {
            return Err(SensitivityError::NonFinite {
                at: describe(index.names(), &p),
            });
        }
        if j <= limit {
            inside = mid;
        } else {
            outside = mid;
        }
    }
    Ok(inside)
}

/// The minimum of J over parameter `i` in `[a, b]` (the others at `nominal`; J at the ends
/// known, `(a, J(a))`, `(b, J(b))`) by golden-section search to `tol` (absolute): `(value,
/// J)`, the better end when J is monotone there.
fn golden_minimum<I: Index + ?Sized>(
    index: &I,
    nominal: &[f64],
    i: usize,
    ((mut a, ja), (mut b, jb)): ((f64, f64), (f64, f64)),
    tol: f64,
) -> Result<(f64, f64), SensitivityError> {
    let ends = [(a, ja), (b, jb)];
    let mut p = nominal.to_vec();
    let mut eval = |x: f64| -> Result<f64, SensitivityError> {
        p[i] = x;
        let j = index.evaluate(&p)?;
        if j.is_finite() {
            Ok(j)
        } else {
            Err(SensitivityError::NonFinite {
                at: describe(index.names(), &p),
            })
        }
    };
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut fc, mut fd) = (eval(c)?, eval(d)?);
    for _ in 0..200 {
        if (b - a).abs() <= tol {
            break;
        }
        if fc <= fd {
            (b, d, fd) = (d, c, fc);
            c = b - r * (b - a);
            fc = eval(c)?;
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + r * (b - a);
            fd = eval(d)?;
        }
    }
    // The bracket's inner points, or an end of the search interval (J there is known).
    Ok([(c, fc), (d, fd), ends[0], ends[1]]
        .into_iter()
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .unwrap_or((c, fc)))
}

/// The acceptable interval of parameter `i` (the others at `nominal`): the connected set of
/// values in the sweep's range with J ≤ `limit` that contains the nominal value — or, if the
/// nominal value is unacceptable, the best sweep point, or when no sweep point is acceptable
/// the minimum of J between that point's neighbours (a dip the sweep stepped over) — with
/// both ends located by bisection to `rel_tol` of the nominal value's magnitude (of the
/// range if the nominal is zero). An end where J stays under the limit up to the range bound
/// is that bound. `None` when no value is found acceptable.
pub fn acceptable_interval<I: Index + ?Sized>(
    index: &I,
    nominal: &[f64],
    i: usize,
    sweep: &Sweep,
    limit: f64,
    rel_tol: f64,
) -> Result<Option<[f64; 2]>, SensitivityError> {
    let v = &sweep.values;
    let f = &sweep.index;
    if v.is_empty() {
        return Ok(None);
    }
    let range = v[v.len() - 1] - v[0];
    let scale = if nominal[i] != 0.0 {
        nominal[i].abs()
    } else {
        range
    };
    let tol = rel_tol * scale;
    // The start: the nominal grid point if acceptable, else the best acceptable point.
    let start = match v.iter().position(|&x| x == nominal[i]) {
        Some(k) if f[k] <= limit => k,
        _ => {
            let best = (0..v.len()).min_by(|&a, &b| f[a].total_cmp(&f[b]));
            match best {
                Some(k) if f[k] <= limit => k,
                // No sweep point is acceptable, but the sweep may step over a dip: J's minimum
                // between the best point's neighbours (golden section) decides.
                Some(k) => {
                    let (ka, kb) = (k.saturating_sub(1), (k + 1).min(v.len() - 1));
                    let (a, b) = (v[ka], v[kb]);
                    let ends = ((a, f[ka]), (b, f[kb]));
                    let (xm, jm) = golden_minimum(index, nominal, i, ends, tol)?;
                    if jm > limit {
                        return Ok(None);
                    }
                    let lo = if xm > a {
                        bisect_boundary(index, nominal, i, xm, a, limit, tol)?
                    } else {
                        a
                    };
                    let hi = if xm < b {
                        bisect_boundary(index, nominal, i, xm, b, limit, tol)?
                    } else {
                        b
                    };
                    return Ok(Some([lo, hi]));
                }
                None => return Ok(None),
            }
        }
    };
    let mut hi_k = start;
    while hi_k + 1 < v.len() && f[hi_k + 1] <= limit {
        hi_k += 1;
    }
    let mut lo_k = start;
    while lo_k > 0 && f[lo_k - 1] <= limit {
        lo_k -= 1;
    }
    let hi = if hi_k + 1 < v.len() {
        bisect_boundary(index, nominal, i, v[hi_k], v[hi_k + 1], limit, tol)?
    } else {
        v[hi_k]
    };
    let lo = if lo_k > 0 {
        bisect_boundary(index, nominal, i, v[lo_k], v[lo_k - 1], limit, tol)?
    } else {
        v[lo_k]
    };
    Ok(Some([lo, hi]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensitivity::NoProgress;

    /// J = (p0 - 1)² + 0.5 p1, with analytic gradient.
    struct Bowl(Vec<String>);
    impl Index for Bowl {
        fn names(&self) -> &[String] {
            &self.0
        }
        fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
            Ok((p[0] - 1.0).powi(2) + 0.5 * p[1])
        }
    }
    impl IndexWithGradient for Bowl {
        fn evaluate_with_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>), SensitivityError> {
            Ok((self.evaluate(p)?, vec![2.0 * (p[0] - 1.0), 0.5]))
        }
    }

    #[test]
    fn acceptable_interval_ends_match_the_analytic_roots() {
        let f = Bowl(vec!["a".into(), "b".into()]);
        let nominal = [1.2, 1.0];
        let ranges = Bounds::new(f.names(), vec![0.0, 0.5], vec![3.0, 1.5]).unwrap();
        let sw = sweeps(&f, &nominal, &ranges, 21, &NoProgress).unwrap();
        // J ≤ 1.5 ⇔ (a - 1)² ≤ 1 ⇔ a ∈ [0, 2]; the lower end is the range bound.
        let iv = acceptable_interval(&f, &nominal, 0, &sw[0], 1.5, 1e-3)
            .unwrap()
            .unwrap();
        assert_eq!(iv[0], 0.0);
        assert!(iv[1] <= 2.0 && 2.0 - iv[1] <= 1e-3 * 1.2, "{iv:?}");
        // J ≤ 0.54 in b ⇔ b ≤ 1.0
        let iv = acceptable_interval(&f, &nominal, 1, &sw[1], 0.54, 1e-3)
            .unwrap()
            .unwrap();
        assert!(iv[1] <= 1.0 && 1.0 - iv[1] <= 1e-3 && iv[0] == 0.5);
        // A dip between two sweep points (helper h31: a damper's J ≤ 0.6 on [342, 927] N s/m
        // between sweep points at 0.616 and 0.607 was reported as none): J = 1 − ½ exp(−x²),
        // x = (a − 0.53)/0.02, ≤ 0.8 for |x| ≤ √(−ln 0.4); no point of an 11-point sweep of
        // [0, 1] is within it.
        struct Dip(Vec<String>);
        impl Index for Dip {
            fn names(&self) -> &[String] {
                &self.0
            }
            fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
                Ok(1.0 - 0.5 * (-((p[0] - 0.53) / 0.02).powi(2)).exp())
            }
        }
        let dip = Dip(vec!["a".into()]);
        let nominal_dip = [0.2];
        let ranges = Bounds::new(dip.names(), vec![0.0], vec![1.0]).unwrap();
        let sw = sweeps(&dip, &nominal_dip, &ranges, 11, &NoProgress).unwrap();
        assert!(sw[0].index.iter().all(|&j| j > 0.8));
        let half = 0.02 * (-(0.4f64.ln())).sqrt();
        let iv = acceptable_interval(&dip, &nominal_dip, 0, &sw[0], 0.8, 1e-3)
            .unwrap()
            .unwrap();
        let tol = 1e-3 * 0.2;
        assert!(
            (iv[0] - (0.53 - half)).abs() <= tol && (iv[1] - (0.53 + half)).abs() <= tol,
            "{iv:?}"
        );
        // Under a limit below the dip's floor there is none.
        assert!(
            acceptable_interval(&dip, &nominal_dip, 0, &sw[0], 0.45, 1e-3)
                .unwrap()
                .is_none()
        );
        let (_, g, e) = elasticities(&f, &nominal).unwrap();
        let cd = central_differences(&f, &nominal, 1e-5).unwrap();
        assert!((g[0] - cd[0]).abs() < 1e-8 && (e[1] - 0.5 / 0.54).abs() < 1e-12);
    }
}
