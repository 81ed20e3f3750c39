//! The lab files under the raw-data directory that no config entry reads,
//! which `pipeline status` lists as `git status` lists untracked files: a
//! measurement copied into `raw_data/` changes nothing until an entry
//! reads it, and the user should hear so.
//!
//! A lab file is a regular file whose extension one of the readers takes
//! ([`crate::inspect::LAB_EXTENSIONS`]). The walk is iterative and
//! bounded (depth and entries), follows no link and skips hidden entries,
//! so neither a deep tree nor a link cycle under the raw data drives it.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Directories below the raw-data directory the walk descends.
const MAX_DEPTH: usize = 16;
/// Entries the walk looks at, at most: a raw-data directory holding more
/// is listed in part (a lab's measurements are hundreds, not millions).
const MAX_ENTRIES: usize = 200_000;

/// The lab files under `root` whose canonical paths are not in `read`,
/// relative to `root` with `/` between components, sorted.
pub fn unread(root: &Path, read: &BTreeSet<PathBuf>) -> Vec<String> {
    let Ok(root) = root.canonicalize() else {
        return Vec::new();
    };
    let mut found = Vec::new();
    walk(&root, |path, _| {
        if is_lab_file(path) && !read.contains(path) {
            found.push(relative(&root, path));
        }
    });
    found.sort();
    found
}

/// The canonical paths of the lab files `stages` read under `raw` with
/// `config` (their declared raw inputs): what `status` leaves off its
/// list and `add` refuses to add again.
pub fn read_by(
    stages: &[crate::stage::Stage],
    config: &crate::config::Config,
    raw: &Path,
) -> BTreeSet<PathBuf> {
    stages
        .iter()
        .flat_map(|s| (s.raw_inputs)(config))
        .filter_map(|r| raw.join(&r.path).canonicalize().ok())
        .collect()
}

/// Each regular file under `root` (canonical) with its metadata: the
/// bounded walk that follows no link and skips hidden entries.
pub fn walk(root: &Path, mut visit: impl FnMut(&Path, &std::fs::Metadata)) {
    let mut pending = vec![(root.to_owned(), 0usize)];
    let mut seen = 0usize;
    while let Some((dir, depth)) = pending.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            seen += 1;
            if seen > MAX_ENTRIES {
                return;
            }
            let path = entry.path();
            let hidden = entry.file_name().to_string_lossy().starts_with('.');
            // `file_type` does not follow links: a link is neither.
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if hidden {
                continue;
            } else if kind.is_dir() && depth < MAX_DEPTH {
                pending.push((path, depth + 1));
            } else if let (true, Ok(meta)) = (kind.is_file(), entry.metadata()) {
                visit(&path, &meta);
            }
        }
    }
}

fn is_lab_file(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    crate::inspect::LAB_EXTENSIONS
        .iter()
        .any(|l| l.eq_ignore_ascii_case(ext))
}

pub fn relative(root: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path);
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    parts.join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_lab_files_no_entry_reads_are_listed() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        for f in [
            "a/read.csv",
            "a/new.DAT",
            "b/c/deep.uff",
            "notes.md",
            ".hidden/x.csv",
            "a/.x.mat",
        ] {
            let path = root.join(f);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, b"x").unwrap();
        }
        let read = BTreeSet::from([root.join("a/read.csv").canonicalize().unwrap()]);
        assert_eq!(unread(root, &read), ["a/new.DAT", "b/c/deep.uff"]);
        assert!(unread(&root.join("missing"), &read).is_empty());
    }

    #[cfg(unix)]
    #[test]
    fn a_link_cycle_and_a_deep_tree_end_the_walk() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::os::unix::fs::symlink(root, root.join("loop")).unwrap();
        let mut deep = root.to_path_buf();
        for _ in 0..(MAX_DEPTH + 4) {
            deep.push("d");
        }
        std::fs::create_dir_all(&deep).unwrap();
        std::fs::write(deep.join("too_deep.csv"), b"x").unwrap();
        std::fs::write(root.join("top.csv"), b"x").unwrap();
        assert_eq!(unread(root, &BTreeSet::new()), ["top.csv"]);
    }
}
