//! `pipeline sweep`: many runs of the pipeline, each with config keys
//! replaced (a grid, Monte Carlo draws or both: [`plan`]), sharing the
//! results directory's content-addressed cache.
//!
//! ```text
//! results/
//!   .cache/                  the one cache: a stage computed for any point (or
//!                            by `pipeline run`) is never computed again
//!   sweeps/<name>/
//!     points/0000017.json    what point 17's run left: its config's hash, and
//!                            each stage's cache key and its summary, or its error
//!     table.parquet, .csv    a row per point: swept values, headline outputs
//!     index.html, figures/   the sweep's report page
//! ```
//!
//! A point is a run of the engine that publishes nothing
//! ([`Engine::for_sweep_point`]), so points share every stage whose inputs
//! they share (changing only `gains.gammas` computes only the stages after
//! `model`) and a rerun computes nothing. Points run on worker threads
//! (each point's stages in parallel inside, as in a run); shards
//! (`--shard I/N`) run disjoint ranges of points in other processes or on
//! other machines over a shared file system, and `--gather` builds the
//! table from the records. The cache's writes are atomic renames of
//! content-determined files, so shards need no lock between them; each
//! holds the cache's shared lock only to keep `clean` out.

mod cluster;
pub mod plan;

use crate::engine::{Engine, Outcome, RunOptions};
use crate::error::{Error, Result};
use crate::run::STAGES;
use crate::store::{Hash, Store};
use plan::Plan;
use serde::{Deserialize, Serialize};
use stages::report::sweep::{self as output, Point, Swept};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

pub use cluster::{ClusterOptions, slurm};

/// One share of a sweep's points, `I/N`: the `I`-th of `N` contiguous
/// ranges (contiguous, so that the points of a shard share what their
/// neighbours in the grid share).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let parsed = s
            .split_once('/')
            .and_then(|(i, n)| Some((i.trim().parse().ok()?, n.trim().parse().ok()?)));
        match parsed {
            Some((index, count)) if index < count && count <= plan::MAX_POINTS => {
                Ok(Shard { index, count })
            }
            _ => Err(format!(
                "expected I/N with 0 ≤ I < N ≤ {}, such as 0/4, found {s:?}",
                plan::MAX_POINTS
            )),
        }
    }
}

impl Shard {
    /// The points of this share, of `len`.
    pub fn points(self, len: usize) -> std::ops::Range<usize> {
        let at = |k: usize| (len as u128 * k as u128 / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }
}

/// What a point's run left, in `points/<index>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Record {
    index: usize,
    /// BLAKE3 of the point's canonical config: a record left by a sweep
    /// file since edited is not this point's.
    config: Hash,
    #[serde(flatten)]
    outcome: RecordOutcome,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "snake_case")]
enum RecordOutcome {
    Done {
        /// Each stage's cache key (what `clean` keeps).
        keys: BTreeMap<String, Hash>,
        /// The object holding the point's `summary.json`.
        summary: Hash,
        warnings: usize,
    },
    Failed {
        error: String,
    },
}

/// How a sweep's run went.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Tally {
    pub points: usize,
    /// Points that computed at least one stage.
    pub computed: usize,
    /// Points every stage of which was in the cache.
    pub cached: usize,
    /// (index, error) of the points whose run stopped.
    pub failed: Vec<(usize, String)>,
}

/// A sweep over one results directory.
pub struct Sweep<'p> {
    plan: &'p Plan,
    store: Store,
    raw: PathBuf,
    dir: PathBuf,
    /// The config hash of each point validated when the sweep was opened.
    hashes: BTreeMap<usize, Hash>,
}

impl<'p> Sweep<'p> {
    /// Opens the sweep `plan` over `results`, validating the points of
    /// `checked` first (those it will run): an invalid point (by index and
    /// key) stops it before anything runs. A shard checks its own share,
    /// `--slurm` none (each shard checks its share before it runs a point),
    /// and `--gather` each point as it reads its record.
    pub fn open(
        plan: &'p Plan,
        raw: &Path,
        results: &Path,
        checked: std::ops::Range<usize>,
    ) -> Result<Sweep<'p>> {
        crate::engine::check_apart(raw, results).map_err(|message| Error::Input {
            path: results.to_owned(),
            message,
        })?;
        for s in &plan.stages {
            if s != "all" && !STAGES.iter().any(|d| d.name == *s) {
                return Err(Error::UnknownStage {
                    name: s.clone(),
                    known: STAGES.iter().map(|d| d.name).collect(),
                });
            }
        }
        let hashes = checked
            .map(|i| plan.config(i).map(|c| (i, c.hash())))
            .collect::<Result<BTreeMap<_, _>>>()?;
        let sweep = Sweep {
            plan,
            store: Store::open(results)?,
            raw: raw.to_owned(),
            dir: results.join("sweeps").join(&plan.name),
            hashes,
        };
        sweep.claim_directory()?;
        Ok(sweep)
    }

    /// Marks `sweeps/<name>/` as this sweep file's, refusing one that
    /// another file of the same name holds: the two would overwrite each
    /// other's table and report.
    fn claim_directory(&self) -> Result<()> {
        let marker = self.dir.join("sweep.json");
        // Resolved, links and `..` included: `configs/sweeps/../sweeps/a.toml`
        // is `configs/sweeps/a.toml`.
        let file = crate::engine::resolve(&self.plan.file)
            .map_err(|e| Error::io(&self.plan.file, "resolve", e))?;
        let ours = serde_json::json!({ "file": file });
        let theirs = match std::fs::read(&marker) {
            Ok(bytes) => serde_json::from_slice::<serde_json::Value>(&bytes).unwrap_or_default(),
            Err(_) => return self.store.write(&marker, ours.to_string().as_bytes()),
        };
        // A marker written before paths were resolved holds the absolute,
        // unresolved path: resolved now, it is compared alike.
        let theirs_file = theirs["file"].as_str().map(Path::new);
        let same = theirs_file
            .and_then(|f| crate::engine::resolve(f).ok())
            .is_some_and(|f| f == file);
        if same {
            return Ok(());
        }
        Err(Error::Input {
            path: self.plan.file.clone(),
            message: format!(
                "{} holds the sweep of {}, another file of the same name: rename one of them \
                 (the directory is named after the file), or remove the directory",
                self.dir.display(),
                theirs_file.map_or("an unreadable marker".into(), |f| f.display().to_string())
            ),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn record_path(&self, i: usize) -> PathBuf {
        self.dir.join("points").join(format!("{i:07}.json"))
    }

    /// What each point runs: the sweep file's stages, or every stage but
    /// the per-point report (the sweep has its own).
    fn targets(&self) -> Vec<String> {
        if self.plan.stages.is_empty() {
            let each = STAGES.iter().map(|s| s.name.to_owned());
            each.filter(|s| s != "report").collect()
        } else {
            self.plan.stages.clone()
        }
    }

    /// Runs point `i` and records it; the point's failure is its record,
    /// an error here is the cache's or the record's.
    fn run_point(&self, i: usize, targets: &[String]) -> Result<(Record, bool)> {
        let config = self.plan.config(i)?;
        // A point draws figures only for a report of its own.
        let figures = targets.iter().any(|t| t == "report" || t == "all");
        let engine =
            Engine::for_sweep_point(STAGES, &config, &self.raw, self.store.clone(), figures)?;
        let opts = RunOptions {
            targets: targets.to_vec(),
            ..RunOptions::default()
        };
        let (outcome, computed) = match engine.run(&opts, &|_| {}) {
            Ok(reports) => {
                let computed = reports
                    .iter()
                    .any(|r| matches!(r.outcome, Outcome::Computed { .. }));
                let summary = engine.summary_of(reports.iter().map(|r| &*r.manifest));
                let mut bytes = serde_json::to_vec_pretty(&summary).expect("JSON serialises");
                bytes.push(b'\n');
                let keys = reports
                    .iter()
                    .map(|r| (r.stage.to_owned(), r.manifest.key.clone()))
                    .collect();
                let warnings = reports.iter().map(|r| r.warnings().len()).sum();
                let summary = self.store.put(&bytes)?;
                let done = RecordOutcome::Done {
                    keys,
                    summary,
                    warnings,
                };
                (done, computed)
            }
            Err(e) => (
                RecordOutcome::Failed {
                    error: e.to_string(),
                },
                true,
            ),
        };
        let record = Record {
            index: i,
            config: config.hash(),
            outcome,
        };
        let bytes = serde_json::to_vec_pretty(&record).expect("records serialise");
        self.store.write(&self.record_path(i), &bytes)?;
        Ok((record, computed))
    }

    /// Runs the points of `range` on `jobs` worker threads, `progress`
    /// told of each as it finishes. A failed point does not stop the
    /// others; a cache that cannot be written does.
    pub fn run(
        &self,
        range: std::ops::Range<usize>,
        jobs: usize,
        progress: &(dyn Fn(&Tally, usize) + Sync),
    ) -> Result<Tally> {
        let _lock = self.store.lock_cache(|dir| {
            eprintln!(
                "`pipeline clean` is using {}; waiting for it to finish",
                dir.display()
            );
        })?;
        let targets = self.targets();
        let next = AtomicUsize::new(range.start);
        let tally = Mutex::new(Tally::default());
        let errors = Mutex::new(Vec::new());
        let total = range.len();
        std::thread::scope(|scope| {
            for _ in 0..jobs.clamp(1, total.max(1)) {
                scope.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= range.end || !errors.lock().expect("no panics").is_empty() {
                            break;
                        }
                        match self.run_point(i, &targets) {
                            Ok((record, computed)) => {
                                let mut t = tally.lock().expect("no panics");
                                t.points += 1;
                                match record.outcome {
                                    RecordOutcome::Failed { error } => t.failed.push((i, error)),
                                    RecordOutcome::Done { .. } if computed => t.computed += 1,
                                    RecordOutcome::Done { .. } => t.cached += 1,
                                }
                                progress(&t, total);
                            }
                            Err(e) => errors.lock().expect("no panics").push(e),
                        }
                    }
                });
            }
        });
        self.store.save_fingerprints()?;
        if let Some(e) = errors.into_inner().expect("no panics").into_iter().next() {
            return Err(e);
        }
        let mut tally = tally.into_inner().expect("no panics");
        tally.failed.sort();
        Ok(tally)
    }

    /// Point `i`'s config hash: from the opening's validation, or built now.
    fn hash(&self, i: usize) -> Result<Hash> {
        match self.hashes.get(&i) {
            Some(h) => Ok(h.clone()),
            None => self.plan.config(i).map(|c| c.hash()),
        }
    }

    /// Point `i`'s record, if it is this plan's point.
    fn record(&self, i: usize) -> Result<Option<Record>> {
        let Ok(bytes) = std::fs::read(self.record_path(i)) else {
            return Ok(None);
        };
        let Ok(r) = serde_json::from_slice::<Record>(&bytes) else {
            return Ok(None);
        };
        Ok((r.index == i && r.config == self.hash(i)?).then_some(r))
    }

    /// The table and report from every point's record and summary, once
    /// all are there; else an error naming the points missing.
    pub fn gather(&self) -> Result<Gathered> {
        use rayon::prelude::*;
        // Each point's config is built to match its record: in parallel,
        // as it is most of a large gather's time.
        let found: Vec<Option<Point>> = (0..self.plan.len())
            .into_par_iter()
            .map(|i| Ok(self.record(i)?.and_then(|r| self.point(&r))))
            .collect::<Result<_>>()?;
        let mut points = Vec::with_capacity(found.len());
        let mut missing = Vec::new();
        for (i, p) in found.into_iter().enumerate() {
            match p {
                Some(p) => points.push(p),
                None => missing.push(i),
            }
        }
        if !missing.is_empty() {
            return Err(Error::Input {
                path: self.dir.join("points"),
                message: format!(
                    "{} of {} points have no record of this sweep file's run: {}; run the \
                     shards that hold them (`--shard I/N`), or the sweep without `--gather`",
                    missing.len(),
                    self.plan.len(),
                    ranges(&missing)
                ),
            });
        }
        self.write_outputs(&points)?;
        let failed = points.iter().filter(|p| p.outcome.is_err()).count();
        Ok(Gathered {
            points: points.len(),
            failed,
        })
    }

    /// A record as the table's point: the swept values, and the headline
    /// of its summary (none if the summary left the cache).
    fn point(&self, r: &Record) -> Option<Point> {
        let values = self
            .plan
            .values(r.index)
            .into_iter()
            .map(|(_, v)| swept(&v));
        let (outcome, warnings) = match &r.outcome {
            RecordOutcome::Failed { error } => (Err(error.clone()), 0),
            RecordOutcome::Done {
                summary, warnings, ..
            } => {
                let bytes = self.store.get(summary).ok()?;
                let summary: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
                (Ok(output::headline(&summary)), *warnings)
            }
        };
        Some(Point {
            index: r.index,
            values: values.collect(),
            outcome,
            warnings,
        })
    }

    fn write_outputs(&self, points: &[Point]) -> Result<()> {
        let keys = self.plan.keys();
        let table = output::table("table", &keys, points);
        let (csv, parquet) =
            crate::artifact::encode_table(&table).map_err(|e| Error::Artifact {
                stage: "sweep",
                message: format!("cannot encode the sweep's table: {e}"),
            })?;
        self.store.write(&self.dir.join("table.csv"), &csv)?;
        self.store
            .write(&self.dir.join("table.parquet"), &parquet)?;
        let input = output::ReportInput {
            name: &self.plan.name,
            sweep_file: &self.plan.file.to_string_lossy(),
            base_file: &self.plan.base_file.to_string_lossy(),
            keys: &keys,
            monte_carlo: self.plan.is_monte_carlo(),
            missing: &[],
            forms: self.plan.figure_forms(),
        };
        let report = output::report(&input, points).map_err(|source| Error::Stage {
            stage: "sweep",
            source,
        })?;
        let figures = self.dir.join("figures");
        // The figures of an earlier gather (other keys) go.
        self.store.fence().remove_dir_all(&figures)?;
        // Every form the figure was drawn in, as a stage publishes it.
        for f in &report.figures {
            let mut forms: Vec<(&str, &[u8])> = vec![("svg", f.svg.as_bytes()), ("png", &f.png)];
            if let Some(print) = &f.print {
                forms.extend([("print.png", &print.png[..]), ("pdf", &print.pdf[..])]);
            }
            for (extension, bytes) in forms {
                self.store
                    .write(&figures.join(format!("{}.{extension}", f.name)), bytes)?;
            }
        }
        self.store
            .write(&self.dir.join("index.html"), report.html.as_bytes())
    }
}

/// What `--gather` built.
#[derive(Debug, Clone, PartialEq)]
pub struct Gathered {
    pub points: usize,
    pub failed: usize,
}

/// A swept value as the table holds it: a number (a list of one number,
/// such as `gains.gammas = [1.0]`, as that number, so it can be plotted),
/// else its TOML text.
fn swept(v: &toml::Value) -> Swept {
    match v {
        toml::Value::Float(x) => Swept::Number(*x),
        toml::Value::Integer(i) => Swept::Number(*i as f64),
        toml::Value::Array(a) if a.len() == 1 && !a[0].is_array() => swept(&a[0]),
        other => Swept::Text(other.to_string()),
    }
}

/// `0–4, 7, 9–12`: sorted indices as runs.
fn ranges(indices: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        while k + 1 < indices.len() && indices[k + 1] == indices[k] + 1 {
            k += 1;
        }
        out.push(if indices[k] == start {
            start.to_string()
        } else {
            format!("{start}–{}", indices[k])
        });
        k += 1;
    }
    out.join(", ")
}

/// The cache keys and objects the sweeps under `results` refer to, for
/// `clean` to keep.
pub fn referenced(results: &Path) -> (BTreeSet<Hash>, BTreeSet<Hash>) {
    let (mut keys, mut objects) = (BTreeSet::new(), BTreeSet::new());
    let sweeps = std::fs::read_dir(results.join("sweeps"))
        .into_iter()
        .flatten();
    for sweep in sweeps.flatten() {
        let points = std::fs::read_dir(sweep.path().join("points"))
            .into_iter()
            .flatten();
        for entry in points.flatten() {
            let Ok(bytes) = std::fs::read(entry.path()) else {
                continue;
            };
            if let Ok(Record {
                outcome:
                    RecordOutcome::Done {
                        keys: k, summary, ..
                    },
                ..
            }) = serde_json::from_slice(&bytes)
            {
                keys.extend(k.into_values());
                objects.insert(summary);
            }
        }
    }
    (keys, objects)
}

/// What `pipeline sweep` was asked to do.
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    pub shard: Option<Shard>,
    pub gather: bool,
    /// Points at once; the machine's cores when `None`.
    pub jobs: Option<usize>,
    pub cluster: Option<ClusterOptions>,
}

/// Progress on stderr: a bar at a terminal, else a line at every tenth of
/// the points and at every failure (so that a log does not depend on
/// timing).
fn progress_reporter(started: Instant) -> impl Fn(&Tally, usize) + Sync {
    // The tenths and failures already reported.
    let shown = Mutex::new((0usize, 0usize));
    move |t: &Tally, total: usize| {
        let tenth = t.points * 10 / total.max(1);
        let mut s = shown.lock().expect("no panics");
        if !crate::progress::live() && tenth <= s.0 && t.failed.len() <= s.1 {
            return;
        }
        *s = (tenth, t.failed.len());
        let elapsed = started.elapsed().as_secs_f64();
        let left = elapsed / t.points as f64 * (total - t.points) as f64;
        crate::progress::warn(&format!(
            "sweep: {}/{total} points ({} computed, {} cached, {} failed), about {} left",
            t.points,
            t.computed,
            t.cached,
            t.failed.len(),
            crate::progress::format_seconds(left)
        ));
    }
}

/// `pipeline sweep`.
pub fn command(
    file: &Path,
    base: &Path,
    raw: &Path,
    results: &Path,
    opts: &SweepOptions,
    out: &mut dyn Write,
) -> Result<()> {
    let io = |e| Error::io("standard output", "write to", e);
    let plan = Plan::load(file, base)?;
    let checked = match (&opts.cluster, opts.shard) {
        _ if opts.gather => 0..0,
        (Some(_), _) => 0..0,
        (None, Some(s)) => s.points(plan.len()),
        (None, None) => 0..plan.len(),
    };
    let sweep = Sweep::open(&plan, raw, results, checked)?;
    if let Some(cluster) = &opts.cluster {
        let paths = cluster::Paths {
            sweep_file: file,
            base,
            raw,
            results,
        };
        return slurm(&sweep, &paths, cluster, out);
    }
    if !opts.gather {
        let range = opts.shard.map_or(0..plan.len(), |s| s.points(plan.len()));
        let jobs = opts.jobs.unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
        });
        let started = Instant::now();
        let tally = sweep.run(range.clone(), jobs, &progress_reporter(started))?;
        // An empty share (more shards than points) says so, rather than
        // "points 0–0".
        let which = if range.is_empty() {
            "no points".to_owned()
        } else {
            format!("points {}–{}", range.start, range.end - 1)
        };
        writeln!(
            out,
            "{which} of {}: {} computed, {} cached, {} failed in {}",
            plan.len(),
            tally.computed,
            tally.cached,
            tally.failed.len(),
            crate::progress::format_seconds(started.elapsed().as_secs_f64())
        )
        .map_err(io)?;
        for (i, e) in &tally.failed {
            writeln!(
                out,
                "failed: point {i} ({}): {e}",
                plan::describe(&plan.values(*i))
            )
            .map_err(io)?;
        }
        if opts.shard.is_some() {
            return Ok(());
        }
    }
    let gathered = sweep.gather()?;
    writeln!(
        out,
        "table of {} points ({} failed): {}",
        gathered.points,
        gathered.failed,
        sweep.dir().join("table.parquet").display()
    )
    .map_err(io)?;
    writeln!(out, "report: {}", sweep.dir().join("index.html").display()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_point_once() {
        for len in [0, 1, 7, 200] {
            for count in 1..9 {
                let mut seen = Vec::new();
                for index in 0..count {
                    seen.extend(Shard { index, count }.points(len));
                }
                assert_eq!(seen, (0..len).collect::<Vec<_>>());
            }
        }
        assert!("2/2".parse::<Shard>().is_err() && "x".parse::<Shard>().is_err());
        assert_eq!("1/3".parse::<Shard>(), Ok(Shard { index: 1, count: 3 }));
    }

    #[test]
    fn missing_points_are_listed_as_runs() {
        assert_eq!(ranges(&[0, 1, 2, 5, 7, 8]), "0–2, 5, 7–8");
    }
}
