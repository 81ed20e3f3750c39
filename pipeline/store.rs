//! The artifact store: content-addressed objects, every computation's
//! manifest by its cache key, and one manifest per stage for what is
//! published.
//!
//! ```text
//! results/
//!   .cache/
//!     lock                  held by the running `pipeline run` (one at a time)
//!     cache.lock            shared by every run and sweep shard, taken
//!                           alone by `clean`
//!     objects/ab/cdef…      every artifact, named by the BLAKE3 hash of its bytes
//!     keys/ab/cdef….json    the manifest of every computation, by its cache key
//!     manifests/<stage>.json what results/<stage>/ holds: the stage's last run
//!   <stage>/<file>          the human-facing copies, refreshed from objects
//! ```
//!
//! The objects and the keys are what a stage's freshness is decided on: a
//! computation whose key is known is never repeated, whichever run or
//! sweep point made it, so many processes (the shards of a sweep, on a
//! shared file system) can fill one cache at once. Both are written by
//! atomic renames of content that a key determines, so two writers of one
//! entry write the same thing and neither can see half of it; no lock
//! serialises them. Only publishing (`results/<stage>/`, the per-stage
//! manifests) belongs to one run at a time.
//!
//! A published copy is a hard link to its object where the file system
//! allows (a copy otherwise), so a long record's histories take their room
//! once, as uv links its cache into environments. The price: editing a
//! published file in place edits the object too. That is caught like any
//! damage (the object no longer matches its name, so the stage reruns and
//! the copy is relinked), never trusted; and objects are made read-only,
//! so an editor or a shell redirection refuses before it gets that far
//! (for anyone but root).
//!
//! Every write goes to a temporary file that is renamed into place, and a
//! stage's manifest is written only after all its objects are: a run killed
//! at any point leaves either the previous manifest (whose key no longer
//! matches, so the stage reruns) or none. Objects are checked against their
//! names when read, so a truncated or edited cache file is never trusted.
//!
//! Deciding that a stage is fresh does not read its objects: as build
//! tools do, a file whose length, modification time, inode and device are
//! what they were when its bytes were last hashed is taken to hold the same
//! bytes (`.cache/fingerprints.json`), so a cached run costs a `stat` per
//! artifact whatever the artifacts' sizes. Any change of those re-hashes
//! the file; reading an object always checks it against its name; and
//! `pipeline status --verify` hashes everything.

use crate::error::{Error, Result};
use crate::fence::Fence;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// A BLAKE3 hash as 64 hex digits.
pub type Hash = String;

pub fn hash_bytes(bytes: &[u8]) -> Hash {
    blake3::hash(bytes).to_hex().to_string()
}

/// The hash of the file at `path`, read in pieces: a large artifact is
/// never held in memory to be checked.
pub fn hash_file(path: &Path) -> std::io::Result<Hash> {
    let mut hasher = blake3::Hasher::new();
    hasher.update_reader(fs::File::open(path)?)?;
    Ok(hasher.finalize().to_hex().to_string())
}

/// One published output of a stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputRecord {
    /// File name under `results/<stage>/`.
    pub name: String,
    pub hash: Hash,
    pub bytes: u64,
}

/// What a stage's last completed run read and wrote.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub stage: String,
    pub version: u32,
    /// The hash of the code the stage ran (`pipeline/sources.rs`), when
    /// the stage has a file of its own.
    #[serde(default)]
    pub code: Option<String>,
    /// The cache key: hash of everything below but the outputs and timings.
    pub key: Hash,
    /// The stage's config sections, canonical.
    pub params: serde_json::Value,
    /// Upstream stage → hash of its result value.
    pub upstream: BTreeMap<String, Hash>,
    /// Upstream stage whose files the stage reads → hash of its file list
    /// (names and hashes).
    #[serde(default)]
    pub upstream_files: BTreeMap<String, Hash>,
    /// Raw file (relative to the raw-data directory) → hash of its bytes.
    pub raw: BTreeMap<String, Hash>,
    /// Hash of the stage's typed result (what downstream stages read).
    pub value: Hash,
    pub outputs: Vec<OutputRecord>,
    /// The run's warnings, repeated whenever the cached result is used.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Wall time of the computation, seconds.
    pub seconds: f64,
    /// When the run finished, seconds since the Unix epoch (provenance only;
    /// never part of the key).
    pub finished_unix: u64,
}

/// How a published copy under `results/<stage>/` differs from the cache.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PublishProblem {
    /// An output of the stage's manifest is not there.
    Missing(String),
    /// It is there with other bytes (edited, or a copy cut short).
    Changed(String),
    /// A file no run of the stage wrote.
    Stray(String),
}

impl PublishProblem {
    /// The file's name under `results/<stage>/`.
    pub fn name(&self) -> &str {
        match self {
            PublishProblem::Missing(n) | PublishProblem::Changed(n) | PublishProblem::Stray(n) => n,
        }
    }
}

impl std::fmt::Display for PublishProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PublishProblem::Missing(n) => write!(f, "{n} missing"),
            PublishProblem::Changed(n) => write!(f, "{n} changed"),
            PublishProblem::Stray(n) => write!(f, "{n} not written by the stage"),
        }
    }
}

/// Every file below `dir`, as paths relative to it with `/` separators,
/// sorted; nothing when `dir` does not exist. Walks with an explicit stack
/// (no recursion), and does not follow links to directories.
fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![(dir.to_owned(), String::new())];
    while let Some((path, prefix)) = stack.pop() {
        for entry in fs::read_dir(&path).into_iter().flatten().flatten() {
            let name = format!("{prefix}{}", entry.file_name().to_string_lossy());
            match entry.file_type() {
                Ok(t) if t.is_dir() => stack.push((entry.path(), format!("{name}/"))),
                Ok(_) => out.push(name),
                Err(_) => {}
            }
        }
    }
    out.sort();
    out
}

/// Removes the empty directories below `dir` (left by removed outputs).
fn remove_empty_dirs(dir: &Path) {
    let mut dirs = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(path) = stack.pop() {
        for entry in fs::read_dir(&path).into_iter().flatten().flatten() {
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(entry.path());
                dirs.push(entry.path());
            }
        }
    }
    // Deepest first; a directory that is not empty stays.
    for d in dirs.iter().rev() {
        let _ = fs::remove_dir(d);
    }
}

/// Whether `name` is one of [`write_atomic`]'s temporary files.
fn is_temporary(name: &str) -> bool {
    name.starts_with('.')
        && name
            .rsplit_once(".tmp-")
            .is_some_and(|(_, id)| id.split('-').all(|n| n.parse::<u64>().is_ok()))
}

/// Why an object could not be used.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectProblem {
    Missing,
    /// Its bytes do not hash to its name: truncated or edited.
    Corrupted,
}

#[derive(Debug, Clone)]
pub struct Store {
    results: PathBuf,
    /// Every write and removal of the store is checked against it.
    fence: Fence,
    cache: PathBuf,
    fingerprints: Arc<Fingerprints>,
    claims: Arc<Claims>,
}

/// The cache keys being computed by this process's threads (the points of
/// a sweep, which share upstream stages): a second thread with the same
/// key waits for the first instead of computing it too.
#[derive(Debug, Default)]
struct Claims {
    keys: Mutex<HashSet<Hash>>,
    released: std::sync::Condvar,
}

/// A claim on a cache key, released when dropped.
pub struct Claim {
    claims: Arc<Claims>,
    key: Hash,
    /// Whether another thread held the key first (and so may have
    /// computed it meanwhile).
    pub waited: bool,
}

impl Drop for Claim {
    fn drop(&mut self) {
        let mut keys = self.claims.keys.lock().unwrap_or_else(|e| e.into_inner());
        keys.remove(&self.key);
        self.claims.released.notify_all();
    }
}

/// What a file looked like when its bytes were last hashed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Fingerprint {
    stat: Stat,
    hash: Hash,
    /// Whether this process has seen the file so: a stat taken under the
    /// results lock, not one from an earlier run.
    #[serde(skip)]
    current: bool,
}

/// A file's stat as a fingerprint keeps it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Stat {
    len: u64,
    mtime_ns: i128,
    inode: u64,
    dev: u64,
}

impl Stat {
    /// `path`'s stat; none where the platform gives no inode (every file
    /// is then hashed).
    #[cfg(unix)]
    fn of(path: &Path) -> Option<Stat> {
        use std::os::unix::fs::MetadataExt;
        let m = fs::metadata(path).ok()?;
        Some(Stat {
            len: m.len(),
            mtime_ns: i128::from(m.mtime()) * 1_000_000_000 + i128::from(m.mtime_nsec()),
            inode: m.ino(),
            dev: m.dev(),
        })
    }

    #[cfg(not(unix))]
    fn of(_: &Path) -> Option<Stat> {
        None
    }
}

/// The fingerprints of the results directory's files, by path.
#[derive(Debug, Default)]
struct Fingerprints {
    known: Mutex<BTreeMap<String, Fingerprint>>,
    changed: AtomicBool,
    /// Hash every file, trusting no fingerprint (`status --verify`).
    thorough: AtomicBool,
}

/// Holds the locks it took until dropped.
pub struct Lock {
    _files: Vec<fs::File>,
}

/// How a lock is held.
#[derive(Clone, Copy)]
enum Hold {
    Alone,
    Shared,
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary file's path in `dir`, named after `name` and unique to this
/// process and call: `.<name>.tmp-<pid>-<n>`, what `clean` recognises.
fn temporary(dir: &Path, name: &str) -> PathBuf {
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()))
}

/// Replaces `path` atomically by what `fill` puts in a temporary file in
/// the same directory (durably: `fill` syncs what it wrote), renamed over
/// the target.
fn replace_atomic(
    fence: &Fence,
    path: &Path,
    fill: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<()> {
    // Before anything is created: `create_dir_all` through a link would
    // make directories at its target.
    fence.check(path)?;
    let dir = path.parent().expect("artifact paths have a parent");
    fs::create_dir_all(dir).map_err(|e| Error::io(dir, "create directory", e))?;
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("artifact");
    let tmp = temporary(dir, name);
    let result = fill(&tmp).and_then(|()| fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(path, "write", e));
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically and durably, if `fence` lets it.
pub fn write_atomic(fence: &Fence, path: &Path, bytes: &[u8]) -> Result<()> {
    replace_atomic(fence, path, |tmp| {
        let mut file = fs::File::create(tmp)?;
        std::io::Write::write_all(&mut file, bytes)?;
        file.sync_all()
    })
}

/// Puts the file `from` at `to` atomically: a hard link where the file
/// system allows (the object's bytes were synced when it was stored, so
/// the link has nothing to sync), a streamed and synced copy otherwise.
fn link_atomic(fence: &Fence, from: &Path, to: &Path) -> Result<()> {
    replace_atomic(fence, to, |tmp| match fs::hard_link(from, tmp) {
        Ok(()) => Ok(()),
        Err(_) => {
            fs::copy(from, tmp)?;
            fs::File::open(tmp)?.sync_all()
        }
    })
}

/// Makes an object read-only: its published links are then read-only too.
fn read_only(path: &Path) -> Result<()> {
    let set = || {
        let mut permissions = fs::metadata(path)?.permissions();
        permissions.set_readonly(true);
        fs::set_permissions(path, permissions)
    };
    set().map_err(|e| Error::io(path, "make read-only", e))
}

/// Whether `a` and `b` are one file (a published copy linked to its object).
#[cfg(unix)]
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (fs::metadata(a), fs::metadata(b)) {
        (Ok(a), Ok(b)) => (a.dev(), a.ino()) == (b.dev(), b.ino()),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &Path, _: &Path) -> bool {
    false
}

impl Store {
    /// What the store's writes are confined to: the results directory.
    pub fn fence(&self) -> &Fence {
        &self.fence
    }

    /// Writes `bytes` to `path` (inside the results directory) atomically.
    pub fn write(&self, path: &Path, bytes: &[u8]) -> Result<()> {
        write_atomic(&self.fence, path, bytes)
    }

    /// The store of the results directory `results` (created if needed).
    pub fn open(results: &Path) -> Result<Store> {
        let fence = Fence::around(results)?;
        let cache = results.join(".cache");
        for dir in [
            cache.join("objects"),
            cache.join("manifests"),
            cache.join("keys"),
        ] {
            fence.check(&dir.join("."))?;
            fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "create directory", e))?;
        }
        // A missing or unreadable fingerprint file only costs hashing.
        let known = fs::read(cache.join("fingerprints.json"))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        Ok(Store {
            results: results.to_owned(),
            fence,
            cache,
            fingerprints: Arc::new(Fingerprints {
                known: Mutex::new(known),
                ..Fingerprints::default()
            }),
            claims: Arc::default(),
        })
    }

    /// Claims `key` for this thread, waiting while another thread of this
    /// process holds it.
    pub fn claim(&self, key: &str) -> Claim {
        let mut keys = self.claims.keys.lock().unwrap_or_else(|e| e.into_inner());
        let mut waited = false;
        while keys.contains(key) {
            waited = true;
            keys = self
                .claims
                .released
                .wait(keys)
                .unwrap_or_else(|e| e.into_inner());
        }
        keys.insert(key.to_owned());
        Claim {
            claims: self.claims.clone(),
            key: key.to_owned(),
            waited,
        }
    }

    /// From now on, hash every file instead of trusting fingerprints.
    pub fn verify_thoroughly(&self) {
        self.fingerprints.thorough.store(true, Ordering::Relaxed);
    }

    /// `path`'s BLAKE3 hash: from its fingerprint when its stat is
    /// unchanged, else by reading it (and fingerprinting it). For the raw
    /// files as for the store's own.
    pub fn file_hash(&self, path: &Path) -> std::io::Result<Hash> {
        let key = path.to_string_lossy().into_owned();
        let stat = Stat::of(path);
        let mut known = self
            .fingerprints
            .known
            .lock()
            .expect("no panics under the lock");
        if !self.fingerprints.thorough.load(Ordering::Relaxed)
            && let (Some(stat), Some(f)) = (stat, known.get_mut(&key))
            && f.stat == stat
        {
            f.current = true;
            return Ok(f.hash.clone());
        }
        drop(known);
        let hash = hash_file(path)?;
        self.remember(path, &hash);
        Ok(hash)
    }

    /// Records that `path` (as it stands now) holds bytes hashing to `hash`.
    fn remember(&self, path: &Path, hash: &str) {
        if let Some(stat) = Stat::of(path) {
            let f = Fingerprint {
                stat,
                hash: hash.to_owned(),
                current: true,
            };
            let mut known = self
                .fingerprints
                .known
                .lock()
                .expect("no panics under the lock");
            let key = path.to_string_lossy();
            let same = known
                .get(&*key)
                .is_some_and(|k| k.stat == stat && k.hash == hash);
            known.insert(key.into_owned(), f);
            if !same {
                self.fingerprints.changed.store(true, Ordering::Relaxed);
            }
        }
    }

    /// Whether `path` is a hard link to object `hash`: one stat of `path`
    /// against the object's fingerprint when this run has seen the object
    /// (the engine checks every output object before publishing it), else
    /// a stat of both.
    fn linked_to_object(&self, path: &Path, hash: &str) -> bool {
        let object = self.object_path(hash);
        let seen = {
            let known = self
                .fingerprints
                .known
                .lock()
                .expect("no panics under the lock");
            let f = known.get(&*object.to_string_lossy());
            f.filter(|f| f.current).map(|f| f.stat)
        };
        match (seen, Stat::of(path)) {
            (Some(o), Some(p)) => (o.dev, o.inode) == (p.dev, p.inode),
            (None, Some(_)) => same_file(path, &object),
            (_, None) => false,
        }
    }

    /// Writes the fingerprints down when they changed, dropping those of
    /// files no longer there.
    pub fn save_fingerprints(&self) -> Result<()> {
        if !self.fingerprints.changed.swap(false, Ordering::Relaxed) {
            return Ok(());
        }
        let mut known = self
            .fingerprints
            .known
            .lock()
            .expect("no panics under the lock");
        known.retain(|path, _| Path::new(path).exists());
        let bytes = serde_json::to_vec(&*known).expect("fingerprints serialise");
        drop(known);
        write_atomic(&self.fence, &self.cache.join("fingerprints.json"), &bytes)
    }

    pub fn results(&self) -> &Path {
        &self.results
    }

    /// Takes the results directory's lock (the published results and the
    /// per-stage manifests), waiting for another run to finish (and saying
    /// so) if it holds it; and the cache's lock, shared.
    pub fn lock(&self, on_wait: impl FnOnce(&Path)) -> Result<Lock> {
        let publishing = self.take_lock("lock", Hold::Alone, on_wait)?;
        let cache = self.lock_cache(|_| {})?;
        Ok(Lock {
            _files: publishing._files.into_iter().chain(cache._files).collect(),
        })
    }

    /// The cache's lock, shared with every other run and sweep shard: held
    /// so that `clean` (which takes it alone) cannot remove what they are
    /// writing.
    pub fn lock_cache(&self, on_wait: impl FnOnce(&Path)) -> Result<Lock> {
        self.take_lock("cache.lock", Hold::Shared, on_wait)
    }

    /// Every lock at once, for `clean`: no run, no shard.
    pub fn lock_all(&self, on_wait: impl Fn(&Path)) -> Result<Lock> {
        let publishing = self.take_lock("lock", Hold::Alone, &on_wait)?;
        let cache = self.take_lock("cache.lock", Hold::Alone, &on_wait)?;
        Ok(Lock {
            _files: publishing._files.into_iter().chain(cache._files).collect(),
        })
    }

    fn take_lock(&self, name: &str, hold: Hold, on_wait: impl FnOnce(&Path)) -> Result<Lock> {
        let path = self.cache.join(name);
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, "open", e))?;
        let tried = match hold {
            Hold::Alone => file.try_lock(),
            Hold::Shared => file.try_lock_shared(),
        };
        match tried {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                on_wait(&self.results);
                let waited = match hold {
                    Hold::Alone => file.lock(),
                    Hold::Shared => file.lock_shared(),
                };
                waited.map_err(|e| Error::Locked {
                    path: path.clone(),
                    message: format!("cannot wait for the lock: {e}"),
                })?;
            }
            Err(fs::TryLockError::Error(e)) => {
                return Err(Error::Locked {
                    path,
                    message: format!("cannot lock: {e}"),
                });
            }
        }
        Ok(Lock { _files: vec![file] })
    }

    fn object_path(&self, hash: &str) -> PathBuf {
        self.cache.join("objects").join(&hash[..2]).join(&hash[2..])
    }

    /// Stores `bytes`; returns their hash. Idempotent.
    pub fn put(&self, bytes: &[u8]) -> Result<Hash> {
        let hash = hash_bytes(bytes);
        let path = self.object_path(&hash);
        if self.check(&hash).is_err() {
            write_atomic(&self.fence, &path, bytes)?;
            read_only(&path)?;
            self.remember(&path, &hash);
        }
        Ok(hash)
    }

    /// Stores what `write` writes into a file (one it may seek in: an MCAP
    /// writer goes back to fill in lengths), so a large artifact is never
    /// held in memory whole: written to a temporary file, then hashed from
    /// disk and renamed into place. Idempotent, as [`Store::put`]. Returns
    /// hash and length.
    pub fn put_written<E: std::fmt::Display>(
        &self,
        write: impl FnOnce(&mut std::io::BufWriter<fs::File>) -> std::result::Result<(), E>,
    ) -> Result<(Hash, u64)> {
        let tmp = temporary(&self.cache.join("objects"), "written");
        self.fence.check(&tmp)?;
        let placed = (|| -> std::result::Result<(Hash, u64), String> {
            let file = fs::File::create(&tmp).map_err(|e| e.to_string())?;
            let mut out = std::io::BufWriter::new(file);
            write(&mut out).map_err(|e| e.to_string())?;
            let file = out.into_inner().map_err(|e| e.to_string())?;
            file.sync_all().map_err(|e| e.to_string())?;
            let len = file.metadata().map_err(|e| e.to_string())?.len();
            let hash = hash_file(&tmp).map_err(|e| e.to_string())?;
            if self.check(&hash).is_ok() {
                fs::remove_file(&tmp).map_err(|e| e.to_string())?;
            } else {
                let path = self.object_path(&hash);
                self.fence.check(&path).map_err(|e| e.to_string())?;
                fs::create_dir_all(path.parent().expect("objects have a directory"))
                    .map_err(|e| e.to_string())?;
                fs::rename(&tmp, &path).map_err(|e| e.to_string())?;
                read_only(&path).map_err(|e| e.to_string())?;
                self.remember(&path, &hash);
            }
            Ok((hash, len))
        })();
        placed.map_err(|message| {
            let _ = fs::remove_file(&tmp);
            Error::Cache {
                path: tmp.clone(),
                message: format!("cannot store an artifact: {message}"),
            }
        })
    }

    /// The bytes of object `hash`, checked against it.
    pub fn get(&self, hash: &str) -> std::result::Result<Vec<u8>, ObjectProblem> {
        let bytes = fs::read(self.object_path(hash)).map_err(|_| ObjectProblem::Missing)?;
        if hash_bytes(&bytes) == hash {
            Ok(bytes)
        } else {
            Err(ObjectProblem::Corrupted)
        }
    }

    /// Whether object `hash` is present and intact.
    pub fn check(&self, hash: &str) -> std::result::Result<(), ObjectProblem> {
        if hash.len() != 64 {
            return Err(ObjectProblem::Missing);
        }
        match self.file_hash(&self.object_path(hash)) {
            Err(_) => Err(ObjectProblem::Missing),
            Ok(h) if h == hash => Ok(()),
            Ok(_) => Err(ObjectProblem::Corrupted),
        }
    }

    fn manifest_path(&self, stage: &str) -> PathBuf {
        self.cache.join("manifests").join(format!("{stage}.json"))
    }

    /// The stage's manifest; `Err` with a description if it exists but
    /// cannot be read (it is then treated as absent).
    pub fn manifest(&self, stage: &str) -> std::result::Result<Option<Manifest>, String> {
        let path = self.manifest_path(stage);
        match fs::read(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("cannot read {}: {e}", path.display())),
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(|e| format!("{} is corrupted: {e}", path.display())),
        }
    }

    pub fn write_manifest(&self, m: &Manifest) -> Result<()> {
        let bytes = serde_json::to_vec_pretty(m).expect("manifests serialise");
        write_atomic(&self.fence, &self.manifest_path(&m.stage), &bytes)
    }

    fn key_path(&self, key: &str) -> Option<PathBuf> {
        let hex = key.len() == 64 && key.bytes().all(|b| b.is_ascii_hexdigit());
        hex.then(|| {
            let dir = self.cache.join("keys").join(&key[..2]);
            dir.join(format!("{}.json", &key[2..]))
        })
    }

    /// Records a computation under its cache key, so that any later run or
    /// sweep point with the same inputs takes its result.
    pub fn remember_key(&self, m: &Manifest) -> Result<()> {
        let path = self.key_path(&m.key).ok_or_else(|| Error::Cache {
            path: self.cache.join("keys"),
            message: format!("{:?} is not a cache key", m.key),
        })?;
        write_atomic(
            &self.fence,
            &path,
            &serde_json::to_vec(m).expect("manifests serialise"),
        )
    }

    /// The computation recorded under `key`, if any (one that cannot be
    /// read counts as none: it is computed again and rewritten).
    pub fn recall(&self, key: &str) -> Option<Manifest> {
        let bytes = fs::read(self.key_path(key)?).ok()?;
        serde_json::from_slice::<Manifest>(&bytes)
            .ok()
            .filter(|m| m.key == key)
    }

    /// The cache keys with a recorded computation.
    pub fn keys(&self) -> Vec<Hash> {
        let mut out = Vec::new();
        for dir in fs::read_dir(self.cache.join("keys"))
            .into_iter()
            .flatten()
            .flatten()
        {
            let prefix = dir.file_name().to_string_lossy().into_owned();
            for entry in fs::read_dir(dir.path()).into_iter().flatten().flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                if let Some(rest) = name.strip_suffix(".json") {
                    out.push(format!("{prefix}{rest}"));
                }
            }
        }
        out.sort();
        out
    }

    /// Forgets the computation recorded under `key`; returns the bytes freed.
    pub fn forget_key(&self, key: &str) -> Result<u64> {
        let Some(path) = self.key_path(key) else {
            return Ok(0);
        };
        let bytes = fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        if !path.exists() {
            return Ok(0);
        }
        self.fence.remove_file(&path)?;
        Ok(bytes)
    }

    /// What differs between `results/<stage>/` and the manifest's outputs:
    /// copies missing or unlike their objects, and files no run of the
    /// stage wrote (outputs of entries since removed from the inventory,
    /// temporary files of a killed run, hand-made files).
    pub fn published_problems(&self, m: &Manifest) -> Vec<PublishProblem> {
        let dir = self.results.join(&m.stage);
        let mut problems: Vec<PublishProblem> = m
            .outputs
            .iter()
            .filter_map(|o| {
                let path = dir.join(&o.name);
                // A link to the object is checked with the object (the
                // engine checks every output object), not hashed twice.
                if o.hash.len() == 64 && self.linked_to_object(&path, &o.hash) {
                    return None;
                }
                match self.file_hash(&path) {
                    Err(_) => Some(PublishProblem::Missing(o.name.clone())),
                    Ok(h) if h != o.hash => Some(PublishProblem::Changed(o.name.clone())),
                    Ok(_) => None,
                }
            })
            .collect();
        let listed: HashSet<&str> = m.outputs.iter().map(|o| o.name.as_str()).collect();
        problems.extend(
            files_under(&dir)
                .into_iter()
                .filter(|name| !listed.contains(name.as_str()))
                .map(PublishProblem::Stray),
        );
        problems
    }

    /// Makes `results/<stage>/` hold exactly the manifest's outputs: copies
    /// those missing or unlike their objects, removes files no run of the
    /// stage wrote. Returns what it repaired.
    pub fn publish(&self, m: &Manifest) -> Result<Vec<PublishProblem>> {
        self.repair(m, self.published_problems(m))
    }

    /// Removes the files under `results/<stage>/` that no run of the stage
    /// wrote, leaving its outputs as they are; returns (files, bytes) freed.
    pub fn prune(&self, m: &Manifest) -> Result<(usize, u64)> {
        let strays: Vec<PublishProblem> = self
            .published_problems(m)
            .into_iter()
            .filter(|p| matches!(p, PublishProblem::Stray(_)))
            .collect();
        let dir = self.results.join(&m.stage);
        let bytes = strays
            .iter()
            .filter_map(|p| fs::metadata(dir.join(p.name())).ok())
            .map(|md| md.len())
            .sum();
        Ok((self.repair(m, strays)?.len(), bytes))
    }

    fn repair(&self, m: &Manifest, problems: Vec<PublishProblem>) -> Result<Vec<PublishProblem>> {
        let dir = self.results.join(&m.stage);
        for problem in &problems {
            let path = dir.join(problem.name());
            match problem {
                PublishProblem::Stray(_) => self.fence.remove_file(&path)?,
                PublishProblem::Missing(name) | PublishProblem::Changed(name) => {
                    let out = m.outputs.iter().find(|o| &o.name == name);
                    let hash = out.map(|o| o.hash.as_str()).unwrap_or_default();
                    self.check(hash).map_err(|p| Error::Cache {
                        path: path.clone(),
                        message: format!(
                            "its cache object is {}; run `pipeline run {} --force`",
                            match p {
                                ObjectProblem::Missing => "missing",
                                ObjectProblem::Corrupted => "corrupted",
                            },
                            m.stage
                        ),
                    })?;
                    link_atomic(&self.fence, &self.object_path(hash), &path)?;
                }
            }
        }
        remove_empty_dirs(&dir);
        Ok(problems)
    }

    /// Names of every stage with a manifest.
    pub fn manifests(&self) -> Vec<String> {
        let mut out: Vec<String> = fs::read_dir(self.cache.join("manifests"))
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                e.file_name()
                    .to_str()?
                    .strip_suffix(".json")
                    .map(str::to_owned)
            })
            .collect();
        out.sort();
        out
    }

    /// Removes every object not in `keep` and every stray temporary file;
    /// returns how many files and bytes were freed. Never looks outside the
    /// cache directory.
    pub fn collect_garbage(&self, keep: &HashSet<Hash>) -> Result<(usize, u64)> {
        let (mut files, mut bytes) = (0, 0);
        let objects = self.cache.join("objects");
        for dir in fs::read_dir(&objects)
            .map_err(|e| Error::io(&objects, "list", e))?
            .flatten()
        {
            let prefix = dir.file_name().to_string_lossy().into_owned();
            for entry in fs::read_dir(dir.path()).into_iter().flatten().flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                if !keep.contains(&format!("{prefix}{name}")) {
                    bytes += entry.metadata().map(|m| m.len()).unwrap_or(0);
                    self.fence.remove_file(&entry.path())?;
                    files += 1;
                }
            }
        }
        Ok((files, bytes))
    }

    /// Removes the temporary files a killed run left anywhere in the
    /// results directory: beside the objects (a streamed artifact's
    /// `.written.tmp-…`), the manifests, the keys, the published copies
    /// and the sweeps' records. Walks with a stack of its own, never
    /// following a link, so neither the tree's depth nor a link out of it
    /// reaches anything outside. Returns (files, bytes).
    pub fn remove_temporaries(&self) -> Result<(usize, u64)> {
        let (mut files, mut bytes) = (0, 0);
        for path in self.temporaries() {
            bytes += fs::symlink_metadata(&path).map(|m| m.len()).unwrap_or(0);
            self.fence.remove_file(&path)?;
            files += 1;
        }
        Ok((files, bytes))
    }

    /// Every temporary file of [`write_atomic`] or [`Store::put_written`]
    /// below the results directory, sorted.
    pub fn temporaries(&self) -> Vec<PathBuf> {
        let mut found = Vec::new();
        let mut dirs = vec![self.results.clone()];
        while let Some(dir) = dirs.pop() {
            for entry in fs::read_dir(&dir).into_iter().flatten().flatten() {
                let Ok(kind) = entry.file_type() else {
                    continue;
                };
                if kind.is_dir() {
                    dirs.push(entry.path());
                } else if kind.is_file() && is_temporary(&entry.file_name().to_string_lossy()) {
                    found.push(entry.path());
                }
            }
        }
        found.sort();
        found
    }

    /// Removes a stage's manifest and published outputs (a stage no longer declared).
    pub fn forget(&self, stage: &str) -> Result<()> {
        self.fence.remove_file(&self.manifest_path(stage))?;
        self.fence.remove_dir_all(&self.results.join(stage))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_round_trip_and_corruption_is_caught() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let h = store.put(b"modal frequencies").unwrap();
        assert_eq!(store.get(&h).unwrap(), b"modal frequencies");
        assert_eq!(store.put(b"modal frequencies").unwrap(), h);
        fs::write(store.object_path(&h), b"modal frequencie").unwrap();
        assert_eq!(store.get(&h), Err(ObjectProblem::Corrupted));
        assert_eq!(store.check(&"0".repeat(64)), Err(ObjectProblem::Missing));
    }

    /// A cached run trusts a file whose stat is unchanged; any write
    /// changes that, and `status --verify` trusts nothing.
    #[test]
    fn an_object_edited_in_place_is_caught_by_its_fingerprint_or_by_verify() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let h = store.put(b"closed-loop poles").unwrap();
        assert_eq!(store.check(&h), Ok(()));
        store.save_fingerprints().unwrap();
        // A fresh store reads the fingerprints back.
        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.check(&h), Ok(()));
        let path = store.object_path(&h);
        let when = fs::metadata(&path).unwrap().modified().unwrap();
        let mut perms = fs::metadata(&path).unwrap().permissions();
        #[allow(clippy::permissions_set_readonly_false)]
        perms.set_readonly(false);
        fs::set_permissions(&path, perms).unwrap();
        // Same length, new bytes: the modification time moves.
        fs::write(&path, b"closed-loop zeros").unwrap();
        assert_eq!(store.check(&h), Err(ObjectProblem::Corrupted));
        // Same length and the old time put back: the stat looks unchanged,
        // so only hashing finds it, as a read or `status --verify` does.
        fs::write(&path, b"closed-loop gains").unwrap();
        fs::File::options()
            .write(true)
            .open(&path)
            .unwrap()
            .set_modified(when)
            .unwrap();
        let fooled = Store::open(dir.path()).unwrap();
        assert_eq!(fooled.check(&h), Ok(()), "a stat-equal file is trusted");
        assert_eq!(fooled.get(&h), Err(ObjectProblem::Corrupted));
        fooled.verify_thoroughly();
        assert_eq!(fooled.check(&h), Err(ObjectProblem::Corrupted));
    }

    /// Publishing checks a hard link against its object's fingerprint
    /// from this run (one stat); a copy, even of the same bytes, is not a
    /// link, and an object this run has not seen is stat'ed itself.
    #[cfg(unix)]
    #[test]
    fn a_published_link_is_known_by_its_objects_fingerprint_and_a_copy_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let h = store.put(b"gain margins").unwrap();
        let (link, copy) = (dir.path().join("link.json"), dir.path().join("copy.json"));
        fs::hard_link(store.object_path(&h), &link).unwrap();
        fs::write(&copy, b"gain margins").unwrap();
        assert!(store.linked_to_object(&link, &h) && !store.linked_to_object(&copy, &h));
        store.save_fingerprints().unwrap();
        // A new run has seen nothing yet: the same answers by two stats.
        let store = Store::open(dir.path()).unwrap();
        let seen = |s: &Store| {
            s.fingerprints
                .known
                .lock()
                .unwrap()
                .values()
                .any(|f| f.current)
        };
        assert!(!seen(&store));
        assert!(store.linked_to_object(&link, &h) && !store.linked_to_object(&copy, &h));
        assert_eq!(store.check(&h), Ok(()));
        assert!(seen(&store) && store.linked_to_object(&link, &h));
        assert!(!store.linked_to_object(&dir.path().join("gone.json"), &h));
    }

    #[test]
    fn garbage_collection_keeps_what_is_referenced() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let keep = store.put(b"keep").unwrap();
        let drop = store.put(b"drop").unwrap();
        let (files, bytes) = store
            .collect_garbage(&HashSet::from([keep.clone()]))
            .unwrap();
        assert_eq!((files, bytes), (1, 4));
        assert!(store.check(&keep).is_ok());
        assert_eq!(store.check(&drop), Err(ObjectProblem::Missing));
    }

    #[test]
    fn atomic_writes_leave_no_temporary_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a/b.txt");
        let fence = Fence::around(dir.path()).unwrap();
        write_atomic(&fence, &path, b"one").unwrap();
        write_atomic(&fence, &path, b"two").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"two");
        assert_eq!(fs::read_dir(dir.path().join("a")).unwrap().count(), 1);
    }
}
