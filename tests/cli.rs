//! Generic behaviour of the `roadsim` binary: `--help` of every command, `--version`, exit
//! codes (0 success, 1 failure with a one-line error, 2 bad usage), and `roadsim demo`
//! (index linking every SVG, atomic, deterministic).

mod support;
use support::{assert_one_line_error, assert_usage_error, code, roadsim, stderr};

use std::path::Path;

const COMMANDS: &[&str] = &[
    "fit",
    "simulate",
    "terrain",
    "rig",
    "comfort",
    "psd",
    "bode",
    "integrate",
    "shape",
    "noise",
    "sensitivity",
    "optimize",
    "batch",
    "batch-merge",
    "demo",
];

#[test]
fn top_level_help_and_version_exit_0() {
    let o = roadsim(&["--help"]);
    assert_eq!(code(&o), 0);
    let out = String::from_utf8_lossy(&o.stdout);
    for c in COMMANDS {
        assert!(out.contains(c), "--help does not list {c}");
    }
    let o = roadsim(&["--version"]);
    assert_eq!(code(&o), 0);
    assert!(String::from_utf8_lossy(&o.stdout).contains(env!("CARGO_PKG_VERSION")));
    let o = roadsim(&["help"]);
    assert_eq!(code(&o), 0);
}

#[test]
fn every_command_has_help() {
    for c in COMMANDS {
        let o = roadsim(&[c, "--help"]);
        assert_eq!(code(&o), 0, "{c} --help: {}", stderr(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains("Usage:"), "{c} --help: {out}");
        assert!(out.contains(&format!("roadsim {c}")), "{c} --help: {out}");
    }
}

#[test]
fn bad_usage_exits_2() {
    for args in [
        &[][..],
        &["no-such-command"][..],
        &["demo", "--no-such-flag"][..],
        &["demo", "--out"][..],
        &["--bogus"][..],
    ] {
        let o = roadsim(args);
        assert_eq!(code(&o), 2, "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"));
    }
}

/// An option value out of its range, or options that contradict each other, is bad usage
/// whatever the files hold: exit 2, an error naming the option, no output. (Range checks
/// in the commands exited 1, those in the option parser 2.) A value only the data make
/// wrong is a failure, exit 1.
#[test]
fn option_values_out_of_range_are_usage_errors() {
    let d = tempfile::tempdir().unwrap();
    let fx = fixtures(d.path());
    let f = |n: &str| fx.join(n).to_string_lossy().into_owned();
    let (veh, run, accel, psd, road, target) = (
        f("m151.toml"),
        f("m151_rig_run.csv"),
        f("field_accel.csv"),
        f("field_psd.csv"),
        f("belgian_block.csv"),
        f("rig_target.csv"),
    );
    let out_dir = d.path().join("out");
    let out = out_dir.join("o.csv").to_string_lossy().into_owned();
    let json = out_dir.join("o.json").to_string_lossy().into_owned();
    let dir = out_dir.to_string_lossy().into_owned();
    // Each case: a command's fixed arguments, then what is wrong, then the option named.
    let bode = ["bode", "--filter", "double-integrator", "--out", &out];
    let integrate = [
        "integrate",
        "--data",
        &accel,
        "--column",
        "a_fl",
        "--out",
        &out,
    ];
    let psd_cmd = ["psd", "--data", &accel, "--column", "a_fl", "--out", &out];
    let noise = [
        "noise", "--filter", &json, "--rate", "100", "--seed", "1", "--out", &out,
    ];
    let shape = ["shape", "--psd", &psd];
    let comfort = ["comfort", "--data", &accel];
    let terrain = [
        "terrain",
        "--vehicle",
        &veh,
        "--profile",
        &road,
        "--out",
        &out,
    ];
    let rig = ["rig", "--vehicle", &veh, "--target", &target, "--out", &dir];
    let simulate = ["simulate", "--vehicle", &veh, "--data", &run];
    let sens = ["sensitivity", "--vehicle", &veh, "--out", &dir];
    let rig_sens = [&sens[..], &["--excitation", &run]].concat();
    let optimize = [
        "optimize",
        "--vehicle",
        &veh,
        "--excitation",
        &run,
        "--params",
        "corner.fl.spring",
        "--out",
        &dir,
    ];
    let fit = ["fit", "--vehicle", &veh, "--data", &run, "--out", &dir];
    let cases: Vec<(&[&str], Vec<&str>, &str)> = vec![
        (&bode, vec!["--points", "1"], "--points"),
        (&bode, vec!["--a", "0"], "--a"),
        (&integrate, vec!["--k", "0"], "--k"),
        (&psd_cmd, vec!["--segment", "1"], "--segment"),
        (&noise, vec!["--duration", "0"], "--duration"),
        (
            &noise,
            vec!["--duration", "1", "--channels", "t"],
            "--channels",
        ),
        (&shape, vec!["--order", "0", "--out", &json], "--order"),
        (&shape, vec!["--band", "5,1", "--out", &json], "--band"),
        (
            &shape,
            vec!["--out", "filter.svg"],
            "filter.svg: must be a .json file",
        ),
        (
            &comfort,
            vec!["--column", "a_fl", "--out", "c.parquet"],
            "c.parquet: must be a .json file",
        ),
        (&comfort, vec!["--column", "t"], "--column t"),
        (&terrain, vec!["--speed", "0", "--rate", "500"], "--speed"),
        (
            &terrain,
            vec!["--speed", "10", "--rate", "500", "--max-step", "-1"],
            "--max-step",
        ),
        (&rig, vec!["--gain", "2"], "--gain"),
        (&rig, vec!["--regularisation", "-1"], "--regularisation"),
        (&simulate, vec!["--out", "plot.svg"], "--out plot.svg"),
        (
            &simulate,
            vec!["--channels", "", "--out", &out],
            "--channels",
        ),
        (
            &simulate,
            vec!["--channels", "bounce, bounce", "--out", &out],
            "--channels: channel `bounce` is listed twice",
        ),
        (&rig_sens, vec!["--limit", "0"], "--limit"),
        (&rig_sens, vec!["--sweep-points", "2"], "--sweep-points"),
        (&rig_sens, vec!["--sobol-samples", "1"], "--sobol-samples"),
        (&rig_sens, vec!["--road-step", "0.01"], "--road-step"),
        (&sens, vec![], "--excitation"),
        (&sens, vec!["--road-class", "Z"], "--road-class"),
        (
            &sens,
            vec!["--road-class", "C", "--length", "0"],
            "--length",
        ),
        (
            &optimize,
            vec!["--tire-load-fraction", "0"],
            "--tire-load-fraction",
        ),
        (&optimize, vec!["--max-iterations", "0"], "--max-iterations"),
        (&fit, vec!["--starts", "100000000000"], "--starts"),
        (&fit, vec!["--free", ""], "--free"),
        (&rig_sens, vec!["--params", " , "], "--params"),
        (&rig_sens, vec!["--speed", "20"], "--speed"),
        (&optimize, vec!["--rate", "500"], "--rate"),
        (
            &sens,
            vec!["--profile", &road, "--length", "50"],
            "--length",
        ),
    ];
    for (command, wrong, option) in cases {
        let args = [command, &wrong[..]].concat();
        let o = roadsim(&args);
        let err = stderr(&o);
        assert_eq!(code(&o), 2, "{args:?}: {err}");
        let first = err.lines().next().unwrap_or_default();
        assert!(
            first.starts_with("error: ") && err.contains(option),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out_dir.exists(), "{args:?} left output");
    }
    // What the data make wrong is a failure: a segment longer than the record.
    let o = roadsim(&[
        "psd",
        "--data",
        &accel,
        "--column",
        "a_fl",
        "--segment",
        "100000",
    ]);
    assert_one_line_error(&o, "fewer than --segment 100000");
}

#[test]
fn failures_exit_1_with_one_line() {
    let d = tempfile::tempdir().unwrap();
    let missing = d.path().join("no_fixtures");
    let o = roadsim(&[
        "demo",
        "--fixtures",
        missing.to_str().unwrap(),
        "--out",
        d.path().join("out").to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "no_fixtures");
    assert!(
        !d.path().join("out").exists(),
        "failed demo left output behind"
    );

    // The output folder path is an existing file.
    let file = d.path().join("taken");
    std::fs::write(&file, "x").unwrap();
    let fx = fixtures(d.path());
    let o = roadsim(&[
        "demo",
        "--quick",
        "--fixtures",
        fx.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "taken");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

/// A table `--out` of the wrong type is refused before the work, naming the path as given
/// (it named only the file name, "s.txt: cannot write").
#[test]
fn a_wrong_table_extension_names_the_whole_path() {
    let d = tempfile::tempdir().unwrap();
    let fx = fixtures(d.path());
    let veh = fx.join("m151.toml");
    let run = fx.join("m151_rig_run.csv");
    let accel = fx.join("field_accel.csv");
    let out = d.path().join("sub").join("s.txt");
    let o_str = out.to_str().unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec![
            "simulate",
            "--vehicle",
            veh.to_str().unwrap(),
            "--data",
            run.to_str().unwrap(),
        ],
        vec!["bode", "--filter", "double-integrator"],
        vec![
            "integrate",
            "--data",
            accel.to_str().unwrap(),
            "--column",
            "a_fl",
        ],
        vec![
            "psd",
            "--data",
            accel.to_str().unwrap(),
            "--column",
            "a_fl",
            "--segment",
            "256",
        ],
    ];
    for mut a in cases {
        a.extend_from_slice(&["--out", o_str]);
        let o = roadsim(&a);
        assert_usage_error(
            &o,
            &format!("{o_str}: cannot write: unsupported file type '.txt'"),
        );
        assert!(!d.path().join("sub").exists(), "{a:?} left output behind");
    }
}

/// Values that `Display` would spell out in hundreds of digits are printed in scientific
/// notation in the error line (`-1e300`, not 301 digits).
#[test]
fn huge_values_print_compactly_in_errors() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(support::fixture_path("m151.toml"))
        .unwrap()
        .replacen("mass = 1050.0", "mass = -1e300", 1);
    let v = support::write(d.path(), "neg.toml", &text);
    let rec = support::fixture_path("m151_rig_run.csv");
    let o = support::simulate(&v, &rec, &d.path().join("o.csv"));
    assert_one_line_error(
        &o,
        "key `body.mass`: must be positive and finite, got -1e300",
    );
    assert!(stderr(&o).len() < 200, "{}", stderr(&o));
}

/// An output path that names one of the run's inputs is refused before anything is
/// written: table commands (`simulate`, `integrate`) and a folder command whose folder
/// holds the input (`fit --vehicle DIR/fitted_vehicle.toml --out DIR`).
#[test]
fn outputs_never_replace_inputs() {
    let d = tempfile::tempdir().unwrap();
    let rec = d.path().join("rec.csv");
    let original = std::fs::read(support::fixture_path("m151_rig_run.csv")).unwrap();
    std::fs::write(&rec, &original).unwrap();
    let veh = support::fixture_path("m151.toml");
    let (veh, rec_s) = (veh.to_str().unwrap(), rec.to_str().unwrap());
    let o = roadsim(&[
        "simulate",
        "--vehicle",
        veh,
        "--data",
        rec_s,
        "--out",
        rec_s,
    ]);
    assert_one_line_error(&o, "is an input of this run");
    // Another hard link to the input is the same file (it was replaced).
    #[cfg(unix)]
    {
        let link = d.path().join("link.csv");
        std::fs::hard_link(&rec, &link).unwrap();
        let o = roadsim(&[
            "simulate",
            "--vehicle",
            veh,
            "--data",
            link.to_str().unwrap(),
            "--out",
            rec_s,
        ]);
        assert_one_line_error(&o, "is an input of this run");
        std::fs::remove_file(&link).unwrap();
    }
    let o = roadsim(&[
        "integrate",
        "--data",
        rec_s,
        "--column",
        "bounce_acc",
        "--out",
        rec_s,
    ]);
    assert_one_line_error(&o, "rec.csv");
    let dir = d.path().join("fit");
    std::fs::create_dir(&dir).unwrap();
    let inplace = dir.join("fitted_vehicle.toml");
    std::fs::copy(veh, &inplace).unwrap();
    let o = roadsim(&[
        "fit",
        "--vehicle",
        inplace.to_str().unwrap(),
        "--data",
        rec_s,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "fitted_vehicle.toml");
    assert_eq!(std::fs::read(&rec).unwrap(), original);
    assert_eq!(
        std::fs::read(&inplace).unwrap(),
        std::fs::read(veh).unwrap()
    );
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "fit left files behind"
    );
}

/// A copy of the shipped fixtures plus a few extra tables (a 2-channel time series and a
/// PSD table), so the demo's fixture inventory is exercised on known data too.
fn fixtures(root: &Path) -> std::path::PathBuf {
    let fx = root.join("fx");
    std::fs::create_dir_all(&fx).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    for entry in std::fs::read_dir(shipped).unwrap() {
        let entry = entry.unwrap();
        if entry.path().is_file() {
            std::fs::copy(entry.path(), fx.join(entry.file_name())).unwrap();
        }
    }
    let mut ts = String::from("t,a_fl,a_fr\n");
    for i in 0..400 {
        let t = i as f64 / 200.0;
        ts.push_str(&format!("{t},{},{}\n", (7.0 * t).sin(), (3.0 * t).cos()));
    }
    std::fs::write(fx.join("zz_accel.csv"), ts).unwrap();
    let mut psd = String::from("f,psd\n");
    for i in 0..64 {
        let f = 0.5 * i as f64;
        psd.push_str(&format!("{f},{}\n", 1.0 / (1.0 + f * f)));
    }
    std::fs::write(fx.join("zz_psd.csv"), psd).unwrap();
    fx
}

/// The `src="..."` links of an HTML page.
fn img_links(html: &str) -> Vec<String> {
    html.split("<img src=\"")
        .skip(1)
        .filter_map(|s| s.split('"').next())
        .map(String::from)
        .collect()
}

#[test]
fn demo_links_every_svg_and_is_deterministic() {
    let d = tempfile::tempdir().unwrap();
    let fx = fixtures(d.path());
    let mut outputs = Vec::new();
    for run in ["a", "b"] {
        let out = d.path().join(run).join("demo");
        let o = roadsim(&[
            "demo",
            "--quick",
            "--fixtures",
            fx.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
        let html = std::fs::read_to_string(out.join("index.html")).unwrap();
        let links = img_links(&html);
        let mut svgs: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".svg"))
            .collect();
        svgs.sort();
        let mut linked = links.clone();
        linked.sort();
        assert_eq!(
            linked, svgs,
            "index.html must link every SVG, and only existing ones"
        );
        assert!(
            svgs.contains(&"fixture_zz_accel.svg".to_string()),
            "{svgs:?}"
        );
        for f in [
            "fig1_bode.svg",
            "terrain_spindle.svg",
            "rig_convergence.svg",
            "fit_overlay_0.svg",
            "comfort_seat.svg",
            "sensitivity_tornado.svg",
            "sensitivity_sweeps.svg",
            "sensitivity_sobol.svg",
            "design_pareto.svg",
        ] {
            assert!(svgs.contains(&f.to_string()), "{f} missing: {svgs:?}");
        }
        for f in [
            "rig.json",
            "fitted_vehicle.toml",
            "sensitivity.json",
            "optimize.json",
            "optimized_vehicle.toml",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        assert!(
            html.contains("true value inside the interval") && html.contains("Annex C"),
            "fit table with true values and the ISO comfort label expected"
        );
        assert!(
            html.contains("accel.csv") && html.contains("200.000000"),
            "{html}"
        );
        for s in &svgs {
            let text = std::fs::read_to_string(out.join(s)).unwrap();
            assert!(text.starts_with("<svg") && text.contains("<text"), "{s}");
        }
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        files.sort();
        outputs.push(files);
    }
    assert_eq!(outputs[0], outputs[1], "demo output differs between runs");
}
