//! The MAT-file reader on arbitrary bytes: it must return, never panic, hang
//! or allocate what a header declares.
#![no_main]

/// The input budget per file while fuzzing (64 MiB).
const BUDGET: u64 = 64 << 20;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A budget the fuzzer can pass with small inputs: refusals are
    // explored, and the run stays far below its RSS limit.
    stages::formats::budget::set_limit(BUDGET);
    let _ = stages::formats::mat::read("fuzz.mat", data);
});
