//! The engine: orders the stages, decides what is stale and why, runs what
//! must run (independent stages in parallel), and records it all.
//!
//! A stage's cache key is the BLAKE3 hash of its name and version, the
//! hash of the code it runs ([`crate::sources`]), its config sections in
//! canonical form, the result hashes of its upstream
//! stages and the content hashes of its raw files. Modification times play
//! no part. Because a stage is judged only once its upstream stages have
//! run, a rerun upstream that produces the same result (a cosmetic change)
//! leaves everything downstream fresh. The store records every computation
//! under its key, so a stage is fresh whenever its key has been computed
//! before, by this run's config or another's, or by a sweep's point (an
//! engine that fills the cache and publishes nothing).

use crate::config::{LoadedConfig, changed_keys};
use crate::error::{Error, Result};
use crate::stage::{Context, RawInput, Stage};
use crate::store::{
    Hash, Manifest, ObjectProblem, OutputRecord, PublishProblem, Store, hash_bytes,
};
use serde::Serialize;
use stages::output::figure::Forms;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

pub use crate::summary::SUMMARY_SCHEMA;

/// Why a stage is not fresh.
#[derive(Debug, Clone, PartialEq)]
pub enum Reason {
    NeverRun,
    ManifestUnreadable(String),
    VersionChanged {
        from: u32,
        to: u32,
    },
    /// The code the stage runs changed (`pipeline/sources.rs`).
    CodeChanged,
    /// Nothing it reads changed but the run it prints (the config's hash,
    /// a stage's computation): a stage with [`Stage::prints_run`].
    RunPrinted,
    /// Nothing recorded changed, yet the key did: the engine's recipe for
    /// keys itself (a new release).
    KeyRecipe,
    ParamsChanged(Vec<String>),
    RawChanged(String),
    RawAdded(String),
    RawRemoved(String),
    /// A declared raw file that cannot be read: `why` is `missing`, or
    /// why it was refused (outside the raw data, not a regular file).
    RawMissing {
        key: String,
        path: String,
        why: String,
    },
    UpstreamChanged(String),
    /// The files of an upstream stage the stage reads changed.
    UpstreamFilesChanged(String),
    /// The upstream stages that are stale, in declaration order.
    UpstreamStale(Vec<String>),
    Corrupted(String),
    /// The cache is fresh but `results/<stage>/` is not what it holds.
    Published(Vec<PublishProblem>),
    /// The cache holds the result (an earlier run or a sweep point had
    /// these inputs), but `results/<stage>/` shows another.
    Recalled,
    Forced,
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reason::NeverRun => write!(f, "never run"),
            Reason::ManifestUnreadable(m) => write!(f, "its manifest is unreadable ({m})"),
            Reason::VersionChanged { from, to } => write!(f, "stage version {from} → {to}"),
            Reason::CodeChanged => write!(f, "its code changed"),
            Reason::RunPrinted => write!(f, "the run it prints changed"),
            Reason::KeyRecipe => write!(f, "the engine's cache key changed"),
            Reason::ParamsChanged(keys) => write!(f, "param changed: {}", keys.join(", ")),
            Reason::RawChanged(p) => write!(f, "raw file changed: {p}"),
            Reason::RawAdded(p) => write!(f, "raw file added: {p}"),
            Reason::RawRemoved(p) => write!(f, "raw file no longer read: {p}"),
            Reason::RawMissing { key, path, why } if why == MISSING => {
                write!(f, "raw file missing: {path} (from `{key}`)")
            }
            Reason::RawMissing { key, path, why } => {
                write!(f, "raw file refused: {path} (from `{key}`): {why}")
            }
            Reason::UpstreamChanged(s) => write!(f, "upstream result changed: {s}"),
            Reason::UpstreamFilesChanged(s) => write!(f, "upstream files changed: {s}"),
            Reason::UpstreamStale(s) if s.len() == 1 => {
                write!(f, "upstream stage is stale: {}", s[0])
            }
            Reason::UpstreamStale(s) => write!(f, "upstream stages are stale: {}", s.join(", ")),
            Reason::Corrupted(what) => write!(f, "cache damaged: {what}"),
            Reason::Published(problems) => write!(
                f,
                "published copies differ from the cache ({}); `pipeline run` restores them",
                listing(problems)
            ),
            Reason::Recalled => write!(
                f,
                "cached by an earlier run with these inputs; `pipeline run` publishes it"
            ),
            Reason::Forced => write!(f, "forced"),
        }
    }
}

/// The first few of `items`, and how many more there are.
pub fn listing<T: fmt::Display>(items: &[T]) -> String {
    const SHOWN: usize = 4;
    let mut s: Vec<String> = items.iter().take(SHOWN).map(ToString::to_string).collect();
    if items.len() > SHOWN {
        s.push(format!("and {} more", items.len() - SHOWN));
    }
    s.join(", ")
}

/// A stage's state as `pipeline status` reports it.
#[derive(Debug, Clone, Serialize)]
pub struct StageStatus {
    pub stage: &'static str,
    pub fresh: bool,
    pub reasons: Vec<String>,
}

/// What happened to a stage in a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Cached; `repaired` lists the published copies it restored or removed,
    /// and `recalled` says the result was computed by an earlier run (or a
    /// sweep point) with these inputs rather than the last run published.
    Fresh {
        repaired: Vec<PublishProblem>,
        recalled: bool,
    },
    Computed {
        seconds: f64,
        reasons: Vec<Reason>,
    },
}

#[derive(Debug, Clone)]
pub struct StageReport {
    pub stage: &'static str,
    pub outcome: Outcome,
    /// The computation the stage's result is, fresh or computed.
    pub manifest: Arc<Manifest>,
}

impl StageReport {
    /// The result's warnings, fresh or computed.
    pub fn warnings(&self) -> &[String] {
        &self.manifest.warnings
    }
}

/// The manifests of the stages a run has resolved so far, by stage.
type Resolved = BTreeMap<&'static str, Arc<Manifest>>;

/// Which stages a run covers.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stage names; empty means all.
    pub targets: Vec<String>,
    /// Recompute the named stages even when fresh.
    pub force: bool,
    /// Also refresh everything downstream of the named stages.
    pub downstream: bool,
    /// Set to stop the run (`pipeline watch`, on a new change or Ctrl-C):
    /// no stage starts after it, those running finish and keep their
    /// results (each publishes whole or not at all), the summary is not
    /// rewritten, and the run ends in [`Error::Stopped`].
    pub stop: Option<Arc<std::sync::atomic::AtomicBool>>,
}

impl RunOptions {
    /// Whether [`RunOptions::stop`] is set.
    fn stop_asked(&self) -> bool {
        (self.stop.as_ref()).is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst))
    }
}

/// Stage indices in an order where every stage follows its upstream ones.
/// Unknown upstream names, duplicates and cycles are errors naming the stages.
pub fn topological_order(stages: &[Stage]) -> Result<Vec<usize>> {
    let index: BTreeMap<&str, usize> = stages
        .iter()
        .enumerate()
        .map(|(i, s)| (s.name, i))
        .collect();
    if index.len() != stages.len() {
        return Err(Error::Declaration("two stages share a name".into()));
    }
    let mut indegree = vec![0; stages.len()];
    for (i, s) in stages.iter().enumerate() {
        for u in s.upstream {
            if !index.contains_key(u) {
                return Err(Error::Declaration(format!(
                    "stage `{}` names unknown upstream `{u}`",
                    s.name
                )));
            }
            indegree[i] += 1;
        }
    }
    // Kahn's algorithm, taking the earliest-declared ready stage first so
    // the order (and every listing) follows the declarations where it can.
    let mut ready: BTreeSet<usize> = (0..stages.len()).filter(|&i| indegree[i] == 0).collect();
    let mut order = Vec::new();
    while let Some(i) = ready.pop_first() {
        order.push(i);
        for (j, s) in stages.iter().enumerate() {
            if s.upstream.contains(&stages[i].name) {
                indegree[j] -= 1;
                if indegree[j] == 0 {
                    ready.insert(j);
                }
            }
        }
    }
    if order.len() < stages.len() {
        let stuck: Vec<&str> = (0..stages.len())
            .filter(|&i| indegree[i] > 0)
            .map(|i| stages[i].name)
            .collect();
        return Err(Error::Declaration(format!(
            "cycle among stages {}",
            stuck.join(", ")
        )));
    }
    Ok(order)
}

/// The inputs of one stage, resolved.
struct Inputs {
    params: serde_json::Value,
    upstream: BTreeMap<String, Hash>,
    /// For each stage of `reads_files`: its files by name, and the digest
    /// of that list that joins the key.
    files: BTreeMap<String, (BTreeMap<String, Hash>, Hash)>,
    raw: BTreeMap<String, Hash>,
    /// Declared raw files that cannot be read, and why ([`MISSING`] or a
    /// refusal).
    missing: Vec<(RawInput, String)>,
    /// For a stage that prints the run ([`Stage::prints_run`]): the
    /// config's hash and the run's provenance, as it will print them.
    run: Option<serde_json::Value>,
    /// The forms of their figures the stages draw (`[figures]`).
    forms: Forms,
}

/// Why a raw file that is not there cannot be read.
const MISSING: &str = "missing";

// `STAGE_SOURCES`, from `build.rs`.
include!(concat!(env!("OUT_DIR"), "/stage_sources.rs"));

/// The hash of the code `stage` runs, as `build.rs` found it; none for a
/// stage without a file under `pipeline/run/` (the engine's own tests').
fn code_hash(stage: &str) -> Option<String> {
    (STAGE_SOURCES.iter())
        .find(|(name, _)| *name == stage)
        .map(|(_, hash)| format!("{hash:016x}"))
}

impl Inputs {
    fn file_digests(&self) -> BTreeMap<String, Hash> {
        self.files
            .iter()
            .map(|(s, (_, digest))| (s.clone(), digest.clone()))
            .collect()
    }

    fn key(&self, stage: &Stage) -> Hash {
        self.key_drawing(stage, self.forms)
    }

    /// The key of the same computation drawing `forms`.
    fn key_drawing(&self, stage: &Stage, forms: Forms) -> Hash {
        let mut doc = serde_json::json!({
            "stage": stage.name,
            "version": stage.version,
            "params": self.params,
            "upstream": self.upstream,
            "raw": self.raw,
        });
        if let Some(code) = code_hash(stage.name) {
            doc["code"] = code.into();
        }
        if let Some(run) = &self.run {
            // What the report prints of the run: the config's hash and
            // each stage's computation.
            doc["run"] = run.clone();
        }
        if forms != Forms::Screen {
            // Only then, so that the default's keys stay as they were;
            // asking for print forms recomputes every stage once.
            doc["figures"] = serde_json::to_value(forms).expect("a name");
        }
        if self.files.is_empty() {
            // Keys of stages that read no upstream files stay as they were.
            return hash_bytes(doc.to_string().as_bytes());
        }
        doc["upstream_files"] = serde_json::to_value(self.file_digests()).expect("hashes");
        hash_bytes(doc.to_string().as_bytes())
    }
}

pub struct Engine<'a> {
    stages: &'a [Stage],
    config: &'a LoadedConfig,
    raw_dir: PathBuf,
    /// The raw-data directory with every link resolved, once: what each
    /// raw file must resolve inside ([`Engine::raw_file`]).
    raw_root: std::io::Result<PathBuf>,
    store: Store,
    order: Vec<usize>,
    /// Whether runs publish `results/<stage>/`, the per-stage manifests and
    /// `results/summary.json` (a run), or only fill the cache (a sweep's
    /// point, which many processes run at once).
    publish: bool,
    /// How many stages may run at once ([`Engine::run`]).
    stages_at_once: usize,
    /// The forms the stages draw their figures in: the config's
    /// `[figures]`, or none at a sweep's point that runs no report.
    forms: Forms,
}

/// One stage per core, and two on a single core: more would not finish
/// sooner, but each running stage holds its inputs and work space (on a
/// fine mesh four stages reading every mode shape at once passed 1.5 GB);
/// two keep a stage that waits on another process's claim from idling the
/// machine.
fn stages_at_once() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get().max(2))
}

/// What the engine concluded about a stage's inputs.
struct Judgement {
    /// Why the stage must be computed; empty when it is fresh.
    reasons: Vec<Reason>,
    /// When fresh, the computation to take; else the one it last published
    /// (which the reasons compare with), if any.
    manifest: Option<Manifest>,
    /// Fresh by a computation other than the one `results/<stage>/` holds.
    recalled: bool,
}

/// Called as each stage finishes, from the thread that ran it.
pub type Observer<'a> = &'a (dyn Fn(&StageReport) + Sync);

impl<'a> Engine<'a> {
    /// The raw-data directory, as given.
    pub fn raw_dir(&self) -> &Path {
        &self.raw_dir
    }

    /// The lab files under the raw-data directory that no stage's config
    /// entry reads, relative to it ([`crate::lab_files`]).
    pub fn unread_lab_files(&self) -> Vec<String> {
        let read = crate::lab_files::read_by(self.stages, &self.config.config, &self.raw_dir);
        crate::lab_files::unread(&self.raw_dir, &read)
    }

    /// An engine over `stages`, reading raw files under `raw_dir` and keeping
    /// results under `results`. Refuses a results directory inside the raw
    /// data: nothing may ever be written there.
    pub fn new(
        stages: &'a [Stage],
        config: &'a LoadedConfig,
        raw_dir: &Path,
        results: &Path,
    ) -> Result<Self> {
        let order = topological_order(stages)?;
        check_apart(raw_dir, results).map_err(|message| Error::Input {
            path: results.to_owned(),
            message,
        })?;
        Ok(Engine {
            stages,
            config,
            raw_dir: raw_dir.to_owned(),
            raw_root: resolve(raw_dir),
            store: Store::open(results)?,
            order,
            publish: true,
            stages_at_once: stages_at_once(),
            forms: config.config.figures.forms(),
        })
    }

    /// An engine for one point of a sweep: it reads and fills `store`'s
    /// cache (shared with the sweep's other points and shards) and
    /// publishes nothing; its stages draw figures only with `figures`
    /// (a point that runs the report, which shows them). The caller has
    /// checked the directories apart.
    pub fn for_sweep_point(
        stages: &'a [Stage],
        config: &'a LoadedConfig,
        raw_dir: &Path,
        store: Store,
        figures: bool,
    ) -> Result<Self> {
        Ok(Engine {
            stages,
            config,
            raw_dir: raw_dir.to_owned(),
            raw_root: resolve(raw_dir),
            store,
            order: topological_order(stages)?,
            publish: false,
            stages_at_once: stages_at_once(),
            forms: match figures {
                true => config.config.figures.forms(),
                false => Forms::Nothing,
            },
        })
    }

    pub fn store(&self) -> &Store {
        &self.store
    }

    /// The stages in execution order.
    pub fn ordered(&self) -> impl Iterator<Item = &'a Stage> + '_ {
        self.order.iter().map(|&i| &self.stages[i])
    }

    /// The names of the stages a run of `opts` covers, in stage order.
    pub fn selected(&self, opts: &RunOptions) -> Result<Vec<&'static str>> {
        let (selected, _) = self.selection(opts)?;
        let names = self.order.iter().filter(|i| selected.contains(i));
        Ok(names.map(|&i| self.stages[i].name).collect())
    }

    fn find(&self, name: &str) -> Result<usize> {
        self.stages
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| Error::UnknownStage {
                name: name.to_owned(),
                known: self.stages.iter().map(|s| s.name).collect(),
            })
    }

    /// The raw file `name` (relative to the raw-data directory), every link
    /// resolved: refused unless it lies inside the raw-data directory, as
    /// resolved, and is a regular file (a device or FIFO would hang or
    /// never end). Its metadata is read, never its contents.
    fn raw_file(&self, name: &str) -> std::result::Result<PathBuf, String> {
        let root = self
            .raw_root
            .as_ref()
            .map_err(|e| format!("the raw-data directory cannot be resolved: {e}"))?;
        let path = match self.raw_dir.join(name).canonicalize() {
            Ok(path) => path,
            Err(_) => return Err(MISSING.into()),
        };
        if !path.starts_with(root) {
            return Err(format!(
                "it resolves to {} outside the raw-data directory {}; expected a file inside \
                 it (copy the file there)",
                path.display(),
                root.display()
            ));
        }
        let kind = std::fs::metadata(&path).map_err(|_| MISSING.to_owned())?;
        if !kind.is_file() {
            return Err(format!(
                "found a {}, expected a regular file",
                file_kind(&kind.file_type())
            ));
        }
        Ok(path)
    }

    /// The computations this run resolved, which are all of the report's
    /// (every stage is upstream of it).
    fn provenance(&self, resolved: &Resolved) -> Vec<stages::report::Provenance> {
        self.ordered()
            .filter_map(|s| resolved.get(s.name))
            .map(|m| stages::report::Provenance {
                stage: m.stage.clone(),
                version: m.version,
                key: m.key.clone(),
                raw: m.raw.clone().into_iter().collect(),
                warnings: m.warnings.clone(),
            })
            .collect()
    }

    /// The inputs of `stage`, whose upstream stages `resolved` holds.
    fn inputs(&self, stage: &Stage, resolved: &Resolved) -> Inputs {
        let upstream = stage
            .upstream
            .iter()
            .map(|&u| (u.to_owned(), resolved[u].value.clone()))
            .collect();
        let files = stage
            .reads_files
            .iter()
            .filter_map(|&u| {
                let m = resolved.get(u)?;
                let names: BTreeMap<String, Hash> = m
                    .outputs
                    .iter()
                    .map(|o| (o.name.clone(), o.hash.clone()))
                    .collect();
                let digest = hash_bytes(&serde_json::to_vec(&names).expect("hashes"));
                Some((u.to_owned(), (names, digest)))
            })
            .collect();
        let run = stage.prints_run.then(|| {
            serde_json::json!({
                "config_hash": self.config.hash(),
                "provenance": self.provenance(resolved),
            })
        });
        let mut inputs = Inputs {
            params: self.config.sections(stage.params),
            upstream,
            files,
            raw: BTreeMap::new(),
            missing: Vec::new(),
            run,
            forms: self.forms,
        };
        // Hashed by fingerprint: a fresh stage's raw files are not read.
        for r in (stage.raw_inputs)(&self.config.config) {
            match self.raw_file(&r.path) {
                Ok(path) => match self.store.file_hash(&path) {
                    Ok(hash) => {
                        inputs.raw.insert(r.path, hash);
                    }
                    Err(_) => inputs.missing.push((r, MISSING.into())),
                },
                Err(why) => inputs.missing.push((r, why)),
            }
        }
        inputs
    }

    /// The raw files of a stage about to compute, each checked against the
    /// hash its cache key was made with (a file replaced since then would
    /// otherwise be computed on under the old file's key).
    fn raw_bytes(&self, stage: &Stage, inputs: &Inputs) -> Result<BTreeMap<String, Vec<u8>>> {
        let mut out = BTreeMap::new();
        for (name, hash) in &inputs.raw {
            let path = self.raw_dir.join(name);
            let changed = |message: String| Error::Raw {
                stage: stage.name,
                key: name.clone(),
                path: path.clone(),
                message,
            };
            let resolved = self.raw_file(name).map_err(changed)?;
            let bytes =
                std::fs::read(&resolved).map_err(|e| changed(format!("unreadable: {e}")))?;
            if &hash_bytes(&bytes) != hash {
                return Err(changed(
                    "changed while the run was reading it; run again".into(),
                ));
            }
            out.insert(name.clone(), bytes);
        }
        Ok(out)
    }

    /// An undamaged computation of `key` in the cache; for a computation
    /// that draws nothing (a sweep's point), also the same computation as
    /// the config's run drew it: its value and summary are the same, and
    /// the point keeps only those. The first sweep after a run then takes
    /// the upstream stages it did not change from that run instead of
    /// computing them again without figures (at 120 elements, half the
    /// first sweep's time; issue 40).
    fn recall_drawn(&self, stage: &Stage, inputs: &Inputs, key: &Hash) -> Option<Manifest> {
        let undamaged = |m: &Manifest| self.damage(stage, m).is_empty();
        if let Some(m) = self.store.recall(key).filter(undamaged) {
            return Some(m);
        }
        let drawn = self.config.config.figures.forms();
        if inputs.forms != Forms::Nothing || drawn == Forms::Nothing {
            return None;
        }
        self.store
            .recall(&inputs.key_drawing(stage, drawn))
            .filter(undamaged)
    }

    /// Whether `stage` with these inputs is fresh, and if not, why: fresh
    /// when the manifest it last published has their key, or when the cache
    /// holds a computation under that key (an earlier run's, a sweep
    /// point's), its objects intact.
    fn staleness(&self, stage: &Stage, inputs: &Inputs) -> Judgement {
        let mut reasons: Vec<Reason> = inputs
            .missing
            .iter()
            .map(|(r, why)| Reason::RawMissing {
                key: r.key.clone(),
                path: r.path.clone(),
                why: why.clone(),
            })
            .collect();
        let key = inputs.key(stage);
        let published = if self.publish {
            self.store.manifest(stage.name)
        } else {
            Ok(None)
        };
        if let Ok(Some(m)) = &published
            && m.key == key
        {
            reasons.extend(self.damage(stage, m));
            let manifest = published.ok().flatten();
            return Judgement {
                reasons,
                manifest,
                recalled: false,
            };
        }
        if let Some(m) = self.recall_drawn(stage, inputs, &key) {
            return Judgement {
                reasons,
                manifest: Some(m),
                recalled: true,
            };
        }
        let manifest = match published {
            Ok(Some(m)) => m,
            Ok(None) => {
                reasons.push(Reason::NeverRun);
                return Judgement {
                    reasons,
                    manifest: None,
                    recalled: false,
                };
            }
            Err(e) => {
                reasons.push(Reason::ManifestUnreadable(e));
                return Judgement {
                    reasons,
                    manifest: None,
                    recalled: false,
                };
            }
        };
        reasons.extend(self.changes(stage, inputs, &manifest));
        Judgement {
            reasons,
            manifest: Some(manifest),
            recalled: false,
        }
    }

    /// The objects of computation `m` that are missing or damaged.
    fn damage(&self, stage: &Stage, m: &Manifest) -> Vec<Reason> {
        // Published copies are links to their objects: a damaged output is
        // most often a published file edited in place.
        let objects =
            std::iter::once(("result".to_owned(), &m.value, "")).chain(m.outputs.iter().map(|o| {
                let what = format!("{}/{}", stage.name, o.name);
                (
                    what,
                    &o.hash,
                    " (edited in place? it is linked to results/)",
                )
            }));
        let mut reasons = Vec::new();
        for (what, hash, hint) in objects {
            match self.store.check(hash) {
                Ok(()) => {}
                Err(ObjectProblem::Missing) => {
                    reasons.push(Reason::Corrupted(format!("{what} missing")));
                }
                Err(ObjectProblem::Corrupted) => reasons.push(Reason::Corrupted(format!(
                    "{what} does not match its hash{hint}"
                ))),
            }
        }
        reasons
    }

    /// What differs between `inputs` and those of `manifest`, the stage's
    /// last published computation.
    fn changes(&self, stage: &Stage, inputs: &Inputs, manifest: &Manifest) -> Vec<Reason> {
        let mut reasons = Vec::new();
        if manifest.version != stage.version {
            reasons.push(Reason::VersionChanged {
                from: manifest.version,
                to: stage.version,
            });
        }
        if manifest.code != code_hash(stage.name) {
            reasons.push(Reason::CodeChanged);
        }
        let keys = changed_keys(&manifest.params, &inputs.params);
        if !keys.is_empty() {
            reasons.push(Reason::ParamsChanged(keys));
        }
        for (path, hash) in &inputs.raw {
            match manifest.raw.get(path) {
                None => reasons.push(Reason::RawAdded(path.clone())),
                Some(h) if h != hash => reasons.push(Reason::RawChanged(path.clone())),
                _ => {}
            }
        }
        for path in manifest.raw.keys().filter(|p| !inputs.raw.contains_key(*p)) {
            if !inputs.missing.iter().any(|(m, _)| &m.path == path) {
                reasons.push(Reason::RawRemoved(path.clone()));
            }
        }
        for (up, hash) in &inputs.upstream {
            if manifest.upstream.get(up) != Some(hash) {
                reasons.push(Reason::UpstreamChanged(up.clone()));
            }
        }
        for (up, digest) in inputs.file_digests() {
            let changed = manifest.upstream_files.get(&up) != Some(&digest);
            if changed && !reasons.contains(&Reason::UpstreamChanged(up.clone())) {
                reasons.push(Reason::UpstreamFilesChanged(up));
            }
        }
        if reasons.is_empty() {
            // Same inputs by every measure but a different key: what the
            // stage prints of the run, or else the key's recipe itself.
            reasons.push(match inputs.run {
                Some(_) => Reason::RunPrinted,
                None => Reason::KeyRecipe,
            });
        }
        reasons
    }

    /// Every stage's state, without running anything; with `thorough`,
    /// every artifact is hashed rather than judged by its fingerprint.
    pub fn status(&self, thorough: bool) -> Vec<StageStatus> {
        if thorough {
            self.store.verify_thoroughly();
        }
        let mut fresh: Resolved = BTreeMap::new();
        let mut out = Vec::new();
        for stage in self.ordered() {
            let stale_up: Vec<String> = stage
                .upstream
                .iter()
                .filter(|u| !fresh.contains_key(*u))
                .map(|u| u.to_string())
                .collect();
            let reasons = if stale_up.is_empty() {
                let inputs = self.inputs(stage, &fresh);
                let mut judged = self.staleness(stage, &inputs);
                if let Some(m) = judged.manifest.filter(|_| judged.reasons.is_empty()) {
                    // The cached value stands (downstream stages are judged
                    // on it), but the user reads the published copies.
                    if judged.recalled {
                        judged.reasons.push(Reason::Recalled);
                    } else {
                        let problems = self.store.published_problems(&m);
                        if !problems.is_empty() {
                            judged.reasons.push(Reason::Published(problems));
                        }
                    }
                    fresh.insert(stage.name, Arc::new(m));
                }
                judged.reasons
            } else {
                vec![Reason::UpstreamStale(stale_up)]
            };
            out.push(StageStatus {
                stage: stage.name,
                fresh: reasons.is_empty(),
                reasons: reasons.iter().map(ToString::to_string).collect(),
            });
        }
        out
    }

    /// The stages a run covers: the targets (with `downstream`, also every
    /// stage that depends on one) and all their upstream stages. Returns the
    /// selection and the named targets.
    fn selection(&self, opts: &RunOptions) -> Result<(BTreeSet<usize>, BTreeSet<usize>)> {
        let named: BTreeSet<usize> =
            if opts.targets.is_empty() || opts.targets.iter().any(|t| t == "all") {
                (0..self.stages.len()).collect()
            } else {
                opts.targets
                    .iter()
                    .map(|t| self.find(t))
                    .collect::<Result<_>>()?
            };
        let mut selected = named.clone();
        if opts.downstream {
            selected.extend((0..self.stages.len()).filter(|&j| self.depends_on_any(j, &named)));
        }
        let mut stack: Vec<usize> = selected.iter().copied().collect();
        while let Some(i) = stack.pop() {
            for u in self.stages[i].upstream {
                let j = self.find(u)?;
                if selected.insert(j) {
                    stack.push(j);
                }
            }
        }
        Ok((selected, named))
    }

    /// Whether stage `i` depends, directly or not, on one of `targets`.
    fn depends_on_any(&self, i: usize, targets: &BTreeSet<usize>) -> bool {
        self.stages[i].upstream.iter().any(|u| {
            self.find(u)
                .is_ok_and(|j| targets.contains(&j) || self.depends_on_any(j, targets))
        })
    }

    /// For each stage, how many stages the longest chain of its dependants
    /// holds: the scheduler's priority, so the stages on the way to the
    /// most work start first.
    fn chain_lengths(&self) -> Vec<usize> {
        let mut below = vec![0usize; self.stages.len()];
        // `order` is topological: every dependant of a stage follows it.
        for &j in self.order.iter().rev() {
            let name = self.stages[j].name;
            below[j] = (0..self.stages.len())
                .filter(|&k| self.stages[k].upstream.contains(&name))
                .map(|k| below[k] + 1)
                .max()
                .unwrap_or(0);
        }
        below
    }

    /// Runs the selected stages, each as soon as its upstream stages are
    /// done (not in waves: a slow stage holds up only what depends on it),
    /// independent ones in parallel on threads of their own, each free to
    /// use the rayon pool inside, at most one per core at a time
    /// ([`stages_at_once`]). Of the stages ready, the one with the longest
    /// chain of stages below it starts first ([`Engine::chain_lengths`]),
    /// ties in declaration order. `observe` sees each stage as it
    /// finishes.
    /// After a failure the stages that do not need the failed one still
    /// run (their results are cached), those that do never start, and the
    /// error of the earliest failed stage in declaration order is returned,
    /// whatever the timing.
    pub fn run(&self, opts: &RunOptions, observe: Observer) -> Result<Vec<StageReport>> {
        let (selected, named) = self.selection(opts)?;
        let mut pending: Vec<usize> = self
            .order
            .iter()
            .copied()
            .filter(|i| selected.contains(i))
            .collect();
        let mut resolved: Resolved = BTreeMap::new();
        let mut reports = Vec::new();
        let mut failures: Vec<(usize, Error)> = Vec::new();
        let (done, finished) = std::sync::mpsc::channel::<(usize, Result<StageReport>)>();
        let priority = self.chain_lengths();
        std::thread::scope(|scope| {
            let mut running = 0usize;
            loop {
                // After a failure the stages that do not need the failed
                // one still run (the hammer FRFs and their identification
                // when the model cannot be built); those that do stay
                // pending, as their upstream never arrives.
                while running < self.stages_at_once && !opts.stop_asked() {
                    let ready = pending
                        .iter()
                        .enumerate()
                        .filter(|&(_, &i)| {
                            self.stages[i]
                                .upstream
                                .iter()
                                .all(|u| resolved.contains_key(u))
                        })
                        // The first of the longest chains, in declaration
                        // order (`max_by_key` keeps the last maximum).
                        .rev()
                        .max_by_key(|&(_, &i)| priority[i])
                        .map(|(at, _)| at);
                    let Some(at) = ready else { break };
                    let i = pending.remove(at);
                    let (done, resolved) = (done.clone(), resolved.clone());
                    let forced = opts.force && named.contains(&i);
                    running += 1;
                    scope.spawn(move || {
                        let r = self.process(&self.stages[i], &resolved, forced);
                        if let Ok(report) = &r {
                            observe(report);
                        }
                        // The receiver outlives every sender in this scope.
                        let _ = done.send((i, r));
                    });
                }
                if running == 0 {
                    break;
                }
                let Ok((i, r)) = finished.recv() else { break };
                running -= 1;
                match r {
                    Ok(report) => {
                        resolved.insert(report.stage, report.manifest.clone());
                        reports.push(report);
                    }
                    Err(e) => failures.push((i, e)),
                }
            }
        });
        let position = |i: usize| self.order.iter().position(|&j| j == i);
        if let Some((_, e)) = failures.into_iter().min_by_key(|(i, _)| position(*i)) {
            return Err(e);
        }
        if opts.stop_asked() && !pending.is_empty() {
            return Err(Error::Stopped {
                finished: reports.len(),
                left: pending.len(),
            });
        }
        if let Some(&i) = pending.first() {
            return Err(Error::Declaration(format!(
                "stage `{}` was selected without its upstream stages",
                self.stages[i].name
            )));
        }
        let position = |r: &StageReport| self.ordered().position(|s| s.name == r.stage);
        reports.sort_by_key(position);
        // A sweep point leaves the fingerprints to the sweep, which writes
        // them once for all its points.
        if self.publish {
            self.write_summary()?;
            self.store.save_fingerprints()?;
        }
        Ok(reports)
    }

    /// `results/summary.json`: its `schema` version, then each stage's own
    /// `summary.json`, as it
    /// stands in the cache, under the stage's name; the headline numbers of
    /// a run in one file for scripts and CI. Rewritten after a run that
    /// changes it.
    fn write_summary(&self) -> Result<()> {
        let (path, bytes) = (self.summary_path(), self.summary_bytes());
        // Unchanged (a cached run): left alone, which spares the write and
        // its sync.
        if std::fs::read(&path).is_ok_and(|old| old == bytes) {
            return Ok(());
        }
        self.store.write(&path, &bytes)
    }

    fn summary_path(&self) -> PathBuf {
        self.store.results().join("summary.json")
    }

    /// Whether `results/summary.json` differs from what the cached stages'
    /// summaries make (a run killed before writing it, a hand edit).
    pub fn summary_problem(&self) -> Option<String> {
        let path = self.summary_path();
        match std::fs::read(&path) {
            Err(_) if self.store.manifests().is_empty() => None,
            Err(_) => Some("missing".to_owned()),
            Ok(bytes) if bytes != self.summary_bytes() => {
                Some("differs from the stages' cached summaries".to_owned())
            }
            Ok(_) => None,
        }
    }

    fn summary_bytes(&self) -> Vec<u8> {
        let published: Vec<Manifest> = self
            .ordered()
            .filter_map(|s| self.store.manifest(s.name).ok().flatten())
            .collect();
        let mut bytes = serde_json::to_vec_pretty(&self.summary_of(published.iter()))
            .expect("JSON values serialise");
        bytes.push(b'\n');
        bytes
    }

    /// The summary of a run made of the computations `manifests`: its
    /// `schema` version, then each stage's own `summary.json` under the
    /// stage's name, in stage order (what `results/summary.json` holds, and
    /// what a sweep takes each point's outputs from).
    pub fn summary_of<'m>(
        &self,
        manifests: impl Iterator<Item = &'m Manifest>,
    ) -> serde_json::Value {
        let by_stage: BTreeMap<&str, &Manifest> =
            manifests.map(|m| (m.stage.as_str(), m)).collect();
        let mut out = serde_json::Map::new();
        out.insert("schema".to_owned(), SUMMARY_SCHEMA.into());
        for stage in self.ordered() {
            let Some(m) = by_stage.get(stage.name) else {
                continue;
            };
            let Some(o) = m
                .outputs
                .iter()
                .find(|o| o.name == crate::artifact::SUMMARY_FILE)
            else {
                continue;
            };
            let Ok(bytes) = self.store.get(&o.hash) else {
                continue;
            };
            if let Ok(v) = serde_json::from_slice(&bytes) {
                out.insert(stage.name.to_owned(), v);
            }
        }
        serde_json::Value::Object(out)
    }

    fn process(&self, stage: &Stage, resolved: &Resolved, forced: bool) -> Result<StageReport> {
        let inputs = self.inputs(stage, resolved);
        if let Some((r, why)) = inputs.missing.first() {
            return Err(Error::Raw {
                stage: stage.name,
                key: r.key.clone(),
                path: self.raw_dir.join(&r.path),
                message: if why == MISSING {
                    "not found or unreadable".into()
                } else {
                    why.clone()
                },
            });
        }
        let mut judged = self.staleness(stage, &inputs);
        // Another thread of this process (another sweep point) computing
        // the same key is waited for, and its result taken.
        let claim = self.store.claim(&inputs.key(stage));
        if claim.waited && !judged.reasons.is_empty() {
            judged = self.staleness(stage, &inputs);
        }
        let Judgement {
            mut reasons,
            manifest,
            recalled,
        } = judged;
        if forced {
            reasons.push(Reason::Forced);
        }
        if reasons.is_empty() {
            let manifest = manifest.expect("fresh stages have a manifest");
            let mut repaired = Vec::new();
            if self.publish {
                if recalled {
                    self.store.write_manifest(&manifest)?;
                }
                repaired = self.store.publish(&manifest)?;
            }
            return Ok(StageReport {
                stage: stage.name,
                outcome: Outcome::Fresh { repaired, recalled },
                manifest: Arc::new(manifest),
            });
        }
        // Checked before the stage runs, so a damaged upstream object is
        // named before any work; read again, and decoded, when the stage
        // asks for it (`Context::get`).
        for &u in stage.upstream {
            self.store
                .check(&inputs.upstream[u])
                .map_err(|p| Error::Artifact {
                    stage: stage.name,
                    message: format!("the result of upstream `{u}` is {p:?} in the cache"),
                })?;
        }
        let provenance = self.provenance(resolved);
        let files = inputs
            .files
            .iter()
            .flat_map(|(s, (names, _))| {
                names
                    .iter()
                    .map(move |(n, h)| ((s.clone(), n.clone()), h.clone()))
            })
            .collect();
        let ctx = Context {
            stage: stage.name,
            params: inputs.params.clone(),
            config_hash: self.config.hash(),
            upstream: stage
                .upstream
                .iter()
                .map(|&u| (u, inputs.upstream[u].clone()))
                .collect(),
            files,
            store: &self.store,
            raw: self.raw_bytes(stage, &inputs)?,
            provenance,
            forms: inputs.forms,
        };
        let spinner = self
            .publish
            .then(|| crate::progress::Spinner::start(stage.name));
        let started = Instant::now();
        let produced = (stage.run)(&ctx);
        let seconds = started.elapsed().as_secs_f64();
        drop(spinner);
        let mut produced = produced?;
        if let Some(e) = produced.failure.take() {
            return Err(match e {
                Error::Artifact { message, .. } => Error::Artifact {
                    stage: stage.name,
                    message,
                },
                e => e,
            });
        }
        let value = self.store.put(&produced.value)?;
        let mut outputs = std::mem::take(&mut produced.stored);
        for (name, bytes) in &produced.files {
            outputs.push(OutputRecord {
                name: name.clone(),
                hash: self.store.put(bytes)?,
                bytes: bytes.len() as u64,
            });
        }
        let upstream_files = inputs.file_digests();
        let manifest = Manifest {
            stage: stage.name.to_owned(),
            version: stage.version,
            code: code_hash(stage.name),
            key: inputs.key(stage),
            params: inputs.params,
            upstream_files,
            upstream: inputs.upstream,
            raw: inputs.raw,
            value: value.clone(),
            outputs,
            warnings: produced.warnings.clone(),
            seconds,
            finished_unix: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        };
        // The inputs' bytes are not needed to publish: free them first.
        drop((ctx, produced));
        self.store.remember_key(&manifest)?;
        if self.publish {
            self.store.write_manifest(&manifest)?;
            self.store.publish(&manifest)?;
        }
        Ok(StageReport {
            stage: stage.name,
            outcome: Outcome::Computed { seconds, reasons },
            manifest: Arc::new(manifest),
        })
    }

    /// Removes what neither the published results nor the sweeps (their
    /// points' computations by key, and their summaries' objects) refer to: recorded computations,
    /// their objects, and the manifests of stages no longer declared.
    /// Returns (files, bytes) freed.
    pub fn clean(
        &self,
        (sweep_keys, sweep_objects): &(BTreeSet<Hash>, BTreeSet<Hash>),
    ) -> Result<(usize, u64)> {
        let mut keep: std::collections::HashSet<Hash> = sweep_objects.iter().cloned().collect();
        let mut keep_keys = sweep_keys.clone();
        let (mut files, mut bytes) = (0, 0);
        for m in sweep_keys.iter().filter_map(|k| self.store.recall(k)) {
            keep.insert(m.value.clone());
            keep.extend(m.outputs.iter().map(|o| o.hash.clone()));
        }
        for name in self.store.manifests() {
            if !self.stages.iter().any(|s| s.name == name) {
                self.store.forget(&name)?;
                continue;
            }
            if let Ok(Some(m)) = self.store.manifest(&name) {
                keep_keys.insert(m.key.clone());
                keep.insert(m.value.clone());
                keep.extend(m.outputs.iter().map(|o| o.hash.clone()));
                // Outputs of entries since removed, a killed run's
                // temporary files: whatever no run of the stage wrote.
                let (f, b) = self.store.prune(&m)?;
                (files, bytes) = (files + f, bytes + b);
            }
        }
        for key in self.store.keys() {
            if !keep_keys.contains(&key) {
                (files, bytes) = (files + 1, bytes + self.store.forget_key(&key)?);
            }
        }
        for (f, b) in [
            self.store.collect_garbage(&keep)?,
            self.store.remove_temporaries()?,
        ] {
            (files, bytes) = (files + f, bytes + b);
        }
        Ok((files, bytes))
    }
}

/// `path` with every link resolved, for a path that may not exist yet: the
/// nearest existing ancestor is canonicalised and the rest is appended
/// lexically (`..` removes the component before it, as creating the
/// directories would).
pub fn resolve(path: &Path) -> std::io::Result<PathBuf> {
    let absolute = std::path::absolute(path)?;
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    let base = loop {
        match existing.canonicalize() {
            Ok(base) => break base,
            Err(_) => {
                rest.push(existing.file_name().map(ToOwned::to_owned));
                existing = match existing.parent() {
                    Some(p) => p,
                    None => break PathBuf::from("/"),
                };
            }
        }
    };
    let mut out = base;
    for component in rest.into_iter().rev() {
        match component {
            Some(name) => out.push(name),
            // `file_name` is `None` for a trailing `..`.
            None => {
                out.pop();
            }
        }
    }
    Ok(out)
}

/// What a file that is not a regular file is, for a message.
fn file_kind(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "FIFO (named pipe)";
        }
        if t.is_char_device() || t.is_block_device() {
            return "device";
        }
        if t.is_socket() {
            return "socket";
        }
    }
    if t.is_dir() {
        "directory"
    } else {
        "special file"
    }
}

/// Refuses a results directory that overlaps the raw data in either
/// direction, after resolving every link: nothing may be written under
/// the raw data, and the results must not hold it.
pub(crate) fn check_apart(raw_dir: &Path, results: &Path) -> std::result::Result<(), String> {
    let (Ok(raw), Ok(res)) = (resolve(raw_dir), resolve(results)) else {
        return Ok(());
    };
    let overlap = |res: &Path| {
        if res.starts_with(&raw) {
            Some("is inside")
        } else if raw.starts_with(res) {
            Some("contains")
        } else {
            None
        }
    };
    // A directory the engine writes into may itself be a link elsewhere.
    let mut written = vec![res.clone(), res.join(".cache")];
    for dir in [res.clone(), res.join(".cache")] {
        written.extend(
            std::fs::read_dir(&dir)
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path()),
        );
    }
    for dir in written {
        let Ok(target) = resolve(&dir) else { continue };
        let Some(how) = overlap(&target) else {
            continue;
        };
        // A link inside the results (`results/hammer`) is named as itself,
        // not as the results directory it is in.
        let raw_named = format!(
            "the raw-data directory {} ({})",
            raw_dir.display(),
            raw.display()
        );
        return Err(match dir.strip_prefix(&res) {
            Ok(inner) if !inner.as_os_str().is_empty() => format!(
                "{} links to {}, which {how} {raw_named}, where the pipeline never writes; \
                 remove the link",
                results.join(inner).display(),
                target.display(),
            ),
            _ => format!(
                "the results directory {} ({}) {how} {raw_named}, which the pipeline never \
                 writes to; choose results outside it",
                results.display(),
                target.display(),
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::Produced;
    use std::path::Path;

    fn nothing(_: &Context) -> Result<Produced> {
        Ok(Produced::new(&0))
    }

    fn toy(name: &'static str, upstream: &'static [&'static str]) -> Stage {
        Stage::new(name, 1, nothing).upstream(upstream)
    }

    static ARRIVED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

    /// Waits (up to 10 s) for the other independent stage to arrive: only
    /// possible if both run at once.
    fn meet(_: &Context) -> Result<Produced> {
        use std::sync::atomic::Ordering;
        ARRIVED.fetch_add(1, Ordering::SeqCst);
        let deadline = Instant::now() + std::time::Duration::from_secs(10);
        while ARRIVED.load(Ordering::SeqCst) < 2 && Instant::now() < deadline {
            std::thread::yield_now();
        }
        Ok(Produced::new(&(ARRIVED.load(Ordering::SeqCst) >= 2)))
    }

    static FOLLOWED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

    /// Downstream of a quick stage: marks that it ran.
    fn follow(_: &Context) -> Result<Produced> {
        FOLLOWED.store(true, std::sync::atomic::Ordering::SeqCst);
        Ok(Produced::new(&0))
    }

    /// Waits (up to 10 s) for the quick stage's follower, which it does not
    /// depend on: only possible if the follower starts while it runs.
    fn linger(_: &Context) -> Result<Produced> {
        let deadline = Instant::now() + std::time::Duration::from_secs(10);
        while !FOLLOWED.load(std::sync::atomic::Ordering::SeqCst) && Instant::now() < deadline {
            std::thread::yield_now();
        }
        Ok(Produced::new(
            &FOLLOWED.load(std::sync::atomic::Ordering::SeqCst),
        ))
    }

    /// The README's promise: a stage starts as soon as its own upstream is
    /// done, not when every stage of a "wave" is (a slow `duhamel` once
    /// held up `gains` and everything after it).
    #[test]
    fn a_stage_starts_when_its_upstream_is_done_not_its_wave() {
        let stages = [
            toy("quick", &[]),
            Stage {
                run: linger,
                ..toy("slow", &[])
            },
            Stage {
                run: follow,
                ..toy("follower", &["quick"])
            },
        ];
        let dir = tempfile::tempdir().unwrap();
        let config = beam_config();
        let engine = toy_engine(&stages, &config, dir.path());
        engine.run(&RunOptions::default(), &|_| {}).unwrap();
        let waited: bool = serde_json::from_slice(
            &engine
                .store
                .get(&engine.store.manifest("slow").unwrap().unwrap().value)
                .unwrap(),
        )
        .unwrap();
        assert!(waited, "the follower waited for the slow stage");
    }
    static STARTED: std::sync::Mutex<Vec<&'static str>> = std::sync::Mutex::new(Vec::new());

    fn started(ctx: &Context) -> Result<Produced> {
        STARTED.lock().unwrap().push(ctx.stage);
        Ok(Produced::new(&0))
    }

    /// The scheduler's two promises, seen one stage at a time, where the
    /// order of starts is deterministic: no more stages at once than it
    /// allows (else `a` and `b` would start together, in either order),
    /// and of the ready ones the head of the longest chain first (`b`,
    /// then `c`), ties in declaration order (`a` before `d`).
    #[test]
    fn the_stage_heading_the_longest_chain_starts_first_and_no_more_run_than_allowed() {
        let stage = |name, upstream| Stage {
            run: started,
            ..toy(name, upstream)
        };
        let stages = [
            stage("a", &[]),
            stage("b", &[]),
            stage("c", &["b"]),
            stage("d", &["c"]),
        ];
        let dir = tempfile::tempdir().unwrap();
        let config = beam_config();
        let mut engine = toy_engine(&stages, &config, dir.path());
        assert_eq!(engine.chain_lengths(), [0, 2, 1, 0]);
        engine.stages_at_once = 1;
        engine.run(&RunOptions::default(), &|_| {}).unwrap();
        assert_eq!(*STARTED.lock().unwrap(), ["b", "c", "a", "d"]);
    }

    /// Toy stages declared as the real ones are: `z` and `a` publish
    /// numbers, `both` reads them, `elements` reads one config key.
    mod declared {
        use super::*;
        use crate::stage::{Named, StageDef, params};

        pub(super) struct Z;
        pub(super) struct A;
        pub(super) struct Both;
        pub(super) struct Elements;

        params! {
            struct Mesh {
                elements: usize = "beam.elements",
            }
        }

        macro_rules! toy {
            ($stage:ident = $name:literal, $value:ty, $params:ty, $inputs:ty, $run:expr) => {
                impl Named for $stage {
                    const NAME: &'static str = $name;
                }
                impl StageDef for $stage {
                    const VERSION: u32 = 1;
                    const ABOUT: &'static str = "";
                    type Value = $value;
                    type Params = $params;
                    type Inputs = $inputs;
                    fn run(
                        _: &Context,
                        params: $params,
                        inputs: <$inputs as crate::stage::Inputs>::Values,
                    ) -> Result<Produced> {
                        let run: fn($params, <$inputs as crate::stage::Inputs>::Values) -> $value =
                            $run;
                        Ok(Produced::new(&run(params, inputs)))
                    }
                }
            };
        }

        toy!(Z = "z", i32, (), (), |(), ()| 2);
        toy!(A = "a", i32, (), (), |(), ()| 1);
        toy!(Both = "both", (i32, i32), (), (Z, A), |(), inputs| inputs);
        toy!(Elements = "elements", usize, Mesh, (), |m: Mesh, ()| m
            .elements);
    }

    /// A stage reads the config it declares as it was hashed, and its key
    /// holds exactly the keys its params name.
    #[test]
    fn a_stage_reads_the_config_it_declares_as_hashed() {
        let stages = [Stage::of::<declared::Elements>()];
        assert_eq!(stages[0].params, ["beam.elements"]);
        let dir = tempfile::tempdir().unwrap();
        let config = beam_config();
        let engine = toy_engine(&stages, &config, dir.path());
        engine.run(&RunOptions::default(), &|_| {}).unwrap();
        let value = engine.store.manifest("elements").unwrap().unwrap().value;
        let elements: usize = serde_json::from_slice(&engine.store.get(&value).unwrap()).unwrap();
        assert_eq!(elements, 20);
    }

    fn toy_engine<'a>(stages: &'a [Stage], config: &'a LoadedConfig, dir: &Path) -> Engine<'a> {
        Engine::new(stages, config, &dir.join("raw"), &dir.join("results")).unwrap()
    }

    fn beam_config() -> LoadedConfig {
        let text =
            toml::to_string(&serde_json::json!({"beam": stages::beam::fem::BeamConfig::paper(20)}))
                .unwrap();
        LoadedConfig::parse(Path::new("toy.toml"), &text).unwrap()
    }

    /// Issue 41 (`pipeline watch`): a run stopped by a change starts no
    /// stage after the stop, keeps what finished, leaves the summary as it
    /// was, and says how many stages it left; the next run does the rest.
    #[test]
    fn a_stopped_run_starts_no_stage_and_leaves_the_summary() {
        let stages = [toy("first", &[]), toy("second", &["first"])];
        let dir = tempfile::tempdir().unwrap();
        let config = beam_config();
        let engine = toy_engine(&stages, &config, dir.path());
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let opts = RunOptions {
            stop: Some(Arc::clone(&stop)),
            ..RunOptions::default()
        };
        // Stopped as the first stage finishes.
        let observe = |_: &StageReport| stop.store(true, std::sync::atomic::Ordering::SeqCst);
        match engine.run(&opts, &observe) {
            Err(Error::Stopped { finished, left }) => assert_eq!((finished, left), (1, 1)),
            other => panic!("{other:?}"),
        }
        assert!(!dir.path().join("results/summary.json").exists());
        stop.store(false, std::sync::atomic::Ordering::SeqCst);
        let reports = engine.run(&opts, &|_| {}).unwrap();
        let outcomes: Vec<bool> = reports
            .iter()
            .map(|r| matches!(r.outcome, Outcome::Fresh { .. }))
            .collect();
        assert_eq!(
            outcomes,
            [true, false],
            "the first kept, the second run now"
        );
        assert!(dir.path().join("results/summary.json").exists());
    }

    /// The report prints the config's hash and every stage's computation:
    /// a config change that leaves every upstream result as it was (here a
    /// section no stage reads) must still make it stale, where it once
    /// stayed fresh showing the old hash.
    #[test]
    fn a_config_change_reaches_a_stage_that_prints_the_run() {
        let stages = [
            toy("upstream", &[]),
            toy("printer", &["upstream"]).prints_run(),
        ];
        let dir = tempfile::tempdir().unwrap();
        let first = beam_config();
        toy_engine(&stages, &first, dir.path())
            .run(&RunOptions::default(), &|_| {})
            .unwrap();
        let text =
            toml::to_string(&serde_json::json!({"beam": stages::beam::fem::BeamConfig::paper(21)}))
                .unwrap();
        let second = LoadedConfig::parse(Path::new("toy.toml"), &text).unwrap();
        assert_ne!(first.hash(), second.hash());
        let status = toy_engine(&stages, &second, dir.path()).status(false);
        let fresh: Vec<(&str, bool)> = status.iter().map(|s| (s.stage, s.fresh)).collect();
        assert_eq!(fresh, [("upstream", true), ("printer", false)]);
        // And the same config again finds its own computation.
        let status = toy_engine(&stages, &first, dir.path()).status(false);
        assert!(status.iter().all(|s| s.fresh), "{status:?}");
    }

    #[test]
    fn independent_stages_run_at_once_and_upstreams_arrive_by_name() {
        let stages = [
            Stage {
                run: meet,
                ..toy("left", &[])
            },
            Stage {
                run: meet,
                ..toy("right", &[])
            },
            Stage::of::<declared::Z>(),
            Stage::of::<declared::A>(),
            Stage::of::<declared::Both>(),
        ];
        let dir = tempfile::tempdir().unwrap();
        let config = beam_config();
        let engine = toy_engine(&stages, &config, dir.path());
        let reports = engine.run(&RunOptions::default(), &|_| {}).unwrap();
        assert_eq!(reports.len(), 5);
        let value = |name: &str| {
            let m = engine.store().manifest(name).unwrap().unwrap();
            String::from_utf8(engine.store().get(&m.value).unwrap()).unwrap()
        };
        assert_eq!(
            value("left"),
            "true",
            "the two independent stages did not overlap"
        );
        assert_eq!(value("right"), "true");
        assert_eq!(value("both"), "[2,1]");
    }

    static EDITION: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

    /// The same value every time, and a file that changes with `EDITION`.
    fn figure_maker(_: &Context) -> Result<Produced> {
        let edition = EDITION.load(std::sync::atomic::Ordering::SeqCst);
        Ok(Produced::new(&0).file("figure.svg", format!("<svg>{edition}</svg>").into_bytes()))
    }
    fn figure_reader(ctx: &Context) -> Result<Produced> {
        let svg = ctx.file("maker", "figure.svg")?;
        Ok(Produced::new(&String::from_utf8(svg).unwrap()))
    }

    #[test]
    fn a_changed_upstream_file_reaches_the_stages_that_read_it() {
        let stages = [
            Stage {
                run: figure_maker,
                ..toy("maker", &[])
            },
            Stage {
                run: figure_reader,
                reads_files: &["maker"],
                ..toy("reader", &["maker"])
            },
            toy("bystander", &["maker"]),
        ];
        let dir = tempfile::tempdir().unwrap();
        let config = beam_config();
        let engine = toy_engine(&stages, &config, dir.path());
        engine.run(&RunOptions::default(), &|_| {}).unwrap();
        EDITION.store(1, std::sync::atomic::Ordering::SeqCst);
        let forced = RunOptions {
            targets: vec!["maker".into()],
            force: true,
            downstream: true,
            stop: None,
        };
        let reports = engine.run(&forced, &|_| {}).unwrap();
        let outcome = |name: &str| {
            reports
                .iter()
                .find(|r| r.stage == name)
                .map(|r| r.outcome.clone())
                .unwrap()
        };
        // The maker's value did not change: only the stage that reads its
        // files runs again, and says why.
        assert_eq!(
            outcome("reader"),
            Outcome::Computed {
                seconds: match outcome("reader") {
                    Outcome::Computed { seconds, .. } => seconds,
                    other => panic!("{other:?}"),
                },
                reasons: vec![Reason::UpstreamFilesChanged("maker".into())],
            }
        );
        assert!(matches!(outcome("bystander"), Outcome::Fresh { .. }));
        let m = engine.store().manifest("reader").unwrap().unwrap();
        let value = engine.store().get(&m.value).unwrap();
        assert_eq!(value, br#""<svg>1</svg>""#);
    }

    #[test]
    fn orders_upstream_first() {
        let stages = [toy("c", &["a", "b"]), toy("b", &["a"]), toy("a", &[])];
        let order: Vec<&str> = topological_order(&stages)
            .unwrap()
            .into_iter()
            .map(|i| stages[i].name)
            .collect();
        assert_eq!(order, ["a", "b", "c"]);
    }

    #[test]
    fn cycles_and_unknown_upstreams_are_named() {
        let cyclic = [
            toy("a", &["c"]),
            toy("b", &["a"]),
            toy("c", &["b"]),
            toy("d", &[]),
        ];
        let err = topological_order(&cyclic).unwrap_err().to_string();
        assert_eq!(err, "stage declarations: cycle among stages a, b, c");
        let unknown = [toy("a", &["nope"])];
        let err = topological_order(&unknown).unwrap_err().to_string();
        assert!(err.contains("unknown upstream `nope`"), "{err}");
        let dup = [toy("a", &[]), toy("a", &[])];
        assert!(topological_order(&dup).is_err());
    }
}
