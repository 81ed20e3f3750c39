//! The UFF 58/58b reader on arbitrary bytes: it must return, never panic or hang.
#![no_main]

/// The input budget per file while fuzzing (64 MiB).
const BUDGET: u64 = 64 << 20;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A budget the fuzzer can pass with small inputs: refusals are
    // explored, and the run stays far below its RSS limit.
    stages::formats::budget::set_limit(BUDGET);
    let _ = stages::formats::uff::read("fuzz.uff", data);
});
