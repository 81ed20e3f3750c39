//! Engine overhead on a fully cached pipeline (issue goal: a cached
//! `pipeline run all` under 50 ms wall). Measured two ways: the engine's
//! freshness checks in process, and the whole binary as a user runs it.

use criterion::{Criterion, criterion_group, criterion_main};
use pipeline::STAGES;
use pipeline::config::LoadedConfig;
use pipeline::engine::{Engine, RunOptions};
use std::path::Path;
use std::process::Command;

fn benches(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let results = tempfile::tempdir().unwrap();
    let config = LoadedConfig::load(&root.join("configs/default.toml")).unwrap();
    let raw = root.join("raw_data");
    let engine = Engine::new(STAGES, &config, &raw, results.path()).unwrap();
    let all = RunOptions::default();
    engine.run(&all, &|_| {}).unwrap();
    let mut g = c.benchmark_group("engine");
    g.bench_function("cached_run_all_in_process", |b| {
        b.iter(|| engine.run(&all, &|_| {}).unwrap());
    });
    g.bench_function("status_in_process", |b| b.iter(|| engine.status(false)));
    let bin = env!("CARGO_BIN_EXE_pipeline");
    g.bench_function("cached_run_all_binary", |b| {
        b.iter(|| {
            let out = Command::new(bin)
                .current_dir(root)
                .args(["--results"])
                .arg(results.path())
                .args(["run", "all"])
                .output()
                .unwrap();
            assert!(out.status.success());
        });
    });
    g.finish();
}

criterion_group!(engine_benches, benches);
criterion_main!(engine_benches);
