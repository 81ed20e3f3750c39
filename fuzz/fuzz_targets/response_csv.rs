//! The frequency-response CSV reader on arbitrary bytes.
#![no_main]
use stages::response::{ResponseConfig, Role, read};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let cfg = ResponseConfig {
        file: "fuzz.csv".into(),
        role: Role::OpenLoop,
        gain: None,
        format: None,
        holds: None,
        trace: 0,
        quantity: None,
    };
    let _ = read(&cfg, &|_| data.to_vec());
});
