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

mod common;

use common::{copy_tree, run_all};
use stages::random::SplitMix64;
use std::fmt::Write as _;
use std::path::Path;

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
    let (t0, m0, d0) = run_all(shipped.path()).expect("the shipped study runs");
    println!(
        "shipped study:        {t0:6.2} s, peak {:7.1} MB, results {:7.1} MB",
        mb(m0),
        mb(d0)
    );
    let (t1, m1, d1) = run_all(long.path()).expect("the study with the long record runs");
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
