//! The TDMS reader on arbitrary bytes: it must return, never panic, hang
//! or allocate what a header declares.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = stages::formats::tdms::read("fuzz.tdms", data);
});
