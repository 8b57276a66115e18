//! The kinks of the non-linear corner laws within a fixed step.
//!
//! The non-linear integrator of the rig-mode model ([`super::nonlinear`]) takes each
//! corner's non-linear force `f_i` linear in time over a step, on top of an exact
//! discretisation of `ẋ = A x + … + Σ b_i f_i`. Two parts of the corner law are kinked,
//! `a · max(0, σ(t))`:
//!
//! | part | a | switch σ |
//! |---|---|---|
//! | bump stop | `k_b` (N/m) | `−δ − d_b` (m, penetration) |
//! | rebound damper | `−(c_r − c)` (N s/m) | `δ̇` (m/s) |
//!
//! A step across which σ changes sign is not linear in time. With σ linear over the step it
//! crosses zero at `t* = h σ_k / (σ_k − σ_{k+1})`, and the term minus its linear interpolation
//! is the hinge `a |s| w(τ)`, `s = (σ_{k+1} − σ_k)/h`, `w(τ) = (τ − t*)₊ − (h − t*) τ / h`
//! (zero at both ends of the step). Its effect on the state at the step's end, with
//! `L = h − t* = λ h`, is exactly
//!
//! ```text
//!   Δx = a |s| ∫₀ʰ e^{A(h−τ)} b_i w(τ) dτ
//!      = a |s| Σ_m A^m b_i h^{m+2} (λ^{m+2} − λ) / (m + 2)!
//! ```
//!
//! (`∫₀ᴸ e^{Aσ}(L − σ) dσ = Σ A^m L^{m+2}/(m+2)!`), summed by Horner's rule in λ from vectors
//! `A^m b_i h^{m+2}/(m+2)!` prepared once. The correction vanishes as the crossing nears
//! either end of the step, so a kink moving across a sample changes the solution
//! continuously. Without it the error of a kink's step depends on where in the step the kink
//! falls: first order there, not falling steadily as the rate rises, and making the
//! parameter derivatives of a response wander (the measurements are in
//! [`super::nonlinear`]'s docs). With it the remaining error of the crossing (σ is linear only
//! to O(h²)) is of a higher order, and the step is second order throughout.
//!
//! The series needs ‖A h‖₁ of order one. The rig plant ([`crate::rig::plant`]) integrates
//! the same corner law by the same scheme, but its A holds the actuators' oil columns
//! (‖A h‖₁ of order 10⁷ at 500 Hz), so it would need the exact `φ₂(A L)` at every kink
//! instead; it keeps the uncorrected step.

use nalgebra::DMatrix;

use super::file::Corner;

/// Largest ‖A h‖₁ for which [`KinkCorrection`] sums its series (above it the step keeps the
/// plain linear-in-time force; a record that coarse is refined by
/// [`super::nonlinear::simulate_resolved`]).
pub(crate) const KINK_SERIES_LIMIT: f64 = 6.0;

/// Most terms of [`KinkCorrection`]'s series (enough at [`KINK_SERIES_LIMIT`]).
const KINK_SERIES_TERMS: usize = 48;

/// The kink corrections of one step length for a set of corners (module docs).
#[derive(Debug, Clone)]
pub(crate) struct KinkCorrection {
    corners: Vec<CornerKinks>,
    /// The state's dimension.
    dim: usize,
    /// The step, s.
    h: f64,
}

#[derive(Debug, Clone)]
struct CornerKinks {
    /// `(k_b, d_b)` of an active bump stop.
    stop: Option<(f64, f64)>,
    /// `a = −(c_r − c)` of an asymmetric damper.
    damper: Option<f64>,
    /// `A^m b_i h^{m+2}/(m+2)!`, `dim` values per term, lowest m first.
    series: Vec<f64>,
    /// The terms' sum.
    sum: Vec<f64>,
}

impl KinkCorrection {
    /// The correction for steps of `h` (s) of `ẋ = A x + Σ b_i f_i + …`, `columns` the `b_i`
    /// (state × corners), or `None` when no corner has a kink (no bump stop with a rate,
    /// rebound rate equal to bump) or when ‖A h‖₁ exceeds [`KINK_SERIES_LIMIT`].
    pub(crate) fn new(
        a: &DMatrix<f64>,
        columns: &DMatrix<f64>,
        h: f64,
        corners: &[Corner],
    ) -> Option<Self> {
        let stop = |c: &Corner| match (c.bumpstop_rate, c.bumpstop_clearance) {
            (Some(kb), Some(db)) if kb != 0.0 => Some((kb, db)),
            _ => None,
        };
        let damper = |c: &Corner| {
            c.damper_rebound
                .filter(|&cr| cr != c.damper)
                .map(|cr| -(cr - c.damper))
        };
        if corners
            .iter()
            .all(|c| stop(c).is_none() && damper(c).is_none())
        {
            return None;
        }
        let ah = a * h;
        let norm1 = super::model::norm1(&ah);
        if norm1.is_nan() || norm1 > KINK_SERIES_LIMIT {
            return None;
        }
        // T_m = A^m B h^{m+2} / (m+2)!, until negligible.
        let first = columns * (h * h / 2.0);
        let floor = 1e-18 * first.amax();
        let mut terms = vec![first];
        for m in 1..KINK_SERIES_TERMS {
            let next = &ah * &terms[m - 1] / (m + 2) as f64;
            let small = next.amax() <= floor;
            terms.push(next);
            if small {
                break;
            }
        }
        let dim = a.nrows();
        let corners = corners
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let series: Vec<f64> = terms
                    .iter()
                    .flat_map(|t| t.column(i).iter().copied().collect::<Vec<_>>())
                    .collect();
                let sum = (0..dim)
                    .map(|r| terms.iter().map(|t| t[(r, i)]).sum())
                    .collect();
                CornerKinks {
                    stop: stop(c),
                    damper: damper(c),
                    series,
                    sum,
                }
            })
            .collect();
        Some(Self { corners, dim, h })
    }

    /// Adds to `out` (the state's dimension) the correction of a step whose corners have the
    /// extensions and rates `(δ_i, δ̇_i)` `start` at its start and `end` at (an estimate of)
    /// its end.
    pub(crate) fn add(&self, start: &[(f64, f64)], end: &[(f64, f64)], out: &mut [f64]) {
        for ((ck, &(d0, r0)), &(d1, r1)) in self.corners.iter().zip(start).zip(end) {
            if let Some((kb, db)) = ck.stop {
                self.hinge(ck, kb, -d0 - db, -d1 - db, out);
            }
            if let Some(a) = ck.damper {
                self.hinge(ck, a, r0, r1, out);
            }
        }
    }

    /// Adds the hinge of `a · max(0, σ)` when σ changes sign between `s0` and `s1`.
    fn hinge(&self, ck: &CornerKinks, a: f64, s0: f64, s1: f64, out: &mut [f64]) {
        if (s0 > 0.0) == (s1 > 0.0) {
            return;
        }
        // λ = L / h = σ₁ / (σ₁ − σ₀) ∈ [0, 1].
        let lambda = (s1 / (s1 - s0)).clamp(0.0, 1.0);
        let coef = a * (s1 - s0).abs() / self.h;
        let l2 = lambda * lambda;
        for (r, o) in out.iter_mut().enumerate().take(self.dim) {
            let mut horner = 0.0;
            for v in ck.series.chunks_exact(self.dim).rev() {
                horner = horner * lambda + v[r];
            }
            *o += coef * (l2 * horner - lambda * ck.sum[r]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::model::RigModel;
    use crate::vehicle::Vehicle;
    use std::path::Path;

    fn m151() -> Vehicle {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        Vehicle::from_toml(&text, &path).unwrap()
    }

    /// A bump stop of 2e5 N/m that engages after 10 mm of compression.
    fn bump_stop(c: &mut Corner) {
        c.bumpstop_rate = Some(2.0e5);
        c.bumpstop_clearance = Some(0.01);
    }

    /// A and the columns `[0; M⁻¹] g_i` of the rig-mode model of `v`.
    fn model(v: &Vehicle) -> (DMatrix<f64>, DMatrix<f64>) {
        let m = RigModel::new(v);
        let (a, _, _) = m.state_space();
        (a, m.force_columns())
    }

    /// The series equals the integral it stands for, `a |s| ∫₀ʰ e^{A(h−τ)} b_i w(τ) dτ` with
    /// the hinge `w(τ) = (τ − t*)₊ − (h − t*) τ / h`, evaluated independently: composite
    /// Gauss–Legendre quadrature (5 points on each of 64 panels, split at t*) of nalgebra's
    /// matrix exponential. Checked for a bump stop entering and a damper leaving its rebound
    /// range at several crossing times, at a step where ‖A h‖₁ is small (500 Hz) and one near
    /// the series' limit. Measured 4e-15 relative; bound 1e-10.
    #[test]
    fn series_matches_quadrature_of_the_hinge() {
        let mut f = m151().file().clone();
        bump_stop(&mut f.corners[1]);
        f.corners[2].damper_rebound = Some(1.7 * f.corners[2].damper);
        let v = Vehicle::new(f, Path::new("kinks.toml")).unwrap();
        let (a, cols) = model(&v);
        let norm1 = crate::vehicle::model::norm1(&a);
        let nodes = [
            (0.0, 128.0 / 225.0),
            (-0.538_469_310_105_683, 0.478_628_670_499_366_5),
            (0.538_469_310_105_683, 0.478_628_670_499_366_5),
            (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
            (0.906_179_845_938_664, 0.236_926_885_056_189_1),
        ];
        for h in [0.002, 0.9 * KINK_SERIES_LIMIT / norm1] {
            let kc = KinkCorrection::new(&a, &cols, h, v.corners()).unwrap();
            let damper = -0.7 * v.corners()[2].damper;
            for (corner, a_coef) in [(1usize, 2.0e5), (2, damper)] {
                let ck = &kc.corners[corner];
                let b = cols.column(corner).into_owned();
                for theta in [0.03, 0.25, 0.5, 0.81, 0.999] {
                    // σ rising through zero at θ (the damper: falling).
                    let (s0, s1) = if corner == 1 {
                        (-theta, 1.0 - theta)
                    } else {
                        (theta, theta - 1.0)
                    };
                    let mut got = vec![0.0; 6];
                    kc.hinge(ck, a_coef, s0, s1, &mut got);
                    let t_star = theta * h;
                    let w = |tau: f64| (tau - t_star).max(0.0) - (h - t_star) * tau / h;
                    let mut want = nalgebra::DVector::zeros(6);
                    for (lo, hi) in [(0.0, t_star), (t_star, h)] {
                        let panels = 64;
                        let ph = (hi - lo) / panels as f64;
                        for p in 0..panels {
                            let mid = lo + (p as f64 + 0.5) * ph;
                            for (x, wt) in nodes {
                                let tau = mid + 0.5 * ph * x;
                                let e = (&a * (h - tau)).exp();
                                want += (&e * &b) * (w(tau) * wt * 0.5 * ph);
                            }
                        }
                    }
                    want *= a_coef * ((s1 - s0) / h).abs();
                    let scale = want.amax();
                    assert!(scale > 0.0);
                    for r in 0..6 {
                        let e = (got[r] - want[r]).abs() / scale;
                        assert!(e < 1e-10, "h {h} θ {theta} corner {corner} row {r}: {e:e}");
                    }
                }
            }
        }
    }

    /// No switch crossed (σ keeps its sign, zero counting as not engaged): no correction.
    /// A vehicle without bump stops or asymmetric dampers needs none, nor a step whose ‖A h‖₁
    /// is beyond the series' limit.
    #[test]
    fn no_crossing_no_correction() {
        let lin = m151();
        let mut f = lin.file().clone();
        bump_stop(&mut f.corners[0]);
        let v = Vehicle::new(f, Path::new("stop.toml")).unwrap();
        let (a, cols) = model(&v);
        let kc = KinkCorrection::new(&a, &cols, 0.002, v.corners()).unwrap();
        for (s0, s1) in [(0.1, 0.2), (-0.1, -0.3), (0.0, -0.1), (-0.2, 0.0)] {
            let mut out = vec![0.0; 6];
            kc.hinge(&kc.corners[0], 2.0e5, s0, s1, &mut out);
            assert_eq!(out, vec![0.0; 6], "{s0} → {s1}");
        }
        assert!(KinkCorrection::new(&a, &cols, 0.002, lin.corners()).is_none());
        assert!(KinkCorrection::new(&a, &cols, 10.0, v.corners()).is_none());
    }
}
