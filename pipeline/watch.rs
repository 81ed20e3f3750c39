//! `pipeline watch`: the pipeline following the bench. Whenever the config
//! or a file under the raw data changes, what is stale runs; the report is
//! served on a local port and reloads itself after each run
//! ([`crate::serve`]).
//!
//! Changes are found by polling the files' lengths and modification times
//! (no platform's notification API, which misses network file systems and
//! some editors' renames), and a change is taken once the files have kept
//! still for the settling time: a measurement still being written is
//! waited for. A change arriving while a run is on stops it between stages
//! ([`crate::engine::RunOptions::stop`]): the stages running finish and
//! keep their results (each publishes whole or not at all), no other
//! starts, the summary and the report stay as they were, and the run is
//! started again on the new files. Ctrl-C stops the same way and ends the
//! command (a second Ctrl-C ends it at once).
//!
//! After each run it prints the stages it computed and the numbers of
//! `results/summary.json` that changed.

use crate::config::LoadedConfig;
use crate::engine::{Engine, Outcome, RunOptions};
use crate::error::{Error, Result};
use crate::serve::Runs;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

/// How `watch` polls and serves.
#[derive(Debug, Clone)]
pub struct WatchOptions {
    /// The local port of the report (0: a free one, printed).
    pub port: u16,
    /// How often the files are looked at.
    pub poll: Duration,
    /// How long the files must keep still before a change is taken.
    pub settle: Duration,
}

/// Where `watch` reads and writes: the CLI's config, raw data and results.
pub struct Study<'a> {
    pub config: &'a Path,
    pub raw: &'a Path,
    pub results: &'a Path,
}

/// At most this many changed numbers are printed after a run; the rest
/// are counted.
const SHOWN: usize = 12;

/// Watches `study` until Ctrl-C, writing what it does to `out`.
pub fn watch(study: &Study<'_>, opts: &WatchOptions, out: &mut dyn Write) -> Result<()> {
    let quit = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while stopping ends the process at once.
        signal_hook::flag::register_conditional_shutdown(signal, 1, Arc::clone(&quit))
            .and_then(|_| signal_hook::flag::register(signal, Arc::clone(&quit)))
            .map_err(|e| Error::io("the terminal", "catch Ctrl-C from", e))?;
    }
    let runs = Arc::new(Runs::default());
    let address = crate::serve::start(opts.port, study.results.join("report"), Arc::clone(&runs))?;
    say(
        out,
        &format!(
            "serving the report on http://{address}/ ; watching {} and {} (Ctrl-C stops)",
            study.config.display(),
            study.raw.display()
        ),
    )?;
    let mut files = Files::now(study);
    loop {
        match run_while_watching(study, opts, &quit, &mut files, out)? {
            Ended::Ran => runs.finished(),
            Ended::Changed => {
                say(
                    out,
                    "a change arrived mid-run: stopped between stages; restarting",
                )?;
                if !files.settle(study, opts, &quit) {
                    break;
                }
                say(out, &format!("changed: {}", files.changed.join(", ")))?;
                continue;
            }
            Ended::Failed => {}
            Ended::Quit => break,
        }
        if !files.wait_for_change(study, opts, &quit) {
            break;
        }
        say(out, &format!("changed: {}", files.changed.join(", ")))?;
    }
    say(
        out,
        "stopped; nothing half-written (each stage publishes whole or not at all)",
    )
}

/// How a run under watch ended.
enum Ended {
    Ran,
    /// Stopped by a change to the files.
    Changed,
    /// The config or a stage failed (said); the next change runs again.
    Failed,
    /// Stopped by Ctrl-C.
    Quit,
}

/// One run, in a thread, while the files are polled: a change or Ctrl-C
/// stops it between stages.
fn run_while_watching(
    study: &Study<'_>,
    opts: &WatchOptions,
    quit: &Arc<AtomicBool>,
    files: &mut Files,
    out: &mut dyn Write,
) -> Result<Ended> {
    say(out, "running what is stale …")?;
    let before = summary_numbers(study.results);
    let stop = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let (result, changed) = std::thread::scope(|s| {
        let run = s.spawn(|| run_once(study, &stop));
        let (mut changed, mut looked) = (false, Instant::now());
        // The run's end is looked for often, the files every poll (a walk
        // of the raw data).
        while !run.is_finished() {
            std::thread::sleep(opts.poll.min(Duration::from_millis(20)));
            if !changed && looked.elapsed() >= opts.poll {
                looked = Instant::now();
                if files.moved(study) {
                    changed = true;
                    stop.store(true, Ordering::SeqCst);
                }
            }
            if quit.load(Ordering::SeqCst) {
                stop.store(true, Ordering::SeqCst);
            }
        }
        let result = run
            .join()
            .unwrap_or_else(|_| Err(Error::Declaration("a stage panicked under watch".into())));
        (result, changed)
    });
    match result {
        Ok(computed) => {
            let seconds = started.elapsed().as_secs_f64();
            report_run(
                out,
                &computed,
                seconds,
                &before,
                &summary_numbers(study.results),
            )?;
            Ok(Ended::Ran)
        }
        Err(_) if quit.load(Ordering::SeqCst) => Ok(Ended::Quit),
        Err(Error::Stopped { .. }) if changed => Ok(Ended::Changed),
        // A config or lab file read while it was being written: the run
        // failed on files that have moved since, so it starts again on
        // them instead of reporting what a half-written file said.
        Err(_) if changed || files.moved(study) => Ok(Ended::Changed),
        Err(e) => {
            say(out, &format!("error: {e}"))?;
            Ok(Ended::Failed)
        }
    }
}

/// Every stale stage of the study, stopped by `stop`: the names of those
/// computed, with their seconds and warnings.
fn run_once(study: &Study<'_>, stop: &Arc<AtomicBool>) -> Result<Vec<Computed>> {
    let config = LoadedConfig::load(study.config)?;
    let engine = Engine::new(crate::STAGES, &config, study.raw, study.results)?;
    let opts = RunOptions {
        stop: Some(Arc::clone(stop)),
        ..RunOptions::default()
    };
    let reports = engine.run(&opts, &|_| {})?;
    Ok(reports
        .iter()
        .filter_map(|r| match &r.outcome {
            Outcome::Computed { seconds, .. } => Some(Computed {
                stage: r.stage,
                seconds: *seconds,
                warnings: r.warnings().len(),
            }),
            Outcome::Fresh { .. } => None,
        })
        .collect())
}

struct Computed {
    stage: &'static str,
    seconds: f64,
    warnings: usize,
}

/// What a finished run did: the stages computed, then the summary's
/// numbers that moved.
fn report_run(
    out: &mut dyn Write,
    computed: &[Computed],
    seconds: f64,
    before: &[(String, f64)],
    after: &[(String, f64)],
) -> Result<()> {
    let time = crate::progress::format_seconds(seconds);
    if computed.is_empty() {
        return say(out, &format!("ran in {time}: every stage was fresh"));
    }
    let stages: Vec<String> = computed
        .iter()
        .map(|c| {
            let warned = if c.warnings > 0 { ", warned" } else { "" };
            format!(
                "{} ({}{warned})",
                c.stage,
                crate::progress::format_seconds(c.seconds)
            )
        })
        .collect();
    say(out, &format!("ran in {time}: {}", stages.join(", ")))?;
    // The first run has nothing to compare with.
    let moved = if before.is_empty() {
        Vec::new()
    } else {
        changed_numbers(before, after)
    };
    for line in moved.iter().take(SHOWN) {
        say(out, &format!("  {line}"))?;
    }
    if moved.len() > SHOWN {
        say(
            out,
            &format!(
                "  … and {} more (results/summary.json)",
                moved.len() - SHOWN
            ),
        )?;
    }
    say(out, "the report is up to date; open pages reload")
}

/// `key: old → new` for each number that moved, came or went, in the
/// summary's order.
fn changed_numbers(before: &[(String, f64)], after: &[(String, f64)]) -> Vec<String> {
    let show = |v: Option<&f64>| v.map_or("none".to_owned(), |v| format!("{v:.6}"));
    let (old, new): (BTreeMap<_, _>, BTreeMap<_, _>) = (
        before.iter().map(|(k, v)| (k, v)).collect(),
        after.iter().map(|(k, v)| (k, v)).collect(),
    );
    let came_or_moved = after.iter().map(|(k, _)| k);
    let went = before
        .iter()
        .map(|(k, _)| k)
        .filter(|k| !new.contains_key(k));
    came_or_moved
        .chain(went)
        .filter(|k| old.get(k) != new.get(k))
        .map(|k| {
            format!(
                "{k}: {} → {}",
                show(old.get(k).copied()),
                show(new.get(k).copied())
            )
        })
        .collect()
}

/// Every number of `results/summary.json` with its path (`gains[0].gain`),
/// in the file's order; none when there is none yet.
fn summary_numbers(results: &Path) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    let text = std::fs::read_to_string(results.join("summary.json")).unwrap_or_default();
    if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
        numbers(&v, String::new(), &mut out);
    }
    out
}

/// The numbers of `v` under `path` (serde_json parses at most 128 levels
/// deep, which bounds the recursion).
fn numbers(v: &serde_json::Value, path: String, out: &mut Vec<(String, f64)>) {
    match v {
        serde_json::Value::Number(n) => {
            if let Some(x) = n.as_f64() {
                out.push((path, x));
            }
        }
        serde_json::Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                numbers(item, format!("{path}[{i}]"), out);
            }
        }
        serde_json::Value::Object(map) => {
            for (k, item) in map {
                let key = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                numbers(item, key, out);
            }
        }
        _ => {}
    }
}

/// A line to `out`, flushed (a pipe reads it at once).
fn say(out: &mut dyn Write, line: &str) -> Result<()> {
    writeln!(out, "{line}")
        .and_then(|()| out.flush())
        .map_err(|e| Error::io("standard output", "write to", e))
}

/// The watched files' lengths and modification times, by path.
type Stamps = BTreeMap<PathBuf, (u64, Option<SystemTime>)>;

/// The files as last taken, and what changed then.
struct Files {
    taken: Stamps,
    changed: Vec<String>,
}

impl Files {
    fn now(study: &Study<'_>) -> Files {
        Files {
            taken: stamps(study),
            changed: Vec::new(),
        }
    }

    /// Whether the files differ from those taken (without taking them).
    fn moved(&self, study: &Study<'_>) -> bool {
        stamps(study) != self.taken
    }

    /// Waits for a change and for the files to keep still after it; false
    /// on Ctrl-C.
    fn wait_for_change(
        &mut self,
        study: &Study<'_>,
        opts: &WatchOptions,
        quit: &AtomicBool,
    ) -> bool {
        loop {
            if quit.load(Ordering::SeqCst) {
                return false;
            }
            if self.moved(study) {
                return self.settle(study, opts, quit);
            }
            std::thread::sleep(opts.poll);
        }
    }

    /// Waits until the files have kept still for `opts.settle`, then takes
    /// them, noting what changed; false on Ctrl-C.
    fn settle(&mut self, study: &Study<'_>, opts: &WatchOptions, quit: &AtomicBool) -> bool {
        let mut last = stamps(study);
        let mut still_since = Instant::now();
        while still_since.elapsed() < opts.settle {
            if quit.load(Ordering::SeqCst) {
                return false;
            }
            std::thread::sleep(opts.poll.min(opts.settle));
            let now = stamps(study);
            if now != last {
                (last, still_since) = (now, Instant::now());
            }
        }
        self.changed = differences(&self.taken, &last);
        self.taken = last;
        true
    }
}

/// The paths whose stamps differ, each with what happened to it.
fn differences(old: &Stamps, new: &Stamps) -> Vec<String> {
    let mut out = Vec::new();
    for (path, stamp) in new {
        match old.get(path) {
            None => out.push(format!("{} (new)", path.display())),
            Some(s) if s != stamp => out.push(path.display().to_string()),
            _ => {}
        }
    }
    out.extend(
        old.keys()
            .filter(|p| !new.contains_key(*p))
            .map(|p| format!("{} (removed)", p.display())),
    );
    out
}

/// The config's stamp and every file's under the raw data (the bounded
/// walk of [`crate::lab_files::walk`]), by the path as the user gave it.
fn stamps(study: &Study<'_>) -> Stamps {
    let stamp = |m: &std::fs::Metadata| (m.len(), m.modified().ok());
    let mut out = Stamps::new();
    if let Ok(m) = std::fs::metadata(study.config) {
        out.insert(study.config.to_owned(), stamp(&m));
    }
    if let Ok(root) = study.raw.canonicalize() {
        crate::lab_files::walk(&root, |path, meta| {
            let shown = study.raw.join(crate::lab_files::relative(&root, path));
            out.insert(shown, stamp(meta));
        });
    }
    out
}
