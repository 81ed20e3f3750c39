//! The hammer-record CSV reader on arbitrary bytes.
#![no_main]
use stages::formats::hammer::{HammerConfig, ResponseColumn, read_csv};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let cfg = HammerConfig {
        responses: vec![ResponseColumn {
            column: "sensor_V".into(),
            unit: "V".into(),
            measures: Default::default(),
        }],
        ..HammerConfig::new("fuzz.csv", 0.33)
    };
    let _ = read_csv(&cfg, data);
});
