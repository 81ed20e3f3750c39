//! `pipeline bench`: the paper's Tables II and III, measured on this
//! machine. (§8.3 of the paper introduces Table II as "Table I".)
//!
//! Table II times the true H∞ norm against the analytical bound (8.7) at
//! 120 elements (the paper: 7.188 s against 0.016 s in MATLAB, 2005);
//! Table III the static design with its verification at 20, 60 and 120
//! elements, and the dynamic (DGKF) controller for the same γ with the
//! default `[dynamic]` settings: its design on the truncated model, the
//! γ-iteration, and its true norm on the full model. The cases, with the
//! config's patches, are `stages::control::cases`; each time is the median of
//! repeated runs. The criterion benchmarks (`cargo bench -p stages --bench
//! hinf`) time the same cases with statistics.

use crate::error::{Error, Result};
use crate::progress::format_seconds as seconds;
use stages::beam::piezo::PiezoConfig;
use stages::control::cases::{self, DesignCase, NormCase, TABLE_II_ELEMENTS, TABLE_III_ELEMENTS};
use std::io::Write;
use std::time::Instant;

/// The median time of `f` in seconds over enough runs to fill about
/// `budget` seconds (at least 3, at most 1000), and its last result.
fn median<T>(budget: f64, mut f: impl FnMut() -> stages::Result<T>) -> Result<(f64, T)> {
    let start = Instant::now();
    let mut last = f().map_err(stage)?;
    let first = start.elapsed().as_secs_f64();
    let runs = ((budget / first.max(1e-9)) as usize).clamp(3, 1000);
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        last = f().map_err(stage)?;
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    Ok((times[times.len() / 2], last))
}

fn stage(source: stages::Error) -> Error {
    Error::Stage {
        stage: "bench",
        source,
    }
}

/// Prints both tables to `out`.
pub fn run(piezo: &PiezoConfig, out: &mut dyn Write) -> Result<()> {
    let io = |e| Error::Io {
        path: "stdout".into(),
        action: "write",
        source: e,
    };
    let case = NormCase::new(piezo).map_err(stage)?;
    let (bound_s, bound) = median(0.2, || case.bound())?;
    let (fast_s, fast) = median(0.5, || case.fast_norm())?;
    let (reference_s, reference) = median(1.0, || case.reference_norm())?;
    writeln!(
        out,
        "Table II: the H∞ norm at n = {TABLE_II_ELEMENTS} elements ({} modes, open loop)",
        case.loop_.modes.len()
    )
    .map_err(io)?;
    writeln!(out, "  {:<36} {:>12} {:>16}", "method", "time", "H∞ norm").map_err(io)?;
    for (name, t, v) in [
        (
            "true norm, reference (level sets)",
            reference_s,
            reference.value,
        ),
        ("true norm, fast (certified)", fast_s, fast.value),
        ("analytical bound (8.7)", bound_s, bound),
    ] {
        writeln!(out, "  {name:<36} {:>12} {v:>16.9e}", seconds(t)).map_err(io)?;
    }
    writeln!(
        out,
        "  fast/reference speed-up {:.0}×, bound/reference {:.0}×",
        reference_s / fast_s,
        reference_s / bound_s
    )
    .map_err(io)?;
    writeln!(out).map_err(io)?;
    writeln!(
        out,
        "Table III: static design and its verification (γ = half the open loop's norm)"
    )
    .map_err(io)?;
    writeln!(
        out,
        "  {:>8} {:>6} {:>12} {:>14} {:>14} {:>14}",
        "elements", "modes", "time", "γ", "gain", "true norm"
    )
    .map_err(io)?;
    let cfg = cases::table_iii_config();
    let mut dynamic_rows = Vec::new();
    for elements in TABLE_III_ELEMENTS {
        let case = DesignCase::new(elements, piezo, &cfg).map_err(stage)?;
        let (t, (g, n)) = median(0.5, || case.static_design())?;
        writeln!(
            out,
            "  {elements:>8} {:>6} {:>12} {:>14.6e} {:>14.6e} {:>14.6e}",
            case.loop_.modes.len(),
            seconds(t),
            case.gamma,
            g[(0, 0)],
            n.value
        )
        .map_err(io)?;
        let (t_design, k) = median(1.0, || case.dynamic_design())?;
        let (t_optimal, best) = median(2.0, || case.gamma_iteration())?;
        let (t_verify, certified) = median(1.0, || case.full_model_check(&k))?;
        dynamic_rows.push((
            elements,
            case.truncation.kept,
            case.truncation.dropped_norm,
            t,
            t_design,
            certified,
            t_optimal,
            best.gamma_star,
            t_verify,
        ));
    }
    writeln!(out).map_err(io)?;
    writeln!(
        out,
        "Table III: the dynamic (DGKF) controller for the same γ (ρ = ε = {} of the open loop's norm, dynamic.modes = {})",
        cfg.rho, cfg.modes
    )
    .map_err(io)?;
    writeln!(
        out,
        "  {:>8} {:>6} {:>12} {:>12} {:>14} {:>8} {:>12} {:>14} {:>12}",
        "elements",
        "kept",
        "‖G−G_r‖∞",
        "design",
        "true norm",
        "×static",
        "γ-iteration",
        "γ*",
        "full check"
    )
    .map_err(io)?;
    for (elements, kept, dropped, t_static, t_design, certified, t_optimal, star, t_verify) in
        dynamic_rows
    {
        writeln!(
            out,
            "  {elements:>8} {kept:>6} {dropped:>12.3e} {:>12} {:>14.6e} {:>8.1} {:>12} {star:>14.6e} {:>12}",
            seconds(t_design),
            certified.true_norm.value,
            t_design / t_static,
            seconds(t_optimal),
            seconds(t_verify),
        )
        .map_err(io)?;
    }
    Ok(())
}
