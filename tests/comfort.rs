//! CLI tests of `roadsim comfort`, `roadsim sensitivity` and `roadsim optimize`: outputs in
//! the contract's shape, and every bad input a one-line error with exit status 1 and no
//! output left behind.

mod support;
use support::{assert_one_line_error, assert_usage_error, roadsim, stderr};

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Output;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml")
}

/// Study options for the local results only: 3-point sweeps, no Sobol, no Morris.
const LOCAL_ONLY: &[&str] = &["--sweep-points", "3", "--no-sobol", "--no-morris"];

/// `roadsim <command>` on the M151 fixture: `source` (e.g. `["--excitation", path]`), the
/// output folder, then `extra` options.
fn study(command: &str, source: &[&str], out: &Path, extra: &[&str]) -> Output {
    study_of(command, &fixture(), source, out, extra)
}

/// [`study`] of the vehicle file `vehicle`.
fn study_of(command: &str, vehicle: &Path, source: &[&str], out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![command, "--vehicle", vehicle.to_str().unwrap()];
    a.extend_from_slice(source);
    a.extend_from_slice(&["--out", out.to_str().unwrap()]);
    a.extend_from_slice(extra);
    roadsim(&a)
}

/// [`study`] of `roadsim sensitivity`.
fn sensitivity(source: &[&str], out: &Path, extra: &[&str]) -> Output {
    study("sensitivity", source, out, extra)
}

/// [`study`] of `roadsim optimize`.
fn optimize(source: &[&str], out: &Path, extra: &[&str]) -> Output {
    study("optimize", source, out, extra)
}

/// A CSV with `t`, the given columns.
fn write_csv(path: &Path, fs: f64, cols: &[(&str, Vec<f64>)]) {
    let n = cols[0].1.len();
    let mut s = String::from("t");
    for (name, _) in cols {
        write!(s, ",{name}").unwrap();
    }
    s.push('\n');
    for k in 0..n {
        write!(s, "{}", k as f64 / fs).unwrap();
        for (_, v) in cols {
            write!(s, ",{}", v[k]).unwrap();
        }
        s.push('\n');
    }
    std::fs::write(path, s).unwrap();
}

/// Road-like spindle inputs: the same multi-sine track at the front and, delayed by the
/// wheelbase at 10 m/s, at the rear; left and right with different phases.
fn excitation(path: &Path, fs: f64, seconds: f64) {
    let n = (fs * seconds) as usize;
    let track = |t: f64, side: f64| -> f64 {
        [
            (1.1, 0.012),
            (2.3, 0.006),
            (4.7, 0.003),
            (9.0, 0.0012),
            (17.0, 0.0005),
        ]
        .iter()
        .enumerate()
        .map(|(i, (f, a))| a * (2.0 * PI * f * t + side * (1.0 + i as f64)).sin())
        .sum()
    };
    let delay = 2.159 / 10.0;
    let col = |side: f64, lag: f64| -> Vec<f64> {
        (0..n).map(|k| track(k as f64 / fs - lag, side)).collect()
    };
    write_csv(
        path,
        fs,
        &[
            ("u_fl", col(0.0, 0.0)),
            ("u_fr", col(0.7, 0.0)),
            ("u_rl", col(0.0, delay)),
            ("u_rr", col(0.7, delay)),
        ],
    );
}

#[test]
fn comfort_prints_and_writes_the_contract_json() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("acc.csv");
    let fs = 500.0;
    let a: Vec<f64> = (0..10_000)
        .map(|k| 0.9 * (2.0 * PI * 6.3 * k as f64 / fs).sin())
        .collect();
    write_csv(&data, fs, &[("seat_az", a)]);
    let out = dir.path().join("c.json");
    let o = roadsim(&[
        "comfort",
        "--data",
        data.to_str().unwrap(),
        "--column",
        "seat_az",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let written: serde_json::Value = support::read_json(&out);
    assert_eq!(printed, written);
    assert_eq!(printed["weighting"], "wk");
    // Wk(6.3 Hz) = 1.054 (ISO 2631-1 Table 3): a_w = 0.9 / √2 · 1.054 = 0.671.
    let aw = printed["a_w"].as_f64().unwrap();
    assert!(
        (aw / (0.9 / 2f64.sqrt() * 1.054) - 1.0).abs() < 0.01,
        "{aw}"
    );
    for key in ["vdv", "mtvv", "crest_factor"] {
        assert!(printed[key].as_f64().unwrap() > 0.0, "{key}");
    }
    assert_eq!(printed["comfort"], "fairly uncomfortable");
    // Annex C's comfort scale is translational: the rotational `we` and the motion-sickness
    // `wf` report no label (they printed one).
    for (w, label) in [("wd", true), ("we", false), ("wf", false), ("wc", true)] {
        let o = roadsim(&[
            "comfort",
            "--data",
            data.to_str().unwrap(),
            "--column",
            "seat_az",
            "--weighting",
            w,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["comfort"].is_string(), label, "{w}: {v}");
        assert!(v["a_w"].as_f64().unwrap() > 0.0);
    }

    let o = roadsim(&[
        "comfort",
        "--data",
        data.to_str().unwrap(),
        "--column",
        "seat_az",
        "--weighting",
        "absorbed-power",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["absorbed_power_w"].as_f64().unwrap() > 0.0);
}

#[test]
fn comfort_errors_are_one_line_with_status_1() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("acc.csv");
    write_csv(
        &data,
        100.0,
        &[("a", (0..64).map(|k| (k as f64).sin()).collect())],
    );
    let d = data.to_str().unwrap();
    assert_one_line_error(
        &roadsim(&["comfort", "--data", d, "--column", "nope"]),
        "nope",
    );
    // The time column is there but is no signal (the error used to say it was missing).
    for cmd in [
        &["comfort", "--data", d, "--column", "t"][..],
        &["psd", "--data", d, "--column", "t", "--segment", "16"],
        &["integrate", "--data", d, "--column", "t", "--out", d],
    ] {
        assert_usage_error(&roadsim(cmd), "--column t is the time column");
    }
    // A weighting that does not exist is a usage error (exit 2, as every option value
    // clap checks), naming the option and the value.
    let o = roadsim(&["comfort", "--data", d, "--column", "a", "--weighting", "wz"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("'wz'") && err.contains("--weighting"), "{err}");
    let o = roadsim(&["comfort", "--data", d, "--column", "a", "--weighting", "WD"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let missing = dir.path().join("missing.csv");
    assert_one_line_error(
        &roadsim(&[
            "comfort",
            "--data",
            missing.to_str().unwrap(),
            "--column",
            "a",
        ]),
        "missing.csv",
    );
    let out = dir.path().join("never.json");
    let o = roadsim(&[
        "comfort",
        "--data",
        d,
        "--column",
        "nope",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!out.exists());
}

#[test]
fn sensitivity_writes_contract_json_tables_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 200.0, 12.0);
    let out = dir.path().join("sens");
    let run = |out: &Path| {
        sensitivity(
            &["--excitation", exc.to_str().unwrap()],
            out,
            &[
                "--params",
                "corner.fl.spring,corner.fl.damper,body.iyy",
                "--sweep-points",
                "7",
                "--sobol-samples",
                "32",
                "--bootstrap",
                "50",
                "--morris-trajectories",
                "4",
            ],
        )
    };
    let o = run(&out);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("sensitivity.json"));
    assert_eq!(v["index"], "a_w_wk");
    let j0 = v["nominal"].as_f64().unwrap();
    assert!(j0 > 0.0);
    let params = v["parameters"].as_array().unwrap();
    assert_eq!(params.len(), 3);
    for p in params {
        for key in ["name", "nominal", "elasticity", "sweep", "acceptable"] {
            assert!(p.get(key).is_some(), "{key} missing");
        }
        let sw = &p["sweep"];
        assert_eq!(sw["values"].as_array().unwrap().len(), 7);
        assert_eq!(sw["index"].as_array().unwrap().len(), 7);
        // The model's elasticity agrees with central differences.
        let (e, fd) = (
            p["elasticity"].as_f64().unwrap(),
            p["elasticity_fd"].as_f64().unwrap(),
        );
        assert!((e - fd).abs() < 1e-3 * (1.0 + e.abs()), "{e} vs {fd}");
        // An end is open exactly when it is the swept range's with J within the limit there.
        if let Some(iv) = p["acceptable"].as_array() {
            let limit = v["limit"].as_f64().unwrap();
            let (vals, js) = (
                sw["values"].as_array().unwrap(),
                sw["index"].as_array().unwrap(),
            );
            for (k, end) in [(0, 0), (1, vals.len() - 1)] {
                let open = iv[k] == vals[end] && js[end].as_f64().unwrap() <= limit;
                assert_eq!(p["acceptable_open"][k], open, "{p}");
            }
        } else {
            assert!(p["acceptable_open"].is_null());
        }
    }
    // The `acceptable` table's rows carry the JSON's intervals and open flags.
    let table = std::fs::read_to_string(out.join("acceptable.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let with: Vec<&serde_json::Value> = params
        .iter()
        .filter(|p| !p["acceptable"].is_null())
        .collect();
    assert_eq!(rows.len(), with.len(), "{table}");
    for (row, p) in rows.iter().zip(with) {
        assert_eq!(row[0], p["name"].as_str().unwrap());
        for k in 0..2 {
            let flag = p["acceptable_open"][k].as_bool().unwrap();
            assert_eq!(row[3 + k], if flag { "true" } else { "false" }, "{table}");
        }
    }
    let sobol = v["sobol"].as_array().unwrap();
    assert_eq!(sobol.len(), 3);
    for s in sobol {
        for key in ["name", "s1", "st", "s1_ci95", "st_ci95"] {
            assert!(s.get(key).is_some(), "{key} missing");
        }
    }
    for f in [
        "tornado.svg",
        "sweeps.svg",
        "sobol.svg",
        "morris.svg",
        "parameters.csv",
        "parameters.parquet",
        "acceptable.csv",
        "acceptable.parquet",
        "sweeps.csv",
        "sobol.csv",
        "morris.parquet",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // Same inputs, same bytes.
    let out2 = dir.path().join("sens2");
    let o = run(&out2);
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(out.join("sensitivity.json")).unwrap(),
        std::fs::read(out2.join("sensitivity.json")).unwrap()
    );
}

#[test]
fn sensitivity_errors_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 100.0, 2.0);
    let v = fixture();
    let out = dir.path().join("o");
    let base = |extra: &[&str]| -> Output {
        let mut a = vec![
            "sensitivity",
            "--vehicle",
            v.to_str().unwrap(),
            "--excitation",
            exc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-sobol",
            "--no-morris",
        ];
        a.extend_from_slice(extra);
        roadsim(&a)
    };
    assert_one_line_error(&base(&["--sensor", "dashboard"]), "dashboard");
    assert_one_line_error(&base(&["--params", "corner.xx.spring"]), "corner.xx.spring");
    assert_usage_error(&base(&["--limit=-1"]), "--limit");
    assert_usage_error(
        &base(&["--road-step", "0.01"]),
        "--road-step applies to road tests",
    );
    let road = support::fixture_path("belgian_block.csv");
    let o = sensitivity(
        &["--profile", road.to_str().unwrap(), "--speed", "10"],
        &out,
        &[LOCAL_ONLY, &["--road-step=-1"]].concat(),
    );
    assert_usage_error(&o, "--road-step must be in (0, 0.5]");
    assert!(!out.exists());
    // An excitation that does not move the rig: J = 0, no elasticity exists.
    let still = dir.path().join("still.csv");
    write_csv(
        &still,
        200.0,
        &["u_fl", "u_fr", "u_rl", "u_rr"].map(|c| (c, vec![0.0; 400])),
    );
    let o = sensitivity(
        &["--excitation", still.to_str().unwrap()],
        &out,
        &["--no-sobol", "--no-morris"],
    );
    assert_one_line_error(&o, "still.csv: every spindle input");
    assert!(!out.exists());
    // An excitation without a corner's column names the file and the column.
    let bad = dir.path().join("bad.csv");
    write_csv(
        &bad,
        100.0,
        &[("u_fl", vec![0.0; 64]), ("u_fr", vec![0.0; 64])],
    );
    let o = roadsim(&[
        "sensitivity",
        "--vehicle",
        v.to_str().unwrap(),
        "--excitation",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "u_rl");
    assert!(!out.exists());
}

#[test]
fn optimize_reports_optimum_active_constraints_and_pareto_front() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 200.0, 10.0);
    let out = dir.path().join("opt");
    let o = optimize(
        &["--excitation", exc.to_str().unwrap()],
        &out,
        &[
            "--params",
            "corner.*.damper",
            "--travel-limit",
            "0.012",
            "--pareto-points",
            "3",
            "--max-iterations",
            "15",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("optimize.json"));
    let r = &v["result"];
    let (j0, j) = (
        r["index_initial"].as_f64().unwrap(),
        r["index"].as_f64().unwrap(),
    );
    assert!(j <= j0 * (1.0 + 1e-9), "{j} > {j0}");
    // Every constraint holds at the optimum (to the solver's feasibility tolerance 1e-6).
    // First-order optimal: to the KKT tolerance, or to the floor the finite-difference noise
    // allows (`noise_limited`, its residual under `kkt_floor`).
    let status = r["status"].as_str().unwrap();
    assert!(status == "converged" || status == "noise_limited", "{r}");
    let kkt = r["kkt_residual"].as_f64().unwrap();
    assert!(kkt <= 1e-6_f64.max(r["kkt_floor"].as_f64().unwrap()), "{r}");
    for c in r["constraints"].as_array().unwrap() {
        let (val, lim) = (c["value"].as_f64().unwrap(), c["limit"].as_f64().unwrap());
        assert!(val <= lim * (1.0 + 1e-6), "{c}");
    }
    assert!(v["active_constraints"].is_array());
    assert_eq!(v["pareto"].as_array().unwrap().len(), 3);
    for f in ["pareto.svg", "pareto.csv", "optimized_vehicle.toml"] {
        assert!(out.join(f).exists(), "{f}");
    }
    // The front's table: every point marked feasible holds its limit.
    let csv = std::fs::read_to_string(out.join("pareto.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "travel_limit,a_w,travel,max_violation,feasible"
    );
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        if v[4] == 1.0 {
            assert!(v[2] <= v[0] * (1.0 + 1e-6) && v[3] <= 1e-6, "{line}");
        } else {
            assert!(v[3] > 1e-6, "{line}");
        }
    }
    // The converged run above is silent; a travel limit that no damper setting meets is
    // written too (the best compromise), with one warning line.
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
    let tight = dir.path().join("tight");
    let o = optimize(
        &["--excitation", exc.to_str().unwrap()],
        &tight,
        &[
            "--params",
            "corner.*.damper",
            "--travel-limit",
            "1e-9",
            "--pareto-points",
            "0",
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.starts_with("warning:") && err.contains("cannot be met"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(tight.join("optimize.json").exists());
    assert_usage_error(
        &optimize(
            &["--excitation", exc.to_str().unwrap()],
            &dir.path().join("x"),
            &["--travel-limit", "0"],
        ),
        "--travel-limit",
    );
    assert!(!dir.path().join("x").exists());
    assert_usage_error(
        &optimize(
            &["--excitation", exc.to_str().unwrap()],
            &dir.path().join("y"),
            &["--fd-step", "0.5"],
        ),
        "--fd-step: SQP setting fd_step",
    );
    assert!(!dir.path().join("y").exists());
}

#[test]
fn terrain_path_sources_drive_sensitivity_and_road_holding_design() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sens");
    let road = [
        "--road-class",
        "C",
        "--length",
        "60",
        "--speed",
        "10",
        "--rate",
        "200",
    ];
    let o = sensitivity(
        &road,
        &out,
        &[
            "--params",
            "corner.rl.spring,corner.rl.damper",
            "--sweep-points",
            "5",
            "--no-sobol",
            "--no-morris",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("sensitivity.json"));
    assert!(v["nominal"].as_f64().unwrap() > 0.0);

    let out = dir.path().join("opt");
    let v = fixture();
    let o = roadsim(
        &[
            &["optimize", "--vehicle", v.to_str().unwrap()],
            &road[..],
            &[
                "--out",
                out.to_str().unwrap(),
                "--params",
                "corner.fl.damper,corner.rl.damper",
                "--pareto-points",
                "0",
                "--max-iterations",
                "8",
            ],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("optimize.json"));
    assert_eq!(v["road_holding_constrained"], true);
    let names: Vec<String> = v["result"]["constraints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap().to_string())
        .collect();
    assert!(names.iter().any(|n| n == "tire_load.fl"), "{names:?}");
    // Two sources at once is bad usage (exit 2).
    let o = optimize(
        &["--road-class", "C", "--excitation", "x.csv"],
        &dir.path().join("z"),
        &[],
    );
    assert_eq!(o.status.code(), Some(2));
    assert_usage_error(
        &sensitivity(&["--road-class", "Q"], &dir.path().join("z"), &[]),
        "options --road-class/--length: invalid setting road class",
    );
}

/// The demo's library entry point: nominal comfort, sensitivity and design with figures.
#[test]
fn comfort_study_library_entry_returns_data_figures_and_summary() {
    use roadsim::report::sensitivity::{comfort_study, DesignRequest};
    use roadsim::sensitivity::design::{DesignLimits, SqpSettings, TravelMeasure};
    use roadsim::sensitivity::morris::MorrisSettings;
    use roadsim::sensitivity::sobol::SobolSettings;
    use roadsim::sensitivity::study::StudySettings;
    use roadsim::sensitivity::vehicle::Excitation;
    use roadsim::sensitivity::NoProgress;
    use roadsim::vehicle::Vehicle;

    let text = std::fs::read_to_string(fixture()).unwrap();
    let vehicle = Vehicle::from_toml(&text, &fixture()).unwrap();
    let fs = 200.0;
    let n = 2000;
    let col = |lag: f64| -> Vec<f64> {
        (0..n)
            .map(|k| 0.01 * (2.0 * PI * 1.3 * (k as f64 / fs - lag)).sin())
            .collect()
    };
    let exc = Excitation {
        dt: 1.0 / fs,
        u: vec![col(0.0), col(0.05), col(0.22), col(0.27)],
    };
    let params: Vec<_> = ["corner.fl.damper", "corner.rl.damper"]
        .iter()
        .map(|p| vehicle.param(p).unwrap())
        .collect();
    let settings = StudySettings {
        sweep_points: 5,
        sobol: Some(SobolSettings {
            samples: 16,
            bootstrap: 10,
            seed: 1,
        }),
        morris: Some(MorrisSettings {
            trajectories: 3,
            levels: 4,
            seed: 1,
        }),
        ..StudySettings::default()
    };
    let req = DesignRequest {
        params: params.clone(),
        limits: DesignLimits {
            travel: f64::NAN,
            measure: TravelMeasure::Peak,
            tire_load_fraction: 0.3,
        },
        pareto_points: 3,
        settings: SqpSettings {
            max_iterations: 5,
            ..SqpSettings::default()
        },
    };
    let s = comfort_study(
        &vehicle,
        &params,
        "seat",
        &exc,
        &settings,
        Some(&req),
        &NoProgress,
    )
    .unwrap();
    assert!((s.nominal.iso2631.a_w / s.sensitivity.nominal - 1.0).abs() < 1e-3);
    assert!(s.nominal.absorbed_power_w > 0.0);
    let names: Vec<&str> = s.figures.iter().map(|(n, _)| n.as_str()).collect();
    for f in [
        "tornado.svg",
        "sweeps.svg",
        "sobol.svg",
        "morris.svg",
        "pareto.svg",
    ] {
        assert!(names.contains(&f), "{f} missing from {names:?}");
    }
    assert!(s.figures.iter().all(|(_, svg)| svg.contains("<svg")));
    assert!(s.summary.len() >= 4 && s.design.is_some());
}

// ---------------------------------------------------------------------------------------
// Design optimisation against independent references.

/// The quarter car of `tests/reference/design_quarter_car.py`: stationary r.m.s. values
/// under white-noise road velocity from the Lyapunov equation A P + P Aᵀ + q B Bᵀ = 0,
/// solved here as the Kronecker system (I⊗A + A⊗I) vec P = −q vec(B Bᵀ) (scipy uses
/// Bartels–Stewart; the reference optimum is from the closed forms).
struct QuarterCar {
    names: Vec<String>,
    corners: Vec<String>,
    ms: f64,
    mu: f64,
    kt: f64,
    g: f64,
    q: f64,
}

impl QuarterCar {
    fn from_reference(r: &serde_json::Value) -> Self {
        Self {
            names: vec!["ks".into(), "cs".into()],
            corners: vec!["qc".into()],
            ms: r["ms"].as_f64().unwrap(),
            mu: r["mu"].as_f64().unwrap(),
            kt: r["kt"].as_f64().unwrap(),
            g: r["g"].as_f64().unwrap(),
            q: r["q"].as_f64().unwrap(),
        }
    }
    /// (r.m.s. body acceleration, r.m.s. deflection, r.m.s. tire load / static load).
    fn rms(&self, ks: f64, cs: f64) -> (f64, f64, f64) {
        use nalgebra::{DMatrix, DVector, Matrix4};
        let (ms, mu, kt) = (self.ms, self.mu, self.kt);
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 0.0, 1.0, -1.0,
            0.0, 0.0, 0.0, 1.0,
            -ks / ms, 0.0, -cs / ms, cs / ms,
            ks / mu, -kt / mu, cs / mu, -cs / mu,
        );
        let b = [0.0, -1.0, 0.0, 0.0];
        // Column-major vec: vec(A P + P Aᵀ) = (I⊗A + A⊗I) vec P.
        let mut k = DMatrix::<f64>::zeros(16, 16);
        let mut rhs = DVector::<f64>::zeros(16);
        for i in 0..4 {
            for j in 0..4 {
                let row = i + 4 * j;
                rhs[row] = -self.q * b[i] * b[j];
                for l in 0..4 {
                    k[(row, l + 4 * j)] += a[(i, l)];
                    k[(row, i + 4 * l)] += a[(j, l)];
                }
            }
        }
        let p = k.lu().solve(&rhs).unwrap();
        let pm = |i: usize, j: usize| p[i + 4 * j];
        let c = [a[(2, 0)], a[(2, 1)], a[(2, 2)], a[(2, 3)]];
        let mut acc2 = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                acc2 += c[i] * pm(i, j) * c[j];
            }
        }
        (
            acc2.sqrt(),
            pm(0, 0).sqrt(),
            kt * pm(1, 1).sqrt() / ((ms + mu) * self.g),
        )
    }
}

impl roadsim::sensitivity::design::DesignModel for QuarterCar {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn corners(&self) -> &[String] {
        &self.corners
    }
    fn respond(
        &self,
        p: &[f64],
    ) -> Result<roadsim::sensitivity::design::DesignResponse, roadsim::sensitivity::SensitivityError>
    {
        let (acc, travel, tire) = self.rms(p[0], p[1]);
        Ok(roadsim::sensitivity::design::DesignResponse {
            index: acc,
            travel_peak: Vec::new(),
            travel_rms: vec![travel],
            tire_load_ratio: vec![tire],
            travel_samples: Vec::new(),
        })
    }
}

/// The SQP optimum of the quarter car (minimum r.m.s. body acceleration under an r.m.s.
/// travel limit and road holding) against the closed-form optimum (confirmed by scipy
/// SLSQP): spring on its lower bound, damper where the travel limit is active, the travel
/// multiplier of the closed form, road holding inactive.
#[test]
fn sqp_matches_the_quarter_car_reference_optimum() {
    use roadsim::sensitivity::design::{
        optimize, DesignLimits, DesignStatus, SqpSettings, TravelMeasure,
    };
    use roadsim::sensitivity::{Bounds, NoProgress};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/design_quarter_car.json");
    let r: serde_json::Value = support::read_json(path);
    let qc = QuarterCar::from_reference(&r);
    // The model itself against scipy's Lyapunov solution.
    for c in r["checks"].as_array().unwrap() {
        let (acc, travel, tire) = qc.rms(c["ks"].as_f64().unwrap(), c["cs"].as_f64().unwrap());
        for (got, key) in [(acc, "acc"), (travel, "travel"), (tire, "tire")] {
            let want = c[key].as_f64().unwrap();
            assert!((got / want - 1.0).abs() < 1e-9, "{key}: {got} vs {want}");
        }
    }
    let b = &r["bounds"];
    let range = |k: &str| [b[k][0].as_f64().unwrap(), b[k][1].as_f64().unwrap()];
    let (ks_r, cs_r) = (range("ks"), range("cs"));
    let bounds = Bounds::new(&qc.names, vec![ks_r[0], cs_r[0]], vec![ks_r[1], cs_r[1]]).unwrap();
    let limit = r["travel_limit"].as_f64().unwrap();
    let limits = DesignLimits {
        travel: limit,
        measure: TravelMeasure::Rms,
        tire_load_fraction: r["tire_load_fraction"].as_f64().unwrap(),
    };
    let p0: Vec<f64> = r["p0"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let settings = SqpSettings::default();
    let res = optimize(&qc, &p0, &bounds, &limits, &settings, &NoProgress).unwrap();
    assert_eq!(res.status, DesignStatus::Converged, "{res:?}");
    assert!((res.index_initial / r["index_initial"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    let opt = res.optimum();
    let (ks, cs) = (
        r["optimum"]["ks"].as_f64().unwrap(),
        r["optimum"]["cs"].as_f64().unwrap(),
    );
    // Tolerances: the KKT tolerance 1e-6 bounds the error in the damper (a smooth
    // minimum on the constraint, where the error is first order in the violation ≤ 1e-6).
    assert!(
        res.parameters[0].at_bound && (opt[0] - ks).abs() < 1e-6 * ks,
        "{opt:?}"
    );
    assert!((opt[1] / cs - 1.0).abs() < 1e-5, "{} vs {cs}", opt[1]);
    assert!((res.index / r["index"].as_f64().unwrap() - 1.0).abs() < 1e-6);
    let travel = &res.constraints[0];
    let tire = &res.constraints[1];
    assert_eq!(travel.name, "travel_rms.qc");
    assert!(travel.active && travel.value <= limit * (1.0 + settings.feasibility));
    let lam = r["travel_multiplier"].as_f64().unwrap();
    assert!(
        (travel.multiplier / lam - 1.0).abs() < 1e-4,
        "{} vs {lam}",
        travel.multiplier
    );
    assert!(!tire.active && tire.multiplier < 1e-6, "{tire:?}");
    assert!((tire.value / r["tire_load"].as_f64().unwrap() - 1.0).abs() < 1e-5);
}

/// The M151 rig run (fixtures) as a design problem: the springs and dampers of the nominal
/// vehicle, peak-travel limit = the nominal design's travel (as `roadsim demo` does).
fn m151_rig_design() -> (
    roadsim::vehicle::Vehicle,
    roadsim::sensitivity::vehicle::Excitation,
    Vec<roadsim::vehicle::params::ParamId>,
) {
    use roadsim::sensitivity::vehicle::Excitation;
    use roadsim::vehicle::Vehicle;
    let text = std::fs::read_to_string(fixture()).unwrap();
    let vehicle = Vehicle::from_toml(&text, &fixture()).unwrap();
    let run = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151_rig_run.csv");
    let names = ["u_fl", "u_fr", "u_rl", "u_rr"];
    let ts = roadsim::io::read_timeseries(&run, &names).unwrap();
    let u = names
        .iter()
        .map(|n| ts.column(n).unwrap().to_vec())
        .collect();
    let mut params = vehicle.expand("corner.*.spring", "test").unwrap();
    params.extend(vehicle.expand("corner.*.damper", "test").unwrap());
    (vehicle, Excitation { dt: ts.dt, u }, params)
}

/// Peak |body over corner − spindle| per corner, computed here from the model's CG
/// channels and the corner geometry (independently of the design code).
fn peak_deflections(
    vehicle: &roadsim::vehicle::Vehicle,
    exc: &roadsim::sensitivity::vehicle::Excitation,
) -> Vec<f64> {
    use roadsim::vehicle::model::{simulate, Channel};
    let u: Vec<&[f64]> = exc.u.iter().map(Vec::as_slice).collect();
    let out = simulate(
        vehicle,
        exc.dt,
        &u,
        &[Channel::Bounce, Channel::Pitch, Channel::Roll],
    )
    .unwrap();
    let body = vehicle.body();
    vehicle
        .corners()
        .iter()
        .zip(&exc.u)
        .map(|(c, uc)| {
            (0..uc.len())
                .map(|k| {
                    let z =
                        out[0][k] - (c.x - body.cg_x) * out[1][k] + (c.y - body.cg_y) * out[2][k];
                    (z - uc[k]).abs()
                })
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Suspension travel is a deviation from static equilibrium: raising every spindle by
/// 10 mm moves the body with them (the run starts at rest at equilibrium under the first
/// sample), so the design's deflection records are unchanged, and at the first sample —
/// at rest, with the spindles level — each corner's deflection is its static offset
/// under the first sample only. The records used to carry the 10 mm as travel.
#[test]
fn rig_design_travel_is_unchanged_by_a_static_offset_of_the_spindles() {
    use roadsim::sensitivity::design::DesignModel;
    use roadsim::sensitivity::vehicle::{Excitation, RigDesign};
    let (vehicle, exc, params) = m151_rig_design();
    let p: Vec<f64> = params.iter().map(|&id| vehicle.get(id)).collect();
    let shifted = Excitation {
        dt: exc.dt,
        u: exc
            .u
            .iter()
            .map(|c| c.iter().map(|v| v + 0.01).collect())
            .collect(),
    };
    let a = RigDesign::new(&vehicle, &params, "seat", &exc)
        .unwrap()
        .respond(&p)
        .unwrap();
    let b = RigDesign::new(&vehicle, &params, "seat", &shifted)
        .unwrap()
        .respond(&p)
        .unwrap();
    for (ra, rb) in a.travel_samples.iter().zip(&b.travel_samples) {
        for (x, y) in ra.iter().zip(rb) {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
    }
    for (x, y) in a.travel_peak.iter().zip(&b.travel_peak) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    // At rest under a level offset alone the body rises by it: no deflection at all.
    let level = Excitation {
        dt: exc.dt,
        u: vec![vec![0.01; 64]; 4],
    };
    let r = RigDesign::new(&vehicle, &params, "seat", &level)
        .unwrap()
        .respond(&p)
        .unwrap();
    for pk in r
        .travel_peak
        .iter()
        .chain(&peak_deflections(&vehicle, &level))
    {
        assert!(pk.abs() < 1e-15, "{pk}");
    }
}

/// The M151 rig-mode design ends converged and feasible, and its optimum satisfies the KKT
/// conditions checked here independently: multipliers ≥ 0, complementary slackness, every
/// sample carrying a multiplier above the KKT tolerance at the limit, and stationarity of the Lagrangian with the
/// gradients of J and of the active samples' deflections recomputed by central differences
/// of the model (relative step 1e-6 in physical units, not the optimiser's step of a few
/// 1e-5 of each range). The Pareto front of the same study is monotone and every feasible point holds
/// under an independent evaluation of its design.
#[test]
fn m151_rig_design_converges_feasible_with_kkt_and_monotone_front() {
    use roadsim::sensitivity::design::{
        DesignLimits, DesignModel, DesignStatus, SqpSettings, StartSettings, TravelMeasure,
    };
    use roadsim::sensitivity::vehicle::{design_study, DesignSource, RigDesign};
    use roadsim::sensitivity::NoProgress;
    let (vehicle, exc, params) = m151_rig_design();
    let settings = SqpSettings::default();
    let limits = DesignLimits {
        travel: f64::NAN,
        measure: TravelMeasure::Peak,
        tire_load_fraction: 0.3,
    };
    let study = design_study(
        &vehicle,
        &params,
        "seat",
        DesignSource::Rig(&exc),
        &limits,
        4,
        &settings,
        &StartSettings::default(),
        &NoProgress,
    )
    .unwrap();
    let res = &study.result;
    assert_eq!(res.status, DesignStatus::Converged, "{res:?}");
    assert!(res.kkt_residual <= settings.tolerance);
    assert!(res.index < res.index_initial);
    let limit = study.travel_limit;
    // The nominal design's travel, independently: the default limit.
    let nominal = peak_deflections(&vehicle, &exc);
    assert!((nominal.iter().fold(0.0_f64, |a, &b| a.max(b)) / limit - 1.0).abs() < 1e-12);
    // Feasibility of the optimum, independently.
    let model = RigDesign::new(&vehicle, &params, "seat", &exc).unwrap();
    let index = model.comfort_index();
    let p = res.optimum();
    let at_opt = index.vehicle_at(&p).unwrap();
    let peaks = peak_deflections(&at_opt, &exc);
    for (c, pk) in res.constraints.iter().zip(&peaks) {
        assert!((c.value / pk - 1.0).abs() < 1e-12, "{c:?} vs {pk}");
        assert!(*pk <= limit * (1.0 + settings.feasibility), "{c:?}");
        // Multipliers ≥ 0 and complementary slackness.
        assert!(c.multiplier >= 0.0);
        assert!(
            c.multiplier * (1.0 - pk / limit) <= settings.tolerance,
            "{c:?}"
        );
        let sum: f64 = c.samples.iter().map(|s| s.multiplier).sum();
        assert!(
            (sum - c.multiplier).abs() <= 1e-6 * (1.0 + c.multiplier),
            "{c:?}"
        );
        // Each sample: complementary slackness, and one carrying a real share of its
        // constraint's multiplier (above the KKT tolerance and 1e-3 of the total; near-peak
        // samples just short of the limit may keep a residual 1e-6) sits at the limit.
        for s in &c.samples {
            assert!(s.multiplier > 0.0);
            let slack = 1.0 - s.deflection.abs() / limit;
            assert!(
                s.multiplier * slack <= settings.tolerance,
                "{s:?} of {}",
                c.name
            );
            if s.multiplier > settings.tolerance.max(1e-3 * c.multiplier) {
                assert!(slack < 1e-6, "{s:?} of {}", c.name);
            }
        }
    }
    assert!(res
        .constraints
        .iter()
        .any(|c| c.active && c.multiplier > 1e-3));
    // Stationarity on the unit box: ∂f/∂z + Σ λ_s ∂(±d_s/T)/∂z, f = J/J0.
    let bounds = index.ranges().unwrap();
    let j0 = res.index_initial;
    let mut grad_f = Vec::new();
    let mut grad_l = Vec::new();
    for i in 0..p.len() {
        let h = 1e-6 * p[i];
        let (mut pp, mut pm) = (p.clone(), p.clone());
        pp[i] += h;
        pm[i] -= h;
        let (rp, rm) = (model.respond(&pp).unwrap(), model.respond(&pm).unwrap());
        let width = bounds.hi[i] - bounds.lo[i];
        let df = (rp.index - rm.index) / (2.0 * h) * width / j0;
        let mut dl = df;
        for (j, c) in res.constraints.iter().enumerate() {
            for s in &c.samples {
                let sign = s.deflection.signum();
                let dd =
                    (rp.travel_samples[j][s.sample] - rm.travel_samples[j][s.sample]) / (2.0 * h);
                dl += s.multiplier * sign * dd * width / limit;
            }
        }
        grad_f.push(df);
        grad_l.push(dl);
    }
    let scale = 1.0 + grad_f.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    for (i, &gl) in grad_l.iter().enumerate() {
        let z = (p[i] - bounds.lo[i]) / (bounds.hi[i] - bounds.lo[i]);
        // A positive component may push against the lower bound, a negative one against
        // the upper bound (bound multiplier); otherwise it must vanish. The bound on the
        // residual: the solver's tolerance plus the error of these differences (~1e-6 of
        // the gradient).
        let distance = if gl > 0.0 { z } else { 1.0 - z };
        assert!(
            gl.abs() * distance.min(1.0) / scale < 1e-5,
            "{}: ∂L/∂z = {gl} (∂f/∂z = {}, z = {z})",
            res.parameters[i].name,
            grad_f[i]
        );
    }
    // The Pareto front: monotone over the feasible points, each verified independently.
    let front = &study.pareto;
    assert_eq!(front.len(), 4);
    let mut last: Option<f64> = None;
    let mut feasible = 0;
    for pt in front {
        if !pt.feasible {
            assert!(pt.max_violation > settings.feasibility, "{pt:?}");
            assert_ne!(pt.status, DesignStatus::Converged, "{pt:?}");
            continue;
        }
        assert_eq!(pt.status, DesignStatus::Converged, "{pt:?}");
        let v = index.vehicle_at(&pt.parameters).unwrap();
        let worst = peak_deflections(&v, &exc)
            .into_iter()
            .fold(0.0_f64, f64::max);
        assert!(
            worst <= pt.travel_limit * (1.0 + settings.feasibility),
            "{pt:?}"
        );
        assert!((worst / pt.travel - 1.0).abs() < 1e-12);
        if let Some(prev) = last {
            assert!(pt.index <= prev, "front not monotone at {pt:?}");
        }
        last = Some(pt.index);
        feasible += 1;
    }
    assert!(feasible >= 3, "{front:?}");
}

/// The terrain-path design of the M151 (fixtures: Belgian block at 10 m/s, 200 Hz; peak
/// travel and r.m.s. dynamic tire load ≤ 0.8 of static at every corner). The traverse is a
/// fixed-step RK4 integration across the tire's touch-down discontinuity (the damping force
/// c·δ̇ appears at contact), so its responses jump slightly with the parameters: the solver
/// must find that noise and end either first-order optimal to the floor it sets or, at the
/// iteration limit, say so — feasible to 1e-6 in either case under an independent
/// evaluation of travel and tire loads from the traverse.
#[test]
fn m151_terrain_design_is_feasible_and_first_order_to_the_noise_floor() {
    use roadsim::sensitivity::design::{
        optimize, DesignLimits, DesignStatus, SqpSettings, TravelMeasure,
    };
    use roadsim::sensitivity::vehicle::TerrainDesign;
    use roadsim::sensitivity::NoProgress;
    use roadsim::vehicle::terrain::{Profile, TerrainModel, TerrainSettings};
    let (vehicle, _, params) = m151_rig_design();
    let table = roadsim::io::read_table(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/belgian_block.csv"),
        &["x"],
    )
    .unwrap();
    let profile = Profile::from_table(&table).unwrap();
    let ts = TerrainSettings::new(10.0, 200.0).unwrap();
    let model = TerrainDesign::new(&vehicle, &params, "seat", &profile, &ts).unwrap();
    let index = model.comfort_index();
    // The independent evaluation: peak deflection and tire-load ratio per corner.
    let evaluate = |v: &roadsim::vehicle::Vehicle| -> (Vec<f64>, Vec<f64>) {
        let tm = TerrainModel::new(v.file()).unwrap();
        let statics: Vec<f64> = tm.tires().map(|t| t.static_force).collect();
        let rec = tm.traverse(&profile, &ts).unwrap();
        let body = v.body();
        let mut peaks = Vec::new();
        let mut tire = Vec::new();
        for (i, c) in v.corners().iter().enumerate() {
            let mut pk = 0.0_f64;
            for k in 0..rec.t.len() {
                let z = rec.bounce[k] - (c.x - body.cg_x) * rec.pitch[k]
                    + (c.y - body.cg_y) * rec.roll[k];
                pk = pk.max((z - (rec.u[i][k] - rec.u[i][0])).abs());
            }
            peaks.push(pk);
            let f = &rec.tire_force[i];
            let ms = f.iter().map(|x| (x - statics[i]).powi(2)).sum::<f64>() / f.len() as f64;
            tire.push(ms.sqrt() / statics[i]);
        }
        (peaks, tire)
    };
    let p0 = index.nominal();
    let travel = evaluate(&vehicle).0.into_iter().fold(0.0_f64, f64::max);
    let limits = DesignLimits {
        travel,
        measure: TravelMeasure::Peak,
        tire_load_fraction: 0.8,
    };
    let settings = SqpSettings::default();
    let bounds = index.ranges().unwrap();
    let r = optimize(&model, &p0, &bounds, &limits, &settings, &NoProgress).unwrap();
    // The discontinuity is seen (a smooth model gives ~1e-14).
    assert!(r.noise > 1e-8, "{}", r.noise);
    match r.status {
        DesignStatus::NoiseLimited | DesignStatus::Converged => {
            assert!(r.kkt_residual <= r.kkt_floor.max(settings.tolerance))
        }
        // Truthful: not first-order optimal to the floor within the iterations, but the
        // returned point must still be feasible (final polish).
        DesignStatus::MaxIterations => assert!(r.kkt_residual > r.kkt_floor),
        _ => panic!("{r:?}"),
    }
    assert!(r.max_violation <= settings.feasibility, "{r:?}");
    assert!(r.index < r.index_initial);
    let (peaks, tire) = evaluate(&index.vehicle_at(&r.optimum()).unwrap());
    let values: Vec<f64> = peaks.iter().chain(&tire).copied().collect();
    assert_eq!(values.len(), r.constraints.len());
    for (c, v) in r.constraints.iter().zip(&values) {
        assert!((c.value / v - 1.0).abs() < 1e-12, "{c:?} vs {v}");
        assert!(*v <= c.limit * (1.0 + settings.feasibility), "{c:?}");
        assert!(c.multiplier >= 0.0);
    }
    // Road holding binds somewhere (the limit is what keeps the dampers up).
    assert!(r
        .constraints
        .iter()
        .any(|c| c.name.starts_with("tire_load") && c.active));
}

/// The terrain path re-drives the road for every parameter vector: J0 and the elasticities
/// of `roadsim sensitivity --profile` (tire and unsprung parameters included) against the
/// SciPy full-model reference of `tests/reference/terrain_comfort.py` (DOP853 on the
/// continuous model and the analog Wk filter, central differences of its J at the same
/// relative steps).
#[test]
fn terrain_path_index_and_elasticities_match_the_scipy_reference() {
    let r = support::read_json(support::data_path("terrain_comfort.json"));
    let dir = tempfile::tempdir().unwrap();
    let names: Vec<&str> = r["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    let (speed, rate) = (r["speed"].to_string(), r["rate"].to_string());
    let list = names.join(",");
    let profile = support::data_path("terrain_comfort_profile.csv");
    let run = |out: &Path, extra: &[&str]| -> serde_json::Value {
        let o = sensitivity(
            &[
                "--profile",
                profile.to_str().unwrap(),
                "--speed",
                &speed,
                "--rate",
                &rate,
            ],
            out,
            &[&["--params", &list], LOCAL_ONLY, extra].concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
        support::read_json(out.join("sensitivity.json"))
    };
    let elasticity = |v: &serde_json::Value, name: &str, key: &str| -> f64 {
        v["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|q| q["name"] == name)
            .unwrap()[key]
            .as_f64()
            .unwrap()
    };
    // Like with like: the reference's central differences at the gradient step 1e-2 and at
    // its check step, half of it.
    let pinned = run(&dir.path().join("pinned"), &["--road-step", "0.01"]);
    let (j0, want) = (
        pinned["nominal"].as_f64().unwrap(),
        r["index"].as_f64().unwrap(),
    );
    eprintln!("J0 {j0} vs {want}");
    // Measured: 1.3e-7 relative (roadsim's RK4 traverse at 1 kHz, PCHIP road, discrete Wk).
    assert!((j0 / want - 1.0).abs() < 5e-7, "J0 {j0} vs {want}");
    assert_eq!(pinned["gradient_step"].as_f64(), Some(0.01));
    assert!(pinned.get("index_noise").is_none());
    for p in r["parameters"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        for key in ["elasticity", "elasticity_fd"] {
            let (e, want) = (elasticity(&pinned, name, key), p[key].as_f64().unwrap());
            eprintln!(
                "{name:26} {key:14} {e:+.5} vs {want:+.5} ({:.1e})",
                e - want
            );
            // Measured: at most 2.7e-7 (corner.rl.tire_stiffness).
            assert!((e - want).abs() < 1e-6, "{name} {key}: {e} vs {want}");
        }
    }
    // The default step is sized from the index's noise: no tire lifts on this road, J is
    // smooth to rounding, and the step is small enough that the elasticities are the
    // derivative itself — the reference's Richardson extrapolation (4 E(h/2) − E(h)) / 3 of
    // its two differences, accurate to O(h⁴).
    let sized = run(&dir.path().join("sized"), &[]);
    let step = sized["gradient_step"].as_f64().unwrap();
    let noise = sized["index_noise"].as_f64().unwrap();
    assert!(noise < 1e-12 && step < 1e-4, "noise {noise}, step {step}");
    for p in r["parameters"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let (e1, e2) = (
            p["elasticity"].as_f64().unwrap(),
            p["elasticity_fd"].as_f64().unwrap(),
        );
        let exact = (4.0 * e2 - e1) / 3.0;
        for key in ["elasticity", "elasticity_fd"] {
            let e = elasticity(&sized, name, key);
            eprintln!(
                "{name:26} {key:14} {e:+.7} vs {exact:+.7} ({:.1e})",
                e - exact
            );
            // Measured: at most 2.7e-7 (corner.rl.tire_stiffness), as at the pinned step.
            assert!((e - exact).abs() < 1e-6, "{name} {key}: {e} vs {exact}");
        }
    }
}

/// On a rig file the spindles are driven, so tire and unsprung parameters cannot change the
/// body's response: their sensitivity is exactly zero, and `sensitivity` says so in one
/// warning line (exit 0, outputs written).
#[test]
fn rig_test_of_tire_parameters_warns_and_gives_zero_sensitivity() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 200.0, 10.0);
    let out = dir.path().join("s");
    let o = sensitivity(
        &["--excitation", exc.to_str().unwrap()],
        &out,
        &[
            &[
                "--params",
                "corner.fl.tire_stiffness,corner.rl.unsprung_mass,body.mass",
            ],
            LOCAL_ONLY,
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.starts_with("warning: "), "{err}");
    assert!(
        err.contains("corner.fl.tire_stiffness, corner.rl.unsprung_mass;"),
        "{err}"
    );
    let v: serde_json::Value = support::read_json(out.join("sensitivity.json"));
    for p in v["parameters"].as_array().unwrap() {
        let e = p["elasticity"].as_f64().unwrap();
        if p["name"] == "body.mass" {
            assert!(e < -0.1, "{e}");
        } else {
            assert_eq!(e, 0.0, "{}", p["name"]);
        }
    }
}

/// A rig test of a vehicle with non-linear corners (it was refused: "model sensitivities
/// need a linear vehicle"), its gradient by central differences of the non-linear
/// simulation. Driven by the spindle inputs of the scipy DOP853 record of that vehicle
/// (`tests/reference/vehicle_rk.py`), the nominal index equals the ISO 2631 a_w of that
/// record's own seat acceleration (measured 1.1e-4 relative: the integrator's error), and the
/// elasticities agree with the check differences at the study's other step (measured 4e-5).
#[test]
fn rig_test_of_nonlinear_corners_uses_the_nonlinear_model() {
    let dir = tempfile::tempdir().unwrap();
    let veh = support::data_path("vehicle_rk_nonlinear.toml");
    let rec = support::data_path("vehicle_rk_nonlinear.csv");
    let out = dir.path().join("s");
    let o = study_of(
        "sensitivity",
        &veh,
        &["--excitation", rec.to_str().unwrap()],
        &out,
        LOCAL_ONLY,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("sensitivity.json"));
    let c = dir.path().join("c.json");
    let o = roadsim(&[
        "comfort",
        "--data",
        rec.to_str().unwrap(),
        "--column",
        "seat_az",
        "--weighting",
        "wk",
        "--out",
        c.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c: serde_json::Value = support::read_json(&c);
    let (j, aw) = (v["nominal"].as_f64().unwrap(), c["a_w"].as_f64().unwrap());
    assert!((j / aw - 1.0).abs() < 3e-4, "{j} vs {aw}");
    let params = v["parameters"].as_array().unwrap();
    assert!(params.len() >= 11);
    for p in params {
        let (e, efd) = (
            p["elasticity"].as_f64().unwrap(),
            p["elasticity_fd"].as_f64().unwrap(),
        );
        assert!(
            e != 0.0 && (e - efd).abs() < 2e-4,
            "{}: {e} vs {efd}",
            p["name"]
        );
    }
}

/// A design iteration that stops short of its KKT tolerance at a feasible point (here on
/// the non-linear vehicle, whose J is kinked where its bump stops engage) says so in one
/// warning line; the files are written and the exit status is 0. It used to end
/// `max_iterations` without a word.
#[test]
fn optimize_that_stops_short_warns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let rec = support::data_path("vehicle_rk_nonlinear.csv");
    let o = study_of(
        "optimize",
        &support::data_path("vehicle_rk_nonlinear.toml"),
        &["--excitation", rec.to_str().unwrap()],
        &out,
        &["--pareto-points", "0"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("optimize.json"));
    let status = v["result"]["status"].as_str().unwrap();
    let err = stderr(&o);
    assert_eq!(
        status, "max_iterations",
        "the case no longer exercises the warning"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.starts_with("warning: the design iteration stopped (max_iterations)"),
        "{err}"
    );
}

/// Options `optimize` cannot honour are not passed over in silence: a rig test has no tire
/// loads (`--tire-load-fraction` is ignored, with a warning) and no tire or unsprung
/// parameters (named in a warning), and a Pareto front of one point is a usage error (it
/// gave an empty front).
#[test]
fn optimize_warns_of_options_a_rig_test_ignores() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 200.0, 10.0);
    let out = dir.path().join("o");
    let o = optimize(
        &["--excitation", exc.to_str().unwrap()],
        &out,
        &[
            "--params",
            "corner.fl.damper,corner.fl.tire_stiffness",
            "--tire-load-fraction",
            "0.1",
            "--pareto-points",
            "0",
            "--max-iterations",
            "3",
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("--tire-load-fraction applies to road tests"),
        "{err}"
    );
    assert!(
        err.contains("cannot change the index: corner.fl.tire_stiffness;"),
        "{err}"
    );
    let never = dir.path().join("never");
    let o = optimize(
        &["--excitation", exc.to_str().unwrap()],
        &never,
        &["--pareto-points", "1"],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("--pareto-points") && err.contains("at least 2"),
        "{err}"
    );
    assert!(!never.exists());
}

/// `--starts N`: the nominal design and N − 1 Latin-hypercube starts, each end listed in
/// optimize.json, the reported optimum the best feasible end; same seed, same bytes.
#[test]
fn optimize_from_several_starts_reports_every_end_and_the_best() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 200.0, 6.0);
    let run = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "--params",
            "corner.fl.damper,corner.rr.spring",
            "--pareto-points",
            "0",
            "--max-iterations",
            "15",
        ];
        a.extend_from_slice(extra);
        optimize(&["--excitation", exc.to_str().unwrap()], out, &a)
    };
    let out = dir.path().join("o");
    let o = run(&out, &["--starts", "3", "--seed", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("optimize.json"));
    let starts = v["starts"].as_array().unwrap();
    assert_eq!(starts.len(), 3);
    let vehicle: Vec<f64> = v["result"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["initial"].as_f64().unwrap())
        .collect();
    let best = v["best_start"].as_u64().unwrap() as usize;
    // The best start's own initial values are the result's (the nominal design for start 0).
    let first: Vec<f64> = starts[0]["start"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    if best == 0 {
        assert_eq!(first, vehicle);
    }
    let feasible_min = starts
        .iter()
        .filter(|s| s["max_violation"].as_f64().is_some_and(|m| m <= 1e-6))
        .map(|s| s["index"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(v["result"]["index"].as_f64().unwrap(), feasible_min, "{v}");
    assert_eq!(
        starts[best]["end"],
        serde_json::Value::Array(
            v["result"]["parameters"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["value"].clone())
                .collect()
        )
    );
    // The extra starts lie in the ranges and differ from the nominal design.
    for s in &starts[1..] {
        let x = s["start"].as_array().unwrap();
        for (xi, p) in x.iter().zip(v["result"]["parameters"].as_array().unwrap()) {
            let (lo, hi) = (
                p["bounds"][0].as_f64().unwrap(),
                p["bounds"][1].as_f64().unwrap(),
            );
            let xi = xi.as_f64().unwrap();
            assert!(xi >= lo && xi <= hi, "{xi} outside [{lo}, {hi}]");
        }
        assert_ne!(s["start"], starts[0]["start"]);
    }
    let again = dir.path().join("again");
    assert!(run(&again, &["--starts", "3", "--seed", "5"])
        .status
        .success());
    assert_eq!(
        std::fs::read(out.join("optimize.json")).unwrap(),
        std::fs::read(again.join("optimize.json")).unwrap()
    );
    // One start (the default) lists the nominal design alone.
    let one = dir.path().join("one");
    assert!(run(&one, &[]).status.success());
    let v1: serde_json::Value = support::read_json(one.join("optimize.json"));
    assert_eq!(v1["starts"].as_array().unwrap().len(), 1);
    assert_eq!(v1["best_start"], 0);
    assert_eq!(v1["starts"][0]["start"], starts[0]["start"]);
    let never = dir.path().join("never");
    let o = run(&never, &["--starts", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--starts"), "{}", stderr(&o));
    assert!(!never.exists());
}

/// A run stopped before its iteration found a feasible successor reports the best feasible
/// design it passed (here the feasible start: the nominal design sets the default travel
/// limit), not the infeasible last iterate. With one iteration the M151 run used to end 16 %
/// past its travel limit, with a warning that the limits "cannot be met".
#[test]
fn optimize_stopped_early_reports_the_best_feasible_design() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let rec = support::fixture_path("m151_rig_run.csv");
    let o = optimize(
        &["--excitation", rec.to_str().unwrap()],
        &out,
        &["--pareto-points", "0", "--max-iterations", "1"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("optimize.json"));
    let r = &v["result"];
    assert_eq!(r["status"], "max_iterations");
    // Feasible, to the last bits of the start's round trip through the optimiser's unit box
    // (the nominal design sets the limit, so the start sits on it: 2.2e-16 read here), as is
    // its index at most the start's.
    assert!(r["max_violation"].as_f64().unwrap() <= 1e-12, "{r}");
    let (j, j0) = (
        r["index"].as_f64().unwrap(),
        r["index_initial"].as_f64().unwrap(),
    );
    assert!(j <= j0 * (1.0 + 1e-12), "{j} vs {j0}");
    let err = stderr(&o);
    assert!(!err.contains("cannot be met"), "{err}");
    for c in r["constraints"].as_array().unwrap() {
        assert!(
            c["value"].as_f64().unwrap() <= c["limit"].as_f64().unwrap() * (1.0 + 1e-9),
            "{c}"
        );
    }
}

/// `active` means at (within 0.1 %) or past the limit. An infeasible 3-corner design leaves
/// the rear-right travel 3 % under its limit with the solver's residual multiplier 3e-6;
/// such a constraint was reported active (and listed in `active_constraints`) because its
/// multiplier exceeded an absolute 1e-6.
#[test]
fn a_slack_constraint_is_never_active() {
    let dir = tempfile::tempdir().unwrap();
    let veh = support::write(
        dir.path(),
        "v3.toml",
        "name = \"three corners\"\n[body]\nmass = 600.0\nixx = 150.0\niyy = 500.0\n\
         cg_x = -1.2\ncg_y = 0.02\n[[corner]]\nname = \"fl\"\nx = 0.0\ny = 0.0\n\
         spring = 18000.0\ndamper = 1200.0\n[[corner]]\nname = \"rl\"\nx = -1.9\ny = 0.6\n\
         spring = 22000.0\ndamper = 1500.0\n[[corner]]\nname = \"rr\"\nx = -1.9\n\
         y = -0.6\nspring = 21000.0\ndamper = 1400.0\n[[sensor]]\nname = \"seat\"\n\
         x = -1.0\ny = 0.25\n",
    );
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 200.0, 10.0);
    let out = dir.path().join("o");
    let o = study_of(
        "optimize",
        &veh,
        &["--excitation", exc.to_str().unwrap()],
        &out,
        &[
            "--params",
            "corner.fl.spring,corner.rl.damper",
            "--travel-measure",
            "rms",
            "--travel-limit",
            "0.0085",
            "--pareto-points",
            "0",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = support::read_json(out.join("optimize.json"));
    let mut slack_with_multiplier = 0;
    for c in v["result"]["constraints"].as_array().unwrap() {
        let (value, limit) = (c["value"].as_f64().unwrap(), c["limit"].as_f64().unwrap());
        let at_limit = value >= limit * (1.0 - 1e-3);
        assert_eq!(c["active"].as_bool().unwrap(), at_limit, "{c}");
        if !at_limit && c["multiplier"].as_f64().unwrap() > 1e-6 {
            slack_with_multiplier += 1;
        }
    }
    assert!(
        slack_with_multiplier > 0,
        "the case no longer exercises the rule"
    );
}

/// A comfort limit that no value of any parameter meets is a result, not an error: the study
/// writes everything, `acceptable` is null in the JSON, and the `acceptable` table has its
/// header and no rows; with a limit met everywhere every parameter has its whole range.
#[test]
fn limits_met_nowhere_or_everywhere_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let exc = dir.path().join("exc.csv");
    excitation(&exc, 100.0, 4.0);
    for (limit, rows) in [("0.0001", 0), ("1000", 2)] {
        let out = dir.path().join(format!("s{rows}"));
        let o = sensitivity(
            &["--excitation", exc.to_str().unwrap()],
            &out,
            &[
                &["--params", "corner.fl.spring,body.iyy", "--limit", limit],
                LOCAL_ONLY,
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = support::read_json(out.join("sensitivity.json"));
        let table = std::fs::read_to_string(out.join("acceptable.csv")).unwrap();
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines[0], "parameter,lo,hi,lo_open,hi_open");
        assert_eq!(lines.len(), 1 + rows, "{table}");
        for (i, p) in v["parameters"].as_array().unwrap().iter().enumerate() {
            if rows == 0 {
                assert!(p["acceptable"].is_null(), "{p}");
                assert!(p["acceptable_open"].is_null(), "{p}");
            } else {
                assert_eq!(p["acceptable"], p["range"], "{p}");
                // Met everywhere: both ends are the swept range's, flagged open (the interval
                // used to look like the whole acceptable set).
                assert_eq!(p["acceptable_open"], serde_json::json!([true, true]), "{p}");
                // The parameter by name (it was its 0-based index, as a number).
                let cells: Vec<&str> = lines[1 + i].split(',').collect();
                assert_eq!(cells[0], p["name"].as_str().unwrap());
                assert_eq!(
                    cells[1].parse::<f64>().unwrap(),
                    p["range"][0].as_f64().unwrap()
                );
                assert_eq!(
                    cells[2].parse::<f64>().unwrap(),
                    p["range"][1].as_f64().unwrap()
                );
                // The open flags are in the table too (they were only in the JSON).
                assert_eq!(&cells[3..], ["true", "true"], "{table}");
            }
        }
    }
}

/// The comfort index of a rig test with non-linear corners on an independent record its
/// own step does not resolve (`tests/reference/ident_nonlinear.py`: scipy DOP853 of a half
/// car in its bump stops 18–25 % of the time, at 200 Hz). The index runs the model as finely
/// as the nominal design needs (here 4 times the rate), so its a_w matches the a_w of the
/// record's exact seat acceleration through the same weighting filter to 1.3e-4 (7e-5
/// before the step corrected for the kinks within it, whose errors then partly cancelled
/// over a contact; see `vehicle::nonlinear`); at the record's rate it was 2.3e-3 low (0.5 %
/// on a helper's harder record).
#[test]
fn nonlinear_comfort_index_runs_as_finely_as_the_stops_need() {
    use roadsim::sensitivity::problem::Index;
    use roadsim::sensitivity::vehicle::{ComfortIndex, Excitation};
    let truth_path = support::data_path("ident_nonlinear_truth.toml");
    let text = std::fs::read_to_string(&truth_path).unwrap();
    let vehicle = roadsim::vehicle::Vehicle::from_toml(&text, &truth_path).unwrap();
    let ts = roadsim::io::read_timeseries(
        &support::data_path("ident_nonlinear.csv"),
        &["u_front", "u_rear", "seat_az"],
    )
    .unwrap();
    let excitation = Excitation {
        dt: ts.dt,
        u: vec![
            ts.column("u_front").unwrap().to_vec(),
            ts.column("u_rear").unwrap().to_vec(),
        ],
    };
    let spring = vehicle.param("corner.front.spring").unwrap();
    let index = ComfortIndex::new(&vehicle, &[spring], "seat", &excitation).unwrap();
    assert!(index.rate_factor() >= 2, "{}", index.rate_factor());
    // `sensitivity.json` says so.
    let report = roadsim::sensitivity::vehicle::vehicle_study(
        &vehicle,
        &[spring],
        "seat",
        &excitation,
        &roadsim::sensitivity::study::StudySettings {
            sobol: None,
            morris: None,
            sweep_points: 3,
            ..Default::default()
        },
        &roadsim::sensitivity::NoProgress,
    )
    .unwrap();
    assert_eq!(report.rate_factor, Some(index.rate_factor()));
    // And the command's `sensitivity.json` (it ran its own study and left the key out).
    let dir = tempfile::tempdir().unwrap();
    let o = support::roadsim(&[
        "sensitivity",
        "--vehicle",
        truth_path.to_str().unwrap(),
        "--excitation",
        support::data_path("ident_nonlinear.csv").to_str().unwrap(),
        "--params",
        "corner.front.spring",
        "--no-sobol",
        "--no-morris",
        "--sweep-points",
        "3",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{o:?}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("sensitivity.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        json["rate_factor"].as_u64(),
        Some(index.rate_factor() as u64),
        "{json}"
    );
    let a_w = index.evaluate(&index.nominal()).unwrap();
    let exact = roadsim::comfort::evaluate(
        ts.column("seat_az").unwrap(),
        ts.dt,
        roadsim::comfort::Weighting::Wk,
    )
    .unwrap()
    .a_w;
    assert!(
        (a_w / exact - 1.0).abs() < 3e-4,
        "a_w {a_w} against {exact} from the exact record"
    );
}

/// An excitation whose `t` is in milliseconds (dt = 2 s for a 500 Hz record) puts the body's
/// modes above the Nyquist frequency: `sensitivity` and `optimize` say so, as `simulate` does
/// (helper h31: J = 3.8e-9 came out without a word).
#[test]
fn sensitivity_and_optimize_warn_of_a_record_that_cannot_resolve_the_body() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(support::fixture_path("m151_rig_run.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let t_col = header.split(',').position(|c| c == "t").unwrap();
    let mut out = String::from(header);
    out.push('\n');
    for line in lines {
        let cells: Vec<String> = line
            .split(',')
            .enumerate()
            .map(|(i, c)| {
                if i == t_col {
                    format!("{:?}", c.parse::<f64>().unwrap() * 1000.0)
                } else {
                    c.to_string()
                }
            })
            .collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    let ms = dir.path().join("ms.csv");
    std::fs::write(&ms, out).unwrap();
    let veh = support::fixture_path("m151.toml");
    let study: &[&str] = &["--no-sobol", "--no-morris", "--sweep-points", "3"];
    for (command, extra) in [
        ("sensitivity", study),
        ("optimize", &["--pareto-points", "0"]),
    ] {
        let out = dir.path().join(command);
        let mut args = vec![
            command,
            "--vehicle",
            veh.to_str().unwrap(),
            "--excitation",
            ms.to_str().unwrap(),
            "--params",
            "corner.fl.damper",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = support::roadsim(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("lies above the Nyquist frequency") && err.contains("t in seconds"),
            "{command}: {err}"
        );
    }
}
