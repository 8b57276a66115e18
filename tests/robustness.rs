//! Inputs and environments that once crashed, hung or misled a command: streams that cannot
//! be written, negative option values, sentinel-sized values, models that blow up, constant
//! excitations and repeated column names. Each ends in the failure contract (exit 1, one
//! line naming the file, column, row or key, no output left) or, where the input is fine,
//! in a normal run.

mod support;
use support::{
    assert_one_line_error, assert_usage_error, data_path, fixture_path, no_files_but, roadsim,
    stderr, write,
};

use std::fs::File;
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Runs `roadsim args` with stdout and/or stderr going to `/dev/full` (every write fails
/// with "no space left on device"), the other stream captured.
fn run_full(args: &[&str], full_stdout: bool, full_stderr: bool) -> Output {
    let full = || Stdio::from(File::create("/dev/full").expect("/dev/full"));
    let mut c = Command::new(env!("CARGO_BIN_EXE_roadsim"));
    c.args(args).env_remove("RUST_BACKTRACE");
    if full_stdout {
        c.stdout(full());
    } else {
        c.stdout(Stdio::piped());
    }
    if full_stderr {
        c.stderr(full());
    } else {
        c.stderr(Stdio::piped());
    }
    c.output().expect("run roadsim")
}

/// The first `rows` data rows of a fixture, with `edit` applied to each line (line 0 is the
/// header).
fn fixture_head(name: &str, rows: usize, edit: impl Fn(usize, &str) -> String) -> String {
    let text = std::fs::read_to_string(fixture_path(name)).unwrap();
    let mut out: Vec<String> = text
        .lines()
        .take(rows + 1)
        .enumerate()
        .map(|(i, l)| edit(i, l))
        .collect();
    out.push(String::new());
    out.join("\n")
}

/// `roadsim rig --vehicle veh --target target --iterations iterations --out out`.
fn rig(veh: &Path, target: &Path, out: &Path, iterations: &str) -> Output {
    roadsim(&[
        "rig",
        "--vehicle",
        veh.to_str().unwrap(),
        "--target",
        target.to_str().unwrap(),
        "--iterations",
        iterations,
        "--out",
        out.to_str().unwrap(),
    ])
}

/// `roadsim sensitivity` of the M151 over a class-C road, local elasticities only, into
/// `out`, then `extra` options.
fn road_sensitivity(out: &Path, extra: &[&str]) -> Output {
    let veh = fixture_path("m151.toml");
    let mut args = vec![
        "sensitivity",
        "--vehicle",
        veh.to_str().unwrap(),
        "--road-class",
        "C",
        "--no-sobol",
        "--no-morris",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    roadsim(&args)
}

/// Field `field` of CSV line `line` replaced by `value`.
fn set_field(line: &str, field: usize, value: &str) -> String {
    let mut f: Vec<&str> = line.split(',').collect();
    f[field] = value;
    f.join(",")
}

/// `eprintln!` and `print!` panic when their stream cannot be written; a panic while
/// reporting an error aborted the process (SIGABRT, exit 134) with its outputs in place, and
/// `comfort` with a full stdout panicked and kept its JSON. Now: a full stderr loses the
/// message but not the exit status, and a full stdout is an error of the run, with nothing
/// written.
#[test]
#[cfg(target_os = "linux")]
fn unwritable_stdout_or_stderr_is_no_crash_and_leaves_nothing() {
    if !Path::new("/dev/full").exists() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let veh = fixture_path("m151.toml");
    let run = fixture_path("m151_rig_run.csv");
    // A failure whose one line cannot be written: still exit 1, nothing left.
    let bad = write(
        dir.path(),
        "nan.csv",
        &fixture_head("m151_rig_run.csv", 100, |i, l| {
            if i == 7 {
                set_field(l, 1, "NaN")
            } else {
                l.to_string()
            }
        }),
    );
    let out = dir.path().join("sim.csv");
    let args = [
        "simulate",
        "--vehicle",
        veh.to_str().unwrap(),
        "--data",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let o = run_full(&args, false, true);
    assert_eq!(o.status.code(), Some(1), "{:?}", o.status);
    assert!(!out.exists());
    // A success whose warnings cannot be written (times in milliseconds) still succeeds.
    let ms = write(
        dir.path(),
        "ms.csv",
        &fixture_head("m151_rig_run.csv", 100, |i, l| {
            if i == 0 {
                return l.to_string();
            }
            let t: f64 = l.split(',').next().unwrap().parse().unwrap();
            set_field(l, 0, &format!("{}", t * 1000.0))
        }),
    );
    let args = [
        "simulate",
        "--vehicle",
        veh.to_str().unwrap(),
        "--data",
        ms.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let warned = roadsim(&args);
    assert!(stderr(&warned).contains("warning:"), "{}", stderr(&warned));
    std::fs::remove_file(&out).unwrap();
    let o = run_full(&args, false, true);
    assert_eq!(o.status.code(), Some(0), "{:?}", o.status);
    assert!(out.exists());
    // comfort prints its JSON: with stdout full the run fails, and --out is not written.
    let json = dir.path().join("c.json");
    let o = run_full(
        &[
            "comfort",
            "--data",
            run.to_str().unwrap(),
            "--column",
            "seat_az",
            "--out",
            json.to_str().unwrap(),
        ],
        true,
        false,
    );
    assert_one_line_error(&o, "standard output");
    assert!(!json.exists());
    no_files_but(dir.path(), &["nan.csv", "ms.csv", "sim.csv", "sim.svg"]);
}

/// A negative value of a numeric option was read by the parser as an unknown flag
/// ("unexpected argument '-1' found", several lines with a usage block); now the option is
/// named, in one line, exit 2.
#[test]
fn negative_option_values_name_the_option_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let veh = fixture_path("m151.toml");
    let run = fixture_path("m151_rig_run.csv");
    let target = fixture_path("rig_target.csv");
    let out = dir.path().join("o");
    let o = rig(&veh, &target, &out, "-1");
    assert_usage_error(&o, "--iterations");
    let o = roadsim(&[
        "psd",
        "--data",
        run.to_str().unwrap(),
        "--column",
        "seat_az",
        "--segment",
        "-4",
    ]);
    assert_usage_error(&o, "--segment");
    let b = dir.path().join("b.csv");
    let o = roadsim(&[
        "bode",
        "--filter",
        "double-integrator",
        "--points",
        "-5",
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_usage_error(&o, "--points");
    // Any other usage error is one line too.
    let o = roadsim(&["simulate", "--no-such-option"]);
    assert_usage_error(&o, "--no-such-option");
    no_files_but(dir.path(), &[]);
}

/// A value beyond 1e100 in a read column (here a spindle input of 1e140, a sentinel) hung
/// `fit` (its report's log axis spanned more than f64 can divide) and misled it at 1e160
/// ("parameter has no effect"); it is refused at reading, naming the file, column and row.
/// 1e100 itself fits, and its warning writes the resulting fit percent compactly.
#[test]
fn sentinel_values_are_refused_and_large_ones_fit() {
    let dir = tempfile::tempdir().unwrap();
    let veh = fixture_path("m151.toml");
    let with = |v: &str| {
        fixture_head("m151_rig_run.csv", 1000, |i, l| {
            if i == 11 {
                set_field(l, 3, v)
            } else {
                l.to_string()
            }
        })
    };
    let huge = write(dir.path(), "huge.csv", &with("1e140"));
    let out = dir.path().join("fit");
    let fit = |data: &Path| support::fit(&veh, &[data], &out, &["--free", "body.iyy"]);
    let o = fit(&huge);
    assert_one_line_error(&o, "huge.csv: column 'u_rl', row 11");
    assert!(!out.exists());
    let large = write(dir.path(), "large.csv", &with("1e100"));
    let o = fit(&large);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = support::read_json(out.join("fit.json"));
    for w in j["warnings"].as_array().unwrap() {
        let w = w.as_str().unwrap();
        let longest_digits = w
            .split(|c: char| !c.is_ascii_digit())
            .map(str::len)
            .max()
            .unwrap_or(0);
        assert!(longest_digits < 20, "{w}");
    }
}

/// A non-linear model that blows up (bump stops of 1e12 N/m at zero clearance) said
/// "model evaluation failed: the model response is not finite" in `fit`, naming nothing,
/// and in `rig` blamed the target file and a `--drive` option that does not exist. Both now
/// name the vehicle file (and `fit` the record, channel, time and parameter values).
#[test]
fn a_model_that_blows_up_names_the_vehicle() {
    let dir = tempfile::tempdir().unwrap();
    let stiff = |name: &str| {
        let text = std::fs::read_to_string(data_path(name)).unwrap();
        let text: Vec<String> = text
            .lines()
            .map(|l| {
                if l.starts_with("bumpstop_rate") {
                    "bumpstop_rate = 1e12".to_string()
                } else if l.starts_with("bumpstop_clearance") {
                    "bumpstop_clearance = 0.0".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect();
        write(dir.path(), name, &(text.join("\n") + "\n"))
    };
    let veh = stiff("vehicle_stiff_stop.toml");
    let data = data_path("vehicle_stiff_stop.csv");
    let out = dir.path().join("fit");
    let o = support::fit(&veh, &[&data], &out, &["--free", "corner.*.damper"]);
    assert_one_line_error(&o, "vehicle_stiff_stop.csv: the response of the model of");
    assert!(
        stderr(&o).contains("vehicle_stiff_stop.toml is not finite"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    let veh = stiff("rig_plant_nonlinear.toml");
    let target = write(
        dir.path(),
        "target.csv",
        &fixture_head("rig_target.csv", 1000, |_, l| l.to_string()),
    );
    let out = dir.path().join("rig");
    let o = rig(&veh, &target, &out, "2");
    assert_one_line_error(
        &o,
        "rig_plant_nonlinear.toml: the rig's response is not finite",
    );
    assert!(!stderr(&o).contains("--drive"), "{}", stderr(&o));
    assert!(!out.exists());
}

/// `terrain` errors of the vehicle named no file, and a traverse too long for the options
/// named neither the profile nor the options; `sensitivity` with constant inputs named no
/// file.
#[test]
fn terrain_and_sensitivity_errors_name_their_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_path("m151.toml")).unwrap();
    let heavy = write(
        dir.path(),
        "heavy.toml",
        &text.replacen("mass = 1050.0", "mass = 1e300", 1),
    );
    assert!(std::fs::read_to_string(&heavy).unwrap().contains("1e300"));
    let profile = fixture_path("belgian_block.csv");
    let out = dir.path().join("t.csv");
    let terrain = |veh: &Path, speed: &str| {
        roadsim(&[
            "terrain",
            "--vehicle",
            veh.to_str().unwrap(),
            "--profile",
            profile.to_str().unwrap(),
            "--speed",
            speed,
            "--rate",
            "500",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = terrain(&heavy, "5");
    assert_one_line_error(&o, "heavy.toml: vehicle parameter body.mass");
    let o = terrain(&fixture_path("m151.toml"), "1e-9");
    assert_one_line_error(&o, "belgian_block.csv at --speed");
    assert!(!out.exists());
    let constant = write(
        dir.path(),
        "constant.csv",
        &fixture_head("m151_rig_run.csv", 600, |i, l| {
            if i == 0 {
                return l.to_string();
            }
            (1..5).fold(l.to_string(), |l, c| set_field(&l, c, "0.01"))
        }),
    );
    let sens = dir.path().join("sens");
    let o = roadsim(&[
        "sensitivity",
        "--vehicle",
        fixture_path("m151.toml").to_str().unwrap(),
        "--excitation",
        constant.to_str().unwrap(),
        "--out",
        sens.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "constant.csv: every spindle input");
    assert!(stderr(&o).contains("is constant"), "{}", stderr(&o));
    assert!(!sens.exists());
}

/// Repeated header names: a column no command reads may repeat (two `note` columns of a
/// logger: before, the file was refused); a repeated column the command reads is an error
/// naming both columns.
#[test]
fn repeated_column_names_matter_only_where_read() {
    let dir = tempfile::tempdir().unwrap();
    let veh = fixture_path("m151.toml");
    let noted = fixture_head("m151_rig_run.csv", 200, |i, l| {
        if i == 0 {
            format!("{l},note,note")
        } else {
            format!("{l},a,b")
        }
    });
    let data = write(dir.path(), "noted.csv", &noted);
    let out = dir.path().join("sim.csv");
    let sim = |data: &Path| support::simulate(&veh, data, &out);
    let o = sim(&data);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (names, cols) = support::read_csv(&out);
    assert!(names.iter().any(|n| n == "bounce") && cols[0].len() == 200);
    std::fs::remove_file(&out).unwrap();
    let twice = noted.replacen("u_rr,", "u_fl,", 1);
    let data = write(dir.path(), "twice.csv", &twice);
    let o = sim(&data);
    assert_one_line_error(
        &o,
        "twice.csv: header: duplicate column 'u_fl' (columns 2 and 5)",
    );
    assert!(!out.exists());
}

/// Options without an upper bound made runs that never end on small inputs: `batch --jobs`
/// started a pool of that many threads (10 000 for two jobs did not finish in two minutes),
/// `optimize --pareto-points 1000` runs a constrained optimisation per point. Both are now
/// usage errors beyond their bound. A road excitation whose traverse gives too few or too
/// many samples depends on the options alone: a usage error naming them (it failed later,
/// exit 1, naming none).
#[test]
fn unbounded_options_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = write(dir.path(), "m.toml", "[[job]]\nname = \"a\"\n");
    let o = roadsim(&["batch", manifest.to_str().unwrap(), "--jobs", "2000"]);
    assert_usage_error(&o, "--jobs");
    let veh = fixture_path("m151.toml");
    let run = fixture_path("m151_rig_run.csv");
    let out = dir.path().join("opt");
    let o = roadsim(&[
        "optimize",
        "--vehicle",
        veh.to_str().unwrap(),
        "--excitation",
        run.to_str().unwrap(),
        "--pareto-points",
        "1000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_usage_error(&o, "--pareto-points");
    for speed in ["1e5", "1e-3"] {
        let o = road_sensitivity(&out, &["--speed", speed]);
        assert_usage_error(&o, "options --length/--speed/--rate");
    }
    assert!(!out.exists());
}

/// A rig target of accelerations scaled by 1e-100 (finite, within the limits) failed in
/// the report ("series 'correlation': point 1 (0, inf) is not finite"): the correlation's
/// √(Σx² Σy²) underflowed. It now iterates; a target whose r.m.s. is below 1e-100 m/s²
/// (scaled by 1e-300) is refused naming the file and the column.
#[test]
fn tiny_rig_targets_iterate_or_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let veh = fixture_path("m151.toml");
    let scaled = |s: f64| {
        fixture_head("rig_target.csv", 1000, |i, l| {
            if i == 0 {
                return l.to_string();
            }
            l.split(',')
                .enumerate()
                .map(|(c, v)| {
                    if c == 0 {
                        v.to_string()
                    } else {
                        format!("{:e}", v.parse::<f64>().unwrap() * s)
                    }
                })
                .collect::<Vec<_>>()
                .join(",")
        })
    };
    let out = dir.path().join("rig");
    let tiny = write(dir.path(), "tiny.csv", &scaled(1e-100));
    let o = rig(&veh, &tiny, &out, "2");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = support::read_json(out.join("rig.json"));
    let corr = j["iterations"][0]["correlation"].as_f64().unwrap();
    assert!(corr.is_finite() && corr > 0.5, "{corr}");
    let vanishing = write(dir.path(), "vanishing.csv", &scaled(1e-300));
    let out2 = dir.path().join("rig2");
    let o = rig(&veh, &vanishing, &out2, "2");
    assert_one_line_error(&o, "vanishing.csv: column a_fl has an r.m.s. below 1e-100");
    assert!(!out2.exists());
}

/// `batch-merge` read a shard's cells with a lenient cast: a cost of `abc` or iterations of
/// `four` became empty cells, a status of `bogus` and a finished job without a cost were
/// copied through, all with exit 0. Each is now an error naming the shard, row and column.
#[test]
fn corrupt_shard_cells_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let header = "index,job,status,error,cost,iterations,wall_time_s,min_fit_percent,body.iyy\n";
    let good = "0,a,converged,,6.5,4,0.07,98.4,1814.6\n1,b,failed,no data,,,0.01,,\n";
    let merge = |name: &str, rows: &str| {
        let shard = write(
            dir.path(),
            &format!("{name}.shard-0-of-1.csv"),
            &(header.to_string() + rows),
        );
        let out = dir.path().join(name).join("merged");
        let o = roadsim(&[
            "batch-merge",
            shard.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        (o, out)
    };
    let (o, out) = merge("good", good);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let merged = std::fs::read_to_string(out.with_extension("csv")).unwrap();
    let first = merged.lines().nth(1).unwrap_or_default();
    assert!(
        first.starts_with("0,a,converged,") && first.contains(",6.5,4,"),
        "{merged}"
    );
    for (name, from, to, needle) in [
        (
            "cost",
            ",6.5,",
            ",abc,",
            "row 1: column `cost`: \"abc\" is not a finite number",
        ),
        ("iter", ",4,", ",four,", "row 1: column `iterations`"),
        (
            "status",
            "converged",
            "bogus",
            "row 1: column `status`: `bogus` is not a job status",
        ),
        (
            "nocost",
            ",6.5,",
            ",,",
            "row 1: column `cost` is empty for a finished job",
        ),
        ("inf", "1814.6", "1e999", "row 1: column `body.iyy`"),
    ] {
        let (o, out) = merge(name, &good.replacen(from, to, 1));
        assert_one_line_error(&o, &format!("{name}.shard-0-of-1.csv: {needle}"));
        assert!(!out.parent().unwrap().exists(), "{name}");
    }
}

/// A road excitation sampled below the body's modes (`--rate 1`) gave a comfort index of
/// 0.036 m/s² against 0.77 at 200 Hz without a word; it now warns, naming the vehicle file
/// and the option, as `simulate` does for a record.
#[test]
fn a_road_rate_below_the_body_modes_is_warned_of() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sens");
    let o = road_sensitivity(&out, &["--rate", "1", "--params", "corner.fl.spring"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.lines().any(|l| l.starts_with("warning: ")
            && l.contains("m151.toml")
            && l.contains("Nyquist frequency of --rate 1 Hz")),
        "{err}"
    );
}
