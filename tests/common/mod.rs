//! Helpers for the end-to-end tests: a scratch copy of the project's config
//! and raw data, and the built `pipeline` binary run inside it.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub struct Project {
    pub dir: tempfile::TempDir,
}

pub struct Run {
    pub status: i32,
    pub stdout: String,
    pub stderr: String,
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// The Python of the field's readers (pyuff, pyarrow): `FIELD_PYTHON`,
/// as `scripts/test` sets it, or where `scripts/test` makes it.
pub fn field_python() -> PathBuf {
    let path = std::env::var_os("FIELD_PYTHON").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("target/field_readers/bin/python"),
        PathBuf::from,
    );
    assert!(
        path.exists(),
        "{}: the field readers' Python is needed for this test; scripts/test installs it",
        path.display()
    );
    path
}

/// What `script` (under `tests/`) prints as JSON when the field readers'
/// Python runs it on `files`.
pub fn run_field_reader(
    script: &str,
    files: &[PathBuf],
) -> serde_json::Map<String, serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(script);
    let out = Command::new(field_python())
        .arg(&script)
        .args(files)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} failed:\n{}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    match serde_json::from_slice(&out.stdout).unwrap() {
        serde_json::Value::Object(m) => m,
        v => panic!("not a map of files: {v}"),
    }
}

impl Project {
    /// A scratch project with the shipped config and raw data.
    pub fn new() -> Project {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = tempfile::tempdir().unwrap();
        copy_tree(&root.join("configs"), &dir.path().join("configs"));
        copy_tree(&root.join("raw_data"), &dir.path().join("raw_data"));
        Project { dir }
    }

    pub fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    pub fn read(&self, rel: &str) -> String {
        std::fs::read_to_string(self.path(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
    }

    pub fn read_bytes(&self, rel: &str) -> Vec<u8> {
        std::fs::read(self.path(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
    }

    pub fn write(&self, rel: &str, text: &str) {
        let p = self.path(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    /// A stage's manifest, as JSON.
    pub fn manifest(&self, stage: &str) -> serde_json::Value {
        let text = self.read(&format!("results/.cache/manifests/{stage}.json"));
        serde_json::from_str(&text).unwrap()
    }

    /// The path of the cache object with `hash`.
    pub fn object(&self, hash: &str) -> PathBuf {
        self.path(&format!(
            "results/.cache/objects/{}/{}",
            &hash[..2],
            &hash[2..]
        ))
    }

    /// Makes a cache object (and so every published copy linked to it)
    /// writable again, as a user forcing an edit would (`chmod u+w`): the
    /// store leaves objects read-only, which root, but no one else, may
    /// ignore.
    pub fn make_writable(&self, path: &std::path::Path) {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o644)).unwrap();
    }

    /// The default config with `from` replaced by `to` (which must occur).
    pub fn edit_config(&self, from: &str, to: &str) {
        let text = self.read("configs/default.toml");
        assert!(text.contains(from), "config has no {from:?}");
        self.write("configs/default.toml", &text.replacen(from, to, 1));
    }

    pub fn command(&self, args: &[&str]) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_pipeline"));
        c.current_dir(self.dir.path()).args(args);
        c
    }

    pub fn run(&self, args: &[&str]) -> Run {
        let Output {
            status,
            stdout,
            stderr,
        } = self.command(args).output().unwrap();
        Run {
            status: status.code().unwrap_or(-1),
            stdout: String::from_utf8(stdout).unwrap(),
            stderr: String::from_utf8(stderr).unwrap(),
        }
    }

    /// Copies the project's file `from` to `to` (both relative to it).
    pub fn copy(&self, from: &str, to: &str) {
        std::fs::copy(self.path(from), self.path(to)).unwrap_or_else(|e| panic!("{from}: {e}"));
    }

    /// Each command run in turn, as a user saw it (`$ pipeline …` and
    /// its transcript), for one snapshot.
    pub fn transcripts<S: AsRef<str>>(&self, commands: &[Vec<S>]) -> String {
        let runs: Vec<String> = commands
            .iter()
            .map(|args| {
                let args: Vec<&str> = args.iter().map(AsRef::as_ref).collect();
                format!(
                    "$ pipeline {}\n{}",
                    args.join(" "),
                    self.run(&args).transcript()
                )
            })
            .collect();
        runs.join("\n")
    }

    /// Runs and insists on success.
    pub fn ok(&self, args: &[&str]) -> String {
        let r = self.run(args);
        assert_eq!(
            r.status, 0,
            "pipeline {args:?} failed:\n{}{}",
            r.stdout, r.stderr
        );
        r.stdout
    }
}

/// Stage lines of a run, as (stage, "fresh" | "computed").
/// Whether `out` has a line of `stage` followed, past the column's
/// padding (the longest stage name's, which a test should not know), by
/// `rest`.
pub fn has_line(out: &str, stage: &str, rest: &str) -> bool {
    out.lines().any(|l| {
        l.strip_prefix(stage)
            .is_some_and(|t| t.starts_with(' ') && t.trim_start().starts_with(rest))
    })
}

pub fn outcomes(stdout: &str) -> Vec<(String, String)> {
    stdout
        .lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            let (stage, what) = (w.next()?, w.next()?);
            matches!(what, "fresh" | "computed").then(|| (stage.to_owned(), what.to_owned()))
        })
        .collect()
}

/// The stages a run computed.
pub fn computed(stdout: &str) -> Vec<String> {
    outcomes(stdout)
        .into_iter()
        .filter(|(_, w)| w == "computed")
        .map(|(s, _)| s)
        .collect()
}

/// Every stage in declaration order: the order `run all` reports them in.
pub fn stages() -> Vec<&'static str> {
    pipeline::STAGES.iter().map(|s| s.name).collect()
}

/// [`stages`] without `skip`, in order.
pub fn stages_except(skip: &[&str]) -> Vec<&'static str> {
    stages().into_iter().filter(|s| !skip.contains(s)).collect()
}

impl Run {
    /// What a user saw, for a snapshot: the exit code, stdout and stderr.
    /// Snapshot it with [`Project::snapshot`], whose filters take out what
    /// varies between runs.
    pub fn transcript(&self) -> String {
        format!(
            "exit: {}\n--- stdout\n{}--- stderr\n{}",
            self.status, self.stdout, self.stderr
        )
    }
}

impl Project {
    /// insta's settings for snapshots of what a user saw here: filters for
    /// the scratch directory and for timings (`computed in 12.3 ms`, `in
    /// 1.20 s`). Assert at the test's own line, so the snapshot is filed
    /// under the test: `p.snapshots().bind(|| insta::assert_snapshot!(…))`.
    pub fn snapshots(&self) -> insta::Settings {
        let mut settings = insta::Settings::clone_current();
        let dir = self.dir.path().display().to_string().replace('.', r"\.");
        settings.add_filter(&dir, "[project]");
        settings.add_filter(r"in +[0-9]+(\.[0-9]+)? (ms|s)\b", "in [time]");
        settings.add_filter(r"about [0-9]+(\.[0-9]+)? (ms|s) left", "about [time] left");
        settings
    }
}

/// The identified modes of a `modal_id` summary against the truth's
/// `modes` in its band: as many, frequencies within 0.1 % and damping
/// ratios within 5 % (the issue's criteria).
pub fn assert_modes_match(
    summary: &serde_json::Value,
    modes: &[stages::dynamics::Mode],
    top_hz: f64,
) {
    let found = summary["modes"].as_array().unwrap();
    let band: Vec<_> = modes
        .iter()
        .filter(|m| m.omega < 2.0 * std::f64::consts::PI * top_hz)
        .collect();
    assert_eq!(found.len(), band.len(), "{summary}");
    for (m, want) in found.iter().zip(band) {
        let f = want.omega / (2.0 * std::f64::consts::PI);
        stages::assert_close!(m["frequency_hz"].as_f64().unwrap(), f, rel = 1e-3, "{f} Hz");
        stages::assert_close!(
            m["damping_ratio"].as_f64().unwrap(),
            want.zeta,
            rel = 0.05,
            "{f} Hz"
        );
    }
}
