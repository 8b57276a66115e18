//! Shaping-filter design for the filtered-noise technique (the paper's eqs. 2–6).
//!
//! White noise of one-sided PSD `S_nn = 1` through `H(s)` gives a displacement of PSD
//! `|H(j2πf)|²`; for its second derivative to have the field acceleration PSD `S_aa`,
//! `|H(j2πf)| = sqrt(S_aa(f)) / (2πf)²` (eq. 5, [`desired_response`]).
//!
//! [`fit_shape`] fits a stable, minimum-phase rational `H(s)` of a given denominator order to
//! that magnitude over a band, by least squares in log magnitude (dB) with every point
//! weighted by its share of log frequency (so the result does not depend on how densely the
//! PSD grid samples each decade):
//!
//! 1. **Start** — Sanathanan–Koerner iterations on `|H|² = P(x)/Q(x)`, `x = (ω/ω₀)²`
//!    (linear least squares re-weighted by the previous `1/Q`, relative to the data), then
//!    spectral factorisation: each root `x_r` of Q (and P) gives the left-half-plane root
//!    `s = ω₀ √(-x_r)`.
//! 2. **Polish** — Levenberg–Marquardt on the natural logarithms of the natural frequencies
//!    `ω_n` and damping ratios `ζ` of the quadratic factors `s² + 2ζω_n s + ω_n²` of the
//!    denominator and numerator (and of the real root of an odd order). Every `ω_n, ζ > 0`
//!    is a stable (resp. minimum-phase) factor, so the iterates stay stable by construction;
//!    the gain is eliminated in closed form (variable projection). Besides the SK start, nine
//!    log-spaced starts (three spreads of the factors over the band, each with ζ = 0.5, 0.15
//!    and 1.2) are polished too and the best result is kept: on noisy Welch estimates an
//!    order-5 fit from the first four starts alone stopped in a local minimum 2.8 times the
//!    optimum's r.m.s. error (test `shape_reaches_the_optimum_on_a_welch_psd`).

use std::f64::consts::{LN_10, PI};

use nalgebra::{DMatrix, DVector};

use super::tf::{polymul, polyroots, TransferFunction, C64};
use super::SignalError;

/// The desired shaping-filter magnitude sampled on a frequency grid.
#[derive(Debug, Clone, PartialEq)]
pub struct DesiredResponse {
    /// Frequency, Hz (only the positive frequencies of the PSD).
    pub f: Vec<f64>,
    /// `|H(j2πf)| = sqrt(S_aa) / (2πf)²` (displacement per unit noise, s² · unit).
    pub magnitude: Vec<f64>,
}

/// Eq. 5: the shaping magnitude from an acceleration PSD `s_aa` (unit²/Hz) at frequencies `f`
/// (Hz). Rows with `f <= 0` (the DC bin of a Welch estimate) are left out; negative or
/// non-finite values are errors naming the row (1-based).
pub fn desired_response(f: &[f64], s_aa: &[f64]) -> Result<DesiredResponse, SignalError> {
    if f.len() != s_aa.len() {
        return Err(SignalError::Invalid(format!(
            "frequency ({}) and PSD ({}) lengths differ",
            f.len(),
            s_aa.len()
        )));
    }
    let mut out = DesiredResponse {
        f: Vec::new(),
        magnitude: Vec::new(),
    };
    for (i, (&fi, &si)) in f.iter().zip(s_aa).enumerate() {
        if !fi.is_finite() || !si.is_finite() {
            let (col, v) = if fi.is_finite() {
                ("psd", si)
            } else {
                ("f", fi)
            };
            return Err(SignalError::Invalid(format!(
                "column {col}, row {}: value {v} is not finite",
                i + 1
            )));
        }
        // A PSD's frequencies are a grid from 0 up: a negative, repeated or decreasing f is a
        // wrong column (or a file that is not a PSD).
        if fi < 0.0 {
            return Err(SignalError::Invalid(format!(
                "column f, row {}: frequency is negative ({fi} Hz)",
                i + 1
            )));
        }
        if i > 0 && fi <= f[i - 1] {
            return Err(SignalError::Invalid(format!(
                "column f, row {}: frequencies must increase ({fi} Hz after {} Hz)",
                i + 1,
                f[i - 1]
            )));
        }
        if si < 0.0 {
            return Err(SignalError::Invalid(format!(
                "column psd, row {}: PSD is negative ({si})",
                i + 1
            )));
        }
        if fi <= 0.0 {
            continue;
        }
        let w = 2.0 * PI * fi;
        out.f.push(fi);
        out.magnitude.push(si.sqrt() / (w * w));
    }
    Ok(out)
}

/// Settings of [`fit_shape`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeSettings {
    /// Denominator order (≥ 1; default 4).
    pub order: usize,
    /// Numerator order (≤ `order`); `None`: `order - 2` (at least 0), i.e. a displacement
    /// falling at 40 dB/decade above the band, as for a flat acceleration PSD (the paper's
    /// eq. 6 has orders 2 and 4).
    pub num_order: Option<usize>,
    /// Fit band, Hz (default 0.5–50).
    pub band_hz: (f64, f64),
    /// Sanathanan–Koerner iterations for the start (default 30).
    pub sk_iterations: usize,
    /// Levenberg–Marquardt iteration limit per start (default 300).
    pub max_iterations: usize,
}

impl Default for ShapeSettings {
    fn default() -> Self {
        Self {
            order: 4,
            num_order: None,
            band_hz: (0.5, 50.0),
            sk_iterations: 30,
            max_iterations: 300,
        }
    }
}

impl ShapeSettings {
    /// Checks the settings, returning the numerator order.
    pub fn validate(&self) -> Result<usize, SignalError> {
        if self.order == 0 || self.order > 16 {
            return Err(SignalError::Invalid(format!(
                "filter order must be between 1 and 16, got {}",
                self.order
            )));
        }
        let m = self.num_order.unwrap_or(self.order.saturating_sub(2));
        if m > self.order {
            return Err(SignalError::Invalid(format!(
                "numerator order {m} exceeds the denominator order {}",
                self.order
            )));
        }
        let (lo, hi) = self.band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return Err(SignalError::Invalid(format!(
                "band must satisfy 0 < low < high, got {lo} to {hi} Hz"
            )));
        }
        if self.max_iterations == 0 {
            return Err(SignalError::Invalid(
                "max_iterations must be at least 1".into(),
            ));
        }
        Ok(m)
    }
}

/// How the Levenberg–Marquardt polish ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitStatus {
    /// The relative cost decrease or the step fell below tolerance.
    Converged,
    /// The iteration limit was reached.
    MaxIterations,
    /// No step reduced the cost (damping grew without bound).
    Stalled,
}

/// A fitted shaping filter.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeFit {
    /// The filter `H(s)` (`den[0] = 1`).
    pub tf: TransferFunction,
    /// Fit band, Hz: the first and last frequency fitted (the PSD's points in the requested
    /// band; a band reaching beyond the data is fitted, and reported, only where there is
    /// data, and the fitted H is not checked between the band's edge and these points).
    pub band_hz: (f64, f64),
    /// The frequencies (Hz) of the PSD's positive values anywhere in the table: a requested
    /// band outside these reaches beyond the data.
    pub data_hz: (f64, f64),
    /// Points of the band left out of the fit: zero PSD values (a log-magnitude fit cannot
    /// use them), as a one-line warning.
    pub warnings: Vec<String>,
    /// Largest |20 log10 |H_fit| − 20 log10 |H_desired|| over the band's grid points, dB.
    pub max_error_db: f64,
    /// Root mean square of that error, weighted by log-frequency spacing, dB.
    pub rms_error_db: f64,
    /// Outcome of the polish that gave the kept result.
    pub status: FitStatus,
    /// Levenberg–Marquardt iterations of that polish.
    pub iterations: usize,
    /// The grid points of the band, Hz.
    pub f: Vec<f64>,
    /// Desired magnitude at `f`.
    pub desired: Vec<f64>,
    /// Fitted magnitude at `f`.
    pub fitted: Vec<f64>,
}

/// Structure of the parameter vector: quadratic factors then an optional real root, for the
/// denominator and then the numerator.
#[derive(Debug, Clone, Copy)]
struct Layout {
    pole_pairs: usize,
    pole_real: bool,
    zero_pairs: usize,
    zero_real: bool,
}

impl Layout {
    fn new(n: usize, m: usize) -> Self {
        Self {
            pole_pairs: n / 2,
            pole_real: n % 2 == 1,
            zero_pairs: m / 2,
            zero_real: m % 2 == 1,
        }
    }
    fn len(&self) -> usize {
        2 * self.pole_pairs
            + self.pole_real as usize
            + 2 * self.zero_pairs
            + self.zero_real as usize
    }
}

/// Natural log of |factor(jω)| and its gradient w.r.t. the factor's log-parameters.
fn pair_log_mag(ln_wn: f64, ln_z: f64, w: f64) -> (f64, [f64; 2]) {
    let wn = ln_wn.exp();
    let z = ln_z.exp();
    let re = wn * wn - w * w;
    let im = 2.0 * z * wn * w;
    let q = re * re + im * im;
    let d_wn = 4.0 * wn * wn * re + 2.0 * im * im; // ∂q/∂ln ωn
    let d_z = 2.0 * im * im; // ∂q/∂ln ζ
    (0.5 * q.ln(), [0.5 * d_wn / q, 0.5 * d_z / q])
}

fn real_log_mag(ln_r: f64, w: f64) -> (f64, f64) {
    let r = ln_r.exp();
    let q = r * r + w * w;
    (0.5 * q.ln(), r * r / q)
}

/// Model log-magnitude (without gain) at ω and its gradient.
fn model(layout: &Layout, theta: &[f64], w: f64, grad: &mut [f64]) -> f64 {
    let mut g = 0.0;
    let mut i = 0;
    for _ in 0..layout.pole_pairs {
        let (v, d) = pair_log_mag(theta[i], theta[i + 1], w);
        g -= v;
        grad[i] = -d[0];
        grad[i + 1] = -d[1];
        i += 2;
    }
    if layout.pole_real {
        let (v, d) = real_log_mag(theta[i], w);
        g -= v;
        grad[i] = -d;
        i += 1;
    }
    for _ in 0..layout.zero_pairs {
        let (v, d) = pair_log_mag(theta[i], theta[i + 1], w);
        g += v;
        grad[i] = d[0];
        grad[i + 1] = d[1];
        i += 2;
    }
    if layout.zero_real {
        let (v, d) = real_log_mag(theta[i], w);
        g += v;
        grad[i] = d;
    }
    g
}

/// The fitting problem: log-magnitude targets at angular frequencies with weights.
struct Problem {
    layout: Layout,
    w: Vec<f64>,
    /// Target natural-log magnitude.
    target: Vec<f64>,
    /// Normalised weights (sum 1).
    weight: Vec<f64>,
    /// Parameter bounds (same for every parameter kind: ln ω and ln ζ).
    ln_w_bounds: (f64, f64),
    ln_z_bounds: (f64, f64),
}

impl Problem {
    /// Residuals (dB, times √weight), Jacobian, and the profiled log gain.
    fn evaluate(&self, theta: &[f64], jac: Option<&mut DMatrix<f64>>) -> (DVector<f64>, f64) {
        let p = self.layout.len();
        let npts = self.w.len();
        let mut g = vec![0.0; npts];
        let mut grads = DMatrix::zeros(npts, p);
        let mut grad = vec![0.0; p];
        for (i, &w) in self.w.iter().enumerate() {
            g[i] = model(&self.layout, theta, w, &mut grad);
            for j in 0..p {
                grads[(i, j)] = grad[j];
            }
        }
        let ln_k: f64 = self
            .weight
            .iter()
            .zip(self.target.iter().zip(&g))
            .map(|(wt, (t, gi))| wt * (t - gi))
            .sum();
        let db = 20.0 / LN_10;
        let r = DVector::from_iterator(
            npts,
            (0..npts).map(|i| self.weight[i].sqrt() * db * (g[i] + ln_k - self.target[i])),
        );
        if let Some(jac) = jac {
            let mean: Vec<f64> = (0..p)
                .map(|j| (0..npts).map(|i| self.weight[i] * grads[(i, j)]).sum())
                .collect();
            for i in 0..npts {
                for j in 0..p {
                    jac[(i, j)] = self.weight[i].sqrt() * db * (grads[(i, j)] - mean[j]);
                }
            }
        }
        (r, ln_k)
    }

    fn clamp(&self, theta: &mut [f64]) {
        let mut i = 0;
        let clamp_w = |v: f64| v.clamp(self.ln_w_bounds.0, self.ln_w_bounds.1);
        let clamp_z = |v: f64| v.clamp(self.ln_z_bounds.0, self.ln_z_bounds.1);
        for _ in 0..self.layout.pole_pairs {
            theta[i] = clamp_w(theta[i]);
            theta[i + 1] = clamp_z(theta[i + 1]);
            i += 2;
        }
        if self.layout.pole_real {
            theta[i] = clamp_w(theta[i]);
            i += 1;
        }
        for _ in 0..self.layout.zero_pairs {
            theta[i] = clamp_w(theta[i]);
            theta[i + 1] = clamp_z(theta[i + 1]);
            i += 2;
        }
        if self.layout.zero_real {
            theta[i] = clamp_w(theta[i]);
        }
    }

    /// Levenberg–Marquardt from `theta`; returns (theta, cost, status, iterations).
    fn polish(&self, mut theta: Vec<f64>, max_iter: usize) -> (Vec<f64>, f64, FitStatus, usize) {
        let p = self.layout.len();
        let npts = self.w.len();
        self.clamp(&mut theta);
        let mut jac = DMatrix::zeros(npts, p);
        let (mut r, _) = self.evaluate(&theta, Some(&mut jac));
        let mut cost = r.norm_squared();
        let mut lambda = 1e-3;
        for it in 0..max_iter {
            let jtj = jac.transpose() * &jac;
            let jtr = jac.transpose() * &r;
            if jtr.amax() < 1e-14 * (1.0 + cost) {
                return (theta, cost, FitStatus::Converged, it);
            }
            let mut accepted = false;
            while lambda < 1e12 {
                let mut a = jtj.clone();
                for j in 0..p {
                    a[(j, j)] += lambda * (jtj[(j, j)] + 1e-12);
                }
                let Some(chol) = a.cholesky() else {
                    lambda *= 4.0;
                    continue;
                };
                let step = chol.solve(&(-&jtr));
                let mut cand: Vec<f64> =
                    theta.iter().zip(step.iter()).map(|(t, s)| t + s).collect();
                self.clamp(&mut cand);
                let (rc, _) = self.evaluate(&cand, None);
                let cc = rc.norm_squared();
                if cc.is_finite() && cc < cost {
                    let rel = (cost - cc) / cost.max(1e-300);
                    let step_norm = step.amax();
                    theta = cand;
                    cost = cc;
                    lambda = (lambda / 3.0).max(1e-12);
                    let (r2, _) = self.evaluate(&theta, Some(&mut jac));
                    r = r2;
                    accepted = true;
                    if rel < 1e-13 || step_norm < 1e-12 {
                        return (theta, cost, FitStatus::Converged, it + 1);
                    }
                    break;
                }
                lambda *= 4.0;
            }
            if !accepted {
                return (theta, cost, FitStatus::Stalled, it);
            }
        }
        (theta, cost, FitStatus::MaxIterations, max_iter)
    }
}

/// Groups `n` left-half-plane roots into quadratic factors (ln ωn, ln ζ) and, if `n` is odd,
/// one real root (ln r), in the [`Layout`] order.
fn roots_to_params(roots: &[C64], pairs: usize, real: bool, out: &mut Vec<f64>) {
    let mut complex: Vec<C64> = roots.iter().filter(|r| r.im > 0.0).copied().collect();
    let mut reals: Vec<f64> = roots
        .iter()
        .filter(|r| r.im == 0.0)
        .map(|r| r.re.min(-1e-9))
        .collect();
    complex.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    reals.sort_by(|a, b| b.total_cmp(a));
    let mut quads: Vec<(f64, f64)> = complex
        .iter()
        .map(|c| {
            let wn = c.norm();
            (wn, (-c.re / wn).max(1e-6))
        })
        .collect();
    // A lone real root if the order is odd: the fastest one.
    let lone = if real { reals.pop() } else { None };
    for pair in reals.chunks(2) {
        if let [a, b] = pair {
            let wn = (a * b).sqrt();
            quads.push((wn, -(a + b) / (2.0 * wn)));
        }
    }
    quads.truncate(pairs);
    while quads.len() < pairs {
        quads.push((1.0, 0.7));
    }
    quads.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (wn, z) in quads {
        out.push(wn.max(1e-9).ln());
        out.push(z.max(1e-9).ln());
    }
    if real {
        out.push((-lone.unwrap_or(-1.0)).max(1e-9).ln());
    }
}

/// Most QR sweeps of an SVD before it is given up as not converging.
const SVD_ITERATIONS: usize = 100_000;

/// Sanathanan–Koerner start on |H|² (see the module documentation). `None` if the linear
/// problems are singular.
fn sk_start(
    w: &[f64],
    mag: &[f64],
    weight: &[f64],
    layout: &Layout,
    iters: usize,
) -> Option<Vec<f64>> {
    let n = 2 * layout.pole_pairs + layout.pole_real as usize;
    let m = 2 * layout.zero_pairs + layout.zero_real as usize;
    let npts = w.len();
    let w0 = (w[0] * w[npts - 1]).sqrt();
    let x: Vec<f64> = w.iter().map(|v| (v / w0).powi(2)).collect();
    let m2: Vec<f64> = mag.iter().map(|v| v * v).collect();
    // Normalise the data level.
    let level = (m2.iter().map(|v| v.ln()).sum::<f64>() / npts as f64).exp();
    let m2: Vec<f64> = m2.iter().map(|v| v / level).collect();
    let mut qprev = vec![1.0; npts];
    let mut pq: Option<(Vec<f64>, Vec<f64>)> = None;
    for _ in 0..iters.max(1) {
        let cols = m + 1 + n;
        let mut a = DMatrix::zeros(npts, cols);
        let mut b = DVector::zeros(npts);
        for i in 0..npts {
            let s = weight[i].sqrt() / qprev[i];
            for k in 0..=m {
                a[(i, k)] = s * x[i].powi(k as i32) / m2[i];
            }
            for j in 1..=n {
                a[(i, m + j)] = -s * x[i].powi(j as i32);
            }
            b[i] = s;
        }
        // Column scaling.
        let scales: Vec<f64> = (0..cols).map(|c| a.column(c).norm().max(1e-300)).collect();
        for (c, sc) in scales.iter().enumerate() {
            a.column_mut(c).scale_mut(1.0 / sc);
        }
        // Bounded: nalgebra's unbounded SVD never returned on some jagged PSDs.
        let svd = a.try_svd(true, true, f64::EPSILON, SVD_ITERATIONS)?;
        let sol = svd.solve(&b, 1e-14).ok()?;
        let theta: Vec<f64> = sol.iter().zip(&scales).map(|(v, s)| v / s).collect();
        if theta.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let p: Vec<f64> = theta[..=m].to_vec();
        let mut q = vec![1.0];
        q.extend_from_slice(&theta[m + 1..]);
        for (i, qi) in qprev.iter_mut().enumerate() {
            let v: f64 = q
                .iter()
                .enumerate()
                .map(|(j, c)| c * x[i].powi(j as i32))
                .sum();
            *qi = v.abs().max(1e-300);
        }
        pq = Some((p, q));
    }
    let (p, q) = pq?;
    // Roots in x (coefficients ascending → descending), mapped to left-half-plane s.
    let to_s = |coeffs: &[f64]| -> Option<Vec<C64>> {
        let mut desc: Vec<f64> = coeffs.iter().rev().copied().collect();
        while desc.len() > 1
            && desc[0].abs() < 1e-14 * desc.iter().fold(0.0f64, |a, v| a.max(v.abs()))
        {
            desc.remove(0);
        }
        let roots = polyroots(&desc).ok()?;
        Some(
            roots
                .iter()
                .map(|xr| {
                    let mut s = (-xr).sqrt() * w0;
                    if s.re > 0.0 {
                        s = -s;
                    }
                    if s.re > -1e-3 * s.norm() {
                        s.re = -0.05 * s.norm().max(1e-9);
                    }
                    // Snap near-real roots to real.
                    if s.im.abs() < 1e-9 * s.norm() {
                        s.im = 0.0;
                    }
                    s
                })
                .collect(),
        )
    };
    let poles = to_s(&q)?;
    let zeros = if m > 0 { to_s(&p)? } else { Vec::new() };
    // Pair up conjugates: keep roots with im > 0 and real roots.
    let mut theta = Vec::with_capacity(layout.len());
    roots_to_params(&poles, layout.pole_pairs, layout.pole_real, &mut theta);
    roots_to_params(&zeros, layout.zero_pairs, layout.zero_real, &mut theta);
    (theta.len() == layout.len()).then_some(theta)
}

/// Log-spaced starts: factors spread over the band with ζ = 0.5.
fn spread_start(layout: &Layout, w_lo: f64, w_hi: f64, shift: f64, zeta: f64) -> Vec<f64> {
    let mut theta = Vec::with_capacity(layout.len());
    let spread = |count: usize, frac: f64| -> Vec<f64> {
        (0..count)
            .map(|i| {
                let t = (i as f64 + frac) / count as f64;
                w_lo.ln() + (w_hi.ln() - w_lo.ln()) * t
            })
            .collect()
    };
    for v in spread(layout.pole_pairs, 0.3 * shift + 0.2) {
        theta.push(v);
        theta.push(zeta.ln());
    }
    if layout.pole_real {
        theta.push(w_lo.ln());
    }
    for v in spread(layout.zero_pairs, 0.5 + 0.3 * shift) {
        theta.push(v);
        theta.push(0.7f64.ln());
    }
    if layout.zero_real {
        theta.push(w_hi.ln());
    }
    theta
}

/// Fits a stable, minimum-phase `H(s)` to the desired magnitude `magnitude` at frequencies `f`
/// (Hz) over `settings.band_hz` (see the module documentation).
pub fn fit_shape(
    f: &[f64],
    magnitude: &[f64],
    settings: &ShapeSettings,
) -> Result<ShapeFit, SignalError> {
    let m = settings.validate()?;
    let n = settings.order;
    if f.len() != magnitude.len() {
        return Err(SignalError::Invalid(format!(
            "frequency ({}) and magnitude ({}) lengths differ",
            f.len(),
            magnitude.len()
        )));
    }
    let (lo, hi) = settings.band_hz;
    let in_band = |fi: f64| fi.is_finite() && fi >= lo && fi <= hi;
    let zeros: Vec<f64> = f
        .iter()
        .zip(magnitude)
        .filter(|(fi, mi)| in_band(**fi) && **mi == 0.0)
        .map(|(fi, _)| *fi)
        .collect();
    let mut pts: Vec<(f64, f64)> = f
        .iter()
        .zip(magnitude)
        .filter(|(fi, mi)| in_band(**fi) && mi.is_finite() && **mi > 0.0)
        .map(|(a, b)| (*a, *b))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts.dedup_by(|a, b| a.0 == b.0);
    let layout = Layout::new(n, m);
    let need = (layout.len() + 2).max(8);
    if pts.len() < need {
        return Err(SignalError::Invalid(format!(
            "only {} PSD points with positive values lie in the band {lo}–{hi} Hz; need at least {need}",
            pts.len()
        )));
    }
    let fb: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let desired: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let w: Vec<f64> = fb.iter().map(|v| 2.0 * PI * v).collect();
    // Log-frequency trapezoid weights.
    let npts = fb.len();
    let lf: Vec<f64> = fb.iter().map(|v| v.ln()).collect();
    let mut weight: Vec<f64> = (0..npts)
        .map(|i| {
            let a = if i == 0 {
                lf[0]
            } else {
                0.5 * (lf[i - 1] + lf[i])
            };
            let b = if i + 1 == npts {
                lf[npts - 1]
            } else {
                0.5 * (lf[i] + lf[i + 1])
            };
            (b - a).max(0.0)
        })
        .collect();
    let total: f64 = weight.iter().sum();
    if total > 0.0 {
        weight.iter_mut().for_each(|v| *v /= total);
    } else {
        weight.iter_mut().for_each(|v| *v = 1.0 / npts as f64);
    }
    let (w_lo, w_hi) = (w[0], w[npts - 1]);
    let problem = Problem {
        layout,
        w: w.clone(),
        target: desired.iter().map(|v| v.ln()).collect(),
        weight: weight.clone(),
        ln_w_bounds: ((w_lo * 1e-3).ln(), (w_hi * 1e3).ln()),
        ln_z_bounds: (1e-4f64.ln(), 1e3f64.ln()),
    };
    let mut starts = Vec::new();
    if let Some(t) = sk_start(&w, &desired, &weight, &layout, settings.sk_iterations) {
        starts.push(t);
    }
    for zeta in [0.5, 0.15, 1.2] {
        for shift in [0.0, 1.0, 2.0] {
            starts.push(spread_start(&layout, w_lo, w_hi, shift, zeta));
        }
    }
    let mut best: Option<(Vec<f64>, f64, FitStatus, usize)> = None;
    for start in starts {
        let res = problem.polish(start, settings.max_iterations);
        if best.as_ref().is_none_or(|b| res.1 < b.1) {
            best = Some(res);
        }
    }
    let (theta, _, status, iterations) = best.ok_or(SignalError::NoConvergence("the shape fit"))?;
    let (_, ln_k) = problem.evaluate(&theta, None);
    // Assemble polynomials.
    let mut den = vec![1.0];
    let mut num = vec![ln_k.exp()];
    let mut i = 0;
    for _ in 0..layout.pole_pairs {
        let (wn, z) = (theta[i].exp(), theta[i + 1].exp());
        den = polymul(&den, &[1.0, 2.0 * z * wn, wn * wn]);
        i += 2;
    }
    if layout.pole_real {
        den = polymul(&den, &[1.0, theta[i].exp()]);
        i += 1;
    }
    for _ in 0..layout.zero_pairs {
        let (wn, z) = (theta[i].exp(), theta[i + 1].exp());
        num = polymul(&num, &[1.0, 2.0 * z * wn, wn * wn]);
        i += 2;
    }
    if layout.zero_real {
        num = polymul(&num, &[1.0, theta[i].exp()]);
    }
    let tf = TransferFunction::new(num, den)?;
    let (fitted, _) = tf.freq_response(&fb);
    let errs: Vec<f64> = fitted
        .iter()
        .zip(&desired)
        .map(|(a, b)| 20.0 * (a / b).log10())
        .collect();
    let max_error_db = errs.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    let rms_error_db = errs
        .iter()
        .zip(&weight)
        .map(|(e, wt)| wt * e * e)
        .sum::<f64>()
        .sqrt();
    // The data's own range: positive, finite points anywhere in the table.
    let data_hz = f
        .iter()
        .zip(magnitude)
        .filter(|(fi, mi)| fi.is_finite() && **fi > 0.0 && mi.is_finite() && **mi > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (fi, _)| {
            (a.min(*fi), b.max(*fi))
        });
    let warnings = match (zeros.first(), zeros.last()) {
        (Some(a), Some(b)) => vec![format!(
            "{} PSD values in the band are zero ({a}–{b} Hz) and were left out of the fit \
             (a log-magnitude fit cannot use them): H(s) there is not checked against them",
            zeros.len()
        )],
        _ => Vec::new(),
    };
    Ok(ShapeFit {
        tf,
        band_hz: (fb[0], fb[npts - 1]),
        data_hz,
        warnings,
        max_error_db,
        rms_error_db,
        status,
        iterations,
        f: fb,
        desired,
        fitted,
    })
}

/// The filter file of `roadsim shape` / `roadsim noise` (`FILTER.json`): polynomial
/// coefficients in s, highest power first, and the fit's band and errors when it came from
/// a fit. Other keys are ignored when reading.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FilterFile {
    /// Numerator coefficients.
    pub num: Vec<f64>,
    /// Denominator coefficients (`den[0] = 1` when written by `shape`).
    pub den: Vec<f64>,
    /// Fit band, Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band_hz: Option<[f64; 2]>,
    /// Largest fit error, dB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_error_db: Option<f64>,
    /// Rms fit error, dB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_error_db: Option<f64>,
}

impl FilterFile {
    /// The file describing a fit.
    pub fn from_fit(fit: &ShapeFit) -> Self {
        Self {
            num: fit.tf.num.clone(),
            den: fit.tf.den.clone(),
            band_hz: Some([fit.band_hz.0, fit.band_hz.1]),
            max_error_db: Some(fit.max_error_db),
            rms_error_db: Some(fit.rms_error_db),
        }
    }

    /// The validated transfer function.
    pub fn transfer_function(&self) -> Result<TransferFunction, SignalError> {
        TransferFunction::new(self.num.clone(), self.den.clone())
    }
}

/// The paper's eq. 6 as scanned ("202S", "122S" read as 2025 and 1225):
/// `H(s) = 15.123 (s² + 86.4 s + 2025) / ((s² + 10.5 s + 1225)(s² + 5 s + 25))`.
pub fn paper_eq6() -> TransferFunction {
    TransferFunction {
        num: vec![15.123, 15.123 * 86.4, 15.123 * 2025.0],
        den: polymul(&[1.0, 10.5, 1225.0], &[1.0, 5.0, 25.0]),
    }
}

/// Eq. 4: the acceleration PSD `S_aa(f) = (2πf)⁴ |H(j2πf)|² S_nn` with `S_nn = 1`, unit²/Hz.
pub fn acceleration_psd(tf: &TransferFunction, f: &[f64]) -> Vec<f64> {
    f.iter()
        .map(|&fi| {
            let w = 2.0 * PI * fi;
            w.powi(4) * tf.response_at(fi).norm_sqr()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reproduce the paper: S_aa from eq. 6 (eq. 4), desired response (eq. 5), fit, and the
    /// fitted filter within 1 dB of eq. 6 over 0.5–50 Hz (in fact far closer).
    #[test]
    fn shape_fit_reproduces_eq6() {
        let eq6 = paper_eq6();
        let f: Vec<f64> = (1..=1000).map(|k| 0.1 * k as f64).collect();
        let saa = acceleration_psd(&eq6, &f);
        let d = desired_response(&f, &saa).unwrap();
        let fit = fit_shape(&d.f, &d.magnitude, &ShapeSettings::default()).unwrap();
        assert_eq!(fit.tf.den.len(), 5);
        assert_eq!(fit.tf.num.len(), 3);
        assert!(fit.tf.is_stable().unwrap());
        assert!(fit.tf.zeros().unwrap().iter().all(|z| z.re < 0.0));
        assert!(fit.max_error_db < 1.0, "{}", fit.max_error_db);
        // Against eq. 6 itself on a fine log grid over the band.
        let grid: Vec<f64> = (0..=400)
            .map(|i| 0.5 * 10f64.powf(2.0 * i as f64 / 400.0))
            .collect();
        let (a, _) = fit.tf.freq_response(&grid);
        let (b, _) = eq6.freq_response(&grid);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (20.0 * (x / y).log10()).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1.0, "worst deviation from eq. 6: {worst} dB");
        assert!(
            worst < 1e-3,
            "the exact model class should be recovered: {worst} dB"
        );
        for (x, y) in fit.tf.den.iter().zip(&eq6.den) {
            assert!(
                (x - y).abs() < 1e-4 * y.abs(),
                "{:?} vs {:?}",
                fit.tf.den,
                eq6.den
            );
        }
    }

    /// The band reported is the fitted points' (a PSD on a 0.163 Hz grid has its first point
    /// in 0.5–50 Hz at 0.65 Hz; the band read 0.5 Hz, where H was never compared), and zero
    /// PSD values in the band, which a log fit cannot use, are named in a warning (they were
    /// dropped without a word, with a near-perfect fit reported).
    #[test]
    fn band_is_the_fitted_points_and_zero_values_are_warned_of() {
        let eq6 = paper_eq6();
        let df = 333.0 / 2048.0;
        let f: Vec<f64> = (0..=1024).map(|k| k as f64 * df).collect();
        let mut saa = acceleration_psd(&eq6, &f);
        saa[0] = 1e-3;
        let d = desired_response(&f, &saa).unwrap();
        let fit = fit_shape(&d.f, &d.magnitude, &ShapeSettings::default()).unwrap();
        let first = f.iter().copied().find(|&x| x >= 0.5).unwrap();
        let last = f.iter().copied().rfind(|&x| x <= 50.0).unwrap();
        assert_eq!(fit.band_hz, (first, last));
        assert_eq!(fit.data_hz, (df, f[1024]));
        assert!(fit.warnings.is_empty(), "{:?}", fit.warnings);
        let zeroed: Vec<usize> = (0..f.len())
            .filter(|&k| f[k] >= 15.0 && f[k] < 20.0)
            .collect();
        for &k in &zeroed {
            saa[k] = 0.0;
        }
        let d = desired_response(&f, &saa).unwrap();
        let fit = fit_shape(&d.f, &d.magnitude, &ShapeSettings::default()).unwrap();
        assert_eq!(fit.warnings.len(), 1);
        let w = &fit.warnings[0];
        let (a, b) = (f[zeroed[0]], f[*zeroed.last().unwrap()]);
        assert!(
            w.starts_with(&format!(
                "{} PSD values in the band are zero ({a}–{b} Hz)",
                zeroed.len()
            )),
            "{w}"
        );
    }

    #[test]
    fn odd_orders_and_errors() {
        // A first-order lag 1/(s/10 + 1) · s-free: fit with order 3, numerator 1.
        let tf = TransferFunction::new(vec![3.0, 30.0], vec![1.0, 13.0, 80.0, 200.0]).unwrap();
        let f: Vec<f64> = (1..=500).map(|k| 0.1 * k as f64).collect();
        let (mag, _) = tf.freq_response(&f);
        let s = ShapeSettings {
            order: 3,
            num_order: Some(1),
            ..ShapeSettings::default()
        };
        let fit = fit_shape(&f, &mag, &s).unwrap();
        assert!(fit.max_error_db < 1e-3, "{}", fit.max_error_db);
        assert!(fit.tf.is_stable().unwrap());
        let bad = ShapeSettings {
            order: 0,
            ..ShapeSettings::default()
        };
        assert!(fit_shape(&f, &mag, &bad).is_err());
        let bad = ShapeSettings {
            band_hz: (60.0, 70.0),
            ..ShapeSettings::default()
        };
        assert!(fit_shape(&f, &mag, &bad).is_err());
        assert!(desired_response(&[1.0], &[-1.0]).is_err());
    }
}
