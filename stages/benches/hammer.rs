//! Hammer-test throughput (issue goals): H1 over 10 hits of 1 s at
//! 25.6 kHz, and pLSCF to order 60 on 4000 lines, each beside a reference
//! measured in the same run: the transforms alone for H1 (the estimate
//! cannot be faster than its FFTs), the one pass over the lines for
//! pLSCF (every order's normal equations come from it).

use criterion::{Criterion, criterion_group, criterion_main};
use faer::c64;
use stages::dynamics::duhamel::{ImpactConfig, superposed_response};
use stages::dynamics::{ModalLoop, Mode, Motion, PointPath};
use stages::fitting::identification::{self, FrfMatrix, IdentificationConfig, plscf::LagSums};
use stages::formats::hammer::{HammerRecord, Measures, Signal};
use stages::hammer::{self, FrfConfig, spectra::Transform};
use std::f64::consts::PI;
use std::hint::black_box;

const RATE_HZ: f64 = 25_600.0;

fn modes() -> Vec<Mode> {
    [
        (12.0, 0.01),
        (75.0, 0.004),
        (210.0, 0.003),
        (410.0, 0.003),
        (680.0, 0.004),
    ]
    .iter()
    .map(|&(hz, zeta)| Mode {
        omega: 2.0 * PI * hz,
        zeta,
    })
    .collect()
}

/// Ten 1 s hits: a 1 ms half-sine, its acceleration, 24-bit-like noise.
fn hits() -> Vec<HammerRecord> {
    let (n, dt) = (RATE_HZ as usize, 1.0 / RATE_HZ);
    let modes = modes();
    let weights = [1.0, -0.8, 0.6, -0.5, 0.4];
    let mut noise = stages::random::SplitMix64(11);
    (0..10)
        .map(|h| {
            let force: Vec<f64> = (0..n)
                .map(|k| {
                    let u = (k as f64 * dt - 0.05) / 1e-3;
                    let pulse = if (0.0..=1.0).contains(&u) {
                        (50.0 + h as f64) * (PI * u).sin()
                    } else {
                        0.0
                    };
                    pulse + 0.01 * noise.symmetric()
                })
                .collect();
            let (_, v) = superposed_response(&modes, &weights, dt, &force);
            HammerRecord {
                file: format!("hit{h}"),
                impact_m: 0.3,
                start_s: 0.0,
                interval_s: dt,
                time_s: (0..n).map(|k| k as f64 * dt).collect(),
                force_n: force,
                responses: vec![Signal {
                    name: "velocity".into(),
                    unit: "m/s".into(),
                    measures: Measures::Velocity,
                    at_m: Some(0.3),
                    values: v.iter().map(|x| x + 1e-6 * noise.symmetric()).collect(),
                }],
            }
        })
        .collect()
}

/// Four points' accelerances on 4000 lines to 2 kHz, 1 % noise.
fn frfs() -> FrfMatrix {
    let modes = modes();
    let n = modes.len();
    let beam = ModalLoop::new(modes, faer::Mat::from_fn(n, 1, |_, _| 1.0)).unwrap();
    let shape = |i: usize, o: usize| ((2 * i + 1) as f64 * PI * (o as f64 + 1.0) / 8.0).sin();
    let mut noise = stages::random::SplitMix64(5);
    let freq_hz: Vec<f64> = (1..=4000).map(|k| 0.25 * k as f64).collect();
    let mut values = Vec::new();
    for &f in &freq_hz {
        for o in 0..4 {
            let path = PointPath {
                force: (0..n).map(|i| shape(i, 0)).collect(),
                sensor: (0..n).map(|i| shape(i, o)).collect(),
                motion: Motion::Acceleration,
            };
            let h = beam.point_frf(&path, c64::new(0.0, 2.0 * PI * f)).unwrap();
            values.push(h * c64::new(1.0 + 0.01 * noise.symmetric(), 0.01 * noise.symmetric()));
        }
    }
    FrfMatrix {
        freq_hz,
        outputs: 4,
        inputs: 1,
        values,
    }
}

fn benches(c: &mut Criterion) {
    let records = hits();
    let cfg = FrfConfig {
        exponential_window_s: hammer::WindowChoice::Seconds(0.2),
        ..FrfConfig::default()
    };
    let impact = ImpactConfig::default();
    c.bench_function("h1_10_hits_1s_25k6", |b| {
        b.iter(|| hammer::estimate("p", black_box(&records), &cfg, &impact).unwrap());
    });
    c.bench_function("reference_fft_of_the_20_records", |b| {
        let mut t = Transform::new(records[0].force_n.len(), records[0].interval_s);
        b.iter(|| {
            for r in &records {
                black_box(t.spectrum(&r.force_n));
                black_box(t.spectrum(&r.responses[0].values));
            }
        });
    });
    let m = frfs();
    let id = IdentificationConfig {
        max_order: identification::ModelOrder::Fixed(60),
        ..IdentificationConfig::default()
    };
    c.bench_function("plscf_order_60_4000_lines", |b| {
        b.iter(|| identification::identify(black_box(&m), 2, None, &id).unwrap());
    });
    c.bench_function("reference_lag_sums_one_pass", |b| {
        b.iter(|| LagSums::new(black_box(&m), 60).unwrap());
    });
}

criterion_group! {
    name = hammer_benches;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(hammer_benches);
