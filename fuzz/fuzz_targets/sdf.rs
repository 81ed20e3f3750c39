//! The SDF reader on arbitrary bytes: it must return, never panic or hang.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = stages::formats::sdf::read("fuzz.dat", data);
});
