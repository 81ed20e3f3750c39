//! The hammer-record MCAP reader on arbitrary bytes.
#![no_main]

/// The input budget per file while fuzzing (64 MiB).
const BUDGET: u64 = 64 << 20;

use stages::formats::hammer::{HammerConfig, ResponseColumn, read_mcap};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A budget the fuzzer can pass with small inputs: refusals are
    // explored, and the run stays far below its RSS limit.
    stages::formats::budget::set_limit(BUDGET);
    let cfg = HammerConfig {
        responses: vec![ResponseColumn {
            column: "sensor_V".into(),
            unit: "V".into(),
            measures: Default::default(),
            at_m: None,
        }],
        ..HammerConfig::new("fuzz.mcap", 0.165)
    };
    let _ = read_mcap(&cfg, data);
});
