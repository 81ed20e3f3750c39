//! `pipeline bench`: the paper's Tables II and III, measured on this
//! machine. (§8.3 of the paper introduces Table II as "Table I".)
//!
//! Table II times the true H∞ norm against the analytical bound (8.10) at
//! 120 elements (the paper: 7.188 s against 0.016 s in MATLAB, 2005);
//! Table III the static design with its verification at 20, 60 and 120
//! elements, and the dynamic (DGKF) controller for the same γ with the
//! default `[dynamic]` settings: its design on the truncated model, the
//! γ-iteration, and its true norm on the full model. Each case is the paper's beam, the first PZT pair of the
//! config and its stated Rayleigh damping (α1 = 1.5 1/s, α2 = 2e-6 s when
//! no fit is at hand), every mode of the mesh, in model units. Each time
//! is the median of repeated runs; the criterion benchmarks
//! (`cargo bench --bench hinf`) measure the same cases with statistics.

use crate::error::{Error, Result};
use crate::progress::format_seconds as seconds;
use stages::dynamics::RayleighDamping;
use stages::fem::BeamConfig;
use stages::hinf::dynamic::{self, DynamicConfig};
use stages::hinf::{self, ModalLoop, design, norm};
use stages::piezo::PiezoConfig;
use std::io::Write;
use std::time::Instant;

const DAMPING: RayleighDamping = RayleighDamping {
    alpha1_per_s: 1.5,
    alpha2_s: 2.0e-6,
};

/// The median time of `f` in seconds over enough runs to fill about
/// `budget` seconds (at least 3, at most 1000), and its last result.
fn median<T>(budget: f64, mut f: impl FnMut() -> stages::Result<T>) -> Result<(f64, T)> {
    let stage = |e| Error::Stage {
        stage: "bench",
        source: e,
    };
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

fn paper_loop(elements: usize, piezo: &PiezoConfig) -> Result<ModalLoop> {
    design::nominal_loop(&BeamConfig::paper(elements), piezo, &DAMPING).map_err(|e| Error::Stage {
        stage: "bench",
        source: e,
    })
}

/// Prints both tables to `out`.
pub fn run(piezo: &PiezoConfig, out: &mut dyn Write) -> Result<()> {
    let io = |e| Error::Io {
        path: "stdout".into(),
        action: "write",
        source: e,
    };
    let mut first = piezo.clone();
    first.pairs.truncate(1);
    let l = paper_loop(120, &first)?;
    let zero = l.no_gain();
    let (bound_s, bound) = median(0.2, || hinf::hinf_bound(l.bound_matrix()?.as_ref()))?;
    let (fast_s, fast) = median(0.5, || norm::fast_norm(&l, zero.as_ref()))?;
    let (a, b, c) = norm::first_order(&l, zero.as_ref());
    let (reference_s, reference) = median(1.0, || {
        norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref())
    })?;
    writeln!(
        out,
        "Table II: the H∞ norm at n = 120 elements ({} modes, open loop)",
        l.modes.len()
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
    let cfg = DynamicConfig::default();
    let mut dynamic_rows = Vec::new();
    for elements in [20, 60, 120] {
        let l = paper_loop(elements, &first)?;
        let open = norm::fast_norm(&l, zero.as_ref()).map_err(|e| Error::Stage {
            stage: "bench",
            source: e,
        })?;
        let gamma = (1.0 - stages::hinf::dynamic::DEFAULT_REDUCTION) * open.value;
        let (t, (g, n)) = median(0.5, || {
            let g = hinf::static_gain(l.damping().as_ref(), l.input.as_ref(), gamma)?;
            let n = norm::fast_norm(&l, g.as_ref())?;
            Ok((g[(0, 0)], n.value))
        })?;
        writeln!(
            out,
            "  {elements:>8} {:>6} {:>12} {gamma:>14.6e} {g:>14.6e} {n:>14.6e}",
            l.modes.len(),
            seconds(t)
        )
        .map_err(io)?;
        let (rho, eps) = (cfg.rho * open.value, cfg.epsilon * open.value);
        let (t_design, k) = median(1.0, || {
            let (design, _) = dynamic::truncate(&l, cfg.modes)?;
            dynamic::synthesize(&design, rho, eps, gamma)
        })?;
        let (t_optimal, best) = median(2.0, || {
            let (design, _) = dynamic::truncate(&l, cfg.modes)?;
            dynamic::optimal(&design, rho, eps, cfg.tolerance)
        })?;
        let (design, truncation) = dynamic::truncate(&l, cfg.modes).map_err(|e| Error::Stage {
            stage: "bench",
            source: e,
        })?;
        let (t_verify, certified) = median(1.0, || {
            dynamic::certify(&l, &design, &truncation, k.clone(), None)
        })?;
        dynamic_rows.push((
            elements, truncation, t, t_design, certified, t_optimal, best.gamma, t_verify,
        ));
    }
    writeln!(out).map_err(io)?;
    writeln!(
        out,
        "Table III: the dynamic (DGKF) controller for the same γ (ρ = ε = {} of the open loop's norm, design model {} modes)",
        cfg.rho, cfg.modes
    )
    .map_err(io)?;
    writeln!(
        out,
        "  {:>8} {:>12} {:>12} {:>14} {:>8} {:>12} {:>14} {:>12}",
        "elements", "‖G−G_r‖∞", "design", "true norm", "×static", "γ-iteration", "γ*", "full check"
    )
    .map_err(io)?;
    for (elements, truncation, t_static, t_design, certified, t_optimal, star, t_verify) in
        dynamic_rows
    {
        writeln!(
            out,
            "  {elements:>8} {:>12.3e} {:>12} {:>14.6e} {:>8.1} {:>12} {star:>14.6e} {:>12}",
            truncation.dropped_norm,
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
