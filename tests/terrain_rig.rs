//! Terrain path and rig: drive-iteration convergence on field-like targets (4 and 8 corners)
//! and the `roadsim terrain` / `roadsim rig` command lines, success and error paths.

mod support;
use support::fixture_path;

use std::path::{Path, PathBuf};
use std::process::Command;

use roadsim::rig::iteration::{iterate, IterationSettings, IterationStatus};
use roadsim::rig::target::{field_target, FieldTargetSettings};
use roadsim::rig::{ActuatorParams, RigPlant};
use roadsim::vehicle::file::VehicleFile;

fn vehicle(name: &str) -> VehicleFile {
    toml::from_str(&std::fs::read_to_string(fixture_path(name)).unwrap()).unwrap()
}

fn roadsim(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_roadsim"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `roadsim rig` of the M151 fixture on `target` into `out`, then `extra` options.
fn rig(target: &Path, out: &Path, extra: &[&str]) -> (i32, String, String) {
    let m151 = fixture_path("m151.toml");
    let mut a = vec![
        "rig",
        "--vehicle",
        m151.to_str().unwrap(),
        "--target",
        target.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    a.extend_from_slice(extra);
    roadsim(&a)
}

fn check_convergence(v: &VehicleFile, duration: f64) {
    let target = field_target(
        v,
        &FieldTargetSettings {
            duration,
            ..FieldTargetSettings::default()
        },
    )
    .unwrap();
    let plant = RigPlant::new(v, &ActuatorParams::default(), 500.0).unwrap();
    let res = iterate(&plant, &target.acceleration, &IterationSettings::default()).unwrap();
    let best = &res.history[res.best];
    assert_eq!(res.status, IterationStatus::Converged, "{:?}", res.history);
    assert!(best.rms_error < 0.05, "rms error {}", best.rms_error);
    for (n, r) in target.names.iter().zip(&best.corner_correlation) {
        assert!(*r >= 0.99, "corner {n}: correlation {r}");
    }
    // The first correction already improves on the open-loop inverse.
    assert!(res.history.len() == 1 || res.history[1].rms_error < res.history[0].rms_error);
    // The acceleration the iteration reports is the rig's own (recomputed by playing the drive).
    let again = plant.play(&res.drive).unwrap();
    assert_eq!(again.acceleration, res.response.acceleration);
}

#[test]
fn drive_iteration_converges_on_a_rough_road_target_m151() {
    check_convergence(&vehicle("m151.toml"), 20.0);
}

#[test]
fn drive_iteration_converges_on_a_rough_road_target_m656() {
    check_convergence(&vehicle("m656.toml"), 12.0);
}

/// A specimen with progressive springs, bump stops and asymmetric dampers: the rig plays it
/// through its non-linear path, the bump stops engage during the achieved run, and the drive
/// iteration (on an FRF estimated from a random drive, i.e. a linearisation) still converges.
#[test]
fn drive_iteration_converges_on_a_non_linear_specimen() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/rig_plant_nonlinear.toml"),
    )
    .unwrap();
    let v: VehicleFile = toml::from_str(&text).unwrap();
    let plant = RigPlant::new(&v, &ActuatorParams::default(), 500.0).unwrap();
    assert!(plant.is_nonlinear());
    let target = field_target(
        &v,
        &FieldTargetSettings {
            duration: 20.0,
            ..FieldTargetSettings::default()
        },
    )
    .unwrap();
    // The criterion: under 5 % error with correlation ≥ 0.99 at every corner.
    let settings = IterationSettings {
        tolerance: 0.05,
        ..IterationSettings::default()
    };
    let res = iterate(&plant, &target.acceleration, &settings).unwrap();
    assert_eq!(res.status, IterationStatus::Converged, "{:?}", res.history);
    let best = &res.history[res.best];
    assert!(best.rms_error < 0.05, "rms error {}", best.rms_error);
    assert!(best.corner_correlation.iter().all(|r| *r >= 0.99));
    // Pushed on to the default 1 % tolerance, the error keeps falling and levels off near
    // 1.7 %: the harmonics the bump stops generate lie where the regularised inverse of the
    // linearised FRF does not reach (the linear specimen gets below 1 %).
    let long = iterate(&plant, &target.acceleration, &IterationSettings::default()).unwrap();
    let errs: Vec<f64> = long.history.iter().map(|h| h.rms_error).collect();
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(*errs.last().unwrap() < 0.02, "{errs:?}");
    let body = |n: &str| &res.response.body.iter().find(|(m, _)| m == n).unwrap().1;
    let (b, p, r) = (body("bounce"), body("pitch"), body("roll"));
    let mut engaged = 0;
    for (i, c) in v.corners.iter().enumerate() {
        let (lx, ly) = (c.x - v.body.cg_x, c.y - v.body.cg_y);
        let clearance = c.bumpstop_clearance.unwrap();
        let deepest = (0..b.len())
            .map(|k| b[k] - lx * p[k] + ly * r[k] - res.response.displacement[i][k])
            .fold(f64::INFINITY, f64::min);
        if deepest < -clearance {
            engaged += 1;
        }
    }
    assert!(engaged >= 1, "no bump stop engaged");
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A profile with a 0.15 m step up and down on both tracks.
fn step_profile() -> String {
    let mut s = String::from("x,z\n");
    for i in 0..=1000 {
        let x = i as f64 * 0.02;
        let z = if (5.0..6.0).contains(&x) { 0.15 } else { 0.0 };
        s.push_str(&format!("{x},{z}\n"));
    }
    s
}

#[test]
fn cli_terrain_writes_spindle_signals_and_lift_off() {
    let dir = tempfile::tempdir().unwrap();
    let prof = write(dir.path(), "step.csv", &step_profile());
    let out = dir.path().join("spindle.csv");
    let (code, _, err) = roadsim(&[
        "terrain",
        "--vehicle",
        fixture_path("m151.toml").to_str().unwrap(),
        "--profile",
        prof.to_str().unwrap(),
        "--speed",
        "10",
        "--rate",
        "500",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(
        header,
        ["t", "u_fl", "u_fr", "u_rl", "u_rr", "lift_fl", "lift_fr", "lift_rl", "lift_rr"]
    );
    // floor((20 m + 2.159 m) / 10 m/s × 500 Hz) + 1 samples.
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 1108);
    // Driving off a 0.15 m step at 10 m/s throws every wheel off the ground.
    for c in 5..9 {
        assert!(rows.iter().any(|r| r[c] == 1.0), "column {}", header[c]);
    }
    assert!(rows[0][1..5].iter().all(|&u| u == 0.0));
    assert!(dir.path().join("spindle.svg").exists());
}

#[test]
fn cli_terrain_error_paths() {
    let dir = tempfile::tempdir().unwrap();
    let m151 = fixture_path("m151.toml");
    let good = write(dir.path(), "good.csv", &step_profile());
    let cases: Vec<(String, Vec<String>, &str)> =
        vec![
        (
            "no z column".into(),
            vec![
                "--profile".into(),
                write(dir.path(), "noz.csv", "x,h\n0,0\n1,0\n2,0\n")
                    .display()
                    .to_string(),
            ],
            "missing column z",
        ),
        (
            // One form used to be ignored silently (z, or z_left and z_right).
            "both forms of elevation".into(),
            vec![
                "--profile".into(),
                write(
                    dir.path(),
                    "both.csv",
                    "x,z,z_left,z_right\n0,0.04,0,0\n1,0,0,0\n2,0,0,0\n",
                )
                .display()
                .to_string(),
            ],
            "columns z and z_left: a profile holds either z (both tracks) or z_left and z_right",
        ),
        (
            "z beside one track".into(),
            vec![
                "--profile".into(),
                write(dir.path(), "zr.csv", "x,z,z_right\n0,0.04,0\n1,0,0\n2,0,0\n")
                    .display()
                    .to_string(),
            ],
            "columns z and z_right",
        ),
        (
            "a typo in z".into(),
            vec![
                "--profile".into(),
                write(dir.path(), "typo.csv", "x,z\n0,0\n1,0.0l\n2,0\n")
                    .display()
                    .to_string(),
            ],
            "column 'z', row 2: '0.0l' is not a number",
        ),
        (
            "only z_left".into(),
            vec![
                "--profile".into(),
                write(dir.path(), "left.csv", "x,z_left\n0,0\n1,0\n2,0\n")
                    .display()
                    .to_string(),
            ],
            "missing column z_right",
        ),
        (
            "non-increasing x".into(),
            vec![
                "--profile".into(),
                write(dir.path(), "dec.csv", "x,z\n0,0\n1,0\n0.5,0\n2,0\n")
                    .display()
                    .to_string(),
            ],
            "column x, row 3",
        ),
        (
            "negative speed".into(),
            vec![
                "--profile".into(),
                good.display().to_string(),
                "--speed".into(),
                "-3".into(),
            ],
            "speed",
        ),
        (
            "zero rate".into(),
            vec![
                "--profile".into(),
                good.display().to_string(),
                "--rate".into(),
                "0".into(),
            ],
            "rate",
        ),
        (
            "absurd rate".into(),
            vec![
                "--profile".into(),
                good.display().to_string(),
                "--rate".into(),
                "1e9".into(),
            ],
            "at most 20 000 000",
        ),
        (
            "a step that would never finish".into(),
            vec![
                "--profile".into(),
                good.display().to_string(),
                "--max-step".into(),
                "1e-12".into(),
            ],
            "max_step",
        ),
        (
            "NaN in z".into(),
            vec![
                "--profile".into(),
                write(dir.path(), "nan.csv", "x,z\n0,0\n1,NaN\n2,0\n")
                    .display()
                    .to_string(),
            ],
            "z",
        ),
    ];
    for (what, extra, needle) in cases {
        let out = dir.path().join("o.csv");
        let mut args: Vec<String> = vec![
            "terrain".into(),
            "--vehicle".into(),
            m151.display().to_string(),
            "--out".into(),
            out.display().to_string(),
        ];
        let mut speed = vec!["--speed".to_string(), "10".to_string()];
        let mut rate = vec!["--rate".to_string(), "500".to_string()];
        let mut rest = Vec::new();
        let mut it = extra.into_iter();
        while let Some(k) = it.next() {
            let v = it.next().unwrap();
            match k.as_str() {
                "--speed" => speed[1] = v,
                "--rate" => rate[1] = v,
                _ => {
                    rest.push(k);
                    rest.push(v);
                }
            }
        }
        args.append(&mut speed);
        args.append(&mut rate);
        args.append(&mut rest);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = roadsim(&refs);
        // An option value out of range is bad usage (exit 2); a bad file is a failure.
        let option = [
            "negative speed",
            "zero rate",
            "a step that would never finish",
        ]
        .contains(&what.as_str());
        assert_eq!(code, if option { 2 } else { 1 }, "{what}: {err}");
        assert!(err.contains(needle), "{what}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{what}: {err}");
        assert!(!out.exists(), "{what}: partial output");
    }
    // Dampers so stiff that the fixed step cannot follow the wheel hop: an error naming the
    // corner and a step that works, before the traverse (past RK4's stability limit it could
    // only diverge; it used to surface as a NaN point in the report), and that step does work
    // (with a warning that it resolves the wheel hop coarsely).
    let text = std::fs::read_to_string(&m151).unwrap();
    let stiff = replace_lines(&text, "damper =", "damper = 1000000.0");
    let stiff = write(dir.path(), "stiff.toml", &stiff);
    let bump = fixture_path("belgian_block.csv");
    let out = dir.path().join("stiff.csv");
    let terrain = |vehicle: &Path, max_step: &str, out: &Path| {
        roadsim(&[
            "terrain",
            "--vehicle",
            vehicle.to_str().unwrap(),
            "--profile",
            bump.to_str().unwrap(),
            "--speed",
            "10",
            "--rate",
            "500",
            "--max-step",
            max_step,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let run = |max_step: &str| terrain(&stiff, max_step, &out);
    let (code, _, err) = run("2.5e-4");
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("beyond the stability limit") && err.contains("corner fl"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.exists());
    let hint = err
        .split("below ")
        .nth(1)
        .unwrap()
        .trim_end_matches([' ', 's', '\n']);
    let (code, _, err) = run(hint);
    assert_eq!(code, 0, "max_step {hint}: {err}");
    assert!(
        err.starts_with("warning: the integration step resolves corner fl's wheel hop coarsely"),
        "{err}"
    );
    // A body a million times too light (0.001 kg for 1050 kg): the body's bounce is the
    // mode too fast for any usable step, and the error names it and its key (it blamed
    // corner fl's wheel hop and its unsprung values).
    let light = replace_lines(&text, "mass =", "mass = 0.001");
    let light = write(dir.path(), "light.toml", &light);
    let out = dir.path().join("light.csv");
    let (code, _, err) = terrain(&light, "2.5e-4", &out);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("the body's bounce") && err.contains("check body.mass"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.exists());
    // A missing vehicle file is named.
    let (code, _, err) = roadsim(&[
        "terrain",
        "--vehicle",
        "/nonexistent/v.toml",
        "--profile",
        good.to_str().unwrap(),
        "--speed",
        "10",
        "--rate",
        "500",
        "--out",
        dir.path().join("x.csv").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent/v.toml"), "{err}");
}

/// A target with half its energy far above the rig's band (a 120 Hz tone on the fixture
/// target): the plain iteration cannot reach the tolerance, says why on stderr and reports
/// the in-band energy; with `--band-limit-target` it converges on what the rig can do.
#[test]
fn cli_rig_band_limits_targets_with_content_beyond_the_rig() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_path("rig_target.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let energy: f64 = rows.iter().flat_map(|r| r[1..].iter()).map(|v| v * v).sum();
    let tone = |t: f64| (2.0 * std::f64::consts::PI * 120.0 * t).sin();
    let tone_energy: f64 = 4.0 * rows.iter().map(|r| tone(r[0]).powi(2)).sum::<f64>();
    let amp = (energy / tone_energy).sqrt();
    let mut out_text = header + "\n";
    for r in &rows {
        let cells: Vec<String> = std::iter::once(r[0].to_string())
            .chain(r[1..].iter().map(|v| (v + amp * tone(r[0])).to_string()))
            .collect();
        out_text.push_str(&(cells.join(",") + "\n"));
    }
    let noisy = write(dir.path(), "tone.csv", &out_text);
    let run = |name: &str, target: &Path, extra: &[&str]| {
        let out = dir.path().join(name);
        let (code, _, err) = rig(target, &out, &[&["--tolerance", "0.05"], extra].concat());
        assert_eq!(code, 0, "{err}");
        let json: serde_json::Value = support::read_json(out.join("rig.json"));
        (out, json, err)
    };
    let (_, clean, _) = run("clean", &fixture_path("rig_target.csv"), &[]);
    let (_, plain, err) = run("plain", &noisy, &[]);
    // Half the energy is out of band: the reported fraction halves, the error cannot go
    // below sqrt(1/2), and stderr explains.
    let f_clean = clean["target_band_energy"].as_f64().unwrap();
    let f_plain = plain["target_band_energy"].as_f64().unwrap();
    assert!(
        (f_plain - 0.5 * f_clean).abs() < 2e-3,
        "{f_plain} vs {f_clean}"
    );
    assert_eq!(plain["converged"], serde_json::Value::Bool(false));
    assert!(plain["rms_error"].as_f64().unwrap() > 0.69);
    // The floor is the error of a response equal to the band-limited target: √½ for the
    // tone, here at most the achieved error, and below √(1 − band energy) (the band's edges
    // taper).
    let floor = plain["band_error_floor"].as_f64().unwrap();
    assert!(floor > 0.5f64.sqrt() - 0.01, "{floor}");
    assert!(floor <= plain["rms_error"].as_f64().unwrap(), "{floor}");
    assert!(floor <= (1.0 - f_plain).sqrt(), "{floor}");
    assert!(
        err.contains(&format!("would have error {floor:.3}")),
        "{err}"
    );
    assert!(
        err.contains("warning") && err.contains("--band-limit-target"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let (out, limited, err) = run("limited", &noisy, &["--band-limit-target"]);
    assert!(err.is_empty(), "{err}");
    assert_eq!(limited["converged"], serde_json::Value::Bool(true));
    assert_eq!(
        limited["target_band_limited"],
        serde_json::Value::Bool(true)
    );
    assert_eq!(limited["band_error_floor"].as_f64(), Some(0.0));
    assert!(limited["correlation"].as_f64().unwrap() >= 0.99);
    let filtered = std::fs::read_to_string(out.join("target_band_limited.csv")).unwrap();
    assert!(filtered.starts_with("t,a_fl,a_fr,a_rl,a_rr"));
    // A narrower band is honoured and reported.
    let (_, narrow, _) = run("narrow", &noisy, &["--band", "1,30", "--band-limit-target"]);
    assert_eq!(narrow["band_hz"], serde_json::json!([1.0, 30.0]));
    // A reversed band is a one-line error and leaves no output.
    let never = dir.path().join("never");
    let (code, _, err) = rig(&noisy, &never, &["--band", "30,1"]);
    assert_eq!(code, 2, "bad usage: {err}");
    assert!(err.contains("--band 30,1"), "{err}");
    assert!(!never.exists());
}

/// A target that does not fade in and out (a raw field recording, 10 ms taper) cannot be
/// followed where the rig starts and ends at rest: `rig.json` reports the share of the
/// remaining error inside the drive's fades (`fade_error_share`, with `fade_s`), and the
/// warning names that cause instead of none. The same road with the usual 1 s taper converges,
/// with little of its error there; `--fade` must be positive.
#[test]
fn cli_rig_names_the_fades_when_the_target_does_not_start_at_rest() {
    let dir = tempfile::tempdir().unwrap();
    let v = vehicle("m151.toml");
    let mut results = Vec::new();
    for (name, taper) in [("raw", 0.01), ("faded", 1.0)] {
        let target = field_target(
            &v,
            &FieldTargetSettings {
                duration: 10.0,
                taper,
                ..FieldTargetSettings::default()
            },
        )
        .unwrap();
        let t: Vec<f64> = (0..target.acceleration[0].len())
            .map(|k| k as f64 / 500.0)
            .collect();
        let names: Vec<String> = target.names.iter().map(|n| format!("a_{n}")).collect();
        let mut cols: Vec<(&str, &[f64])> = vec![("t", &t)];
        for (n, a) in names.iter().zip(&target.acceleration) {
            cols.push((n.as_str(), a));
        }
        let path = dir.path().join(format!("{name}.csv"));
        roadsim::io::write_table(&path, &cols).unwrap();
        let out = dir.path().join(name);
        let (code, _, err) = rig(&path, &out, &["--tolerance", "0.02", "--band-limit-target"]);
        assert_eq!(code, 0, "{err}");
        let json: serde_json::Value = support::read_json(out.join("rig.json"));
        assert_eq!(json["fade_s"].as_f64(), Some(0.5));
        results.push((json, err));
    }
    let (raw, raw_err) = &results[0];
    assert_eq!(raw["converged"], serde_json::Value::Bool(false));
    assert!(raw["fade_error_share"].as_f64().unwrap() > 0.5, "{raw}");
    assert!(raw_err.contains("fades at the start and end"), "{raw_err}");
    let (faded, faded_err) = &results[1];
    assert_eq!(
        faded["converged"],
        serde_json::Value::Bool(true),
        "{faded_err}"
    );
    assert!(faded_err.is_empty(), "{faded_err}");
    let (code, _, err) = rig(
        &dir.path().join("faded.csv"),
        &dir.path().join("bad"),
        &["--fade", "0"],
    );
    assert_eq!(code, 2, "bad usage: {err}");
    assert!(err.contains("--fade: must be positive"), "{err}");
    // Longer than half the 10 s record, or shorter than a sample: was accepted and reported
    // as given although the window was cut to the record.
    for f in ["6", "1e-9"] {
        let (code, _, err) = rig(
            &dir.path().join("faded.csv"),
            &dir.path().join("bad"),
            &["--fade", f],
        );
        assert_eq!(code, 1, "{err}");
        assert!(
            err.contains("faded.csv: --fade: must be between one sample and half the record"),
            "{err}"
        );
        assert!(!dir.path().join("bad").exists());
    }
}

/// The tolerance applies to every corner, and a drive beyond the actuators' limits is not
/// "converged". With the fixture target's front-left corner 20 times larger, the overall
/// error of the first drive (0.011) was under a 0.02 tolerance while the rear-left corner
/// was at 0.048; and the front-left actuator needs 7.6 times its stroke. Both used to end
/// `converged` without a word.
#[test]
fn cli_rig_tolerance_is_per_corner_and_limits_prevent_convergence() {
    let dir = tempfile::tempdir().unwrap();
    let (names, mut cols) = support::read_csv(fixture_path("rig_target.csv"));
    let fl = names.iter().position(|n| n == "a_fl").unwrap();
    for v in &mut cols[fl] {
        *v *= 20.0;
    }
    let mut text = names.join(",") + "\n";
    for k in 0..cols[0].len() {
        let row: Vec<String> = cols.iter().map(|c| format!("{:?}", c[k])).collect();
        text += &(row.join(",") + "\n");
    }
    let target = write(dir.path(), "big_fl.csv", &text);
    let out = dir.path().join("rig");
    let (code, _, err) = rig(&target, &out, &["--tolerance", "0.02"]);
    assert_eq!(code, 0, "{err}");
    let json: serde_json::Value = support::read_json(out.join("rig.json"));
    assert_eq!(json["converged"], serde_json::Value::Bool(false));
    assert_eq!(json["status"], "limits_exceeded");
    let its = json["iterations"].as_array().unwrap();
    assert!(its.len() >= 2, "stopped on the overall error: {its:?}");
    // Every corner's error, recomputed from the files, is within the tolerance.
    let (rn, rc) = support::read_csv(out.join("response.csv"));
    let mut worst: f64 = 0.0;
    for c in ["fl", "fr", "rl", "rr"] {
        let a = &rc[rn.iter().position(|n| *n == format!("a_{c}")).unwrap()];
        let t = &cols[names.iter().position(|n| *n == format!("a_{c}")).unwrap()];
        let e2: f64 = a.iter().zip(t).map(|(a, t)| (a - t) * (a - t)).sum();
        let t2: f64 = t.iter().map(|t| t * t).sum();
        worst = worst.max((e2 / t2).sqrt());
    }
    assert!(worst <= 0.02, "worst corner {worst}");
    assert!(
        (json["worst_corner_error"].as_f64().unwrap() / worst - 1.0).abs() < 1e-9,
        "{} vs {worst}",
        json["worst_corner_error"]
    );
    let hits = json["limits_hit"].as_array().unwrap();
    assert!(hits
        .iter()
        .any(|h| h["corner"] == "fl" && h["limit"] == "stroke"));
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.starts_with("warning: drive iteration reached the tolerance, but the drive exceeds")
            && err.contains("fl stroke"),
        "{err}"
    );
}

#[test]
fn cli_rig_runs_and_rejects_bad_targets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rig");
    let (code, _, err) = rig(&fixture_path("rig_target.csv"), &out, &[]);
    assert_eq!(code, 0, "{err}");
    let json: serde_json::Value = support::read_json(out.join("rig.json"));
    assert_eq!(json["converged"], serde_json::Value::Bool(true));
    assert!(json["correlation"].as_f64().unwrap() >= 0.99);
    let its = json["iterations"].as_array().unwrap();
    assert!(its.last().unwrap()["rms_error"].as_f64().unwrap() < 0.05);
    assert!(json["limits_hit"].as_array().unwrap().is_empty());
    for f in [
        "drive.csv",
        "response.csv",
        "convergence.svg",
        "target_vs_achieved.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let drive = std::fs::read_to_string(out.join("drive.csv")).unwrap();
    assert!(drive.starts_with("t,d_fl,d_fr,d_rl,d_rr"));
    let resp = std::fs::read_to_string(out.join("response.csv")).unwrap();
    let header = resp.lines().next().unwrap();
    for c in ["a_fl", "a_rr", "bounce", "pitch_acc", "seat_z", "seat_az"] {
        assert!(header.split(',').any(|h| h == c), "{c} in {header}");
    }

    // Same inputs and seed, same bytes.
    let again = dir.path().join("rig_again");
    let (code, _, err) = rig(&fixture_path("rig_target.csv"), &again, &[]);
    assert_eq!(code, 0, "{err}");
    for f in ["drive.csv", "response.csv", "rig.json", "convergence.svg"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f}"
        );
    }

    // --iterations 0 plays the initial drive only (it was refused, "must be at least 1"):
    // its record is the first of the full run's.
    let once = dir.path().join("rig_once");
    let (code, _, err) = rig(
        &fixture_path("rig_target.csv"),
        &once,
        &["--iterations", "0"],
    );
    assert_eq!(code, 0, "{err}");
    let one: serde_json::Value = support::read_json(once.join("rig.json"));
    let first = one["iterations"].as_array().unwrap();
    assert_eq!(first.len(), 1, "{one}");
    assert_eq!(first[0], its[0]);
    assert_eq!(one["status"], "max_iterations");

    // A target without a_rr names the file and the column; nothing is written.
    let mut text = String::from("t,a_fl,a_fr,a_rl\n");
    for k in 0..100 {
        text.push_str(&format!(
            "{},{},0.1,0.2\n",
            k as f64 / 500.0,
            (k as f64).sin()
        ));
    }
    let bad = write(dir.path(), "bad.csv", &text);
    let out2 = dir.path().join("rig2");
    let (code, _, err) = rig(&bad, &out2, &[]);
    assert_eq!(code, 1);
    assert!(err.contains("a_rr") && err.contains("bad.csv"), "{err}");
    assert!(!out2.exists());
    // A corner whose target never moves names the file and the column.
    let mut text = String::from("t,a_fl,a_fr,a_rl,a_rr\n");
    for k in 0..100 {
        let s = (k as f64).sin();
        text.push_str(&format!("{},{s},{s},0,{s}\n", k as f64 / 500.0));
    }
    let still = write(dir.path(), "still.csv", &text);
    let (code, _, err) = rig(&still, &out2, &[]);
    assert_eq!(code, 1);
    assert!(err.contains("still.csv: column a_rl is zero"), "{err}");
    assert!(!out2.exists());
    // A correction band reaching past the Nyquist frequency of the 500 Hz target.
    let (code, _, err) = rig(
        &fixture_path("rig_target.csv"),
        &out2,
        &["--band", "0.5,1e6"],
    );
    assert_eq!(code, 1);
    assert!(err.contains("band") && err.contains("Nyquist"), "{err}");
    assert!(!out2.exists());
    // A bad tolerance.
    let (code, _, err) = rig(
        &fixture_path("rig_target.csv"),
        &out2,
        &["--tolerance", "-1"],
    );
    assert_eq!(code, 2, "bad usage: {err}");
    assert!(err.contains("--tolerance: must be in (0, 1)"), "{err}");
    assert!(!out2.exists());
}

/// The rig plant and the rig-mode ride model (`roadsim simulate`, written independently)
/// agree: the body responses the simulated rig records equal the model's responses to the
/// spindle motion the rig recorded.
#[test]
fn rig_body_response_matches_the_ride_model() {
    let v = vehicle("m151.toml");
    let plant = RigPlant::new(&v, &ActuatorParams::default(), 500.0).unwrap();
    let len = 5000;
    let drive = roadsim::rig::frf::random_drive(4, len, 500.0, (0.5, 20.0), 0.01, 5);
    let r = plant.play(&drive).unwrap();
    let t: Vec<f64> = (0..len).map(|k| k as f64 / 500.0).collect();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("run.csv");
    let names = ["u_fl", "u_fr", "u_rl", "u_rr"];
    let mut cols: Vec<(&str, &[f64])> = vec![("t", &t)];
    for (n, u) in names.iter().zip(&r.displacement) {
        cols.push((n, u));
    }
    roadsim::io::write_table(&data, &cols).unwrap();
    let sim = dir.path().join("sim.csv");
    let (code, _, err) = roadsim(&[
        "simulate",
        "--vehicle",
        fixture_path("m151.toml").to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let s = roadsim::io::read_timeseries(&sim, &[]).unwrap();
    for (name, rig) in &r.body {
        let model = s.column(name).unwrap();
        let e: f64 = model.iter().zip(rig).map(|(a, b)| (a - b).powi(2)).sum();
        let n: f64 = rig.iter().map(|b| b * b).sum();
        let rel = (e / n).sqrt();
        assert!(rel < 2e-3, "{name}: relative rms difference {rel}");
    }
}

/// A vehicle file's text before its `[fit]` table with every line that starts with `start`
/// replaced by `line`.
fn replace_lines(text: &str, start: &str, line: &str) -> String {
    text.split("[fit]")
        .next()
        .unwrap_or_default()
        .lines()
        .map(|l| if l.starts_with(start) { line } else { l })
        .collect::<Vec<_>>()
        .join("\n")
}
