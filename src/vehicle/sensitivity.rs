//! Forward parameter sensitivities of the rig-mode model, exactly discretised.
//!
//! For a parameter p (or a group of parameters moving together) the sensitivity
//! `s_p = ∂x/∂p` of the state obeys
//!
//! ```text
//!   ṡ_p = A s_p + A_p x + B_p u + E_p u̇,      s_p(0) = (∂q₀/∂p, 0),
//!   ∂q₀/∂p = K⁻¹ (∂B_k u[0] − ∂K q₀)           (from K q₀ = B_k u[0]),
//! ```
//!
//! with `A_p = ∂A/∂p` etc. in closed form (below). The augmented system `(x, s_p)` is
//! block lower-triangular, `[A 0; A_p A]`, and is driven by the generalised forces
//! `(F, ∂F) = (B_k u + B_c u̇, ∂B_k u + ∂B_c u̇)`; it is discretised exactly with the same
//! cubic reconstruction as the model (Van Loan, size 12 + 24), which gives
//! `s[k+1] = Φ s[k] + Φ_p x[k] + Σ W_p,tap u[k+o]` — so the sensitivities are the exact
//! derivatives of the discrete simulation, not finite differences. Output sensitivities:
//! `∂(sᵀq)/∂p = sᵀ s_q + ∂sᵀ q` and `∂(sᵀq̈)/∂p = sᵀ(A_low s_p + A_p,low x + B_p,low u +
//! E_p,low u̇) + ∂sᵀ q̈`, where `∂s` is non-zero only for sensors and the CG position.
//!
//! Closed-form matrix derivatives (g_i = (1, −a_i, b_i), a_i = x_i − cg_x, b_i = y_i − cg_y):
//! * `corner.i.spring`: ∂K = g_i g_iᵀ, ∂B_k[:, i] = g_i; `corner.i.damper` likewise for C, B_c.
//! * `corner.i.x`: ∂g_i = (0, −1, 0) =: e; ∂K = k_i (e g_iᵀ + g_i eᵀ), ∂B_k[:, i] = k_i e, and
//!   the same for C, B_c with c_i; `corner.i.y`: e = (0, 0, 1).
//! * `body.cg_x`: e = (0, 1, 0) for every corner and sensor; `body.cg_y`: e = (0, 0, −1).
//! * `body.mass`, `body.iyy`, `body.ixx`: ∂M⁻¹ = −M⁻¹ ∂M M⁻¹ on the bounce, pitch, roll row.
//! * Tire and unsprung-mass fields (terrain path only): no effect in rig mode (zero).

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::model::{solve_active, tap_weights, van_loan, RigModel};
use super::params::{BodyField, CornerField, ParamId};
use super::{Vehicle, VehicleError};

/// The derivatives of the model matrices with respect to a parameter group (the sum over
/// its members).
#[derive(Debug, Clone, PartialEq)]
pub struct GroupDerivative {
    /// ∂ of diag(M) = (m, I_yy, I_xx).
    pub dmass: [f64; 3],
    /// ∂K.
    pub dk: Matrix3<f64>,
    /// ∂C.
    pub dc: Matrix3<f64>,
    /// ∂B_k (3 × corners).
    pub dbk: DMatrix<f64>,
    /// ∂B_c (3 × corners).
    pub dbc: DMatrix<f64>,
    /// ∂ of every sensor's geometry vector (depends only on the CG position).
    pub dsel: [f64; 3],
}

impl GroupDerivative {
    /// Assembles the derivatives for `group` at the model's current values.
    pub fn new(model: &RigModel, vehicle: &Vehicle, group: &[ParamId]) -> Self {
        let n = model.corners();
        let mut d = Self {
            dmass: [0.0; 3],
            dk: Matrix3::zeros(),
            dc: Matrix3::zeros(),
            dbk: DMatrix::zeros(3, n),
            dbc: DMatrix::zeros(3, n),
            dsel: [0.0; 3],
        };
        let corners = vehicle.corners();
        for &p in group {
            match p {
                ParamId::Body(BodyField::Mass) => d.dmass[0] += 1.0,
                ParamId::Body(BodyField::Iyy) => d.dmass[1] += 1.0,
                ParamId::Body(BodyField::Ixx) => d.dmass[2] += 1.0,
                ParamId::Body(BodyField::CgX) => {
                    let e = Vector3::new(0.0, 1.0, 0.0);
                    for i in 0..n {
                        d.geometry(model, corners, i, &e);
                    }
                    d.dsel[1] += 1.0;
                }
                ParamId::Body(BodyField::CgY) => {
                    let e = Vector3::new(0.0, 0.0, -1.0);
                    for i in 0..n {
                        d.geometry(model, corners, i, &e);
                    }
                    d.dsel[2] -= 1.0;
                }
                ParamId::Corner { corner, field } if corner < n => match field {
                    CornerField::Spring => {
                        let g = model.g[corner];
                        d.dk += g * g.transpose();
                        for r in 0..3 {
                            d.dbk[(r, corner)] += g[r];
                        }
                    }
                    CornerField::Damper => {
                        let g = model.g[corner];
                        d.dc += g * g.transpose();
                        for r in 0..3 {
                            d.dbc[(r, corner)] += g[r];
                        }
                    }
                    CornerField::X => {
                        d.geometry(model, corners, corner, &Vector3::new(0.0, -1.0, 0.0))
                    }
                    CornerField::Y => {
                        d.geometry(model, corners, corner, &Vector3::new(0.0, 0.0, 1.0))
                    }
                    _ => {}
                },
                ParamId::Corner { .. } => {}
            }
        }
        d
    }

    fn geometry(
        &mut self,
        model: &RigModel,
        corners: &[super::file::Corner],
        i: usize,
        e: &Vector3<f64>,
    ) {
        let Some(c) = corners.get(i) else { return };
        let g = model.g[i];
        let sym = e * g.transpose() + g * e.transpose();
        self.dk += sym * c.spring;
        self.dc += sym * c.damper;
        for r in 0..3 {
            self.dbk[(r, i)] += c.spring * e[r];
            self.dbc[(r, i)] += c.damper * e[r];
        }
    }
}

/// The per-run discretisation of one group's sensitivity equations.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    pub phi_p: [[f64; 6]; 6],
    pub w: Vec<f64>,
    pub s0: [f64; 6],
}

/// Discretises the augmented system of one group (see the module docs).
pub(crate) fn discretise(
    model: &RigModel,
    a: &DMatrix<f64>,
    d: &GroupDerivative,
    h: f64,
    q0: &Vector3<f64>,
    u0: &[f64],
) -> Result<Prepared, VehicleError> {
    let n = model.corners();
    let minv: [f64; 3] = std::array::from_fn(|r| 1.0 / model.mass[r]);
    let dminv: [f64; 3] = std::array::from_fn(|r| -d.dmass[r] * minv[r] * minv[r]);
    let mut dal = [[0.0; 6]; 3];
    for r in 0..3 {
        for c in 0..3 {
            dal[r][c] = -(dminv[r] * model.k[(r, c)] + minv[r] * d.dk[(r, c)]);
            dal[r][c + 3] = -(dminv[r] * model.c[(r, c)] + minv[r] * d.dc[(r, c)]);
        }
    }
    let mut aa = DMatrix::zeros(12, 12);
    aa.view_mut((0, 0), (6, 6)).copy_from(a);
    aa.view_mut((6, 6), (6, 6)).copy_from(a);
    for r in 0..3 {
        for c in 0..6 {
            aa[(9 + r, c)] = dal[r][c];
        }
    }
    let mut ga = DMatrix::zeros(12, 6);
    for r in 0..3 {
        ga[(3 + r, r)] = minv[r];
        ga[(9 + r, r)] = dminv[r];
        ga[(9 + r, 3 + r)] = minv[r];
    }
    let mut fk = DMatrix::zeros(6, n);
    let mut fc = DMatrix::zeros(6, n);
    fk.view_mut((0, 0), (3, n)).copy_from(&model.bk);
    fk.view_mut((3, 0), (3, n)).copy_from(&d.dbk);
    fc.view_mut((0, 0), (3, n)).copy_from(&model.bc);
    fc.view_mut((3, 0), (3, n)).copy_from(&d.dbc);
    let (phi_a, gam) = van_loan(&aa, &ga, h)?;
    let phi_p = std::array::from_fn(|r| std::array::from_fn(|c| phi_a[(6 + r, c)]));
    let w = tap_weights(&gam, &fk, &fc, h, 6..12);
    // Initial sensitivity from the equilibrium.
    let mut rhs = -(d.dk * q0);
    for (i, &ui) in u0.iter().enumerate().take(n) {
        for r in 0..3 {
            rhs[r] += d.dbk[(r, i)] * ui;
        }
    }
    let dq0 = solve_active(&model.k, model.active, &rhs)?;
    Ok(Prepared {
        phi_p,
        w,
        s0: [dq0[0], dq0[1], dq0[2], 0.0, 0.0, 0.0],
    })
}
