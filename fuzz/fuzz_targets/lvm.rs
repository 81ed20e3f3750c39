//! The LVM reader on arbitrary bytes: it must return, never panic or hang.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = stages::formats::lvm::read("fuzz.lvm", data);
});
