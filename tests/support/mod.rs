//! Helpers shared by the integration tests: running the `roadsim` binary, the one-line error
//! contract of every command, and the paths of committed files. Each test crate includes
//! this module (`mod support;`) and uses what it needs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `roadsim` binary with `args` (without backtraces, whatever the environment).
pub fn roadsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_roadsim"))
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("run roadsim")
}

/// The exit status of a finished run.
pub fn code(o: &Output) -> i32 {
    o.status.code().expect("exit code")
}

/// Standard error of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts the failure contract: exit status 1 and exactly one line `error: …` on stderr
/// that contains `needle`, without panic or backtrace text.
pub fn assert_one_line_error(o: &Output, needle: &str) {
    assert_one_line_exit(o, 1, needle);
}

/// Asserts the usage-error contract of a command line that is wrong by itself (an option
/// value out of its range, contradicting options): exit status 2 and exactly one line
/// `error: …` on stderr that contains `needle`.
pub fn assert_usage_error(o: &Output, needle: &str) {
    assert_one_line_exit(o, 2, needle);
}

/// Exit status `status` and exactly one line `error: …` on stderr that contains `needle`,
/// without panic or backtrace text.
fn assert_one_line_exit(o: &Output, status: i32, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(status), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(
        !err.contains("panick") && !err.contains("backtrace"),
        "{err}"
    );
    assert!(err.contains(needle), "`{needle}` not in: {err}");
}

/// A committed test file, `tests/data/<name>`.
pub fn data_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// A shipped fixture, `fixtures/<name>`.
pub fn fixture_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// Writes `text` to `dir/name`; returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write test file");
    p
}

/// Asserts that `dir` holds no file but those named in `keep`.
pub fn no_files_but(dir: &Path, keep: &[&str]) {
    for e in std::fs::read_dir(dir).expect("read dir") {
        let name = e.expect("entry").file_name().to_string_lossy().into_owned();
        assert!(keep.contains(&name.as_str()), "left behind: {name}");
    }
}

/// `roadsim fit --vehicle veh --data d… --out out` then `extra` options.
pub fn fit(veh: &Path, data: &[&Path], out: &Path, extra: &[&str]) -> Output {
    let mut a = vec!["fit", "--vehicle", veh.to_str().unwrap()];
    for d in data {
        a.extend_from_slice(&["--data", d.to_str().unwrap()]);
    }
    a.extend_from_slice(&["--out", out.to_str().unwrap()]);
    a.extend_from_slice(extra);
    roadsim(&a)
}

/// `roadsim simulate --vehicle veh --data data --out out`.
pub fn simulate(veh: &Path, data: &Path, out: &Path) -> Output {
    roadsim(&[
        "simulate",
        "--vehicle",
        veh.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The JSON file at `path`, parsed.
pub fn read_json(path: impl AsRef<Path>) -> serde_json::Value {
    let text = std::fs::read_to_string(path.as_ref())
        .unwrap_or_else(|e| panic!("{}: {e}", path.as_ref().display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.as_ref().display()))
}

/// A CSV file (header + numeric rows) as its column names and columns.
pub fn read_csv(path: impl AsRef<Path>) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path.as_ref()).expect("read CSV");
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols = vec![Vec::new(); names.len()];
    for line in lines.filter(|l| !l.trim().is_empty()) {
        for (c, v) in line.split(',').enumerate() {
            cols[c].push(v.trim().parse::<f64>().expect("number"));
        }
    }
    (names, cols)
}
