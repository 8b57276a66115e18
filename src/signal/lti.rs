//! Exact discretisation of continuous-time LTI systems driven by sampled, band-limited inputs.
//!
//! The system is `ẋ = A x + B u + E u̇` (the `E u̇` term carries e.g. damper forces driven by
//! the spindle velocity). Between samples the input is reconstructed by the 4-point cubic
//! Lagrange interpolant through `u[k-1], u[k], u[k+1], u[k+2]` (one-sided at the first and last
//! interval), and `u̇` is that interpolant's exact derivative. The state is then propagated
//! *exactly* over each interval with the block matrix exponential of Van Loan:
//!
//! ```text
//!        ┌ A h   [B E] h   0    0    0  ┐
//!  exp   │ 0       0       I    0    0  │  → ∫₀¹ e^{A h (1-σ)} [B E] h σ^m / m! dσ,  m = 0..3
//!        │ 0       0       0    I    0  │
//!        │ 0       0       0    0    I  │
//!        └ 0       0       0    0    0  ┘
//! ```
//!
//! so that `x[k+1] = Φ x[k] + Σ_i W_i u[k+o_i]` — a state recursion plus a 4-tap FIR on the
//! input, allocation-free per sample.
//!
//! Why not a zero- or first-order hold: rig signals are band-limited, not piecewise constant
//! or linear. The cubic reconstruction error of a sinusoid of frequency f sampled at fs is
//! about 0.023 (2π f/fs)⁴ of its amplitude (1e-4 at f/fs = 0.04, e.g. 20 Hz at 500 Hz),
//! against 0.125 (2π f/fs)² for the linear hold; and the `E u̇` term is integrated exactly
//! from the same polynomial instead of from a finite difference. Tests compare with the
//! analytic solution of a driven oscillator.

use nalgebra::DMatrix;

use super::SignalError;

/// The cubic-hold discretisation of `ẋ = A x + B u + E u̇` at sample interval `h`.
///
/// Matrices are dense, row-major in [`Self::phi`] etc. for allocation-free stepping.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicHold {
    /// State dimension.
    pub n: usize,
    /// Input dimension.
    pub m: usize,
    /// Sample interval, s.
    pub h: f64,
    /// Φ = e^{A h}, n × n.
    pub phi: DMatrix<f64>,
    /// Input weights of an interior interval for `u[k-1]`, `u[k]`, `u[k+1]`, `u[k+2]` (each n × m).
    pub interior: [DMatrix<f64>; 4],
    /// Input weights of the first interval for `u[0]`, `u[1]`, `u[2]`, `u[3]`.
    pub first: [DMatrix<f64>; 4],
    /// Input weights of the last interval (k = N-2) for u[N-4], u[N-3], u[N-2], u[N-1].
    pub last: [DMatrix<f64>; 4],
}

/// Monomial coefficients `l[i][j]` of the Lagrange basis polynomials through the nodes
/// `offsets` (sample offsets relative to k), in σ = (t - t_k)/h.
pub fn lagrange_coefficients(offsets: [f64; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for i in 0..4 {
        // Π_{j≠i} (σ - o_j) / (o_i - o_j), expanded.
        let mut poly = [1.0, 0.0, 0.0, 0.0];
        let mut denom = 1.0;
        let mut deg = 0;
        for (j, &oj) in offsets.iter().enumerate() {
            if j == i {
                continue;
            }
            denom *= offsets[i] - oj;
            let mut next = [0.0; 4];
            for d in 0..=deg {
                next[d + 1] += poly[d];
                next[d] -= oj * poly[d];
            }
            poly = next;
            deg += 1;
        }
        for d in 0..4 {
            out[i][d] = poly[d] / denom;
        }
    }
    out
}

/// Node offsets of the interior, first and last intervals.
pub const INTERIOR_OFFSETS: [f64; 4] = [-1.0, 0.0, 1.0, 2.0];
/// Node offsets of the first interval.
pub const FIRST_OFFSETS: [f64; 4] = [0.0, 1.0, 2.0, 3.0];
/// Node offsets of the last interval.
pub const LAST_OFFSETS: [f64; 4] = [-2.0, -1.0, 0.0, 1.0];

/// Weights for the input derivative at sample `k` of `len` (≥ 4) samples from the same cubic
/// interpolants: `u̇[k] ≈ Σ_i d_i u[k + o_i] / h`; returns `(d, o)`.
pub fn derivative_weights(k: usize, len: usize) -> ([f64; 4], [isize; 4]) {
    let (offsets, sigma, o): ([f64; 4], f64, [isize; 4]) = if k == 0 {
        (FIRST_OFFSETS, 0.0, [0, 1, 2, 3])
    } else if k + 2 < len {
        (INTERIOR_OFFSETS, 0.0, [-1, 0, 1, 2])
    } else if k + 2 == len {
        (LAST_OFFSETS, 0.0, [-2, -1, 0, 1])
    } else {
        // The last sample: the last interval's polynomial at its right end.
        (LAST_OFFSETS, 1.0, [-3, -2, -1, 0])
    };
    let l = lagrange_coefficients(offsets);
    let d =
        std::array::from_fn(|i| l[i][1] + 2.0 * l[i][2] * sigma + 3.0 * l[i][3] * sigma * sigma);
    (d, o)
}

impl CubicHold {
    /// Discretises `ẋ = A x + B u + E u̇` at interval `h` (s). `e` may be `None` (no u̇ term).
    pub fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        e: Option<&DMatrix<f64>>,
        h: f64,
    ) -> Result<Self, SignalError> {
        let n = a.nrows();
        let m = b.ncols();
        if a.ncols() != n || b.nrows() != n || e.is_some_and(|e| e.nrows() != n || e.ncols() != m) {
            return Err(SignalError::Invalid(
                "state-space matrices have inconsistent shapes".into(),
            ));
        }
        if !(h.is_finite() && h > 0.0) {
            return Err(SignalError::Invalid(format!(
                "sample interval must be positive and finite, got {h}"
            )));
        }
        if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
            return Err(SignalError::Invalid(
                "state-space matrices contain non-finite values".into(),
            ));
        }
        let zero_e = DMatrix::zeros(n, m);
        let e = e.unwrap_or(&zero_e);
        // Augmented matrix: [x (n) | w0 (2m) | w1 (2m) | w2 (2m) | w3 (2m)].
        let q = 2 * m;
        let size = n + 4 * q;
        let mut big = DMatrix::zeros(size, size);
        big.view_mut((0, 0), (n, n)).copy_from(&(a * h));
        big.view_mut((0, n), (n, m)).copy_from(&(b * h));
        big.view_mut((0, n + m), (n, m)).copy_from(&(e * h));
        for blk in 0..3 {
            for i in 0..q {
                big[(n + blk * q + i, n + (blk + 1) * q + i)] = 1.0;
            }
        }
        let ex = big.exp();
        if ex.iter().any(|v| !v.is_finite()) {
            return Err(SignalError::Invalid(
                "matrix exponential overflowed (system too fast for the sample rate)".into(),
            ));
        }
        let phi = ex.view((0, 0), (n, n)).into_owned();
        // Γ_j^B = j! E_j^B and Γ_j^E likewise, j = 0..3.
        let fact = [1.0, 1.0, 2.0, 6.0];
        let gb: Vec<DMatrix<f64>> = (0..4)
            .map(|j| ex.view((0, n + j * q), (n, m)).into_owned() * fact[j])
            .collect();
        let ge: Vec<DMatrix<f64>> = (0..4)
            .map(|j| ex.view((0, n + j * q + m), (n, m)).into_owned() * fact[j])
            .collect();
        let weights = |offsets: [f64; 4]| -> [DMatrix<f64>; 4] {
            let l = lagrange_coefficients(offsets);
            std::array::from_fn(|i| {
                let mut w = DMatrix::zeros(n, m);
                for j in 0..4 {
                    w += &gb[j] * l[i][j];
                    if j >= 1 {
                        w += &ge[j - 1] * (j as f64 * l[i][j] / h);
                    }
                }
                w
            })
        };
        Ok(Self {
            n,
            m,
            h,
            phi,
            interior: weights(INTERIOR_OFFSETS),
            first: weights(FIRST_OFFSETS),
            last: weights(LAST_OFFSETS),
        })
    }

    /// The weights and node offsets for the interval [k, k+1] of a record of `len` samples.
    pub fn interval(&self, k: usize, len: usize) -> (&[DMatrix<f64>; 4], [isize; 4]) {
        if len < 4 || k == 0 {
            (&self.first, [0, 1, 2, 3])
        } else if k + 2 >= len {
            (&self.last, [-2, -1, 0, 1])
        } else {
            (&self.interior, [-1, 0, 1, 2])
        }
    }

    /// Simulates from `x0` over a record: `inputs[c]` is input channel c (all of length N ≥ 4),
    /// and `visit(k, x)` is called with the state at every sample k = 0..N-1. Allocation-free
    /// per sample (the three work vectors are allocated once).
    pub fn simulate(
        &self,
        x0: &[f64],
        inputs: &[&[f64]],
        mut visit: impl FnMut(usize, &[f64]),
    ) -> Result<(), SignalError> {
        let (n, m) = (self.n, self.m);
        if inputs.len() != m || x0.len() != n {
            return Err(SignalError::Invalid(format!(
                "expected {m} input channels and a state of {n}, got {} and {}",
                inputs.len(),
                x0.len()
            )));
        }
        let len = inputs.first().map_or(0, |c| c.len());
        if len < 4 || inputs.iter().any(|c| c.len() != len) {
            return Err(SignalError::Invalid(
                "input channels must have equal length of at least 4 samples".into(),
            ));
        }
        let stepper = self.stepper();
        let mut x = x0.to_vec();
        let mut next = vec![0.0; n];
        visit(0, &x);
        for k in 0..len - 1 {
            stepper.step(k, inputs, &x, &mut next);
            std::mem::swap(&mut x, &mut next);
            visit(k + 1, &x);
        }
        Ok(())
    }

    /// The row-major, allocation-free stepper of this discretisation.
    pub fn stepper(&self) -> CubicStepper {
        let flat =
            |w: &[DMatrix<f64>; 4]| -> [Vec<f64>; 4] { std::array::from_fn(|i| row_major(&w[i])) };
        CubicStepper {
            n: self.n,
            m: self.m,
            phi: row_major(&self.phi),
            weights: [flat(&self.first), flat(&self.interior), flat(&self.last)],
        }
    }
}

/// One-interval stepping of a [`CubicHold`] with row-major matrices: what
/// [`CubicHold::simulate`] runs, exposed for loops that add their own forcing (e.g. the
/// non-linear corner forces of the rig plant).
#[derive(Debug, Clone, PartialEq)]
pub struct CubicStepper {
    n: usize,
    m: usize,
    phi: Vec<f64>,
    /// First, interior and last interval weights, each tap row-major n × m.
    weights: [[Vec<f64>; 4]; 3],
}

impl CubicStepper {
    /// `next = Φ x + Σ_tap W_tap u[k + o_tap]` for the interval [k, k+1] of a record of
    /// `inputs[0].len()` (≥ 4) samples; `x` and `next` have the state dimension and
    /// `inputs` holds one slice per input channel. Allocation-free.
    pub fn step(&self, k: usize, inputs: &[&[f64]], x: &[f64], next: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let len = inputs.first().map_or(0, |c| c.len());
        let (w, o): (&[Vec<f64>; 4], [isize; 4]) = if k == 0 {
            (&self.weights[0], [0, 1, 2, 3])
        } else if k + 2 >= len {
            (&self.weights[2], [-2, -1, 0, 1])
        } else {
            (&self.weights[1], [-1, 0, 1, 2])
        };
        for r in 0..n {
            let mut acc = 0.0;
            let prow = &self.phi[r * n..(r + 1) * n];
            for c in 0..n {
                acc += prow[c] * x[c];
            }
            for (tap, wt) in w.iter().enumerate() {
                let idx = (k as isize + o[tap]) as usize;
                let wrow = &wt[r * m..(r + 1) * m];
                for (c, ch) in inputs.iter().enumerate() {
                    acc += wrow[c] * ch[idx];
                }
            }
            next[r] = acc;
        }
    }
}

/// The first-order-hold input matrices of `ẋ = A x + G f(t)` at interval `h` (s) for a forcing
/// `f` that is linear in time over each interval: `x[k+1] = Φ x[k] + P₀ f[k] + P₁ f[k+1]` with
/// `P₀ = Γ₀ − Γ₁`, `P₁ = Γ₁`, `Γ_j = ∫₀¹ e^{A h (1−σ)} G h σʲ dσ` (Van Loan's block exponential,
/// as in [`CubicHold::new`]). Returns `(P₀, P₁)`, each n × (columns of G).
pub fn first_order_hold(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    h: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), SignalError> {
    let n = a.nrows();
    let m = g.ncols();
    if a.ncols() != n || g.nrows() != n {
        return Err(SignalError::Invalid(
            "state-space matrices have inconsistent shapes".into(),
        ));
    }
    if !(h.is_finite() && h > 0.0) || a.iter().chain(g.iter()).any(|v| !v.is_finite()) {
        return Err(SignalError::Invalid(
            "first-order hold needs finite matrices and a positive interval".into(),
        ));
    }
    // [x | w0 (m) | w1 (m)]: exp gives ∫ e^{Ah(1−σ)} G h dσ and ∫ e^{Ah(1−σ)} G h σ dσ.
    let size = n + 2 * m;
    let mut big = DMatrix::zeros(size, size);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    big.view_mut((0, n), (n, m)).copy_from(&(g * h));
    for i in 0..m {
        big[(n + i, n + m + i)] = 1.0;
    }
    let ex = big.exp();
    if ex.iter().any(|v| !v.is_finite()) {
        return Err(SignalError::Invalid(
            "matrix exponential overflowed (system too fast for the sample rate)".into(),
        ));
    }
    let g0 = ex.view((0, n), (n, m)).into_owned();
    let g1 = ex.view((0, n + m), (n, m)).into_owned();
    Ok((g0 - &g1, g1))
}

/// A matrix copied into a row-major vector.
pub fn row_major(a: &DMatrix<f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(a.len());
    for r in 0..a.nrows() {
        for c in 0..a.ncols() {
            v.push(a[(r, c)]);
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẋ = −λ x + f(t) with f linear over each interval: the hold is exact, so the recursion
    /// reproduces the closed form x(t) = ∫₀ᵗ e^{−λ(t−s)} f(s) ds for f(t) = 1 + 3t (λ = 7/s).
    #[test]
    fn first_order_hold_is_exact_for_linear_forcing() {
        let lambda = 7.0;
        let a = DMatrix::from_element(1, 1, -lambda);
        let g = DMatrix::from_element(1, 1, 1.0);
        let h = 0.01;
        let (p0, p1) = first_order_hold(&a, &g, h).unwrap();
        let phi = (-lambda * h).exp();
        let f = |t: f64| 1.0 + 3.0 * t;
        // ∫₀ᵗ e^{−λ(t−s)} (α + β s) ds = (α/λ − β/λ²)(1 − e^{−λt}) + β t / λ.
        let exact = |t: f64| {
            (1.0 / lambda - 3.0 / (lambda * lambda)) * (1.0 - (-lambda * t).exp())
                + 3.0 * t / lambda
        };
        let mut x = 0.0;
        for k in 0..200 {
            let t = k as f64 * h;
            x = phi * x + p0[(0, 0)] * f(t) + p1[(0, 0)] * f(t + h);
            let e = exact(t + h);
            assert!((x - e).abs() <= 1e-13 * e.abs(), "{x} vs {e}");
        }
        assert!(first_order_hold(&a, &g, 0.0).is_err());
    }

    /// Mass-spring-damper base-excited: m ẍ = -k (x - u) - c (ẋ - u̇), u = U sin ωt, from the
    /// analytic steady state plus transient (solved in closed form for zero initial state).
    #[test]
    fn base_excited_oscillator_matches_analytic_solution() {
        let (mass, k, c) = (1.0, (2.0 * std::f64::consts::PI * 1.5_f64).powi(2), 2.0);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / mass, -c / mass]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, k / mass]);
        let e = DMatrix::from_row_slice(2, 1, &[0.0, c / mass]);
        let fs = 500.0;
        let h = 1.0 / fs;
        let w = 2.0 * std::f64::consts::PI * 8.0;
        let n = 5000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * h).collect();
        let u: Vec<f64> = t.iter().map(|&t| (w * t).sin()).collect();
        let sys = CubicHold::new(&a, &b, Some(&e), h).unwrap();
        let mut xs = vec![0.0; n];
        sys.simulate(&[0.0, 0.0], &[&u], |k, x| xs[k] = x[0])
            .unwrap();
        // Analytic: x = xp + xh; xp = Re{X e^{iωt}} with X = (k + i c ω)/(k - m ω² + i c ω)
        // applied to sin(ωt) = Im e^{iωt}; homogeneous part fitted to x(0)=0, ẋ(0)=0.
        let (re_n, im_n) = (k, c * w);
        let (re_d, im_d) = (k - mass * w * w, c * w);
        let den = re_d * re_d + im_d * im_d;
        let (gr, gi) = (
            (re_n * re_d + im_n * im_d) / den,
            (im_n * re_d - re_n * im_d) / den,
        );
        // xp = gr sin ωt + gi cos ωt
        let zeta = c / (2.0 * (k * mass).sqrt());
        let wn = (k / mass).sqrt();
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let sig = zeta * wn;
        // xh = e^{-σt}(A cos wd t + B sin wd t): A = -gi, -σA + wd B = -gr ω
        let aa = -gi;
        let bb = (-gr * w + sig * aa) / wd;
        let mut err2 = 0.0;
        let mut ref2 = 0.0;
        for (i, &ti) in t.iter().enumerate() {
            let exact = gr * (w * ti).sin()
                + gi * (w * ti).cos()
                + (-sig * ti).exp() * (aa * (wd * ti).cos() + bb * (wd * ti).sin());
            err2 += (xs[i] - exact).powi(2);
            ref2 += exact * exact;
        }
        let rel = (err2 / ref2).sqrt();
        // Cubic reconstruction bound: 0.0234 (ω h)⁴ = 2.4e-6 at 8 Hz / 500 Hz (measured 1.5e-6).
        let bound = 0.0234 * (w * h).powi(4);
        assert!(
            rel < bound,
            "relative rms error {rel} exceeds the interpolation bound {bound}"
        );
    }

    #[test]
    fn lagrange_basis_interpolates_nodes() {
        let l = lagrange_coefficients(INTERIOR_OFFSETS);
        for (i, row) in l.iter().enumerate() {
            for (j, &o) in INTERIOR_OFFSETS.iter().enumerate() {
                let v: f64 = (0..4).map(|d| row[d] * o.powi(d as i32)).sum();
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }
}
