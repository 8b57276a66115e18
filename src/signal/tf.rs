//! Continuous-time transfer functions `H(s) = num(s) / den(s)` (polynomials in s, highest
//! power first): frequency response, poles and zeros, a state-space realisation, series
//! connection, and an exact discretisation for filtering sampled records.
//!
//! # Discretisation
//!
//! [`TransferFunction::discretize`] realises `H(s)` in state space (a frequency-scaled
//! controllable canonical form, rotated into its real Schur basis so that the state
//! transition matrix is upper Hessenberg and orthogonally well conditioned) and discretises it
//! with [`CubicHold`]: between samples the input is the cubic Lagrange interpolant through four
//! neighbouring samples and the state is propagated *exactly* by the matrix exponential.
//! It is neither a zero-order hold (which delays by half a sample and has a first-order gain
//! error) nor a bilinear transform (which warps frequency): for a band-limited input its error
//! is the cubic interpolation error, fourth order in `f/fs`, with zero phase error.
//!
//! The input FIR of the cubic hold (taps `u[k-1] .. u[k+2]`) is folded into the state by a
//! change of variables `x̃ = x - P₁ u[k+1] - P₀ u[k] - P₋₁ u[k-1]`, so one interior step is
//! `x̃ ← Φ x̃ + b̃ u[k+2]`, `y = c x̃ + d₁ u[k+1] + d₀ u[k] + d₋₁ u[k-1]`: n(n+1)/2 + 2n + 3
//! multiply–adds per sample with a fully unrolled kernel for orders up to 8, allocation-free
//! (fused multiply–add when the CPU has it, detected at run time; two accumulators per row to
//! shorten the dependency chain). Bench `filter_1e6` (benches/signal.rs): ≈ 175–180 M samples/s
//! for G2 and for eq. 6 on one core (thread CPU time, Xeon 2.6 GHz). A filter with a pole
//! faster than about a third of the sample rate (|λ| dt ≳ 2) is not folded: the fold would
//! cancel terms of order e^{3|λ| dt}, and it runs unfolded instead (`FOLD_LIMIT`; test
//! `fast_poles_keep_the_cubic_hold_accuracy`, |λ| dt up to 30).
//!
//! **Measured error** (test `signal::tf::tests::discretisation_error_table`: steady-state
//! response to sin(2πft) against the analytic `|H| sin(2πft + ∠H)`, maximum over a second
//! after 11 s of settling, relative to `|H|`, for eq. 6's shaping filter and for G2 with
//! K = 1, a = 4 rad/s, at 200, 500, 1000, 2000 and 5000 Hz — the figures are the same at every
//! rate to two digits, because the error depends on f/fs only):
//!
//! | f/fs            | 1/400   | 1/100   | 1/40    | 1/10    | 1/4     |
//! | --------------- | ------- | ------- | ------- | ------- | ------- |
//! | relative error  | 9.4e-10 | 2.4e-7  | 9.3e-6  | 2.3e-3  | 6.8e-2  |
//!
//! i.e. `≈ 0.015 (2πf/fs)⁴`, a gain droop without phase error. Over the paper's 0.5–50 Hz band
//! that is ≤ 2.3e-3 (0.02 dB) at 500 Hz, ≤ 1.5e-4 at 1 kHz, ≤ 2.4e-7 at 5 kHz; at 200 Hz, where
//! 50 Hz is fs/4, it is 6.8 % (0.6 dB) at the band edge and ≤ 2.3e-3 up to 20 Hz.

use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};

use super::lti::CubicHold;
use super::SignalError;

/// A complex number (re, im).
pub type C64 = Complex<f64>;

/// A proper continuous-time transfer function `H(s) = num(s) / den(s)`.
///
/// Coefficients are in powers of s (s in rad/s), highest power first. Construct with
/// [`TransferFunction::new`], which validates; the fields are public for reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawTf", into = "RawTf")]
pub struct TransferFunction {
    /// Numerator coefficients, highest power of s first (leading zeros removed).
    pub num: Vec<f64>,
    /// Denominator coefficients, highest power of s first (`den[0] != 0`).
    pub den: Vec<f64>,
}

/// Unvalidated serde form of [`TransferFunction`].
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RawTf {
    num: Vec<f64>,
    den: Vec<f64>,
}

impl TryFrom<RawTf> for TransferFunction {
    type Error = SignalError;
    fn try_from(raw: RawTf) -> Result<Self, SignalError> {
        TransferFunction::new(raw.num, raw.den)
    }
}

impl From<TransferFunction> for RawTf {
    fn from(tf: TransferFunction) -> Self {
        RawTf {
            num: tf.num,
            den: tf.den,
        }
    }
}

/// A state-space realisation `ẋ = A x + B u`, `y = C x + D u` of a SISO system.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// State matrix, n × n (1/s).
    pub a: DMatrix<f64>,
    /// Input matrix, n × 1.
    pub b: DMatrix<f64>,
    /// Output matrix, 1 × n.
    pub c: DMatrix<f64>,
    /// Direct feed-through.
    pub d: f64,
}

/// Evaluates a real polynomial (highest power first) at a complex point (Horner).
pub fn polyval(p: &[f64], s: C64) -> C64 {
    p.iter().fold(C64::new(0.0, 0.0), |acc, &c| acc * s + c)
}

/// Product of two polynomials (highest power first).
pub fn polymul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// Roots of a real polynomial (highest power first; leading coefficient non-zero), as the
/// eigenvalues of its companion matrix, each polished by Newton steps on the polynomial.
/// Sorted by real part, then imaginary part.
pub fn polyroots(p: &[f64]) -> Result<Vec<C64>, SignalError> {
    let p = strip_leading_zeros(p);
    if p.iter().any(|c| !c.is_finite()) {
        return Err(SignalError::TransferFunction(
            "polynomial has non-finite coefficients".into(),
        ));
    }
    let n = p.len().saturating_sub(1);
    if n == 0 {
        return Ok(Vec::new());
    }
    // Companion matrix of the monic polynomial.
    let mut comp = DMatrix::zeros(n, n);
    for j in 0..n {
        comp[(0, j)] = -p[j + 1] / p[0];
    }
    for i in 1..n {
        comp[(i, i - 1)] = 1.0;
    }
    let schur = nalgebra::linalg::Schur::try_new(comp, f64::EPSILON, 10_000 * n.max(1))
        .ok_or(SignalError::NoConvergence("polynomial root finding"))?;
    let mut roots: Vec<C64> = schur.complex_eigenvalues().iter().copied().collect();
    // Newton polish (only accepted when it reduces the residual).
    let dp: Vec<f64> = p[..n]
        .iter()
        .enumerate()
        .map(|(i, &c)| c * (n - i) as f64)
        .collect();
    for r in roots.iter_mut() {
        for _ in 0..3 {
            let f = polyval(&p, *r);
            let df = polyval(&dp, *r);
            if df.norm() == 0.0 {
                break;
            }
            let cand = *r - f / df;
            if polyval(&p, cand).norm() < f.norm() {
                *r = cand;
            } else {
                break;
            }
        }
        if r.im.abs() <= 1e-14 * r.norm() {
            r.im = 0.0;
        }
    }
    roots.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Ok(roots)
}

fn strip_leading_zeros(p: &[f64]) -> Vec<f64> {
    let first = p.iter().position(|&c| c != 0.0).unwrap_or(p.len());
    p[first..].to_vec()
}

impl TransferFunction {
    /// A validated transfer function: coefficients finite, `den` non-empty with a non-zero
    /// leading coefficient, and proper (numerator degree ≤ denominator degree). Leading zeros
    /// of `num` are removed; an all-zero numerator gives the zero system `num = [0]`.
    pub fn new(num: Vec<f64>, den: Vec<f64>) -> Result<Self, SignalError> {
        if num.is_empty() {
            return Err(SignalError::TransferFunction("numerator is empty".into()));
        }
        if den.is_empty() {
            return Err(SignalError::TransferFunction("denominator is empty".into()));
        }
        if let Some(i) = num.iter().position(|c| !c.is_finite()) {
            return Err(SignalError::TransferFunction(format!(
                "numerator coefficient {i} is not finite"
            )));
        }
        if let Some(i) = den.iter().position(|c| !c.is_finite()) {
            return Err(SignalError::TransferFunction(format!(
                "denominator coefficient {i} is not finite"
            )));
        }
        if den[0] == 0.0 {
            return Err(SignalError::TransferFunction(
                "denominator has a zero leading coefficient".into(),
            ));
        }
        let mut num = strip_leading_zeros(&num);
        if num.is_empty() {
            num = vec![0.0];
        }
        if num.len() > den.len() {
            return Err(SignalError::TransferFunction(format!(
                "improper: numerator degree {} exceeds denominator degree {}",
                num.len() - 1,
                den.len() - 1
            )));
        }
        Ok(Self { num, den })
    }

    /// The gain `k` as a transfer function.
    pub fn gain(k: f64) -> Result<Self, SignalError> {
        Self::new(vec![k], vec![1.0])
    }

    /// Denominator degree (the order of a minimal realisation at most).
    pub fn order(&self) -> usize {
        self.den.len() - 1
    }

    /// Whether the numerator is identically zero.
    pub fn is_zero(&self) -> bool {
        self.num.iter().all(|&c| c == 0.0)
    }

    /// `H(s)` at a complex `s` (rad/s).
    pub fn eval(&self, s: C64) -> C64 {
        polyval(&self.num, s) / polyval(&self.den, s)
    }

    /// `H(s)` at `s = re + j im` given as a pair; returns `(re, im)`.
    pub fn eval_pair(&self, s: (f64, f64)) -> (f64, f64) {
        let h = self.eval(C64::new(s.0, s.1));
        (h.re, h.im)
    }

    /// `H(j 2π f)` at frequency `f_hz` (Hz).
    pub fn response_at(&self, f_hz: f64) -> C64 {
        self.eval(C64::new(0.0, 2.0 * std::f64::consts::PI * f_hz))
    }

    /// Magnitude `|H(j2πf)|` and phase `∠H(j2πf)` in degrees at every frequency of `f_hz`
    /// (Hz). The phase is continuous (unwrapped): its branch at every point is that of the sum
    /// of the pole and zero factor angles, so it does not depend on the grid spacing; at
    /// f → 0⁺ it starts from the factor angles (e.g. +180° for s²/(s+a)⁴).
    pub fn freq_response(&self, f_hz: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let roots = polyroots(&self.num)
            .ok()
            .zip(polyroots(&self.den).ok())
            .filter(|_| !self.is_zero());
        let two_pi = 2.0 * std::f64::consts::PI;
        // A negative gain adds ±180°: the sign that starts the phase in (−180°, 180°] (e.g.
        // 0° rather than 360° for −s²/(s+a)⁴ at f → 0⁺, 180° for −1/(s+1), −90° for
        // −s/(s+1)).
        let k_arg = if self.num[0] / self.den[0] < 0.0 {
            let start = match (&roots, f_hz.first()) {
                (Some((zeros, poles)), Some(&f0)) => {
                    let s = C64::new(0.0, two_pi * f0);
                    zeros.iter().map(|z| (s - z).arg()).sum::<f64>()
                        - poles.iter().map(|p| (s - p).arg()).sum::<f64>()
                }
                _ => 0.0,
            };
            if start > 1e-9 {
                -std::f64::consts::PI
            } else {
                std::f64::consts::PI
            }
        } else {
            0.0
        };
        let mut mag = Vec::with_capacity(f_hz.len());
        let mut phase = Vec::with_capacity(f_hz.len());
        let mut prev: Option<f64> = None;
        for &f in f_hz {
            let s = C64::new(0.0, two_pi * f);
            let h = self.eval(s);
            mag.push(h.norm());
            let raw = h.arg();
            let ph = match &roots {
                Some((zeros, poles)) => {
                    let est = k_arg + zeros.iter().map(|z| (s - z).arg()).sum::<f64>()
                        - poles.iter().map(|p| (s - p).arg()).sum::<f64>();
                    raw + two_pi * ((est - raw) / two_pi).round()
                }
                None => match prev {
                    Some(p) => raw + two_pi * ((p - raw) / two_pi).round(),
                    None => raw,
                },
            };
            prev = Some(ph);
            phase.push(ph.to_degrees());
        }
        (mag, phase)
    }

    /// The power of the output of `H` driven by white noise of one-sided PSD 1 unit²/Hz, up
    /// to `f_hi_hz`: `∫₀^f_hi |H(j2πf)|² df` (output unit² for `f_hi` in Hz) — the variance
    /// of [`crate::signal::noise::filtered_noise`]'s output with `f_hi` its Nyquist frequency.
    ///
    /// Adaptive Simpson quadrature (relative tolerance 1e-10) on segments that break at the
    /// natural frequency `|p| / 2π` of every pole below `f_hi`, so a lightly damped resonance
    /// is resolved. Infinite when `H` has a pole on the axis inside the band.
    pub fn band_power(&self, f_hi_hz: f64) -> Result<f64, SignalError> {
        if !(f_hi_hz.is_finite() && f_hi_hz >= 0.0) {
            return Err(SignalError::Invalid(format!(
                "band edge must be finite and non-negative, got {f_hi_hz}"
            )));
        }
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut edges = vec![0.0];
        for p in self.poles()? {
            let f = p.norm() / two_pi;
            if f > 0.0 && f < f_hi_hz {
                // The resonance's half-power points too (width ≈ |Re p| / 2π).
                let w = p.re.abs() / two_pi;
                edges.extend([(f - w).max(0.0), f, (f + w).min(f_hi_hz)]);
            }
        }
        edges.push(f_hi_hz);
        edges.sort_by(f64::total_cmp);
        edges.dedup();
        let g = |f: f64| self.response_at(f).norm_sqr();
        // A coarse estimate sets the absolute tolerance.
        let mut coarse = 0.0;
        for w in edges.windows(2) {
            let (a, b) = (w[0], w[1]);
            let n = 64;
            let h = (b - a) / n as f64;
            coarse += (0..n).map(|i| g(a + (i as f64 + 0.5) * h) * h).sum::<f64>();
        }
        if !coarse.is_finite() {
            return Ok(f64::INFINITY);
        }
        let tol = 1e-10 * coarse.max(f64::MIN_POSITIVE);
        let mut total = 0.0;
        for w in edges.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (fa, fm, fb) = (g(a), g(0.5 * (a + b)), g(b));
            let whole = (b - a) / 6.0 * (fa + 4.0 * fm + fb);
            total += simpson(&g, (a, b), (fa, fm, fb), whole, tol, 48);
        }
        Ok(total)
    }

    /// Poles (roots of the denominator), rad/s, sorted by real then imaginary part.
    pub fn poles(&self) -> Result<Vec<C64>, SignalError> {
        polyroots(&self.den)
    }

    /// Zeros (roots of the numerator), rad/s, sorted by real then imaginary part.
    pub fn zeros(&self) -> Result<Vec<C64>, SignalError> {
        if self.is_zero() {
            return Ok(Vec::new());
        }
        polyroots(&self.num)
    }

    /// True when every pole has a negative real part.
    pub fn is_stable(&self) -> Result<bool, SignalError> {
        Ok(self.poles()?.iter().all(|p| p.re < 0.0))
    }

    /// Series connection `self · other`.
    pub fn series(&self, other: &Self) -> Self {
        let mut num = polymul(&self.num, &other.num);
        if num.iter().all(|&c| c == 0.0) {
            num = vec![0.0];
        } else {
            num = strip_leading_zeros(&num);
        }
        Self {
            num,
            den: polymul(&self.den, &other.den),
        }
    }

    /// A state-space realisation: the controllable canonical form of `H(ŝ)` with
    /// `ŝ = s / ω₀`, `ω₀ = |a_n / a_0|^{1/n}` (the geometric mean of the pole magnitudes),
    /// mapped back to s. The frequency scaling keeps the entries of `A` of the order of the
    /// poles instead of their n-th power.
    pub fn state_space(&self) -> StateSpace {
        let n = self.order();
        let a0 = self.den[0];
        let den: Vec<f64> = self.den.iter().map(|c| c / a0).collect();
        let mut num = vec![0.0; n + 1];
        let off = n + 1 - self.num.len();
        for (i, &c) in self.num.iter().enumerate() {
            num[off + i] = c / a0;
        }
        let d = num[0];
        if n == 0 {
            return StateSpace {
                a: DMatrix::zeros(0, 0),
                b: DMatrix::zeros(0, 1),
                c: DMatrix::zeros(1, 0),
                d,
            };
        }
        let w0 = {
            let an = den[n].abs();
            if an > 0.0 && an.is_finite() {
                an.powf(1.0 / n as f64)
            } else {
                // A pole at the origin: use the largest scale that is available.
                (1..=n)
                    .rev()
                    .find_map(|i| {
                        let c = den[i].abs();
                        (c > 0.0).then(|| c.powf(1.0 / i as f64))
                    })
                    .unwrap_or(1.0)
            }
        };
        // Scaled coefficients: s^i coefficient times w0^(i - n) after dividing by w0^n.
        let ahat: Vec<f64> = (0..=n).map(|i| den[i] / w0.powi(i as i32)).collect();
        let bhat: Vec<f64> = (0..=n).map(|i| num[i] / w0.powi(i as i32)).collect();
        let mut a = DMatrix::zeros(n, n);
        for j in 0..n {
            a[(0, j)] = -ahat[j + 1] * w0;
        }
        for i in 1..n {
            a[(i, i - 1)] = w0;
        }
        let mut b = DMatrix::zeros(n, 1);
        b[(0, 0)] = w0;
        let mut c = DMatrix::zeros(1, n);
        for j in 0..n {
            c[(0, j)] = bhat[j + 1] - ahat[j + 1] * d;
        }
        StateSpace { a, b, c, d }
    }

    /// Discretises for filtering records sampled every `dt` seconds (see the module
    /// documentation for the method and its measured error).
    pub fn discretize(&self, dt: f64) -> Result<DiscreteFilter, SignalError> {
        DiscreteFilter::new(self, dt)
    }
}

/// Adaptive Simpson on `[a, b]` (`f` at a, midpoint and b given, `whole` their Simpson
/// estimate) to absolute tolerance `tol`, splitting at most `depth` times.
fn simpson(
    g: &impl Fn(f64) -> f64,
    (a, b): (f64, f64),
    (fa, fm, fb): (f64, f64, f64),
    whole: f64,
    tol: f64,
    depth: u32,
) -> f64 {
    let m = 0.5 * (a + b);
    let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
    let (flm, frm) = (g(lm), g(rm));
    let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
    let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
    let delta = left + right - whole;
    if depth == 0 || delta.abs() <= 15.0 * tol || !delta.is_finite() {
        return left + right + delta / 15.0;
    }
    simpson(g, (a, m), (fa, flm, fm), left, 0.5 * tol, depth - 1)
        + simpson(g, (m, b), (fm, frm, fb), right, 0.5 * tol, depth - 1)
}

impl std::ops::Mul for &TransferFunction {
    type Output = TransferFunction;
    /// Series connection.
    fn mul(self, rhs: &TransferFunction) -> TransferFunction {
        self.series(rhs)
    }
}

impl std::ops::Mul for TransferFunction {
    type Output = TransferFunction;
    /// Series connection.
    fn mul(self, rhs: TransferFunction) -> TransferFunction {
        self.series(&rhs)
    }
}

/// Whether fused multiply–add is used by the filtering kernels (detected once per call on
/// x86-64, always on aarch64). Results differ from the non-FMA kernels in the last bits only;
/// on one machine the output is always the same.
fn fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(target_arch = "aarch64")]
    {
        true
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        false
    }
}

#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// The interior recursion `y[k] = c x̃ + d₁ u[k+1] + d₀ u[k] + d₋₁ u[k-1]`,
/// `x̃ ← Φ x̃ + b̃ u[k+2]` for k = 1 ..= len-3 (`out` is `y[1..len-2]`). Each row's sum uses two
/// accumulators to halve the loop-carried dependency chain; `HESS` skips the zeros below
/// Φ's first sub-diagonal.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over fixed-size arrays unroll fully
fn interior<const N: usize, const HESS: bool, const FMA: bool>(
    phi: &[[f64; N]; N],
    b: &[f64; N],
    c: &[f64; N],
    taps: [f64; 3],
    x: &mut [f64; N],
    u: &[f64],
    out: &mut [f64],
) {
    let [d1, d0, dm1] = taps;
    for (w, yk) in u.windows(4).zip(out.iter_mut()) {
        let (um1, u0, u1, u2) = (w[0], w[1], w[2], w[3]);
        let mut a0 = madd::<FMA>(d1, u1, d0 * u0);
        let mut a1 = dm1 * um1;
        let mut i = 0;
        while i < N {
            a0 = madd::<FMA>(c[i], x[i], a0);
            if i + 1 < N {
                a1 = madd::<FMA>(c[i + 1], x[i + 1], a1);
            }
            i += 2;
        }
        *yk = a0 + a1;
        let mut nx = [0.0; N];
        for r in 0..N {
            let start = if HESS { r.saturating_sub(1) } else { 0 };
            let mut s0 = b[r] * u2;
            let mut s1 = 0.0;
            let mut col = start;
            while col < N {
                s0 = madd::<FMA>(phi[r][col], x[col], s0);
                if col + 1 < N {
                    s1 = madd::<FMA>(phi[r][col + 1], x[col + 1], s1);
                }
                col += 2;
            }
            nx[r] = s0 + s1;
        }
        *x = nx;
    }
}

/// [`interior`] compiled with FMA enabled.
///
/// # Safety
/// The CPU must support the `fma` target feature.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn interior_fma<const N: usize, const HESS: bool>(
    phi: &[[f64; N]; N],
    b: &[f64; N],
    c: &[f64; N],
    taps: [f64; 3],
    x: &mut [f64; N],
    u: &[f64],
    out: &mut [f64],
) {
    interior::<N, HESS, true>(phi, b, c, taps, x, u, out)
}

/// Largest order with a fully unrolled filtering kernel.
const MAX_UNROLLED: usize = 8;
/// Largest order [`DiscreteFilter`] accepts (its general kernel keeps the state on the stack).
pub const MAX_ORDER: usize = 64;

/// A transfer function discretised at a fixed sample interval by the cubic hold (see the module
/// documentation). Filters whole records from rest; [`DiscreteFilter::filter`] allocates
/// nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteFilter {
    n: usize,
    dt: f64,
    /// Φ (n × n, row-major) in the real Schur basis.
    phi: Vec<f64>,
    /// Whether Φ is upper Hessenberg (entries below the first sub-diagonal are zero).
    hessenberg: bool,
    /// Weight of u[k+2] in the transformed state update.
    b: Vec<f64>,
    /// Output weights of the (transformed) state.
    c: Vec<f64>,
    /// Output weights of u[k+1], u[k], u[k-1] (feed-through included).
    dtaps: [f64; 3],
    /// Feed-through D.
    d: f64,
    /// First-interval input weights for u[0..4] (n each, row-major by tap).
    first: Vec<f64>,
    /// Last-interval input weights for u[N-4..N] (n each).
    last: Vec<f64>,
    /// P₁, P₀, P₋₁ (n each): x = x̃ + P₁ u[k+1] + P₀ u[k] + P₋₁ u[k-1].
    p: Vec<f64>,
    /// The interior taps of `u[k-1] .. u[k+2]` (n each, row-major by tap) when the fold is
    /// ill-conditioned ([`FOLD_LIMIT`]) and the filter runs unfolded; empty when folded.
    unfolded: Vec<f64>,
}

/// Largest amplification `Σ‖P_j‖ / Σ‖W_j‖` of the input fold for which it is used. The fold
/// applies Φ⁻¹ up to three times, so a pole with |λ| dt ≳ 2 (faster than about a third of
/// the sample rate in Hz) makes `P` grow like e^{3|λ| dt}, and the folded recursion subtracts
/// numbers that large to form an output of the input's size: at |λ| dt = 7 this lost all but
/// three digits. Beyond the limit the filter runs in the unfolded form
/// `x ← Φ x + Σ W_j u[k−1+j]`, `y = c x + D u` (3n more multiply–adds per sample, no
/// cancellation).
const FOLD_LIMIT: f64 = 100.0;

/// Largest |pole| · dt a filter may have (see [`DiscreteFilter::new`]).
pub const MAX_POLE_STEP: f64 = 1e3;

impl DiscreteFilter {
    /// Discretises `tf` at interval `dt` (s).
    pub fn new(tf: &TransferFunction, dt: f64) -> Result<Self, SignalError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SignalError::Invalid(format!(
                "sample interval must be positive and finite, got {dt}"
            )));
        }
        if tf.order() > MAX_ORDER {
            return Err(SignalError::Invalid(format!(
                "filter order {} exceeds the supported maximum {MAX_ORDER}",
                tf.order()
            )));
        }
        // Far beyond the sample rate the hold's input weights lose accuracy like 1e-12 (|λ| dt)²
        // (G2 with a dt = 1e3 is 3e-6 off, at 1e4 1e-4, at 1e6 wrong by its own size):
        // refuse a filter with |λ| dt > 1e3, a pole 160 times the sample rate.
        if let Some(fast) = tf.poles()?.iter().map(|p| p.norm()).max_by(f64::total_cmp) {
            if fast * dt > MAX_POLE_STEP {
                return Err(SignalError::Invalid(format!(
                    "a pole at |s| = {fast:.3e} rad/s is too fast for the sample interval {dt} s \
                     (|s| dt = {:.3e} > {MAX_POLE_STEP:e}); sample faster or drop the pole",
                    fast * dt
                )));
            }
        }
        let ss = tf.state_space();
        let n = ss.a.nrows();
        if n == 0 {
            return Ok(Self {
                n,
                dt,
                phi: Vec::new(),
                hessenberg: true,
                b: Vec::new(),
                c: Vec::new(),
                dtaps: [0.0, ss.d, 0.0],
                d: ss.d,
                first: Vec::new(),
                last: Vec::new(),
                p: Vec::new(),
                unfolded: Vec::new(),
            });
        }
        // Rotate into the real Schur basis: A = Q T Qᵀ, x = Q z.
        let (q, t) = nalgebra::linalg::Schur::try_new(ss.a.clone(), f64::EPSILON, 10_000 * n)
            .map(|s| s.unpack())
            .filter(|(q, t)| {
                let back = q * t * q.transpose();
                (back - &ss.a).norm() <= 1e-10 * ss.a.norm().max(1.0)
            })
            .unwrap_or_else(|| (DMatrix::identity(n, n), ss.a.clone()));
        let bz = q.transpose() * &ss.b;
        let cz = &ss.c * &q;
        let hold = CubicHold::new(&t, &bz, None, dt)?;
        let mut phi = hold.phi.clone();
        let scale = phi.norm().max(1.0);
        let mut hessenberg = true;
        for r in 0..n {
            for c in 0..r.saturating_sub(1) {
                if phi[(r, c)].abs() <= 1e-13 * scale {
                    phi[(r, c)] = 0.0;
                } else {
                    hessenberg = false;
                }
            }
        }
        let w = &hold.interior; // taps u[k-1], u[k], u[k+1], u[k+2]
        let col = |m: &DMatrix<f64>| m.column(0).iter().copied().collect::<Vec<f64>>();
        let taps = |ws: &[DMatrix<f64>; 4]| ws.iter().flat_map(&col).collect::<Vec<f64>>();
        let all_finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let wsum: f64 = w.iter().map(|m| m.norm()).sum();
        let fold = phi.clone().try_inverse().and_then(|phi_inv| {
            let pm1 = -(&phi_inv * &w[0]);
            let p0 = &phi_inv * (&pm1 - &w[1]);
            let p1 = &phi_inv * (&p0 - &w[2]);
            let gain = (pm1.norm() + p0.norm() + p1.norm()) / wsum;
            (gain.is_finite() && gain <= FOLD_LIMIT).then_some((p1, p0, pm1))
        });
        let (bt, dtaps, p, unfolded) = match fold {
            Some((p1, p0, pm1)) => {
                let cp = |p: &DMatrix<f64>| (&cz * p)[(0, 0)];
                let dtaps = [cp(&p1), cp(&p0) + ss.d, cp(&pm1)];
                let bt = &w[3] - &p1;
                let p = [col(&p1), col(&p0), col(&pm1)].concat();
                (col(&bt), dtaps, p, Vec::new())
            }
            None => (vec![0.0; n], [0.0, ss.d, 0.0], vec![0.0; 3 * n], taps(w)),
        };
        let out = Self {
            n,
            dt,
            phi: super::lti::row_major(&phi),
            hessenberg,
            b: bt,
            c: cz.row(0).iter().copied().collect(),
            dtaps,
            d: ss.d,
            first: taps(&hold.first),
            last: taps(&hold.last),
            p,
            unfolded,
        };
        if !(all_finite(&out.phi)
            && all_finite(&out.b)
            && all_finite(&out.c)
            && all_finite(&out.dtaps)
            && all_finite(&out.p)
            && all_finite(&out.unfolded)
            && all_finite(&out.first)
            && all_finite(&out.last))
        {
            return Err(SignalError::Invalid(
                "discretisation produced non-finite coefficients (system too fast for the sample rate)"
                    .into(),
            ));
        }
        Ok(out)
    }

    /// State dimension.
    pub fn order(&self) -> usize {
        self.n
    }

    /// Sample interval, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Filters `input` (sampled every `dt`, system at rest before the first sample) into
    /// `output` (same length, ≥ 4 samples). Allocates nothing.
    pub fn filter(&self, input: &[f64], output: &mut [f64]) -> Result<(), SignalError> {
        let len = input.len();
        if output.len() != len {
            return Err(SignalError::Invalid(format!(
                "filter output length {} differs from input length {len}",
                output.len()
            )));
        }
        if self.n == 0 {
            for (o, &u) in output.iter_mut().zip(input) {
                *o = self.d * u;
            }
            return Ok(());
        }
        if len < 4 {
            return Err(SignalError::TooShort {
                what: "filtering",
                needed: 4,
                got: len,
            });
        }
        if !self.unfolded.is_empty() {
            self.run_unfolded(input, output);
            return Ok(());
        }
        match self.n {
            1 => self.run::<1>(input, output),
            2 => self.run::<2>(input, output),
            3 => self.run::<3>(input, output),
            4 => self.run::<4>(input, output),
            5 => self.run::<5>(input, output),
            6 => self.run::<6>(input, output),
            7 => self.run::<7>(input, output),
            8 => self.run::<8>(input, output),
            _ => self.run_dynamic(input, output),
        }
        Ok(())
    }

    /// Filters into a new vector (convenience; allocates the output).
    pub fn filter_vec(&self, input: &[f64]) -> Result<Vec<f64>, SignalError> {
        let mut out = vec![0.0; input.len()];
        self.filter(input, &mut out)?;
        Ok(out)
    }

    /// Fixed-order kernel; `N == self.n`, `input.len() >= 4`.
    #[allow(clippy::needless_range_loop)] // index loops over fixed-size arrays unroll fully
    fn run<const N: usize>(&self, u: &[f64], y: &mut [f64]) {
        debug_assert!(N == self.n && N <= MAX_UNROLLED);
        let len = u.len();
        let mut phi = [[0.0; N]; N];
        for (r, row) in phi.iter_mut().enumerate() {
            row.copy_from_slice(&self.phi[r * N..(r + 1) * N]);
        }
        let arr = |s: &[f64]| -> [f64; N] { std::array::from_fn(|i| s[i]) };
        let (b, c) = (arr(&self.b), arr(&self.c));
        let (p1, p0, pm1) = (
            arr(&self.p[..N]),
            arr(&self.p[N..2 * N]),
            arr(&self.p[2 * N..]),
        );
        // k = 0: x0 = 0, first interval gives x1.
        y[0] = self.d * u[0];
        let mut x = [0.0; N];
        for (tap, &uk) in u[..4].iter().enumerate() {
            for (xi, w) in x.iter_mut().zip(&self.first[tap * N..(tap + 1) * N]) {
                *xi += w * uk;
            }
        }
        // Transform: x̃1 = x1 - P1 u2 - P0 u1 - P-1 u0.
        for i in 0..N {
            x[i] -= p1[i] * u[2] + p0[i] * u[1] + pm1[i] * u[0];
        }
        // Interior: k = 1 ..= len-3 produce y[k] and x̃[k+1].
        let taps = self.dtaps;
        let out = &mut y[1..len - 2];
        match (self.hessenberg, fma_available()) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU supports FMA (checked at run time just above).
            (true, true) => unsafe { interior_fma::<N, true>(&phi, &b, &c, taps, &mut x, u, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            (false, true) => unsafe {
                interior_fma::<N, false>(&phi, &b, &c, taps, &mut x, u, out)
            },
            #[cfg(not(target_arch = "x86_64"))]
            (true, true) => interior::<N, true, true>(&phi, &b, &c, taps, &mut x, u, out),
            #[cfg(not(target_arch = "x86_64"))]
            (false, true) => interior::<N, false, true>(&phi, &b, &c, taps, &mut x, u, out),
            (true, false) => interior::<N, true, false>(&phi, &b, &c, taps, &mut x, u, out),
            (false, false) => interior::<N, false, false>(&phi, &b, &c, taps, &mut x, u, out),
        }
        // k = len-2: y and back-transform, then the last interval.
        let k = len - 2;
        let mut xs = [0.0; N];
        for i in 0..N {
            xs[i] = x[i] + p1[i] * u[k + 1] + p0[i] * u[k] + pm1[i] * u[k - 1];
        }
        y[k] = (0..N).map(|i| c[i] * xs[i]).sum::<f64>() + self.d * u[k];
        let mut nx = [0.0; N];
        for r in 0..N {
            let mut s = 0.0;
            for col in 0..N {
                s += phi[r][col] * xs[col];
            }
            for (tap, &ut) in u[len - 4..].iter().enumerate() {
                s += self.last[tap * N + r] * ut;
            }
            nx[r] = s;
        }
        y[len - 1] = (0..N).map(|i| c[i] * nx[i]).sum::<f64>() + self.d * u[len - 1];
    }

    /// The unfolded kernel (see [`FOLD_LIMIT`]), any order; the state lives on the stack.
    #[allow(clippy::needless_range_loop)]
    fn run_unfolded(&self, u: &[f64], y: &mut [f64]) {
        let n = self.n;
        let len = u.len();
        let phi = &self.phi;
        let w = &self.unfolded;
        let mut x = [0.0; MAX_ORDER];
        let mut nx = [0.0; MAX_ORDER];
        // x[k] for k = 0 (rest), then the first interval, the interior and the last.
        for k in 0..len {
            y[k] = (0..n).map(|i| self.c[i] * x[i]).sum::<f64>() + self.d * u[k];
            if k + 1 == len {
                break;
            }
            let (taps, window) = if k == 0 {
                (&self.first, &u[..4])
            } else if k + 2 < len {
                (w, &u[k - 1..k + 3])
            } else {
                (&self.last, &u[len - 4..])
            };
            for r in 0..n {
                let mut s = 0.0;
                for col in 0..n {
                    s += phi[r * n + col] * x[col];
                }
                for (tap, &ut) in window.iter().enumerate() {
                    s += taps[tap * n + r] * ut;
                }
                nx[r] = s;
            }
            std::mem::swap(&mut x, &mut nx);
        }
    }

    /// General kernel for orders `MAX_UNROLLED < n <= MAX_ORDER`; the state lives on the stack.
    #[allow(clippy::needless_range_loop)]
    fn run_dynamic(&self, u: &[f64], y: &mut [f64]) {
        const CAP: usize = MAX_ORDER;
        let n = self.n;
        let len = u.len();
        let phi = &self.phi;
        let (p1, p0, pm1) = (
            &self.p[..self.n],
            &self.p[self.n..2 * self.n],
            &self.p[2 * self.n..],
        );
        let mut x = [0.0; CAP];
        let mut nx = [0.0; CAP];
        y[0] = self.d * u[0];
        for (tap, &uk) in u[..4].iter().enumerate() {
            for i in 0..n {
                x[i] += self.first[tap * self.n + i] * uk;
            }
        }
        for i in 0..n {
            x[i] -= p1[i] * u[2] + p0[i] * u[1] + pm1[i] * u[0];
        }
        let [d1, d0, dm1] = self.dtaps;
        for k in 1..len - 2 {
            let mut acc = d1 * u[k + 1] + d0 * u[k] + dm1 * u[k - 1];
            for i in 0..n {
                acc += self.c[i] * x[i];
            }
            y[k] = acc;
            for r in 0..n {
                let mut s = self.b[r] * u[k + 2];
                for col in 0..n {
                    s += phi[r * self.n + col] * x[col];
                }
                nx[r] = s;
            }
            std::mem::swap(&mut x, &mut nx);
        }
        let k = len - 2;
        for i in 0..n {
            x[i] += p1[i] * u[k + 1] + p0[i] * u[k] + pm1[i] * u[k - 1];
        }
        y[k] = (0..n).map(|i| self.c[i] * x[i]).sum::<f64>() + self.d * u[k];
        for r in 0..n {
            let mut s = 0.0;
            for col in 0..n {
                s += phi[r * self.n + col] * x[col];
            }
            for (tap, &ut) in u[len - 4..].iter().enumerate() {
                s += self.last[tap * self.n + r] * ut;
            }
            nx[r] = s;
        }
        y[len - 1] = (0..n).map(|i| self.c[i] * nx[i]).sum::<f64>() + self.d * u[len - 1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn eq6() -> TransferFunction {
        let num: Vec<f64> = [1.0, 86.4, 2025.0].iter().map(|c| 15.123 * c).collect();
        let den = polymul(&[1.0, 10.5, 1225.0], &[1.0, 5.0, 25.0]);
        TransferFunction::new(num, den).unwrap()
    }

    fn g2() -> TransferFunction {
        TransferFunction::new(vec![1.0, 0.0, 0.0], vec![1.0, 16.0, 96.0, 256.0, 256.0]).unwrap()
    }

    #[test]
    fn validation_rejects_bad_coefficients() {
        assert!(TransferFunction::new(vec![1.0], vec![0.0, 1.0]).is_err());
        assert!(TransferFunction::new(vec![1.0, 0.0, 0.0], vec![1.0, 1.0]).is_err());
        assert!(TransferFunction::new(vec![f64::NAN], vec![1.0]).is_err());
        assert!(TransferFunction::new(vec![1.0], vec![1.0, f64::INFINITY]).is_err());
        assert!(TransferFunction::new(vec![], vec![1.0]).is_err());
        assert!(TransferFunction::new(vec![1.0], vec![]).is_err());
        // Leading numerator zeros are stripped, so this is proper.
        let tf = TransferFunction::new(vec![0.0, 0.0, 2.0], vec![1.0, 3.0]).unwrap();
        assert_eq!(tf.num, vec![2.0]);
        let bad: Result<TransferFunction, _> =
            serde_json::from_str(r#"{"num": [1, 2, 3], "den": [1, 1]}"#);
        assert!(bad.is_err());
    }

    /// `∫₀^F |H(j2πf)|² df` against closed forms: `atan(2πF/a) / (2π a)` for `1/(s + a)`, and
    /// `ω_n / (8ζ)` (the one-sided half of `ω_n / 4ζ`, the H2 norm²) for the lightly damped
    /// `ω_n² / (s² + 2ζω_n s + ω_n²)` to a band edge far above (tail `ω_n⁴ / (3 (2π)⁴ F³)`).
    #[test]
    fn band_power_matches_closed_forms() {
        for (a, f) in [(1.0, 0.1), (4.0, 250.0), (50.0, 3.0)] {
            let tf = TransferFunction::new(vec![1.0], vec![1.0, a]).unwrap();
            let want = (2.0 * PI * f / a).atan() / (2.0 * PI * a);
            let got = tf.band_power(f).unwrap();
            assert!(
                (got / want - 1.0).abs() < 1e-9,
                "a {a}, F {f}: {got} vs {want}"
            );
        }
        for (wn, zeta) in [(2.0 * PI * 1.2, 0.3), (2.0 * PI * 8.0, 0.01), (45.0, 0.002)] {
            let tf =
                TransferFunction::new(vec![wn * wn], vec![1.0, 2.0 * zeta * wn, wn * wn]).unwrap();
            let f_hi = 1e4 * wn;
            let tail = wn.powi(4) / (3.0 * (2.0 * PI).powi(4) * f_hi.powi(3));
            let want = wn / (8.0 * zeta) - tail;
            let got = tf.band_power(f_hi).unwrap();
            assert!((got / want - 1.0).abs() < 1e-8, "ζ {zeta}: {got} vs {want}");
        }
        assert_eq!(eq6().band_power(0.0).unwrap(), 0.0);
        assert!(eq6().band_power(f64::NAN).is_err());
        assert!(eq6().band_power(-1.0).is_err());
    }

    /// A negative gain starts the phase in (−180°, 180°]: −s²/(s+4)⁴ at 0°, not 360°;
    /// −1/(s+1) at 180°; −s/(s+1) at −90° (the factor angles plus or minus 180°).
    #[test]
    fn negative_gain_phase_starts_within_half_a_turn() {
        let neg = |tf: TransferFunction| {
            TransferFunction::new(tf.num.iter().map(|c| -c).collect(), tf.den.clone()).unwrap()
        };
        let f = [1e-4, 1e-2, 1.0, 100.0];
        let (_, p) = neg(g2()).freq_response(&f);
        let (_, q) = g2().freq_response(&f);
        for (fi, pi) in f.iter().zip(&p) {
            let want = -4.0 * (2.0 * PI * fi / 4.0).atan().to_degrees();
            assert!((pi - want).abs() < 1e-9, "{fi} Hz: {pi} vs {want}");
        }
        for (a, b) in p.iter().zip(&q) {
            assert!((b - a - 180.0).abs() < 1e-9, "{a} vs {b}");
        }
        let atan = |fi: f64| (2.0 * PI * fi).atan().to_degrees();
        let lag = TransferFunction::new(vec![-1.0], vec![1.0, 1.0]).unwrap();
        let lead = TransferFunction::new(vec![-1.0, 0.0], vec![1.0, 1.0]).unwrap();
        let (_, p) = lag.freq_response(&f);
        let (_, q) = lead.freq_response(&f);
        for ((fi, pi), qi) in f.iter().zip(&p).zip(&q) {
            assert!((pi - (180.0 - atan(*fi))).abs() < 1e-9, "{fi} Hz: {pi}");
            assert!((qi - (-90.0 - atan(*fi))).abs() < 1e-9, "{fi} Hz: {qi}");
        }
    }

    /// Eq. 6's poles and zeros from the quadratic formula.
    #[test]
    fn poles_and_zeros_match_quadratic_formula() {
        let tf = eq6();
        let quad = |b: f64, c: f64| {
            let disc = b * b / 4.0 - c;
            if disc < 0.0 {
                [
                    C64::new(-b / 2.0, -(-disc).sqrt()),
                    C64::new(-b / 2.0, (-disc).sqrt()),
                ]
            } else {
                [
                    C64::new(-b / 2.0 - disc.sqrt(), 0.0),
                    C64::new(-b / 2.0 + disc.sqrt(), 0.0),
                ]
            }
        };
        let mut expect: Vec<C64> = quad(10.5, 1225.0)
            .into_iter()
            .chain(quad(5.0, 25.0))
            .collect();
        expect.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        let poles = tf.poles().unwrap();
        assert_eq!(poles.len(), 4);
        for (p, e) in poles.iter().zip(&expect) {
            assert!((p - e).norm() < 1e-10 * e.norm(), "{p} vs {e}");
        }
        let zeros = tf.zeros().unwrap();
        let ez = quad(86.4, 2025.0);
        assert!((zeros[0] - ez[0]).norm() < 1e-10 * ez[0].norm());
        assert!((zeros[1] - ez[1]).norm() < 1e-10 * ez[1].norm());
        assert!(tf.is_stable().unwrap());
    }

    /// G2(s) = s²/(s+4)⁴: |G2(jω)| = ω²/(ω²+16)², phase 180° - 4 atan(ω/4).
    #[test]
    fn g2_response_matches_closed_form() {
        let f: Vec<f64> = (0..200)
            .map(|i| 10f64.powf(-2.0 + 4.0 * i as f64 / 199.0))
            .collect();
        let (mag, ph) = g2().freq_response(&f);
        for i in 0..f.len() {
            let w = 2.0 * PI * f[i];
            let m = w * w / (w * w + 16.0).powi(2);
            let p = 180.0 - 4.0 * (w / 4.0).atan().to_degrees();
            assert!((mag[i] - m).abs() <= 1e-12 * m, "mag at {}", f[i]);
            assert!(
                (ph[i] - p).abs() <= 1e-9,
                "phase at {}: {} vs {p}",
                f[i],
                ph[i]
            );
        }
    }

    #[test]
    fn state_space_reproduces_transfer_function() {
        for tf in [
            eq6(),
            g2(),
            TransferFunction::new(vec![2.0, 3.0, 5.0], vec![1.0, 0.5, 7.0]).unwrap(),
        ] {
            let ss = tf.state_space();
            let n = ss.a.nrows();
            for &w in &[0.3, 3.0, 30.0, 300.0] {
                let s = C64::new(0.1, w);
                let mut m = DMatrix::<C64>::zeros(n, n);
                for r in 0..n {
                    for c in 0..n {
                        m[(r, c)] = C64::new(-ss.a[(r, c)], 0.0);
                    }
                    m[(r, r)] += s;
                }
                let bc = ss.b.map(|v| C64::new(v, 0.0));
                let x = m.lu().solve(&bc).unwrap();
                let h: C64 = (0..n).map(|i| x[i] * ss.c[(0, i)]).sum::<C64>() + ss.d;
                let e = tf.eval(s);
                assert!((h - e).norm() < 1e-11 * e.norm(), "{h} vs {e}");
            }
        }
    }

    #[test]
    fn series_multiplies_responses() {
        let (a, b) = (eq6(), g2());
        let ab = &a * &b;
        let s = C64::new(0.0, 7.0);
        assert!((ab.eval(s) - a.eval(s) * b.eval(s)).norm() < 1e-14 * ab.eval(s).norm());
    }

    /// Steady-state sine response of the discretised filter against the analytic one, at the
    /// rig rates 200 Hz – 5 kHz and f/fs = 1/400 .. 1/4. The figures are those quoted in the
    /// module documentation.
    #[test]
    fn discretisation_error_table() {
        let rates = [200.0, 500.0, 1000.0, 2000.0, 5000.0];
        let ratios = [1.0 / 400.0, 1.0 / 100.0, 1.0 / 40.0, 1.0 / 10.0, 1.0 / 4.0];
        // Bounds on the relative error for each ratio, ~1.1x the measured values (9.4e-10,
        // 2.38e-7, 9.28e-6, 2.26e-3, 6.79e-2 at worst over the rates and both filters), which
        // follow 0.0153 (2π f/fs)^4 — the cubic interpolant's gain droop.
        let bounds = [1.05e-9, 2.6e-7, 1.03e-5, 2.5e-3, 7.5e-2];
        for tf in [eq6(), g2()] {
            for &fs in &rates {
                let filt = tf.discretize(1.0 / fs).unwrap();
                for (&ratio, &bound) in ratios.iter().zip(&bounds) {
                    let f = ratio * fs;
                    let w = 2.0 * PI * f;
                    let h = tf.response_at(f);
                    // 12 s settles G2's quadruple pole at -4 rad/s (e^{-48} t³ < 1e-17).
                    let len = (13.0 * fs) as usize;
                    let u: Vec<f64> = (0..len).map(|k| (w * k as f64 / fs).sin()).collect();
                    let y = filt.filter_vec(&u).unwrap();
                    let mut err: f64 = 0.0;
                    let start = (11.0 * fs) as usize;
                    for (k, &yk) in y.iter().enumerate().take(len - 3).skip(start) {
                        let exact = h.norm() * (w * k as f64 / fs + h.arg()).sin();
                        err = err.max((yk - exact).abs());
                    }
                    let rel = err / h.norm();
                    let law = 0.0153 * (2.0 * PI * ratio).powi(4);
                    assert!(
                        rel <= bound,
                        "fs {fs} f {f}: relative error {rel:e} > {bound:e} (fourth-order law {law:e})"
                    );
                }
            }
        }
    }

    /// Poles fast against the sample rate (|λ| dt from 0.5 to 30: the fold's amplification
    /// passes [`FOLD_LIMIT`] near 2) keep the cubic hold's accuracy: the steady-state sine
    /// response at f/fs = 1/100 against the analytic one, for a first-order low-pass and a
    /// quadruple pole `p⁴/(s + p)⁴` (G2's denominator). The bound is 1.1 × the largest error
    /// measured (2.9e-7 for the quadruple pole at |λ| dt = 9; the error table's law gives
    /// 2.4e-7 at this f/fs). The folded form lost everything past |λ| dt ≈ 7 (`integrate` with G2:
    /// relative errors of 8.5 at 9; `noise` through a first-order low-pass: 1e23 at 31).
    #[test]
    fn fast_poles_keep_the_cubic_hold_accuracy() {
        let fs = 200.0;
        for ldt in [0.5, 1.5, 2.5, 4.0, 7.0, 9.0, 14.0, 20.0, 30.0] {
            let p = ldt * fs;
            let lowpass = TransferFunction::new(vec![1.0], vec![1.0 / p, 1.0]).unwrap();
            let quadruple = TransferFunction::new(
                vec![p.powi(4)],
                polymul(
                    &polymul(&[1.0, p], &[1.0, p]),
                    &polymul(&[1.0, p], &[1.0, p]),
                ),
            )
            .unwrap();
            for tf in [lowpass, quadruple] {
                let filt = tf.discretize(1.0 / fs).unwrap();
                let f = fs / 100.0;
                let w = 2.0 * PI * f;
                let h = tf.response_at(f);
                let len = 600;
                let u: Vec<f64> = (0..len).map(|k| (w * k as f64 / fs).sin()).collect();
                let y = filt.filter_vec(&u).unwrap();
                let mut err: f64 = 0.0;
                for (k, &yk) in y.iter().enumerate().take(len - 3).skip(200) {
                    let exact = h.norm() * (w * k as f64 / fs + h.arg()).sin();
                    err = err.max((yk - exact).abs());
                }
                let rel = err / h.norm();
                assert!(rel <= 3.3e-7, "|λ| dt {ldt}, order {}: {rel:e}", tf.order());
            }
        }
    }

    /// A pole faster than 1e3 / dt is refused: G2 = s²/(s + a)⁴ at a dt = 1e6 gave twice
    /// the right output, silently. At a dt = 900 its response to u = t² (ü = 2), 2/a⁴ once
    /// the start has died out, is right to 5e-6 (measured 2.9e-6). (The quadruple pole's computed roots are
    /// off by ~1e-4 relative, hence the margins around the limit.)
    #[test]
    fn poles_beyond_1e3_per_sample_are_refused() {
        let dt = 0.01;
        let g2 = |a: f64| {
            TransferFunction::new(
                vec![1.0, 0.0, 0.0],
                polymul(
                    &polymul(&[1.0, a], &[1.0, a]),
                    &polymul(&[1.0, a], &[1.0, a]),
                ),
            )
            .unwrap()
        };
        for a in [1.2e5, 1e8] {
            let e = g2(a).discretize(dt).unwrap_err().to_string();
            assert!(e.contains("too fast for the sample interval"), "{e}");
        }
        let a = 9e4;
        let u: Vec<f64> = (0..100).map(|k| (k as f64 * dt).powi(2)).collect();
        let y = g2(a).discretize(dt).unwrap().filter_vec(&u).unwrap();
        let worst = y[10..97]
            .iter()
            .map(|yk| (yk * a.powi(4) / 2.0 - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 5e-6, "{worst:e}");
    }

    #[test]
    fn filter_checks_lengths_and_feedthrough() {
        let tf = TransferFunction::new(vec![2.0, 1.0], vec![1.0, 1.0]).unwrap(); // 2 - 1/(s+1)
        let f = tf.discretize(1e-3).unwrap();
        let mut out = vec![0.0; 3];
        assert!(f.filter(&[1.0; 4], &mut out).is_err());
        let mut out = vec![0.0; 3];
        assert!(f.filter(&[1.0; 3], &mut out).is_err());
        // Step response: y = 2 - (1 - e^{-t}) = 1 + e^{-t} for t > 0 (cubic hold of a step
        // sampled at k ≥ 0 is the constant 1, so this is exact).
        let u = vec![1.0; 2000];
        let y = f.filter_vec(&u).unwrap();
        for (k, &yk) in y.iter().enumerate() {
            let t = k as f64 * 1e-3;
            assert!((yk - (1.0 + (-t).exp())).abs() < 1e-12, "k {k}: {yk}");
        }
        assert!(TransferFunction::gain(3.0)
            .unwrap()
            .discretize(0.0)
            .is_err());
        let g = TransferFunction::gain(3.0)
            .unwrap()
            .discretize(0.1)
            .unwrap();
        assert_eq!(g.filter_vec(&[1.0, 2.0]).unwrap(), vec![3.0, 6.0]);
    }

    /// Above the unrolled orders the general kernel gives the same as the series of two
    /// low-order filters applied in turn.
    #[test]
    fn high_order_kernel_matches_cascade() {
        let a = eq6();
        let b = eq6().series(&TransferFunction::new(vec![1.0], vec![1.0, 3.0]).unwrap());
        let ab = &a * &b; // order 9
        let dt = 1e-3;
        let u: Vec<f64> = (0..5000)
            .map(|k| ((k as f64) * 0.037).sin() + 0.3 * ((k as f64) * 0.11).cos())
            .collect();
        let y1 = a.discretize(dt).unwrap().filter_vec(&u).unwrap();
        let y2 = b.discretize(dt).unwrap().filter_vec(&y1).unwrap();
        let y = ab.discretize(dt).unwrap().filter_vec(&u).unwrap();
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for k in 100..4900 {
            assert!((y[k] - y2[k]).abs() < 1e-4 * scale, "k {k}");
        }
    }
}
