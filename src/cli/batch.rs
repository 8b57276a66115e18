//! `roadsim batch` and `roadsim batch-merge` (manifest format: `roadsim::ident::batch`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use roadsim::ident::batch::{
    decode_summary, encode_csv, encode_parquet, job_fingerprint, merge_rows, parse_manifest,
    summary_frame, Job, Shard, SummaryFormat, SummaryRow,
};
use roadsim::ident::study::fit_files;

/// Options of `roadsim batch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The manifest (TOML): jobs of vehicle, data files, free list and output folder.
    pub manifest: PathBuf,
    /// Run only shard I of N (0-based): jobs whose manifest index ≡ I (mod N), e.g.
    /// `--shard $SLURM_ARRAY_TASK_ID/16`.
    #[arg(long, value_parser = parse_shard, allow_hyphen_values = true)]
    pub shard: Option<Shard>,
    /// Worker threads, 1 to 1024 (default: all cores): at most this many jobs run at once,
    /// sharing the threads for their own parallel work.
    #[arg(long, value_parser = worker_threads)]
    pub jobs: Option<usize>,
    /// Refit jobs whose output folder already holds fit.json.
    #[arg(long)]
    pub force: bool,
}

enum Outcome {
    Done(SummaryRow),
    Skipped(SummaryRow),
    /// The row, and what became of an outdated `fit.json` in the job's folder (if any).
    Failed(SummaryRow, Option<String>),
}

fn run_job(job: &Job, force: bool) -> Outcome {
    let fit_json = job.out.join("fit.json");
    let fingerprint = job_fingerprint(job);
    // An earlier fit.json that is not this job's current result (unreadable, or of other
    // inputs or settings).
    let mut outdated = false;
    if !force && fit_json.is_file() {
        if let Ok(text) = roadsim::io::read_text(&fit_json) {
            // A fit.json of this batch job with other inputs or settings (the manifest or a
            // file edited since) is refitted, and so is one without a fingerprint (a plain
            // `fit`, an earlier version): nothing says which inputs it fitted.
            let current = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| v.get("batch_job")?.as_str().map(str::to_string))
                .is_some_and(|old| old == fingerprint);
            if current {
                if let Ok(row) = SummaryRow::from_fit_json(job.index, &job.name, &text) {
                    return Outcome::Skipped(row);
                }
            }
        }
        // Unreadable or outdated: the job runs again and replaces it.
        roadsim::io::release_input(&fit_json);
        outdated = true;
    }
    let result = fit_files(&job.vehicle, &job.data, &job.request).and_then(|mut out| {
        out.json.batch_job = Some(fingerprint);
        let set = roadsim::report::ident::fit_outputs(&out)?;
        set.commit(&job.out)?;
        Ok(out)
    });
    match result {
        Ok(out) => Outcome::Done(SummaryRow::from_fit(job.index, &job.name, &out.json)),
        Err(e) => {
            // The folder must not go on claiming a finished fit (a rerun would take the
            // outdated fit.json as this job's result).
            let note = outdated.then(|| match std::fs::remove_file(&fit_json) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => format!(
                    "its outdated {} could not be removed ({})",
                    fit_json.display(),
                    super::one_line(&e.to_string())
                ),
                _ => format!("its outdated {} was removed", fit_json.display()),
            });
            Outcome::Failed(
                SummaryRow::failed(job.index, &job.name, &e.to_string()),
                note,
            )
        }
    }
}

fn write_summary(prefix: &Path, rows: &[SummaryRow]) -> roadsim::Result<(PathBuf, PathBuf)> {
    let mut df = summary_frame(rows)?;
    let csv = encode_csv(&mut df)?;
    let parquet = encode_parquet(&mut df)?;
    let with_ext = |ext: &str| {
        let mut s = prefix.as_os_str().to_owned();
        s.push(ext);
        PathBuf::from(s)
    };
    let (pc, pp) = (with_ext(".csv"), with_ext(".parquet"));
    // Both files or neither: staged together, renamed into place only when both are written
    // (a failure used to leave the CSV replaced and the Parquet file not).
    let (Some(dir), Some(cname), Some(pname)) = (pc.parent(), pc.file_name(), pp.file_name())
    else {
        return Err(roadsim::Error::Invalid(format!(
            "{}: not a file name prefix",
            prefix.display()
        )));
    };
    let mut set = roadsim::io::OutputSet::new();
    set.add(cname, csv);
    set.add(pname, parquet);
    set.commit(dir)?;
    Ok((pc, pp))
}

/// Checks, before any job runs, that the summary files `prefix`.csv / .parquet can be
/// written: not an input (the manifest, a vehicle or data file), not a job's output folder,
/// and in a folder that exists and takes files (or can be created). A batch used to find out
/// only after every job had run.
fn check_summary_destination(prefix: &Path, manifest: &Path, jobs: &[Job]) -> roadsim::Result<()> {
    let bad = |p: &Path, why: String| {
        Err(roadsim::Error::Invalid(format!(
            "{}: the batch summary cannot be written here: {why}",
            p.display()
        )))
    };
    let same = |a: &Path, b: &Path| {
        a == b
            || matches!(
                (std::fs::canonicalize(a), std::fs::canonicalize(b)),
                (Ok(x), Ok(y)) if x == y
            )
    };
    for ext in [".csv", ".parquet"] {
        let mut s = prefix.as_os_str().to_owned();
        s.push(ext);
        let target = PathBuf::from(s);
        if same(&target, manifest) {
            return bad(&target, "it is the manifest".into());
        }
        for job in jobs {
            if same(&target, &job.vehicle) || job.data.iter().any(|d| same(&target, d)) {
                return bad(&target, format!("it is an input of job `{}`", job.name));
            }
            if same(&target, &job.out) {
                return bad(&target, format!("it is job `{}`'s output folder", job.name));
            }
        }
        if target.is_dir() {
            return bad(&target, "it is a folder".into());
        }
    }
    // The nearest existing folder must take a new file.
    let mut dir = prefix.parent().map(Path::to_path_buf).unwrap_or_default();
    while !dir.as_os_str().is_empty() && !dir.exists() {
        dir = dir.parent().map(Path::to_path_buf).unwrap_or_default();
    }
    let probe_dir = if dir.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        dir
    };
    if !probe_dir.is_dir() {
        return bad(prefix, format!("{} is not a folder", probe_dir.display()));
    }
    let probe = probe_dir.join(format!(".roadsim-probe-{}.tmp", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => bad(
            prefix,
            format!(
                "folder {} does not take new files ({})",
                probe_dir.display(),
                super::one_line(&e.to_string())
            ),
        ),
    }
}

/// Runs `roadsim batch`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let text = roadsim::io::read_text(&args.manifest)?;
    let manifest = parse_manifest(&text, &args.manifest)?;
    let shard = args.shard;
    let jobs: Vec<&Job> = manifest
        .jobs
        .iter()
        .filter(|j| shard.is_none_or(|s| s.takes(j.index)))
        .collect();
    let prefix = match shard {
        Some(s) => {
            let mut p = manifest.summary.as_os_str().to_owned();
            p.push(s.suffix());
            PathBuf::from(p)
        }
        None => manifest.summary.clone(),
    };
    if manifest.summary.is_dir() {
        return Err(roadsim::Error::Invalid(format!(
            "{}: key `summary`: {} is a folder (the key is a prefix of the files \
             <prefix>.csv and <prefix>.parquet, e.g. \"{}\")",
            args.manifest.display(),
            manifest.summary.display(),
            manifest.summary.join("batch_summary").display()
        )));
    }
    check_summary_destination(&prefix, &args.manifest, &manifest.jobs)?;
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(jobs.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} jobs {msg} [{elapsed}]") {
        bar.set_style(style);
    }
    // One worker thread per job in flight, each taking the next job; the jobs' own parallel
    // work runs on one pool of `threads`. (Jobs as items of a rayon iterator would let a
    // thread that waits inside one job — e.g. for polars' reader pool — start the next
    // ones, holding every job's data at once.)
    let threads = args.jobs.unwrap_or_else(rayon::current_num_threads);
    // No more pool threads than jobs or cores, whichever is more: idle threads only cost
    // (a pool of 10 000 threads for two jobs took minutes to start and stop).
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.min(jobs.len().max(cores)).max(1))
        .build()
        .map_err(|e| roadsim::Error::Invalid(format!("--jobs {threads}: {e}")))?;
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<SummaryRow>>> = jobs.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..threads.min(jobs.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(i) else { break };
                let outcome = pool.install(|| run_job(job, args.force));
                bar.inc(1);
                let done = match outcome {
                    Outcome::Done(r) | Outcome::Skipped(r) => r,
                    Outcome::Failed(r, note) => {
                        bar.suspend(|| {
                            super::warn(&format!(
                                "job {} failed: {}{}",
                                r.job,
                                super::one_line(&r.error),
                                note.map(|n| format!("; {n}")).unwrap_or_default()
                            ))
                        });
                        r
                    }
                };
                if let Ok(mut slot) = slots[i].lock() {
                    *slot = Some(done);
                }
            });
        }
    });
    // Every slot is filled: a worker that panicked would have re-raised the panic when the
    // scope ended.
    let rows: Vec<SummaryRow> = slots
        .into_iter()
        .filter_map(|s| s.into_inner().ok().flatten())
        .collect();
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| r.status == "failed")
        .map(|r| r.job.clone())
        .collect();
    bar.finish_and_clear();
    write_summary(&prefix, &rows)?;
    if failed.is_empty() {
        Ok(())
    } else {
        Err(roadsim::Error::Invalid(format!(
            "{} of {} jobs failed ({}); the summary lists their errors",
            failed.len(),
            rows.len(),
            failed.join(", ")
        )))
    }
}

/// Options of `roadsim batch-merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Shard summaries written by `roadsim batch --shard`: `*.shard-I-of-N.csv` or
    /// `*.shard-I-of-N.parquet` (by extension; the two kinds may be mixed).
    #[arg(required = true)]
    pub summaries: Vec<PathBuf>,
    /// Output prefix: writes PREFIX.csv and PREFIX.parquet (a trailing .csv or .parquet is
    /// dropped, so `--out merged.csv` writes merged.csv and merged.parquet).
    #[arg(long)]
    pub out: PathBuf,
    /// Merge an incomplete set of shards (with a warning naming the missing ones); without
    /// it a missing shard is an error, so that a dependent job does not go on with part of
    /// the results.
    #[arg(long)]
    pub allow_missing: bool,
}

/// Runs `roadsim batch-merge`.
pub fn merge(args: MergeArgs) -> roadsim::Result<()> {
    roadsim::ident::batch::check_prefix_name(&args.out)
        .map_err(|e| roadsim::Error::Usage(format!("--out {e}")))?;
    if args.out.is_dir() {
        return Err(roadsim::Error::Usage(format!(
            "--out {}: is a folder (the option is a prefix of the files <prefix>.csv and \
             <prefix>.parquet, e.g. {})",
            args.out.display(),
            args.out.join("batch_summary").display()
        )));
    }
    let tags: Vec<(&PathBuf, Option<Shard>)> = args
        .summaries
        .iter()
        .map(|p| (p, roadsim::ident::batch::shard_of_summary(p)))
        .collect();
    if let Some((first, Some(a))) = tags.iter().find(|(_, t)| t.is_some()) {
        if let Some((other, Some(b))) = tags
            .iter()
            .find(|(_, t)| t.is_some_and(|t| t.count != a.count))
        {
            return Err(roadsim::Error::Invalid(format!(
                "shard summaries of different splits: {} is shard {} of {}, {} is shard {} of {}",
                first.display(),
                a.index,
                a.count,
                other.display(),
                b.index,
                b.count
            )));
        }
    }
    for (i, (p, t)) in tags.iter().enumerate() {
        if let Some(t) = t {
            if let Some((q, _)) = tags[..i].iter().find(|(_, u)| *u == Some(*t)) {
                return Err(roadsim::Error::Invalid(format!(
                    "{} and {}: shard {} of {} given more than one shard summary",
                    q.display(),
                    p.display(),
                    t.index,
                    t.count
                )));
            }
        }
    }
    if let Some((untagged, tagged)) = roadsim::ident::batch::untagged_among_shards(&args.summaries)
    {
        return Err(roadsim::Error::Invalid(format!(
            "{}: not named as a shard summary (<prefix>.shard-I-of-N.csv or .parquet) while {} \
             is, so missing shards cannot be told: merge shard summaries by their own names",
            untagged.display(),
            tagged.display()
        )));
    }
    // (shard count, the missing shards as a list)
    let missing = roadsim::ident::batch::missing_shards(&args.summaries).map(|(count, m)| {
        let list: Vec<String> = m.iter().map(usize::to_string).collect();
        (count, m.len(), list.join(", "))
    });
    if let (Some((count, _, list)), false) = (&missing, args.allow_missing) {
        return Err(roadsim::Error::Invalid(format!(
            "missing shard {list} of {count} (merge the complete set, or pass --allow-missing \
             to merge the others)"
        )));
    }
    let mut shards = Vec::with_capacity(args.summaries.len());
    for p in &args.summaries {
        let format = SummaryFormat::of(p)?;
        let bytes = roadsim::io::read_bytes(p)?;
        let label = p.display().to_string();
        let rows = decode_summary(bytes, format, &label)?;
        if let Some(shard) = roadsim::ident::batch::shard_of_summary(p) {
            roadsim::ident::batch::check_shard_rows(&rows, shard, &label)?;
        }
        shards.push(rows);
    }
    let rows = merge_rows(shards)?;
    write_summary(&roadsim::ident::batch::summary_prefix(&args.out), &rows)?;
    if let Some((count, n_missing, list)) = missing {
        super::warn(&format!(
            "merged {} of {count} shards; missing shard {list} (the summary lacks their jobs)",
            count - n_missing
        ));
    }
    Ok(())
}

/// `--shard I/N` as clap parses it: a malformed value is a usage error (exit 2).
/// Most worker threads of `--jobs`.
const MAX_WORKERS: usize = 1024;

/// `--jobs`: 1 to [`MAX_WORKERS`] (a usage error otherwise, exit 2).
fn worker_threads(s: &str) -> Result<usize, String> {
    match super::at_least_one(s)? {
        n if n <= MAX_WORKERS => Ok(n),
        n => Err(format!("{n} worker threads: at most {MAX_WORKERS}")),
    }
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    Shard::parse(text).map_err(|e| e.to_string().trim_start_matches("--shard: ").to_string())
}
