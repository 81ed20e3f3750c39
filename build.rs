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

fn main() {
    let var = |name: &str| std::env::var(name).unwrap_or_default();
    let linux_gnu_x86_64 = var("CARGO_CFG_TARGET_OS") == "linux"
        && var("CARGO_CFG_TARGET_ENV") == "gnu"
        && var("CARGO_CFG_TARGET_ARCH") == "x86_64";
    if linux_gnu_x86_64 {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
