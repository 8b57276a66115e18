//! Time-vectorised kernels of the rig-mode simulation.
//!
//! Everything in a simulation that does not carry a state from one sample to the next — the
//! interval forcing of the state update (inputs and their slopes), the accelerations, the
//! output channels, the sensitivity forcing and output sensitivities — is a small matrix
//! times a set of signals ("rows", each contiguous in time). These kernels evaluate such
//! products for `W · L` consecutive samples at a time, so that the multiply-adds run on full
//! SIMD vectors (`L = 16` with AVX-512, `8` with AVX2, `4` otherwise) with `R · W`
//! independent accumulators (`W > 1` for products with few rows, so that enough
//! multiply-adds are in flight), and only the short recursions themselves remain serial.
//!
//! Every output element is accumulated in the same order (row `j = 0, 1, …`, from zero) for
//! every `L` and `W`, so a result does not depend on the instruction set's vector width or
//! on how a record falls into chunks.

/// Which instruction set the kernels run with (detected once per call at run time).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    /// Plain multiply and add (no fused multiply–add).
    Plain,
    /// AVX2 + FMA, 256-bit vectors.
    Avx2,
    /// AVX-512F + FMA, 512-bit vectors (same arithmetic as [`Isa::Avx2`]).
    Avx512,
}

impl Isa {
    /// The best instruction set of this CPU. FMA is used exactly when
    /// [`super::model::fma_available`] says so, so every path rounds the same way.
    #[inline]
    pub(crate) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if super::model::fma_available() {
                if std::arch::is_x86_feature_detected!("avx512f") {
                    return Self::Avx512;
                }
                return Self::Avx2;
            }
        }
        Self::Plain
    }
}

/// `a b + c`, fused when `FMA`.
#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `out[r·stride + off + i] = Σ_j m[j·R + r] · rows[j][i]` for `r < R`, `i < cnt`
/// (`m` column-major R × K, K = `rows.len()`), accumulated over `j` in order from zero,
/// `W` tiles of `L` samples at a time (see [`gemm_at`]). Every row must hold at least `cnt`
/// values.
#[inline(always)]
pub(crate) fn gemm<const FMA: bool, const R: usize, const L: usize, const W: usize>(
    m: &[f64],
    rows: &[&[f64]],
    out: &mut [f64],
    stride: usize,
    off: usize,
    cnt: usize,
) {
    let offs: [usize; R] = std::array::from_fn(|r| r * stride + off);
    gemm_at::<FMA, R, L, W>(m, rows, out, &offs, cnt);
}

/// [`gemm`] with output row `r` at `out[offs[r]..]`: `out[offs[r] + i] = Σ_j m[j·R + r] ·
/// rows[j][i]`. `R · W` vectors of `L` lanes accumulate in registers: with few rows, `W > 1`
/// keeps enough independent multiply-adds in flight to hide their latency (the arithmetic
/// of each output is the same for every `L` and `W`).
#[inline(always)]
pub(crate) fn gemm_at<const FMA: bool, const R: usize, const L: usize, const W: usize>(
    m: &[f64],
    rows: &[&[f64]],
    out: &mut [f64],
    offs: &[usize; R],
    cnt: usize,
) {
    let mt = &m[..rows.len() * R];
    let done = tiles::<FMA, R, L, W>(mt, rows, out, offs, 0, cnt);
    let done = if W > 1 {
        tiles::<FMA, R, L, 1>(mt, rows, out, offs, done, cnt)
    } else {
        done
    };
    for ii in done..cnt {
        let mut a = [0.0; R];
        for (row, c) in rows.iter().zip(mt.chunks_exact(R)) {
            for r in 0..R {
                a[r] = madd::<FMA>(c[r], row[ii], a[r]);
            }
        }
        for (v, &o) in a.iter().zip(offs) {
            out[o + ii] = *v;
        }
    }
}

/// The whole tiles of `W·L` samples of [`gemm_at`] from `start`; returns where they end.
#[inline(always)]
fn tiles<const FMA: bool, const R: usize, const L: usize, const W: usize>(
    mt: &[f64],
    rows: &[&[f64]],
    out: &mut [f64],
    offs: &[usize; R],
    start: usize,
    cnt: usize,
) -> usize {
    let step = L * W;
    let mut i = start;
    while i + step <= cnt {
        let mut acc = [[[0.0f64; L]; W]; R];
        for (row, c) in rows.iter().zip(mt.chunks_exact(R)) {
            let d = match row.get(i..i + step) {
                Some(d) => d,
                None => unreachable_len(),
            };
            for r in 0..R {
                for w in 0..W {
                    for l in 0..L {
                        acc[r][w][l] = madd::<FMA>(c[r], d[w * L + l], acc[r][w][l]);
                    }
                }
            }
        }
        for (a, &o) in acc.iter().zip(offs) {
            for (w, aw) in a.iter().enumerate() {
                let at = o + i + w * L;
                out[at..at + L].copy_from_slice(aw);
            }
        }
        i += step;
    }
    i
}

#[cold]
#[inline(never)]
fn unreachable_len() -> ! {
    unreachable!("every row holds at least `cnt` values")
}

/// A short list of signal rows (no allocation up to 64 rows).
pub(crate) struct Rows<'a> {
    fixed: [&'a [f64]; 64],
    extra: Vec<&'a [f64]>,
    len: usize,
}

impl<'a> Rows<'a> {
    /// An empty list.
    #[inline]
    pub(crate) fn new() -> Self {
        Self {
            fixed: [&[]; 64],
            extra: Vec::new(),
            len: 0,
        }
    }
    /// Appends a row.
    #[inline]
    pub(crate) fn push(&mut self, row: &'a [f64]) {
        if self.len < 64 {
            self.fixed[self.len] = row;
        } else {
            if self.extra.is_empty() {
                self.extra.extend_from_slice(&self.fixed);
            }
            self.extra.push(row);
        }
        self.len += 1;
    }
    /// The rows.
    #[inline]
    pub(crate) fn as_slice(&self) -> &[&'a [f64]] {
        if self.len <= 64 {
            &self.fixed[..self.len]
        } else {
            &self.extra
        }
    }
}
