//! The frequency-response CSV reader on arbitrary bytes.
#![no_main]
use stages::formats::response::{ResponseConfig, Role, read};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let cfg = ResponseConfig::new("fuzz.csv", Role::OpenLoop);
    let _ = read(&cfg, &|_| data.to_vec());
});
