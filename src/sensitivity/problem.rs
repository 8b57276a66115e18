//! Problem definitions: what a sensitivity method or optimiser evaluates.

use rayon::prelude::*;

use super::{Progress, SensitivityError};

/// A scalar index J(p) of a parameter vector p (physical units, one entry per parameter).
pub trait Index: Sync {
    /// Parameter names, in the order of `p`.
    fn names(&self) -> &[String];
    /// J(p).
    fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError>;
}

/// An index that also gives its gradient (e.g. from forward sensitivities of the model).
pub trait IndexWithGradient: Index {
    /// `(J(p), ∂J/∂p)`.
    fn evaluate_with_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>), SensitivityError>;
    /// Model evaluations one [`IndexWithGradient::evaluate_with_gradient`] costs beyond the
    /// first (0 for forward sensitivities; 2d for central differences), for study counts.
    fn gradient_evaluations(&self) -> usize {
        0
    }
}

/// Box bounds of the parameters: `lo[i] < hi[i]`, all finite.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Lower ends.
    pub lo: Vec<f64>,
    /// Upper ends.
    pub hi: Vec<f64>,
}

impl Bounds {
    /// Validated bounds; `names` are used in the error message.
    pub fn new(names: &[String], lo: Vec<f64>, hi: Vec<f64>) -> Result<Self, SensitivityError> {
        if lo.len() != names.len() || hi.len() != names.len() {
            return Err(SensitivityError::Invalid(format!(
                "{} parameters but {} lower and {} upper bounds",
                names.len(),
                lo.len(),
                hi.len()
            )));
        }
        for ((n, &l), &h) in names.iter().zip(&lo).zip(&hi) {
            if !(l.is_finite() && h.is_finite() && l < h) {
                return Err(SensitivityError::BadRange {
                    name: n.clone(),
                    lo: l,
                    hi: h,
                });
            }
        }
        Ok(Self { lo, hi })
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.lo.len()
    }

    /// True when there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }

    /// Maps a point of the unit cube to the box (uniform distribution).
    pub fn from_unit(&self, u: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.lo[i] + u[i] * (self.hi[i] - self.lo[i]);
        }
    }
}

/// Formats a parameter vector for error messages.
pub fn describe(names: &[String], p: &[f64]) -> String {
    names
        .iter()
        .zip(p)
        .map(|(n, v)| format!("{n}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Evaluates J at every point (rows of `points`, each of the index's dimension) in parallel,
/// in order; a non-finite J is an error naming the point.
pub fn evaluate_all<I: Index + ?Sized>(
    index: &I,
    points: &[Vec<f64>],
    progress: &dyn Progress,
) -> Result<Vec<f64>, SensitivityError> {
    points
        .par_iter()
        .map(|p| {
            let j = index.evaluate(p)?;
            progress.advance(1);
            if j.is_finite() {
                Ok(j)
            } else {
                Err(SensitivityError::NonFinite {
                    at: describe(index.names(), p),
                })
            }
        })
        .collect()
}

/// The Ishigami function `sin x1 + a sin² x2 + b x3⁴ sin x1` on [-π, π]³, the standard
/// test of global sensitivity methods (analytic Sobol indices in [`ishigami_indices`]).
#[derive(Debug, Clone)]
pub struct Ishigami {
    /// Coefficient a (7 in the usual setting).
    pub a: f64,
    /// Coefficient b (0.1 in the usual setting).
    pub b: f64,
    names: Vec<String>,
}

impl Ishigami {
    /// The function with coefficients a and b.
    pub fn new(a: f64, b: f64) -> Self {
        Self {
            a,
            b,
            names: vec!["x1".into(), "x2".into(), "x3".into()],
        }
    }
    /// Its domain [-π, π]³.
    pub fn bounds(&self) -> Bounds {
        let pi = std::f64::consts::PI;
        Bounds {
            lo: vec![-pi; 3],
            hi: vec![pi; 3],
        }
    }
}

impl Index for Ishigami {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
        match p {
            [x1, x2, x3] => {
                Ok(x1.sin() + self.a * x2.sin().powi(2) + self.b * x3.powi(4) * x1.sin())
            }
            _ => Err(SensitivityError::Invalid(format!(
                "Ishigami takes 3 parameters, got {}",
                p.len()
            ))),
        }
    }
}

/// Analytic first-order and total Sobol indices of the Ishigami function
/// (Ishigami & Homma 1990; Saltelli et al., *Global Sensitivity Analysis: The Primer*, 2008):
/// `V = a²/8 + bπ⁴/5 + b²π⁸/18 + 1/2`, `V1 = (1 + bπ⁴/5)²/2`, `V2 = a²/8`, `V3 = 0`,
/// `V13 = b²π⁸ (1/18 - 1/50)`. Returns `(s1, st)`.
pub fn ishigami_indices(a: f64, b: f64) -> ([f64; 3], [f64; 3]) {
    let pi4 = std::f64::consts::PI.powi(4);
    let v = a * a / 8.0 + b * pi4 / 5.0 + b * b * pi4 * pi4 / 18.0 + 0.5;
    let v1 = 0.5 * (1.0 + b * pi4 / 5.0).powi(2);
    let v2 = a * a / 8.0;
    let v13 = b * b * pi4 * pi4 * (1.0 / 18.0 - 1.0 / 50.0);
    ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
}
