//! Continuous-time rational filters built as cascades of first- and second-order sections,
//! realised in (balanced) state space and discretised exactly with the cubic hold of
//! [`crate::signal::lti::CubicHold`].
//!
//! The ISO 2631-1 weightings are products of up to four biquads with corner frequencies
//! from 0.06 Hz to 100 Hz; a single high-order polynomial would be badly conditioned, so each
//! section keeps its own two states (scaled so that both have the same magnitude at the
//! section's natural frequency) and the sections are connected in series.

use nalgebra::{DMatrix, DVector};

use super::ComfortError;
use crate::signal::lti::CubicHold;

/// One section `(b2 s² + b1 s + b0) / (a2 s² + a1 s + a0)` of a cascade; polynomial
/// coefficients in s (s in rad/s), highest power first. A first-order or constant section
/// has leading zeros.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// Numerator `[b2, b1, b0]`.
    pub num: [f64; 3],
    /// Denominator `[a2, a1, a0]`.
    pub den: [f64; 3],
}

impl Section {
    /// The complex frequency response at `s = j ω`, ω in rad/s, as `(re, im)`.
    pub fn response(&self, omega: f64) -> (f64, f64) {
        let eval = |p: &[f64; 3]| (p[2] - p[0] * omega * omega, p[1] * omega);
        let (nr, ni) = eval(&self.num);
        let (dr, di) = eval(&self.den);
        let d2 = dr * dr + di * di;
        ((nr * dr + ni * di) / d2, (ni * dr - nr * di) / d2)
    }
}

/// A cascade of sections: `H(s) = Π_i H_i(s)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cascade {
    /// The sections, applied in order.
    pub sections: Vec<Section>,
}

impl Cascade {
    /// The gain |H(j 2π f)| at frequency `f` (Hz).
    pub fn gain(&self, f: f64) -> f64 {
        let (re, im) = self.response(f);
        re.hypot(im)
    }

    /// The complex response H(j 2π f) at `f` (Hz) as `(re, im)`.
    pub fn response(&self, f: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * f;
        self.sections.iter().fold((1.0, 0.0), |(ar, ai), s| {
            let (br, bi) = s.response(w);
            (ar * br - ai * bi, ar * bi + ai * br)
        })
    }

    /// The overall numerator and denominator polynomials in s (highest power first,
    /// leading zeros trimmed).
    pub fn polynomials(&self) -> (Vec<f64>, Vec<f64>) {
        let mut num = vec![1.0];
        let mut den = vec![1.0];
        for s in &self.sections {
            num = poly_mul(&num, &s.num);
            den = poly_mul(&den, &s.den);
        }
        (trim(num), trim(den))
    }

    /// The state-space realisation (series connection of the sections' realisations).
    pub fn state_space(&self) -> Result<StateSpace, ComfortError> {
        let mut sys = StateSpace::gain(1.0);
        for s in &self.sections {
            sys = sys.series(&StateSpace::from_section(s)?);
        }
        Ok(sys)
    }

    /// Discretises the cascade at sample interval `dt` (s).
    pub fn discretize(&self, dt: f64) -> Result<DiscreteFilter, ComfortError> {
        DiscreteFilter::new(&self.state_space()?, dt)
    }
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn trim(p: Vec<f64>) -> Vec<f64> {
    let first = p
        .iter()
        .position(|&c| c != 0.0)
        .unwrap_or(p.len().saturating_sub(1));
    p[first..].to_vec()
}

/// A single-input single-output state-space system `ẋ = A x + B u`, `y = C x + D u`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// State matrix, n × n.
    pub a: DMatrix<f64>,
    /// Input matrix, n × 1.
    pub b: DMatrix<f64>,
    /// Output row, length n.
    pub c: DVector<f64>,
    /// Feed-through.
    pub d: f64,
}

impl StateSpace {
    /// A static gain (no states).
    pub fn gain(k: f64) -> Self {
        Self {
            a: DMatrix::zeros(0, 0),
            b: DMatrix::zeros(0, 1),
            c: DVector::zeros(0),
            d: k,
        }
    }

    /// The realisation of one section. Proper sections only (numerator degree ≤
    /// denominator degree); second-order denominators with `a0 > 0` get balanced states.
    pub fn from_section(s: &Section) -> Result<Self, ComfortError> {
        let [b2, b1, b0] = s.num;
        let [a2, a1, a0] = s.den;
        if s.num.iter().chain(s.den.iter()).any(|v| !v.is_finite()) {
            return Err(ComfortError::Invalid(
                "filter section has non-finite coefficients".into(),
            ));
        }
        if a2 != 0.0 {
            let (b2, b1, b0, a1, a0) = (b2 / a2, b1 / a2, b0 / a2, a1 / a2, a0 / a2);
            // H = b2 + ((b1 - b2 a1) s + (b0 - b2 a0)) / (s² + a1 s + a0)
            let (c1, c0) = (b1 - b2 * a1, b0 - b2 * a0);
            let w = if a0 > 0.0 { a0.sqrt() } else { 1.0 };
            // Balanced companion form: x1 = w · z, x2 = ż, with z'' + a1 z' + a0 z = u.
            let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -a0 / w, -a1]);
            let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
            let c = DVector::from_row_slice(&[c0 / w, c1]);
            Ok(Self { a, b, c, d: b2 })
        } else if a1 != 0.0 {
            if b2 != 0.0 {
                return Err(ComfortError::Invalid("filter section is improper".into()));
            }
            let (b1, b0, a0) = (b1 / a1, b0 / a1, a0 / a1);
            // H = b1 + (b0 - b1 a0) / (s + a0)
            Ok(Self {
                a: DMatrix::from_element(1, 1, -a0),
                b: DMatrix::from_element(1, 1, 1.0),
                c: DVector::from_element(1, b0 - b1 * a0),
                d: b1,
            })
        } else if a0 != 0.0 && b2 == 0.0 && b1 == 0.0 {
            Ok(Self::gain(b0 / a0))
        } else {
            Err(ComfortError::Invalid(
                "filter section is improper or has a zero denominator".into(),
            ))
        }
    }

    /// The series connection `next ∘ self` (self's output drives `next`).
    pub fn series(&self, next: &Self) -> Self {
        let (n1, n2) = (self.a.nrows(), next.a.nrows());
        let n = n1 + n2;
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, n1), (n2, n2)).copy_from(&next.a);
        // x2' = A2 x2 + B2 (C1 x1 + D1 u)
        let coupling = &next.b * self.c.transpose();
        a.view_mut((n1, 0), (n2, n1)).copy_from(&coupling);
        let mut b = DMatrix::zeros(n, 1);
        b.view_mut((0, 0), (n1, 1)).copy_from(&self.b);
        b.view_mut((n1, 0), (n2, 1)).copy_from(&(&next.b * self.d));
        let mut c = DVector::zeros(n);
        c.rows_mut(0, n1).copy_from(&(&self.c * next.d));
        c.rows_mut(n1, n2).copy_from(&next.c);
        Self {
            a,
            b,
            c,
            d: self.d * next.d,
        }
    }
}

/// A filter discretised exactly for sampled band-limited inputs (cubic hold): applies a
/// continuous-time SISO system, initially at rest, to a sampled signal.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteFilter {
    hold: Option<CubicHold>,
    c: Vec<f64>,
    d: f64,
    dt: f64,
}

impl DiscreteFilter {
    /// Discretises `sys` at sample interval `dt` (s).
    pub fn new(sys: &StateSpace, dt: f64) -> Result<Self, ComfortError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ComfortError::Invalid(format!(
                "sample interval must be positive and finite, got {dt}"
            )));
        }
        let hold = if sys.a.nrows() == 0 {
            None
        } else {
            Some(CubicHold::new(&sys.a, &sys.b, None, dt)?)
        };
        Ok(Self {
            hold,
            c: sys.c.iter().copied().collect(),
            d: sys.d,
            dt,
        })
    }

    /// The sample interval, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Filters `input` into `output` (same length, at least 4 samples), from rest.
    pub fn filter(&self, input: &[f64], output: &mut [f64]) -> Result<(), ComfortError> {
        if input.len() != output.len() {
            return Err(ComfortError::Invalid(format!(
                "filter input has {} samples but output has {}",
                input.len(),
                output.len()
            )));
        }
        if input.len() < 4 {
            return Err(ComfortError::TooShort {
                samples: input.len(),
                needed: 4,
            });
        }
        let (c, d) = (&self.c, self.d);
        match &self.hold {
            None => {
                for (o, &i) in output.iter_mut().zip(input) {
                    *o = d * i;
                }
                Ok(())
            }
            Some(hold) => {
                let x0 = vec![0.0; hold.n];
                hold.simulate(&x0, &[input], |k, x| {
                    let mut y = d * input[k];
                    for (ci, xi) in c.iter().zip(x) {
                        y += ci * xi;
                    }
                    output[k] = y;
                })
                .map_err(ComfortError::from)
            }
        }
    }

    /// Filters `input` into a new vector.
    pub fn apply(&self, input: &[f64]) -> Result<Vec<f64>, ComfortError> {
        let mut out = vec![0.0; input.len()];
        self.filter(input, &mut out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order low-pass 1/(τ s + 1) driven by a unit step from rest must give
    /// 1 - exp(-t/τ) (analytic).
    #[test]
    fn first_order_step_response_is_analytic() {
        let tau = 0.05;
        let c = Cascade {
            sections: vec![Section {
                num: [0.0, 0.0, 1.0],
                den: [0.0, tau, 1.0],
            }],
        };
        let dt = 1e-3;
        let f = c.discretize(dt).unwrap();
        let u = vec![1.0; 400];
        let y = f.apply(&u).unwrap();
        // The cubic hold of a constant record is constant, so this is exact.
        for (k, &v) in y.iter().enumerate() {
            let t = k as f64 * dt;
            assert!((v - (1.0 - (-t / tau).exp())).abs() < 1e-12, "k={k}");
        }
    }

    #[test]
    fn series_realisation_matches_product_of_responses() {
        let c = Cascade {
            sections: vec![
                Section {
                    num: [1.0, 0.0, 0.0],
                    den: [1.0, 3.0, 9.0],
                },
                Section {
                    num: [0.0, 2.0, 5.0],
                    den: [1.0, 1.0, 40.0],
                },
            ],
        };
        let ss = c.state_space().unwrap();
        for f in [0.1, 0.7, 1.3, 5.0] {
            let w = 2.0 * std::f64::consts::PI * f;
            // C (jωI - A)^-1 B + D via complex solve on the real 2n form.
            let n = ss.a.nrows();
            let mut m = DMatrix::zeros(2 * n, 2 * n);
            m.view_mut((0, 0), (n, n)).copy_from(&(-&ss.a));
            m.view_mut((n, n), (n, n)).copy_from(&(-&ss.a));
            for i in 0..n {
                m[(i, n + i)] = -w;
                m[(n + i, i)] = w;
            }
            let mut rhs = DVector::zeros(2 * n);
            rhs.rows_mut(0, n).copy_from(&ss.b.column(0));
            let x = m.lu().solve(&rhs).unwrap();
            let re = ss.c.dot(&x.rows(0, n)) + ss.d;
            let im = ss.c.dot(&x.rows(n, n));
            let (er, ei) = c.response(f);
            assert!((re - er).abs() < 1e-12 && (im - ei).abs() < 1e-12, "f={f}");
        }
    }
}
