//! Real modal (block-diagonal) form of the rig-mode model's discrete state transition.
//!
//! The sensitivity recursions `s[k+1] = Φ s[k] + f[k]` all share `Φ = e^{Ah}`. In the basis
//! of the real and imaginary parts of the eigenvectors of `A` (the body's three modes),
//! `T⁻¹ Φ T` is block diagonal with three 2 × 2 blocks — `[[α, β], [−β, α]]` for an
//! oscillatory mode with `e^{λh} = α + iβ`, `diag(e^{λ₁h}, e^{λ₂h})` for an overdamped one —
//! so each step costs 12 multiply-adds with a dependency chain of two, instead of a dense
//! 6 × 6 product. The basis is exact to rounding: it is accepted only when `T` is well
//! conditioned and `T⁻¹ Φ T` is block diagonal to 1e-10 of its largest entry; otherwise
//! (repeated or defective eigenvalues, e.g. a degree of freedom no corner stiffens) the
//! callers fall back to the dense recursion.
//!
//! Eigenvectors come from the quadratic eigenvalue problem `(λ² M + λ C + K) φ = 0`: for
//! each eigenvalue λ of A, φ is the null vector of the 3 × 3 complex matrix (the largest
//! cross product of two of its rows), and `v = (φ, λ φ)`.

use nalgebra::{Complex, Matrix6};

use super::model::RigModel;

/// A real block-diagonalisation `T⁻¹ Φ T = diag(B₀, B₁, B₂)`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ModalForm {
    /// `T` (row-major): column j is the j-th real basis vector.
    pub t: [[f64; 6]; 6],
    /// `T⁻¹` (row-major).
    pub tinv: [[f64; 6]; 6],
    /// The 2 × 2 blocks of `T⁻¹ Φ T`, row-major `(b00, b01, b10, b11)`.
    pub blocks: [[f64; 4]; 3],
}

type C64 = Complex<f64>;

/// Null vector of the (numerically) singular complex 3 × 3 matrix `q`.
fn null_vector(q: &[[C64; 3]; 3]) -> [C64; 3] {
    let cross = |a: &[C64; 3], b: &[C64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let cands = [
        cross(&q[0], &q[1]),
        cross(&q[0], &q[2]),
        cross(&q[1], &q[2]),
    ];
    let norm = |v: &[C64; 3]| v.iter().map(|c| c.norm_sqr()).sum::<f64>();
    let mut best = cands[0];
    for c in &cands[1..] {
        if norm(c) > norm(&best) {
            best = *c;
        }
    }
    let s = norm(&best).sqrt();
    if s > 0.0 {
        best.map(|c| c / s)
    } else {
        best
    }
}

/// The modal form of the model at sample interval `h` with transition matrix `phi`
/// (row-major), or `None` when it is not accurately available (see the module docs).
pub(crate) fn modal_form(
    model: &RigModel,
    a: &Matrix6<f64>,
    phi: &Matrix6<f64>,
) -> Option<ModalForm> {
    if model.active.iter().any(|&x| !x) {
        return None;
    }
    let eig = a.complex_eigenvalues();
    let scale = eig.iter().map(|l| l.norm()).fold(0.0, f64::max);
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let tol = 1e-9 * scale;
    let mut complex: Vec<C64> = eig.iter().copied().filter(|l| l.im > tol).collect();
    let mut real: Vec<f64> = eig
        .iter()
        .filter(|l| l.im.abs() <= tol)
        .map(|l| l.re)
        .collect();
    if complex.len() * 2 + real.len() != 6 {
        return None;
    }
    complex.sort_by(|x, y| x.im.total_cmp(&y.im));
    real.sort_by(f64::total_cmp);
    // Basis vectors, two per block.
    let m = model.mass;
    let vector = |l: C64| -> [C64; 6] {
        let q: [[C64; 3]; 3] = std::array::from_fn(|r| {
            std::array::from_fn(|c| {
                let mm = if r == c { m[r] } else { 0.0 };
                l * l * mm + l * model.c[(r, c)] + C64::new(model.k[(r, c)], 0.0)
            })
        });
        let phi = null_vector(&q);
        [phi[0], phi[1], phi[2], l * phi[0], l * phi[1], l * phi[2]]
    };
    let mut cols: Vec<[f64; 6]> = Vec::with_capacity(6);
    for &l in &complex {
        let v = vector(l);
        cols.push(v.map(|c| c.re));
        cols.push(v.map(|c| c.im));
    }
    for &l in &real {
        cols.push(vector(C64::new(l, 0.0)).map(|c| c.re));
    }
    let mut t = Matrix6::zeros();
    for (j, col) in cols.iter().enumerate() {
        let norm = col.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        for r in 0..6 {
            t[(r, j)] = col[r] / norm;
        }
    }
    let tinv = t.try_inverse()?;
    let cond = t.norm() * tinv.norm();
    if cond.is_nan() || cond >= 1e8 {
        return None;
    }
    let pt = tinv * phi * t;
    let big = pt.amax();
    let mut blocks = [[0.0; 4]; 3];
    for r in 0..6 {
        for c in 0..6 {
            if r / 2 == c / 2 {
                blocks[r / 2][(r % 2) * 2 + c % 2] = pt[(r, c)];
            } else if pt[(r, c)].is_nan() || pt[(r, c)].abs() > 1e-10 * big {
                return None;
            }
        }
    }
    Some(ModalForm {
        t: std::array::from_fn(|r| std::array::from_fn(|c| t[(r, c)])),
        tinv: std::array::from_fn(|r| std::array::from_fn(|c| tinv[(r, c)])),
        blocks,
    })
}
