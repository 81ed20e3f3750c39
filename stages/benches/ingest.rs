//! Reading a 1-million-sample hammer record (issue goal: under 0.3 s), with
//! polars' bare CSV parse of the same bytes as the reference: the difference
//! is what validation costs.

use criterion::{Criterion, criterion_group, criterion_main};
use polars::prelude::*;
use stages::formats::hammer::{HammerConfig, Measures, ResponseColumn, read_csv};
use std::hint::black_box;
use std::io::Cursor;

fn record(samples: usize) -> Vec<u8> {
    let mut s = String::from("time_s,force_N,sensor_V\n");
    for i in 0..samples {
        let t = i as f64 * 2e-5;
        s.push_str(&format!(
            "{t:.5},{:.6},{:.6}\n",
            (t * 700.0).sin() * 100.0,
            (t * 300.0).cos()
        ));
    }
    s.into_bytes()
}

fn benches(c: &mut Criterion) {
    let bytes = record(1_000_000);
    let cfg = HammerConfig {
        responses: vec![ResponseColumn {
            column: "sensor_V".into(),
            unit: "V".into(),
            measures: Measures::Sensor,
            at_m: None,
        }],
        ..HammerConfig::new("bench.csv", 0.33)
    };
    let mut g = c.benchmark_group("hammer");
    g.sample_size(20);
    g.bench_function("read_csv_1m_samples", |b| {
        b.iter(|| read_csv(&cfg, black_box(&bytes)).unwrap());
    });
    g.bench_function("polars_parse_only_1m_samples", |b| {
        b.iter(|| {
            CsvReadOptions::default()
                .with_has_header(true)
                .into_reader_with_file_handle(Cursor::new(black_box(&bytes)))
                .finish()
                .unwrap()
        });
    });
    g.finish();
}

criterion_group!(ingest_benches, benches);
criterion_main!(ingest_benches);
