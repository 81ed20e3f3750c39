//! Modal analysis timings (issue goals: all modes at 120 elements under
//! 5 ms; the lowest 20 at 2000 elements under 100 ms). The dense solver at
//! 2000 elements is the reference the banded one is measured against.
//! Beyond the goals: mode counts that used to fail (30 and 200 modes, where
//! the subspace block lost rank) and `auto` with every mode on a mesh where
//! the lowest are recomputed by the banded solver.

use criterion::{Criterion, criterion_group, criterion_main};
use stages::beam::fem::{self, BeamConfig};
use stages::beam::modal::{self, ModalConfig, Solver};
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
        b.iter(|| modal::run(black_box(&m120), &all).unwrap());
    });
    let m2000 = fem::run(&BeamConfig::paper(2000)).unwrap();
    let low = |solver| ModalConfig {
        modes: Some(20),
        solver,
        figure_modes: 4,
    };
    g.bench_function("banded_20_modes_2000_elements", |b| {
        b.iter(|| modal::run(black_box(&m2000), &low(Solver::Banded)).unwrap());
    });
    g.sample_size(10);
    g.bench_function("dense_20_modes_2000_elements", |b| {
        b.iter(|| modal::run(black_box(&m2000), &low(Solver::Dense)).unwrap());
    });
    let m1000 = fem::run(&BeamConfig::paper(1000)).unwrap();
    let m3000 = fem::run(&BeamConfig::paper(3000)).unwrap();
    let banded = |modes| ModalConfig {
        modes: Some(modes),
        solver: Solver::Banded,
        figure_modes: 4,
    };
    g.bench_function("banded_30_modes_1000_elements", |b| {
        b.iter(|| modal::run(black_box(&m1000), &banded(30)).unwrap());
    });
    g.bench_function("banded_200_modes_3000_elements", |b| {
        b.iter(|| modal::run(black_box(&m3000), &banded(200)).unwrap());
    });
    let m399 = fem::run(&BeamConfig::paper(399)).unwrap();
    g.bench_function("auto_all_modes_399_elements", |b| {
        b.iter(|| modal::run(black_box(&m399), &ModalConfig::default()).unwrap());
    });
    g.finish();
    let mut g = c.benchmark_group("fem");
    g.bench_function("assemble_2000_elements", |b| {
        b.iter(|| fem::run(black_box(&BeamConfig::paper(2000))).unwrap());
    });
    g.finish();
}

criterion_group!(modal_benches, benches);
criterion_main!(modal_benches);
