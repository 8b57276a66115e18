//! Batch fitting: the manifest of `roadsim batch`, sharding, and the summary table.
//!
//! # Manifest (TOML)
//!
//! ```toml
//! # Relative paths are relative to the manifest's folder.
//! summary = "batch_summary"      # optional: summary prefix → batch_summary.csv / .parquet
//!                                 # (a trailing .csv or .parquet is dropped; it must end in
//!                                 # a file name, not "", "." or a folder)
//!
//! [defaults]                     # optional: inherited by every job
//! vehicle = "vehicles/m151.toml"
//! free = ["corner.*.spring", "corner.*.damper"]   # optional (else the vehicle's [fit].free)
//! max_iterations = 100
//! weighting = "rms"              # or "noise"
//! starts = 0                     # at most 10000 (as `fit --starts`)
//!
//! [[job]]
//! name = "run01"                 # [A-Za-z0-9_.-]+ but not . or .., unique
//! data = ["runs/run01.csv"]      # one or more experiments sharing one cost
//! out = "fits/run01"             # optional, default "batch/<name>"; one folder per job
//!                                 # (compared as resolved: fits/a/../x is fits/x)
//! vehicle = "vehicles/other.toml" # optional per-job overrides of the defaults
//! ```
//!
//! A job whose output folder already holds `fit.json` with the job's current fingerprint
//! ([`job_fingerprint`]) is finished and is skipped on a rerun; its summary row is read back
//! from that `fit.json`. Outputs are committed together with `fit.json` renamed into place
//! last, so it exists only for complete jobs. A `fit.json` with another fingerprint, or with
//! none (a plain `roadsim fit`), is outdated: the job is refitted, and if that fails the
//! outdated `fit.json` is removed (the warning says so).
//!
//! # Sharding
//!
//! `--shard I/N` (0 ≤ I < N) takes the jobs with manifest index ≡ I (mod N), so that a
//! cluster job array splits one manifest: with Slurm, `--array=0-15` and
//! `roadsim batch manifest.toml --shard $SLURM_ARRAY_TASK_ID/16`. Each shard writes
//! `<summary>.shard-I-of-N.csv/.parquet`; `roadsim batch-merge` joins them, reading either
//! kind by extension ([`SummaryFormat`]).
//!
//! # Summary table
//!
//! One row per job, in manifest order: `index`, `job`, `status` (`converged`,
//! `max_iterations`, `stalled` or `failed`), `error`, `cost`, `iterations`, `wall_time_s`,
//! `min_fit_percent`, then for every parameter of any job (sorted by name) `<name>` and
//! `<name>.std_error` (empty where a job does not have it).

use std::collections::{BTreeMap, BTreeSet};
use std::io::Cursor;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use serde::Deserialize;

use super::lm::{LmSettings, LmStatus};
use super::study::{FitJson, FitRequest};
use super::vehicle_fit::Weighting;
use super::IdentError;

/// Manifest defaults (every key optional).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobDefaults {
    /// Vehicle file.
    pub vehicle: Option<PathBuf>,
    /// Free list override.
    pub free: Option<Vec<String>>,
    /// Iteration limit.
    pub max_iterations: Option<u64>,
    /// `rms` or `noise`.
    pub weighting: Option<String>,
    /// Global-start candidates.
    pub starts: Option<usize>,
}

/// One `[[job]]` of the manifest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    /// Unique name.
    pub name: String,
    /// Data files.
    pub data: Vec<PathBuf>,
    /// Output folder.
    pub out: Option<PathBuf>,
    /// Vehicle file.
    pub vehicle: Option<PathBuf>,
    /// Free list override.
    pub free: Option<Vec<String>>,
    /// Iteration limit.
    pub max_iterations: Option<u64>,
    /// `rms` or `noise`.
    pub weighting: Option<String>,
    /// Global-start candidates.
    pub starts: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    summary: Option<PathBuf>,
    #[serde(default)]
    defaults: JobDefaults,
    #[serde(rename = "job", default)]
    jobs: Vec<JobSpec>,
}

/// A resolved job.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Index in the manifest.
    pub index: usize,
    /// Name.
    pub name: String,
    /// Vehicle file (resolved path).
    pub vehicle: PathBuf,
    /// Data files (resolved paths).
    pub data: Vec<PathBuf>,
    /// Output folder (resolved path).
    pub out: PathBuf,
    /// The fit request.
    pub request: FitRequest,
}

/// The fingerprint of a job's inputs and settings (16 hex digits): the job's vehicle and data
/// files (their canonical paths, so the same files however the manifest's path was spelled:
/// `study.toml`, `./study.toml`, an absolute path, from another folder), its fit request,
/// and the size and modification time of each input file. `roadsim batch` stores it in the
/// job's `fit.json` (`batch_job`) and refits a job whose fingerprint changed instead of
/// reporting the earlier fit.
pub fn job_fingerprint(job: &Job) -> String {
    // FNV-1a, 64 bit: stable across runs and platforms (unlike std's hasher).
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes.iter().chain(&[0xff]) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    let r = &job.request;
    eat(format!(
        "{:?}|{:?}|{:?}|{:?}|{:?}|{:?}",
        r.free, r.settings, r.weighting, r.starts, r.seed, r.profile
    )
    .as_bytes());
    for p in std::iter::once(&job.vehicle).chain(&job.data) {
        eat(crate::io::canonical_path(p).to_string_lossy().as_bytes());
        eat(format!("{:?}", crate::io::file_stamp(p)).as_bytes());
    }
    format!("{h:016x}")
}

/// A parsed manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// Summary prefix (resolved; without extension).
    pub summary: PathBuf,
    /// Every job in manifest order.
    pub jobs: Vec<Job>,
}

/// Parses a manifest's `text`; `path` names the file in errors and anchors relative paths.
pub fn parse_manifest(text: &str, path: &Path) -> Result<Manifest, IdentError> {
    let file = path.display();
    let m: ManifestFile = toml::from_str(text)
        .map_err(|e| IdentError::Invalid(format!("{file}: {}", one_line(&e.to_string()))))?;
    let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let resolve = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        }
    };
    if m.jobs.is_empty() {
        return Err(IdentError::Invalid(format!("{file}: no [[job]] entries")));
    }
    let mut names = BTreeSet::new();
    let mut jobs: Vec<Job> = Vec::with_capacity(m.jobs.len());
    // Each job's output folder as [`crate::io::resolved_path`] gives it, however spelled.
    let mut normal_outs: Vec<PathBuf> = Vec::with_capacity(m.jobs.len());
    for (index, j) in m.jobs.iter().enumerate() {
        let key = format!("{file}: job {} (`{}`)", index + 1, j.name);
        if j.name.is_empty()
            || !j
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
        {
            return Err(IdentError::Invalid(format!(
                "{key}: key `name` must be [A-Za-z0-9_.-]+"
            )));
        }
        if j.name == "." || j.name == ".." {
            // `batch/.` and `batch/..` are the folder of every default output, and the
            // manifest's own folder.
            return Err(IdentError::Invalid(format!(
                "{key}: key `name` must not be `.` or `..` (it names the default output \
                 folder batch/<name>)"
            )));
        }
        if !names.insert(j.name.clone()) {
            return Err(IdentError::Invalid(format!("{key}: duplicate job name")));
        }
        if j.data.is_empty() {
            return Err(IdentError::Invalid(format!("{key}: key `data` is empty")));
        }
        let vehicle = j
            .vehicle
            .clone()
            .or_else(|| m.defaults.vehicle.clone())
            .ok_or_else(|| {
                IdentError::Invalid(format!("{key}: no `vehicle` (in the job or [defaults])"))
            })?;
        let weighting = match j
            .weighting
            .as_deref()
            .or(m.defaults.weighting.as_deref())
            .unwrap_or("rms")
        {
            "rms" => Weighting::Rms,
            "noise" => Weighting::Noise,
            other => {
                return Err(IdentError::Invalid(format!(
                    "{key}: key `weighting` must be \"rms\" or \"noise\", got \"{other}\""
                )))
            }
        };
        let max_iterations = j
            .max_iterations
            .or(m.defaults.max_iterations)
            .unwrap_or(100);
        if max_iterations == 0 {
            return Err(IdentError::Invalid(format!(
                "{key}: key `max_iterations` must be at least 1"
            )));
        }
        let out = j
            .out
            .clone()
            .unwrap_or_else(|| Path::new("batch").join(&j.name));
        let out_resolved = resolve(&out);
        let out_normal = crate::io::resolved_path(&out_resolved);
        if let Some((other, _)) = jobs
            .iter()
            .zip(&normal_outs)
            .find(|(_, o)| **o == out_normal)
        {
            return Err(IdentError::Invalid(format!(
                "{key}: key `out` {} is job {}'s output folder too (each job needs its own)",
                out.display(),
                other.name
            )));
        }
        let starts = match (j.starts, m.defaults.starts) {
            (Some(n), _) => (n, format!("{key}: key `starts`")),
            (None, Some(n)) => (
                n,
                format!("{file}: key `defaults.starts` (job `{}`)", j.name),
            ),
            (None, None) => (0, String::new()),
        };
        if starts.0 > MAX_STARTS {
            return Err(IdentError::Invalid(format!(
                "{}: must be at most {MAX_STARTS} (as `fit --starts`), got {}",
                starts.1, starts.0
            )));
        }
        normal_outs.push(out_normal);
        jobs.push(Job {
            index,
            name: j.name.clone(),
            vehicle: resolve(&vehicle),
            data: j.data.iter().map(|d| resolve(d)).collect(),
            out: resolve(&out),
            request: FitRequest {
                free_origin: if j.free.is_some() {
                    format!("{key}: key `free`")
                } else {
                    format!("{file}: key `defaults.free`")
                },
                free: j.free.clone().or_else(|| m.defaults.free.clone()),
                settings: LmSettings {
                    max_iterations,
                    ..LmSettings::default()
                },
                weighting,
                starts: starts.0,
                seed: 1,
                profile: Vec::new(),
            },
        });
    }
    let given = m.summary.as_deref().unwrap_or(Path::new("batch_summary"));
    check_prefix_name(given)
        .map_err(|e| IdentError::Invalid(format!("{file}: key `summary` {e}")))?;
    let summary = resolve(&summary_prefix(given));
    Ok(Manifest { summary, jobs })
}

/// Checks that a summary prefix ends in a file name (the files are `<prefix>.csv` and
/// `<prefix>.parquet`, a trailing `.csv`/`.parquet` dropped): not empty (`""`, `out/`), not
/// `.` or `..` — which would write hidden `..csv` files or files beside the folder meant.
pub fn check_prefix_name(prefix: &Path) -> Result<(), String> {
    let stripped = summary_prefix(prefix);
    let text = prefix.to_string_lossy();
    let last = stripped
        .to_string_lossy()
        .rsplit(['/', std::path::MAIN_SEPARATOR])
        .next()
        .unwrap_or("")
        .to_string();
    let ends_in_sep = text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR);
    if ends_in_sep || matches!(last.as_str(), "" | "." | "..") || last.ends_with('.') {
        return Err(format!(
            "must end in a file name prefix (e.g. \"out/batch_summary\"), got \"{text}\""
        ));
    }
    Ok(())
}

/// The most global-start candidates a job may ask for (`starts`), as `roadsim fit --starts`.
pub const MAX_STARTS: usize = 10_000;

/// The shard `I/N` a summary file's name says it holds (`….shard-I-of-N.csv` or
/// `.parquet`, as `roadsim batch --shard` writes them), if it says one.
pub fn shard_of_summary(path: &Path) -> Option<Shard> {
    let name = path.file_name()?.to_str()?;
    let (_, rest) = name.rsplit_once(".shard-")?;
    let (tag, _ext) = rest.split_once('.')?;
    let (i, n) = tag.split_once("-of-")?;
    let (index, count) = (i.parse().ok()?, n.parse().ok()?);
    (index < count).then_some(Shard { index, count })
}

/// The shards missing from a merge of summaries named as `roadsim batch --shard` names
/// them: `(N, missing I)` when the tagged names share one N and some I in 0..N is not
/// among them (names without a tag are not counted: see [`untagged_among_shards`]); `None`
/// when the set is complete or the names carry no (or mixed) tags.
pub fn missing_shards(paths: &[PathBuf]) -> Option<(usize, Vec<usize>)> {
    let tags: Vec<Shard> = paths.iter().filter_map(|p| shard_of_summary(p)).collect();
    let count = tags.first()?.count;
    if tags.iter().any(|t| t.count != count) {
        return None;
    }
    let missing: Vec<usize> = (0..count)
        .filter(|i| !tags.iter().any(|t| t.index == *i))
        .collect();
    (!missing.is_empty()).then_some((count, missing))
}

/// The first summary file without a shard tag in a merge that also has tagged ones, with the
/// first tagged one: `(untagged, tagged)`. Such a file defeats the missing-shard check
/// (which shard it holds is unknown), so `roadsim batch-merge` refuses the mix.
pub fn untagged_among_shards(paths: &[PathBuf]) -> Option<(&Path, &Path)> {
    let tagged = paths.iter().find(|p| shard_of_summary(p).is_some())?;
    let untagged = paths.iter().find(|p| shard_of_summary(p).is_none())?;
    Some((untagged, tagged))
}

/// Checks that every row of the summary `label`, named as shard `shard`, is a job of that
/// shard (manifest index ≡ I mod N): a file renamed or copied to another shard's name is an
/// error naming the file and the first row that does not belong.
pub fn check_shard_rows(rows: &[SummaryRow], shard: Shard, label: &str) -> Result<(), IdentError> {
    match rows.iter().find(|r| !shard.takes(r.index)) {
        Some(r) => Err(IdentError::Invalid(format!(
            "{label}: job `{}` (index {}) is not in shard {} of {} (its index mod {} is {}): \
             the file is not that shard's summary",
            r.job,
            r.index,
            shard.index,
            shard.count,
            shard.count,
            r.index % shard.count
        ))),
        None => Ok(()),
    }
}

/// A shard `I/N` of a job list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` with 0 ≤ I < N.
    pub fn parse(text: &str) -> Result<Self, IdentError> {
        let bad = || {
            IdentError::Invalid(format!(
                "--shard: expected I/N with 0 <= I < N (e.g. 3/16), got `{text}`"
            ))
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
    /// True when manifest job `i` belongs to this shard.
    pub fn takes(&self, i: usize) -> bool {
        i % self.count == self.index
    }
    /// Suffix of the shard's summary files.
    pub fn suffix(&self) -> String {
        format!(".shard-{}-of-{}", self.index, self.count)
    }
}

/// A summary prefix as given, without a trailing `.csv` or `.parquet` (any case): both files
/// are written, so `summary = "out/jobs.csv"` means the prefix `out/jobs`.
pub fn summary_prefix(p: &Path) -> PathBuf {
    match p.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("csv") || e.eq_ignore_ascii_case("parquet") => {
            p.with_extension("")
        }
        _ => p.to_path_buf(),
    }
}

/// One row of the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryRow {
    /// Manifest index.
    pub index: usize,
    /// Job name.
    pub job: String,
    /// Fit status or `failed`.
    pub status: String,
    /// Error message of a failed job (empty otherwise).
    pub error: String,
    /// Cost.
    pub cost: Option<f64>,
    /// Iterations.
    pub iterations: Option<f64>,
    /// Wall time, s.
    pub wall_time_s: Option<f64>,
    /// Smallest fit percent over channels.
    pub min_fit_percent: Option<f64>,
    /// Parameter name → (value, std error).
    pub params: BTreeMap<String, (f64, Option<f64>)>,
}

impl SummaryRow {
    /// The row of a finished fit.
    pub fn from_fit(index: usize, job: &str, fit: &FitJson) -> Self {
        Self {
            index,
            job: job.into(),
            status: fit.status.as_str().into(),
            error: String::new(),
            cost: Some(fit.cost),
            iterations: Some(fit.iterations as f64),
            wall_time_s: Some(fit.wall_time_s),
            min_fit_percent: fit.channels.iter().map(|c| c.fit_percent).reduce(f64::min),
            params: fit
                .parameters
                .iter()
                .map(|p| (p.name.clone(), (p.value, p.std_error)))
                .collect(),
        }
    }

    /// The row of a job finished by an earlier run, from its `fit.json` text.
    pub fn from_fit_json(index: usize, job: &str, text: &str) -> Result<Self, IdentError> {
        let v: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| IdentError::Invalid(format!("fit.json of job {job}: {e}")))?;
        let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        let mut params = BTreeMap::new();
        for p in v
            .get("parameters")
            .and_then(|p| p.as_array())
            .into_iter()
            .flatten()
        {
            if let (Some(n), Some(val)) = (
                p.get("name").and_then(|x| x.as_str()),
                p.get("value").and_then(|x| x.as_f64()),
            ) {
                params.insert(
                    n.to_string(),
                    (val, p.get("std_error").and_then(|x| x.as_f64())),
                );
            }
        }
        Ok(Self {
            index,
            job: job.into(),
            status: v
                .get("status")
                .and_then(|s| s.as_str())
                .unwrap_or("unknown")
                .into(),
            error: String::new(),
            cost: num("cost"),
            iterations: num("iterations"),
            wall_time_s: num("wall_time_s"),
            min_fit_percent: v
                .get("channels")
                .and_then(|c| c.as_array())
                .into_iter()
                .flatten()
                .filter_map(|c| c.get("fit_percent").and_then(|x| x.as_f64()))
                .reduce(f64::min),
            params,
        })
    }

    /// The row of a failed job.
    pub fn failed(index: usize, job: &str, error: &str) -> Self {
        Self {
            index,
            job: job.into(),
            status: "failed".into(),
            error: one_line(error),
            cost: None,
            iterations: None,
            wall_time_s: None,
            min_fit_percent: None,
            params: BTreeMap::new(),
        }
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn polars_err(e: PolarsError) -> IdentError {
    IdentError::Invalid(format!("summary table: {}", one_line(&e.to_string())))
}

/// The summary as a data frame (columns in the documented order, rows by manifest index).
pub fn summary_frame(rows: &[SummaryRow]) -> Result<DataFrame, IdentError> {
    let mut rows: Vec<&SummaryRow> = rows.iter().collect();
    rows.sort_by_key(|r| r.index);
    let names: BTreeSet<&String> = rows.iter().flat_map(|r| r.params.keys()).collect();
    let h = rows.len();
    let mut cols: Vec<Column> = vec![
        Column::new(
            "index".into(),
            rows.iter().map(|r| r.index as u64).collect::<Vec<_>>(),
        ),
        Column::new(
            "job".into(),
            rows.iter().map(|r| r.job.as_str()).collect::<Vec<_>>(),
        ),
        Column::new(
            "status".into(),
            rows.iter().map(|r| r.status.as_str()).collect::<Vec<_>>(),
        ),
        Column::new(
            "error".into(),
            rows.iter().map(|r| r.error.as_str()).collect::<Vec<_>>(),
        ),
        Column::new(
            "cost".into(),
            rows.iter().map(|r| r.cost).collect::<Vec<_>>(),
        ),
        Column::new(
            "iterations".into(),
            // A count: written as an integer column (whole numbers of the f64 field).
            rows.iter()
                .map(|r| r.iterations.map(|v| v as u64))
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "wall_time_s".into(),
            rows.iter().map(|r| r.wall_time_s).collect::<Vec<_>>(),
        ),
        Column::new(
            "min_fit_percent".into(),
            rows.iter().map(|r| r.min_fit_percent).collect::<Vec<_>>(),
        ),
    ];
    for n in names {
        cols.push(Column::new(
            n.as_str().into(),
            rows.iter()
                .map(|r| r.params.get(n).map(|p| p.0))
                .collect::<Vec<_>>(),
        ));
        cols.push(Column::new(
            format!("{n}.std_error").into(),
            rows.iter()
                .map(|r| r.params.get(n).and_then(|p| p.1))
                .collect::<Vec<_>>(),
        ));
    }
    DataFrame::new(h, cols).map_err(polars_err)
}

/// Encodes a summary frame as CSV bytes.
pub fn encode_csv(df: &mut DataFrame) -> Result<Vec<u8>, IdentError> {
    let mut buf = Vec::new();
    CsvWriter::new(&mut buf)
        .include_header(true)
        .with_line_terminator("\n".into())
        .n_threads(1)
        .finish(df)
        .map_err(polars_err)?;
    Ok(buf)
}

/// Encodes a summary frame as Parquet bytes.
pub fn encode_parquet(df: &mut DataFrame) -> Result<Vec<u8>, IdentError> {
    let mut buf = Vec::new();
    ParquetWriter::new(&mut buf)
        .with_compression(ParquetCompression::Uncompressed)
        .set_parallel(false)
        .finish(df)
        .map_err(polars_err)?;
    Ok(buf)
}

/// Parses a summary CSV (as written by [`encode_csv`]). The text columns `job`, `status` and
/// `error` are read as text, never inferred (a job named `001` or `1e5` stays so).
pub fn decode_csv(text: &str, label: &str) -> Result<DataFrame, IdentError> {
    let texts = Schema::from_iter(
        ["job", "status", "error"].map(|c| Field::new(c.into(), DataType::String)),
    );
    let df = CsvReadOptions::default()
        .with_has_header(true)
        .with_infer_schema_length(None)
        .with_schema_overwrite(Some(Arc::new(texts)))
        .with_n_threads(Some(1))
        .into_reader_with_file_handle(Cursor::new(text.as_bytes().to_vec()))
        .finish()
        .map_err(|e| IdentError::Invalid(format!("{label}: {}", one_line(&e.to_string()))))?;
    check_summary_columns(df, label)
}

/// Parses a summary Parquet file (as written by [`encode_parquet`]).
pub fn decode_parquet(bytes: Vec<u8>, label: &str) -> Result<DataFrame, IdentError> {
    let df = ParquetReader::new(Cursor::new(bytes))
        .finish()
        .map_err(|e| {
            IdentError::Invalid(format!(
                "{label}: not a valid Parquet file ({})",
                one_line(&e.to_string())
            ))
        })?;
    check_summary_columns(df, label)
}

/// The encoding of a summary file, by its extension (case-insensitive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SummaryFormat {
    /// `.csv`
    Csv,
    /// `.parquet` or `.pq`
    Parquet,
}

impl SummaryFormat {
    /// The format of `path`, or an error naming the file.
    pub fn of(path: &Path) -> Result<Self, IdentError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("csv") => Ok(Self::Csv),
            Some("parquet") | Some("pq") => Ok(Self::Parquet),
            _ => Err(IdentError::Invalid(format!(
                "{}: unsupported summary file type (expected .csv or .parquet)",
                path.display()
            ))),
        }
    }
}

/// Decodes a summary file's bytes (CSV or Parquet, see [`SummaryFormat`]) into its rows.
pub fn decode_summary(
    bytes: Vec<u8>,
    format: SummaryFormat,
    label: &str,
) -> Result<Vec<SummaryRow>, IdentError> {
    let df = match format {
        SummaryFormat::Csv => {
            let text = String::from_utf8(bytes).map_err(|e| {
                IdentError::Invalid(format!(
                    "{label}: not a UTF-8 CSV file (invalid byte at offset {})",
                    e.utf8_error().valid_up_to()
                ))
            })?;
            decode_csv(&text, label)?
        }
        SummaryFormat::Parquet => decode_parquet(bytes, label)?,
    };
    rows_from_frame(&df, label)
}

fn check_summary_columns(df: DataFrame, label: &str) -> Result<DataFrame, IdentError> {
    for c in ["index", "job", "status"] {
        if df.column(c).is_err() {
            return Err(IdentError::Invalid(format!(
                "{label}: column `{c}` missing (not a roadsim batch summary)"
            )));
        }
    }
    Ok(df)
}

/// Reads the rows back from a summary frame (as written by [`summary_frame`]).
pub fn rows_from_frame(df: &DataFrame, label: &str) -> Result<Vec<SummaryRow>, IdentError> {
    let bad = |c: &str, e: PolarsError| {
        IdentError::Invalid(format!(
            "{label}: column `{c}`: {}",
            one_line(&e.to_string())
        ))
    };
    // A cell that is not a finite number is an error naming it (a cast would make it
    // empty, and the merged summary would silently lose it); an empty cell stays empty.
    let num = |c: &str| -> Result<Vec<Option<f64>>, IdentError> {
        match df.column(c) {
            Ok(col) => {
                let cast = col.cast(&DataType::Float64).map_err(|e| bad(c, e))?;
                let values: Vec<Option<f64>> = cast.f64().map_err(|e| bad(c, e))?.iter().collect();
                let was_null = col.is_null();
                for (r, v) in values.iter().enumerate() {
                    let lost = v.is_none() && !was_null.get(r).unwrap_or(true);
                    if lost || v.is_some_and(|x| !x.is_finite()) {
                        let cell = col.get(r).map(|a| a.to_string()).unwrap_or_default();
                        return Err(IdentError::Invalid(format!(
                            "{label}: row {}: column `{c}`: {} is not a finite number",
                            r + 1,
                            one_line(&cell)
                        )));
                    }
                }
                Ok(values)
            }
            Err(_) => Ok(vec![None; df.height()]),
        }
    };
    let text = |c: &str| -> Result<Vec<String>, IdentError> {
        match df.column(c) {
            Ok(col) => {
                let cast = col.cast(&DataType::String).map_err(|e| bad(c, e))?;
                Ok(cast
                    .str()
                    .map_err(|e| bad(c, e))?
                    .iter()
                    .map(|v| v.unwrap_or("").to_string())
                    .collect())
            }
            Err(_) => Ok(vec![String::new(); df.height()]),
        }
    };
    let index = num("index")?;
    let (job, status, error) = (text("job")?, text("status")?, text("error")?);
    let (cost, iterations, wall, minfit) = (
        num("cost")?,
        num("iterations")?,
        num("wall_time_s")?,
        num("min_fit_percent")?,
    );
    let fixed = [
        "index",
        "job",
        "status",
        "error",
        "cost",
        "iterations",
        "wall_time_s",
        "min_fit_percent",
    ];
    let mut params = Vec::new();
    for name in df.get_column_names() {
        let n = name.as_str();
        if fixed.contains(&n) || n.ends_with(".std_error") {
            continue;
        }
        params.push((n.to_string(), num(n)?, num(&format!("{n}.std_error"))?));
    }
    let mut rows = Vec::with_capacity(df.height());
    for r in 0..df.height() {
        // The statuses a summary row can hold: a fit's, or `failed`.
        let known = [
            LmStatus::Converged.as_str(),
            LmStatus::MaxIterations.as_str(),
            LmStatus::Stalled.as_str(),
            "failed",
        ];
        if !known.contains(&status[r].as_str()) {
            return Err(IdentError::Invalid(format!(
                "{label}: row {}: column `status`: `{}` is not a job status ({})",
                r + 1,
                one_line(&status[r]),
                known.join(", ")
            )));
        }
        if status[r] != "failed" && cost[r].is_none() {
            return Err(IdentError::Invalid(format!(
                "{label}: row {}: column `cost` is empty for a finished job (status {})",
                r + 1,
                status[r]
            )));
        }
        let idx = index[r]
            .filter(|v| *v >= 0.0 && v.fract() == 0.0)
            .ok_or_else(|| {
                IdentError::Invalid(format!(
                    "{label}: row {}: column `index` is not a job index",
                    r + 1
                ))
            })?;
        rows.push(SummaryRow {
            index: idx as usize,
            job: job[r].clone(),
            status: status[r].clone(),
            error: error[r].clone(),
            cost: cost[r],
            iterations: iterations[r],
            wall_time_s: wall[r],
            min_fit_percent: minfit[r],
            params: params
                .iter()
                .filter_map(|(n, v, se)| v[r].map(|v| (n.clone(), (v, se[r]))))
                .collect(),
        });
    }
    Ok(rows)
}

/// Joins shard summaries: the union of their columns (missing cells empty), rows sorted by
/// manifest index; a job index present in two shards is an error.
pub fn merge_rows(shards: Vec<Vec<SummaryRow>>) -> Result<Vec<SummaryRow>, IdentError> {
    let mut seen = BTreeSet::new();
    let mut all = Vec::new();
    for rows in shards {
        for r in rows {
            if !seen.insert(r.index) {
                return Err(IdentError::Invalid(format!(
                    "job index {} (`{}`) appears in more than one shard summary",
                    r.index, r.job
                )));
            }
            all.push(r);
        }
    }
    all.sort_by_key(|r| r.index);
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_prefix_drops_a_table_extension() {
        for (given, want) in [
            ("out/jobs.csv", "out/jobs"),
            ("out/jobs.PARQUET", "out/jobs"),
            ("out/jobs", "out/jobs"),
            ("out/v1.2", "out/v1.2"),
        ] {
            assert_eq!(summary_prefix(Path::new(given)), Path::new(want));
        }
    }

    /// Two jobs writing one folder would overwrite each other's fit (whichever finished last
    /// won): an error naming both jobs, whether the folder is given or defaulted.
    #[test]
    fn jobs_sharing_an_output_folder_are_an_error() {
        let path = Path::new("runs/jobs.toml");
        let text = |out_a: &str, out_b: &str| {
            format!(
                "[defaults]\nvehicle = \"v.toml\"\n\
                 [[job]]\nname = \"a\"\ndata = [\"a.csv\"]\n{out_a}\n\
                 [[job]]\nname = \"b\"\ndata = [\"b.csv\"]\n{out_b}\n"
            )
        };
        assert!(parse_manifest(&text("out = \"fits/x\"", ""), path).is_ok());
        for (out_a, out_b) in [
            ("out = \"fits/x\"", "out = \"fits/x\""),
            ("out = \"fits/x\"", "out = \"./fits/x/\""),
            ("", "out = \"batch/a\""),
        ] {
            let e = parse_manifest(&text(out_a, out_b), path)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("runs/jobs.toml") && e.contains("`b`") && e.contains("job a's"),
                "{out_b}: {e}"
            );
        }
    }

    /// Output folders are compared as resolved paths: `fits/y/../x` and the absolute path of
    /// `fits/x` are `fits/x` (whether the folders exist or not), and the names `.` and `..`
    /// (whose default folders `batch/.` and `batch/..` are every default folder's parent and
    /// the manifest's folder) are refused. Each of these manifests was accepted.
    #[test]
    fn respelt_output_folders_and_dot_names_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("jobs.toml");
        let text = |out_a: &str, out_b: &str| {
            format!(
                "[defaults]\nvehicle = \"v.toml\"\n\
                 [[job]]\nname = \"a\"\ndata = [\"a.csv\"]\n{out_a}\n\
                 [[job]]\nname = \"b\"\ndata = [\"b.csv\"]\n{out_b}\n"
            )
        };
        let absolute = format!("out = \"{}\"", dir.path().join("fits/x").display());
        for exists in [false, true] {
            if exists {
                std::fs::create_dir_all(dir.path().join("fits/x")).unwrap();
                std::fs::create_dir_all(dir.path().join("fits/y")).unwrap();
            }
            for (out_a, out_b) in [
                ("out = \"fits/x\"", "out = \"fits/y/../x\""),
                ("out = \"fits/x\"", absolute.as_str()),
                ("out = \"batch/../fits/x\"", "out = \"./fits/./x/\""),
            ] {
                let e = parse_manifest(&text(out_a, out_b), &path)
                    .unwrap_err()
                    .to_string();
                assert!(
                    e.contains("jobs.toml") && e.contains("`b`") && e.contains("job a's"),
                    "{out_a} / {out_b} (exists: {exists}): {e}"
                );
            }
        }
        // A symbolic link to a folder that does not exist yet is that folder (helper h36: two
        // jobs shared it on the first run).
        #[cfg(unix)]
        {
            std::fs::create_dir_all(dir.path().join("real")).unwrap();
            std::os::unix::fs::symlink(dir.path().join("real/sub"), dir.path().join("link"))
                .unwrap();
            let e = parse_manifest(&text("out = \"real/sub\"", "out = \"link\""), &path)
                .unwrap_err()
                .to_string();
            assert!(e.contains("`b`") && e.contains("job a's"), "{e}");
            // A relative link too, and a folder beside it is not the same.
            std::os::unix::fs::symlink("real/sub2", dir.path().join("rel")).unwrap();
            assert!(parse_manifest(&text("out = \"real/sub2\"", "out = \"rel\""), &path).is_err());
            assert!(parse_manifest(&text("out = \"real/sub3\"", "out = \"rel\""), &path).is_ok());
        }
        for name in [".", ".."] {
            let m = format!(
                "[defaults]\nvehicle = \"v.toml\"\n[[job]]\nname = \"{name}\"\ndata = [\"a.csv\"]\n"
            );
            let e = parse_manifest(&m, &path).unwrap_err().to_string();
            assert!(
                e.contains(&format!("(`{name}`): key `name` must not be `.` or `..`")),
                "{e}"
            );
        }
    }

    /// `starts` is limited as `fit --starts` is (it was unbounded), naming the key and job;
    /// a summary prefix must end in a file name (`""` and `"."` were accepted).
    #[test]
    fn starts_and_summary_prefix_are_checked() {
        let path = Path::new("runs/jobs.toml");
        let m = |head: &str, job: &str| {
            format!(
                "{head}\n[defaults]\nvehicle = \"v.toml\"\n[[job]]\nname = \"a\"\ndata = [\"a.csv\"]\n{job}\n"
            )
        };
        assert!(parse_manifest(&m("", "starts = 10000"), path).is_ok());
        let e = parse_manifest(&m("", "starts = 10001"), path)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("job 1 (`a`): key `starts`: must be at most 10000") && e.contains("10001"),
            "{e}"
        );
        let d = "[defaults]\nvehicle = \"v.toml\"\nstarts = 20000\n\
                 [[job]]\nname = \"a\"\ndata = [\"a.csv\"]\n";
        let e = parse_manifest(d, path).unwrap_err().to_string();
        assert!(e.contains("key `defaults.starts` (job `a`)"), "{e}");
        for bad in ["", ".", "out/", "out/..", "out/."] {
            let e = parse_manifest(&m(&format!("summary = \"{bad}\""), ""), path)
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("runs/jobs.toml: key `summary` must end in a file name"),
                "{bad}: {e}"
            );
        }
        assert!(parse_manifest(&m("summary = \"out/s.csv\"", ""), path).is_ok());
    }

    /// A CSV summary's text columns are read as text: job names `001`, `1e5`, `true` came
    /// back as `1`, `100000.0`, `true`-as-boolean.
    #[test]
    fn csv_summary_text_columns_are_not_inferred() {
        let csv = "index,job,status,error,cost\n0,001,converged,,1.5\n1,1e5,failed,42,\n";
        let rows = decode_summary(csv.as_bytes().to_vec(), SummaryFormat::Csv, "s.csv").unwrap();
        let got: Vec<(&str, &str, &str)> = rows
            .iter()
            .map(|r| (r.job.as_str(), r.status.as_str(), r.error.as_str()))
            .collect();
        assert_eq!(got, [("001", "converged", ""), ("1e5", "failed", "42")]);
    }

    /// A file named as shard I of N holds only jobs of index ≡ I (mod N); an untagged file
    /// among tagged ones is told (it disabled the missing-shard check).
    #[test]
    fn shard_rows_and_untagged_files_are_checked() {
        let row = |i: usize| SummaryRow::failed(i, &format!("j{i}"), "x");
        let s = Shard { index: 1, count: 3 };
        assert!(check_shard_rows(&[row(1), row(4)], s, "a.shard-1-of-3.csv").is_ok());
        let e = check_shard_rows(&[row(1), row(5)], s, "a.shard-1-of-3.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("a.shard-1-of-3.csv: job `j5` (index 5) is not in shard 1 of 3"),
            "{e}"
        );
        let p = |s: &str| PathBuf::from(s);
        let mix = [p("s.shard-0-of-2.csv"), p("copy.csv")];
        assert_eq!(
            untagged_among_shards(&mix),
            Some((Path::new("copy.csv"), Path::new("s.shard-0-of-2.csv")))
        );
        assert_eq!(missing_shards(&mix), Some((2, vec![1])));
        assert_eq!(untagged_among_shards(&[p("a.csv"), p("b.csv")]), None);
    }

    /// Shard tags are read off summary names; a merge of some shards of N names the rest.
    #[test]
    fn missing_shards_are_read_off_the_summary_names() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(
            shard_of_summary(Path::new("out/jobs.shard-3-of-16.parquet")),
            Some(Shard {
                index: 3,
                count: 16
            })
        );
        assert_eq!(shard_of_summary(Path::new("jobs.csv")), None);
        assert_eq!(shard_of_summary(Path::new("jobs.shard-2-of-2.csv")), None);
        let two = [p("a/s.shard-0-of-2.csv"), p("a/s.shard-1-of-2.parquet")];
        assert_eq!(missing_shards(&two), None);
        assert_eq!(missing_shards(&two[..1]), Some((2, vec![1])));
        let mixed = [p("s.shard-0-of-2.csv"), p("t.shard-0-of-3.csv")];
        assert_eq!(missing_shards(&mixed), None);
        assert_eq!(missing_shards(&[p("merged.csv")]), None);
    }

    fn rows() -> Vec<SummaryRow> {
        let mut a = SummaryRow::failed(1, "broken", "data.csv: no such\nfile");
        a.params = BTreeMap::new();
        let b = SummaryRow {
            index: 0,
            job: "acc".into(),
            status: "converged".into(),
            error: String::new(),
            cost: Some(0.123_456_789_012_345_6),
            iterations: Some(7.0),
            wall_time_s: Some(0.031),
            min_fit_percent: Some(99.25),
            params: [
                ("body.iyy".to_string(), (1720.5, Some(1.25))),
                ("corner.fl.spring".to_string(), (31_500.0, None)),
            ]
            .into_iter()
            .collect(),
        };
        vec![a, b]
    }

    /// Parquet and CSV summaries decode to the same rows as were encoded (values exact,
    /// missing cells empty), whatever the extension's case.
    #[test]
    fn summary_round_trips_through_csv_and_parquet() {
        let rows = rows();
        let mut df = summary_frame(&rows).unwrap();
        let pq = encode_parquet(&mut df).unwrap();
        let csv = encode_csv(&mut df).unwrap();
        let mut want = rows.clone();
        want.sort_by_key(|r| r.index);
        let from_pq = decode_summary(pq, SummaryFormat::Parquet, "s.parquet").unwrap();
        let from_csv = decode_summary(csv, SummaryFormat::Csv, "s.csv").unwrap();
        assert_eq!(from_pq, want);
        assert_eq!(from_csv, want);
        assert_eq!(
            SummaryFormat::of(Path::new("a/s.shard-0-of-2.PQ")).unwrap(),
            SummaryFormat::Parquet
        );
        assert_eq!(
            SummaryFormat::of(Path::new("s.csv")).unwrap(),
            SummaryFormat::Csv
        );
        let e = SummaryFormat::of(Path::new("s.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.json") && e.contains(".parquet"), "{e}");
    }

    /// Bytes that are not Parquet, and a Parquet table that is not a summary, are one-line
    /// errors naming the file.
    #[test]
    fn bad_parquet_summaries_are_named_errors() {
        let e = decode_summary(b"index,job\n0,a\n".to_vec(), SummaryFormat::Parquet, "x.pq")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.pq: not a valid Parquet file"), "{e}");
        assert_eq!(e.lines().count(), 1);
        let mut df = DataFrame::new(1, vec![Column::new("t".into(), vec![0.0f64])]).unwrap();
        let bytes = encode_parquet(&mut df).unwrap();
        let e = decode_summary(bytes, SummaryFormat::Parquet, "y.parquet")
            .unwrap_err()
            .to_string();
        assert!(e.contains("y.parquet: column `index` missing"), "{e}");
    }
}
