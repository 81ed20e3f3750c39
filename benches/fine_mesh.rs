//! `pipeline run all` on fine meshes (issue goals: every stage at every
//! mesh the config accepts; 3000 elements with 50 modes in seconds; time
//! and peak memory stated). The shipped study is run first, in the same
//! process, as the reference; then the shipped config at 1000 and 3000
//! elements, with 50 modes and with every mode. A run that fails is
//! reported with its error, not hidden.
//!
//! Not a criterion benchmark, for the reasons `long_record` gives: one
//! run takes seconds to minutes and memory is what is measured.
//!
//! `cargo bench --bench fine_mesh` (release profile).

mod common;

use common::{copy_tree, run_target};
use std::path::Path;

/// A copy of the shipped project with `beam.elements` and `modal.modes`
/// (none: every mode) set.
fn project(elements: usize, modes: Option<usize>) -> tempfile::TempDir {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    for d in ["configs", "raw_data"] {
        copy_tree(&root.join(d), &dir.path().join(d));
    }
    let config = dir.path().join("configs/default.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    let mut text = text.replacen("elements = 20\n", &format!("elements = {elements}\n"), 1);
    if let Some(m) = modes {
        text = text.replacen("[modal]\n", &format!("[modal]\nmodes = {m}\n"), 1);
    }
    std::fs::write(&config, text).unwrap();
    dir
}

fn main() {
    // `cargo bench` passes `--bench`; a plain `cargo test` of the benches
    // must not spend minutes here.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let mb = |b: u64| b as f64 / 1e6;
    for (elements, modes) in [
        (20, None),
        (1000, Some(50)),
        (3000, Some(50)),
        (1000, None),
        (3000, None),
    ] {
        let dir = project(elements, modes);
        let kept = modes.map_or("every mode".to_owned(), |m| format!("{m} modes"));
        let target = "all";
        match run_target(dir.path(), target) {
            Ok((s, peak, disk)) => println!(
                "{elements:5} elements, {kept:>10}, run {target:5}: {s:7.2} s, peak {:7.1} MB, results {:7.1} MB",
                mb(peak),
                mb(disk)
            ),
            Err((s, error)) => {
                println!("{elements:5} elements, {kept:>10}: fails after {s:.1} s: {error}");
            }
        }
    }
}
