//! The hammer-record CSV reader on arbitrary bytes.
#![no_main]
use stages::hammer::{HammerConfig, ResponseColumn, read_csv};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let cfg = HammerConfig {
        file: "fuzz.csv".into(),
        impact_m: 0.33,
        time_column: "time_s".into(),
        force_column: "force_N".into(),
        responses: vec![ResponseColumn { column: "sensor_V".into(), unit: "V".into() }],
        time_tolerance: 0.01,
    };
    let _ = read_csv(&cfg, data);
});
