//! Where the pipeline may write: a [`Fence`] is a directory, resolved
//! once, and every file the engine writes, links or removes is checked to
//! lie inside it after every link of its directory is resolved.
//!
//! Checking only the results directory and its direct entries (as the
//! engine once did) let a link deeper down (`results/report/figures` → the
//! raw data) carry writes and deletions out of it. The check resolves the
//! parent directory of each path, whatever depth the link is at, before
//! anything is created: `create_dir_all` through a link would otherwise
//! make directories at its target. The last component is not resolved: a
//! rename replaces a link there, and a removal removes the link, neither
//! touching its target.

use crate::engine::resolve;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The directory writes are confined to, and one they must stay out of.
#[derive(Debug, Clone)]
pub struct Fence {
    /// Resolved: every write must resolve inside it.
    inside: PathBuf,
    /// Resolved: no write may resolve inside it (the raw data, for a
    /// fence around everything else).
    outside: Option<PathBuf>,
    /// As the user named it, for messages.
    named: PathBuf,
}

impl Fence {
    /// Writes only below `dir` (the results directory), however links
    /// below it point.
    pub fn around(dir: &Path) -> Result<Fence> {
        Ok(Fence {
            inside: resolve(dir).map_err(|e| Error::io(dir, "resolve", e))?,
            outside: None,
            named: dir.to_owned(),
        })
    }

    /// Writes anywhere but below `raw` (a converted file the user names).
    pub fn all_but(raw: &Path) -> Result<Fence> {
        Ok(Fence {
            inside: PathBuf::from("/"),
            outside: Some(resolve(raw).map_err(|e| Error::io(raw, "resolve", e))?),
            named: raw.to_owned(),
        })
    }

    /// Refuses `path` unless its directory, every link resolved, lies
    /// inside the fence (and outside what it keeps out).
    pub fn check(&self, path: &Path) -> Result<()> {
        // `out.csv` has the parent `""`: the current directory.
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let resolved = resolve(dir).map_err(|e| Error::io(dir, "resolve", e))?;
        let refused = |how: &str| Error::Input {
            path: path.to_owned(),
            message: format!(
                "its directory resolves to {} {how} {}, where the pipeline never writes: \
                 a link below it leads there; remove the link",
                resolved.display(),
                self.named.display()
            ),
        };
        if !resolved.starts_with(&self.inside) {
            return Err(refused("outside the results directory"));
        }
        match &self.outside {
            Some(raw) if resolved.starts_with(raw) => Err(refused("inside the raw-data directory")),
            _ => Ok(()),
        }
    }

    /// `std::fs::remove_file`, checked.
    pub fn remove_file(&self, path: &Path) -> Result<()> {
        self.check(path)?;
        std::fs::remove_file(path).map_err(|e| Error::io(path, "remove", e))
    }

    /// `std::fs::remove_dir_all`, checked; a missing directory is not an
    /// error. A link at `path` itself is removed, not followed.
    pub fn remove_dir_all(&self, path: &Path) -> Result<()> {
        self.check(path)?;
        let removed = match std::fs::symlink_metadata(path) {
            Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(path),
            _ => std::fs::remove_dir_all(path),
        };
        match removed {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, "remove", e)),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn a_link_at_any_depth_cannot_carry_a_write_out_of_the_fence() {
        let dir = tempfile::tempdir().unwrap();
        let (results, raw) = (dir.path().join("results"), dir.path().join("raw"));
        std::fs::create_dir_all(results.join("a/b")).unwrap();
        std::fs::create_dir_all(&raw).unwrap();
        std::os::unix::fs::symlink(&raw, results.join("a/b/c")).unwrap();
        let fence = Fence::around(&results).unwrap();
        fence.check(&results.join("a/b/file")).unwrap();
        fence.check(&results.join("a/new/deeper/file")).unwrap();
        let e = fence
            .check(&results.join("a/b/c/file"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside the results directory"), "{e}");
        let e = fence.check(&results.join("a/b/c/d/e/file")).unwrap_err();
        assert!(e.to_string().contains("remove the link"), "{e}");
        // `..` that climbs out, lexically or through the link.
        assert!(fence.check(&results.join("a/../../raw/file")).is_err());
        assert!(fence.check(&results.join("a/b/c/../file")).is_err());
        // The link itself may be replaced or removed: its directory is inside.
        fence.check(&results.join("a/b/c")).unwrap();
        fence.remove_dir_all(&results.join("a/b/c")).unwrap();
        assert!(raw.exists());
        let all_but = Fence::all_but(&raw).unwrap();
        all_but.check(&results.join("out.csv")).unwrap();
        all_but.check(Path::new("out.csv")).unwrap();
        assert!(all_but.check(&raw.join("out.csv")).is_err());
    }
}
