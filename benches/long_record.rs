//! A long hammer record through `pipeline run all` (issue goal: a
//! 1,000,000-sample, three-column CSV, about 33 MB, with peak memory under
//! 600 MB and at most three times its size added to `results/`).
//!
//! Not a criterion benchmark: one run takes tens of seconds and what is
//! measured is memory and disk, not a distribution of times. The shipped
//! study is run first in the same process as the reference, then the same
//! study with the long record added. Peak memory is the child's `VmHWM`
//! (`/proc/<pid>/status`, Linux), read until it exits; disk is every file
//! under `results/`, a file with several links counted once.
//!
//! `cargo bench --bench long_record` (release profile).

use stages::random::SplitMix64;
use std::collections::HashSet;
use std::fmt::Write as _;
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

const SAMPLES: usize = 1_000_000;
const RATE_HZ: f64 = 25_600.0;

/// A deterministic stream of standard normal deviates (Box–Muller on
/// SplitMix64), so every run writes the same file.
struct Noise(SplitMix64);

impl Noise {
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.0.uniform().max(1e-300), self.0.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// A tip impact 10 ms in and the first mode ringing down, with sensor noise,
/// printed as a data logger would (six significant digits).
fn long_record() -> String {
    let mut noise = Noise(SplitMix64(14));
    let mut csv = String::with_capacity(34 << 20);
    csv.push_str("time_s,force_N,sensor_V\n");
    for k in 0..SAMPLES {
        let t = k as f64 / RATE_HZ;
        let pulse = 40.0 * (-((t - 0.01) / 2e-4).powi(2)).exp();
        let ring = if t > 0.01 {
            2.0 * (-3.0 * (t - 0.01)).exp() * (2.0 * std::f64::consts::PI * 11.5 * (t - 0.01)).sin()
        } else {
            0.0
        };
        let force = pulse + 0.02 * noise.normal();
        let sensor = ring + 5e-4 * noise.normal();
        let _ = writeln!(csv, "{t:.9},{force:.6e},{sensor:.6e}");
    }
    csv
}

fn copy_tree(from: &Path, to: &Path) {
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
fn disk_bytes(dir: &Path) -> u64 {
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

/// `pipeline run all` in `project`: wall seconds, peak memory, results bytes.
fn run_all(project: &Path) -> (f64, u64, u64) {
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .current_dir(project)
        .args(["run", "all"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut peak = 0;
    while child.try_wait().unwrap().is_none() {
        peak = peak.max(high_water(child.id()).unwrap_or(0));
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let seconds = started.elapsed().as_secs_f64();
    assert!(
        child.wait().unwrap().success(),
        "run all failed in {}",
        project.display()
    );
    (seconds, peak, disk_bytes(&project.join("results")))
}

fn main() {
    // `cargo bench` passes `--bench`; a plain `cargo test` of the benches
    // must not spend a minute here.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shipped = tempfile::tempdir().unwrap();
    for d in ["configs", "raw_data"] {
        copy_tree(&root.join(d), &shipped.path().join(d));
    }
    let long = tempfile::tempdir().unwrap();
    for d in ["configs", "raw_data"] {
        copy_tree(&root.join(d), &long.path().join(d));
    }
    let csv = long_record();
    std::fs::write(long.path().join("raw_data/hammer/long.csv"), &csv).unwrap();
    let config = long.path().join("configs/default.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &config,
        format!(
            "{text}\n[[hammer]]\nfile = \"hammer/long.csv\"\nimpact_m = 0.32\n\
             responses = [{{ column = \"sensor_V\", unit = \"V\" }}]\n"
        ),
    )
    .unwrap();
    let mb = |b: u64| b as f64 / 1e6;
    let (t0, m0, d0) = run_all(shipped.path());
    println!(
        "shipped study:        {t0:6.2} s, peak {:7.1} MB, results {:7.1} MB",
        mb(m0),
        mb(d0)
    );
    let (t1, m1, d1) = run_all(long.path());
    println!(
        "with the long record: {t1:6.2} s, peak {:7.1} MB, results {:7.1} MB",
        mb(m1),
        mb(d1)
    );
    let input = csv.len() as u64;
    println!(
        "the record: {} samples, {:.1} MB; it added {:.1} MB to results/ ({:.2}× its size; goal ≤ 3×) \
         and {:.1} MB of peak memory (goal: a peak under 600 MB)",
        SAMPLES,
        mb(input),
        mb(d1.saturating_sub(d0)),
        d1.saturating_sub(d0) as f64 / input as f64,
        mb(m1.saturating_sub(m0)),
    );
}
