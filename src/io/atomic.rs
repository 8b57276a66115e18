//! Atomic writes: a temporary sibling then a rename, and [`OutputSet`], a folder's worth of
//! outputs committed together or not at all.

use super::{encode_table, one_line, IoError};
use std::fs;
use std::io::Write;
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// The files this process has on disk but not yet in place: temporary files, and the files
/// an unfinished [`OutputSet::commit`] has already renamed into place.
struct Live {
    temps: Vec<PathBuf>,
    renamed: Vec<PathBuf>,
    /// Folders already swept of dead processes' temporary files.
    swept: Vec<PathBuf>,
}

static LIVE: Mutex<Live> = Mutex::new(Live {
    temps: Vec::new(),
    renamed: Vec::new(),
    swept: Vec::new(),
});

fn live() -> std::sync::MutexGuard<'static, Live> {
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Removes every temporary file of this process and every file an unfinished commit has
/// renamed into place, then keeps the bookkeeping locked so that no further rename can
/// happen: for a handler of SIGINT / SIGTERM that exits the process right after (the
/// `roadsim` command installs one), so that an interrupted run leaves no half-written or
/// partial output behind.
pub fn remove_unfinished() {
    let guard = live();
    for p in guard.temps.iter().chain(&guard.renamed) {
        let _ = fs::remove_file(p);
    }
    // Held until the process exits: a commit in progress cannot rename another file.
    std::mem::forget(guard);
}

/// The temporary name of process `pid`: `.roadsim-<pid>-<n>.tmp` (short, so that any
/// valid file name can be written).
fn temp_name(pid: u32, n: u64) -> String {
    format!(".roadsim-{pid}-{n}.tmp")
}

/// The process id in a temporary file name of [`temp_name`]'s form, or of the earlier form
/// `.<name>.tmp-<pid>-<n>`.
fn temp_owner(name: &str) -> Option<u32> {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if let Some(rest) = name
        .strip_prefix(".roadsim-")
        .and_then(|r| r.strip_suffix(".tmp"))
    {
        let (pid, n) = rest.split_once('-')?;
        return (digits(pid) && digits(n)).then(|| pid.parse().ok())?;
    }
    let (head, tail) = name.rsplit_once(".tmp-")?;
    let (pid, n) = tail.split_once('-')?;
    (name.starts_with('.') && !head.is_empty() && digits(pid) && digits(n))
        .then(|| pid.parse().ok())?
}

/// How long a temporary file must have been left unmodified before [`sweep`] removes it:
/// a live run writes its temporary files in one go, so this also spares those of runs on
/// other machines that share the folder (whose process ids mean nothing here).
const ABANDONED: std::time::Duration = std::time::Duration::from_secs(600);

/// Removes from `dir`, once per process and folder, the temporary files of processes that
/// no longer run and that nobody has touched for [`ABANDONED`] (a run killed outright, e.g.
/// by SIGKILL, cannot remove its own). Only where running processes can be told (Linux
/// `/proc`).
fn sweep(dir: &Path) {
    let proc_root = Path::new("/proc/self");
    if !proc_root.exists() {
        return;
    }
    {
        let mut g = live();
        if g.swept.iter().any(|d| d == dir) {
            return;
        }
        g.swept.push(dir.to_path_buf());
    }
    let Ok(entries) = fs::read_dir(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    }) else {
        return;
    };
    let me = std::process::id();
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(temp_owner) else {
            continue;
        };
        let idle = e
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= ABANDONED);
        if idle && pid != me && !Path::new("/proc").join(pid.to_string()).exists() {
            let _ = fs::remove_file(e.path());
        }
    }
}

/// A fresh temporary sibling name for `path` ([`temp_name`], in the same folder).
fn temp_sibling(path: &Path) -> Result<PathBuf, IoError> {
    if path.file_name().is_none() {
        return Err(IoError::write(path, "not a file name"));
    }
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = temp_name(std::process::id(), n);
    Ok(match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(tmp),
        _ => PathBuf::from(tmp),
    })
}

/// Renames the temporary `tmp` to `target` and takes it off the live list; with `commit`,
/// records `target` as renamed by an unfinished commit.
fn rename_live(tmp: &Path, target: &Path, commit: bool) -> std::io::Result<()> {
    let mut g = live();
    let r = fs::rename(tmp, target);
    g.temps.retain(|p| p != tmp);
    if r.is_ok() && commit {
        g.renamed.push(target.to_path_buf());
    } else if r.is_err() {
        let _ = fs::remove_file(tmp);
    }
    r
}

/// Removes the temporary `tmp` and takes it off the live list.
fn drop_temp(tmp: &Path) {
    let mut g = live();
    let _ = fs::remove_file(tmp);
    g.temps.retain(|p| p != tmp);
}

fn io_msg(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "folder does not exist".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        _ => one_line(&e.to_string()),
    }
}

/// Writes `bytes` to a new temporary sibling of `path` and syncs it; returns the temporary
/// path. Nothing is left behind on failure.
fn write_temp(path: &Path, bytes: &[u8]) -> Result<PathBuf, IoError> {
    if path.is_dir() {
        return Err(IoError::write(path, "is a directory"));
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !parent.is_dir() {
            return Err(IoError::write(
                path,
                format!("folder {} does not exist", parent.display()),
            ));
        }
    }
    sweep(path.parent().unwrap_or(Path::new("")));
    let tmp = temp_sibling(path)?;
    live().temps.push(tmp.clone());
    let result = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        });
    match result {
        Ok(()) => Ok(tmp),
        Err(e) => {
            drop_temp(&tmp);
            Err(IoError::write(path, io_msg(&e)))
        }
    }
}

/// See [`super::write_atomic`].
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    super::check_not_input(path)?;
    let mut created = Vec::new();
    let result = path
        .parent()
        .map_or(Ok(()), |p| create_dirs(p, &mut created))
        .and_then(|()| write_temp(path, bytes))
        .and_then(|tmp| {
            rename_live(&tmp, path, false).map_err(|e| IoError::write(path, io_msg(&e)))
        });
    if result.is_err() {
        for d in created.iter().rev() {
            let _ = fs::remove_dir(d);
        }
    }
    result
}

/// The outputs of one command for one folder, gathered in memory and committed together.
///
/// `commit` creates the folder if needed, writes every file atomically, and on any failure
/// removes what it wrote (and the folder if it created it), so a failed run leaves nothing.
///
/// Adding a file under a path already in the set replaces the earlier content (the order of
/// first insertion is kept). Relative paths may name sub-folders (`svg/fit.svg`); absolute
/// paths and `..` are rejected at commit.
#[derive(Debug, Default, Clone)]
pub struct OutputSet {
    files: Vec<(PathBuf, Vec<u8>)>,
    /// File families `(prefix, suffix)` this set owns in its folder (see [`Self::own_family`]).
    families: Vec<(String, String)>,
    /// Single files this set owns in its folder (see [`Self::own_file`]).
    owned: Vec<String>,
}

impl OutputSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds a file at `relative` (to the folder given to [`OutputSet::commit`]).
    pub fn add(&mut self, relative: impl Into<PathBuf>, bytes: impl Into<Vec<u8>>) {
        let relative = relative.into();
        let bytes = bytes.into();
        match self.files.iter_mut().find(|(p, _)| *p == relative) {
            Some(slot) => slot.1 = bytes,
            None => self.files.push((relative, bytes)),
        }
    }
    /// Adds a text file.
    pub fn add_text(&mut self, relative: impl Into<PathBuf>, text: impl Into<String>) {
        self.add(relative, text.into().into_bytes());
    }
    /// Adds a pretty-printed JSON file.
    pub fn add_json<T: serde::Serialize>(
        &mut self,
        relative: impl Into<PathBuf>,
        value: &T,
    ) -> Result<(), IoError> {
        let relative = relative.into();
        let text = serde_json::to_string_pretty(value).map_err(|e| IoError::Write {
            path: relative.clone(),
            msg: one_line(&e.to_string()),
        })?;
        self.add_text(relative, text + "\n");
        Ok(())
    }
    /// Adds a table encoded as CSV or Parquet by `relative`'s extension.
    pub fn add_table(
        &mut self,
        relative: impl Into<PathBuf>,
        columns: &[(&str, &[f64])],
    ) -> Result<(), IoError> {
        let relative = relative.into();
        let bytes = encode_table(&relative, columns)?;
        self.add(relative, bytes);
        Ok(())
    }
    /// [`OutputSet::add_table`] with text columns too ([`super::encode_cells`]).
    pub fn add_cells(
        &mut self,
        relative: impl Into<PathBuf>,
        columns: &[(&str, super::Cells<'_>)],
    ) -> Result<(), IoError> {
        let relative = relative.into();
        let bytes = super::encode_cells(&relative, columns)?;
        self.add(relative, bytes);
        Ok(())
    }
    /// Moves every file of `other` into this set under the sub-folder `prefix` (empty: none).
    pub fn merge(&mut self, prefix: impl AsRef<Path>, other: OutputSet) {
        for (p, b) in other.files {
            self.add(prefix.as_ref().join(p), b);
        }
    }
    /// Declares that the files named `<prefix>…<suffix>` directly in the output folder are
    /// this set's (numbered figures such as `fit_overlay_<e>.svg`): after a successful
    /// commit, any such file that the set did not write — one left by an earlier run with
    /// more experiments — is removed, so the folder never mixes two runs' figures.
    pub fn own_family(&mut self, prefix: impl Into<String>, suffix: impl Into<String>) {
        self.families.push((prefix.into(), suffix.into()));
    }
    /// Declares that the file `name` directly in the output folder is this set's even when
    /// this run does not write it (an optional output, such as `rig`'s
    /// `target_band_limited.csv`): after a successful commit it is removed if the set did not
    /// write it, so the folder never holds an earlier run's optional output.
    pub fn own_file(&mut self, name: impl Into<String>) {
        self.owned.push(name.into());
    }
    /// The relative paths gathered so far.
    pub fn paths(&self) -> impl Iterator<Item = &Path> {
        self.files.iter().map(|(p, _)| p.as_path())
    }
    /// The content gathered for `relative`, if any.
    pub fn get(&self, relative: impl AsRef<Path>) -> Option<&[u8]> {
        self.files
            .iter()
            .find(|(p, _)| p == relative.as_ref())
            .map(|(_, b)| b.as_slice())
    }
    /// Number of files.
    pub fn len(&self) -> usize {
        self.files.len()
    }
    /// True when there are no files.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
    /// Writes everything under `dir` (see the type's documentation).
    ///
    /// Two phases: every file is first written to a temporary sibling and synced; only when
    /// all succeeded are they renamed into place. On failure the temporary files, any file
    /// already renamed, and every folder this call created are removed.
    pub fn commit(self, dir: &Path) -> Result<(), IoError> {
        for (rel, _) in &self.files {
            let bad = rel.as_os_str().is_empty()
                || rel
                    .components()
                    .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir));
            if bad {
                return Err(IoError::write(
                    &dir.join(rel),
                    "output path must be relative, inside the output folder",
                ));
            }
            super::check_not_input(&dir.join(rel))?;
        }
        let mut created: Vec<PathBuf> = Vec::new();
        let result = self.commit_inner(dir, &mut created);
        if result.is_err() {
            // Deepest first; remove_dir only succeeds on folders left empty.
            for d in created.iter().rev() {
                let _ = fs::remove_dir(d);
            }
        }
        result?;
        self.remove_stale(dir)
    }

    /// Removes the files of the set's families and its owned files that it did not write
    /// (see [`Self::own_family`], [`Self::own_file`]).
    fn remove_stale(&self, dir: &Path) -> Result<(), IoError> {
        if self.families.is_empty() && self.owned.is_empty() {
            return Ok(());
        }
        let entries = fs::read_dir(dir).map_err(|e| IoError::write(dir, io_msg(&e)))?;
        for entry in entries.flatten() {
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            let owned = self.owned.iter().any(|o| o == name)
                || self.families.iter().any(|(p, s)| {
                    name.len() > p.len() + s.len()
                        && name.starts_with(p.as_str())
                        && name.ends_with(s.as_str())
                });
            let written = self.files.iter().any(|(rel, _)| rel.as_os_str() == name);
            if owned && !written && entry.path().is_file() {
                fs::remove_file(entry.path())
                    .map_err(|e| IoError::write(&entry.path(), io_msg(&e)))?;
            }
        }
        Ok(())
    }

    fn commit_inner(&self, dir: &Path, created: &mut Vec<PathBuf>) -> Result<(), IoError> {
        create_dirs(dir, created)?;
        let mut temps: Vec<(PathBuf, PathBuf)> = Vec::with_capacity(self.files.len());
        let cleanup = |temps: &[(PathBuf, PathBuf)]| {
            for (tmp, _) in temps {
                drop_temp(tmp);
            }
        };
        for (rel, bytes) in &self.files {
            let target = dir.join(rel);
            let staged = target
                .parent()
                .map_or(Ok(()), |p| create_dirs(p, created))
                .and_then(|()| write_temp(&target, bytes));
            match staged {
                Ok(tmp) => temps.push((tmp, target)),
                Err(e) => {
                    cleanup(&temps);
                    return Err(e);
                }
            }
        }
        let finished = |temps: &[(PathBuf, PathBuf)]| {
            live()
                .renamed
                .retain(|p| !temps.iter().any(|(_, t)| t == p));
        };
        for (i, (tmp, target)) in temps.iter().enumerate() {
            if let Err(e) = rename_live(tmp, target, true) {
                for (_, done) in temps.iter().take(i) {
                    let _ = fs::remove_file(done);
                }
                finished(&temps);
                cleanup(temps.get(i + 1..).unwrap_or_default());
                return Err(IoError::write(target, io_msg(&e)));
            }
        }
        finished(&temps);
        Ok(())
    }
}

/// Creates `dir` and any missing ancestors, recording each folder it created (outermost
/// first).
fn create_dirs(dir: &Path, created: &mut Vec<PathBuf>) -> Result<(), IoError> {
    if dir.as_os_str().is_empty() || dir.is_dir() {
        return Ok(());
    }
    if dir.exists() {
        return Err(IoError::write(dir, "exists and is not a folder"));
    }
    if let Some(parent) = dir.parent() {
        create_dirs(parent, created)?;
    }
    match fs::create_dir(dir) {
        Ok(()) => {
            created.push(dir.to_path_buf());
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && dir.is_dir() => Ok(()),
        Err(e) => Err(IoError::write(dir, io_msg(&e))),
    }
}
