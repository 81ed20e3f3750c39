//! The UFF 58/58b reader on arbitrary bytes: it must return, never panic or hang.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = stages::formats::uff::read("fuzz.uff", data);
});
