//! The HP ASCII export reader (a `.TXT` of values and its `.X` of
//! abscissas) on arbitrary bytes: the first byte says where the `.TXT`
//! ends and the `.X` begins.
#![no_main]
use stages::formats::response::{RealTrace, ResponseConfig, Role, read};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&split, rest)) = data.split_first() else {
        return;
    };
    let cut = usize::from(split) * rest.len() / 255;
    let (txt, x) = rest.split_at(cut);
    let mut cfg = ResponseConfig::new("fuzz.TXT", Role::OpenLoop);
    cfg.holds = Some(RealTrace::DbMagnitude);
    let _ = read(&cfg, &|f| if f.ends_with(".X") { x.to_vec() } else { txt.to_vec() });
});
