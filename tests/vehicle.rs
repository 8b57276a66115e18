//! Tests of the vehicle layer: file validation, parameter registry, the rig-mode model
//! against independent references (scipy DOP853, analytic modal frequencies, energy), the
//! forward sensitivities against central differences, non-linear corners, `roadsim simulate`.

mod support;
use support::{data_path, fixture_path, roadsim};

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use roadsim::signal::lti::CubicHold;
use roadsim::vehicle::model::{
    self, simulate_states, simulate_with_sensitivities, Channel, RigModel, Simulator,
};
use roadsim::vehicle::params::{FreeSet, ParamId};
use roadsim::vehicle::{nonlinear, Vehicle, VehicleError};

fn load(name: &str) -> Vehicle {
    let p = data_path(name);
    let text = std::fs::read_to_string(&p).unwrap();
    Vehicle::from_toml(&text, &p).unwrap()
}

fn m151() -> Vehicle {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    Vehicle::from_toml(&text, &p).unwrap()
}

/// A committed CSV (header + numeric rows) as named columns.
fn read_csv(name: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    support::read_csv(data_path(name))
}

fn col<'a>(names: &[String], cols: &'a [Vec<f64>], name: &str) -> &'a [f64] {
    &cols[names.iter().position(|n| n == name).unwrap()]
}

/// A vehicle's spindle inputs `u_<corner>` from a reference record and its sample interval.
fn record_inputs<'a>(v: &Vehicle, names: &[String], cols: &'a [Vec<f64>]) -> (Vec<&'a [f64]>, f64) {
    let t = col(names, cols, "t");
    let u = v
        .input_columns()
        .iter()
        .map(|c| col(names, cols, c))
        .collect();
    (u, t[1] - t[0])
}

fn rel_rms(a: &[f64], b: &[f64]) -> f64 {
    let e: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let r: f64 = b.iter().map(|y| y * y).sum();
    (e / r).sqrt()
}

// ---------------------------------------------------------------------------------------
// Accuracy against the independent scipy reference (tests/reference/vehicle_rk.py).

/// The exact cubic-hold simulation matches DOP853 (rtol 1e-11) on analytic inputs to 1e-3
/// relative r.m.s. on every channel at 500 Hz (issue 3). Measured (printed with
/// --nocapture): 1.3e-8 to 2.4e-8 on displacements, 2.1e-7 to 6.9e-7 on accelerations
/// (1.4e-7 to 2.6e-7 and 1.9e-5 to 7.5e-5 with the former 4-point Lagrange hold).
#[test]
fn linear_model_matches_scipy_reference() {
    let v = load("vehicle_rk.toml");
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let (u, dt) = record_inputs(&v, &names, &cols);
    let channels = Channel::all(&v);
    let y = model::simulate(&v, dt, &u, &channels).unwrap();
    for (ch, yi) in channels.iter().zip(&y) {
        let name = ch.name(&v);
        let e = rel_rms(yi, col(&names, &cols, &name));
        eprintln!("cubic hold vs DOP853: {name:12} relative rms error {e:.3e}");
        assert!(e < 1e-3, "{name}: {e}");
    }
    // Every third sample of the same record (166.7 Hz, content to 0.12 of the rate): the
    // Hermite hold with sixth-order slopes keeps the accelerations within 1e-3 (measured
    // 1.5e-4 to 6.1e-4; the former 4-point Lagrange hold was off by 1.5e-3 to 4.5e-3).
    let cols: Vec<Vec<f64>> = cols
        .iter()
        .map(|c| c.iter().step_by(3).copied().collect())
        .collect();
    let (u, dt) = record_inputs(&v, &names, &cols);
    let y = model::simulate(&v, dt, &u, &channels).unwrap();
    for (ch, yi) in channels.iter().zip(&y) {
        let name = ch.name(&v);
        let e = rel_rms(yi, col(&names, &cols, &name));
        eprintln!("every third sample: {name:12} relative rms error {e:.3e}");
        assert!(e < 1e-3, "{name}: {e}");
    }
}

/// The specialised simulator against the generic `signal::lti::CubicHold` (an independent
/// exact discretisation, with 4-point Lagrange windows) on the same state space, driven by
/// the simulator's own input reconstruction (the cubic Hermite interpolant with sixth-order
/// slopes, `nonlinear::refined_inputs`) sampled 8 times as finely, which the generic hold
/// then follows to about 1e-9: the two agree to 1e-8 on every degree of freedom. A naive
/// finite difference of u (backward difference fed as the damper velocity) is biased by far
/// more.
#[test]
fn simulator_agrees_with_generic_cubic_hold_and_beats_naive_difference() {
    let v = load("vehicle_rk.toml");
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let (u, dt) = record_inputs(&v, &names, &cols);
    let states = simulate_states(&v, dt, &u).unwrap();
    let m = RigModel::new(&v);
    let (a, b, e) = m.state_space();
    let fine = nonlinear::refined_inputs(&u, dt, 8);
    let uf: Vec<&[f64]> = fine.inputs().iter().map(Vec::as_slice).collect();
    let sys = CubicHold::new(&a, &b, Some(&e), dt / 8.0).unwrap();
    let mut generic = vec![[0.0; 6]; uf[0].len()];
    sys.simulate(&[0.0; 6], &uf, |k, x| generic[k].copy_from_slice(x))
        .unwrap();
    for j in 0..3 {
        let s: Vec<f64> = states.iter().map(|x| x[j]).collect();
        let g: Vec<f64> = generic.iter().step_by(8).map(|x| x[j]).collect();
        let e = rel_rms(&s, &g);
        eprintln!("dof {j}: simulator vs generic hold on the refined input {e:.3e}");
        assert!(e < 1e-9, "dof {j}: {e}");
    }
    // Naive: u̇ by backward difference, treated as a second input (no E term).
    let n = u.len();
    let ud: Vec<Vec<f64>> = u
        .iter()
        .map(|c| {
            (0..c.len())
                .map(|k| if k == 0 { 0.0 } else { (c[k] - c[k - 1]) / dt })
                .collect()
        })
        .collect();
    let mut bb = DMatrix::zeros(6, 2 * n);
    bb.view_mut((0, 0), (6, n)).copy_from(&b);
    bb.view_mut((0, n), (6, n)).copy_from(&e);
    let naive_sys = CubicHold::new(&a, &bb, None, dt).unwrap();
    let mut inputs: Vec<&[f64]> = u.clone();
    inputs.extend(ud.iter().map(Vec::as_slice));
    let mut naive = vec![0.0; u[0].len()];
    naive_sys
        .simulate(&[0.0; 6], &inputs, |k, x| naive[k] = x[0])
        .unwrap();
    let exact = col(&names, &cols, "bounce");
    let s: Vec<f64> = states.iter().map(|x| x[0]).collect();
    let e_cubic = rel_rms(&s, exact);
    let e_naive = rel_rms(&naive, exact);
    eprintln!("bounce: cubic {e_cubic:.3e}, naive backward difference {e_naive:.3e}");
    assert!(e_naive > 10.0 * e_cubic, "naive {e_naive} cubic {e_cubic}");
}

/// The non-linear corners (cubic springs, bump stops that engage, asymmetric dampers) against
/// DOP853 on the same model. Measured at 500 Hz: 2.6e-4 to 3.2e-4 on displacements, 5.3e-4 to
/// 5.7e-4 on accelerations (printed with --nocapture; 1.4e-4 to 4.0e-4 before the step
/// corrected for the kinks within it, see `vehicle::nonlinear`); the bound is 2e-3 relative
/// rms.
#[test]
fn nonlinear_matches_scipy_reference() {
    let v = load("vehicle_rk_nonlinear.toml");
    assert!(!v.is_linear());
    let (names, cols) = read_csv("vehicle_rk_nonlinear.csv");
    let (u, dt) = record_inputs(&v, &names, &cols);
    // The bump stops do engage in this record (scipy's states).
    let m = RigModel::new(&v);
    let (b, p, r) = (
        col(&names, &cols, "bounce"),
        col(&names, &cols, "pitch"),
        col(&names, &cols, "roll"),
    );
    let mut engaged = 0;
    for k in 0..u[0].len() {
        for (i, c) in v.corners().iter().enumerate() {
            let g = m.g[i];
            let delta = g[0] * b[k] + g[1] * p[k] + g[2] * r[k] - u[i][k];
            if -delta > c.bumpstop_clearance.unwrap() {
                engaged += 1;
            }
        }
    }
    assert!(
        engaged > 20,
        "bump stops engaged in {engaged} corner-samples"
    );
    let channels = Channel::all(&v);
    let y = nonlinear::simulate(&v, dt, &u, &channels).unwrap();
    let lin = load("vehicle_rk.toml");
    let y_lin = model::simulate(&lin, dt, &u, &channels).unwrap();
    for (i, ch) in channels.iter().enumerate() {
        let name = ch.name(&v);
        let reference = col(&names, &cols, &name);
        let e = rel_rms(&y[i], reference);
        let e_lin = rel_rms(&y_lin[i], reference);
        eprintln!("non-linear vs DOP853: {name:12} {e:.3e} (linear model would be {e_lin:.3e})");
        assert!(e < 2e-3, "{name}: {e}");
        assert!(
            e < 0.2 * e_lin,
            "{name}: non-linearity must matter: {e} vs {e_lin}"
        );
    }
}

/// Stiff bump stops (120 times the springs, 11 mm deep) against DOP853
/// (`tests/reference/vehicle_stiff_stop.py`): the record's 500 Hz step is 9 % off on bounce,
/// which `simulate` once wrote without a word; `simulate` doubles the rate until the
/// solution agrees with its refinement (32 times here) and says so. With the kinks of the
/// stops and dampers corrected for within the step, the step is second order throughout:
/// bounce_acc reads 1.9e-3, 5.0e-4, 1.6e-4 and 6.7e-5 at 16, 32, 64 and 128 times (it read
/// 3.1e-4, 2.1e-4, 2.9e-4 and 7.6e-5 before: first order at the kinks, and not monotone).
/// So the estimate — the difference from the solution at twice the rate — is about 3/4 of
/// the error, and a resolved result is within 4/3 of the tolerance: both are checked
/// (measured: every channel 8.2e-5 to 5.3e-4, the estimate 0.69 of the worst). A record
/// the step resolves (the reference car above) is left at its own rate, bit for bit.
#[test]
fn stiff_bump_stops_are_resolved_by_raising_the_rate() {
    let v = load("vehicle_stiff_stop.toml");
    let (names, cols) = read_csv("vehicle_stiff_stop.csv");
    let (u, dt) = record_inputs(&v, &names, &cols);
    let channels = Channel::all(&v);
    let plain = nonlinear::simulate(&v, dt, &u, &channels).unwrap();
    let bounce = col(&names, &cols, "bounce");
    assert!(
        rel_rms(&plain[0], bounce) > 0.05,
        "the case no longer needs a finer step"
    );
    let (y, res) = nonlinear::simulate_resolved(&v, dt, &u, &channels).unwrap();
    assert!(res.resolved && res.factor == 32, "{res:?}");
    assert!(res.estimated_error <= nonlinear::RESOLVED_TOLERANCE);
    let mut worst: f64 = 0.0;
    for (i, ch) in channels.iter().enumerate() {
        let name = ch.name(&v);
        if name.starts_with("roll") {
            continue; // no roll degree of freedom on the centre line
        }
        let e = rel_rms(&y[i], col(&names, &cols, &name));
        eprintln!("resolved vs DOP853: {name:12} {e:.3e}");
        assert!(e < 4.0 / 3.0 * nonlinear::RESOLVED_TOLERANCE, "{name}: {e}");
        worst = worst.max(e);
    }
    let honesty = res.estimated_error / worst;
    assert!((0.5..=1.0).contains(&honesty), "estimate / error {honesty}");
    // The CLI writes the resolved response at the record's samples and says how.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim.csv");
    let o = roadsim(&[
        "simulate",
        "--vehicle",
        data_path("vehicle_stiff_stop.toml").to_str().unwrap(),
        "--data",
        data_path("vehicle_stiff_stop.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("needed 32 times the record's rate (16000 Hz)"),
        "{err}"
    );
    let (sn, sc) = support::read_csv(&out);
    assert_eq!(sc[0].len(), bounce.len());
    assert_eq!(col(&sn, &sc, "bounce"), y[0].as_slice());
    // Resolved at the record's own rate: exactly the plain simulation.
    let rk = load("vehicle_rk_nonlinear.toml");
    let (rn, rc) = read_csv("vehicle_rk_nonlinear.csv");
    let (ru, rdt) = record_inputs(&rk, &rn, &rc);
    let rch = Channel::all(&rk);
    let (ry, rres) = nonlinear::simulate_resolved(&rk, rdt, &ru, &rch).unwrap();
    assert_eq!(rres.factor, 1, "{rres:?}");
    assert_eq!(ry, nonlinear::simulate(&rk, rdt, &ru, &rch).unwrap());
}

/// The parameter derivatives of a non-linear response converge as the rate rises, onto
/// DOP853's (`tests/reference/vehicle_nonlinear_gradient.py`: central differences of
/// event-split DOP853 solutions of the continuous model). The index is J = r.m.s. of seat_az
/// of `vehicle_rk_nonlinear` (bump stops engaged, asymmetric dampers), its elasticities
/// (p/J) ∂J/∂p by central differences at the relative step 1e-6 of the sensitivity study
/// of the discrete model run at 1, 2, 4 and 16 times the record's 500 Hz. Before the step
/// corrected for the kinks within it, the elasticities wandered as the rate rose (the
/// fl damper's read −3.70e-2, −3.62e-2, −3.62e-2, −3.67e-2 at 1, 2, 4, 8 times; the body
/// mass's 5.3e-3, 4.7e-3 and 3.0e-3 of the largest elasticity off at 1, 2, 4 times): the
/// error of a kink's step depended on where in the step the kink fell. Errors are counted
/// beyond the reference's own uncertainty (its `error_estimate`) as fractions of the largest
/// elasticity; measured (printed with --nocapture) at the bounds.
#[test]
fn nonlinear_elasticities_converge_to_dop853_differences() {
    let v = load("vehicle_rk_nonlinear.toml");
    let (names, cols) = read_csv("vehicle_rk_nonlinear.csv");
    let (u, dt) = record_inputs(&v, &names, &cols);
    let text = std::fs::read_to_string(data_path("vehicle_nonlinear_gradient.json")).unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let j_ref = reference["j"].as_f64().unwrap();
    let params: Vec<(String, f64, f64)> = reference["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["elasticity"].as_f64().unwrap(),
                p["error_estimate"].as_f64().unwrap(),
            )
        })
        .collect();
    let largest = params.iter().fold(0.0_f64, |m, p| m.max(p.1.abs()));
    let ch = [Channel::SensorAz(0)];
    let rms = |a: &[f64]| (a.iter().map(|x| x * x).sum::<f64>() / a.len() as f64).sqrt();
    let mut worst = Vec::new();
    for factor in [1usize, 2, 4, 16] {
        let fine = nonlinear::refined_inputs(&u, dt, factor);
        let j = |veh: &Vehicle| rms(&nonlinear::simulate_refined(veh, dt, &fine, &ch).unwrap()[0]);
        let j0 = j(&v);
        let mut w: f64 = 0.0;
        for (name, e_ref, e_err) in &params {
            let id = v.param(name).unwrap();
            let x = v.get(id);
            let h = 1e-6 * x.abs();
            let at = |d: f64| {
                let mut a = v.clone();
                a.set(id, x + d).unwrap();
                j(&a)
            };
            let e = (at(h) - at(-h)) / (2.0 * h) * x / j0;
            // Beyond the reference's own uncertainty, as a fraction of the largest elasticity.
            let err = ((e - e_ref).abs() - e_err).max(0.0) / largest;
            eprintln!(
                "{factor}x {name:30} {e:+.6e} reference {e_ref:+.6e} (± {e_err:.1e}): {err:.2e} of the largest"
            );
            w = w.max(err);
        }
        let j_err = (j0 - j_ref).abs() / j_ref;
        eprintln!("{factor}x J {j0:.10e} ({j_err:.1e} off); worst elasticity error {w:.2e}");
        if factor == 16 {
            assert!(j_err < 1e-6, "J {j_err}");
        }
        worst.push(w);
    }
    // Measured 1.2e-3, 5.6e-4, 1.0e-4 and 8.9e-6 of the largest elasticity (0.30) at 1, 2, 4
    // and 16 times; before the kink correction 7.3e-3, 4.8e-3, 2.9e-3 and 1.1e-3.
    assert!(worst[0] < 2e-3, "{worst:?}");
    assert!(
        worst[1] < worst[0] && worst[2] < 0.5 * worst[1],
        "{worst:?}"
    );
    assert!(worst[2] < 2e-4 && worst[3] < 2e-5, "{worst:?}");
}

/// With every non-linear key present but zero (rebound = bump), the non-linear integrator
/// takes exactly the linear step: its positions are bit for bit those of the linear model's
/// per-sample path (`simulate_states`, the physical basis), and every channel is the linear
/// simulator's to rounding.
#[test]
fn nonlinear_reduces_exactly_to_linear() {
    let lin = load("vehicle_rk.toml");
    let mut nl = lin.file().clone();
    for c in &mut nl.corners {
        c.spring_cubic = Some(0.0);
        c.bumpstop_clearance = Some(0.01);
        c.bumpstop_rate = Some(0.0);
        c.damper_rebound = Some(c.damper);
    }
    let nl = Vehicle::new(nl, Path::new("zero-nonlinear.toml")).unwrap();
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let dt = cols[0][1] - cols[0][0];
    // Start off equilibrium (u[0] ≠ 0) as well.
    let u: Vec<Vec<f64>> = lin
        .input_columns()
        .iter()
        .map(|c| col(&names, &cols, c).iter().map(|v| v + 0.003).collect())
        .collect();
    let u: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
    let channels = Channel::all(&lin);
    let a = model::simulate(&lin, dt, &u, &channels).unwrap();
    let b = nonlinear::simulate(&nl, dt, &u, &channels).unwrap();
    let states = simulate_states(&lin, dt, &u).unwrap();
    for (i, ch) in [Channel::Bounce, Channel::Pitch, Channel::Roll]
        .iter()
        .enumerate()
    {
        let at = channels.iter().position(|c| c == ch).unwrap();
        let q: Vec<f64> = states.iter().map(|x| x[i]).collect();
        assert_eq!(b[at], q, "{}", ch.name(&lin));
    }
    // The two evaluate the same discretisation in different bases (the linear simulator's
    // recursion runs in the body's modal basis), so they agree to rounding: measured 1e-14
    // to 6e-14 of each channel's peak. Any difference of scheme (the hold, Q, the kink
    // correction) would show at 1e-6 or more.
    for (ch, (x, y)) in channels.iter().zip(a.iter().zip(&b)) {
        let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = x
            .iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(
            err <= 1e-12 * scale,
            "{}: {err:e} of {scale:e}",
            ch.name(&lin)
        );
    }
}

// ---------------------------------------------------------------------------------------
// Physics checks.

/// Constant spindle displacements: the body stays at the static equilibrium, which balances
/// the corner forces and moments (checked corner by corner), with zero accelerations.
#[test]
fn static_equilibrium_under_constant_input() {
    let v = load("vehicle_rk.toml");
    let uc = [0.01, -0.004, 0.006, 0.002];
    let cols: Vec<Vec<f64>> = uc.iter().map(|&x| vec![x; 200]).collect();
    let u: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let ch = Channel::all(&v);
    let y = model::simulate(&v, 0.002, &u, &ch).unwrap();
    let (z, th, ph) = (y[0][0], y[1][0], y[2][0]);
    // Force and moment balance from the corner forces.
    let b = v.body();
    let (mut fz, mut my, mut mx) = (0.0, 0.0, 0.0);
    for (c, &ui) in v.corners().iter().zip(&uc) {
        let (a, bb) = (c.x - b.cg_x, c.y - b.cg_y);
        let f = -c.spring * (z - a * th + bb * ph - ui);
        fz += f;
        my += -a * f;
        mx += bb * f;
    }
    assert!(
        fz.abs() < 1e-9 && my.abs() < 1e-9 && mx.abs() < 1e-9,
        "{fz} {my} {mx}"
    );
    for (i, c) in ch.iter().enumerate() {
        let first = y[i][0];
        for &yk in &y[i] {
            if c.is_acceleration() {
                assert!(yk.abs() < 1e-9, "{}: {yk}", c.name(&v));
            } else {
                assert!(
                    (yk - first).abs() < 1e-12,
                    "{}: {yk} vs {first}",
                    c.name(&v)
                );
            }
        }
    }
    // Equal displacement at every corner: pure translation.
    let cols: Vec<Vec<f64>> = (0..4).map(|_| vec![0.02; 50]).collect();
    let u: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let y = model::simulate(&v, 0.002, &u, &[Channel::Bounce, Channel::Pitch]).unwrap();
    assert!((y[0][49] - 0.02).abs() < 1e-14 && y[1][49].abs() < 1e-14);
}

/// A left-right symmetric vehicle (the M151 fixture) driven in phase on both sides does
/// not roll; driven in anti-phase it does not bounce or pitch.
#[test]
fn symmetric_vehicle_in_phase_does_not_roll() {
    let v = m151();
    let dt = 0.002;
    let n = 1500;
    let front: Vec<f64> = (0..n)
        .map(|k| 0.01 * (2.0 * std::f64::consts::PI * 1.7 * k as f64 * dt).sin())
        .collect();
    let rear: Vec<f64> = (0..n)
        .map(|k| 0.008 * (2.0 * std::f64::consts::PI * 3.1 * k as f64 * dt + 0.4).sin())
        .collect();
    let ch = [
        Channel::Bounce,
        Channel::Pitch,
        Channel::Roll,
        Channel::RollAcc,
    ];
    let y = model::simulate(&v, dt, &[&front, &front, &rear, &rear], &ch).unwrap();
    let peak = |s: &[f64]| s.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(peak(&y[0]) > 1e-3 && peak(&y[1]) > 1e-4);
    assert!(
        peak(&y[2]) < 1e-15 && peak(&y[3]) < 1e-12,
        "roll {}",
        peak(&y[2])
    );
    let neg: Vec<f64> = front.iter().map(|x| -x).collect();
    let y = model::simulate(&v, dt, &[&front, &neg, &front, &neg], &ch).unwrap();
    assert!(peak(&y[2]) > 1e-3);
    assert!(peak(&y[0]) < 1e-15 && peak(&y[1]) < 1e-15);
}

/// Two-corner half car: the simulated free vibration (damping 1e-6 N s/m) contains exactly
/// the two analytic bounce/pitch natural frequencies (Wong, Theory of Ground Vehicles §7.3):
/// ω² = ½[(α + γ/r²) ± √((α − γ/r²)² + 4β²/r²)], α = (k₁+k₂)/m, β = (k₂l₂ − k₁l₁)/m,
/// γ = (k₁l₁² + k₂l₂²)/m, r² = I/m. Frequencies are extracted from the samples by the
/// two-mode linear recurrence y[k+4] + y[k] = S (y[k+3] + y[k+1]) − (2 + P) y[k+2].
#[test]
fn half_car_modal_frequencies_match_analytic() {
    let text = r#"
name = "half car"
[body]
mass = 600.0
ixx = 100.0
iyy = 900.0
cg_x = -1.1
cg_y = 0.0
[[corner]]
name = "f"
x = 0.0
y = 0.0
spring = 20000.0
damper = 1e-6
unsprung_mass = 40.0
tire_stiffness = 200000.0
tire_damping = 100.0
[[corner]]
name = "r"
x = -2.6
y = 0.0
spring = 26000.0
damper = 1e-6
unsprung_mass = 40.0
tire_stiffness = 200000.0
tire_damping = 100.0
"#;
    let v = Vehicle::from_toml(text, Path::new("half.toml")).unwrap();
    let (m, i, k1, k2, l1, l2): (f64, f64, f64, f64, f64, f64) =
        (600.0, 900.0, 20000.0, 26000.0, 1.1, 1.5);
    let alpha = (k1 + k2) / m;
    let beta = (k2 * l2 - k1 * l1) / m;
    let gamma = (k1 * l1 * l1 + k2 * l2 * l2) / m;
    let r2 = i / m;
    let disc = ((alpha - gamma / r2).powi(2) + 4.0 * beta * beta / r2).sqrt();
    let w_lo = (0.5 * (alpha + gamma / r2 - disc)).sqrt();
    let w_hi = (0.5 * (alpha + gamma / r2 + disc)).sqrt();
    // A coarse step keeps the frequency extraction well conditioned (the discretisation is
    // exact for free vibration at any step).
    let dt = 0.04;
    let n = 2000;
    let mut uf = vec![0.0; n];
    uf[0] = 0.02; // start at equilibrium with the front raised, then release
    let ur = vec![0.0; n];
    let y = model::simulate(&v, dt, &[&uf, &ur], &[Channel::Bounce, Channel::Roll]).unwrap();
    assert!(
        y[1].iter().all(|&r| r == 0.0),
        "roll is inert for a centre-line half car"
    );
    let y = &y[0][10..];
    // Least squares for S, P.
    let rows = y.len() - 4;
    let a = DMatrix::from_fn(rows, 2, |k, j| {
        if j == 0 {
            y[k + 3] + y[k + 1]
        } else {
            -y[k + 2]
        }
    });
    let b = DMatrix::from_fn(rows, 1, |k, _| y[k + 4] + y[k] + 2.0 * y[k + 2]);
    let sol = a.svd(true, true).solve(&b, 1e-14).unwrap();
    let (s, p) = (sol[0], sol[1]);
    let d = (s * s - 4.0 * p).sqrt();
    let c = [(s + d) / 2.0, (s - d) / 2.0];
    let w: Vec<f64> = c.iter().map(|c| (c / 2.0).acos() / dt).collect();
    let (lo, hi) = (w[0].min(w[1]), w[0].max(w[1]));
    eprintln!("half car: {lo:.6} / {w_lo:.6} rad/s, {hi:.6} / {w_hi:.6} rad/s");
    assert!((lo - w_lo).abs() / w_lo < 1e-6, "{lo} vs {w_lo}");
    assert!((hi - w_hi).abs() / w_hi < 1e-6, "{hi} vs {w_hi}");
}

/// Passivity: with the spindles held still, the stored energy ½q̇ᵀMq̇ + ½Σk δ² never
/// increases from sample to sample, and decays; while driven, the energy balance
/// E(T) − E(0) = ∫ Σ F_i u̇_i − Σ c_i δ̇_i² dt holds (Simpson at 10 kHz).
#[test]
fn passivity_and_energy_balance() {
    let v = load("vehicle_rk.toml");
    let m = RigModel::new(&v);
    let energy = |x: &[f64; 6], u: &[f64]| -> f64 {
        let kin =
            0.5 * (m.mass[0] * x[3] * x[3] + m.mass[1] * x[4] * x[4] + m.mass[2] * x[5] * x[5]);
        let pot: f64 = v
            .corners()
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let d = m.g[i][0] * x[0] + m.g[i][1] * x[1] + m.g[i][2] * x[2] - u[i];
                0.5 * c.spring * d * d
            })
            .sum();
        kin + pot
    };
    // Free decay from a deflected equilibrium.
    let n = 3000;
    let cols: Vec<Vec<f64>> = [0.02, -0.01, 0.0, 0.015]
        .iter()
        .map(|&x0| (0..n).map(|k| if k == 0 { x0 } else { 0.0 }).collect())
        .collect();
    let u: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let xs = simulate_states(&v, 0.002, &u).unwrap();
    let zero = [0.0; 4];
    let e: Vec<f64> = xs.iter().map(|x| energy(x, &zero)).collect();
    for k in 4..n - 1 {
        assert!(
            e[k + 1] <= e[k] * (1.0 + 1e-12),
            "energy grew at {k}: {} -> {}",
            e[k],
            e[k + 1]
        );
    }
    assert!(e[n - 1] < 1e-3 * e[4]);
    // Driven energy balance.
    let dt = 1e-4;
    let n = 20001;
    let f = [1.3, 2.9, 4.1, 7.7];
    let uu: Vec<Vec<f64>> = f
        .iter()
        .map(|&fi| {
            (0..n)
                .map(|k| 0.01 * (2.0 * std::f64::consts::PI * fi * k as f64 * dt).sin())
                .collect()
        })
        .collect();
    let ud: Vec<Vec<f64>> = f
        .iter()
        .map(|&fi| {
            let w = 2.0 * std::f64::consts::PI * fi;
            (0..n)
                .map(|k| 0.01 * w * (w * k as f64 * dt).cos())
                .collect()
        })
        .collect();
    let u: Vec<&[f64]> = uu.iter().map(Vec::as_slice).collect();
    let xs = simulate_states(&v, dt, &u).unwrap();
    let power: Vec<f64> = (0..n)
        .map(|k| {
            let x = &xs[k];
            v.corners()
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let g = m.g[i];
                    let d = g[0] * x[0] + g[1] * x[1] + g[2] * x[2] - uu[i][k];
                    let dd = g[0] * x[3] + g[1] * x[4] + g[2] * x[5] - ud[i][k];
                    let force = -c.spring * d - c.damper * dd;
                    force * ud[i][k] - c.damper * dd * dd
                })
                .sum()
        })
        .collect();
    let mut integral = 0.0;
    for k in (0..n - 2).step_by(2) {
        integral += dt / 3.0 * (power[k] + 4.0 * power[k + 1] + power[k + 2]);
    }
    let u_end: Vec<f64> = uu.iter().map(|c| c[n - 1]).collect();
    let de = energy(&xs[n - 1], &u_end) - energy(&xs[0], &[0.0; 4]);
    let scale = power.iter().map(|p| p.abs()).sum::<f64>() * dt;
    assert!(
        (de - integral).abs() < 1e-6 * scale,
        "ΔE {de} vs ∫P {integral} (scale {scale})"
    );
}

// ---------------------------------------------------------------------------------------
// Sensitivities.

/// Forward sensitivities of every channel to every kind of parameter (spring, damper,
/// mass, inertias, CG, corner x/y, a tied group) match central differences of the
/// simulation, including a start off equilibrium (u[0] ≠ 0).
#[test]
fn sensitivities_match_central_differences() {
    let v = load("vehicle_rk.toml");
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let dt = cols[0][1] - cols[0][0];
    let len = 800;
    let uu: Vec<Vec<f64>> = v
        .input_columns()
        .iter()
        .map(|c| {
            col(&names, &cols, c)[..len]
                .iter()
                .map(|x| x + 0.004)
                .collect()
        })
        .collect();
    let u: Vec<&[f64]> = uu.iter().map(Vec::as_slice).collect();
    let channels = Channel::all(&v);
    let names_p = [
        "corner.fl.spring",
        "corner.rr.damper",
        "body.mass",
        "body.ixx",
        "body.iyy",
        "body.cg_x",
        "body.cg_y",
        "corner.fr.x",
        "corner.rl.y",
        "corner.fl.tire_stiffness",
    ];
    let mut groups: Vec<Vec<ParamId>> = names_p.iter().map(|n| vec![v.param(n).unwrap()]).collect();
    groups.push(vec![
        v.param("corner.fl.damper").unwrap(),
        v.param("corner.fr.damper").unwrap(),
    ]);
    check_central_differences(&v, dt, &u, &channels, &groups, &["tire_stiffness"]);
}

/// Every group's forward sensitivities of every channel against central differences of the
/// simulation (max error ≤ 1e-5 of the larger of the two): a channel may have zero
/// sensitivity only to a parameter whose name ends with one of `inert` (or for a channel
/// with a name in it, e.g. "roll" of a vehicle whose roll is fixed).
fn check_central_differences(
    v: &Vehicle,
    dt: f64,
    u: &[&[f64]],
    channels: &[Channel],
    groups: &[Vec<ParamId>],
    inert: &[&str],
) {
    let len = u[0].len();
    let jac = simulate_with_sensitivities(v, dt, u, channels, groups)
        .unwrap()
        .jacobian;
    for (gi, group) in groups.iter().enumerate() {
        let p0 = v.get(group[0]);
        let h = if p0.abs() > 1.0 {
            1e-5 * p0.abs()
        } else {
            1e-6
        };
        let run = |delta: f64| {
            let mut w = v.clone();
            for &p in group {
                w.set(p, v.get(p) + delta).unwrap();
            }
            model::simulate(&w, dt, u, channels).unwrap()
        };
        let (yp, ym) = (run(h), run(-h));
        for (ci, ch) in channels.iter().enumerate() {
            let fd: Vec<f64> = (0..len)
                .map(|k| (yp[ci][k] - ym[ci][k]) / (2.0 * h))
                .collect();
            let an = &jac[gi][ci];
            let scale = fd
                .iter()
                .chain(an.iter())
                .fold(0.0_f64, |a, x| a.max(x.abs()));
            let err = an
                .iter()
                .zip(&fd)
                .fold(0.0_f64, |a, (x, y)| a.max((x - y).abs()));
            let name = v.param_name(group[0]);
            let chn = ch.name(v);
            if scale == 0.0 {
                assert!(
                    inert.iter().any(|s| name.ends_with(s) || chn.contains(s)),
                    "{name} / {chn}: no sensitivity"
                );
                continue;
            }
            assert!(
                err <= 1e-5 * scale,
                "{name} / {chn}: err {err} scale {scale}"
            );
        }
    }
}

/// Forward sensitivities against central differences on layouts unlike the fixtures, with
/// channels picked in a mixed order (so the output tiles are made differently) and
/// parameters of every kind (∂q̈'s direct part of rank one, two and three): a two-corner
/// half car on the centre line (roll fixed), a three-corner vehicle with the CG off the
/// centre line and two sensors, and a six-corner vehicle on three axles.
#[test]
fn sensitivities_match_central_differences_on_other_layouts() {
    let base = load("vehicle_rk.toml");
    let proto = base.file().corners[0].clone();
    let corner = |name: &str, x: f64, y: f64, k: f64, c: f64| {
        let mut q = proto.clone();
        q.name = name.into();
        (q.x, q.y, q.spring, q.damper) = (x, y, k, c);
        q
    };
    let sensor = |name: &str, x: f64, y: f64| roadsim::vehicle::file::Sensor {
        name: name.into(),
        x,
        y,
    };
    use Channel::*;
    let half = (
        vec![
            corner("f", 0.0, 0.0, 30000.0, 2200.0),
            corner("r", -2.5, 0.0, 36000.0, 2600.0),
        ],
        vec![sensor("seat", -0.6, 0.0)],
        (800.0, 300.0, 1500.0, -1.1, 0.0),
        vec![SensorAz(0), Pitch, BounceAcc, Bounce, PitchAcc, SensorZ(0)],
        vec![
            "corner.f.spring",
            "corner.r.damper",
            "body.mass",
            "body.iyy",
            "body.cg_x",
            "corner.r.x",
        ],
    );
    let tri = (
        vec![
            corner("f", 0.0, 0.0, 40000.0, 2500.0),
            corner("rl", -2.0, 0.7, 30000.0, 2000.0),
            corner("rr", -2.0, -0.7, 31000.0, 2100.0),
        ],
        vec![sensor("seat", -1.0, 0.3), sensor("rear", -2.2, -0.4)],
        (900.0, 350.0, 1400.0, -1.3, 0.05),
        vec![
            Roll,
            SensorZ(1),
            BounceAcc,
            SensorAz(0),
            Pitch,
            RollAcc,
            SensorAz(1),
        ],
        vec![
            "corner.rl.spring",
            "corner.f.damper",
            "body.ixx",
            "body.cg_x",
            "body.cg_y",
            "corner.rr.y",
            "corner.f.x",
        ],
    );
    let six = (
        (0..6)
            .map(|i| {
                let y = if i % 2 == 0 { 0.9 } else { -0.9 };
                let k = 60000.0 + 5000.0 * i as f64;
                corner(&format!("a{i}"), -1.4 * (i / 2) as f64, y, k, 4000.0)
            })
            .collect(),
        vec![sensor("cab", -0.3, 0.4)],
        (3000.0, 1500.0, 5000.0, -1.5, -0.03),
        vec![
            SensorAz(0),
            RollAcc,
            PitchAcc,
            BounceAcc,
            SensorZ(0),
            Roll,
            Pitch,
            Bounce,
        ],
        vec![
            "corner.a3.spring",
            "corner.a4.damper",
            "body.mass",
            "body.iyy",
            "body.cg_y",
            "corner.a5.x",
        ],
    );
    let dt = 2e-3;
    for (corners, sensors, (mass, ixx, iyy, cg_x, cg_y), channels, names) in [half, tri, six] {
        let mut f = base.file().clone();
        (f.corners, f.sensors, f.fit) = (corners, sensors, None);
        (f.body.mass, f.body.ixx, f.body.iyy) = (mass, ixx, iyy);
        (f.body.cg_x, f.body.cg_y) = (cg_x, cg_y);
        let v = Vehicle::new(f, Path::new("layout.toml")).unwrap();
        let uu: Vec<Vec<f64>> = (0..v.corners().len())
            .map(|c| {
                (0..700)
                    .map(|k| {
                        let t = k as f64 * dt;
                        let c = c as f64;
                        0.004
                            + 0.01 * (std::f64::consts::TAU * (1.1 + 0.4 * c) * t).sin()
                            + 0.002 * (std::f64::consts::TAU * (7.0 + c) * t + c).cos()
                    })
                    .collect()
            })
            .collect();
        let u: Vec<&[f64]> = uu.iter().map(Vec::as_slice).collect();
        let mut groups: Vec<Vec<ParamId>> =
            names.iter().map(|n| vec![v.param(n).unwrap()]).collect();
        let (a, b) = (&v.corners()[0].name, &v.corners()[1].name);
        groups.push(vec![
            v.param(&format!("corner.{a}.spring")).unwrap(),
            v.param(&format!("corner.{b}.damper")).unwrap(),
        ]);
        // The half car's roll is fixed, and nothing there moves it.
        let inert: &[&str] = if v.corners().len() == 2 {
            &["roll"]
        } else {
            &[]
        };
        check_central_differences(&v, dt, &u, &channels, &groups, inert);
    }
}

/// The reusable simulator gives the same results run after run (no hidden state) and for
/// a changed vehicle the same as a fresh simulator.
#[test]
fn simulator_is_reusable() {
    let v = load("vehicle_rk.toml");
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let (u, dt) = record_inputs(&v, &names, &cols);
    let ch = Channel::all(&v);
    let groups = FreeSet::resolve(&m151_like(&v), None).unwrap().groups();
    let mut sim = Simulator::new(&v, dt, u[0].len(), &ch, &groups).unwrap();
    let mut y1 = vec![0.0; sim.outputs_len()];
    let mut j1 = vec![0.0; sim.jacobian_len()];
    sim.run(&v, &u, &mut y1, Some(&mut j1)).unwrap();
    let mut w = v.clone();
    w.set_by_name("corner.fl.spring", 25000.0).unwrap();
    let mut y2 = vec![0.0; sim.outputs_len()];
    sim.run(&w, &u, &mut y2, None).unwrap();
    let mut y3 = vec![0.0; sim.outputs_len()];
    let mut j3 = vec![0.0; sim.jacobian_len()];
    sim.run(&v, &u, &mut y3, Some(&mut j3)).unwrap();
    assert_eq!(y1, y3);
    assert_eq!(j1, j3);
    assert_ne!(y1, y2);
    // Buffer size errors are reported, not panics.
    assert!(sim.run(&v, &u, &mut [0.0; 3], None).is_err());
    assert!(sim.run(&v, &u[..3], &mut y1, None).is_err());
}

fn m151_like(v: &Vehicle) -> Vehicle {
    // vehicle_rk with the M151 [fit] table.
    let mut f = v.file().clone();
    f.fit = m151().file().fit.clone();
    Vehicle::new(f, v.path()).unwrap()
}

// ---------------------------------------------------------------------------------------
// Registry.

#[test]
fn registry_names_globs_get_set() {
    let mut v = m151();
    assert_eq!(v.parameters().len(), 5 + 4 * 7);
    let id = v.param("corner.rl.spring").unwrap();
    assert_eq!(v.param_name(id), "corner.rl.spring");
    assert_eq!(v.get(id), 33000.0);
    v.set(id, 35000.0).unwrap();
    assert_eq!(v.get(id), 35000.0);
    assert!(v.to_toml().contains("35000"));
    assert!(v.set(id, -1.0).is_err());
    assert!(v.set(v.param("body.mass").unwrap(), 0.0).is_err());
    assert!(v.set(v.param("body.cg_x").unwrap(), -0.5).is_ok());
    assert_eq!(v.expand("corner.*.damper", "t").unwrap().len(), 4);
    assert_eq!(v.expand("corner.fl.*", "t").unwrap().len(), 7);
    assert_eq!(v.expand("body.*", "t").unwrap().len(), 5);
    assert!(v.expand("*", "t").is_err());
    assert!(v.expand("corner.*.spring_cubic", "t").is_err());
    assert!(v.param("corner.xx.spring").is_err());
    // Round trip through TOML.
    let back = Vehicle::from_toml(&v.to_toml(), Path::new("back.toml")).unwrap();
    assert_eq!(back.file(), v.file());
}

#[test]
fn bounds_most_specific_match_wins_and_ties_resolve() {
    let mut text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml"))
            .unwrap();
    text.push_str(
        "\"corner.fl.*\" = [-1e6, 1e6]\n\"corner.fl.spring\" = [29000.0, 31000.0]\n\
         [fit.tie]\n\"corner.fr.damper\" = \"corner.fl.damper\"\n\
         \"corner.rr.damper\" = \"corner.rl.damper\"\n",
    );
    let v = Vehicle::from_toml(&text, Path::new("m.toml")).unwrap();
    let b = |n: &str| v.bounds(v.param(n).unwrap());
    assert_eq!(
        (b("corner.fl.spring").lo, b("corner.fl.spring").hi),
        (29000.0, 31000.0)
    );
    // corner.fl.* beats corner.*.damper; its lower end is cut to the valid range of a rate
    // (a fit that wants a non-positive damper then ends at, and reports, the bound 0).
    assert_eq!(
        (b("corner.fl.damper").lo, b("corner.fl.damper").hi),
        (0.0, 1e6)
    );
    assert_eq!(b("corner.fr.damper").lo, 100.0);
    assert_eq!(b("body.ixx").lo, 0.0); // default for a positive field
    assert_eq!(b("corner.fl.x").lo, -1e6);
    assert_eq!(b("corner.fr.x").lo, f64::NEG_INFINITY);
    let free = FreeSet::resolve(&v, None).unwrap();
    let names = free.names();
    assert!(names.contains(&"corner.fl.damper".to_string()));
    assert!(!names.contains(&"corner.fr.damper".to_string()));
    assert_eq!(names.len(), 4 + 2 + 2);
    let fl = free
        .params
        .iter()
        .find(|p| p.name == "corner.fl.damper")
        .unwrap();
    assert_eq!(fl.followers, vec![v.param("corner.fr.damper").unwrap()]);
    let mut w = v.clone();
    let mut x = free.values(&v);
    let i = names.iter().position(|n| n == "corner.fl.damper").unwrap();
    x[i] = 2000.0;
    free.apply(&mut w, &x).unwrap();
    assert_eq!(w.get(w.param("corner.fr.damper").unwrap()), 2000.0);
    // Override list.
    let o = FreeSet::resolve(&v, Some(&["body.*".to_string()])).unwrap();
    assert_eq!(o.len(), 5);
    assert!(FreeSet::resolve(&v, Some(&["corner.*.nothing".to_string()])).is_err());
}

// ---------------------------------------------------------------------------------------
// Error paths of the vehicle file: one line naming the key and the file.

fn m151_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml"))
        .unwrap()
}

fn err_of(text: &str) -> String {
    let e: VehicleError = Vehicle::from_toml(text, Path::new("bad/v.toml")).unwrap_err();
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "one line: {msg}");
    assert!(msg.contains("bad/v.toml"), "names the file: {msg}");
    msg
}

fn expect(text: &str, parts: &[&str]) {
    let msg = err_of(text);
    for p in parts {
        assert!(msg.contains(p), "`{msg}` should contain `{p}`");
    }
}

#[test]
fn error_unknown_top_level_key() {
    expect(
        &format!("colour = 1\n{}", m151_text()),
        &["`colour`", "unknown key"],
    );
}

#[test]
fn error_unknown_body_key() {
    expect(
        &m151_text().replace("ixx = 420.0", "ixx = 420.0\nizz = 1.0"),
        &["`body.izz`", "unknown"],
    );
}

#[test]
fn error_unknown_corner_key() {
    expect(
        &m151_text().replacen("spring = 30000.0", "spring = 30000.0\nsprung = 1.0", 1),
        &["`corner.fl.sprung`", "unknown"],
    );
}

#[test]
fn error_unknown_fit_key() {
    expect(
        &m151_text().replace("[fit]\n", "[fit]\nfree_all = true\n"),
        &["`fit.free_all`"],
    );
}

#[test]
fn error_missing_key() {
    expect(
        &m151_text().replace("iyy = 1650.0\n", ""),
        &["`body.iyy`", "missing"],
    );
}

#[test]
fn error_wrong_type() {
    expect(
        &m151_text().replace("mass = 1050.0", "mass = \"heavy\""),
        &["`body.mass`", "number"],
    );
}

#[test]
fn error_toml_syntax() {
    expect(&m151_text().replace("[body]", "[body"), &["line"]);
}

#[test]
fn error_non_positive_mass() {
    expect(
        &m151_text().replace("mass = 1050.0", "mass = 0.0"),
        &["`body.mass`", "positive"],
    );
}

#[test]
fn error_non_positive_inertia() {
    expect(
        &m151_text().replace("ixx = 420.0", "ixx = -420.0"),
        &["`body.ixx`", "positive"],
    );
}

#[test]
fn error_non_positive_spring_rate() {
    expect(
        &m151_text().replacen("spring = 33000.0", "spring = -1", 1),
        &["`corner.rl.spring`", "positive"],
    );
}

#[test]
fn error_non_positive_damper_rate() {
    expect(
        &m151_text().replacen("damper = 2400.0", "damper = 0", 1),
        &["`corner.fl.damper`", "positive"],
    );
}

#[test]
fn error_non_positive_tire_stiffness() {
    expect(
        &m151_text().replacen("tire_stiffness = 200000.0", "tire_stiffness = 0.0", 1),
        &["`corner.fl.tire_stiffness`"],
    );
}

#[test]
fn error_duplicate_corner_name() {
    expect(
        &m151_text().replace("name = \"fr\"", "name = \"fl\""),
        &["corner[1].name", "duplicate"],
    );
}

#[test]
fn error_malformed_corner_name() {
    expect(
        &m151_text().replace("name = \"fr\"", "name = \"Front-Right\""),
        &["corner[1].name", "malformed"],
    );
}

#[test]
fn error_duplicate_sensor_name() {
    expect(
        &format!(
            "{}\n[[sensor]]\nname = \"seat\"\nx = 0.0\ny = 0.0\n",
            m151_text()
        ),
        &["sensor[1].name", "duplicate"],
    );
}

#[test]
fn error_too_few_corners() {
    let t = m151_text();
    let start = t.find("[[corner]]\nname = \"fr\"").unwrap();
    let end = t.find("[[sensor]]").unwrap();
    expect(
        &format!("{}{}", &t[..start], &t[end..]),
        &["`corner`", "at least two"],
    );
}

#[test]
fn error_corners_do_not_support_body() {
    // Two corners on the left side only: a line off the CG.
    let t = m151_text();
    let start = t.find("[[corner]]\nname = \"fr\"").unwrap();
    let mid = t.find("[[corner]]\nname = \"rl\"").unwrap();
    let rr = t.find("[[corner]]\nname = \"rr\"").unwrap();
    let end = t.find("[[sensor]]").unwrap();
    let text = format!("{}{}{}", &t[..start], &t[mid..rr], &t[end..]).replace(
        "free = [\"corner.*.spring\", \"corner.*.damper\", \"body.cg_x\", \"body.iyy\"]",
        "",
    );
    expect(&text, &["`corner`", "support"]);
}

/// A rate spread so wide that the stiffness is numerically singular names the rates, not
/// the geometry (it used to say the corners lie on one line, which they do not).
#[test]
fn error_spring_rates_too_far_apart() {
    let text = m151_text().replacen("spring = 30000.0", "spring = 1e20", 1);
    let msg = err_of(&text);
    assert!(
        msg.contains("`corner`")
            && msg.contains("corner.fl.spring = 100000000000000000000")
            && msg.contains("corner.fr.spring = 30000")
            && msg.contains("numerically singular")
            && !msg.contains("one line"),
        "{msg}"
    );
    // 1e12 N/m (a rigid link) against 3e4 is still solvable: accepted (without the fit
    // table, whose bounds would exclude it).
    let t = m151_text();
    let text = t[..t.find("[fit]").unwrap()].replacen("spring = 30000.0", "spring = 1e12", 1);
    Vehicle::from_toml(&text, Path::new("v.toml")).unwrap();
}

/// A cubic spring term too stiff for the static equilibrium blames the vehicle file, not the
/// data file whose inputs it was solved under.
#[test]
fn implausible_cubic_spring_blames_the_vehicle() {
    let d = tempfile::tempdir().unwrap();
    let text = m151_text().replacen(
        "spring = 30000.0",
        "spring = 30000.0\nspring_cubic = 1e300",
        1,
    );
    let v = support::write(d.path(), "cubic.toml", &text);
    let out = d.path().join("o.csv");
    let rec = support::fixture_path("m151_rig_run.csv");
    let o = support::simulate(&v, &rec, &out);
    let err = support::stderr(&o);
    support::assert_one_line_error(&o, "cubic.toml: model: static equilibrium");
    assert!(
        err.contains("spring_cubic") && err.contains("inputs from"),
        "{err}"
    );
    assert!(!out.exists());
}

/// A response that blows up (here a sampling interval of 1e50 s for the non-linear car)
/// is an error naming the data file and the channel; it used to surface in the figure code
/// ("report bounce: series 'bounce': point 249 … is not finite"), naming neither. (Times
/// beyond 1e100 s are refused when the file is read.)
#[test]
fn a_response_that_blows_up_names_the_data() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(support::data_path("vehicle_rk_nonlinear.csv")).unwrap();
    let mut lines = text.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for (k, line) in lines.enumerate() {
        let rest = line.split_once(',').unwrap().1;
        out.push_str(&format!("{:e},{rest}\n", k as f64 * 1e50));
    }
    let data = support::write(d.path(), "tbig.csv", &out);
    let o = support::simulate(
        &support::data_path("vehicle_rk_nonlinear.toml"),
        &data,
        &d.path().join("o.csv"),
    );
    support::assert_one_line_error(&o, "tbig.csv: the response bounce is not finite");
    assert!(!d.path().join("o.csv").exists());
}

#[test]
fn error_unknown_parameter_in_free() {
    expect(
        &m151_text().replace("\"body.iyy\"]", "\"body.izz\"]"),
        &["`fit.free[3]`", "unknown parameter `body.izz`"],
    );
}

#[test]
fn error_glob_matches_nothing() {
    expect(
        &m151_text().replace("\"body.iyy\"]", "\"corner.*.spring_cubic\"]"),
        &["`fit.free[3]`", "matches no parameter"],
    );
}

#[test]
fn error_bounds_glob_matches_nothing() {
    expect(
        &m151_text()
            .replace(
                "\"body.iyy\"       = [200.0, 8000.0]",
                "\"wheel.*\" = [1.0, 2.0]",
            )
            .replace("\"body.iyy\" = [200.0, 8000.0]", "\"wheel.*\" = [1.0, 2.0]"),
        &["fit.bounds.\"wheel.*\"", "matches no parameter"],
    );
}

#[test]
fn error_bounds_reversed() {
    expect(
        &m151_text().replace(
            "\"body.iyy\" = [200.0, 8000.0]",
            "\"body.iyy\" = [8000.0, 200.0]",
        ),
        &["fit.bounds.\"body.iyy\"", "reversed"],
    );
}

#[test]
fn error_bounds_exclude_start_value() {
    expect(
        &m151_text().replace(
            "\"body.iyy\" = [200.0, 8000.0]",
            "\"body.iyy\" = [2000.0, 8000.0]",
        ),
        &["fit.bounds.\"body.iyy\"", "exclude the start value 1650"],
    );
}

#[test]
fn error_tie_to_unknown_parameter() {
    expect(
        &format!(
            "{}[fit.tie]\n\"corner.fr.damper\" = \"corner.xx.damper\"\n",
            m151_text()
        ),
        &[
            "fit.tie.\"corner.fr.damper\"",
            "unknown parameter `corner.xx.damper`",
        ],
    );
}

#[test]
fn error_tie_of_unknown_parameter() {
    expect(
        &format!(
            "{}[fit.tie]\n\"corner.fx.damper\" = \"corner.fl.damper\"\n",
            m151_text()
        ),
        &["fit.tie.\"corner.fx.damper\"", "unknown parameter"],
    );
}

#[test]
fn error_tie_cycle() {
    expect(
        &format!(
            "{}[fit.tie]\n\"corner.fr.damper\" = \"corner.fl.damper\"\n\"corner.fl.damper\" = \"corner.fr.damper\"\n",
            m151_text()
        ),
        &["fit.tie", "cycle"],
    );
}

#[test]
fn error_bumpstop_incomplete() {
    expect(
        &m151_text().replacen(
            "tire_damping = 100.0",
            "tire_damping = 100.0\nbumpstop_rate = 1e5",
            1,
        ),
        &["`corner.fl.bumpstop_clearance`", "missing"],
    );
}

#[test]
fn channel_names_parse() {
    let v = m151();
    let ch = Channel::parse_list("bounce, seat_az,roll_acc", &v).unwrap();
    assert_eq!(
        ch,
        vec![Channel::Bounce, Channel::SensorAz(0), Channel::RollAcc]
    );
    let e = Channel::parse_list("bounce,seat_x", &v)
        .unwrap_err()
        .to_string();
    assert!(e.contains("seat_x") && e.contains("seat_az"), "{e}");
    assert!(Channel::parse_list("bounce,bounce", &v).is_err());
}

// ---------------------------------------------------------------------------------------
// `roadsim simulate` (the binary).

/// Writes the first `rows` rows of the linear reference's t and u columns (minus `drop`).
#[allow(clippy::needless_range_loop)]
fn write_inputs(dir: &Path, rows: usize, drop: Option<&str>) -> PathBuf {
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let keep: Vec<usize> = names
        .iter()
        .enumerate()
        .filter(|(_, n)| (*n == "t" || n.starts_with("u_")) && Some(n.as_str()) != drop)
        .map(|(i, _)| i)
        .collect();
    let mut text = keep
        .iter()
        .map(|&i| names[i].as_str())
        .collect::<Vec<_>>()
        .join(",");
    text.push('\n');
    for k in 0..rows {
        let row: Vec<String> = keep.iter().map(|&i| format!("{:e}", cols[i][k])).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    let p = dir.join("drive.csv");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn cli_simulate_writes_requested_channels_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let data = write_inputs(dir.path(), 2001, None);
    let out = dir.path().join("sim.csv");
    let vehicle = data_path("vehicle_rk.toml");
    let o = roadsim(&[
        "simulate",
        "--vehicle",
        vehicle.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--channels",
        "bounce,seat_az",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "t,bounce,seat_az");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2001);
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let sim: Vec<f64> = rows.iter().map(|r| r[2]).collect();
    assert!(rel_rms(&sim, col(&names, &cols, "seat_az")) < 1e-3);
    let svg = std::fs::read_to_string(dir.path().join("sim.svg")).unwrap();
    assert!(svg.contains("<svg"));
    // Default: every channel.
    let o = roadsim(&[
        "simulate",
        "--vehicle",
        vehicle.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "t,bounce,pitch,roll,bounce_acc,pitch_acc,roll_acc,seat_z,seat_az"
    );
}

fn assert_fails(args: &[&str], out: &Path, needle: &str) {
    let o = roadsim(args);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "`{err}` should contain `{needle}`");
    assert!(!out.exists(), "no output on failure");
}

#[test]
fn cli_simulate_errors_are_one_line_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let data = write_inputs(dir.path(), 100, None);
    let out = dir.path().join("sim.csv");
    let good = data_path("vehicle_rk.toml");
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&good)
            .unwrap()
            .replace("mass = 1050.0", "mass = -5.0"),
    )
    .unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (g, b, d, o) = (s(&good), s(&bad), s(&data), s(&out));
    assert_fails(
        &["simulate", "--vehicle", &b, "--data", &d, "--out", &o],
        &out,
        "body.mass",
    );
    assert_fails(
        &[
            "simulate",
            "--vehicle",
            &g,
            "--data",
            &d,
            "--out",
            &o,
            "--channels",
            "bounce,yaw",
        ],
        &out,
        "yaw",
    );
    let missing = write_inputs(dir.path(), 100, Some("u_rr"));
    assert_fails(
        &[
            "simulate",
            "--vehicle",
            &g,
            "--data",
            &s(&missing),
            "--out",
            &o,
        ],
        &out,
        "u_rr",
    );
}

// ---------------------------------------------------------------------------------------
// Ties: one kind, one start value, overlapping bounds; a tie group moves together.

/// The M151 fixture with extra `[fit.bounds]` lines and a `[fit.tie]` table.
fn m151_tied(bounds: &str, ties: &str) -> String {
    format!("{}{bounds}[fit.tie]\n{ties}", m151_text())
}

#[test]
fn error_tie_between_parameters_of_different_kinds() {
    expect(
        &m151_tied("", "\"body.cg_x\" = \"corner.fl.damper\"\n"),
        &[
            "key `fit.tie.\"body.cg_x\"`",
            "cannot tie body.cg_x (a length, m) to corner.fl.damper (a damping rate, N s/m)",
        ],
    );
    expect(
        &m151_tied("", "\"body.mass\" = \"corner.fl.damper\"\n"),
        &["key `fit.tie.\"body.mass\"`", "a mass, kg", "one kind"],
    );
    expect(
        &m151_tied("", "\"corner.rr.damper\" = \"body.mass\"\n"),
        &["key `fit.tie.\"corner.rr.damper\"`", "one kind"],
    );
    // Same kind, different fields: allowed (equal start values).
    let text = m151_tied(
        "",
        "\"body.ixx\" = \"body.iyy\"\n\"corner.fl.tire_damping\" = \"corner.rl.tire_damping\"\n",
    )
    .replace("ixx = 420.0", "ixx = 1650.0");
    Vehicle::from_toml(&text, Path::new("v.toml")).unwrap();
}

/// Tied parameters that start unequal: the file loads (e.g. an optimized_vehicle.toml), but
/// the fit, which enforces the ties, refuses it naming the file and the tie.
#[test]
fn error_tied_parameters_start_unequal() {
    let text = m151_tied("", "\"corner.rr.damper\" = \"corner.fl.damper\"\n");
    let v = Vehicle::from_toml(&text, Path::new("bad/v.toml")).unwrap();
    for list in [None, Some(vec!["body.iyy".to_string()])] {
        let e = FreeSet::resolve(&v, list.as_deref())
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "bad/v.toml: key `fit.tie.\"corner.rr.damper\"`: corner.rr.damper = 2600 but \
             corner.fl.damper, which it is tied to, = 2400: tied parameters must start equal"
        );
    }
    // Rounding is not a disagreement.
    let text = m151_tied("", "\"corner.fr.damper\" = \"corner.fl.damper\"\n").replacen(
        "damper = 2400.0",
        "damper = 2400.0000000001",
        1,
    );
    let v = Vehicle::from_toml(&text, Path::new("v.toml")).unwrap();
    FreeSet::resolve(&v, None).unwrap();
}

#[test]
fn error_self_tie() {
    expect(
        &m151_tied("", "\"corner.fl.damper\" = \"corner.fl.damper\"\n"),
        &["key `fit.tie.\"corner.fl.damper\"`", "itself"],
    );
}

/// Bounds of tied members that do not overlap (possible only within rounding of the common
/// start value, which each member's own bounds must hold).
#[test]
fn error_tied_bounds_do_not_overlap() {
    let text = m151_tied(
        "\"corner.fl.spring\" = [5000.0, 30000.0]\n\"corner.fr.spring\" = [30000.0000001, 31000.0]\n",
        "\"corner.fr.spring\" = \"corner.fl.spring\"\n",
    )
    .replacen(
        "spring = 30000.0\ndamper = 2400.0\nunsprung_mass = 55.0\ntire_stiffness = 200000.0\ntire_damping = 100.0\n\n[[corner]]\nname = \"rl\"",
        "spring = 30000.0000001\ndamper = 2400.0\nunsprung_mass = 55.0\ntire_stiffness = 200000.0\ntire_damping = 100.0\n\n[[corner]]\nname = \"rl\"",
        1,
    );
    expect(
        &text,
        &[
            "key `fit.tie.\"corner.fr.spring\"`",
            "corner.fl.spring [5000, 30000] (fit.bounds.\"corner.fl.spring\")",
            "corner.fr.spring [30000.0000001, 31000] (fit.bounds.\"corner.fr.spring\")",
            "do not overlap",
        ],
    );
}

/// A tie group is free when any member is (so a free follower frees its root, which it
/// used to leave fixed), moves as one, and is bounded by the intersection of its members'
/// bounds; chains resolve to the root.
#[test]
fn tie_group_moves_together_within_every_members_bounds() {
    let text = m151_tied(
        "\"corner.fr.spring\" = [29000.0, 31000.0]\n",
        "\"corner.fr.spring\" = \"corner.fl.spring\"\n\
         \"corner.fr.damper\" = \"corner.fl.damper\"\n\
         \"corner.rl.damper\" = \"corner.fr.damper\"\n",
    )
    .replacen("damper = 2600.0", "damper = 2400.0", 1);
    let v = Vehicle::from_toml(&text, Path::new("v.toml")).unwrap();
    let id = |n: &str| v.param(n).unwrap();
    // Only the follower listed: the group is free, represented by its root.
    for list in [["corner.fr.spring"], ["corner.fl.spring"]] {
        let list: Vec<String> = list.iter().map(|s| s.to_string()).collect();
        let free = FreeSet::resolve(&v, Some(&list)).unwrap();
        assert_eq!(free.names(), ["corner.fl.spring"]);
        let p = &free.params[0];
        assert_eq!(p.followers, [id("corner.fr.spring")]);
        assert_eq!((p.bounds.lo, p.bounds.hi), (29000.0, 31000.0));
        let mut w = v.clone();
        free.apply(&mut w, &[31000.0]).unwrap();
        assert_eq!(w.get(id("corner.fl.spring")), 31000.0);
        assert_eq!(w.get(id("corner.fr.spring")), 31000.0);
    }
    // A chain rl -> fr -> fl: any member frees the root and both followers follow.
    for member in ["corner.rl.damper", "corner.fr.damper", "corner.fl.damper"] {
        let free = FreeSet::resolve(&v, Some(&[member.to_string()])).unwrap();
        assert_eq!(free.names(), ["corner.fl.damper"]);
        assert_eq!(
            free.params[0].followers,
            [id("corner.fr.damper"), id("corner.rl.damper")]
        );
        assert_eq!(free.groups()[0].len(), 3);
    }
}

fn fit_cli(dir: &Path, vehicle: &str, out: &str) -> (PathBuf, Vehicle) {
    let data: String = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151_rig_run.csv"),
    )
    .unwrap()
    .lines()
    .take(501)
    .map(|l| format!("{l}\n"))
    .collect();
    let d = support::write(dir, "run500.csv", &data);
    let v = support::write(dir, &format!("{out}.toml"), vehicle);
    let out = dir.join(out);
    let o = support::fit(&v, &[&d], &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The written vehicle file loads again.
    let fitted = out.join("fitted_vehicle.toml");
    let text = std::fs::read_to_string(&fitted).unwrap();
    let back = Vehicle::from_toml(&text, &fitted).unwrap();
    (d, back)
}

/// `roadsim fit` keeps a tied group inside every member's bounds (the follower's own
/// bounds used to be ignored, giving a fitted_vehicle.toml that roadsim rejected), and the
/// written file loads again.
#[test]
fn cli_fit_of_a_tied_group_respects_every_members_bounds_and_reloads() {
    let dir = tempfile::tempdir().unwrap();
    let text = m151_tied(
        "\"corner.fr.spring\" = [29000.0, 31000.0]\n",
        "\"corner.fr.spring\" = \"corner.fl.spring\"\n",
    );
    let (_, back) = fit_cli(dir.path(), &text, "fit");
    let fl = back.get(back.param("corner.fl.spring").unwrap());
    let fr = back.get(back.param("corner.fr.spring").unwrap());
    assert_eq!(fl, fr);
    assert!((29000.0..=31000.0).contains(&fr), "{fr}");
    let json = support::read_json(dir.path().join("fit/fit.json"));
    let names: Vec<&str> = json["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"corner.fl.spring"), "{names:?}");
    assert!(!names.contains(&"corner.fr.spring"), "{names:?}");
}

// ---------------------------------------------------------------------------------------
// Generated column names must be unique.

#[test]
fn error_sensor_and_corner_names_give_one_column() {
    // Sensor `u` + corner `z`: `u_z` is both an excitation and a response column.
    let t = m151_text().replace("name = \"fl\"", "name = \"z\"");
    let t = t.replace("corner.fl.", "corner.z.");
    expect(
        &t.replace("name = \"seat\"", "name = \"u\""),
        &[
            "key `sensor[0].name`",
            "sensor \"u\" gives column `u_z`, which corner \"z\" (`corner[0].name`) gives too",
        ],
    );
    // Sensor `a` + corner `z`: `a_z` twice (rig response spindle acceleration).
    expect(
        &t.replace("name = \"seat\"", "name = \"a\""),
        &["key `sensor[0].name`", "`a_z`", "`corner[0].name`"],
    );
    // Corner `z` + sensor `lift`: `lift_z`; corner `az` + sensor `d`: `d_az`.
    expect(
        &t.replace("name = \"seat\"", "name = \"lift\""),
        &["`lift_z`", "`corner[0].name`"],
    );
    expect(
        &m151_text()
            .replace("name = \"fr\"", "name = \"az\"")
            .replace("name = \"seat\"", "name = \"d\""),
        &["key `sensor[0].name`", "`d_az`", "`corner[1].name`"],
    );
}

// ---------------------------------------------------------------------------------------
// Rig-only vehicle files: the terrain keys are optional.

/// The M151 without unsprung_mass, tire_stiffness and tire_damping (and a [fit] that names
/// none of them).
fn m151_rig_only() -> String {
    let t: String = m151_text()
        .lines()
        .filter(|l| {
            !l.starts_with("unsprung_mass")
                && !l.starts_with("tire_stiffness")
                && !l.starts_with("tire_damping")
        })
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(!t.contains("tire"));
    t
}

#[test]
fn rig_only_vehicle_loads_without_terrain_keys() {
    let v = Vehicle::from_toml(&m151_rig_only(), Path::new("rig.toml")).unwrap();
    assert!(v.param("corner.fl.tire_stiffness").is_err());
    let e = v.expand("corner.*.tire_stiffness", "--params").unwrap_err();
    assert!(e.to_string().contains("matches no parameter"), "{e}");
    assert!(!v.to_toml().contains("tire"), "no keys gained");
    let e = v.check_terrain_keys().unwrap_err().to_string();
    assert!(
        e.starts_with("rig.toml: key `corner.fl.unsprung_mass`: missing"),
        "{e}"
    );
    // Present values are still checked.
    expect(
        &m151_text().replacen("tire_damping = 100.0", "tire_damping = -1.0", 1),
        &["`corner.fl.tire_damping`", "positive"],
    );
    // The rig plant takes an absent unsprung mass as 0 kg on the piston.
    let plant =
        roadsim::rig::RigPlant::new(v.file(), &roadsim::rig::ActuatorParams::default(), 500.0);
    if let Err(e) = plant {
        panic!("{e}");
    }
}

#[test]
fn cli_rig_only_vehicle_simulates_and_fits_but_terrain_needs_the_tires() {
    let dir = tempfile::tempdir().unwrap();
    let (data, back) = fit_cli(dir.path(), &m151_rig_only(), "fit");
    let fitted = std::fs::read_to_string(dir.path().join("fit/fitted_vehicle.toml")).unwrap();
    assert!(!fitted.contains("tire") && !fitted.contains("unsprung"));
    assert!(back.corners().iter().all(|c| c.tire_stiffness.is_none()));
    let veh = dir.path().join("fit.toml");
    let sim = dir.path().join("sim.csv");
    let o = support::simulate(&veh, &data, &sim);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let profile = support::write(
        dir.path(),
        "p.csv",
        &(0..100)
            .map(|i| format!("{},0.0\n", i as f64 * 0.5))
            .fold("x,z\n".to_string(), |a, l| a + &l),
    );
    let out = dir.path().join("spindle.csv");
    let o = roadsim(&[
        "terrain",
        "--vehicle",
        veh.to_str().unwrap(),
        "--profile",
        profile.to_str().unwrap(),
        "--speed",
        "10",
        "--rate",
        "200",
        "--out",
        out.to_str().unwrap(),
    ]);
    support::assert_one_line_error(&o, "fit.toml: key `corner.fl.unsprung_mass`: missing");
    assert!(!out.exists());
    let out = dir.path().join("sens");
    let o = roadsim(&[
        "sensitivity",
        "--vehicle",
        veh.to_str().unwrap(),
        "--road-class",
        "C",
        "--out",
        out.to_str().unwrap(),
    ]);
    support::assert_one_line_error(&o, "fit.toml: key `corner.fl.unsprung_mass`: missing");
    assert!(!out.exists());
}

/// A body whose fastest mode lies beyond the record's Nyquist frequency (a mass of 1e-3 kg:
/// a unit mistake) is simulated with a warning naming the mode and the units to check: its
/// accelerations carry the input reconstruction's error times k/m (11 000 m/s² from the
/// M151's 4 cm inputs, written silently before). The fixture itself gets no warning.
#[test]
fn a_body_mode_beyond_nyquist_is_warned_of() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_path("m151.toml")).unwrap();
    assert!(text.contains("mass = 1050.0"));
    let light = dir.path().join("light.toml");
    std::fs::write(&light, text.replacen("mass = 1050.0", "mass = 1e-3", 1)).unwrap();
    let data = fixture_path("m151_rig_run.csv");
    let out = dir.path().join("sim.csv");
    let o = support::simulate(&light, &data, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("warning: ")
            && err.contains("lies above the Nyquist frequency")
            && err.contains("250 Hz")
            && err.contains("kg"),
        "{err}"
    );
    assert!(out.exists());
    let o = support::simulate(&fixture_path("m151.toml"), &data, &out);
    assert!(o.status.success() && o.stderr.is_empty(), "{o:?}");
}

/// The estimate of the error the inputs' reconstruction between samples leaves
/// (`model::interpolation_error`: the response against the one driven by the record's
/// degree-7 local interpolant at 4 times the rate) against the actual error on the DOP853
/// record of `tests/reference/vehicle_rk.py` (nine sines to 19.7 Hz), at its 500 Hz and,
/// taking every third and every fourth sample of the same exact record, at 166.7 and 125 Hz:
/// measured 0.95–1.01, 0.74–1.20 and 0.59–1.17 of the actual error on every channel (the
/// reference's own error grows as (2π f/fs)⁸: at 100 Hz it reads 0.47). At 125 Hz the
/// accelerations are off by up to 3.2e-3 and `simulate` says so in one warning; at 166.7 Hz
/// (within 6.1e-4) it says nothing.
#[test]
fn interpolation_error_estimate_tracks_the_actual_error() {
    let v = load("vehicle_rk.toml");
    let (names, cols) = read_csv("vehicle_rk_linear.csv");
    let channels = Channel::all(&v);
    let dir = tempfile::tempdir().unwrap();
    for step in [1usize, 3, 4] {
        let cols: Vec<Vec<f64>> = cols
            .iter()
            .map(|c| c.iter().step_by(step).copied().collect())
            .collect();
        let (u, dt) = record_inputs(&v, &names, &cols);
        let y = model::simulate(&v, dt, &u, &channels).unwrap();
        let mut worst = 0.0_f64;
        let est = model::interpolation_error(&v, dt, &u, &channels, &y)
            .unwrap()
            .unwrap();
        for ((ch, yi), e) in channels.iter().zip(&y).zip(&est) {
            let name = ch.name(&v);
            let actual = rel_rms(yi, col(&names, &cols, &name));
            eprintln!("every {step}: {name:12} estimate {e:.3e}, actual {actual:.3e}");
            assert!(
                *e > 0.5 * actual && *e < 1.5 * actual,
                "every {step}: {name}: estimate {e:.3e}, actual {actual:.3e}"
            );
            worst = worst.max(*e);
        }
        // The CLI's warning, on the decimated record only.
        let mut text = names.join(",");
        text.push('\n');
        for k in 0..cols[0].len() {
            let row: Vec<String> = cols.iter().map(|c| format!("{:?}", c[k])).collect();
            text.push_str(&row.join(","));
            text.push('\n');
        }
        let data = dir.path().join(format!("rk_{step}.csv"));
        std::fs::write(&data, text).unwrap();
        let o = support::simulate(
            &data_path("vehicle_rk.toml"),
            &data,
            &dir.path().join("sim.csv"),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        if worst <= model::INTERPOLATION_WARNING {
            assert!(step < 4 && err.is_empty(), "{err}");
        } else {
            assert_eq!(step, 4);
            assert_eq!(err.lines().count(), 1, "{err}");
            assert!(
                err.contains("content near the Nyquist frequency leaves the response about"),
                "{err}"
            );
        }
    }
}

/// Constant inputs are reconstructed exactly: no reconstruction warning (helper h35: a
/// static record read "about 1.0e0 off (pitch_acc)", the relative difference of two sets of
/// rounding in accelerations of 1e-13).
#[test]
fn constant_inputs_give_no_reconstruction_warning() {
    let dir = tempfile::tempdir().unwrap();
    let v = m151();
    let names = v.input_columns();
    let mut text = format!("t,{}\n", names.join(","));
    for k in 0..100 {
        let row: Vec<String> = (0..names.len())
            .map(|c| format!("{}", [0.01, -0.02, 0.03, 0.0][c % 4]))
            .collect();
        text.push_str(&format!("{},{}\n", k as f64 / 500.0, row.join(",")));
    }
    let data = dir.path().join("const.csv");
    std::fs::write(&data, text).unwrap();
    let o = support::simulate(&fixture_path("m151.toml"), &data, &dir.path().join("s.csv"));
    assert!(o.status.success() && o.stderr.is_empty(), "{o:?}");
    let u: Vec<Vec<f64>> = (0..names.len())
        .map(|c| vec![[0.01, -0.02, 0.03, 0.0][c % 4]; 100])
        .collect();
    let u: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
    let channels = Channel::all(&v);
    let y = model::simulate(&v, 0.002, &u, &channels).unwrap();
    let e = model::interpolation_error(&v, 0.002, &u, &channels, &y)
        .unwrap()
        .unwrap();
    assert!(e.iter().all(|&x| x == 0.0), "{e:?}");
}
