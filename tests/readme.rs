//! Every `roadsim …` command of README.md runs and succeeds, in README order, as a user would
//! type it in the repository root: a scratch folder holds links to `fixtures/` and `tests/`
//! and a copy of `study.toml`, so that the outputs (`reports/…`, `/tmp/…`, mapped into the
//! scratch folder) never touch the repository. Words are split like a POSIX shell does for
//! these lines (quotes, `\` continuations, `#` comments), and unquoted globs are expanded.
//! Lines that need a shell or a scheduler (`$VAR`, `sbatch`) and the two `cargo` set-up
//! commands (which CI itself runs) are not run here.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

/// A word of a command line and whether any part of it was quoted (no glob expansion).
struct Word {
    text: String,
    quoted: bool,
}

/// Splits a command line into words (single and double quotes, `#` comments).
fn words(line: &str) -> Vec<Word> {
    let mut out = Vec::new();
    let mut cur: Option<Word> = None;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '#' if cur.is_none() => break,
            c if c.is_whitespace() => {
                if let Some(w) = cur.take() {
                    out.push(w);
                }
            }
            '"' | '\'' => {
                let w = cur.get_or_insert(Word {
                    text: String::new(),
                    quoted: true,
                });
                w.quoted = true;
                for q in chars.by_ref() {
                    if q == c {
                        break;
                    }
                    w.text.push(q);
                }
            }
            c => cur
                .get_or_insert(Word {
                    text: String::new(),
                    quoted: false,
                })
                .text
                .push(c),
        }
    }
    out.extend(cur);
    out
}

/// The command lines of the README's `sh` code blocks, continuations joined.
fn shell_lines(readme: &str) -> Vec<String> {
    let mut lines = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in readme.lines() {
        let t = line.trim();
        if t.starts_with("```") {
            in_sh = t == "```sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        if let Some(head) = t.strip_suffix('\\') {
            pending.push_str(head.trim_end());
            pending.push(' ');
            continue;
        }
        pending.push_str(t);
        lines.push(std::mem::take(&mut pending));
    }
    lines
}

/// Expands an unquoted word with `*` in its file name against the directory it names
/// (sorted, like a shell); a word without matches stays as it is.
fn expand(root: &Path, word: &str) -> Vec<String> {
    let (dir, pat) = match word.rsplit_once('/') {
        Some((d, p)) => (d, p),
        None => ("", word),
    };
    if !pat.contains('*') || dir.contains('*') {
        return vec![word.to_string()];
    }
    let parts: Vec<&str> = pat.split('*').collect();
    let matches = |name: &str| {
        let (first, last) = (parts[0], parts[parts.len() - 1]);
        if !name.starts_with(first)
            || !name.ends_with(last)
            || name.len() < first.len() + last.len()
        {
            return false;
        }
        let mut rest = &name[first.len()..name.len() - last.len()];
        for p in &parts[1..parts.len() - 1] {
            match rest.find(p) {
                Some(i) => rest = &rest[i + p.len()..],
                None => return false,
            }
        }
        true
    };
    let mut found: Vec<String> = std::fs::read_dir(root.join(dir))
        .map(|rd| {
            rd.filter_map(Result::ok)
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| matches(n))
                .map(|n| {
                    if dir.is_empty() {
                        n
                    } else {
                        format!("{dir}/{n}")
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    if found.is_empty() {
        vec![word.to_string()]
    } else {
        found
    }
}

#[cfg(unix)]
fn link(target: &Path, at: &Path) {
    std::os::unix::fs::symlink(target, at).expect("symlink");
}

#[cfg(not(unix))]
fn link(target: &Path, at: &Path) {
    // Without symlinks, copy the (small) folders.
    fn copy(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).expect("mkdir");
        for e in std::fs::read_dir(from).expect("read dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                copy(&p, &to.join(e.file_name()));
            } else {
                std::fs::copy(&p, to.join(e.file_name())).expect("copy");
            }
        }
    }
    copy(target, at);
}

#[test]
fn every_readme_command_runs() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(repo.join("README.md")).expect("README.md");
    let dir = tempfile::tempdir().expect("tempdir");
    let root = dir.path();
    link(&repo.join("fixtures"), &root.join("fixtures"));
    link(&repo.join("tests"), &root.join("tests"));
    std::fs::copy(repo.join("study.toml"), root.join("study.toml")).expect("study.toml");

    let mut ran = Vec::new();
    for line in shell_lines(&readme) {
        let w = words(&line);
        let Some(first) = w.first() else { continue };
        if first.text != "roadsim" {
            continue;
        }
        assert!(
            !line.contains('$'),
            "a README roadsim line that needs a shell: {line}"
        );
        let mut args: Vec<String> = Vec::new();
        for word in &w[1..] {
            let text = match word.text.strip_prefix("/tmp/") {
                Some(rest) => root.join("tmp").join(rest).display().to_string(),
                None => word.text.clone(),
            };
            if word.quoted {
                args.push(text);
            } else {
                args.extend(expand(root, &text));
            }
        }
        let out = Command::new(env!("CARGO_BIN_EXE_roadsim"))
            .args(&args)
            .current_dir(root)
            .env_remove("RUST_BACKTRACE")
            .output()
            .expect("run roadsim");
        assert_eq!(
            out.status.code(),
            Some(0),
            "README command failed: {line}\nstderr: {}",
            support::stderr(&out)
        );
        // Every output the command names exists afterwards (a file, a folder, or for
        // `batch-merge` a prefix of PREFIX.csv and PREFIX.parquet).
        if let Some(i) = args.iter().position(|a| a == "--out") {
            let target = root.join(&args[i + 1]);
            let prefix = ["csv", "parquet"]
                .iter()
                .all(|e| target.with_extension(e).is_file());
            assert!(target.exists() || prefix, "{line}: no {}", target.display());
        }
        ran.push(args.first().cloned().unwrap_or_default());
    }
    // The README documents every command of the contract (and the extensions): all ran.
    for cmd in [
        "bode",
        "integrate",
        "psd",
        "shape",
        "noise",
        "simulate",
        "terrain",
        "rig",
        "fit",
        "comfort",
        "sensitivity",
        "optimize",
        "batch",
        "batch-merge",
        "demo",
    ] {
        assert!(
            ran.iter().any(|r| r == cmd),
            "README runs no `roadsim {cmd}`"
        );
    }
}

#[test]
fn shell_words_follow_posix_quoting_and_comments() {
    let w = words(r#"roadsim fit --free "corner.*.damper,body.iyy" --out 'a b' x*.csv  # note"#);
    let t: Vec<(&str, bool)> = w.iter().map(|w| (w.text.as_str(), w.quoted)).collect();
    assert_eq!(
        t,
        vec![
            ("roadsim", false),
            ("fit", false),
            ("--free", false),
            ("corner.*.damper,body.iyy", true),
            ("--out", false),
            ("a b", true),
            ("x*.csv", false),
        ]
    );
    let lines = shell_lines("text\n```sh\na \\\n  b\nc\n```\n```toml\nd\n```\n");
    assert_eq!(lines, vec!["a b".to_string(), "c".to_string()]);
}
