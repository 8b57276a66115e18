//! Streaming reduction of a residual vector and its Jacobian to a small triangular system.
//!
//! For residuals `r` and Jacobian `J` (in the solver's scaled parameters) the Gauss–Newton
//! model is `½‖r + J δ‖² = ½(‖R δ + c‖² + ρ²)` with `Qᵀ[J r] = [R c; 0 ρ]`. Two reductions are
//! offered, both with memory `(n + 1) × (n + 1 + block)` whatever the record length:
//!
//! - [`Reduction::Qr`]: blocked Householder QR through faer (`qr_in_place`) of the stacked
//!   `[R_aug; next rows]`, the numerically exact choice (used at the solution for statistics);
//! - [`Reduction::Gram`]: accumulates `[J r]ᵀ[J r]` block by block with faer's matrix product
//!   and takes its Cholesky factor at the end — the same `R` up to signs in exact arithmetic,
//!   several times cheaper, accurate enough for the solver's steps when the scaled Jacobian's
//!   condition number is below ~1e6; it falls back to signalling failure otherwise.
//!
//! The workspaces are allocated once per accumulator; pushing rows allocates nothing.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::qr::no_pivoting::factor::{
    qr_in_place, qr_in_place_scratch, recommended_block_size,
};
use faer::{Accum, Mat, Par};

use super::problem::JacobianSink;
use super::IdentError;
use crate::vehicle::kernels::{madd, Isa};

/// Rows gathered before each block reduction.
const BLOCK_ROWS: usize = 256;

/// Which reduction to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Reduction {
    /// Householder QR of the stacked rows (exact).
    Qr,
    /// Normal equations with a final Cholesky factorisation (fast).
    #[default]
    Gram,
}

/// The reduced Gauss–Newton model at one point.
#[derive(Debug, Clone)]
pub struct Linearization {
    /// Upper-triangular `R` (n × n), in scaled parameters.
    pub r: Mat<f64>,
    /// `c = Qᵀ r` (length n).
    pub c: Vec<f64>,
    /// `Σ rᵢ²` accumulated directly.
    pub sum_sq: f64,
    /// Number of residual rows seen.
    pub rows: usize,
    /// Column norms of the scaled Jacobian (Moré's scaling).
    pub col_norms: Vec<f64>,
}

impl Linearization {
    /// Cost `½ Σ rᵢ²`.
    pub fn cost(&self) -> f64 {
        0.5 * self.sum_sq
    }
    /// Gradient of the cost in scaled parameters: `Jᵀ r = Rᵀ c`.
    pub fn gradient(&self) -> Vec<f64> {
        let n = self.c.len();
        (0..n)
            .map(|j| (0..=j).map(|i| self.r[(i, j)] * self.c[i]).sum())
            .collect()
    }
    /// Model cost `½(‖R δ + c‖² + ρ²)` minus the cost at δ = 0, i.e. `½‖Rδ + c‖² − ½‖c‖²`.
    pub fn model_change(&self, delta: &[f64]) -> f64 {
        let n = self.c.len();
        let mut s = 0.0;
        for i in 0..n {
            let mut v = self.c[i];
            for (j, d) in delta.iter().enumerate().skip(i) {
                v += self.r[(i, j)] * d;
            }
            s += v * v - self.c[i] * self.c[i];
        }
        0.5 * s
    }
}

/// Streams rows into a [`Linearization`]. Columns are multiplied by `scale` on entry
/// (physical → scaled parameters).
pub struct Accumulator {
    n: usize,
    mode: Reduction,
    scale: Vec<f64>,
    /// QR: `(n+1+BLOCK) × (n+1)` stack; Gram: `BLOCK × (n+1)` block.
    work: Mat<f64>,
    /// Gram matrix `(n+1) × (n+1)` (Gram mode).
    gram: Mat<f64>,
    /// Householder coefficients (QR mode).
    house: Mat<f64>,
    buf: MemBuffer,
    fill: usize,
    sum_sq: f64,
    rows: usize,
    col_sq: Vec<f64>,
    finite: bool,
}

impl std::fmt::Debug for Accumulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Accumulator")
            .field("n", &self.n)
            .field("mode", &self.mode)
            .field("rows", &self.rows)
            .finish()
    }
}

impl Accumulator {
    /// A new accumulator for `scale.len()` parameters.
    pub fn new(scale: &[f64], mode: Reduction) -> Self {
        let n = scale.len();
        let w = n + 1;
        let (work, house, buf) = match mode {
            Reduction::Qr => {
                let rows = w + BLOCK_ROWS;
                let bs = recommended_block_size::<f64>(rows, w).max(1);
                let req = qr_in_place_scratch::<f64>(rows, w, bs, Par::Seq, Default::default());
                (Mat::zeros(rows, w), Mat::zeros(bs, w), MemBuffer::new(req))
            }
            Reduction::Gram => (
                Mat::zeros(BLOCK_ROWS, w),
                Mat::zeros(1, 1),
                MemBuffer::new(faer::dyn_stack::StackReq::empty()),
            ),
        };
        Self {
            n,
            mode,
            scale: scale.to_vec(),
            work,
            gram: Mat::zeros(w, w),
            house,
            buf,
            fill: 0,
            sum_sq: 0.0,
            rows: 0,
            col_sq: vec![0.0; n],
            finite: true,
        }
    }

    /// Clears the accumulated rows (keeps the workspaces).
    pub fn reset(&mut self) {
        self.work.as_mut().fill(0.0);
        self.gram.as_mut().fill(0.0);
        self.fill = 0;
        self.sum_sq = 0.0;
        self.rows = 0;
        self.col_sq.iter_mut().for_each(|v| *v = 0.0);
        self.finite = true;
    }

    fn offset(&self) -> usize {
        match self.mode {
            Reduction::Qr => self.n + 1,
            Reduction::Gram => 0,
        }
    }

    fn reduce_block(&mut self) {
        if self.fill == 0 {
            return;
        }
        let w = self.n + 1;
        match self.mode {
            Reduction::Qr => {
                let rows = w + self.fill;
                {
                    let a = self.work.as_mut().subrows_mut(0, rows);
                    let bs = recommended_block_size::<f64>(rows, w)
                        .max(1)
                        .min(self.house.nrows());
                    let house = self.house.as_mut().subrows_mut(0, bs);
                    qr_in_place(
                        a,
                        house,
                        Par::Seq,
                        MemStack::new(&mut self.buf),
                        Default::default(),
                    );
                }
                // Keep the upper triangle in the top rows, clear everything else.
                for j in 0..w {
                    for i in (j + 1)..rows {
                        self.work[(i, j)] = 0.0;
                    }
                }
            }
            Reduction::Gram => {
                let blk = self.work.as_ref().subrows(0, self.fill);
                faer::linalg::matmul::matmul(
                    self.gram.as_mut(),
                    Accum::Add,
                    blk.transpose(),
                    blk,
                    1.0,
                    Par::Seq,
                );
            }
        }
        self.fill = 0;
    }

    /// True while every value pushed since the last reset was finite.
    pub fn all_finite(&self) -> bool {
        self.finite && self.sum_sq.is_finite()
    }

    /// Finishes the reduction. Fails with [`IdentError::ModelFailure`] when a value was not
    /// finite, or (Gram mode) when the normal matrix is not numerically positive definite.
    pub fn finish(&mut self) -> Result<Linearization, IdentError> {
        self.reduce_block();
        if !self.finite || !self.sum_sq.is_finite() {
            return Err(IdentError::ModelFailure(
                "non-finite residual or Jacobian".into(),
            ));
        }
        let n = self.n;
        let w = n + 1;
        let mut r = Mat::zeros(n, n);
        let mut c = vec![0.0; n];
        match self.mode {
            Reduction::Qr => {
                for j in 0..n {
                    for i in 0..=j {
                        r[(i, j)] = self.work[(i, j)];
                    }
                }
                for (i, ci) in c.iter_mut().enumerate() {
                    *ci = self.work[(i, n)];
                }
            }
            Reduction::Gram => {
                // Cholesky of the J-block only: G = RᵀR, c = R⁻ᵀ Jᵀr.
                let g = self.gram.as_ref().submatrix(0, 0, n, n).to_owned();
                let llt = g.llt(faer::Side::Lower).map_err(|_| {
                    IdentError::ModelFailure("normal matrix not positive definite".into())
                })?;
                let l = llt.L();
                for j in 0..n {
                    for i in 0..=j {
                        r[(i, j)] = l[(j, i)];
                    }
                }
                // Forward substitution L c = Jᵀ r.
                for i in 0..n {
                    let mut v = self.gram[(i, n)];
                    for (k, ck) in c.iter().enumerate().take(i) {
                        v -= l[(i, k)] * ck;
                    }
                    c[i] = v / l[(i, i)];
                }
                let _ = w;
            }
        }
        Ok(Linearization {
            r,
            c,
            sum_sq: self.sum_sq,
            rows: self.rows,
            col_norms: self.col_sq.iter().map(|v| v.sqrt()).collect(),
        })
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    dot4(a, [b, b, b, b])[0]
}

/// The four dot products `a · b_q` (equal lengths), vectorised for the CPU at run time.
fn dot4(a: &[f64], b: [&[f64]; 4]) -> [f64; 4] {
    match Isa::detect() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only detected on CPUs with AVX-512F, AVX2 and FMA.
        Isa::Avx512 => unsafe { dot4_avx512(a, b) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only detected on CPUs with AVX2 and FMA.
        Isa::Avx2 => unsafe { dot4_avx2(a, b) },
        _ => dot4_k::<false, 4>(a, b),
    }
}

/// # Safety
/// The CPU must support AVX-512F, AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn dot4_avx512(a: &[f64], b: [&[f64]; 4]) -> [f64; 4] {
    dot4_k::<true, 16>(a, b)
}

/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot4_avx2(a: &[f64], b: [&[f64]; 4]) -> [f64; 4] {
    dot4_k::<true, 8>(a, b)
}

/// `L` lanes per dot product: lane `l` accumulates the products `i ≡ l (mod L)` in order, the
/// lanes are summed in order, then the remainder. Chunked through arrays so that the lanes
/// compile to SIMD vectors (slice indexing left them scalar).
#[inline(always)]
fn dot4_k<const FMA: bool, const L: usize>(a: &[f64], b: [&[f64]; 4]) -> [f64; 4] {
    let m = b.iter().map(|x| x.len()).min().unwrap_or(0).min(a.len());
    let (a, b) = (&a[..m], b.map(|x| &x[..m]));
    let mut acc = [[0.0f64; L]; 4];
    let lanes = |x: &[f64]| -> [f64; L] { std::array::from_fn(|l| x[l]) };
    let [b0, b1, b2, b3] = b.map(|x| x.chunks_exact(L));
    for ((((x, y0), y1), y2), y3) in a.chunks_exact(L).zip(b0).zip(b1).zip(b2).zip(b3) {
        let x = lanes(x);
        for (q, y) in [y0, y1, y2, y3].into_iter().enumerate() {
            let y = lanes(y);
            for l in 0..L {
                acc[q][l] = madd::<FMA>(x[l], y[l], acc[q][l]);
            }
        }
    }
    let tail = m - m % L;
    std::array::from_fn(|q| {
        let mut s = 0.0;
        for v in acc[q] {
            s += v;
        }
        for k in tail..m {
            s += a[k] * b[q][k];
        }
        s
    })
}

impl JacobianSink for Accumulator {
    fn push_columns(&mut self, r: &[f64], cols: &[&[f64]], weight: f64) {
        let n = self.n;
        if self.mode == Reduction::Qr || cols.len() != n || cols.iter().any(|c| c.len() != r.len())
        {
            // Row-wise path (Householder QR, or malformed input flagged there).
            let mut rows = vec![0.0; 128 * cols.len().max(1)];
            let nc = cols.len();
            let mut k0 = 0;
            while k0 < r.len() {
                let m = 128.min(r.len() - k0);
                for (j, c) in cols.iter().enumerate() {
                    for i in 0..m {
                        rows[i * nc + j] = weight * c.get(k0 + i).copied().unwrap_or(f64::NAN);
                    }
                }
                self.push(&r[k0..k0 + m], &rows[..m * nc]);
                k0 += m;
            }
            return;
        }
        // Normal equations from contiguous columns, four dot products per pass over column i
        // (the residual is column n).
        let w = weight;
        let col = |j: usize| if j < n { cols[j] } else { r };
        for (i, ci) in cols.iter().enumerate() {
            let si = self.scale[i] * w;
            let mut j = i;
            while j <= n {
                let js: [usize; 4] = std::array::from_fn(|q| (j + q).min(n));
                let d = dot4(ci, js.map(col));
                for (q, &jq) in js.iter().enumerate() {
                    if jq != j + q {
                        continue;
                    }
                    if jq == n {
                        let g = si * d[q];
                        self.gram[(i, n)] += g;
                        self.gram[(n, i)] += g;
                    } else {
                        let v = si * self.scale[jq] * w * d[q];
                        self.gram[(i, jq)] += v;
                        if jq != i {
                            self.gram[(jq, i)] += v;
                        } else {
                            self.col_sq[i] += v;
                        }
                    }
                }
                j += 4;
            }
        }
        let rr = dot(r, r);
        self.gram[(n, n)] += rr;
        self.sum_sq += rr;
        self.rows += r.len();
        if !rr.is_finite() || (0..n).any(|i| !self.gram[(i, i)].is_finite()) {
            self.finite = false;
        }
    }

    fn push(&mut self, r: &[f64], jac: &[f64]) {
        let n = self.n;
        let off = self.offset();
        for (i, &ri) in r.iter().enumerate() {
            if self.fill == BLOCK_ROWS {
                self.reduce_block();
            }
            let row = off + self.fill;
            let jrow = jac.get(i * n..(i + 1) * n).unwrap_or(&[]);
            if jrow.len() != n || !ri.is_finite() {
                self.finite = false;
                continue;
            }
            for (j, (&v, &s)) in jrow.iter().zip(&self.scale).enumerate() {
                let vs = v * s;
                if !vs.is_finite() {
                    self.finite = false;
                }
                self.work[(row, j)] = vs;
                self.col_sq[j] += vs * vs;
            }
            self.work[(row, n)] = ri;
            self.sum_sq += ri * ri;
            self.rows += 1;
            self.fill += 1;
        }
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use faer::prelude::SolveLstsq;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Both reductions reproduce the least-squares solution, residual norm and gradient of a
    /// dense random problem solved independently by the normal equations in faer.
    #[test]
    fn reductions_match_dense_least_squares() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (m, n) = (1000, 5);
        let jac: Vec<f64> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let r: Vec<f64> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let scale = vec![1.0, 2.0, 0.5, 3.0, 1.5];
        // Reference: minimise ‖r + J diag(s) δ‖ by faer's QR least squares.
        let a = Mat::from_fn(m, n, |i, j| jac[i * n + j] * scale[j]);
        let b = Mat::from_fn(m, 1, |i, _| -r[i]);
        let x_ref = a.qr().solve_lstsq(&b);
        for mode in [Reduction::Qr, Reduction::Gram] {
            let mut acc = Accumulator::new(&scale, mode);
            // push in uneven chunks
            let mut i = 0;
            for chunk in [1usize, 300, 7, 500, 192] {
                acc.push(&r[i..i + chunk], &jac[i * n..(i + chunk) * n]);
                i += chunk;
            }
            assert_eq!(i, m);
            let lin = acc.finish().unwrap();
            // Solve R δ = -c.
            let mut d = vec![0.0; n];
            for k in (0..n).rev() {
                let mut v = -lin.c[k];
                for j in k + 1..n {
                    v -= lin.r[(k, j)] * d[j];
                }
                d[k] = v / lin.r[(k, k)];
            }
            for k in 0..n {
                assert!((d[k] - x_ref[(k, 0)]).abs() < 1e-10, "{mode:?} {k}");
            }
            // predicted change equals the actual change of the quadratic model
            let full: f64 = (0..m)
                .map(|i| {
                    let v: f64 = r[i] + (0..n).map(|j| a[(i, j)] * d[j]).sum::<f64>();
                    v * v
                })
                .sum();
            let pred = lin.model_change(&d);
            assert!((0.5 * full - lin.cost() - pred).abs() < 1e-8 * lin.cost());
        }
    }

    /// The column-wise Gram path gives the same R (up to row signs), c and cost as the
    /// row-wise Householder path.
    #[test]
    fn column_push_matches_row_push() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (m, n) = (700, 4);
        let cols: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..m).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let r: Vec<f64> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let scale = [1.0, 3.0, 0.2, 2.0];
        let refs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let mut gram = Accumulator::new(&scale, Reduction::Gram);
        gram.push_columns(
            &r[..300],
            &refs.iter().map(|c| &c[..300]).collect::<Vec<_>>(),
            0.5,
        );
        gram.push_columns(
            &r[300..],
            &refs.iter().map(|c| &c[300..]).collect::<Vec<_>>(),
            0.5,
        );
        let mut qr = Accumulator::new(&scale, Reduction::Qr);
        qr.push_columns(&r, &refs, 0.5);
        let (a, b) = (gram.finish().unwrap(), qr.finish().unwrap());
        assert_eq!(a.rows, m);
        assert!((a.sum_sq - b.sum_sq).abs() < 1e-12 * b.sum_sq);
        for i in 0..n {
            let sign = (a.r[(i, i)] * b.r[(i, i)]).signum();
            assert!((a.c[i] - sign * b.c[i]).abs() < 1e-10);
            for j in i..n {
                assert!((a.r[(i, j)] - sign * b.r[(i, j)]).abs() < 1e-10);
            }
            assert!((a.col_norms[i] - b.col_norms[i]).abs() < 1e-10);
        }
    }
}
