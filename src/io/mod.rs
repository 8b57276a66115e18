//! File input and output: time series and tables in CSV or Parquet (through polars, chosen by
//! extension), vehicle and manifest text, and atomic writes.
//!
//! Validation follows `CONTRACT.md` §2 exactly; every error names the file and, where there is
//! one, the column and the (1-based data) row.
//!
//! Writes are atomic: a file is written to a temporary sibling and renamed into place, and a
//! set of outputs for a folder ([`OutputSet`]) is committed only after everything was computed,
//! so that a failed run leaves no half-written output behind.
//!
//! # What is accepted
//! - `.csv` (a header row, comma separated, optional UTF-8 byte-order mark, `\n`, `\r\n` or
//!   `\r` line ends, double-quoted fields allowed; an unclosed quote is an error naming its
//!   line) or `.parquet` / `.pq`; any other extension is an error naming the file. Bytes that
//!   are not UTF-8 (a Latin-1 comment column) are replaced by U+FFFD: harmless in a column the
//!   command ignores, an error naming column and row in one it needs.
//! - A column is numeric when polars reads it as integers or floats, or when every cell of a
//!   text column parses as a number (surrounding white space allowed). Integers become `f64`.
//! - Numeric columns must be complete and finite (a missing cell, `NaN` or `inf` is an error
//!   naming column and row). Text columns and empty (all-missing) columns that are not
//!   required are ignored; a required one is an error naming the first cell that is not a
//!   number. Header names are trimmed of surrounding white space.
//! - Every CSV row must have as many fields as the header (mismatched lengths name the row and
//!   line); trailing blank lines are ignored, blank lines between rows are an error.
//!
//! # What is written
//! CSV uses polars' shortest round-trip float text, so `read(write(x)) == x` bit for bit;
//! Parquet is uncompressed. The same columns always give the same bytes.

use std::path::{Path, PathBuf};
use thiserror::Error;

mod atomic;
mod csv;
mod frame;

pub use atomic::{remove_unfinished, OutputSet};
use frame::{one_line, Format, Numeric};

/// The minimum number of rows of a time series (`CONTRACT.md` §2).
pub const MIN_ROWS: usize = 16;

/// The relative tolerance on the uniformity of `t` (`CONTRACT.md` §2).
pub const UNIFORM_TOLERANCE: f64 = 1e-6;

/// Errors of the `io` layer. Each `Display` is one line naming the file (and column / row).
#[derive(Debug, Error)]
pub enum IoError {
    /// The path does not exist, is a directory, or cannot be opened.
    #[error("{path}: {msg}")]
    Open {
        /// The offending path.
        path: PathBuf,
        /// What went wrong.
        msg: String,
    },
    /// The file's content is not a valid table / time series.
    #[error("{path}: {msg}")]
    Format {
        /// The offending path.
        path: PathBuf,
        /// What went wrong, naming column and row where there is one.
        msg: String,
    },
    /// A column is missing or has the wrong type.
    #[error("{path}: column '{column}': {msg}")]
    Column {
        /// The offending path.
        path: PathBuf,
        /// The column's name.
        column: String,
        /// What went wrong.
        msg: String,
    },
    /// One value of a column is missing, not a number, not finite, or out of order.
    #[error("{path}: column '{column}', row {row}: {msg}")]
    Value {
        /// The offending path.
        path: PathBuf,
        /// The column's name.
        column: String,
        /// The 1-based data row (the header is not counted).
        row: usize,
        /// What went wrong.
        msg: String,
    },
    /// Writing an output failed.
    #[error("{path}: cannot write: {msg}")]
    Write {
        /// The output path.
        path: PathBuf,
        /// What went wrong.
        msg: String,
    },
}

impl IoError {
    fn format(path: &Path, msg: impl Into<String>) -> Self {
        IoError::Format {
            path: path.to_path_buf(),
            msg: one_line(&msg.into()),
        }
    }
    fn column(path: &Path, column: &str, msg: impl Into<String>) -> Self {
        IoError::Column {
            path: path.to_path_buf(),
            column: column.to_string(),
            msg: msg.into(),
        }
    }
    fn value(path: &Path, column: &str, row: usize, msg: impl Into<String>) -> Self {
        IoError::Value {
            path: path.to_path_buf(),
            column: column.to_string(),
            row,
            msg: msg.into(),
        }
    }
    fn write(path: &Path, msg: impl Into<String>) -> Self {
        IoError::Write {
            path: path.to_path_buf(),
            msg: one_line(&msg.into()),
        }
    }
}

/// A numeric table read from CSV or Parquet: named `f64` columns of equal length.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The file it was read from (for error messages).
    pub path: PathBuf,
    /// Column names, in file order.
    pub names: Vec<String>,
    /// Column data, parallel to `names`.
    pub columns: Vec<Vec<f64>>,
    /// The file's other columns, not read (text, gaps, NaN or infinities, types that are not
    /// read as numbers), in file order: e.g. for a warning that one looks like a misspelt
    /// channel.
    pub ignored: Vec<String>,
}

impl Table {
    /// The column called `name`, if present.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .and_then(|i| self.columns.get(i))
            .map(Vec::as_slice)
    }
    /// The column called `name`, or an error naming the file and the column.
    pub fn require(&self, name: &str) -> Result<&[f64], IoError> {
        self.column(name)
            .ok_or_else(|| missing_column(&self.path, name, &self.names))
    }
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }
    /// True when the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A uniformly sampled time series validated as `CONTRACT.md` §2 says.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSeries {
    /// The file it was read from (for error messages).
    pub path: PathBuf,
    /// Time, s (strictly increasing, uniform to 1e-6 relative).
    pub t: Vec<f64>,
    /// Sample interval, s.
    pub dt: f64,
    /// Every other numeric column by name, in file order (`t` excluded).
    pub names: Vec<String>,
    /// Column data, parallel to `names`.
    pub columns: Vec<Vec<f64>>,
    /// The file's columns that were not read ([`Table::ignored`]).
    pub ignored: Vec<String>,
}

impl TimeSeries {
    /// The column called `name`, if present.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .and_then(|i| self.columns.get(i))
            .map(Vec::as_slice)
    }
    /// The column called `name`, or an error naming the file and the column.
    pub fn require(&self, name: &str) -> Result<&[f64], IoError> {
        self.column(name)
            .ok_or_else(|| missing_column(&self.path, name, &self.names))
    }
    /// Names of the columns that start with `prefix` (e.g. `"u_"`), in file order.
    pub fn names_with_prefix<'a>(&'a self, prefix: &'a str) -> impl Iterator<Item = &'a str> {
        self.names
            .iter()
            .map(String::as_str)
            .filter(move |n| n.starts_with(prefix))
    }
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// Sampling rate, Hz.
    pub fn rate(&self) -> f64 {
        1.0 / self.dt
    }
    /// Duration from the first to the last sample, s.
    pub fn duration(&self) -> f64 {
        match (self.t.first(), self.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

fn missing_column(path: &Path, name: &str, names: &[String]) -> IoError {
    let found = if names.is_empty() {
        "none".to_string()
    } else {
        names.join(", ")
    };
    IoError::column(
        path,
        name,
        format!("missing required column (columns present: {found})"),
    )
}

/// The files read so far, when [`protect_inputs`] is on: canonical paths and file ids.
static INPUTS: std::sync::Mutex<Option<Vec<InputFile>>> = std::sync::Mutex::new(None);

/// A file read: its canonical path, and (on Unix) its device and inode, which hard links
/// to it share.
#[derive(Debug, PartialEq)]
struct InputFile {
    path: PathBuf,
    id: Option<(u64, u64)>,
}

impl InputFile {
    /// The file at `path`, if it exists.
    fn of(path: &Path) -> Option<Self> {
        let path = std::fs::canonicalize(path).ok()?;
        let id = file_id(&path);
        Some(Self { path, id })
    }

    /// Whether `other` is the same file (the same path, or another hard link to it).
    fn same(&self, other: &InputFile) -> bool {
        self.path == other.path || (self.id.is_some() && self.id == other.id)
    }
}

/// The device and inode of a file (Unix), which identify it whatever its name.
#[cfg(unix)]
fn file_id(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// Files are told apart by their canonical path alone here.
#[cfg(not(unix))]
fn file_id(_path: &Path) -> Option<(u64, u64)> {
    None
}

/// From now on, every write of this module ([`OutputSet::commit`], [`write_atomic`]) refuses
/// to replace a file that was read through it (an output path that names an input, e.g.
/// `simulate --data rec.csv --out rec.csv`, would destroy the input; so would another hard
/// link to it). The command line turns this on; a library user who means to rewrite what it
/// read leaves it off.
pub fn protect_inputs() {
    if let Ok(mut g) = INPUTS.lock() {
        g.get_or_insert_with(Vec::new);
    }
}

/// Takes `path` off the protected inputs (a file read only to decide whether to replace it,
/// e.g. an earlier run's summary).
pub fn release_input(path: &Path) {
    if let (Ok(mut g), Some(f)) = (INPUTS.lock(), InputFile::of(path)) {
        if let Some(v) = g.as_mut() {
            v.retain(|p| !p.same(&f));
        }
    }
}

fn note_input(path: &Path) {
    if let (Ok(mut g), Some(f)) = (INPUTS.lock(), InputFile::of(path)) {
        if let Some(v) = g.as_mut() {
            if !v.contains(&f) {
                v.push(f);
            }
        }
    }
}

/// Errors when `target` is a protected input (see [`protect_inputs`]).
fn check_not_input(target: &Path) -> Result<(), IoError> {
    let Some(f) = InputFile::of(target) else {
        return Ok(()); // not there yet, so not an input
    };
    match INPUTS.lock() {
        Ok(g) if g.as_ref().is_some_and(|v| v.iter().any(|p| p.same(&f))) => Err(IoError::write(
            target,
            "is an input of this run; refusing to overwrite it (choose another output path)",
        )),
        _ => Ok(()),
    }
}

/// The size (bytes) and modification time (ns since the Unix epoch) of a file, `None` when
/// it cannot be read: a cheap stamp of whether a file changed.
pub fn file_stamp(path: &Path) -> Option<(u64, u128)> {
    let m = std::fs::metadata(path).ok()?;
    let t = m
        .modified()
        .ok()?
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?;
    Some((m.len(), t.as_nanos()))
}

/// Checks that `path` names a table roadsim can write (`.csv` or `.parquet`), so a command
/// refuses a wrong `--out` before its work, naming the path as given.
pub fn check_table_path(path: &Path) -> Result<(), IoError> {
    frame::format_of(path)
        .map(|_| ())
        .map_err(|m| IoError::write(path, m))
}

/// The canonical form of `path` (absolute, symbolic links and `.`/`..` resolved), or the
/// path itself when it cannot be resolved (e.g. it does not exist yet): the same file
/// however the path was spelled.
pub fn canonical_path(path: &Path) -> std::path::PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// The path `path` names, absolute and normalised however it is spelled, also when it does
/// not exist yet (e.g. an output folder): the nearest existing ancestor canonicalised
/// (symbolic links and `..` resolved by the file system), then the remaining components
/// appended with `.` dropped and `..` removing the previous component. `fits/x`,
/// `fits/y/../x`, `./fits/x/` and the absolute path of the same folder give one result.
pub fn resolved_path(path: &Path) -> std::path::PathBuf {
    use std::path::Component;
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        match std::env::current_dir() {
            Ok(cwd) => cwd.join(path),
            Err(_) => path.to_path_buf(),
        }
    };
    let mut base = absolute;
    let mut rest: Vec<std::ffi::OsString> = Vec::new();
    // Symbolic links whose target does not exist yet are followed by hand (at most 40, as
    // the kernel does), so that a link to a folder still to be made names that folder.
    let mut links = 0;
    let canonical = loop {
        if let Ok(c) = std::fs::canonicalize(&base) {
            break c;
        }
        if links < 40 {
            if let Ok(target) = std::fs::read_link(&base) {
                links += 1;
                base = match base.parent() {
                    Some(parent) if target.is_relative() => parent.join(target),
                    _ => target,
                };
                continue;
            }
        }
        let last = base
            .components()
            .next_back()
            .map(|c| c.as_os_str().to_os_string());
        match (base.parent().map(Path::to_path_buf), last) {
            (Some(parent), Some(last)) => {
                rest.push(last);
                base = parent;
            }
            _ => break base,
        }
    };
    let mut out = canonical;
    for c in rest.iter().rev().map(Path::new).flat_map(Path::components) {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// Reads a whole file, naming the path when it is missing, a directory or unreadable (for
/// callers that decode a format of their own, e.g. the batch summaries of `ident::batch`).
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    let open = |msg: String| IoError::Open {
        path: path.to_path_buf(),
        msg,
    };
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => return Err(open("is a directory, expected a file".into())),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(open("no such file".into()))
        }
        Err(e) => return Err(open(format!("cannot open: {}", one_line(&e.to_string())))),
    }
    let bytes = std::fs::read(path)
        .map_err(|e| open(format!("cannot read: {}", one_line(&e.to_string()))))?;
    note_input(path);
    Ok(bytes)
}

/// Reads a numeric table (CSV or Parquet by extension) and checks that every column in
/// `required` is present and finite. Other columns are kept if they hold finite numbers
/// throughout and ignored otherwise (text, a gap, NaN or an infinity there does not matter
/// to a command that does not read them); a file with a header but no data rows is an
/// error.
pub fn read_table(path: &Path, required: &[&str]) -> Result<Table, IoError> {
    read_table_with(path, required, &[])
}

/// [`read_table`] with `recognised` columns: optional, but when present they are checked as
/// strictly as required ones (a text cell or a text column there is an error naming the
/// column and row, not a silently dropped column) — e.g. the response channels of a fit.
pub fn read_table_with(
    path: &Path,
    required: &[&str],
    recognised: &[&str],
) -> Result<Table, IoError> {
    let bytes = read_bytes(path)?;
    let format = frame::format_of(path).map_err(|m| IoError::format(path, m))?;
    if bytes.is_empty() {
        return Err(IoError::format(path, "empty file"));
    }
    // `unread`: the columns that are not read, (name in the frame, name in the file): the
    // Parquet columns of types that are not read, and repeated CSV header names after the
    // first (named in `ignored`).
    let (df, lossy, unread) = match format {
        Format::Csv => {
            // Classic Mac OS line ends (CR only, no LF anywhere) are line ends too.
            let bytes = if bytes.contains(&b'\r') && !bytes.contains(&b'\n') {
                bytes
                    .iter()
                    .map(|&b| if b == b'\r' { b'\n' } else { b })
                    .collect()
            } else {
                bytes
            };
            // Text that is not UTF-8 (e.g. a Latin-1 comment column from a spreadsheet) is
            // read with U+FFFD in place of the bad bytes: ignored columns do not matter, and a
            // required one then fails as a cell that is not a number, named by row.
            let (text, lossy) = match String::from_utf8(bytes) {
                Ok(t) => (t, false),
                Err(e) => (String::from_utf8_lossy(e.as_bytes()).into_owned(), true),
            };
            let layout = csv::scan(&text).map_err(|m| IoError::format(path, m))?;
            if let [only] = layout.header.as_slice() {
                if let Some(sep) = [';', '\t', '|'].into_iter().find(|c| only.contains(*c)) {
                    return Err(IoError::format(
                        path,
                        format!(
                            "the header '{only}' is one column: the file looks {sep:?}-separated, \
                             but CSV files must be comma-separated"
                        ),
                    ));
                }
            }
            if layout.rows == 0 {
                return Err(IoError::format(path, "header but no data rows"));
            }
            // A repeated header name is an error only for a column the command reads; the
            // others (two `note` columns of a logger) are ignored, under placeholder names.
            let reads = |n: &str| required.contains(&n.trim()) || recognised.contains(&n.trim());
            let mut header = layout.header.clone();
            let mut dups = Vec::new();
            while let Some((name, a, b)) = csv::duplicate(&header) {
                if reads(name) {
                    return Err(IoError::format(
                        path,
                        format!("header: duplicate column '{name}' (columns {a} and {b})"),
                    ));
                }
                let original = name.to_string();
                header[b - 1] = format!("{original}\u{1}{b}");
                dups.push((header[b - 1].clone(), original));
            }
            let mut body = if dups.is_empty() {
                text.as_bytes()
                    .get(layout.start..layout.end)
                    .unwrap_or_default()
                    .to_vec()
            } else {
                let line: Vec<String> = header.iter().map(|n| csv::field(n)).collect();
                let mut b = line.join(",").into_bytes();
                b.extend_from_slice(
                    text.as_bytes()
                        .get(layout.header_end..layout.end)
                        .unwrap_or_default(),
                );
                b
            };
            body.push(b'\n');
            let df =
                frame::read_csv(body, layout.header.len()).map_err(|m| IoError::format(path, m))?;
            if df.height() != layout.rows {
                return Err(IoError::format(
                    path,
                    format!(
                        "read {} rows but the file has {} data rows",
                        df.height(),
                        layout.rows
                    ),
                ));
            }
            (df, lossy, dups)
        }
        Format::Parquet => {
            let (df, skipped) = frame::read_parquet(bytes).map_err(|m| IoError::format(path, m))?;
            if let Some((name, why)) = skipped
                .iter()
                .find(|(n, _)| required.contains(&n.as_str()) || recognised.contains(&n.as_str()))
            {
                return Err(IoError::column(path, name, why.clone()));
            }
            if df.height() == 0 {
                return Err(IoError::format(path, "no data rows"));
            }
            (
                df,
                false,
                skipped.into_iter().map(|(n, _)| (n.clone(), n)).collect(),
            )
        }
    };
    let mut names = Vec::new();
    let mut columns = Vec::new();
    let mut ignored: Vec<String> = Vec::new();
    for col in df.columns() {
        let name = col.name().trim().to_string();
        if unread
            .iter()
            .any(|(placeholder, _)| placeholder.trim() == name)
        {
            continue;
        }
        // Required and recognised columns are checked; others are kept only if numeric.
        let checked = required.contains(&name.as_str()) || recognised.contains(&name.as_str());
        match frame::to_f64(col) {
            Numeric::Values(v) => {
                let bad = v.iter().enumerate().find(|(_, x)| !x.is_finite());
                if let (Some((i, x)), true) = (bad, checked) {
                    let what = if x.is_nan() { "NaN" } else { "infinite" };
                    return Err(IoError::value(
                        path,
                        &name,
                        i + 1,
                        format!("value is {what} (every value must be finite)"),
                    ));
                }
                if checked {
                    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| x.abs() > MAX_VALUE) {
                        return Err(IoError::value(
                            path,
                            &name,
                            i + 1,
                            format!(
                                "value {x:e} is out of range (|value| ≤ 1e100: a value that \
                                 large overflows the squares and sums the analyses take)"
                            ),
                        ));
                    }
                }
                // An unchecked column with a NaN, an infinity or a gap is ignored, as one
                // with text is: it is not one of the columns this command reads.
                if bad.is_none() {
                    names.push(name);
                    columns.push(v);
                } else {
                    ignored.push(name);
                }
            }
            Numeric::BadValue(i, text) if checked => {
                let msg = match text {
                    Some(s) if lossy && s.contains('\u{FFFD}') => format!(
                        "'{}' is not a number (bytes that are not UTF-8 text; save the file \
                         as UTF-8)",
                        one_line(&s)
                    ),
                    Some(s) => format!("'{}' is not a number", one_line(&s)),
                    None => "missing value".to_string(),
                };
                return Err(IoError::value(path, &name, i + 1, msg));
            }
            Numeric::WrongType(dtype) if checked => {
                return Err(IoError::column(
                    path,
                    &name,
                    format!("not numeric (type {dtype})"),
                ));
            }
            Numeric::BadValue(..) | Numeric::WrongType(_) => ignored.push(name),
        }
    }
    for req in required {
        if !names.iter().any(|n| n == req) {
            return Err(missing_column(path, req, &names));
        }
    }
    ignored.extend(unread.into_iter().map(|(_, original)| original));
    Ok(Table {
        path: path.to_path_buf(),
        names,
        columns,
        ignored,
    })
}

/// The largest magnitude a value of a column a command reads may have. Its square and the
/// sums of squares over any record stay finite (f64 ends at 1.8e308); no physical quantity
/// in SI units comes near it, so a larger value is a sentinel or a corrupted cell.
pub const MAX_VALUE: f64 = 1e100;

/// Reads a time series (CSV or Parquet by extension), validated as `CONTRACT.md` §2 says:
/// `t` and every column in `required` present, finite, at least 16 rows, `t` strictly
/// increasing and uniform to 1e-6 relative.
///
/// Uniformity: every interval `t[i] - t[i-1]` must lie within `1e-6` (relative) of the mean
/// interval `(t[n-1] - t[0]) / (n - 1)`, which becomes [`TimeSeries::dt`] (plus a few ulps of
/// `t` for the rounding of the time values themselves).
pub fn read_timeseries(path: &Path, required: &[&str]) -> Result<TimeSeries, IoError> {
    read_timeseries_with(path, required, &[])
}

/// [`read_timeseries`] with `recognised` optional columns checked as strictly as required
/// ones when present (see [`read_table_with`]).
pub fn read_timeseries_with(
    path: &Path,
    required: &[&str],
    recognised: &[&str],
) -> Result<TimeSeries, IoError> {
    let mut req: Vec<&str> = vec!["t"];
    req.extend(required.iter().copied().filter(|r| *r != "t"));
    let table = read_table_with(path, &req, recognised)?;
    TimeSeries::from_table(table)
}

impl TimeSeries {
    /// Validates a table already read (by [`read_table`]) as a time series: a `t` column, at
    /// least [`MIN_ROWS`] rows, `t` strictly increasing and uniform (see [`read_timeseries`]).
    /// Errors name the table's file.
    pub fn from_table(table: Table) -> Result<Self, IoError> {
        let path = table.path;
        let n = table.columns.first().map_or(0, Vec::len);
        if !table.names.iter().any(|c| c == "t") {
            return Err(missing_column(&path, "t", &table.names));
        }
        if n < MIN_ROWS {
            return Err(IoError::format(
                &path,
                format!("only {n} data rows; a time series needs at least {MIN_ROWS}"),
            ));
        }
        let mut names = Vec::with_capacity(table.names.len());
        let mut columns = Vec::with_capacity(table.names.len());
        let mut t = Vec::new();
        for (name, col) in table.names.into_iter().zip(table.columns) {
            if name == "t" {
                t = col;
            } else {
                names.push(name);
                columns.push(col);
            }
        }
        let dt = check_time(&path, &t)?;
        Ok(TimeSeries {
            path,
            t,
            dt,
            names,
            columns,
            ignored: table.ignored,
        })
    }
}

/// Checks that `t` is strictly increasing and uniform; returns the mean interval, s. Each
/// interval is compared with the median one, so a gap or a step in `t` is named at its own
/// row (against the mean, which a single gap shifts, every interval would differ).
fn check_time(path: &Path, t: &[f64]) -> Result<f64, IoError> {
    for (i, w) in t.windows(2).enumerate() {
        if w[1] <= w[0] {
            return Err(IoError::value(
                path,
                "t",
                i + 2,
                format!(
                    "time {} s is not after the previous {} s (t must be strictly increasing)",
                    w[1], w[0]
                ),
            ));
        }
    }
    let (first, last) = match (t.first(), t.last()) {
        (Some(a), Some(b)) if t.len() >= 2 => (*a, *b),
        _ => return Err(IoError::format(path, "too few samples of t")),
    };
    let dt = (last - first) / (t.len() - 1) as f64;
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = steps.len() / 2;
    let median = *steps.select_nth_unstable_by(mid, f64::total_cmp).1;
    for (i, w) in t.windows(2).enumerate() {
        let step = w[1] - w[0];
        let slack = UNIFORM_TOLERANCE * median + 4.0 * f64::EPSILON * w[1].abs().max(w[0].abs());
        if (step - median).abs() > slack {
            return Err(IoError::value(
                path,
                "t",
                i + 2,
                format!(
                    "sampling is not uniform: interval {} s (from t = {} s) differs from the \
                     typical (median) interval {} s by more than {UNIFORM_TOLERANCE} relative",
                    ten_digits(step),
                    w[0],
                    ten_digits(median)
                ),
            ));
        }
    }
    Ok(dt)
}

/// `x` rounded to ten significant digits, in its shortest form (0.0011, not the difference
/// 0.0011000000000000003 two sample times give).
pub fn ten_digits(x: f64) -> String {
    format!("{x:.9e}")
        .parse::<f64>()
        .map_or_else(|_| x.to_string(), |v| v.to_string())
}

/// The values of one column of a table to write: numbers, or text (e.g. parameter names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cells<'a> {
    /// Finite numbers.
    Numbers(&'a [f64]),
    /// Text, one string per row.
    Text(&'a [String]),
    /// Flags (`true` / `false` in CSV, booleans in Parquet).
    Flags(&'a [bool]),
}

impl Cells<'_> {
    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            Cells::Numbers(v) => v.len(),
            Cells::Text(v) => v.len(),
            Cells::Flags(v) => v.len(),
        }
    }
    /// True when the column has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Encodes named columns of equal length as CSV or Parquet, chosen by `path`'s extension
/// (`.csv` or `.parquet`), without writing anything.
///
/// Column names must be unique and non-empty, lengths equal and every value finite (so that
/// everything written can be read back); each violation is an error naming the column.
pub fn encode_table(path: &Path, columns: &[(&str, &[f64])]) -> Result<Vec<u8>, IoError> {
    let cells: Vec<(&str, Cells<'_>)> = columns
        .iter()
        .map(|(n, v)| (*n, Cells::Numbers(v)))
        .collect();
    encode_cells(path, &cells)
}

/// [`encode_table`] with text columns too (e.g. a leading column of parameter names).
pub fn encode_cells(path: &Path, columns: &[(&str, Cells<'_>)]) -> Result<Vec<u8>, IoError> {
    let format = frame::format_of(path).map_err(|m| IoError::write(path, m))?;
    let height = columns.first().map_or(0, |(_, c)| c.len());
    for (i, (name, data)) in columns.iter().enumerate() {
        if name.is_empty() {
            return Err(IoError::write(
                path,
                format!("column {} has no name", i + 1),
            ));
        }
        if columns[..i].iter().any(|(n, _)| n == name) {
            return Err(IoError::write(path, format!("duplicate column '{name}'")));
        }
        if data.len() != height {
            return Err(IoError::write(
                path,
                format!(
                    "column '{name}' has {} values but '{}' has {height} (mismatched lengths)",
                    data.len(),
                    columns.first().map_or("", |c| c.0)
                ),
            ));
        }
        if let Cells::Numbers(data) = data {
            if let Some(r) = data.iter().position(|x| !x.is_finite()) {
                return Err(IoError::write(
                    path,
                    format!(
                        "column '{name}', row {}: value {} is not finite",
                        r + 1,
                        data[r]
                    ),
                ));
            }
        }
    }
    frame::encode(format, columns).map_err(|m| IoError::write(path, m))
}

/// Writes `bytes` to `path` atomically (temporary sibling, then rename).
///
/// Missing parent folders are created; if anything fails, the temporary file and the folders
/// this call created are removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    atomic::write_atomic(path, bytes)
}

/// Writes a table (CSV or Parquet by extension) atomically.
pub fn write_table(path: &Path, columns: &[(&str, &[f64])]) -> Result<(), IoError> {
    let bytes = encode_table(path, columns)?;
    write_atomic(path, &bytes)
}

/// Reads a whole text file (vehicle files, manifests, filter JSON), naming the path on error.
/// A leading UTF-8 byte-order mark (Windows editors write one) is dropped.
pub fn read_text(path: &Path) -> Result<String, IoError> {
    let mut bytes = read_bytes(path)?;
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        bytes.drain(..3);
    }
    String::from_utf8(bytes).map_err(|e| {
        IoError::format(
            path,
            format!(
                "not a UTF-8 text file (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// The files (not folders) directly inside `dir`, sorted by name, for callers that look for
/// inputs in a folder (e.g. the shipped fixtures). Hidden files (`.name`) are skipped.
pub fn list_dir(dir: &Path) -> Result<Vec<PathBuf>, IoError> {
    let open = |msg: String| IoError::Open {
        path: dir.to_path_buf(),
        msg,
    };
    if !dir.is_dir() {
        return Err(open(if dir.exists() {
            "is not a folder".into()
        } else {
            "no such folder".into()
        }));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| open(one_line(&e.to_string())))?;
    let mut out = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| open(one_line(&e.to_string())))?;
        let path = entry.path();
        let hidden = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_none_or(|n| n.starts_with('.'));
        if path.is_file() && !hidden {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}
