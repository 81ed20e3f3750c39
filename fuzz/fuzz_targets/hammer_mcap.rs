//! The hammer-record MCAP reader on arbitrary bytes.
#![no_main]
use stages::formats::hammer::{HammerConfig, ResponseColumn, read_mcap};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let cfg = HammerConfig {
        responses: vec![ResponseColumn {
            column: "sensor_V".into(),
            unit: "V".into(),
            measures: Default::default(),
        }],
        ..HammerConfig::new("fuzz.mcap", 0.165)
    };
    let _ = read_mcap(&cfg, data);
});
