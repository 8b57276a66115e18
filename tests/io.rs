//! Tests of `roadsim::io`: every bad input of CONTRACT.md §2 is a one-line error naming the
//! file (and column / row), CSV and Parquet round trips are bit-exact, writes are atomic and
//! output sets roll back.

mod support;
use support::write;

use polars::prelude::*;
use roadsim::io::{self, IoError, OutputSet};
use std::path::Path;

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

/// A valid CSV time series of `n` rows at 1 kHz with columns t, u_fl, u_fr.
fn good_csv(n: usize) -> String {
    let mut s = String::from("t,u_fl,u_fr\n");
    for i in 0..n {
        let t = i as f64 * 1e-3;
        s.push_str(&format!("{t},{},{}\n", (t * 3.0).sin(), (t * 5.0).cos()));
    }
    s
}

/// Replaces the `field`-th field (0-based) of data row `row` (1-based) of a CSV text.
fn edit(csv: &str, row: usize, field: usize, value: &str) -> String {
    csv.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == row {
                let mut f: Vec<&str> = l.split(',').collect();
                f[field] = value;
                f.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

/// Asserts a one-line message naming the file and containing every `needle`.
fn check(err: IoError, path: &Path, needles: &[&str]) -> String {
    let msg = err.to_string();
    eprintln!("{msg}");
    assert!(!msg.contains('\n'), "multi-line error: {msg:?}");
    assert!(
        msg.contains(&path.display().to_string()),
        "error does not name the file {}: {msg}",
        path.display()
    );
    for n in needles {
        assert!(msg.contains(n), "error lacks {n:?}: {msg}");
    }
    msg
}

fn ts_err(path: &Path, required: &[&str]) -> IoError {
    match io::read_timeseries(path, required) {
        Ok(_) => panic!("{} was accepted", path.display()),
        Err(e) => e,
    }
}

// ---------------------------------------------------------------- accepted input

#[test]
fn reads_valid_csv_time_series() {
    let d = tmp();
    let p = write(d.path(), "ok.csv", &good_csv(100));
    let ts = io::read_timeseries(&p, &["u_fl", "u_fr"]).unwrap();
    assert_eq!(ts.len(), 100);
    assert_eq!(ts.names, vec!["u_fl", "u_fr"]);
    assert!((ts.dt - 1e-3).abs() < 1e-15);
    assert!((ts.rate() - 1000.0).abs() < 1e-9);
    assert_eq!(ts.column("u_fl").unwrap()[1], (3e-3f64).sin());
    assert_eq!(ts.names_with_prefix("u_").count(), 2);
    assert!(ts.require("bounce").is_err());
}

#[test]
fn integer_columns_become_f64_and_text_columns_are_ignored() {
    let d = tmp();
    let mut s = String::from("t,count,note,a\n");
    for i in 0..20 {
        s.push_str(&format!("{i},{},run {i},{}\n", i * 2, i as f64 * 0.5));
    }
    let p = write(d.path(), "ints.csv", &s);
    let ts = io::read_timeseries(&p, &["count"]).unwrap();
    assert_eq!(ts.dt, 1.0);
    assert_eq!(ts.names, vec!["count", "a"]);
    assert_eq!(ts.column("count").unwrap()[19], 38.0);
    assert!(ts.column("note").is_none());
}

#[test]
fn accepts_crlf_bom_quotes_and_trailing_blank_lines() {
    let d = tmp();
    let body = good_csv(20).replace('\n', "\r\n");
    let body = body.replacen("t,u_fl,u_fr", "\"t\",\"u_fl\",u_fr", 1);
    let p = d.path().join("crlf.csv");
    let mut bytes = vec![0xEF, 0xBB, 0xBF];
    bytes.extend_from_slice(body.as_bytes());
    bytes.extend_from_slice(b"\r\n\r\n");
    std::fs::write(&p, bytes).unwrap();
    let ts = io::read_timeseries(&p, &["u_fl"]).unwrap();
    assert_eq!(ts.len(), 20);
    assert_eq!(ts.names, vec!["u_fl", "u_fr"]);
    // Classic Mac OS line ends (CR only) read the same (they were "header but no data").
    let cr = d.path().join("cr.csv");
    std::fs::write(&cr, good_csv(20).replace('\n', "\r")).unwrap();
    let mac = io::read_timeseries(&cr, &["u_fl"]).unwrap();
    let unix = d.path().join("lf.csv");
    std::fs::write(&unix, good_csv(20)).unwrap();
    let lf = io::read_timeseries(&unix, &["u_fl"]).unwrap();
    assert_eq!(mac.column("u_fl"), lf.column("u_fl"));
    assert_eq!(mac.t, lf.t);
}

#[test]
fn text_numbers_with_spaces_are_parsed_exactly() {
    let d = tmp();
    let mut s = String::from("t,a\n");
    for i in 0..16 {
        s.push_str(&format!("{i}, {}\n", 0.1 * i as f64));
    }
    let p = write(d.path(), "spaces.csv", &s);
    let ts = io::read_timeseries(&p, &["a"]).unwrap();
    for (i, v) in ts.column("a").unwrap().iter().enumerate() {
        assert_eq!(v.to_bits(), (0.1 * i as f64).to_bits());
    }
}

// ---------------------------------------------------------------- bad input

/// A Parquet file written by pyarrow (`tests/reference/parquet_types.py`) with extra columns
/// of types that cannot be numbers (timestamp, date, decimal, float16, struct, list) or are
/// not read (8- and 16-bit integers): they are ignored like any other column, and naming one
/// as required is an error naming it. (Reading such a file used to fail as a whole, and a
/// decimal column as an internal error; an int8 column "not a valid Parquet file".)
#[test]
fn parquet_columns_of_other_types_are_ignored() {
    let path = support::data_path("parquet_types.parquet");
    let ts = io::read_timeseries(&path, &["u_fl", "u_fr"]).unwrap();
    assert_eq!(ts.len(), 20);
    let u = ts.column("u_fl").unwrap();
    for (k, &v) in u.iter().enumerate() {
        assert!((v - (3e-3 * k as f64).sin()).abs() < 1e-15);
    }
    let table = io::read_table(&path, &["t"]).unwrap();
    assert!(table.column("count").is_some());
    for other in ["wall_clock", "day", "price", "half", "meta", "tags"] {
        assert!(table.column(other).is_none(), "{other}");
        let e = io::read_table(&path, &["t", other]).unwrap_err();
        check(e, &path, &[other, "not numeric"]);
    }
    for other in ["wall_clock", "gear", "counts16"] {
        assert!(
            table.ignored.iter().any(|n| n == other),
            "{other}: {:?}",
            table.ignored
        );
    }
    for small in ["gear", "status", "flags", "counts16"] {
        assert!(table.column(small).is_none(), "{small}");
        let e = io::read_table(&path, &["t", small]).unwrap_err();
        check(
            e,
            &path,
            &[small, "8- and 16-bit integer columns are not read"],
        );
    }
}

#[test]
fn missing_required_column_names_file_and_column() {
    let d = tmp();
    let p = write(d.path(), "m.csv", &good_csv(20));
    check(ts_err(&p, &["u_rl"]), &p, &["column 'u_rl'", "missing"]);
    let p2 = write(
        d.path(),
        "no_t.csv",
        &good_csv(20).replacen("t,", "time,", 1),
    );
    check(ts_err(&p2, &[]), &p2, &["column 't'", "missing"]);
}

#[test]
fn nan_and_infinite_values_name_column_and_row() {
    let d = tmp();
    for (i, bad) in ["NaN", "nan", "inf", "-inf", "Infinity"].iter().enumerate() {
        let p = write(
            d.path(),
            &format!("nan{i}.csv"),
            &edit(&good_csv(30), 7, 2, bad),
        );
        check(
            ts_err(&p, &["u_fl", "u_fr"]),
            &p,
            &["column 'u_fr'", "row 7"],
        );
        // A column the reader does not ask for is ignored, whatever it holds (it failed
        // every command, though a text cell there was ignored).
        let ts = io::read_timeseries(&p, &["u_fl"]).unwrap();
        assert!(ts.column("u_fr").is_none() && ts.column("u_fl").is_some());
        assert_eq!(ts.ignored, vec!["u_fr"]);
    }
}

/// A value beyond 1e100 in a column the command reads (a sentinel, a corrupted cell) is an
/// error naming the column and row: its square overflows, and before, such a record made a
/// fit wrong-footed ("channel is constant", "parameter has no effect") or, through its
/// report's log axis, hang. 1e100 itself is read; an unread column may hold anything.
#[test]
fn values_beyond_1e100_name_column_and_row() {
    let d = tmp();
    for (i, bad) in ["1e101", "-1e140", "1.7e308"].iter().enumerate() {
        let p = write(
            d.path(),
            &format!("big{i}.csv"),
            &edit(&good_csv(30), 9, 2, bad),
        );
        check(
            ts_err(&p, &["u_fl", "u_fr"]),
            &p,
            &["column 'u_fr'", "row 9", "out of range"],
        );
        let ts = io::read_timeseries(&p, &["u_fl"]).unwrap();
        assert!(ts.column("u_fl").is_some());
    }
    let p = write(d.path(), "edge.csv", &edit(&good_csv(30), 9, 2, "-1e100"));
    let ts = io::read_timeseries(&p, &["u_fl", "u_fr"]).unwrap();
    assert_eq!(ts.column("u_fr").unwrap()[8], -1e100);
}

/// Digits of another script parse as nothing: the cell is named, not polars' inference
/// advice (it said "try increasing `infer_schema_length`" and named no row).
#[test]
fn digits_of_another_script_name_column_and_row() {
    let d = tmp();
    let p = write(
        d.path(),
        "ar.csv",
        &edit(&good_csv(30), 5, 1, "\u{661}\u{662}"),
    );
    let msg = check(
        ts_err(&p, &["u_fl"]),
        &p,
        &["column 'u_fl'", "row 5", "is not a number"],
    );
    assert!(!msg.contains("infer_schema_length"), "{msg}");
}

#[test]
fn non_uniform_t_names_row() {
    let d = tmp();
    let p = write(d.path(), "nu.csv", &edit(&good_csv(40), 12, 0, "0.0111"));
    check(ts_err(&p, &[]), &p, &["column 't'", "row 12", "uniform"]);
    // Just above the tolerance (2e-6 relative) is rejected, just below (5e-7) accepted.
    let base = good_csv(40);
    let hi = write(
        d.path(),
        "hi.csv",
        &edit(&base, 40, 0, &format!("{}", 0.039 + 2e-9)),
    );
    check(ts_err(&hi, &[]), &hi, &["row 40"]);
    let lo = write(
        d.path(),
        "lo.csv",
        &edit(&base, 40, 0, &format!("{}", 0.039 + 5e-10)),
    );
    assert!(io::read_timeseries(&lo, &[]).is_ok());
}

/// A gap (ten samples missing) or a step in `t` is named at its own row, not at row 2:
/// intervals are compared with the median one, which the fault does not move (the mean
/// does, so every interval used to differ from it).
#[test]
fn gap_or_step_in_t_names_its_own_row() {
    let d = tmp();
    let base = good_csv(600);
    let gap: String = base
        .lines()
        .enumerate()
        // line 0 is the header: drop data rows 301..=310
        .filter(|(i, _)| !(301..=310).contains(i))
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    let p = write(d.path(), "gap.csv", &gap);
    check(
        ts_err(&p, &[]),
        &p,
        &["column 't'", "row 301:", "(from t = 0.299 s)", "median"],
    );
    let step: String = base
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i < 201 {
                return format!("{l}\n");
            }
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}\n", t.parse::<f64>().unwrap() + 1e-4)
        })
        .collect();
    let p = write(d.path(), "step.csv", &step);
    check(ts_err(&p, &[]), &p, &["column 't'", "row 201:", "median"]);
}

#[test]
fn non_increasing_t_names_row() {
    let d = tmp();
    let p = write(d.path(), "dec.csv", &edit(&good_csv(30), 9, 0, "0.007"));
    check(ts_err(&p, &[]), &p, &["column 't'", "row 9", "increasing"]);
    let p = write(d.path(), "back.csv", &edit(&good_csv(30), 9, 0, "0.005"));
    check(ts_err(&p, &[]), &p, &["column 't'", "row 9", "increasing"]);
}

#[test]
fn fewer_than_16_rows_is_an_error() {
    let d = tmp();
    let p = write(d.path(), "short.csv", &good_csv(15));
    check(ts_err(&p, &[]), &p, &["15 data rows", "16"]);
    let ok = write(d.path(), "sixteen.csv", &good_csv(16));
    assert!(io::read_timeseries(&ok, &[]).is_ok());
}

#[test]
fn ragged_rows_are_mismatched_lengths() {
    let d = tmp();
    let mut lines: Vec<String> = good_csv(30).lines().map(String::from).collect();
    lines[5] = lines[5].rsplit_once(',').unwrap().0.to_string(); // row 5 loses a field
    let p = write(d.path(), "ragged.csv", &(lines.join("\n") + "\n"));
    check(ts_err(&p, &[]), &p, &["row 5", "mismatched"]);
    let mut lines: Vec<String> = good_csv(30).lines().map(String::from).collect();
    lines[8].push_str(",1.0");
    let p = write(d.path(), "extra.csv", &(lines.join("\n") + "\n"));
    check(ts_err(&p, &[]), &p, &["row 8", "mismatched"]);
}

#[test]
fn blank_line_between_rows_is_an_error() {
    let d = tmp();
    let mut lines: Vec<String> = good_csv(30).lines().map(String::from).collect();
    lines.insert(4, String::new());
    let p = write(d.path(), "blank.csv", &(lines.join("\n") + "\n"));
    check(ts_err(&p, &[]), &p, &["row 4"]);
}

#[test]
fn missing_value_names_column_and_row() {
    let d = tmp();
    let p = write(d.path(), "hole.csv", &edit(&good_csv(30), 11, 1, ""));
    check(
        ts_err(&p, &["u_fl"]),
        &p,
        &["column 'u_fl'", "row 11", "missing"],
    );
    let e = io::read_timeseries_with(&p, &[], &["u_fl"]).unwrap_err();
    check(e, &p, &["column 'u_fl'", "row 11", "missing"]);
    // Not asked for: ignored, like a column with text.
    assert!(io::read_timeseries(&p, &[])
        .unwrap()
        .column("u_fl")
        .is_none());
}

#[test]
fn text_in_a_required_number_column_names_column_row_and_text() {
    let d = tmp();
    let p = write(d.path(), "text.csv", &edit(&good_csv(200), 150, 2, "abc"));
    check(
        ts_err(&p, &["u_fr"]),
        &p,
        &["column 'u_fr'", "row 150", "'abc'"],
    );
    // Not required: the column is ignored ...
    let ts = io::read_timeseries(&p, &["u_fl"]).unwrap();
    assert!(ts.column("u_fr").is_none());
    // ... unless the caller recognises it (e.g. a fit's response channels).
    let e = io::read_timeseries_with(&p, &["u_fl"], &["u_fr", "bounce"]).unwrap_err();
    check(e, &p, &["column 'u_fr'", "row 150", "'abc'"]);
    // Text in `t` (always required).
    let p = write(d.path(), "text_t.csv", &edit(&good_csv(20), 3, 0, "x"));
    check(ts_err(&p, &[]), &p, &["column 't'", "row 3", "'x'"]);
}

#[test]
fn empty_and_header_only_files() {
    let d = tmp();
    let p = write(d.path(), "empty.csv", "");
    check(ts_err(&p, &[]), &p, &["empty"]);
    let p = write(d.path(), "ws.csv", "  \n\n");
    check(ts_err(&p, &[]), &p, &["empty"]);
    let p = write(d.path(), "hdr.csv", "t,u_fl\n");
    check(ts_err(&p, &[]), &p, &["no data rows"]);
    let p = write(d.path(), "empty.parquet", "");
    check(ts_err(&p, &[]), &p, &["empty"]);
}

#[test]
fn directory_and_missing_paths() {
    let d = tmp();
    let dir = d.path().join("folder.csv");
    std::fs::create_dir(&dir).unwrap();
    check(ts_err(&dir, &[]), &dir, &["directory"]);
    let missing = d.path().join("nope.csv");
    check(ts_err(&missing, &[]), &missing, &["no such file"]);
    check(
        io::read_text(&missing).unwrap_err(),
        &missing,
        &["no such file"],
    );
    check(io::read_text(&dir).unwrap_err(), &dir, &["directory"]);
}

#[test]
fn binary_garbage_is_a_one_line_error() {
    let d = tmp();
    // Deterministic pseudo-random bytes (xorshift), including NULs and invalid UTF-8.
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let bytes: Vec<u8> = (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect();
    for name in ["garbage.csv", "garbage.parquet"] {
        let p = d.path().join(name);
        std::fs::write(&p, &bytes).unwrap();
        check(ts_err(&p, &[]), &p, &[]);
    }
    // Invalid UTF-8 without NUL bytes, in a column that is needed.
    let p = d.path().join("latin1.csv");
    std::fs::write(&p, b"t,a\n0,\xe9\xe9\n").unwrap();
    check(ts_err(&p, &["a"]), &p, &["column 'a'", "row 1", "UTF-8"]);
    // A CSV text renamed to .parquet.
    let p = write(d.path(), "text.parquet", &good_csv(20));
    check(ts_err(&p, &[]), &p, &["Parquet"]);
    let p = d.path().join("bin.toml");
    std::fs::write(&p, b"\xff\xfe\x00").unwrap();
    check(io::read_text(&p).unwrap_err(), &p, &["UTF-8"]);
    // A UTF-8 byte-order mark before a text file's content is dropped (a filter JSON saved
    // by a Windows editor failed as "expected value at line 1 column 1").
    let p = d.path().join("bom.json");
    std::fs::write(&p, b"\xEF\xBB\xBF{\"num\": [1.0]}").unwrap();
    assert_eq!(io::read_text(&p).unwrap(), "{\"num\": [1.0]}");
}

/// A spreadsheet export with a Latin-1 comment column (not UTF-8) reads: the column is
/// ignored like any other text column, and the numbers are untouched.
#[test]
fn latin1_text_in_an_ignored_column_is_accepted() {
    let d = tmp();
    let mut bytes = Vec::new();
    for (i, line) in good_csv(20).lines().enumerate() {
        bytes.extend_from_slice(line.as_bytes());
        bytes.extend_from_slice(if i == 0 { b",note\n" } else { b",caf\xe9\n" });
    }
    let p = d.path().join("latin1_note.csv");
    std::fs::write(&p, &bytes).unwrap();
    let ts = io::read_timeseries(&p, &["u_fl"]).unwrap();
    let clean = write(d.path(), "clean.csv", &good_csv(20));
    let reference = io::read_timeseries(&clean, &["u_fl"]).unwrap();
    assert_eq!(
        ts.column("u_fl").unwrap(),
        reference.column("u_fl").unwrap()
    );
    assert_eq!(
        ts.column("u_fr").unwrap(),
        reference.column("u_fr").unwrap()
    );
    assert!(ts.column("note").is_none());
}

/// A stray quote in the header used to swallow the whole file into one header field and
/// report "header but no data rows"; it now names the line of the unclosed quote.
#[test]
fn unclosed_quote_names_its_line() {
    let d = tmp();
    let p = write(
        d.path(),
        "quote.csv",
        &good_csv(20).replacen("u_fl", "\"u_fl", 1),
    );
    check(ts_err(&p, &[]), &p, &["line 1", "never closed"]);
}

#[test]
fn unsupported_extension_names_the_file() {
    let d = tmp();
    let p = write(d.path(), "data.txt", &good_csv(20));
    check(ts_err(&p, &[]), &p, &["unsupported", ".txt"]);
    let p = write(d.path(), "data", &good_csv(20));
    check(ts_err(&p, &[]), &p, &["extension"]);
    let e = io::encode_table(Path::new("out.xlsx"), &[("t", &[0.0][..])]).unwrap_err();
    check(e, Path::new("out.xlsx"), &["unsupported"]);
}

#[test]
fn empty_and_partly_empty_text_columns_are_ignored_unless_required() {
    let d = tmp();
    // Trailing commas: an unnamed, empty third column; a text column with gaps.
    let mut s = String::from("t,a,note,\n");
    for i in 0..20 {
        let note = if i % 3 == 0 { "" } else { "ok" };
        s.push_str(&format!("{i},{},{note},\n", i * i));
    }
    let p = write(d.path(), "trailing.csv", &s);
    let ts = io::read_timeseries(&p, &["a"]).unwrap();
    assert_eq!(ts.names, vec!["a"]);
    check(
        ts_err(&p, &["note"]),
        &p,
        &["column 'note'", "row 2", "'ok'"],
    );
}

#[test]
fn semicolon_separated_file_is_explained() {
    let d = tmp();
    let p = write(d.path(), "semi.csv", &good_csv(20).replace(',', ";"));
    check(ts_err(&p, &[]), &p, &["';'-separated", "comma"]);
}

#[test]
fn header_names_are_trimmed() {
    let d = tmp();
    let p = write(
        d.path(),
        "sp.csv",
        &good_csv(20).replacen("t,u_fl,u_fr", " t , u_fl,u_fr ", 1),
    );
    let ts = io::read_timeseries(&p, &["u_fl", "u_fr"]).unwrap();
    assert_eq!(ts.names, vec!["u_fl", "u_fr"]);
}

#[test]
fn duplicate_header_is_an_error_where_read() {
    let d = tmp();
    let p = write(
        d.path(),
        "dup.csv",
        &good_csv(20).replacen("u_fr", "u_fl", 1),
    );
    check(ts_err(&p, &["u_fl"]), &p, &["duplicate", "u_fl"]);
    // A repeated name no one reads is ignored (listed once).
    let ts = io::read_timeseries(&p, &[]).unwrap();
    assert!(
        ts.ignored.iter().filter(|n| *n == "u_fl").count() == 1,
        "{:?}",
        ts.ignored
    );
}

/// Writes a Parquet file straight through polars (so it can hold what roadsim refuses to
/// write: NaN, nulls, text).
fn polars_parquet(path: &Path, cols: Vec<Column>) {
    let h = cols[0].len();
    let mut df = DataFrame::new(h, cols).unwrap();
    let f = std::fs::File::create(path).unwrap();
    ParquetWriter::new(f)
        .with_compression(ParquetCompression::Uncompressed)
        .finish(&mut df)
        .unwrap();
}

#[test]
fn parquet_bad_values_name_column_and_row() {
    let d = tmp();
    let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.01).collect();
    let mut a: Vec<f64> = vec![1.0; 20];
    a[13] = f64::NAN;
    let p = d.path().join("nan.parquet");
    polars_parquet(
        &p,
        vec![Column::new("t".into(), &t), Column::new("a".into(), &a)],
    );
    check(ts_err(&p, &["a"]), &p, &["column 'a'", "row 14", "NaN"]);
    assert!(io::read_timeseries(&p, &[]).unwrap().column("a").is_none());

    let b: Vec<Option<f64>> = (0..20).map(|i| (i != 4).then_some(1.0)).collect();
    let p = d.path().join("null.parquet");
    polars_parquet(
        &p,
        vec![Column::new("t".into(), &t), Column::new("b".into(), &b)],
    );
    check(ts_err(&p, &["b"]), &p, &["column 'b'", "row 5", "missing"]);
    assert!(io::read_timeseries(&p, &[]).unwrap().column("b").is_none());

    let s: Vec<String> = (0..20).map(|i| format!("v{i}")).collect();
    let i32s: Vec<i32> = (0..20).collect();
    let p = d.path().join("text.parquet");
    polars_parquet(
        &p,
        vec![
            Column::new("t".into(), &t),
            Column::new("s".into(), &s),
            Column::new("k".into(), &i32s),
        ],
    );
    check(ts_err(&p, &["s"]), &p, &["column 's'", "row 1", "'v0'"]);
    let ts = io::read_timeseries(&p, &["k"]).unwrap();
    assert_eq!(ts.names, vec!["k"]);
    assert_eq!(ts.column("k").unwrap()[19], 19.0);

    let bad_t: Vec<f64> = (0..20)
        .map(|i| if i == 10 { 0.5 } else { i as f64 * 0.01 })
        .collect();
    let p = d.path().join("bad_t.parquet");
    polars_parquet(&p, vec![Column::new("t".into(), &bad_t)]);
    check(ts_err(&p, &[]), &p, &["column 't'", "row 12"]);
}

// ---------------------------------------------------------------- round trips and writing

/// Awkward doubles: tiny, huge, subnormal, negative zero, non-terminating decimals.
fn awkward(n: usize) -> Vec<f64> {
    let specials = [
        0.1 + 0.2,
        -0.0,
        f64::MIN_POSITIVE,
        5e-324,
        // The largest magnitude a read column may hold (`io::MAX_VALUE`; f64::MAX is
        // written exactly too, but refused when read).
        1e100,
        -1e100,
        1e-300,
        123_456_789.123_456_79,
        1.0 / 3.0,
        -2.5e-7,
        9_007_199_254_740_992.0,
        std::f64::consts::PI,
    ];
    (0..n)
        .map(|i| {
            specials.get(i).copied().unwrap_or_else(|| {
                ((i as f64) * 1.618_033_988_749_895).sin() * 10f64.powi((i % 41) as i32 - 20)
            })
        })
        .collect()
}

#[test]
fn csv_and_parquet_round_trips_are_bit_exact() {
    let d = tmp();
    let t: Vec<f64> = (0..500).map(|i| i as f64 / 4096.0).collect();
    let a = awkward(500);
    let b: Vec<f64> = a.iter().map(|x| -x / 3.0).collect();
    for name in ["rt.csv", "rt.parquet"] {
        let p = d.path().join(name);
        io::write_table(&p, &[("t", &t), ("a", &a), ("b", &b)]).unwrap();
        let back = io::read_timeseries(&p, &["a", "b"]).unwrap();
        for (x, y) in t.iter().zip(&back.t) {
            assert_eq!(x.to_bits(), y.to_bits(), "{name}: t");
        }
        for (col, orig) in [("a", &a), ("b", &b)] {
            for (i, (x, y)) in orig.iter().zip(back.column(col).unwrap()).enumerate() {
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "{name}: {col} row {} {x} vs {y}",
                    i + 1
                );
            }
        }
        let table = io::read_table(&p, &["a"]).unwrap();
        assert_eq!(table.names, vec!["t", "a", "b"]);
    }
}

#[test]
fn encoding_is_deterministic() {
    let a = awkward(300);
    let t: Vec<f64> = (0..300).map(|i| i as f64 * 0.5).collect();
    for name in ["x.csv", "x.parquet"] {
        let e1 = io::encode_table(Path::new(name), &[("t", &t), ("a", &a)]).unwrap();
        let e2 = io::encode_table(Path::new(name), &[("t", &t), ("a", &a)]).unwrap();
        assert_eq!(e1, e2, "{name}");
    }
    let csv = io::encode_table(
        Path::new("x.csv"),
        &[("t", &t[..2]), ("a", &[0.5, -1e-7][..])],
    )
    .unwrap();
    let text = String::from_utf8(csv).unwrap();
    assert!(text.starts_with("t,a\n"), "{text}");
    assert!(!text.contains('\r'));
}

#[test]
fn encode_rejects_unwritable_columns() {
    let p = Path::new("out.csv");
    let e = io::encode_table(p, &[("t", &[0.0, 1.0][..]), ("a", &[1.0][..])]).unwrap_err();
    check(e, p, &["'a'", "mismatched"]);
    let e = io::encode_table(p, &[("t", &[0.0, f64::NAN][..])]).unwrap_err();
    check(e, p, &["'t'", "row 2", "not finite"]);
    let e = io::encode_table(p, &[("t", &[0.0][..]), ("t", &[0.0][..])]).unwrap_err();
    check(e, p, &["duplicate"]);
}

fn dir_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn write_atomic_replaces_and_leaves_no_temporary() {
    let d = tmp();
    let p = d.path().join("out.json");
    io::write_atomic(&p, b"first").unwrap();
    io::write_atomic(&p, b"second").unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), b"second");
    assert_eq!(dir_names(d.path()), vec!["out.json"]);
    // Into missing folders: they are created.
    let q = d.path().join("new").join("deeper").join("x.csv");
    io::write_table(&q, &[("t", &[0.0][..])]).unwrap();
    assert_eq!(std::fs::read_to_string(&q).unwrap(), "t\n0.0\n");
    std::fs::remove_dir_all(d.path().join("new")).unwrap();
    // Below a file: an error naming the path, and no folder left behind.
    std::fs::write(d.path().join("plain"), "x").unwrap();
    let e = io::write_atomic(&d.path().join("plain").join("x.csv"), b"x").unwrap_err();
    check(e, &d.path().join("plain"), &["not a folder"]);
    let q = d
        .path()
        .join("made")
        .join("plain")
        .join("sub")
        .join("x.csv");
    std::fs::create_dir(d.path().join("made")).unwrap();
    std::fs::write(d.path().join("made").join("plain"), "x").unwrap();
    let e = io::write_table(&q, &[("t", &[0.0][..])]).unwrap_err();
    check(e, &d.path().join("made").join("plain"), &["not a folder"]);
    assert_eq!(dir_names(&d.path().join("made")), vec!["plain"]);
    // A failure after creating folders removes them again.
    let q = d.path().join("a").join("b").join("..");
    assert!(io::write_atomic(&q, b"x").is_err());
    assert_eq!(dir_names(d.path()), vec!["made", "out.json", "plain"]);
    // Onto a directory.
    let e = io::write_atomic(d.path(), b"x").unwrap_err();
    assert!(e.to_string().contains("directory"), "{e}");
}

#[test]
fn output_set_commits_everything() {
    let d = tmp();
    let out = d.path().join("a").join("b");
    let mut set = OutputSet::new();
    set.add_text("index.html", "<html></html>");
    set.add_table("sub/data.csv", &[("t", &[0.0, 1.0][..])])
        .unwrap();
    set.add_json("r.json", &serde_json::json!({"k": 1}))
        .unwrap();
    set.add_text("index.html", "<html>2</html>"); // replaces
    assert_eq!(set.len(), 3);
    set.commit(&out).unwrap();
    assert_eq!(dir_names(&out), vec!["index.html", "r.json", "sub"]);
    assert_eq!(
        std::fs::read_to_string(out.join("index.html")).unwrap(),
        "<html>2</html>"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("r.json")).unwrap(),
        "{\n  \"k\": 1\n}\n"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sub/data.csv")).unwrap(),
        "t\n0.0\n1.0\n"
    );
}

#[test]
fn output_set_rolls_back_on_failure() {
    let d = tmp();
    // A new folder: the failure removes everything including the folders it created.
    let out = d.path().join("new").join("deeper");
    let mut set = OutputSet::new();
    set.add_text("a.txt", "a");
    set.add_text("blocked/b.txt", "b");
    // `blocked` will be a file, so `blocked/b.txt` cannot be written.
    set.add_text("blocked", "i am a file");
    set.add_text("c.txt", "c");
    let e = set.clone().commit(&out).unwrap_err();
    assert!(!e.to_string().contains('\n'));
    assert!(
        !d.path().join("new").exists(),
        "rollback left {:?}",
        dir_names(d.path())
    );

    // An existing folder keeps its old content and gains nothing.
    let existing = d.path().join("existing");
    std::fs::create_dir(&existing).unwrap();
    std::fs::write(existing.join("old.txt"), "old").unwrap();
    std::fs::create_dir(existing.join("taken.svg")).unwrap();
    let mut set = OutputSet::new();
    set.add_text("a.svg", "<svg/>");
    set.add_text("taken.svg", "<svg/>");
    let e = set.commit(&existing).unwrap_err();
    check(e, &existing.join("taken.svg"), &["directory"]);
    assert_eq!(dir_names(&existing), vec!["old.txt", "taken.svg"]);

    // Paths escaping the folder are refused before anything is written.
    let mut set = OutputSet::new();
    set.add_text("../escape.txt", "x");
    assert!(set.commit(&d.path().join("esc")).is_err());
    assert!(!d.path().join("esc").exists());
    assert!(!d.path().join("escape.txt").exists());
}

#[test]
fn list_dir_is_sorted_and_skips_folders() {
    let d = tmp();
    for n in ["b.csv", "a.toml", ".hidden"] {
        write(d.path(), n, "x");
    }
    std::fs::create_dir(d.path().join("sub")).unwrap();
    let names: Vec<String> = io::list_dir(d.path())
        .unwrap()
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["a.toml", "b.csv"]);
    let missing = d.path().join("nope");
    check(
        io::list_dir(&missing).unwrap_err(),
        &missing,
        &["no such folder"],
    );
}

/// A set that owns a single optional file removes it when this run did not write it (an
/// earlier `rig --band-limit-target` run's `target_band_limited.csv`), keeps it when it
/// did, and touches nothing else.
#[test]
fn an_owned_file_goes_when_a_rerun_does_not_write_it() {
    let d = tmp();
    for name in ["target_band_limited.csv", "notes.csv"] {
        std::fs::write(d.path().join(name), "old").unwrap();
    }
    let mut set = OutputSet::new();
    set.add_text("rig.json", "{}");
    set.own_file("target_band_limited.csv");
    set.commit(d.path()).unwrap();
    assert!(!d.path().join("target_band_limited.csv").exists());
    assert!(d.path().join("notes.csv").exists() && d.path().join("rig.json").exists());
    let mut set = OutputSet::new();
    set.add_text("target_band_limited.csv", "new");
    set.own_file("target_band_limited.csv");
    set.commit(d.path()).unwrap();
    assert_eq!(
        std::fs::read_to_string(d.path().join("target_band_limited.csv")).unwrap(),
        "new"
    );
}

/// A set that owns a family of numbered files removes the ones it did not write (an earlier
/// run's `fit_overlay_1.svg` after a one-experiment refit), and only those.
#[test]
fn an_owned_family_loses_the_files_a_rerun_did_not_write() {
    let d = tmp();
    for name in [
        "fit_overlay_0.svg",
        "fit_overlay_1.svg",
        "fit_overlay_.svg",
        "notes.svg",
    ] {
        std::fs::write(d.path().join(name), "old").unwrap();
    }
    let mut set = OutputSet::new();
    set.add_text("fit_overlay_0.svg", "new");
    set.own_family("fit_overlay_", ".svg");
    set.commit(d.path()).unwrap();
    let mut left: Vec<String> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    // The bare prefix + suffix is not a member (a member has something between them).
    assert_eq!(left, ["fit_overlay_.svg", "fit_overlay_0.svg", "notes.svg"]);
    assert_eq!(
        std::fs::read_to_string(d.path().join("fit_overlay_0.svg")).unwrap(),
        "new"
    );
}

/// A process that has exited: its id (for the temporary files of a "dead" run).
#[cfg(target_os = "linux")]
fn dead_pid() -> u32 {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_roadsim"))
        .arg("--version")
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

/// `roadsim bode` of the double integrator into `out`.
fn bode_to(out: &Path) -> std::process::Output {
    support::roadsim(&[
        "bode",
        "--filter",
        "double-integrator",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// Temporary files of runs killed outright (SIGKILL cannot be caught) are swept from an
/// output folder by the next run that writes there, once untouched for ten minutes; a live
/// process's, and recent ones (perhaps of a run on another machine sharing the folder), are
/// left alone. They used to stay for ever.
#[cfg(target_os = "linux")]
#[test]
fn dead_runs_temporary_files_are_swept() {
    let d = tempfile::tempdir().unwrap();
    let dead = dead_pid();
    let alive = std::process::id();
    let stale = [
        format!(".roadsim-{dead}-0.tmp"),
        format!(".fit.json.tmp-{dead}-3"), // the earlier naming
    ];
    let keep = [
        format!(".roadsim-{alive}-0.tmp"),
        "notes.tmp-1-2".into(),
        format!(".roadsim-{dead}-7.tmp"), // recent
    ];
    let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    for n in stale.iter().chain(&keep) {
        let p = write(d.path(), n, "partial");
        if !n.ends_with("-7.tmp") {
            std::fs::File::options()
                .write(true)
                .open(&p)
                .unwrap()
                .set_modified(old)
                .unwrap();
        }
    }
    let out = d.path().join("g2.csv");
    let o = bode_to(&out);
    assert!(o.status.success(), "{}", support::stderr(&o));
    for n in &stale {
        assert!(!d.path().join(n).exists(), "{n} left");
    }
    for n in &keep {
        assert!(d.path().join(n).exists(), "{n} removed");
    }
}

/// Any valid file name can be written: the temporary name no longer grows with it (a name
/// of 244-255 bytes failed with "File name too long").
#[test]
fn the_longest_file_names_can_be_written() {
    let d = tempfile::tempdir().unwrap();
    let name = format!("{}.csv", "g".repeat(251));
    let out = d.path().join(&name);
    let o = bode_to(&out);
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert!(out.is_file());
}

/// SIGTERM (what a scheduler sends at its time limit) and SIGINT end a run with the
/// contract's one-line error and exit status 1, leaving no file behind — neither a temporary
/// one nor part of the outputs (a killed run used to leave its half-written temporary file).
#[cfg(target_os = "linux")]
#[test]
fn a_terminated_run_leaves_nothing_behind() {
    let d = tempfile::tempdir().unwrap();
    let filter = write(
        d.path(),
        "lag.json",
        // second order: a first-order lag would add the near-Nyquist PSD warning
        r#"{"num": [100.0], "den": [1.0, 14.0, 100.0]}"#,
    );
    let mut interrupted = 0;
    for (signal, wait_ms) in [("-TERM", 400), ("-INT", 400), ("-TERM", 2500)] {
        let out = d.path().join("out");
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_roadsim"))
            .args(["noise", "--filter", filter.to_str().unwrap()])
            .args(["--duration", "5000", "--rate", "1000", "--seed", "1"])
            .args(["--out", out.join("n.csv").to_str().unwrap()])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(wait_ms));
        let k = std::process::Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(k.success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        if o.status.success() {
            continue; // finished before this signal (a fast machine)
        }
        interrupted += 1;
        assert_eq!(o.status.code(), Some(1), "{signal}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.starts_with("error: interrupted by a signal"), "{err}");
        let left: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .chain(std::fs::read_dir(&out).into_iter().flatten())
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "lag.json" && n != "out")
            .collect();
        assert!(left.is_empty(), "{signal} after {wait_ms} ms: {left:?}");
    }
    // The first signal comes 0.4 s into a run of some seconds: at least it interrupts.
    assert!(
        interrupted > 0,
        "no run was interrupted: the case checks nothing"
    );
}
