//! The paper's Tables II and III on this machine: the analytical bound
//! against the true norm at 120 elements (goals: bound under 20 µs, fast
//! true norm under 5 ms, both at least 100× faster than the reference),
//! the static design with its verification at 20, 60 and 120 elements
//! (goal: under 10 ms at 120), the dynamic (DGKF) controller for the same
//! γ with the default `[dynamic]` settings (goal: under 1 s at 120; the
//! static design is the reference measured in the same run), and the
//! placement sweep (1000 positions × 5 modes, goal: under 100 ms).

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use stages::dynamics::RayleighDamping;
use stages::fem::{self, BeamConfig};
use stages::hinf::dynamic::{self, DynamicConfig};
use stages::hinf::{self, ModalLoop, design, norm};
use stages::modal::{self, ModalConfig};
use stages::piezo::PiezoConfig;
use stages::placement::{self, PlacementConfig};
use std::hint::black_box;

const DAMPING: RayleighDamping = RayleighDamping {
    alpha1_per_s: 1.5,
    alpha2_s: 2.0e-6,
};

fn paper_loop(elements: usize) -> ModalLoop {
    design::nominal_loop(
        &BeamConfig::paper(elements),
        &PiezoConfig::pzt5a_at_root(),
        &DAMPING,
    )
    .unwrap()
}

/// Gain design for a γ at half the open loop's norm, and its certificate.
fn design_and_verify(l: &ModalLoop, gamma: f64) -> f64 {
    let g = hinf::static_gain(l.damping().as_ref(), l.input.as_ref(), gamma).unwrap();
    norm::fast_norm(l, g.as_ref()).unwrap().value
}

fn benches(c: &mut Criterion) {
    let l = paper_loop(120);
    let p = l.pairs();
    let zero = Mat::<f64>::zeros(p, p);
    let open = norm::fast_norm(&l, zero.as_ref()).unwrap().value;
    let gain = hinf::static_gain(l.damping().as_ref(), l.input.as_ref(), 0.5 * open).unwrap();
    let mut g = c.benchmark_group("table_ii_120_elements");
    g.bench_function("bound", |b| {
        b.iter(|| hinf::hinf_bound(black_box(&l).bound_matrix().unwrap().as_ref()).unwrap())
    });
    g.bench_function("fast_norm_open_loop", |b| {
        b.iter(|| norm::fast_norm(black_box(&l), zero.as_ref()).unwrap())
    });
    g.bench_function("fast_norm_closed_loop", |b| {
        b.iter(|| norm::fast_norm(black_box(&l), gain.as_ref()).unwrap())
    });
    g.sample_size(10);
    let (a, bb, cc) = norm::first_order(&l, zero.as_ref());
    g.bench_function("reference_norm_open_loop", |b| {
        b.iter(|| norm::reference_norm(a.as_ref(), bb.as_ref(), cc.as_ref()).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("table_iii_static_design");
    for elements in [20, 60, 120] {
        let l = paper_loop(elements);
        let open = norm::fast_norm(&l, zero.as_ref()).unwrap().value;
        g.bench_function(format!("{elements}_elements"), |b| {
            b.iter(|| design_and_verify(black_box(&l), 0.5 * open))
        });
    }
    g.finish();

    let cfg = DynamicConfig::default();
    let mut g = c.benchmark_group("table_iii_dynamic_design");
    g.sample_size(10);
    for elements in [20, 60, 120] {
        let l = paper_loop(elements);
        let open = norm::fast_norm(&l, zero.as_ref()).unwrap().value;
        let (rho, eps, gamma) = (cfg.rho * open, cfg.epsilon * open, 0.5 * open);
        g.bench_function(format!("{elements}_elements_at_gamma"), |b| {
            b.iter(|| {
                let (design, _) = dynamic::truncate(black_box(&l), cfg.modes).unwrap();
                dynamic::synthesize(&design, rho, eps, gamma).unwrap()
            })
        });
        g.bench_function(format!("{elements}_elements_gamma_iteration"), |b| {
            b.iter(|| {
                let (design, _) = dynamic::truncate(black_box(&l), cfg.modes).unwrap();
                dynamic::optimal(&design, rho, eps, cfg.tolerance).unwrap()
            })
        });
        let (design, t) = dynamic::truncate(&l, cfg.modes).unwrap();
        let k = dynamic::synthesize(&design, rho, eps, gamma).unwrap();
        g.bench_function(format!("{elements}_elements_full_model_check"), |b| {
            b.iter(|| dynamic::certify(black_box(&l), &design, &t, k.clone(), None).unwrap())
        });
    }
    g.finish();

    let model = fem::run(&BeamConfig::paper(20)).unwrap();
    let modes = modal::run(&model, &ModalConfig::default()).unwrap();
    let piezo = PiezoConfig::pzt5a_at_root();
    let mut g = c.benchmark_group("placement");
    g.bench_function("sweep_1000_positions_5_modes", |b| {
        b.iter(|| {
            placement::sweep(
                &model,
                &modes,
                &piezo,
                &DAMPING,
                &PlacementConfig::default(),
            )
            .unwrap()
        })
    });
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
