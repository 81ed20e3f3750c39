//! Sweep throughput on the shipped study (issue 19's benchmark): points per
//! second for a sweep that changes only `gains.gammas` (the stages after
//! `model` run; the beam, the fit and everything else come from the
//! cache) and for one that changes the beam (`beam.thickness_m`: every
//! stage but the report), at 20 and 120 elements; and what each point adds
//! to the cache, printed beside.
//!
//! Each measured iteration is a batch of new points (never seen by the
//! cache) run as `pipeline sweep` runs them: two at once on the two cores.
//! The reference, measured in the same run, is the same batch again: fully
//! cached, the sweep's own cost per point.

use criterion::{Criterion, criterion_group, criterion_main};
use pipeline::sweep::Sweep;
use pipeline::sweep::plan::Plan;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Points per measured batch.
const BATCH: usize = 2;

fn du(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(e.path()),
                _ => total += e.metadata().map_or(0, |m| m.len()),
            }
        }
    }
    total
}

/// The batch `n` of the sweep `kind`: `BATCH` values never used before.
fn batch_file(dir: &Path, kind: &str, n: usize) -> std::path::PathBuf {
    let values: Vec<String> = (0..BATCH)
        .map(|k| {
            let i = (n * BATCH + k + 1) as f64;
            match kind {
                "gammas" => format!("[{}]", 2.0 + i * 1e-3),
                _ => format!("{}", 0.0015494 * (1.0 + i * 1e-4)),
            }
        })
        .collect();
    let key = if kind == "gammas" {
        "gains.gammas"
    } else {
        "beam.thickness_m"
    };
    let path = dir.join(format!("{kind}_{n}.toml"));
    let text = format!(
        "base = \"base.toml\"\n[grid]\n\"{key}\" = [{}]\n",
        values.join(", ")
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn benches(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let raw = root.join("raw_data");
    let shipped = std::fs::read_to_string(root.join("configs/default.toml")).unwrap();
    let mut g = c.benchmark_group("sweep_shipped_study");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(1))
        .measurement_time(Duration::from_secs(1));
    for elements in [20, 120] {
        let dir = tempfile::tempdir().unwrap();
        let base = shipped.replace("elements = 20\n", &format!("elements = {elements}\n"));
        std::fs::write(dir.path().join("base.toml"), base).unwrap();
        let results = dir.path().join("results");
        for kind in ["gammas", "beam"] {
            let batches = AtomicUsize::new(0);
            let before = AtomicUsize::new(0);
            let run = |n: usize| {
                let file = batch_file(dir.path(), kind, n);
                let plan = Plan::load(&file, &dir.path().join("base.toml")).unwrap();
                let sweep = Sweep::open(&plan, &raw, &results, 0..plan.len()).unwrap();
                let tally = sweep.run(0..plan.len(), 2, &|_, _| {}).unwrap();
                assert!(tally.failed.is_empty(), "{:?}", tally.failed);
                tally
            };
            // The base's shared stages, cached before the clock starts.
            run(1000);
            before.store(du(&results) as usize, Ordering::Relaxed);
            g.bench_function(
                format!("{elements}_elements_{kind}_{BATCH}_new_points"),
                |b| {
                    b.iter_custom(|iters| {
                        let started = Instant::now();
                        for _ in 0..iters {
                            let t = run(batches.fetch_add(1, Ordering::Relaxed));
                            assert_eq!(t.computed, BATCH);
                        }
                        started.elapsed()
                    });
                },
            );
            let done = batches.load(Ordering::Relaxed);
            let added = du(&results) as f64 - before.load(Ordering::Relaxed) as f64;
            // Nothing to report for a benchmark left out by a filter.
            if done > 0 {
                eprintln!(
                    "{elements} elements, {kind}: {:.2} MB of cache per point over {} points",
                    added / (done * BATCH) as f64 / 1e6,
                    done * BATCH
                );
            }
            g.bench_function(
                format!("{elements}_elements_{kind}_{BATCH}_cached_points"),
                |b| {
                    b.iter(|| {
                        let t = run(0);
                        assert_eq!(t.cached, BATCH);
                    });
                },
            );
        }
    }
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
