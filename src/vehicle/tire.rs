//! The tire of the terrain path: a point follower carrying the unsprung mass on a progressive
//! spring and a damper that carry no tension (the paper's Figure 7 with its non-linear spring),
//! and the static corner loads that set the tire's static deflection.
//!
//! Sign conventions: z up; the tire *deflection* δ is positive in compression,
//! `δ = δ₀ + (z_road − z_spindle)` with δ₀ the static deflection and `z_road`, `z_spindle`
//! deviations from static equilibrium. The contact force (N, upward on the wheel) is
//!
//! ```text
//! F = max(0, k δ + k₃ δ³ + c δ̇)   while δ > 0 (in contact)
//! F = 0                           while δ ≤ 0 (lifted off)
//! ```
//!
//! so the tire never pulls the wheel down: neither the spring (no tension) nor the damper
//! (no damping force while off the ground, and no net pull while the tire extends quickly).

use nalgebra::{Matrix3, Vector3};

use super::file::VehicleFile;
use super::terrain::TerrainError;

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.806_65;

/// A point-follower tire at one corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tire {
    /// Radial stiffness k, N/m.
    pub stiffness: f64,
    /// Progressive (cubic) term k₃, N/m³.
    pub cubic: f64,
    /// Damping c, N s/m.
    pub damping: f64,
    /// Static deflection δ₀, m: the root of `k δ + k₃ δ³ = static load`.
    pub static_deflection: f64,
    /// The spring force at δ₀, N (equal to the static load up to rounding; the contact force
    /// balances exactly this value at equilibrium, so a flat road gives exactly zero motion).
    pub static_force: f64,
}

impl Tire {
    /// A tire of stiffness `k` (N/m), cubic term `k3` (N/m³, ≥ 0), damping `c` (N s/m, ≥ 0)
    /// carrying `static_load` (N, ≥ 0; zero for a wheel that hangs at rest). `corner` names the
    /// corner in errors.
    pub fn new(
        corner: &str,
        k: f64,
        k3: f64,
        c: f64,
        static_load: f64,
    ) -> Result<Self, TerrainError> {
        let bad = |key: &str, v: f64| TerrainError::Parameter {
            key: format!("corner.{corner}.{key}"),
            msg: format!("must be positive and finite, got {v}"),
        };
        if !(k.is_finite() && k > 0.0) {
            return Err(bad("tire_stiffness", k));
        }
        if !(k3.is_finite() && k3 >= 0.0) {
            return Err(bad("tire_cubic", k3));
        }
        if !(c.is_finite() && c >= 0.0) {
            return Err(bad("tire_damping", c));
        }
        if !(static_load.is_finite() && static_load >= 0.0) {
            return Err(TerrainError::StaticLoad {
                corner: corner.to_string(),
                load: static_load,
            });
        }
        // Newton on k δ + k3 δ³ = W from the linear deflection (monotone convex: converges).
        let mut d = static_load / k;
        for _ in 0..100 {
            let f = k * d + k3 * d * d * d - static_load;
            let df = k + 3.0 * k3 * d * d;
            let step = f / df;
            d -= step;
            if step.abs() <= 1e-15 * d.abs() {
                break;
            }
        }
        Ok(Self {
            stiffness: k,
            cubic: k3,
            damping: c,
            static_deflection: d,
            static_force: k * d + k3 * d * d * d,
        })
    }

    /// The contact force (N, ≥ 0) and whether the tire touches the ground, for the road-minus-
    /// spindle displacement `rel` (m, deviation from equilibrium) and its rate `rel_rate` (m/s).
    #[inline]
    pub fn force(&self, rel: f64, rel_rate: f64) -> (f64, bool) {
        let d = self.static_deflection + rel;
        if d <= 0.0 {
            return (0.0, false);
        }
        let f = self.stiffness * d + self.cubic * d * d * d + self.damping * rel_rate;
        (f.max(0.0), true)
    }

    /// The tangent stiffness `k + 3 k₃ δ²` (N/m) at the road-minus-spindle displacement
    /// `rel` (m, as for [`Tire::force`]); 0 off the ground.
    #[inline]
    pub fn tangent_stiffness(&self, rel: f64) -> f64 {
        let d = self.static_deflection + rel;
        if d <= 0.0 {
            0.0
        } else {
            self.stiffness + 3.0 * self.cubic * d * d
        }
    }
}

/// Static vertical loads (N) that the sprung mass puts on each corner, from the CG position,
/// with every wheel carrying load (the rig's static state: every spindle on its actuator).
///
/// The body is a rigid plate on one spring per corner (suspension and tire in series); with
/// weight `m g` at the CG, vertical force and pitch/roll moment equilibrium give three
/// equations. For three corners not on a line they fix the loads; for more corners the loads
/// are the stiffness-weighted (elastic) solution, which for a left–right symmetric 4-corner
/// vehicle is the lever rule: front axle load `m g (cg_x − x_r)/(x_f − x_r)`, split equally.
/// Corners on one line (e.g. two corners on the centre line) use the minimum-norm solution.
///
/// A sprung load may be negative (the suspension then holds the wheel up); it is an error when
/// a corner's static *tire* load, sprung load plus unsprung weight, is not positive (the CG
/// lies outside the corners' support).
///
/// On the rig these are the actuators' static preloads (less the unsprung and piston
/// weight): the rig is set up with each actuator at its spindle's static height on level
/// ground, so each corner carries the corner weight that the scales give with the wheels on,
/// which is why the tires stay in series here although they are off on the rig. A corner
/// without `tire_stiffness` / `unsprung_mass` (a rig-only vehicle file) counts a rigid tire
/// and no unsprung weight. (Levelling all actuators to one height instead would share the
/// load by the suspension rates alone; the two agree for a left–right symmetric 4-corner
/// vehicle, where the lever rule fixes it.)
pub fn static_sprung_loads(vehicle: &VehicleFile) -> Result<Vec<f64>, TerrainError> {
    static_loads(vehicle, false)
}

/// [`static_sprung_loads`] on flat ground, where a tire cannot pull: when the elastic
/// solution asks a tire for a negative load (a very uneven spring set makes the plate rock
/// onto fewer wheels), that wheel hangs — its tire load is zero and its suspension holds
/// the unsprung weight (sprung load `−m_u g`).
///
/// Which wheels hang is the unilateral contact problem. In the plate's deflection
/// `q = (bounce, pitch, roll)` each corner's sprung load is `max(k D, −m_u g)` at its
/// deflection `D = g·q` (`k` the suspension and tire in series), the derivative of a convex
/// potential, so the loads are the minimum of the plate's convex potential energy. It is
/// found by a damped Newton iteration on `q` (three unknowns whatever the number of corners,
/// the Hessian the stiffness of the wheels on the ground, a backtracking line search on the
/// energy), and the loads are then solved exactly for the contact set it finds and checked:
/// balance, every tire on the ground carrying load ≥ 0, every hanging wheel clear of the
/// ground. Errors when no set of wheels can carry the body (the CG outside their support),
/// naming the wheel that the all-wheels solution makes pull.
pub fn static_ground_loads(vehicle: &VehicleFile) -> Result<Vec<f64>, TerrainError> {
    static_loads(vehicle, true)
}

/// Most QR sweeps of a 3 × 3 SVD before it is given up (it takes a handful).
const SVD_ITERATIONS: usize = 10_000;

/// One corner of the static plate problem: lever `g = (1, −X, Y)` about the CG (m),
/// series stiffness `k` (N/m) and unsprung weight (N).
#[derive(Clone, Copy)]
struct Support {
    g: Vector3<f64>,
    k: f64,
    weight: f64,
}

impl Support {
    /// The tire load (N) at plate deflection `q` were the wheel on the ground.
    fn tire(&self, q: &Vector3<f64>) -> f64 {
        self.k * self.g.dot(q) + self.weight
    }
}

fn static_loads(vehicle: &VehicleFile, unilateral: bool) -> Result<Vec<f64>, TerrainError> {
    let body = &vehicle.body;
    let weight = body.mass * GRAVITY;
    // The terrain path needs the tires and unsprung masses; the rig's preload (bilateral)
    // takes a corner without them as a rigid tire and no unsprung weight.
    if let Some(key) = vehicle.missing_terrain_key().filter(|_| unilateral) {
        return Err(TerrainError::Parameter {
            key,
            msg: super::file::TERRAIN_KEYS_NEEDED.into(),
        });
    }
    let mut geo = Vec::with_capacity(vehicle.corners.len());
    for c in &vehicle.corners {
        let ks = c.spring;
        let kt = c.tire_stiffness.unwrap_or(f64::INFINITY);
        let k = if ks > 0.0 && kt > 0.0 {
            if kt.is_finite() {
                ks * kt / (ks + kt)
            } else {
                ks
            }
        } else {
            return Err(TerrainError::Parameter {
                key: format!("corner.{}.spring", c.name),
                msg: "spring and tire_stiffness must be positive".into(),
            });
        };
        let g = Vector3::new(1.0, -(c.x - body.cg_x), c.y - body.cg_y);
        geo.push(Support {
            g,
            k,
            weight: c.unsprung_mass.unwrap_or(0.0) * GRAVITY,
        });
    }
    let all = vec![true; geo.len()];
    let q = plate(&geo, &all, weight)?;
    let loads = set_loads(&geo, &all, &q);
    let worst = pulling(&geo, &all, &loads);
    let balanced = balances(&geo, &loads, weight);
    // A weight or rates near f64's ends overflow the balance (its squares): say so rather
    // than blame the geometry.
    if !(weight.is_finite() && weight < 1e150 && loads.iter().all(|l| l.is_finite())) {
        return Err(TerrainError::Parameter {
            key: "body.mass".into(),
            msg: format!(
                "the body's weight {weight:e} N (or the corner rates) overflows the static load \
                 balance: is the mass in kg and are the rates in N/m?"
            ),
        });
    }
    match worst {
        None if balanced => return Ok(loads),
        // Every load positive yet unbalanced: the corners span too little (e.g. all on one
        // line that the CG is off).
        None => {
            return Err(TerrainError::Parameter {
                key: "corner".into(),
                msg: "the corners cannot balance the body's weight about the CG (is the CG \
                      off the line of the corners?)"
                    .into(),
            })
        }
        Some(_) if !unilateral => {}
        Some(_) => {
            let q = contact_newton(&geo, q, weight);
            let ground: Vec<bool> = geo.iter().map(|s| s.tire(&q) > 0.0).collect();
            if let Ok(q) = plate(&geo, &ground, weight) {
                let loads = set_loads(&geo, &ground, &q);
                let clear = geo
                    .iter()
                    .zip(&ground)
                    .all(|(s, &on)| on || s.tire(&q) <= 1e-9 * weight);
                if pulling(&geo, &ground, &loads).is_none()
                    && clear
                    && balances(&geo, &loads, weight)
                {
                    return Ok(loads);
                }
            }
        }
    }
    let (i, tire) = worst.unwrap_or_default();
    Err(static_load_error(vehicle, i, tire))
}

/// The plate deflection that balances the weight on the wheels marked on the ground (the
/// others hang on their suspension): the stiffness-weighted, minimum-norm solution.
fn plate(geo: &[Support], ground: &[bool], weight: f64) -> Result<Vector3<f64>, TerrainError> {
    let mut kmat = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::new(weight, 0.0, 0.0);
    for (s, &on) in geo.iter().zip(ground) {
        if on {
            kmat += s.g * s.g.transpose() * s.k;
        } else {
            rhs += s.g * s.weight;
        }
    }
    let fail = |msg: String| TerrainError::Parameter {
        key: "corner".into(),
        msg: format!("static loads cannot be solved: {msg}"),
    };
    let svd = kmat
        .try_svd(true, true, f64::EPSILON, SVD_ITERATIONS)
        .ok_or_else(|| fail("the stiffness matrix's SVD did not converge".into()))?;
    svd.solve(&rhs, 1e-12 * svd.singular_values.max())
        .map_err(|e| fail(e.to_string()))
}

/// Sprung loads (N): `k g·q` on the ground, `−m_u g` hanging.
fn set_loads(geo: &[Support], ground: &[bool], q: &Vector3<f64>) -> Vec<f64> {
    geo.iter()
        .zip(ground)
        .map(|(s, &on)| if on { s.k * s.g.dot(q) } else { -s.weight })
        .collect()
}

/// The wheel on the ground with the most negative (or non-finite) tire load, if any.
fn pulling(geo: &[Support], ground: &[bool], loads: &[f64]) -> Option<(usize, f64)> {
    let mut worst: Option<(usize, f64)> = None;
    for (i, ((&w, s), &on)) in loads.iter().zip(geo).zip(ground).enumerate() {
        let tire = w + s.weight;
        if on && !(w.is_finite() && tire > 0.0) && worst.is_none_or(|(_, t)| tire < t) {
            worst = Some((i, tire));
        }
    }
    worst
}

/// `Σ w_i g_i = (m g, 0, 0)` to 1e-9 of the weight (a support too small fails this).
fn balances(geo: &[Support], loads: &[f64], weight: f64) -> bool {
    let mut sum = Vector3::zeros();
    for (&w, s) in loads.iter().zip(geo) {
        sum += s.g * w;
    }
    (sum - Vector3::new(weight, 0.0, 0.0)).norm() <= 1e-9 * weight
}

/// Damped Newton on the plate's potential energy
/// `Π(q) = Σ ψ_i(g_i·q) − m g q_bounce`, with `ψ_i' = max(k D, −m_u g)` (C¹ and convex), from
/// `q`. Returns the last iterate; the caller checks it.
fn contact_newton(geo: &[Support], mut q: Vector3<f64>, weight: f64) -> Vector3<f64> {
    let energy = |q: &Vector3<f64>| {
        let mut e = -weight * q[0];
        for s in geo {
            let d = s.g.dot(q);
            let lim = -s.weight / s.k;
            e += if d >= lim {
                0.5 * s.k * d * d
            } else {
                -s.weight * d + 0.5 * s.weight * lim
            };
        }
        e
    };
    for _ in 0..100 {
        let mut grad = Vector3::new(-weight, 0.0, 0.0);
        let mut hess = Matrix3::<f64>::zeros();
        for s in geo {
            let d = s.g.dot(&q);
            if s.k * d + s.weight > 0.0 {
                grad += s.g * (s.k * d);
                hess += s.g * s.g.transpose() * s.k;
            } else {
                grad -= s.g * s.weight;
            }
        }
        if grad.norm() <= 1e-13 * weight {
            break;
        }
        let Some(svd) = hess.try_svd(true, true, f64::EPSILON, SVD_ITERATIONS) else {
            break;
        };
        let Ok(step) = svd.solve(&(-grad), 1e-12 * svd.singular_values.max()) else {
            break;
        };
        let slope = grad.dot(&step);
        if slope.is_nan() || slope >= 0.0 {
            break;
        }
        let e0 = energy(&q);
        let mut t = 1.0;
        while t > 1e-12 && energy(&(q + step * t)) > e0 + 1e-4 * t * slope {
            t *= 0.5;
        }
        if t <= 1e-12 {
            break;
        }
        q += step * t;
    }
    q
}

fn static_load_error(vehicle: &VehicleFile, i: usize, tire: f64) -> TerrainError {
    TerrainError::StaticLoad {
        corner: vehicle
            .corners
            .get(i)
            .map_or_else(String::new, |c| c.name.clone()),
        load: tire,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn m151() -> VehicleFile {
        toml::from_str(include_str!("../../fixtures/m151.toml")).unwrap()
    }

    /// The M151 with a spring set so uneven (and the CG so far forward) that the elastic
    /// plate solution would need the rr tire to pull: on the ground the rr wheel hangs.
    pub(crate) fn m151_with_a_hanging_wheel() -> VehicleFile {
        let mut v = m151();
        v.body.cg_x = -0.5013;
        for (c, k) in v
            .corners
            .iter_mut()
            .zip([9000.0, 126077.0, 93874.0, 57671.0])
        {
            c.spring = k;
        }
        v
    }

    #[test]
    fn static_loads_follow_the_lever_rule_on_the_m151() {
        let v = m151();
        let loads = static_sprung_loads(&v).unwrap();
        let w = v.body.mass * GRAVITY;
        // Lever rule: front axle at x = 0, rear at -2.159, CG at -1.02.
        let front = w * (v.body.cg_x - (-2.159)) / 2.159;
        assert!((loads[0] + loads[1] - front).abs() < 1e-9 * w);
        assert!((loads[0] - loads[1]).abs() < 1e-9 * w);
        assert!((loads.iter().sum::<f64>() - w).abs() < 1e-9 * w);
    }

    #[test]
    fn cg_outside_support_is_an_error() {
        let mut v = m151();
        v.body.cg_x = 0.5;
        let e = static_sprung_loads(&v).unwrap_err().to_string();
        assert!(e.contains("corner rl") || e.contains("corner rr"), "{e}");
    }

    /// With the CG over the front axle the rear sprung loads are zero (lever rule) and the
    /// rear tires carry only their unsprung weight: a valid state. Just behind it (the CG
    /// 0.05 m ahead of the axle) the rear sprung load is −W·0.05/2.159/2 ≈ −119 N, still
    /// less than the rear unsprung weight (589 N); 0.3 m ahead it is −715 N and the rear
    /// tires would have to pull.
    #[test]
    fn negative_sprung_loads_are_valid_while_the_tires_carry_load() {
        let mut v = m151();
        let w = v.body.mass * GRAVITY;
        for (cg_x, ok) in [(0.0, true), (0.05, true), (0.3, false)] {
            v.body.cg_x = cg_x;
            let r = static_sprung_loads(&v);
            assert_eq!(r.is_ok(), ok, "cg_x {cg_x}: {r:?}");
            if let Ok(loads) = r {
                let rear = -w * cg_x / 2.159 / 2.0;
                assert!((loads[2] - rear).abs() < 1e-9 * w, "{} vs {rear}", loads[2]);
            }
        }
    }

    /// A spring set so uneven that the elastic plate would need the rr tire to pull: on the
    /// ground the rr wheel hangs (tire load 0, sprung load −m_u g) and the other three carry
    /// the body — statically determinate, so their loads solve the three balance equations
    /// directly, whatever the springs. With every wheel bolted down (the rig) the elastic
    /// solution is an error; with the CG ahead of the front axle both are.
    #[test]
    fn a_wheel_that_would_pull_hangs_on_the_ground() {
        let mut v = m151_with_a_hanging_wheel();
        let e = static_sprung_loads(&v).unwrap_err().to_string();
        assert!(e.contains("corner rr"), "{e}");
        let w = static_ground_loads(&v).unwrap();
        let wu = v.corners[3].unsprung_mass.unwrap() * GRAVITY;
        assert_eq!(w[3], -wu);
        let g = |i: usize| {
            let c = &v.corners[i];
            Vector3::new(1.0, -(c.x - v.body.cg_x), c.y - v.body.cg_y)
        };
        let m = Matrix3::from_columns(&[g(0), g(1), g(2)]);
        let rhs = Vector3::new(v.body.mass * GRAVITY, 0.0, 0.0) + g(3) * wu;
        let want = m.lu().solve(&rhs).unwrap();
        for i in 0..3 {
            assert!(
                (w[i] - want[i]).abs() < 1e-9 * want[i].abs(),
                "{i}: {} vs {}",
                w[i],
                want[i]
            );
            assert!(w[i] + v.corners[i].unsprung_mass.unwrap() * GRAVITY > 0.0);
        }
        v.body.cg_x = 0.5;
        let e = static_ground_loads(&v).unwrap_err().to_string();
        assert!(e.contains("is not positive"), "{e}");
    }

    /// The unilateral contact problem solved by brute force: every set of wheels on the
    /// ground, each solved as an elastic plate, kept when it is complementary (balanced, no
    /// tire on the ground pulls, no hanging wheel below the ground). Returns every such set's
    /// loads (one, for a convex problem).
    fn contact_sets(v: &VehicleFile) -> Vec<Vec<f64>> {
        let weight = v.body.mass * GRAVITY;
        let n = v.corners.len();
        let geo: Vec<_> = v
            .corners
            .iter()
            .map(|c| {
                let g = Vector3::new(1.0, -(c.x - v.body.cg_x), c.y - v.body.cg_y);
                let k = 1.0 / (1.0 / c.spring + 1.0 / c.tire_stiffness.unwrap());
                (g, k, c.unsprung_mass.unwrap() * GRAVITY)
            })
            .collect();
        let mut found = Vec::new();
        for mask in 1u32..(1 << n) {
            let on = |i: usize| mask & (1 << i) != 0;
            let mut kmat = Matrix3::zeros();
            let mut rhs = Vector3::new(weight, 0.0, 0.0);
            for (i, &(g, k, wu)) in geo.iter().enumerate() {
                if on(i) {
                    kmat += g * g.transpose() * k;
                } else {
                    rhs += g * wu;
                }
            }
            // Wheels on one line (here a side) cannot hold roll.
            let sv = kmat.singular_values();
            if sv.min() < 1e-9 * sv.max() {
                continue;
            }
            let Some(q) = kmat.lu().solve(&rhs) else {
                continue;
            };
            let tol = 1e-9 * weight;
            let complementary = geo.iter().enumerate().all(|(i, &(g, k, wu))| {
                let tire = k * g.dot(&q) + wu;
                if on(i) {
                    tire >= -tol
                } else {
                    tire <= tol
                }
            });
            if complementary {
                found.push(
                    geo.iter()
                        .enumerate()
                        .map(|(i, &(g, k, wu))| if on(i) { k * g.dot(&q) } else { -wu })
                        .collect(),
                );
            }
        }
        found
    }

    /// Seven wheels at random places with random, very uneven springs, tires and unsprung
    /// masses, and the CG anywhere over the middle: the Newton contact solve finds the one
    /// complementary contact set that brute force finds (about half the wheels hang in some
    /// draws), or fails where brute force finds none. Lifting the wheel with the most
    /// negative load, one at a time (the solver before), errs on some of these draws.
    #[test]
    fn ground_loads_match_brute_force_contact_sets() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut v = m151();
        let template = v.corners[0].clone();
        v.corners = (0..7)
            .map(|i| {
                let mut c = template.clone();
                c.name = format!("c{i}");
                c.x = -1.5 * (i / 2) as f64;
                c.y = if i % 2 == 0 { 0.8 } else { -0.8 };
                c
            })
            .collect();
        v.sensors.clear();
        let (mut hanging, mut compared) = (0, 0);
        for _ in 0..2000 {
            for c in &mut v.corners {
                c.x = rng.random_range(-3.0..0.0);
                c.y = rng.random_range(-1.0..1.0);
                c.spring = 10f64.powf(rng.random_range(3.5..5.7));
                c.tire_stiffness = Some(10f64.powf(rng.random_range(4.5..6.0)));
                c.unsprung_mass = Some(rng.random_range(30.0..150.0));
            }
            v.body.cg_x = rng.random_range(-2.0..-1.0);
            v.body.cg_y = rng.random_range(-0.3..0.3);
            let sets = contact_sets(&v);
            let got = static_ground_loads(&v);
            match sets.as_slice() {
                [want] => {
                    let got = got.unwrap();
                    let scale = v.body.mass * GRAVITY;
                    for (g, w) in got.iter().zip(want) {
                        assert!((g - w).abs() < 1e-9 * scale, "{got:?} vs {want:?}");
                    }
                    hanging += got
                        .iter()
                        .zip(&v.corners)
                        .filter(|(&w, c)| c.unsprung_mass.is_some_and(|m| w == -m * GRAVITY))
                        .count();
                    compared += 1;
                }
                [] => assert!(got.is_err(), "{got:?}"),
                _ => panic!("{} complementary sets: {sets:?}", sets.len()),
            }
        }
        // The draw exercises the unilateral path, not only the all-wheels solution.
        assert!(
            compared > 300 && hanging > 100,
            "{compared} cases, {hanging} hanging"
        );
    }

    #[test]
    fn tire_carries_no_tension_and_no_pulling_damper() {
        let t = Tire::new("fl", 2e5, 1e8, 500.0, 3000.0).unwrap();
        // Static deflection solves k d + k3 d^3 = W.
        let d = t.static_deflection;
        assert!((2e5 * d + 1e8 * d * d * d - 3000.0).abs() < 1e-9);
        // At equilibrium: static force.
        assert_eq!(t.force(0.0, 0.0), (t.static_force, true));
        // Lifted off: no force whatever the rate.
        assert_eq!(t.force(-d - 1e-6, 10.0), (0.0, false));
        assert_eq!(t.force(-d - 1e-6, -10.0), (0.0, false));
        // In contact but extending fast: the damper cannot pull.
        let (f, contact) = t.force(-0.5 * d, -100.0);
        assert!(contact);
        assert_eq!(f, 0.0);
        // Progressive: stiffer in compression than the linear part alone.
        let (f1, _) = t.force(0.01, 0.0);
        assert!(f1 > t.static_force + 2e5 * 0.01);
    }

    #[test]
    fn bad_tire_parameters_name_the_key() {
        let e = Tire::new("rl", -1.0, 0.0, 0.0, 100.0).unwrap_err();
        assert!(e.to_string().contains("corner.rl.tire_stiffness"));
    }
}
