//! The frequency-response CSV reader on arbitrary bytes.
#![no_main]

/// The input budget per file while fuzzing (64 MiB).
const BUDGET: u64 = 64 << 20;

use stages::formats::response::{ResponseConfig, Role, read};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A budget the fuzzer can pass with small inputs: refusals are
    // explored, and the run stays far below its RSS limit.
    stages::formats::budget::set_limit(BUDGET);
    let cfg = ResponseConfig::new("fuzz.csv", Role::OpenLoop);
    let _ = read(&cfg, &|_| data.to_vec());
});
