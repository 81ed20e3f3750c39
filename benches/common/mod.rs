//! What the process-level benchmarks share: a project copied into a
//! temporary directory, and one cold `pipeline run all` measured as a
//! whole (wall time; peak memory from the child's `VmHWM` in
//! `/proc/<pid>/status`, Linux; `results/` on disk, a file with several
//! links counted once).

#![allow(dead_code)]

use std::collections::HashSet;
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}

/// Bytes of every file below `dir`, each inode once.
pub fn disk_bytes(dir: &Path) -> u64 {
    let (mut seen, mut total, mut stack) = (HashSet::new(), 0, vec![dir.to_owned()]);
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let md = e.metadata().unwrap();
            if md.is_dir() {
                stack.push(e.path());
            } else if seen.insert(md.ino()) {
                total += md.len();
            }
        }
    }
    total
}

/// The peak resident memory of process `pid` so far, bytes.
fn high_water(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// `pipeline run all` in `project`: wall seconds, peak memory, results
/// bytes; or, if it fails, its wall seconds and the last line of stderr.
pub fn run_all(project: &Path) -> Result<(f64, u64, u64), (f64, String)> {
    run_target(project, "all")
}

/// `pipeline run <target>` in `project`, measured as [`run_all`].
pub fn run_target(project: &Path, target: &str) -> Result<(f64, u64, u64), (f64, String)> {
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .current_dir(project)
        .args(["run", target])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drained on a thread, so a chatty child never blocks on a full pipe.
    let mut stderr = child.stderr.take().unwrap();
    let drain = std::thread::spawn(move || {
        let mut text = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut text).map(|_| text)
    });
    let mut peak = 0;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        peak = peak.max(high_water(child.id()).unwrap_or(0));
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    let seconds = started.elapsed().as_secs_f64();
    let err = drain.join().unwrap().unwrap_or_default();
    if !status.success() {
        let last = err
            .lines()
            .rfind(|l| l.starts_with("error"))
            .unwrap_or("")
            .to_owned();
        return Err((seconds, last));
    }
    Ok((seconds, peak, disk_bytes(&project.join("results"))))
}
