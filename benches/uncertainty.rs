//! The `uncertainty` stage on the shipped study at 1000 samples (issue 18's
//! benchmark): every design of the shipped config (five static gains, their
//! one chain-safe rescaling, two dynamic controllers) on 1000 loops drawn
//! from the shipped fit's uncertainties, through the paper's sensor chain.
//! The reference, measured in the same run, is the same stage at one
//! sample: the stage's fixed cost (the nominal loop and the cache).

use criterion::{Criterion, criterion_group, criterion_main};
use pipeline::STAGES;
use pipeline::config::LoadedConfig;
use pipeline::engine::{Engine, RunOptions};
use std::path::Path;

fn engine_with(samples: usize, results: &Path) -> (LoadedConfig, std::path::PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("configs/default.toml")).unwrap();
    assert!(
        text.contains("[uncertainty]\nsamples = 200\n"),
        "the shipped config's samples"
    );
    let text = text.replace(
        "[uncertainty]\nsamples = 200\n",
        &format!("[uncertainty]\nsamples = {samples}\n"),
    );
    let config = LoadedConfig::parse(&results.join("bench.toml"), &text).unwrap();
    (config, root.join("raw_data"))
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("uncertainty_shipped_study");
    g.sample_size(10);
    for samples in [1, 1000] {
        let results = tempfile::tempdir().unwrap();
        let (config, raw) = engine_with(samples, results.path());
        let engine = Engine::new(STAGES, &config, &raw, results.path()).unwrap();
        engine.run(&RunOptions::default(), &|_| {}).unwrap();
        let forced = RunOptions {
            targets: vec!["uncertainty".into()],
            force: true,
            downstream: false,
            stop: None,
        };
        g.bench_function(format!("{samples}_samples"), |b| {
            b.iter(|| engine.run(&forced, &|_| {}).unwrap());
        });
    }
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
