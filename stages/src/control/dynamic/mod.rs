//! The dynamic comparison controller of §8.3: the standard two-Riccati
//! output-feedback H∞ synthesis (Glover–Doyle 1988; Doyle, Glover,
//! Khargonekar, Francis, IEEE TAC 34, 1989) for this generalized plant, in
//! the loop's balanced modal states:
//!
//! ```text
//! ẋ = A x + B w₁ + B u          (disturbance at the actuator)
//! z = [C x; ρ u]                (the differentiated sensor, control effort)
//! y = C x + ε w₂                (the sensor signal with noise)
//! ```
//!
//! with `C = Bᵀ` on the velocities. Scaling `u` by `ρ` and `y` by `ε`
//! makes `D₁₂ = [0; I]` and `D₂₁ = [0, I]`, and `D₁₂ᵀC₁ = 0`, `B₁D₂₁ᵀ = 0`
//! hold, so the DGKF formulas apply as printed: for a `γ`, the stabilizing
//! `X ⪰ 0` of `AᵀX + XA − X(B̃₂B̃₂ᵀ − B₁B₁ᵀ/γ²)X + C₁ᵀC₁ = 0`, the
//! stabilizing `Y ⪰ 0` of its dual, and `ρ(XY) < γ²` give the central
//! controller ([`synthesize`]), and [`optimal`] closes a bracket on the
//! smallest feasible γ, in fewer syntheses than bisection.
//!
//! Why this works where general-purpose tools stall on the FEM model (the
//! issue measured python-control/SLICOT failing its rank tests or running
//! for minutes at 60 elements):
//!
//! - **Scaling.** The states are balanced modal coordinates `(Ωq, q̇)`, so
//!   `A`'s entries are O(ω), not O(ω²), and the weights ρ and ε are given
//!   relative to the open loop's norm, which makes the problem free of the
//!   loop's units.
//! - **Modal truncation with a stated error bound.** The design model keeps
//!   the lowest modes ([`truncate`]). The dropped part `G − G_r` is itself
//!   a collocated modal loop, so its H∞ norm is certified by the fast norm
//!   and stated. The small-gain theorem then says the dropped modes cannot
//!   destabilise the loop when `‖K(I − G_r K)⁻¹‖∞ ‖G − G_r‖∞ < 1`
//!   ([`DynamicDesign::spillover`]). Whatever that product, every controller
//!   is closed around the full model and its true norm computed there.
//! - **Diagnostics.** The rank conditions of the DGKF theorem hold for
//!   positive ρ, ε whenever each mode is damped or moved by a pair; a kept
//!   undamped mode the pairs cannot reach is refused by name. Each Riccati
//!   solution is checked ([`crate::control::riccati`]).

pub mod summary;

use crate::control::chain::feedback::{Controller, Feedback, LoopThrough};
use crate::control::chain::hold::{HeldFor, Hold};
use crate::control::chain::{self, ChainCheck};
use crate::control::hinf::closed_loop::{ClosedLoopConfig, db, grid};
use crate::control::hinf::design::Request;
use crate::control::hinf::modal_static_gain;
use crate::control::norm::{self, Norm};
use crate::control::riccati::{care, care_unless};
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::dynamics::SensorChain;
use crate::error::{Error, Result};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use crate::search::{End, RegulaFalsi};
use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, Side};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, Ordering};

fn stack(blocks: &[&[&Mat<f64>]]) -> Mat<f64> {
    let rows: Vec<usize> = blocks.iter().map(|r| r[0].nrows()).collect();
    let cols: Vec<usize> = blocks[0].iter().map(|b| b.ncols()).collect();
    let (n, m) = (rows.iter().sum(), cols.iter().sum());
    let mut out = Mat::zeros(n, m);
    let mut r0 = 0;
    for (bi, row) in blocks.iter().enumerate() {
        let mut c0 = 0;
        for (bj, b) in row.iter().enumerate() {
            for i in 0..rows[bi] {
                for j in 0..cols[bj] {
                    out[(r0 + i, c0 + j)] = b[(i, j)];
                }
            }
            c0 += cols[bj];
        }
        r0 += rows[bi];
    }
    out
}

/// The central controller for `gamma`, or an error saying which condition
/// fails (then `gamma` is below what this plant allows).
pub fn synthesize(l: &ModalLoop, rho: f64, eps: f64, gamma: f64) -> Result<Controller> {
    match Plant::new(l, rho, eps)?.probe(gamma)? {
        Probe::Feasible(k, _) => Ok(k),
        Probe::Infeasible(why, _) => Err(why),
    }
}

/// The generalized plant for one loop and one pair of weights: what every
/// γ of the iteration shares.
struct Plant {
    a: Mat<f64>,
    /// `B₁B₁ᵀ` and `C₁ᵀC₁` (= `CᵀC`, the differentiated sensor).
    b1b1: Mat<f64>,
    ctc: Mat<f64>,
    /// `B̃₂ = B/ρ`, `C̃₂ = C/ε`.
    b2: Mat<f64>,
    c2: Mat<f64>,
    rho: f64,
    eps: f64,
}

/// What one γ gives.
enum Probe {
    /// The central controller, and `ρ(XY)/γ²` (< 1).
    Feasible(Controller, f64),
    /// Why γ is too small, and `ρ(XY)/γ²` (≥ 1) when `X` and `Y` exist,
    /// which the γ-iteration interpolates.
    Infeasible(Error, Option<f64>),
}

impl Plant {
    fn new(l: &ModalLoop, rho: f64, eps: f64) -> Result<Self> {
        for (key, v) in [("dynamic.rho", rho), ("dynamic.epsilon", eps)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(key, v, "a positive, finite number"));
            }
        }
        refuse_unreachable_undamped(l)?;
        let (a, b, c) = norm::first_order(l, l.no_gain().as_ref());
        let (n, p) = (a.nrows(), l.pairs());
        let b1 = stack(&[&[&b, &Mat::<f64>::zeros(n, p)]]);
        Ok(Plant {
            b1b1: &b1 * b1.transpose(),
            ctc: c.transpose() * &c,
            b2: Mat::from_fn(n, p, |i, j| b[(i, j)] / rho),
            c2: Mat::from_fn(p, n, |i, j| c[(i, j)] / eps),
            a,
            rho,
            eps,
        })
    }

    /// The generalized plant with the sensor chain inside it: the loop's
    /// states followed by the chain's (`lag`, one copy per pair), the
    /// disturbance still at the actuator, and both the measured output
    /// and the performance output the signal after the chain, as the lab
    /// measures it and as every "through the chain" norm is taken. With
    /// a `hold`, the target's hold and computation delay as its all-pass
    /// (`crate::control::chain::hold`) follow the chain on the measured output only (the
    /// controller reads the signal late; the performance is the signal
    /// itself), their states last.
    fn through(l: &ModalLoop, lag: &Lag, hold: Option<&Hold>, rho: f64, eps: f64) -> Result<Self> {
        let ideal = Plant::new(l, rho, eps)?;
        let (_, b, c) = norm::first_order(l, l.no_gain().as_ref());
        let (af, bf, cf) = lag.state_space(l.pairs());
        let p = l.pairs();
        let [ah, bh, ch, dh] = match hold {
            Some(h) => h.state_space(p),
            None => [
                Mat::zeros(0, 0),
                Mat::zeros(0, p),
                Mat::zeros(p, 0),
                Mat::identity(p, p),
            ],
        };
        let (n, nf, nh) = (b.nrows(), af.nrows(), ah.nrows());
        let total = n + nf + nh;
        let drive = &bf * &c;
        let into_hold = &bh * &cf;
        let a = Mat::from_fn(total, total, |i, j| {
            let part = |k: usize| usize::from(k >= n) + usize::from(k >= n + nf);
            match (part(i), part(j)) {
                (0, 0) => ideal.a[(i, j)],
                (1, 0) => drive[(i - n, j)],
                (1, 1) => af[(i - n, j - n)],
                (2, 1) => into_hold[(i - n - nf, j - n)],
                (2, 2) => ah[(i - n - nf, j - n - nf)],
                _ => 0.0,
            }
        });
        let b = Mat::from_fn(total, p, |i, j| if i < n { b[(i, j)] } else { 0.0 });
        let after_chain = Mat::from_fn(p, total, |i, j| {
            if (n..n + nf).contains(&j) {
                cf[(i, j - n)]
            } else {
                0.0
            }
        });
        let late = &dh * &cf;
        let measured = Mat::from_fn(p, total, |i, j| match j {
            j if j < n => 0.0,
            j if j < n + nf => late[(i, j - n)],
            j => ch[(i, j - n - nf)],
        });
        Ok(Plant {
            b1b1: &b * b.transpose(),
            ctc: after_chain.transpose() * &after_chain,
            b2: &b * faer::Scale(1.0 / rho),
            c2: &measured * faer::Scale(1.0 / eps),
            a,
            rho,
            eps,
        })
    }

    /// The DGKF conditions at `gamma`, in the order they are cheapest to
    /// fail: `X ⪰ 0`, then `Y ⪰ 0`, then `ρ(XY) < γ²`.
    fn probe(&self, gamma: f64) -> Result<Probe> {
        if !(gamma.is_finite() && gamma > 0.0) {
            return Err(Error::invalid(
                "dynamic.gamma",
                gamma,
                "a positive, finite number",
            ));
        }
        let g2 = 1.0 / (gamma * gamma);
        // X and Y are independent: side by side when a core is free. Y is
        // abandoned once X fails (at no cost when it has not started), so a
        // probe never does more work than one after the other would.
        let abandon = AtomicBool::new(false);
        let r_x = &self.b2 * self.b2.transpose() - &self.b1b1 * faer::Scale(g2);
        let r_y = self.c2.transpose() * &self.c2 - &self.ctc * faer::Scale(g2);
        let (x, y) = rayon::join(
            || {
                let what = "the H∞ synthesis's X Riccati equation";
                let x = care(what, self.a.as_ref(), r_x.as_ref(), self.ctc.as_ref())
                    .and_then(|s| semidefinite(s.x, "X", gamma));
                if x.is_err() {
                    abandon.store(true, Ordering::Relaxed);
                }
                x
            },
            || {
                let what = "the H∞ synthesis's Y Riccati equation";
                let equation = (self.a.transpose(), r_y.as_ref(), self.b1b1.as_ref());
                care_unless(what, equation, &abandon)
                    .map(|y| y.and_then(|s| semidefinite(s.x, "Y", gamma)))
            },
        );
        let x = match x {
            Ok(x) => x,
            Err(e) => return Ok(Probe::Infeasible(e, None)),
        };
        // Only X's failure abandons Y, and X stands.
        let Some(y) = y else {
            return Err(Error::numerical(
                "the H∞ synthesis",
                "Y abandoned beside a solved X",
            ));
        };
        let y = match y {
            Ok(y) => y,
            Err(e) => return Ok(Probe::Infeasible(e, None)),
        };
        let coupling = (&x * &y)
            .eigenvalues()
            .map_err(|e| Error::numerical("ρ(XY)", format!("{e:?}")))?
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        let ratio = coupling * g2;
        if ratio >= 1.0 {
            let why = Error::numerical(
                "the H∞ synthesis",
                format!(
                    "ρ(XY) = {coupling:e} ≥ γ² = {:e}: γ = {gamma} is too small",
                    gamma * gamma
                ),
            );
            return Ok(Probe::Infeasible(why, Some(ratio)));
        }
        Ok(Probe::Feasible(self.central(&x, &y, gamma)?, ratio))
    }

    /// The central controller from the two solutions (DGKF's formulas).
    fn central(&self, x: &Mat<f64>, y: &Mat<f64>, gamma: f64) -> Result<Controller> {
        let (n, g2) = (self.a.nrows(), 1.0 / (gamma * gamma));
        let f = -(self.b2.transpose() * x);
        let lgain = -(y * self.c2.transpose());
        let mut i_minus = -(y * x) * faer::Scale(g2);
        for i in 0..n {
            i_minus[(i, i)] += 1.0;
        }
        let sv = i_minus
            .singular_values()
            .map_err(|e| Error::numerical("the controller's conditioning", format!("{e:?}")))?;
        let conditioning = sv[0] / sv[sv.len() - 1];
        let z = i_minus.partial_piv_lu().inverse();
        let ak =
            &self.a + &self.b1b1 * x * faer::Scale(g2) + &self.b2 * &f + &z * &lgain * &self.c2;
        // Back to the plant's units: u = ũ/ρ, ỹ = y/ε.
        Ok(Controller {
            gamma,
            a: ak,
            b: -(&z * &lgain) * faer::Scale(1.0 / self.eps),
            c: &f * faer::Scale(1.0 / self.rho),
            conditioning,
        })
    }
}

/// The DGKF rank conditions on the imaginary axis fail exactly for an
/// undamped mode that no pair moves or sees (B and C = Bᵀ share rows).
fn refuse_unreachable_undamped(l: &ModalLoop) -> Result<()> {
    let p = l.pairs();
    let Some((i, m)) = l
        .modes
        .iter()
        .enumerate()
        .find(|(i, m)| m.zeta == 0.0 && (0..p).all(|j| l.input[(*i, j)] == 0.0))
    else {
        return Ok(());
    };
    Err(Error::numerical(
        "the H∞ synthesis",
        format!(
            "mode {} ({:.2} Hz) is undamped and the pairs neither move nor see it: \
             the plant has an uncontrollable, unobservable pole on the imaginary axis \
             (give the modes damping, or leave the mode out of the design model)",
            i + 1,
            m.omega / (2.0 * PI)
        ),
    ))
}

/// `m` when it is positive semidefinite (to rounding), else why `gamma`
/// is too small.
fn semidefinite(m: Mat<f64>, what: &str, gamma: f64) -> Result<Mat<f64>> {
    let ev = m
        .self_adjoint_eigenvalues(Side::Lower)
        .map_err(|e| Error::numerical(what, format!("{e:?}")))?;
    let top = ev.last().copied().unwrap_or(0.0).abs();
    if ev[0] < -1e-9 * top.max(1e-300) {
        return Err(Error::numerical(
            "the H∞ synthesis",
            format!(
                "{what} is not positive semidefinite (eigenvalue {:e}): γ = {gamma} is too small",
                ev[0]
            ),
        ));
    }
    Ok(m)
}

/// The γ-iteration's bracket: `lo` infeasible (0 at first), `hi`
/// feasible, with `ln(ρ(XY)/γ²)` at each end where it is known. That
/// logarithm falls through zero at the optimum when the coupling
/// condition is the one that binds, so the next γ is regula falsi's
/// ([`RegulaFalsi`]) on it, kept half a tolerance inside the bracket;
/// without a value at `lo` (no `X` or `Y` there), or when two steps in a
/// row failed to halve the bracket, it is the midpoint. Each step still
/// closes the bracket on the side the probe falls, so it ends as
/// bisection would, in fewer steps.
fn gamma_bracket(hi: f64, hi_ratio: f64) -> RegulaFalsi {
    RegulaFalsi::new((0.0, None), (hi, Some(hi_ratio.ln())), 2)
}

/// Within `tolerance` of `hi`, or down to adjacent numbers: a tolerance
/// finer than `f64` resolves ends there, where no probe fits between.
fn closed(bracket: &RegulaFalsi, tolerance: f64) -> bool {
    bracket.width() <= tolerance * bracket.hi || bracket.exhausted()
}

/// The next γ, half a tolerance inside the bracket.
fn next_gamma(bracket: &RegulaFalsi, tolerance: f64) -> f64 {
    bracket.next(0.5 * tolerance * bracket.hi)
}

/// A probe of `gamma` into the bracket: a feasible one is its new `hi`.
fn record(bracket: &mut RegulaFalsi, gamma: f64, feasible: bool, ratio: Option<f64>) {
    let end = if feasible { End::Hi } else { End::Lo };
    bracket.record(gamma, ratio.map(f64::ln), end);
}

/// The γ-iteration's result: the optimum and the controller designed a
/// stated margin above it.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum {
    /// The smallest feasible γ, to the iteration's tolerance (the upper
    /// end of its bracket).
    pub gamma_star: f64,
    /// The central controller at `γ*·(1 + margin)`.
    pub controller: Controller,
}

/// The optimal γ to within `tolerance` (relative), and the central
/// controller at `γ*·(1 + margin)`: the upper end is raised from the open
/// loop's norm until feasible, the lower end starts at 0, and a `Bracket`
/// closes in on the edge of feasibility.
///
/// Why a margin: at the bracket's end `I − YX/γ²` is nearly singular
/// (`Controller::conditioning`), so the controller there, and its norm on
/// the full model, depend on where the bracket happened to stop (on the
/// shipped loop 1.380 at one tolerance against 1.018 and 1.120 for
/// SLICOT's central controllers at 1.0001·γ* and 1.00001·γ*). A fixed
/// relative margin makes it a function of the loop and the weights alone,
/// to the tolerance's effect on γ*. With a margin of 0 it is the
/// bracket's own controller, as before.
pub fn optimal(l: &ModalLoop, rho: f64, eps: f64, tolerance: f64, margin: f64) -> Result<Optimum> {
    optimal_near(l, [rho, eps, tolerance, margin], None)
}

/// [`optimal`] with `guess`, a γ expected near the optimum (a smaller
/// design model's γ*), probed first: when the optimum is within the
/// tolerance of it, the iteration ends in two probes instead of a dozen.
/// The bracket it starts is the same kind of bracket, so the result is the
/// optimum to `tolerance` whatever the guess.
fn optimal_near(
    l: &ModalLoop,
    [rho, eps, tolerance, margin]: [f64; 4],
    guess: Option<f64>,
) -> Result<Optimum> {
    if !(tolerance.is_finite() && tolerance > 0.0 && tolerance < 1.0) {
        return Err(Error::invalid(
            "dynamic.tolerance",
            tolerance,
            "a relative tolerance between 0 and 1",
        ));
    }
    if !(margin.is_finite() && (0.0..=1.0).contains(&margin)) {
        return Err(Error::invalid(
            "dynamic.optimal_margin",
            margin,
            "a relative margin above γ* from 0 to 1 (0.01 for 1 %)",
        ));
    }
    let plant = Plant::new(l, rho, eps)?;
    let open = norm::fast_norm(l, l.no_gain().as_ref())?.value;
    optimum_of(&plant, [open, tolerance, margin], guess)
}

/// The γ-iteration on `plant` from `start` up (or from `guess`), and the
/// controller `margin` above its optimum.
fn optimum_of(
    plant: &Plant,
    [start, tolerance, margin]: [f64; 3],
    guess: Option<f64>,
) -> Result<Optimum> {
    let (gamma_star, at_edge) = gamma_iteration(plant, start, tolerance, guess)?;
    if margin == 0.0 {
        return Ok(Optimum {
            gamma_star,
            controller: at_edge,
        });
    }
    // Feasibility is monotone in γ: above a feasible γ every γ is.
    let controller = match plant.probe(gamma_star * (1.0 + margin))? {
        Probe::Feasible(k, _) => k,
        Probe::Infeasible(why, _) => return Err(why),
    };
    Ok(Optimum {
        gamma_star,
        controller,
    })
}

/// `γ*` to `tolerance` and the central controller there.
fn gamma_iteration(
    plant: &Plant,
    start: f64,
    tolerance: f64,
    guess: Option<f64>,
) -> Result<(f64, Controller)> {
    if !(start.is_finite() && start > 0.0) {
        return Err(Error::numerical(
            "the H∞ synthesis",
            format!("the open loop's norm is {start}: no γ-iteration starts from it"),
        ));
    }
    // Half a tolerance either side of the guess: both probes falling as
    // expected close the bracket at once.
    let near = guess
        .filter(|g| g.is_finite() && *g > 0.0)
        .map(|g| [g * (1.0 + 0.5 * tolerance), g * (1.0 - 0.5 * tolerance)]);
    let mut below = None;
    let first = match near {
        Some([above, _]) => match plant.probe(above)? {
            Probe::Feasible(k, ratio) => Some((above, k, ratio)),
            Probe::Infeasible(_, ratio) => {
                below = Some((above, ratio));
                None
            }
        },
        None => None,
    };
    let (hi, mut best, ratio) = match first {
        Some(found) => found,
        None => {
            // Above an infeasible guess when it lies past `start`.
            let from = match below {
                Some((b, _)) if b >= start => 2.0 * b,
                _ => start,
            };
            first_feasible(plant, from)?
        }
    };
    let mut bracket = gamma_bracket(hi, ratio);
    match (below, near) {
        (Some((gamma, ratio)), _) => record(&mut bracket, gamma, false, ratio),
        (None, Some([_, under])) => {
            if let Some(k) = probe_into(plant, &mut bracket, under)? {
                best = k;
                // γ* moved down with the modes, usually by less than the
                // tolerance: a first stride of two closes on one midpoint.
                // Strides widen (×8) before falling back on bisection from 0.
                let mut stride = 2.0 * tolerance;
                while bracket.lo == 0.0 && stride < 0.5 {
                    let gamma = under * (1.0 - stride);
                    if let Some(k) = probe_into(plant, &mut bracket, gamma)? {
                        best = k;
                    }
                    stride *= 8.0;
                }
            }
        }
        (None, None) => {}
    }
    while !closed(&bracket, tolerance) {
        let gamma = next_gamma(&bracket, tolerance);
        if let Some(k) = probe_into(plant, &mut bracket, gamma)? {
            best = k;
        }
    }
    Ok((best.gamma, best))
}

/// The first feasible γ doubling from `from`, its controller and ratio.
fn first_feasible(plant: &Plant, from: f64) -> Result<(f64, Controller, f64)> {
    let mut hi = from;
    for _ in 0..60 {
        match plant.probe(hi)? {
            Probe::Feasible(k, ratio) => return Ok((hi, k, ratio)),
            Probe::Infeasible(..) => hi *= 2.0,
        }
    }
    Err(Error::numerical(
        "the H∞ synthesis",
        format!("no γ up to {hi:e} is feasible: the plant is not stabilizable or detectable"),
    ))
}

/// Probes `gamma` and records it in `bracket`; the controller when
/// feasible.
fn probe_into(plant: &Plant, bracket: &mut RegulaFalsi, gamma: f64) -> Result<Option<Controller>> {
    Ok(match plant.probe(gamma)? {
        Probe::Feasible(k, ratio) => {
            record(bracket, gamma, true, Some(ratio));
            Some(k)
        }
        Probe::Infeasible(_, ratio) => {
            record(bracket, gamma, false, ratio);
            None
        }
    })
}

/// A controller designed with the sensor chain in the plant, and its loop
/// through the chain on the full model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainAware {
    /// The optimum of the γ-iteration on the augmented plant (the norm
    /// taken after the chain).
    pub gamma_star: f64,
    /// The central controller `dynamic.optimal_margin` above it.
    pub controller: Controller,
    pub through_chain: ChainCheck,
    /// The target whose hold and computation delay the design took
    /// (`crate::control::chain::hold`), where `[export]` names one.
    #[serde(default)]
    pub held_for: Option<HeldFor>,
}

/// The central controller `margin` above the optimum of the loop `l`
/// behind `lag` ([`Plant::through`]), checked through the chain on
/// `full`, the whole model; `guess` (the ideal plant's γ*) is probed
/// first, as in [`optimal`].
pub fn chain_aware(
    l: &ModalLoop,
    full: &ModalLoop,
    (lag, hold): (&Lag, Option<&Hold>),
    [rho, eps, tolerance, margin]: [f64; 4],
    guess: Option<f64>,
) -> Result<ChainAware> {
    let plant = Plant::through(l, lag, hold, rho, eps)?;
    let open = norm::fast_norm(l, l.no_gain().as_ref())?.value;
    let optimum = optimum_of(&plant, [open, tolerance, margin], guess)?;
    let through_chain = chain::check(full, Feedback::Controller(&optimum.controller), lag)?;
    Ok(ChainAware {
        gamma_star: optimum.gamma_star,
        controller: optimum.controller,
        through_chain,
        held_for: hold.map(|h| h.target),
    })
}

/// The `[dynamic]` section: the observer-based controller the static
/// design is compared with (§8.3, Table III, Figure 8-4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicConfig {
    /// Whether to design the comparison (on by default).
    #[serde(default = "default_enabled")]
    pub enabled: bool,
    /// The comparison's γ in loop units (the suboptimal controller and the
    /// static gain are designed for it) …
    #[serde(default)]
    pub gamma: Option<f64>,
    /// … or given as a reduction of the open loop's true norm, as in
    /// `gains.reductions`. Without either: 0.5, the γ `pipeline bench` uses.
    #[serde(default)]
    pub reduction: Option<f64>,
    /// Control-effort weight ρ in `z = [ẏ; ρu]`, relative to the open
    /// loop's norm.
    #[serde(default = "default_weight")]
    pub rho: f64,
    /// Sensor-noise weight ε in `y = ẏ + εw₂`, relative to the open loop's
    /// norm.
    #[serde(default = "default_weight")]
    pub epsilon: f64,
    /// Modes of the design model: the lowest ones (all, when the loop has
    /// fewer), or `"auto"` ([`DesignOrder`]).
    #[serde(default)]
    pub modes: DesignOrder,
    /// Relative tolerance of the γ-iteration.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// The reported optimum is designed at `γ*·(1 + optimal_margin)`
    /// ([`optimal`]); γ* itself is reported beside it.
    #[serde(default = "default_optimal_margin")]
    pub optimal_margin: f64,
    /// Also design the paper's own comparison ([`PAPER_GAMMA`],
    /// [`PAPER_WEIGHT`]), beside the configured one.
    #[serde(default = "default_enabled")]
    pub paper: bool,
}

/// The paper's comparison (§8.3, Table III, Figure 8-4): γ = 1.5 in the
/// lab's units …
pub const PAPER_GAMMA: f64 = 1.5;
/// … with ρ = ε = 0.05 of the open loop's norm, the weights at which the
/// shipped loop admits that γ (at the default 0.1 its γ* is 1.85).
pub const PAPER_WEIGHT: f64 = 0.05;

/// The `dynamic` stage's result: the configured comparison and, when
/// asked, the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicStudy {
    pub comparison: ControllerComparison,
    #[serde(default)]
    pub paper: Option<PaperCase>,
}

/// The paper's comparison on this loop, or why the loop refuses it (γ =
/// 1.5 below its γ*, or meaningless in another loop's units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PaperCase {
    Designed(Box<ControllerComparison>),
    Refused(String),
}

/// The configured comparison and, with `dynamic.paper`, the paper's own,
/// whose refusal is a result, not an error.
pub fn study(
    l: &ModalLoop,
    cfg: &DynamicConfig,
    grid_cfg: &ClosedLoopConfig,
    (sensor, hold): (&SensorChain, Option<&Hold>),
) -> Result<DynamicStudy> {
    let paper_cfg = DynamicConfig {
        gamma: Some(PAPER_GAMMA),
        reduction: None,
        rho: PAPER_WEIGHT,
        epsilon: PAPER_WEIGHT,
        ..cfg.clone()
    };
    let wanted = cfg.paper && paper_cfg != *cfg;
    let open = norm::fast_norm(l, l.no_gain().as_ref())?.value;
    let (comparison, paper) = rayon::join(
        || compare(l, cfg, grid_cfg, (sensor, hold)),
        || {
            // A loop whose open norm is already below 1.5 is not in the
            // paper's units (a design in the model's own): nothing to show.
            let units = (PAPER_GAMMA < open).then_some(()).ok_or_else(|| {
                format!(
                    "its open loop's norm, {open:.4e}, is below the paper's γ = {PAPER_GAMMA}: \
                     the loop is not in the paper's units (the lab's sensor volts)"
                )
            });
            wanted.then(|| {
                units.and_then(|()| {
                    compare(l, &paper_cfg, grid_cfg, (sensor, hold)).map_err(|e| e.to_string())
                })
            })
        },
    );
    let paper = paper.map(|r| match r {
        Ok(c) => PaperCase::Designed(Box::new(c)),
        Err(why) => PaperCase::Refused(why),
    });
    Ok(DynamicStudy {
        comparison: comparison?,
        paper,
    })
}

/// What `dynamic.modes` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DesignOrder {
    /// The fewest lowest modes, doubling from [`AUTO_FIRST_ORDER`], whose
    /// controllers (at γ and above γ*) have a small-gain product below 1:
    /// no spillover into the dropped modes can destabilise them.
    #[default]
    Auto,
    /// This many lowest modes.
    Modes(usize),
}

impl std::fmt::Display for DesignOrder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DesignOrder::Auto => f.write_str("auto"),
            DesignOrder::Modes(n) => write!(f, "{n}"),
        }
    }
}

/// Where the automatic order starts.
pub const AUTO_FIRST_ORDER: usize = 4;

impl Serialize for DesignOrder {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            DesignOrder::Auto => s.serialize_str("auto"),
            DesignOrder::Modes(n) => s.serialize_u64(*n as u64),
        }
    }
}

impl<'de> Deserialize<'de> for DesignOrder {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let words = [("auto", DesignOrder::Auto)];
        let expected = "a number of modes or \"auto\"";
        crate::error::number_or_word(d, DesignOrder::Modes, &words, expected)
    }
}

fn default_enabled() -> bool {
    true
}
fn default_weight() -> f64 {
    0.1
}
fn default_optimal_margin() -> f64 {
    0.01
}
fn default_tolerance() -> f64 {
    1e-3
}

/// The reduction used when neither `gamma` nor `reduction` is given.
pub const DEFAULT_REDUCTION: f64 = 0.5;

impl Default for DynamicConfig {
    fn default() -> Self {
        DynamicConfig {
            enabled: true,
            gamma: None,
            reduction: None,
            rho: default_weight(),
            epsilon: default_weight(),
            modes: DesignOrder::Auto,
            tolerance: default_tolerance(),
            optimal_margin: default_optimal_margin(),
            paper: true,
        }
    }
}

impl DynamicConfig {
    /// Checks the comparison's request, weights, design size and tolerance.
    pub fn validate(&self) -> Result<()> {
        self.request()?;
        for (key, v) in [("dynamic.rho", self.rho), ("dynamic.epsilon", self.epsilon)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(key, v, "a positive, finite number"));
            }
        }
        if self.modes == DesignOrder::Modes(0) {
            return Err(Error::invalid(
                "dynamic.modes",
                0,
                "at least one mode in the design model, or \"auto\"",
            ));
        }
        let m = self.optimal_margin;
        if !(m.is_finite() && (0.0..=1.0).contains(&m)) {
            return Err(Error::invalid(
                "dynamic.optimal_margin",
                m,
                "a relative margin above γ* from 0 to 1 (0.01 for 1 %)",
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 0.5) {
            return Err(Error::invalid(
                "dynamic.tolerance",
                self.tolerance,
                "a relative tolerance between 0 and 0.5",
            ));
        }
        Ok(())
    }

    /// The comparison's γ for an open loop of norm `open`.
    pub fn request(&self) -> Result<Request> {
        match (self.gamma, self.reduction) {
            (Some(_), Some(_)) => Err(Error::invalid(
                "dynamic.gamma",
                "both dynamic.gamma and dynamic.reduction",
                "one of them",
            )),
            (Some(g), None) if g.is_finite() && g > 0.0 => Ok(Request::Gamma(g)),
            (Some(g), None) => Err(Error::invalid("dynamic.gamma", g, "a bound γ > 0")),
            (None, r) => {
                let r = r.unwrap_or(DEFAULT_REDUCTION);
                if r.is_finite() && r > 0.0 && r < 1.0 {
                    Ok(Request::Reduction(r))
                } else {
                    Err(Error::invalid(
                        "dynamic.reduction",
                        r,
                        "a fraction of the open-loop norm between 0 and 1 (0.5 for half)",
                    ))
                }
            }
        }
    }
}

/// How the design model was cut from the full one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Truncation {
    pub kept: usize,
    pub of: usize,
    /// `‖G − G_r‖∞`, the certified upper end of the dropped modes' norm
    /// (0 when none is dropped).
    pub dropped_norm: f64,
}

/// The design model of the lowest `modes` modes of `l`, and the certified
/// norm of what it leaves out: the dropped modes form a collocated loop of
/// their own, `G − G_r = Σ bᵢbᵢᵀ s/(s² + 2ζᵢωᵢs + ωᵢ²)`.
pub fn truncate(l: &ModalLoop, modes: usize) -> Result<(ModalLoop, Truncation)> {
    if modes == 0 {
        return Err(Error::invalid(
            "dynamic.modes",
            modes,
            "at least one mode in the design model",
        ));
    }
    let mut order: Vec<usize> = (0..l.modes.len()).collect();
    order.sort_by(|&i, &j| l.modes[i].omega.total_cmp(&l.modes[j].omega));
    let pick = |idx: &[usize]| {
        ModalLoop::new(
            idx.iter().map(|&i| l.modes[i]).collect(),
            Mat::from_fn(idx.len(), l.pairs(), |r, c| l.input[(idx[r], c)]),
        )
    };
    let kept = modes.min(order.len());
    let design = pick(&order[..kept])?;
    let dropped = &order[kept..];
    let moved = dropped
        .iter()
        .any(|&i| (0..l.pairs()).any(|c| l.input[(i, c)] != 0.0));
    let dropped_norm = if moved {
        let d = pick(dropped)?;
        norm::fast_norm(&d, d.no_gain().as_ref())
            .map_err(|e| {
                Error::numerical(
                    "the modal truncation's error bound",
                    format!("the dropped modes' norm: {e}"),
                )
            })?
            .upper
    } else {
        0.0
    };
    Ok((
        design,
        Truncation {
            kept,
            of: l.modes.len(),
            dropped_norm,
        },
    ))
}

/// A dynamic controller and what vouches for it on the full model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicDesign {
    pub controller: Controller,
    /// The full model's closed loop from the actuator disturbance to the
    /// differentiated sensor, certified there ([`crate::control::chain::feedback`]).
    pub true_norm: Norm,
    /// `‖K(I − G_r K)⁻¹‖∞ ‖G − G_r‖∞`: below 1, the small-gain theorem
    /// rules out any destabilising spillover into the dropped modes.
    pub spillover: f64,
    /// The full model closed through the real sensor chain, where the
    /// config has one.
    pub through_chain: Option<ChainCheck>,
}

/// `‖K(I − G_r K)⁻¹‖∞ ‖G − G_r‖∞` (0 when nothing is dropped).
pub fn spillover_product(design: &ModalLoop, t: &Truncation, k: &Controller) -> Result<f64> {
    if t.dropped_norm == 0.0 {
        return Ok(0.0);
    }
    Ok(spillover_gain(design, k)? * t.dropped_norm)
}

/// `‖K(I − G_r K)⁻¹‖∞`: from a disturbance at the design model's output
/// to the controller's output, the channel the dropped modes close.
/// Certified on the modal design model like every closed loop of
/// [`crate::control::chain::feedback`] (`O(modes)` per interval; the dense level-set
/// iteration on its `4·modes` states, [`spillover_gain_dense`], took most
/// of a fine mesh's design and is the tests' reference).
pub fn spillover_gain(design: &ModalLoop, k: &Controller) -> Result<f64> {
    let closed = LoopThrough::new(design, &Lag::none(), Feedback::Controller(k))?;
    Ok(closed.feedback_channel().norm()?.value)
}

/// [`spillover_gain`] by the dense reference norm of the closed loop's
/// first-order realization.
#[cfg(test)]
fn spillover_gain_dense(design: &ModalLoop, k: &Controller) -> Result<f64> {
    let (a, b, c) = norm::first_order(design, design.no_gain().as_ref());
    let (n, p) = (a.nrows(), design.pairs());
    let acl = stack(&[&[&a, &(&b * &k.c)], &[&(&k.b * &c), &k.a]]);
    let bcl = stack(&[&[&Mat::zeros(n, p)], &[&k.b]]);
    let ccl = stack(&[&[&Mat::zeros(p, n), &k.c]]);
    Ok(norm::reference_norm(acl.as_ref(), bcl.as_ref(), ccl.as_ref())?.value)
}

/// Closes `k` around the full model `l` and certifies it there
/// ([`crate::control::chain::feedback`]: the argument principle for stability, branch and
/// bound for the norm, `O(modes)` per frequency interval), and through
/// the chain's lag `lag` when given. `spillover` is its small-gain product
/// ([`spillover_product`]), said if the full model fails.
pub fn certify(
    l: &ModalLoop,
    t: &Truncation,
    k: Controller,
    spillover: f64,
    lag: Option<&Lag>,
) -> Result<DynamicDesign> {
    let fails = |why: String| {
        Error::numerical(
            "the dynamic controller on the full model",
            format!(
                "designed on {} of {} modes, it fails there: {why}. The small-gain product is {spillover:.3} \
                 (≥ 1 does not rule out spillover into the dropped modes): keep more modes \
                 (dynamic.modes) or raise dynamic.rho / dynamic.epsilon",
                t.kept, t.of
            ),
        )
    };
    let ideal = LoopThrough::new(l, &Lag::none(), Feedback::Controller(&k))?;
    let unstable = ideal.unstable_poles().map_err(|e| fails(e.to_string()))?;
    if unstable > 0 {
        return Err(fails(format!(
            "{unstable} closed-loop poles in the right half plane"
        )));
    }
    let true_norm = ideal.norm()?;
    let through_chain = lag
        .map(|f| chain::check(l, Feedback::Controller(&k), f))
        .transpose()?;
    Ok(DynamicDesign {
        controller: k,
        true_norm,
        spillover,
        through_chain,
    })
}

/// The result of the `dynamic` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerComparison {
    pub request: Request,
    /// The comparison's γ, loop units.
    pub gamma: f64,
    /// The open loop's certified norm the relative settings refer to.
    pub open_norm: f64,
    /// ρ and ε in loop units.
    pub rho: f64,
    pub epsilon: f64,
    pub truncation: Truncation,
    /// The static gain for the same γ (8.11)/(8.12) and its true norm.
    #[serde(with = "crate::output::serde_mat")]
    pub static_gain: Mat<f64>,
    pub static_norm: Norm,
    /// The static gain through the real sensor chain, where there is one.
    pub static_through_chain: Option<ChainCheck>,
    /// The central controller for `gamma`.
    pub suboptimal: DynamicDesign,
    /// The central controller at `γ*·(1 + optimal_margin)`.
    pub optimal: DynamicDesign,
    /// The γ-iteration's optimum, to `dynamic.tolerance`.
    pub gamma_star: f64,
    pub optimal_margin: f64,
    /// The design order asked for (`truncation.kept` is the one used).
    pub order: DesignOrder,
    /// The curves are the stage's table and figure (Figure 8-4); its
    /// value, what downstream stages read, leaves them out (they come back
    /// empty).
    #[serde(skip_serializing, default)]
    pub freq_hz: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub open_db: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub static_db: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub suboptimal_db: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub optimal_db: Vec<f64>,
    /// Each controller's norm through the chain against a scale on its
    /// output (central, then optimal), and the open loop's norm there:
    /// the trade-off figure's curves.
    #[serde(skip)]
    pub trade_offs: Vec<chain::TradeOff>,
    #[serde(skip)]
    pub open_through_chain: Option<f64>,
    #[serde(skip)]
    pub required: Option<chain::Required>,
    /// The controller designed with the chain in the plant, where the
    /// config has a chain.
    #[serde(default)]
    pub chain_aware: Option<ChainAware>,
}

/// Runs the `dynamic` stage on the fitted loop `l` (the model stage's):
/// it needs neither the static designs nor their certificates, so it
/// starts as soon as the loop exists.
pub fn compare(
    l: &ModalLoop,
    cfg: &DynamicConfig,
    grid_cfg: &ClosedLoopConfig,
    (sensor, hold): (&SensorChain, Option<&Hold>),
) -> Result<ControllerComparison> {
    let request = cfg.request()?;
    for (key, v) in [("dynamic.rho", cfg.rho), ("dynamic.epsilon", cfg.epsilon)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(
                key,
                v,
                "a positive weight, relative to the open loop's norm",
            ));
        }
    }
    // The gains stage's `open_loop_norm`: the same function of the same
    // loop, so the same number.
    let open = norm::fast_norm(l, l.no_gain().as_ref())?.value;
    let gamma = match request {
        Request::Gamma(v) => v,
        Request::Reduction(r) => (1.0 - r) * open,
    };
    let (rho, eps) = (cfg.rho * open, cfg.epsilon * open);
    let want = Want {
        request,
        gamma,
        rho,
        eps,
        open,
    };
    let designed = design_order(l, cfg, &want)?;
    let lag = Lag::of(sensor);
    let Designed {
        design,
        truncation,
        at_gamma,
        optimum,
        spillover,
    } = designed;
    let gamma_star = optimum.gamma_star;
    // The certificates, and the design with the chain in the plant (on the
    // same design model), are independent: in parallel.
    let settings = [rho, eps, cfg.tolerance, cfg.optimal_margin];
    let ((suboptimal, optimal), chain_aware) = rayon::join(
        || {
            rayon::join(
                || certify(l, &truncation, at_gamma, spillover[0], lag.as_ref()),
                || {
                    certify(
                        l,
                        &truncation,
                        optimum.controller,
                        spillover[1],
                        lag.as_ref(),
                    )
                },
            )
        },
        || {
            lag.as_ref()
                .map(|f| chain_aware(&design, l, (f, hold), settings, Some(gamma_star)))
                .transpose()
        },
    );
    let (suboptimal, optimal, chain_aware) = (suboptimal?, optimal?, chain_aware?);
    let gain = modal_static_gain(l, gamma)?;
    // The trade-offs and the static gain's figures are independent too.
    let ((trade_offs, static_norm), static_through_chain) = rayon::join(
        || {
            rayon::join(
                || match &lag {
                    Some(f) => dynamic_trade_offs(l, f, [&suboptimal, &optimal]),
                    None => Ok((Vec::new(), None)),
                },
                || norm::fast_norm(l, gain.as_ref()),
            )
        },
        || {
            lag.as_ref()
                .map(|f| chain::check(l, Feedback::Gain(gain.as_ref()), f))
                .transpose()
        },
    );
    let ((trade_offs, open_through_chain), static_norm) = (trade_offs?, static_norm?);
    let static_through_chain = static_through_chain?;
    let peaks: Vec<f64> = [&static_norm, &suboptimal.true_norm, &optimal.true_norm]
        .iter()
        .map(|n| n.peak_rad_s / (2.0 * PI))
        .collect();
    let freq = grid(l, grid_cfg, &peaks)?;
    // `T(I − KT)⁻¹` of the full model, the controller in its modal form:
    // O(modes + controller states) per frequency.
    let curve = |k: &Controller| -> Result<Vec<f64>> {
        let closed = LoopThrough::new(l, &Lag::none(), Feedback::Controller(k))?;
        freq.iter()
            .map(|&f| Ok(20.0 * closed.response(2.0 * PI * f).sigma_max()?.log10()))
            .collect()
    };
    Ok(ControllerComparison {
        request,
        gamma,
        open_norm: open,
        rho,
        epsilon: eps,
        truncation,
        open_db: db(l, l.no_gain().as_ref(), &freq)?,
        static_db: db(l, gain.as_ref(), &freq)?,
        suboptimal_db: curve(&suboptimal.controller)?,
        optimal_db: curve(&optimal.controller)?,
        static_gain: gain,
        static_norm,
        static_through_chain,
        suboptimal,
        optimal,
        gamma_star,
        optimal_margin: cfg.optimal_margin,
        order: cfg.modes,
        freq_hz: freq,
        trade_offs,
        open_through_chain,
        required: Some(grid_cfg.required()),
        chain_aware,
    })
}

/// Both controllers' trade-offs through the chain and the open loop's norm
/// there, all three in parallel.
fn dynamic_trade_offs(
    l: &ModalLoop,
    lag: &Lag,
    designs: [&DynamicDesign; 2],
) -> Result<(Vec<chain::TradeOff>, Option<f64>)> {
    let one = |d: &DynamicDesign| match &d.through_chain {
        Some(c) => chain::trade_off(l, Feedback::Controller(&d.controller), lag, c),
        None => Ok(None),
    };
    let zero = l.no_gain();
    let ((a, b), open) = rayon::join(
        || rayon::join(|| one(designs[0]), || one(designs[1])),
        || chain::check(l, Feedback::Gain(zero.as_ref()), lag),
    );
    let curves = [a?, b?].into_iter().flatten().collect();
    Ok((curves, open?.true_norm.map(|n| n.value)))
}

/// What the comparison asks of a design model, in loop units.
struct Want {
    request: Request,
    gamma: f64,
    rho: f64,
    eps: f64,
    open: f64,
}

/// A design model and its two controllers.
struct Designed {
    design: ModalLoop,
    truncation: Truncation,
    /// The central controller at the comparison's γ.
    at_gamma: Controller,
    optimum: Optimum,
    /// Their small-gain products.
    spillover: [f64; 2],
}

impl Designed {
    fn spillover_excluded(&self) -> bool {
        self.spillover.iter().all(|&s| s < 1.0)
    }
}

/// The design model `cfg.modes` asks for: a count as given; `"auto"`
/// doubles the lowest modes kept from [`AUTO_FIRST_ORDER`] until both
/// controllers' small-gain products are below 1 (with every mode kept
/// nothing is dropped and the product is 0, so it ends).
/// Each order's γ-iteration starts from the one before's γ*, which more
/// modes move little.
fn design_order(l: &ModalLoop, cfg: &DynamicConfig, want: &Want) -> Result<Designed> {
    let all = l.modes.len();
    let mut modes = match cfg.modes {
        DesignOrder::Modes(n) => return design_on(l, n, cfg, want, None),
        DesignOrder::Auto => AUTO_FIRST_ORDER.min(all),
    };
    let mut guess = None;
    loop {
        let designed = design_on(l, modes, cfg, want, guess)?;
        if designed.spillover_excluded() || modes >= all {
            return Ok(designed);
        }
        guess = Some(designed.optimum.gamma_star);
        modes = (2 * modes).min(all);
    }
}

/// The design model `cfg.modes` gives for `gamma` (loop units, as `rho`
/// and `eps`), for the benchmarks' cases.
pub(crate) fn design_model(
    l: &ModalLoop,
    cfg: &DynamicConfig,
    [gamma, rho, eps, open]: [f64; 4],
) -> Result<(ModalLoop, Truncation)> {
    let want = Want {
        request: Request::Gamma(gamma),
        gamma,
        rho,
        eps,
        open,
    };
    let d = design_order(l, cfg, &want)?;
    Ok((d.design, d.truncation))
}

/// γ* on the lowest `modes` modes, the check that the comparison's γ is
/// reachable there, and both controllers with their small-gain products.
fn design_on(
    l: &ModalLoop,
    modes: usize,
    cfg: &DynamicConfig,
    want: &Want,
    guess: Option<f64>,
) -> Result<Designed> {
    let (design, truncation) = truncate(l, modes)?;
    let settings = [want.rho, want.eps, cfg.tolerance, cfg.optimal_margin];
    let optimum = optimal_near(&design, settings, guess)?;
    if want.gamma < optimum.gamma_star {
        let why = format!(
            "the optimum γ* = {:.6} of the dynamic design for ρ = {}, ε = {} \
             (lower the weights to reach a smaller γ)",
            optimum.gamma_star, cfg.rho, cfg.epsilon
        );
        return Err(match want.request {
            Request::Gamma(v) => Error::invalid("dynamic.gamma", v, format!("at least {why}")),
            Request::Reduction(r) => Error::invalid(
                "dynamic.reduction",
                r,
                format!(
                    "at most {:.6}, the reduction of {why}",
                    1.0 - optimum.gamma_star / want.open
                ),
            ),
        });
    }
    let at_gamma = synthesize(&design, want.rho, want.eps, want.gamma)?;
    let spillover = [
        spillover_product(&design, &truncation, &at_gamma)?,
        spillover_product(&design, &truncation, &optimum.controller)?,
    ];
    Ok(Designed {
        design,
        truncation,
        at_gamma,
        optimum,
        spillover,
    })
}

impl ControllerComparison {
    /// `freq_hz, open_loop_db, static_db, dynamic_db, dynamic_optimal_db`.
    pub fn table(&self) -> Table {
        let col = |v: &[f64]| Values::F64(v.to_vec());
        Table::new("dynamic_comparison")
            .with("freq_hz", Some("Hz"), col(&self.freq_hz))
            .with("open_loop_db", Some("dB"), col(&self.open_db))
            .with("static_db", Some("dB"), col(&self.static_db))
            .with("dynamic_db", Some("dB"), col(&self.suboptimal_db))
            .with("dynamic_optimal_db", Some("dB"), col(&self.optimal_db))
    }

    /// The dynamic controllers' norm through the chain against a scale on
    /// their output, one panel each, with the margin limits.
    pub fn trade_off_charts(&self) -> Vec<LineChart> {
        let (Some(open), Some(required)) = (self.open_through_chain, self.required) else {
            return Vec::new();
        };
        let names = [
            format!("central dynamic controller, γ = {:.4}", self.gamma),
            format!("optimal dynamic controller ({})", self.optimum_label()),
        ];
        self.trade_offs
            .iter()
            .zip(names)
            .map(|(t, name)| {
                t.chart(&chain::TradeOffMarks {
                    title: format!("Through the sensor chain: {name}"),
                    x_label: "scale on the controller's output",
                    unit: 1.0,
                    required,
                    open_norm: open,
                    chosen: None,
                })
            })
            .collect()
    }

    /// Figure 8-4: the open loop, the static gain and the dynamic
    /// controller for one γ, and the γ-iteration's controller.
    pub fn chart(&self) -> LineChart {
        let line = |v: &[f64]| {
            self.freq_hz
                .iter()
                .copied()
                .zip(v.iter().copied())
                .collect()
        };
        let (lo, hi) = (self.freq_hz[0], self.freq_hz[self.freq_hz.len() - 1]);
        let level = 20.0 * self.gamma.log10();
        LineChart {
            title: format!(
                "Static against dynamic H∞ control, γ = {:.4} (true norms {:.4} and {:.4})",
                self.gamma, self.static_norm.value, self.suboptimal.true_norm.value
            ),
            x_label: "frequency (Hz)".into(),
            y_label: "magnitude (dB, loop units)".into(),
            x_axis: Axis::Log,
            series: vec![
                Series::line("open loop", line(&self.open_db)),
                Series::line("static gain", line(&self.static_db)),
                Series::line("dynamic controller", line(&self.suboptimal_db)),
                Series::line(
                    &format!("dynamic, optimal ({})", self.optimum_label()),
                    line(&self.optimal_db),
                ),
                Series::line(
                    &format!("γ = {:.4}", self.gamma),
                    vec![(lo, level), (hi, level)],
                ),
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Mode;
    use faer::c64;

    fn loop_() -> ModalLoop {
        let modes = (1..=4)
            .map(|i| Mode {
                omega: 10.0 * (i * i) as f64,
                zeta: 0.02,
            })
            .collect();
        ModalLoop::new(modes, Mat::from_fn(4, 1, |i, _| 2.0 + i as f64)).unwrap()
    }

    /// The generalized closed loop, w = [w₁; w₂] → z = [C x; ρ u].
    fn generalized(
        l: &ModalLoop,
        k: &Controller,
        rho: f64,
        eps: f64,
    ) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let (a, b, c) = norm::first_order(l, l.no_gain().as_ref());
        let (nk, p) = (k.a.nrows(), l.pairs());
        let acl = stack(&[&[&a, &(&b * &k.c)], &[&(&k.b * &c), &k.a]]);
        let n = a.nrows();
        let bcl = stack(&[
            &[&b, &Mat::zeros(n, p)],
            &[&Mat::zeros(nk, p), &(&k.b * faer::Scale(eps))],
        ]);
        let ccl = stack(&[
            &[&c, &Mat::zeros(p, nk)],
            &[&Mat::zeros(p, n), &(&k.c * faer::Scale(rho))],
        ]);
        (acl, bcl, ccl)
    }

    /// A chain slow enough to matter on [`loop_`]'s modes (1.6–25 Hz): a
    /// differentiator corner at 60 Hz and a second-order filter at 30 Hz.
    fn slow_chain() -> SensorChain {
        SensorChain {
            differentiator: Some(crate::dynamics::Differentiator {
                gain_s: 0.01,
                corner_hz: 60.0,
            }),
            anti_alias: Some(crate::dynamics::Butterworth {
                order: 3,
                cutoff_hz: 30.0,
            }),
        }
    }

    #[test]
    fn the_lags_state_space_is_the_lag() {
        for chain in [slow_chain(), SensorChain::paper()] {
            let lag = Lag::of(&chain).unwrap();
            let (a, b, c) = lag.state_space(2);
            for w in [0.0, 30.0, 300.0, 3e3, 3e4, 3e5] {
                let f = norm::transfer(a.as_ref(), b.as_ref(), c.as_ref(), w);
                let want = lag.value(c64::new(0.0, w));
                for (i, j) in [(0, 0), (1, 1)] {
                    let err = (f[(i, j)] - want).norm() / want.norm();
                    assert!(
                        err < 64.0 * f64::EPSILON * a.nrows() as f64,
                        "ω = {w}: {err}"
                    );
                }
                assert_eq!(f[(0, 1)].norm(), 0.0, "the pairs' copies do not couple");
            }
        }
    }

    /// Issue 18: a controller designed with the chain in the plant meets
    /// its γ through the chain, which the DGKF theorem promises for the
    /// augmented plant's closed loop (the channel the chain check measures
    /// is one block of it), while the controller designed on the ideal
    /// loop is not bound by anything there.
    #[test]
    fn a_controller_designed_through_the_chain_meets_its_gamma_there() {
        let l = loop_();
        let lag = Lag::of(&slow_chain()).unwrap();
        let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
        let a = chain_aware(
            &l,
            &l,
            (&lag, None),
            [0.1 * open, 0.1 * open, 1e-4, 0.01],
            None,
        )
        .unwrap();
        let check = &a.through_chain;
        assert!(check.stable, "{check:?}");
        let through = check.true_norm.as_ref().unwrap().value;
        assert!(
            through < a.controller.gamma,
            "{through} against γ = {}",
            a.controller.gamma
        );
        crate::assert_close!(a.controller.gamma, 1.01 * a.gamma_star, rel = 1e-12);
        assert_eq!(a.controller.a.nrows(), 2 * l.modes.len() + 4);
    }

    #[test]
    fn the_central_controller_meets_its_gamma_and_a_too_small_gamma_is_refused() {
        let l = loop_();
        let (rho, eps) = (0.1, 0.1);
        let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
        let mut found = None;
        for gamma in [4.0 * open, 2.0 * open, open, 0.5 * open] {
            match synthesize(&l, rho, eps, gamma) {
                Ok(k) => {
                    // The generalized closed loop is stable and below γ:
                    // what the theorem promises, checked independently.
                    let (a, b, c) = generalized(&l, &k, rho, eps);
                    let n = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
                    assert!(n.value < gamma, "γ = {gamma}: {}", n.value);
                    found = Some(k);
                }
                Err(e) => {
                    let msg = e.to_string();
                    assert!(
                        msg.contains("too small") || msg.contains("Riccati"),
                        "{msg}"
                    );
                }
            }
        }
        let k = found.expect("some γ is feasible");
        let (a, b, c) = crate::control::norm::dense::closed_loop(&l, &k);
        let n = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        assert!(n.value < k.gamma);
        // Far below the open loop's norm nothing can be done with this
        // much control penalty.
        let e = synthesize(&l, rho, eps, 1e-6 * open)
            .unwrap_err()
            .to_string();
        assert!(e.contains("too small") || e.contains("Riccati"), "{e}");
        assert!(
            synthesize(&l, -1.0, eps, open)
                .unwrap_err()
                .to_string()
                .contains("dynamic.rho")
        );
    }

    /// The γ-iteration's loop on a model of the conditions: feasible above
    /// `star`, with `ρ(XY)/γ²` from `ratio` where it is known. Returns the
    /// final bracket and the number of probes.
    fn close_in(
        star: f64,
        hi: f64,
        tolerance: f64,
        ratio: impl Fn(f64) -> Option<f64>,
    ) -> (RegulaFalsi, usize) {
        let mut bracket = gamma_bracket(hi, ratio(hi).unwrap());
        let mut probes = 0;
        while !closed(&bracket, tolerance) {
            let gamma = next_gamma(&bracket, tolerance);
            assert!(
                bracket.lo < gamma && gamma < bracket.hi,
                "{gamma} outside {bracket:?}"
            );
            record(&mut bracket, gamma, gamma > star, ratio(gamma));
            probes += 1;
            assert!(probes < 200, "no end: {bracket:?}");
        }
        (bracket, probes)
    }

    #[test]
    fn the_gamma_bracket_closes_on_the_optimum_in_fewer_steps_than_bisection() {
        let tolerance = 1e-3;
        // Bisection from [0, hi] to a relative width of 1e-3 at γ* = hi/7.6
        // takes ⌈log₂(7.6/1e-3)⌉ = 13 probes.
        for (star, power) in [(1.845, 3.0), (1.845, 1.0), (0.02, 6.0), (13.9, 2.0)] {
            let ratio = |g: f64| Some((star / g).powf(power));
            let (b, probes) = close_in(star, 14.0, tolerance, ratio);
            assert!(
                b.lo <= star && star < b.hi && closed(&b, tolerance),
                "{b:?}"
            );
            let bisection = ((14.0 / star) / tolerance).log2().ceil() as usize;
            assert!(probes < bisection, "{probes} probes, bisection {bisection}");
        }
    }

    #[test]
    fn a_tolerance_finer_than_f64_ends_at_adjacent_numbers() {
        for tolerance in [1e-17, f64::MIN_POSITIVE] {
            let (b, probes) = close_in(1.845, 14.0, tolerance, |g| Some((1.845 / g).powi(3)));
            assert!(b.lo <= 1.845 && 1.845 < b.hi, "{b:?}");
            assert!(
                b.hi - b.lo <= 2.0 * f64::EPSILON * b.hi,
                "{b:?} after {probes}"
            );
        }
    }

    #[test]
    fn the_gamma_bracket_bisects_where_the_coupling_is_unknown() {
        // Below γ* no X exists (the X condition binds): no value to
        // interpolate, so every step is the midpoint, and still closes.
        let (star, hi, tolerance) = (2.0, 16.0, 1e-4);
        let ratio = |g: f64| (g > star).then_some(0.5 * (star / g).powi(2));
        let (b, probes) = close_in(star, hi, tolerance, ratio);
        assert!(
            b.lo <= star && star < b.hi && closed(&b, tolerance),
            "{b:?}"
        );
        assert!(probes <= ((hi / star) / tolerance).log2().ceil() as usize + 1);
        // Ends whose logarithms meet (a ratio of exactly 1 below, a
        // feasible end halved to −0 above) give no chord: the midpoint.
        let mut flat = gamma_bracket(4.0, 0.5);
        record(&mut flat, 1.0, false, Some(1.0));
        flat.hi_value = Some(-0.0);
        assert_eq!(next_gamma(&flat, 1e-3), 2.5);
        // A coupling that is zero (X or Y vanishes) has no logarithm
        // either; the bracket still closes.
        let (b, _) = close_in(star, hi, tolerance, |g| {
            Some(if g > star { 0.0 } else { 2.0 })
        });
        assert!(
            b.lo <= star && star < b.hi && closed(&b, tolerance),
            "{b:?}"
        );
    }

    #[test]
    fn a_loop_the_pairs_do_not_reach_has_no_gamma_iteration() {
        let l = loop_();
        let deaf = ModalLoop::new(l.modes.clone(), Mat::zeros(l.modes.len(), l.pairs())).unwrap();
        let e = optimal(&deaf, 0.1, 0.1, 1e-3, 0.01)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("move no mode") && !e.contains("dynamic.gamma"),
            "{e}"
        );
    }

    #[test]
    fn the_gamma_iteration_finds_the_edge_of_feasibility() {
        let l = loop_();
        let (rho, eps) = (0.1, 0.1);
        let found = optimal(&l, rho, eps, 1e-3, 0.0).unwrap();
        let k = found.controller;
        assert_eq!(k.gamma, found.gamma_star);
        // Feasible at the γ found, infeasible 1 % below it.
        assert!(synthesize(&l, rho, eps, k.gamma).is_ok());
        assert!(synthesize(&l, rho, eps, 0.99 * k.gamma).is_err());
        let (a, b, c) = generalized(&l, &k, rho, eps);
        let n = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        assert!(
            n.value < k.gamma && n.value > 0.9 * k.gamma,
            "{} vs {}",
            n.value,
            k.gamma
        );
    }

    /// A guess changes where the bracket starts, not what it closes on:
    /// from a guess at the optimum, far below it or far above it, γ* is
    /// the cold iteration's to the tolerance (feasible there, infeasible a
    /// tolerance below).
    #[test]
    fn a_guessed_optimum_is_the_cold_iterations_to_its_tolerance() {
        let l = loop_();
        let (rho, eps, tol) = (0.1, 0.1, 1e-4);
        let cold = optimal(&l, rho, eps, tol, 0.0).unwrap().gamma_star;
        for guess in [cold, 0.1 * cold, 10.0 * cold] {
            let warm = optimal_near(&l, [rho, eps, tol, 0.0], Some(guess)).unwrap();
            let star = warm.gamma_star;
            crate::assert_close!(star, cold, rel = tol);
            assert!(synthesize(&l, rho, eps, star).is_ok());
            assert!(synthesize(&l, rho, eps, star * (1.0 - tol)).is_err());
        }
    }

    /// At the edge of feasibility `I − YX/γ²` is nearly singular and the
    /// controller depends on where the bracket stopped; a margin of 1 %
    /// above γ* makes the design a function of the loop: two tolerances
    /// three decades apart move γ* by less than the coarser one, and the
    /// closed loop's norm by no more than that (times the norm's
    /// sensitivity to γ there, below 1).
    #[test]
    fn the_optimum_is_designed_a_stated_margin_above_gamma_star() {
        let l = loop_();
        let (rho, eps) = (0.1, 0.1);
        let norm_of = |k: &Controller| {
            let (a, b, c) = generalized(&l, k, rho, eps);
            norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref())
                .unwrap()
                .value
        };
        let edge = optimal(&l, rho, eps, 1e-6, 0.0).unwrap();
        let [coarse, fine] = [1e-3, 1e-6].map(|tol| optimal(&l, rho, eps, tol, 0.01).unwrap());
        for o in [&coarse, &fine] {
            crate::assert_close!(o.controller.gamma, 1.01 * o.gamma_star, rel = 1e-15);
            assert!(norm_of(&o.controller) < o.controller.gamma);
        }
        let star = fine.gamma_star;
        crate::assert_close!(coarse.gamma_star, star, rel = 1e-3);
        let (nc, nf) = (norm_of(&coarse.controller), norm_of(&fine.controller));
        crate::assert_close!(nc, nf, rel = 1e-3);
        assert!(
            edge.controller.conditioning > 10.0 * fine.controller.conditioning,
            "{} vs {}",
            edge.controller.conditioning,
            fine.controller.conditioning
        );
    }

    fn gains_of(l: ModalLoop) -> crate::control::hinf::design::Gains {
        crate::control::hinf::design::design(
            l,
            1.0,
            &crate::control::hinf::design::GainsConfig {
                gammas: vec![],
                reductions: vec![0.5],
                verify: Some(true),
            },
        )
        .unwrap()
    }

    /// σmax of a realization at `omega`, by a complex solve.
    fn sigma_at(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>, omega: f64) -> f64 {
        crate::control::hinf::closed_loop::sigma(
            norm::transfer(a.as_ref(), b.as_ref(), c.as_ref(), omega).as_ref(),
        )
        .unwrap()
    }

    #[test]
    fn the_truncation_error_is_the_dropped_modes_certified_norm() {
        let l = crate::testing::six_mode_loop(2.0);
        let (design, t) = truncate(&l, 3).unwrap();
        assert_eq!((design.modes.len(), t.kept, t.of), (3, 3, 6));
        // G − G_r, independently: the full realization minus the kept one
        // is the dropped modes' realization, whose reference norm must
        // match the fast, certified one.
        let dropped =
            ModalLoop::new(l.modes[3..].to_vec(), l.input.subrows(3, 3).to_owned()).unwrap();
        let (a, b, c) = norm::first_order(&dropped, dropped.no_gain().as_ref());
        let reference = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        crate::assert_close!(
            t.dropped_norm,
            reference.value,
            rel = 1e-6,
            "{} vs {}",
            t.dropped_norm,
            reference.value
        );
        // And the difference of the two transfer functions never exceeds it.
        for k in 0..400 {
            let w = 10f64.powf(1.0 + 4.0 * k as f64 / 399.0);
            let diff = (l.open_loop(w) - design.open_loop(w))[(0, 0)].norm();
            assert!(diff <= t.dropped_norm * (1.0 + 1e-9), "{w}: {diff}");
        }
        let (all, none) = truncate(&l, 50).unwrap();
        assert_eq!((all.modes.len(), none.dropped_norm), (6, 0.0));
        assert!(
            truncate(&l, 0)
                .unwrap_err()
                .to_string()
                .contains("dynamic.modes")
        );
    }

    #[test]
    fn the_closed_loop_response_matches_its_state_space_realization() {
        let l = crate::testing::six_mode_loop(2.0);
        let (design, _) = truncate(&l, 4).unwrap();
        let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
        let k = synthesize(&design, 0.1 * open, 0.1 * open, 0.5 * open).unwrap();
        let (a, b, c) = crate::control::norm::dense::closed_loop(&l, &k);
        let closed = LoopThrough::new(&l, &Lag::none(), Feedback::Controller(&k)).unwrap();
        for k_ in 0..50 {
            let w = 10f64.powf(1.0 + 3.5 * k_ as f64 / 49.0);
            let fast = closed.response(w).sigma_max().unwrap();
            let slow = sigma_at(&a, &b, &c, w);
            crate::assert_close!(fast, slow, rel = 1e-10, "{w}: {fast} vs {slow}");
        }
        // The spillover gain is the peak of |K(I − G_r K)⁻¹| on the axis.
        let gain = spillover_gain(&design, &k).unwrap();
        let mut top = 0.0f64;
        for k_ in 0..4000 {
            let w = 10f64.powf(1.0 + 3.5 * k_ as f64 / 3999.0);
            let g = design.open_loop(w);
            let kw = k.at(w);
            let s = (kw[(0, 0)] / (c64::new(1.0, 0.0) - g[(0, 0)] * kw[(0, 0)])).norm();
            assert!(s <= gain * (1.0 + 1e-7), "{w}: {s} > {gain}");
            top = top.max(s);
        }
        assert!(top > 0.99 * gain, "{top} vs {gain}");
    }

    /// The certified spillover gain (the feedback channel of the modal
    /// loop) is the dense level-set norm of the closed loop's realization,
    /// to the certificate's tolerance, on a lightly damped and a Rayleigh
    /// damped design model.
    #[test]
    fn spillover_gain_is_the_dense_reference_norm() {
        for (l, kept) in [
            (crate::testing::six_mode_loop(2.0), 4),
            (crate::testing::rayleigh_beam(40, 1), 12),
            (crate::testing::beam_like(10, 2, 0.02, 9), 6),
        ] {
            let (design, _) = truncate(&l, kept).unwrap();
            let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
            let k = synthesize(&design, 0.1 * open, 0.1 * open, 0.5 * open).unwrap();
            let fast = spillover_gain(&design, &k).unwrap();
            let dense = spillover_gain_dense(&design, &k).unwrap();
            crate::assert_close!(fast, dense, rel = 2.0 * norm::TOLERANCE, "{kept} modes");
        }
    }

    /// The comparison on six modes, four of them in the design model,
    /// through the paper's sensor chain.
    fn six_mode_comparison() -> (ModalLoop, SensorChain, ControllerComparison) {
        let l = crate::testing::six_mode_loop(2.0);
        let cfg = DynamicConfig {
            modes: DesignOrder::Modes(4),
            ..DynamicConfig::default()
        };
        let chain = SensorChain::paper();
        let c = compare(&l, &cfg, &ClosedLoopConfig::default(), (&chain, None)).unwrap();
        (l, chain, c)
    }

    #[test]
    fn the_design_order_is_a_count_or_auto_and_nothing_else() {
        let parse = |v: &str| toml::from_str::<DynamicConfig>(&format!("modes = {v}"));
        assert_eq!(parse("12").unwrap().modes, DesignOrder::Modes(12));
        assert_eq!(parse("\"auto\"").unwrap().modes, DesignOrder::Auto);
        let e = parse("\"all\"").unwrap_err().to_string();
        assert!(
            e.contains("\"all\": expected a number of modes or \"auto\""),
            "{e}"
        );
        assert!(parse("-3").is_err());
    }

    /// `"auto"` keeps the first of 4, 8, 16, … lowest modes (all at the
    /// latest) whose two controllers both have a small-gain product below
    /// 1; the doubling before it does not.
    #[test]
    fn the_automatic_order_is_the_first_doubling_that_rules_out_spillover() {
        let cfg = DynamicConfig::default();
        assert_eq!(cfg.modes, DesignOrder::Auto);
        for l in [
            crate::testing::six_mode_loop(2.0),
            crate::testing::rayleigh_beam(40, 1),
        ] {
            let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
            let want = Want {
                request: Request::Reduction(0.5),
                gamma: 0.5 * open,
                rho: 0.1 * open,
                eps: 0.1 * open,
                open,
            };
            let chosen = design_order(&l, &cfg, &want).unwrap();
            let kept = chosen.truncation.kept;
            assert!(chosen.spillover_excluded(), "{:?}", chosen.spillover);
            if kept > AUTO_FIRST_ORDER {
                let mut previous = AUTO_FIRST_ORDER;
                while 2 * previous < kept {
                    previous *= 2;
                }
                let before = design_on(&l, previous, &cfg, &want, None).unwrap();
                assert!(
                    !before.spillover_excluded(),
                    "{kept}: {:?}",
                    before.spillover
                );
            }
            assert!(kept == l.modes.len() || kept.is_power_of_two(), "{kept}");
        }
    }

    #[test]
    fn the_comparison_beats_the_static_gain_and_certifies_itself() {
        let (l, chain, c) = six_mode_comparison();
        crate::assert_close!(c.gamma, (0.5 * c.open_norm), rel = 1e-12);
        assert_eq!((c.truncation.kept, c.truncation.of), (4, 6));
        assert!(c.truncation.dropped_norm > 0.0);
        // γ* is feasible, a γ 1 % below it is not (on the design model);
        // the reported optimum is designed 1 % above it.
        let (design, _) = truncate(&l, 4).unwrap();
        let star = c.gamma_star;
        assert!(star < c.gamma);
        crate::assert_close!(c.optimal.controller.gamma, 1.01 * star, rel = 1e-15);
        assert!(synthesize(&design, c.rho, c.epsilon, 0.99 * star).is_err());
        // Both controllers hold on the full model; the dynamic one does
        // better than the static gain for the same γ, as in Table III.
        assert!(c.suboptimal.true_norm.value < c.static_norm.value);
        assert!(c.static_norm.value < c.gamma);
        // The curves peak at the certified norms (the grid holds the peaks).
        for (curve, n) in [
            (&c.static_db, &c.static_norm),
            (&c.suboptimal_db, &c.suboptimal.true_norm),
            (&c.optimal_db, &c.optimal.true_norm),
        ] {
            let top = curve.iter().fold(f64::MIN, |a, &v| a.max(v));
            crate::assert_close!(
                top,
                20.0 * n.value.log10(),
                abs = 1e-5,
                "{top} vs {}",
                n.value
            );
        }
        // Through the chain: each design is checked, and the dynamic one's
        // norm is the peak of F G/(1 − K F G), swept independently.
        assert!(c.static_through_chain.is_some() && c.optimal.through_chain.is_some());
        let through = c.suboptimal.through_chain.as_ref().unwrap();
        assert!(through.stable && through.unstable_poles == 0);
        let norm_through = through.true_norm.as_ref().unwrap().value;
        let k = &c.suboptimal.controller;
        let mut top = 0.0f64;
        for i in 0..20000 {
            let w = 10f64.powf(1.0 + 4.0 * i as f64 / 19999.0);
            // The chain over its ideal differentiator, from the chain itself.
            let s = c64::new(0.0, w);
            let lag = chain.response(s) / (s * chain.differentiator.unwrap().gain_s);
            let fg = l.open_loop(w)[(0, 0)] * lag;
            let t = (fg / (c64::new(1.0, 0.0) - k.at(w)[(0, 0)] * fg)).norm();
            assert!(
                t <= norm_through * (1.0 + 1e-7),
                "{w}: {t} > {norm_through}"
            );
            top = top.max(t);
        }
        assert!(top > 0.999 * norm_through, "{top} vs {norm_through}");
        assert_eq!(c.table().columns.len(), 5);
        assert_eq!(c.chart().series.len(), 5);
    }

    #[test]
    fn the_optimums_chain_warning_names_its_own_gamma() {
        let (_, _, mut c) = six_mode_comparison();
        let unstable = ChainCheck {
            stable: false,
            unstable_poles: 4,
            true_norm: None,
            gain_margin: Some(0.5),
            phase_margin_deg: None,
        };
        c.optimal.through_chain = Some(unstable);
        let warnings = c.warnings();
        let star = format!(
            "the optimal dynamic controller (γ = {:.4}, 1 % above γ* = {:.4})",
            c.optimal.controller.gamma, c.gamma_star
        );
        assert!(
            warnings.iter().any(|w| w.starts_with(&star)),
            "{warnings:?}"
        );
        assert!(
            !warnings
                .iter()
                .any(|w| w.contains("optimal dynamic controller for γ"))
        );
    }

    #[test]
    fn bad_settings_name_their_keys() {
        let g = gains_of(crate::testing::six_mode_loop(2.0));
        let grid = ClosedLoopConfig::default();
        let err = |cfg: DynamicConfig| {
            compare(&g.loop_, &cfg, &grid, (&SensorChain::default(), None))
                .unwrap_err()
                .to_string()
        };
        let both = err(DynamicConfig {
            gamma: Some(1.0),
            reduction: Some(0.5),
            ..DynamicConfig::default()
        });
        assert!(
            both.contains("dynamic.gamma") && both.contains("one of them"),
            "{both}"
        );
        let below = err(DynamicConfig {
            gamma: Some(1e-3 * g.open_loop_norm.value),
            ..DynamicConfig::default()
        });
        assert!(
            below.contains("dynamic.gamma") && below.contains("γ*"),
            "{below}"
        );
        let too_far = err(DynamicConfig {
            reduction: Some(0.999),
            ..DynamicConfig::default()
        });
        assert!(
            too_far.contains("dynamic.reduction") && too_far.contains("at most"),
            "{too_far}"
        );
        assert!(
            err(DynamicConfig {
                rho: 0.0,
                ..DynamicConfig::default()
            })
            .contains("dynamic.rho")
        );
        assert!(
            err(DynamicConfig {
                reduction: Some(1.5),
                ..DynamicConfig::default()
            })
            .contains("dynamic.reduction")
        );
    }

    #[test]
    fn an_undamped_mode_out_of_reach_is_refused_by_name() {
        let mut l = crate::testing::six_mode_loop(2.0);
        l.modes[2].zeta = 0.0;
        l.input[(2, 0)] = 0.0;
        let e = synthesize(&l, 1.0, 1.0, 10.0).unwrap_err().to_string();
        assert!(e.contains("mode 3") && e.contains("imaginary axis"), "{e}");
    }

    #[test]
    fn the_paper_beam_at_60_elements_synthesizes_at_full_order_too() {
        // The case where python-control/SLICOT stopped on a rank test or ran
        // for minutes: 61 modes, ω² over eight decades.
        let l = crate::control::hinf::design::nominal_loop(
            &crate::beam::fem::BeamConfig::paper(60),
            &crate::beam::piezo::PiezoConfig::pzt5a_at_root(),
            &crate::dynamics::RayleighDamping {
                alpha1_per_s: 1.5,
                alpha2_s: 2.0e-6,
            },
        )
        .unwrap();
        let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
        let (rho, eps, gamma) = (0.1 * open, 0.1 * open, 0.5 * open);
        let full = synthesize(&l, rho, eps, gamma).unwrap();
        let (a, b, c) = crate::control::norm::dense::closed_loop(&l, &full);
        let full_norm = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref())
            .unwrap()
            .value;
        assert!(full_norm < gamma, "{full_norm} vs {gamma}");
        // The 20-mode design loses little against it on the full model.
        let (design, t) = truncate(&l, 20).unwrap();
        let k = synthesize(&design, rho, eps, gamma).unwrap();
        let spillover = spillover_product(&design, &t, &k).unwrap();
        let reduced = certify(&l, &t, k, spillover, None).unwrap();
        assert!(reduced.spillover < 1.0, "{}", reduced.spillover);
        let loss = reduced.true_norm.value / full_norm - 1.0;
        crate::assert_close!(loss, 0.0, abs = 0.05);
    }
}
