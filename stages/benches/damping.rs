//! The damping fit on a 1601-line trace (issue goal: under 100 ms), for
//! both objectives, and the Duhamel recursion for 21 modes × 1,000,000
//! samples (goal: under 50 ms), with one model evaluation per bin as the
//! fit's unit of work.

use criterion::{Criterion, criterion_group, criterion_main};
use faer::c64;
use stages::beam::fem::{self, BeamConfig};
use stages::beam::modal::{self, ModalConfig};
use stages::beam::piezo::{self, PiezoConfig};
use stages::dynamics::{ModalLoop, Mode, RayleighDamping, SensorChain};
use stages::fitting::damping::{self, DampingConfig, Objective, Params};
use stages::formats::response::{FrequencyResponse, Role};
use std::hint::black_box;

fn model() -> ModalLoop {
    let m = fem::run(&BeamConfig::paper(20)).unwrap();
    let modes = modal::run(&m, &ModalConfig::default()).unwrap();
    let piezo = PiezoConfig::pzt5a_at_root();
    let bonded = piezo::BondedModes::of(&m, modes.eigenvalues.len(), &piezo).unwrap();
    let beam = piezo::Beam {
        model: &m,
        modes: &modes,
        piezo: &piezo,
        bonded: Some(&bonded),
    };
    ModalLoop::collocated(&beam).unwrap()
}

/// 1601 log-spaced lines, 5 Hz to 5 kHz, with 1 % complex noise.
fn trace(model: &ModalLoop, chain: &SensorChain) -> FrequencyResponse {
    let p = Params {
        rayleigh: RayleighDamping {
            alpha1_per_s: 1.5,
            alpha2_s: 2.0e-6,
        },
        gain: 150.0,
        point_gain: None,
        stiffness_scale: 1.04,
        mode_scales: Vec::new(),
        residual: 0.0,
    };
    let n = 1601;
    // Uniform on [−½, ½) from the project's deterministic generator.
    let mut noise = stages::random::SplitMix64(7);
    let mut uniform = || 0.5 * noise.symmetric();
    let freq: Vec<f64> = (0..n)
        .map(|k| 5.0 * 1000f64.powf(k as f64 / (n - 1) as f64))
        .collect();
    let h: Vec<c64> = freq
        .iter()
        .map(|&f| {
            damping::response(model, chain, &p, f, 0.0)
                * (c64::new(uniform(), uniform()) * 0.02 + 1.0)
        })
        .collect();
    FrequencyResponse::complex("bench.dat", Role::OpenLoop, None, freq, &h)
}

fn benches(c: &mut Criterion) {
    let (m, chain) = (model(), SensorChain::paper());
    let trace = trace(&m, &chain);
    let t = [damping::Measured::through_loop(&trace)];
    let mut g = c.benchmark_group("damping");
    g.sample_size(20);
    g.bench_function("fit_1601_lines_peaks", |b| {
        b.iter(|| {
            damping::fit(
                black_box(&m),
                &chain,
                black_box(&t),
                &DampingConfig::default(),
            )
            .unwrap()
        });
    });
    let band = DampingConfig {
        objective: Objective::Band,
        ..DampingConfig::default()
    };
    g.bench_function("fit_1601_lines_band", |b| {
        b.iter(|| damping::fit(black_box(&m), &chain, black_box(&t), &band).unwrap());
    });
    g.finish();

    let mut g = c.benchmark_group("duhamel");
    g.sample_size(10);
    let force: Vec<f64> = (0..1_000_000)
        .map(|k| if (100..130).contains(&k) { 100.0 } else { 0.0 })
        .collect();
    let modes: Vec<Mode> = (1..=21)
        .map(|i| Mode {
            omega: 70.0 * (i * i) as f64,
            zeta: 0.01,
        })
        .collect();
    let weights: Vec<f64> = (0..21).map(|i| 1.0 / (1 + i) as f64).collect();
    g.bench_function("superposed_21_modes_1m_samples", |b| {
        b.iter(|| {
            stages::dynamics::duhamel::superposed_response(
                &modes,
                &weights,
                4e-5,
                black_box(&force),
            )
        });
    });
    g.bench_function("per_mode_histories_21_modes_1m_samples", |b| {
        b.iter(|| {
            let mut tip = 0.0;
            for mode in &modes {
                let (x, _) =
                    stages::dynamics::duhamel::modal_response(*mode, 4e-5, black_box(&force));
                tip += x[x.len() - 1];
            }
            tip
        });
    });
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
