//! Statistics at the solution: standard errors, Student-t intervals, correlations and
//! identifiability warnings.
//!
//! With `J` the (weighted) Jacobian at the solution, `m` residuals and `k` parameters that
//! are not at a bound, the residual variance is `s² = Σ rᵢ² / (m − k)` and the covariance of
//! the estimates `s² (JᵀJ)⁻¹`, computed from the SVD (faer) of the triangular factor of the
//! free columns (`JᵀJ = RᵀR`) as `s² V Σ⁻² Vᵀ`; singular values below `1e-12 σ_max` are
//! dropped (pseudo-inverse) and reported. 95 % intervals are `value ± t₀.₉₇₅(m − k) · se`.
//!
//! A parameter at one of its bounds has no error bar: the solution there is a constrained
//! minimum, so the quadratic approximation that gives the error bar does not hold. It is
//! flagged `at_bound` with a plain-language reason and left out of the covariance (the others'
//! errors are conditional on it).

use faer::Mat;

use super::linearization::Linearization;
use super::tdist::t_quantile;

/// Correlation magnitude above which a warning is issued.
pub const CORRELATION_WARNING: f64 = 0.95;
/// Condition number of the scaled Jacobian above which a warning is issued.
pub const CONDITION_WARNING: f64 = 1e6;

/// Statistics of one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamStats {
    /// Standard error (physical units), `None` when it cannot be computed.
    pub std_error: Option<f64>,
    /// 95 % confidence interval, `None` when it cannot be computed.
    pub ci95: Option<[f64; 2]>,
    /// True when the value sits on a bound.
    pub at_bound: bool,
}

/// Statistics of a whole fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitStatistics {
    /// One per parameter, in order.
    pub params: Vec<ParamStats>,
    /// Indices of the parameters in the correlation matrix (those with error bars).
    pub corr_index: Vec<usize>,
    /// Correlation matrix of those parameters.
    pub correlation: Vec<Vec<f64>>,
    /// Covariance matrix of those parameters, physical units (`s²` times the inverse of the
    /// scaled normal matrix, with the null directions dropped).
    pub covariance: Vec<Vec<f64>>,
    /// Singular values of the scaled Jacobian of those parameters, descending.
    pub singular_values: Vec<f64>,
    /// Residual variance `s²` (of the weighted residuals).
    pub sigma2: f64,
    /// Degrees of freedom `m − k`.
    pub dof: usize,
    /// The t quantile used for the intervals.
    pub t95: f64,
    /// Plain-language warnings.
    pub warnings: Vec<String>,
}

/// Relative distance to a bound below which a parameter counts as at the bound.
const BOUND_TOL: f64 = 1e-9;

/// The residual whiteness of one channel: `(τ, ρ₁)`, its integrated autocorrelation time
/// τ = 1 + 2 Σ_{l≥1} ρ(l) (in samples) and its lag-1 autocorrelation ρ₁, or `None` for a
/// constant or too short series.
///
/// τ is the factor by which correlation in time inflates the variance of a least-squares
/// estimate whose sensitivity varies slowly over the correlation time (for a mean of an AR(1)
/// series, (1 + φ)/(1 − φ)); 1 for white residuals, where the white-noise covariance
/// `s² (JᵀJ)⁻¹` of [`fit_statistics`] holds. The sum is Geyer's initial positive sequence
/// (pairs ρ(2m) + ρ(2m + 1) summed while positive, each at most the previous), which
/// stops before the noisy tail of the estimated ρ; the autocorrelation is by FFT.
pub fn residual_whiteness(r: &[f64]) -> Option<(f64, f64)> {
    let n = r.len();
    if n < 4 {
        return None;
    }
    let rho = crate::signal::stats::autocorrelation(r, n - 1).ok()?;
    let mut sum = 0.0;
    let mut last = f64::INFINITY;
    let mut m = 0;
    while 2 * m + 1 < n {
        let pair = (rho[2 * m] + rho[2 * m + 1]).min(last);
        if pair <= 0.0 {
            break;
        }
        sum += pair;
        last = pair;
        m += 1;
    }
    let tau = (2.0 * sum - 1.0).clamp(1.0 / n as f64, n as f64);
    Some((tau, rho[1]))
}

/// Computes the statistics (see the module documentation). `lin` is the reduction at the
/// solution (prefer [`super::linearization::Reduction::Qr`]) in parameters scaled by
/// `scale`; `values`, `lower`, `upper` are physical; `names` label warnings.
pub fn fit_statistics(
    lin: &Linearization,
    scale: &[f64],
    values: &[f64],
    lower: &[f64],
    upper: &[f64],
    names: &[String],
) -> FitStatistics {
    let n = values.len();
    let mut warnings = Vec::new();
    let mut params = vec![
        ParamStats {
            std_error: None,
            ci95: None,
            at_bound: false,
        };
        n
    ];
    let name = |j: usize| names.get(j).map_or("?", String::as_str);
    let mut free = Vec::new();
    for j in 0..n {
        let tol = BOUND_TOL * scale[j].abs().max(values[j].abs());
        let side = if values[j] - lower[j] <= tol {
            Some(("lower", lower[j]))
        } else if upper[j] - values[j] <= tol {
            Some(("upper", upper[j]))
        } else {
            None
        };
        if let Some((side, b)) = side {
            params[j].at_bound = true;
            warnings.push(format!(
                "{} is at its {side} bound {b}: the fit wants to go past it, so no error bar can \
                 be computed; widen the bound if it is not physical, or fix the parameter",
                name(j)
            ));
        } else {
            free.push(j);
        }
    }
    let m = lin.rows;
    let k = free.len();
    let dof = m.saturating_sub(k);
    let mut out = FitStatistics {
        params,
        corr_index: free.clone(),
        correlation: Vec::new(),
        covariance: Vec::new(),
        singular_values: Vec::new(),
        sigma2: f64::NAN,
        dof,
        t95: f64::NAN,
        warnings,
    };
    if k == 0 {
        return out;
    }
    if dof == 0 {
        out.warnings.push(format!(
            "only {m} residuals for {k} parameters: no error bars can be computed"
        ));
        return out;
    }
    let sigma2 = lin.sum_sq / dof as f64;
    let t95 = t_quantile(0.975, dof as f64);
    out.sigma2 = sigma2;
    out.t95 = t95;
    // Free columns of R (n × k).
    let rf = Mat::from_fn(n, k, |i, c| lin.r[(i, free[c])]);
    let svd = match rf.thin_svd() {
        Ok(s) => s,
        Err(_) => {
            out.warnings
                .push("the SVD of the Jacobian did not converge: no error bars".into());
            return out;
        }
    };
    let s = svd.S().column_vector();
    let v = svd.V();
    let sv: Vec<f64> = (0..k).map(|i| s[i]).collect();
    let smax = sv.iter().cloned().fold(0.0, f64::max);
    // cov_scaled = V diag(1/s²) Vᵀ with small singular values dropped.
    let mut cov = Mat::<f64>::zeros(k, k);
    for (c, &sc) in sv.iter().enumerate() {
        if sc <= 1e-12 * smax || sc == 0.0 {
            // dominant parameters of the null direction
            let dir = dominant(v, c, &free, names);
            out.warnings.push(format!(
                "the data cannot distinguish changes along one direction of the parameters \
                 (singular value {:.2e} of {:.2e}; mostly {dir}): these are not identifiable \
                 together and their error bars are lower limits",
                sc, smax
            ));
            continue;
        }
        let w = 1.0 / (sc * sc);
        for a in 0..k {
            for b in 0..k {
                cov[(a, b)] += v[(a, c)] * v[(b, c)] * w;
            }
        }
    }
    if let Some(&smin) = sv.iter().rev().find(|s| **s > 1e-12 * smax) {
        let cond = smax / smin;
        if cond > CONDITION_WARNING {
            let c = sv.iter().rposition(|s| *s > 1e-12 * smax).unwrap_or(0);
            let dir = dominant(v, c, &free, names);
            out.warnings.push(format!(
                "poorly identifiable: the weighted Jacobian's condition number is {cond:.2e}; \
                 the weakest direction is mostly {dir}"
            ));
        }
    }
    let mut corr = vec![vec![0.0; k]; k];
    for a in 0..k {
        let ja = free[a];
        let var = sigma2 * cov[(a, a)];
        let se = scale[ja] * var.max(0.0).sqrt();
        if se.is_finite() {
            out.params[ja].std_error = Some(se);
            out.params[ja].ci95 = Some([values[ja] - t95 * se, values[ja] + t95 * se]);
        }
        for b in 0..k {
            let den = (cov[(a, a)] * cov[(b, b)]).sqrt();
            corr[a][b] = if den > 0.0 {
                (cov[(a, b)] / den).clamp(-1.0, 1.0)
            } else if a == b {
                1.0
            } else {
                0.0
            };
        }
    }
    correlation_warnings(&corr, &free, names, &mut out.warnings);
    out.covariance = (0..k)
        .map(|a| {
            (0..k)
                .map(|b| sigma2 * scale[free[a]] * scale[free[b]] * cov[(a, b)])
                .collect()
        })
        .collect();
    out.correlation = corr;
    out.singular_values = sv;
    out
}

/// Most parameters a warning lists by name.
const LISTED: usize = 8;

/// `names` joined with ", ", at most [`LISTED`] of them, then "and N more".
fn listing(names: &[String]) -> String {
    if names.len() <= LISTED {
        names.join(", ")
    } else {
        format!(
            "{} and {} more",
            names[..LISTED].join(", "),
            names.len() - LISTED
        )
    }
}

/// "a, b and c": the parameters whose components of column `c` of `v` are at least half the
/// largest (and above 0.2), largest first.
fn dominant(v: faer::MatRef<'_, f64>, c: usize, free: &[usize], names: &[String]) -> String {
    let k = free.len();
    let mut comp: Vec<(f64, usize)> = (0..k).map(|a| (v[(a, c)].abs(), free[a])).collect();
    comp.sort_by(|x, y| y.0.total_cmp(&x.0));
    let largest = comp.first().map_or(0.0, |c| c.0);
    let top: Vec<String> = comp
        .iter()
        .filter(|(w, _)| *w > 0.2 && *w >= 0.5 * largest)
        .map(|(_, j)| names.get(*j).cloned().unwrap_or_default())
        .collect();
    if top.is_empty() {
        "a mixture of many parameters".into()
    } else {
        listing(&top)
    }
}

/// Warns of the strongly correlated pairs (|r| > [`CORRELATION_WARNING`]): one warning per
/// pair, or — when a group of more than two parameters is linked by such pairs — one warning
/// for the whole group (ten pairs of five parameters are one finding, not ten).
fn correlation_warnings(
    corr: &[Vec<f64>],
    free: &[usize],
    names: &[String],
    warnings: &mut Vec<String>,
) {
    let k = free.len();
    let name = |a: usize| names.get(free[a]).cloned().unwrap_or_default();
    let strong = |a: usize, b: usize| corr[a][b].abs() > CORRELATION_WARNING;
    // Groups: connected components of the strong-pair graph, in order of first member.
    let mut group = vec![usize::MAX; k];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for a in 0..k {
        if group[a] != usize::MAX || !(0..k).any(|b| b != a && strong(a, b)) {
            continue;
        }
        let g = groups.len();
        let mut members = vec![a];
        group[a] = g;
        let mut i = 0;
        while i < members.len() {
            let x = members[i];
            for (b, gb) in group.iter_mut().enumerate() {
                if *gb == usize::MAX && b != x && strong(x, b) {
                    *gb = g;
                    members.push(b);
                }
            }
            i += 1;
        }
        members.sort_unstable();
        groups.push(members);
    }
    for members in groups {
        if let [a, b] = members[..] {
            warnings.push(format!(
                "{} and {} are strongly correlated (r = {:.3}): the data mostly determine a \
                 combination of them, so their individual values are uncertain",
                name(a),
                name(b),
                corr[a][b]
            ));
            continue;
        }
        let pairs = members
            .iter()
            .enumerate()
            .flat_map(|(i, &a)| members[i + 1..].iter().map(move |&b| (a, b)))
            .filter(|&(a, b)| strong(a, b));
        let (count, largest) = pairs.fold((0usize, 0.0_f64), |(n, m), (a, b)| {
            (n + 1, m.max(corr[a][b].abs()))
        });
        let listed: Vec<String> = members.iter().map(|&a| name(a)).collect();
        warnings.push(format!(
            "{} parameters are strongly correlated with one another ({count} pairs with \
             |r| > {CORRELATION_WARNING}, up to {largest:.3}): {}; the data mostly determine \
             combinations of them, so their individual values are uncertain",
            members.len(),
            listing(&listed)
        ));
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {

    /// τ of an AR(1) series against (1 + φ)/(1 − φ), and of white noise against 1.
    #[test]
    fn residual_whiteness_matches_the_ar1_autocorrelation_time() {
        use rand::SeedableRng;
        use rand_distr::Distribution;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let nd = rand_distr::Normal::new(0.0, 1.0).unwrap();
        for phi in [0.0, 0.5, 0.9] {
            let mut e = 0.0;
            let x: Vec<f64> = (0..400_000)
                .map(|_| {
                    e = phi * e + nd.sample(&mut rng);
                    e
                })
                .collect();
            let (tau, r1) = super::residual_whiteness(&x).unwrap();
            let exact = (1.0 + phi) / (1.0 - phi);
            assert!(
                (tau / exact - 1.0).abs() < 0.05,
                "φ {phi}: τ {tau} against {exact}"
            );
            assert!((r1 - phi).abs() < 0.01, "φ {phi}: ρ₁ {r1}");
        }
        assert_eq!(super::residual_whiteness(&[1.0, 2.0]), None);
        assert_eq!(super::residual_whiteness(&[3.0; 10]), None);
    }
    use super::*;
    use crate::ident::linearization::{Accumulator, Reduction};
    use crate::ident::problem::JacobianSink;

    /// Straight-line regression y = a + b x: the textbook standard errors
    /// se(b) = s / √Σ(x − x̄)², se(a) = s √(1/n + x̄²/Σ(x − x̄)²), corr(a, b) = −x̄ / √(mean x²).
    #[test]
    fn straight_line_regression_matches_textbook_formulas() {
        let x: Vec<f64> = (0..20).map(|i| i as f64 * 0.5 + 1.0).collect();
        // residuals of a fitted line: any vector orthogonal to [1, x] — use a fixed pattern
        // projected out.
        let raw: Vec<f64> = (0..20).map(|i| ((i * 7 % 5) as f64 - 2.0) * 0.1).collect();
        let n = x.len() as f64;
        let xm = x.iter().sum::<f64>() / n;
        let sxx: f64 = x.iter().map(|v| (v - xm).powi(2)).sum();
        let rm = raw.iter().sum::<f64>() / n;
        let sxr: f64 = x.iter().zip(&raw).map(|(a, b)| (a - xm) * (b - rm)).sum();
        let resid: Vec<f64> = x
            .iter()
            .zip(&raw)
            .map(|(xi, ri)| ri - rm - sxr / sxx * (xi - xm))
            .collect();
        let scale = [2.0, 0.5];
        let mut acc = Accumulator::new(&scale, Reduction::Qr);
        for (xi, ri) in x.iter().zip(&resid) {
            acc.push(&[*ri], &[1.0, *xi]);
        }
        let lin = acc.finish().unwrap();
        let names = vec!["a".to_string(), "b".to_string()];
        let st = fit_statistics(
            &lin,
            &scale,
            &[1.0, 2.0],
            &[f64::NEG_INFINITY; 2],
            &[f64::INFINITY; 2],
            &names,
        );
        let s2: f64 = resid.iter().map(|r| r * r).sum::<f64>() / (n - 2.0);
        let se_b = (s2 / sxx).sqrt();
        let se_a = (s2 * (1.0 / n + xm * xm / sxx)).sqrt();
        let mx2 = x.iter().map(|v| v * v).sum::<f64>() / n;
        let r_ab = -xm / mx2.sqrt();
        let got_a = st.params[0].std_error.unwrap();
        let got_b = st.params[1].std_error.unwrap();
        assert!((got_a - se_a).abs() < 1e-12 * se_a);
        assert!((got_b - se_b).abs() < 1e-12 * se_b);
        assert!((st.correlation[0][1] - r_ab).abs() < 1e-12);
        // t(0.975, 18) = 2.10092204024096 (tables)
        let ci = st.params[1].ci95.unwrap();
        assert!((ci[1] - 2.0 - 2.10092204024096 * se_b).abs() < 1e-10);
        assert_eq!(st.dof, 18);
    }

    #[test]
    fn at_bound_and_correlation_warnings() {
        let scale = [1.0, 1.0, 1.0];
        let mut acc = Accumulator::new(&scale, Reduction::Qr);
        for i in 0..50 {
            let t = i as f64 / 50.0;
            // columns 0 and 1 nearly collinear
            acc.push(
                &[(i % 3) as f64 * 0.01 - 0.01],
                &[t, t + 1e-3 * (t * 9.0).sin(), 1.0],
            );
        }
        let lin = acc.finish().unwrap();
        let names: Vec<String> = ["k1", "k2", "c"].iter().map(|s| s.to_string()).collect();
        let st = fit_statistics(
            &lin,
            &scale,
            &[1.0, 2.0, 0.0],
            &[0.0, 0.0, 0.0],
            &[5.0; 3],
            &names,
        );
        assert!(st.params[2].at_bound);
        assert!(st.params[2].std_error.is_none());
        assert!(st
            .warnings
            .iter()
            .any(|w| w.starts_with("c is at its lower bound")));
        assert!(st
            .warnings
            .iter()
            .any(|w| w.contains("k1 and k2 are strongly correlated")));
        assert_eq!(st.corr_index, vec![0, 1]);
    }

    /// Three nearly dependent columns (the third is nearly the sum of the others) and a
    /// fourth independent one: one warning names the group of three (three strong pairs),
    /// not three pair warnings; the covariance is
    /// s²·(JᵀJ)⁻¹ in physical units, checked against the normal equations solved directly.
    #[test]
    fn correlated_group_is_one_warning_and_covariance_is_physical() {
        let scale = [2.0, 0.5, 1.0, 4.0];
        let mut acc = Accumulator::new(&scale, Reduction::Qr);
        let mut rows = Vec::new();
        for i in 0..60 {
            let t = i as f64 / 60.0;
            let row = [
                t,
                t * t,
                t + t * t + 1e-3 * (t * 9.0).sin(),
                ((i * 7) % 11) as f64,
            ];
            let r = (i % 3) as f64 * 0.01 - 0.01;
            acc.push(&[r], &row);
            rows.push((row, r));
        }
        let lin = acc.finish().unwrap();
        let names: Vec<String> = ["k1", "k2", "k3", "c"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let st = fit_statistics(&lin, &scale, &[1.0; 4], &[-10.0; 4], &[10.0; 4], &names);
        let group: Vec<&String> = st
            .warnings
            .iter()
            .filter(|w| w.contains("correlated"))
            .collect();
        assert_eq!(group.len(), 1, "{:?} {:?}", st.warnings, st.correlation);
        assert!(
            group[0].starts_with("3 parameters are strongly correlated with one another (3 pairs")
                && group[0].contains("k1, k2, k3;"),
            "{}",
            group[0]
        );
        // Covariance: s² (JᵀJ)⁻¹ with J the physical Jacobian, by Gauss–Jordan here.
        let n = 4;
        let mut a = vec![vec![0.0; 2 * n]; n];
        let mut ss = 0.0;
        for (row, r) in &rows {
            for i in 0..n {
                for j in 0..n {
                    a[i][j] += row[i] * row[j];
                }
            }
            ss += r * r;
        }
        for (i, ai) in a.iter_mut().enumerate() {
            ai[n + i] = 1.0;
        }
        for c in 0..n {
            let p = a[c][c];
            for v in a[c].iter_mut() {
                *v /= p;
            }
            for r in 0..n {
                if r != c {
                    let f = a[r][c];
                    let pivot = a[c].clone();
                    for (v, pv) in a[r].iter_mut().zip(&pivot) {
                        *v -= f * pv;
                    }
                }
            }
        }
        let s2 = ss / (rows.len() - n) as f64;
        for i in 0..n {
            for j in 0..n {
                let exact = s2 * a[i][n + j];
                let got = st.covariance[i][j];
                assert!(
                    (got - exact).abs() <= 1e-6 * (exact.abs() + s2 * a[i][n + i].abs()),
                    "({i}, {j}): {got} vs {exact}"
                );
            }
        }
    }
}
