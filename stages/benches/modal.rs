//! Modal analysis timings (issue goals: all modes at 120 elements under
//! 5 ms; the lowest 20 at 2000 elements under 100 ms). The dense solver at
//! 2000 elements is the reference the banded one is measured against.

use criterion::{Criterion, criterion_group, criterion_main};
use stages::fem::{self, BeamConfig};
use stages::modal::{self, ModalConfig, Solver};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("modal");
    let m120 = fem::run(&BeamConfig::paper(120)).unwrap();
    let all = ModalConfig {
        modes: None,
        solver: Solver::Dense,
        figure_modes: 4,
    };
    g.bench_function("dense_all_modes_120_elements", |b| {
        b.iter(|| modal::run(black_box(&m120), &all).unwrap())
    });
    let m2000 = fem::run(&BeamConfig::paper(2000)).unwrap();
    let low = |solver| ModalConfig {
        modes: Some(20),
        solver,
        figure_modes: 4,
    };
    g.bench_function("banded_20_modes_2000_elements", |b| {
        b.iter(|| modal::run(black_box(&m2000), &low(Solver::Banded)).unwrap())
    });
    g.sample_size(10);
    g.bench_function("dense_20_modes_2000_elements", |b| {
        b.iter(|| modal::run(black_box(&m2000), &low(Solver::Dense)).unwrap())
    });
    g.finish();
    let mut g = c.benchmark_group("fem");
    g.bench_function("assemble_2000_elements", |b| {
        b.iter(|| fem::run(black_box(&BeamConfig::paper(2000))).unwrap())
    });
    g.finish();
}

criterion_group!(modal_benches, benches);
criterion_main!(modal_benches);
