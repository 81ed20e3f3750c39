//! The HP ASCII export reader (a `.TXT` of values and its `.X` of
//! abscissas) on arbitrary bytes: the first byte says where the `.TXT`
//! ends and the `.X` begins.
#![no_main]

/// The input budget per file while fuzzing (64 MiB).
const BUDGET: u64 = 64 << 20;

use stages::formats::response::{RealTrace, ResponseConfig, Role, read};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A budget the fuzzer can pass with small inputs: refusals are
    // explored, and the run stays far below its RSS limit.
    stages::formats::budget::set_limit(BUDGET);
    let Some((&split, rest)) = data.split_first() else {
        return;
    };
    let cut = usize::from(split) * rest.len() / 255;
    let (txt, x) = rest.split_at(cut);
    let mut cfg = ResponseConfig::new("fuzz.TXT", Role::OpenLoop);
    cfg.holds = Some(RealTrace::DbMagnitude);
    let _ = read(&cfg, &|f| if f.ends_with(".X") { x.to_vec() } else { txt.to_vec() });
});
