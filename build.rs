//! Links the `pipeline` binary as a position-dependent executable on
//! x86-64 Linux (`-no-pie`).
//!
//! A position-independent executable is relocated by the dynamic loader at
//! every start: for this binary (polars, faer, plotters and their vtables)
//! that is about 79,000 relative relocations, each first write to a page a
//! copy-on-write fault, and it made starting the process 3.8 ms of a
//! cached `pipeline run all`'s 13 ms (`docs/benchmarks.md`). Linked at a
//! fixed address the loader has 3 relocations left and the process starts
//! in under 2 ms more than `/bin/true`. The cost is that the executable's
//! own image is not placed at a random address (its heap, stack and shared
//! libraries still are): a trade a batch tool for lab data can make.
//! Elsewhere (other systems, other architectures) the default is kept.
//!
//! It also hashes the code each stage runs (`pipeline/sources.rs`) into
//! `$OUT_DIR/stage_sources.rs`, which the engine puts into every stage's
//! cache key.

// The library compiles the same file for its tests, which use what the
// build script does not.
#[allow(dead_code)]
#[path = "pipeline/sources.rs"]
mod sources;

use std::path::Path;

/// `STAGE_SOURCES`: each stage's name and the hash of its code.
fn write_stage_sources() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tree = sources::Tree::read(root).expect("the workspace's sources are readable");
    let mut table = String::from(
        "/// Each stage's name and the hash of the code it runs (`pipeline/sources.rs`),\n\
         /// written by `build.rs`.\npub const STAGE_SOURCES: &[(&str, u64)] = &[\n",
    );
    for (stage, hash) in tree.hashes() {
        table.push_str(&format!("    (\"{stage}\", 0x{hash:016x}),\n"));
    }
    table.push_str("];\n");
    let out =
        Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("stage_sources.rs");
    std::fs::write(out, table).expect("OUT_DIR is writable");
    for watched in [
        "stages/src",
        "pipeline/run",
        "pipeline/artifact.rs",
        "pipeline/sources.rs",
    ] {
        println!("cargo:rerun-if-changed={watched}");
    }
}

fn main() {
    write_stage_sources();
    let var = |name: &str| std::env::var(name).unwrap_or_default();
    let linux_gnu_x86_64 = var("CARGO_CFG_TARGET_OS") == "linux"
        && var("CARGO_CFG_TARGET_ENV") == "gnu"
        && var("CARGO_CFG_TARGET_ARCH") == "x86_64";
    if linux_gnu_x86_64 {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
