//! The designed gain on the rig: the loop closed through the real sensor
//! chain (§9) instead of the ideal differentiator the design assumed.
//!
//! The chain is `k·s/(1 + s/ω_c)` times a Butterworth anti-alias filter;
//! the design took `k·s`. What is left over, `F(s) = 1/(1 + s/ω_c) ·
//! B(s)`, is a lag that makes the loop no longer externally symmetric, so
//! the bound guarantees nothing: the closed loop through `F` is checked for
//! stability, its true norm certified, and the gain margin (how far `G` can
//! be scaled before the loop goes unstable) reported, so a user sees before
//! the experiment whether the gain is safe. The certificates are
//! [`crate::control::chain::feedback`]'s, on the full model, `O(modes)` per frequency
//! interval; `hinf::dense` (tests only) is the dense arbiter they are
//! checked against.

pub mod feedback;
pub mod hold;

use crate::control::chain::feedback::{Feedback, LoopThrough};
use crate::control::norm::{self, Norm};
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::error::Result;
use crate::search::{self, End, RegulaFalsi};
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};

/// What the norm's certificates need of the chain's lag
/// ([`crate::dynamics::Lag`]): bounds on a segment of the axis, a state
/// space and its fastest pole.
impl Lag {
    /// `sup|F⁽ᵏ⁾|` on `j[lo, hi]`, `k = 0, 1, 2`, from each pole's
    /// distance `dⱼ` to the segment: `|F| ≤ Π|qⱼ|/dⱼ`, `|F'| ≤ |F|·Σ1/dⱼ`,
    /// `|F''| ≤ |F|·((Σ1/dⱼ)² + Σ1/dⱼ²)`.
    pub fn bounds(&self, lo: f64, hi: f64) -> [f64; 3] {
        let (mut f, mut s1, mut s2) = (1.0, 0.0, 0.0);
        for &q in self.poles() {
            let d = norm::distance_to_axis_segment(q, lo, hi);
            f *= norm::modulus(q.re, q.im) / d;
            s1 += 1.0 / d;
            s2 += 1.0 / (d * d);
        }
        [f, f * s1, f * (s1 * s1 + s2)]
    }

    /// The lag as a real state space for `pairs` channels, each its own copy:
    /// its sections in cascade, a real pole `r` as `−r/(s − r)` and a pair
    /// `q, q̄` as `ω²/(s² − 2 Re q·s + ω²)` (`ω = |q|`) in the scaled states
    /// `(y, ẏ/ω)`, whose entries are of order ω rather than ω²; unit gain at
    /// DC, as the lag.
    pub(crate) fn state_space(&self, pairs: usize) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let real = |q: &c64| q.im.abs() <= 1e-12 * q.norm();
        // Each real pole, and each pair once (by its upper member).
        let sections: Vec<c64> = self
            .poles()
            .iter()
            .filter(|q| real(q) || q.im > 0.0)
            .copied()
            .collect();
        let nf: usize = sections.iter().map(|q| if real(q) { 1 } else { 2 }).sum();
        let (mut a, mut b) = (Mat::<f64>::zeros(nf, nf), vec![0.0; nf]);
        let (mut start, mut previous) = (0, None);
        for q in &sections {
            let input = if real(q) {
                a[(start, start)] = q.re;
                vec![-q.re]
            } else {
                let w = q.norm();
                a[(start, start + 1)] = w;
                a[(start + 1, start)] = -w;
                a[(start + 1, start + 1)] = 2.0 * q.re;
                vec![0.0, w]
            };
            // The first section reads the channel's input, each next one the
            // output (first state) of the one before.
            for (k, g) in input.iter().enumerate() {
                match previous {
                    None => b[start + k] = *g,
                    Some(out) => a[(start + k, out)] = *g,
                }
            }
            previous = Some(start);
            start += input.len();
        }
        let out = previous.unwrap_or(0);
        let af = Mat::from_fn(nf * pairs, nf * pairs, |i, j| {
            if i / nf == j / nf {
                a[(i % nf, j % nf)]
            } else {
                0.0
            }
        });
        let bf = Mat::from_fn(
            nf * pairs,
            pairs,
            |i, j| if i / nf == j { b[i % nf] } else { 0.0 },
        );
        let cf = Mat::from_fn(pairs, nf * pairs, |i, j| {
            if j / nf == i && j % nf == out {
                1.0
            } else {
                0.0
            }
        });
        (af, bf, cf)
    }

    /// `maxⱼ |qⱼ|` (0 without poles).
    pub fn largest_pole(&self) -> f64 {
        norm::largest_modulus(self.poles())
    }
}

/// A design through the real chain (or any lag).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ChainCheck {
    pub stable: bool,
    /// Closed-loop poles in the right half plane, counted by the argument
    /// principle ([`crate::control::chain::feedback`]).
    pub unstable_poles: usize,
    /// The true norm through the chain, where stable.
    pub true_norm: Option<Norm>,
    /// The factor on the feedback's output at which the loop through the
    /// chain goes unstable; none if it stays stable up to `MARGIN_SEARCH`.
    pub gain_margin: Option<f64>,
    /// The phase lag, in degrees, that would take a stable loop to the
    /// edge of stability ([`phase_margin`]); none for an unstable loop and
    /// for one whose loop gain never reaches 1 (no lag destabilises it).
    #[serde(default)]
    pub phase_margin_deg: Option<f64>,
}

/// A loop whose stability and margins are read off its loop gain along a
/// frequency line: the continuous loop on `jω` ([`LoopThrough`], `x = ω`),
/// the sampled one on the unit circle (`crate::control::target`, `x = ωT`). The
/// margin searches below take either.
pub(crate) trait Nyquist {
    fn pairs(&self) -> usize;
    /// The loop gain `K̃T̃` at `x` (the loop closes as `(I + K̃T̃)⁻¹`).
    fn loop_gain(&self, x: f64) -> Mat<c64>;
    /// Points of the line, ascending, that resolve the loop gain's phase;
    /// past the last, `‖K̃T̃‖` stays below `small` (or the line ends).
    fn phase_grid(&self, small: f64) -> Result<Vec<f64>>;
    /// Whether the loop with the feedback's output scaled by `scale` has
    /// unstable closed-loop poles.
    fn unstable_at(&self, scale: f64) -> Result<bool>;
}

impl Nyquist for LoopThrough {
    fn pairs(&self) -> usize {
        LoopThrough::pairs(self)
    }

    fn loop_gain(&self, omega: f64) -> Mat<c64> {
        LoopThrough::loop_gain(self, omega)
    }

    fn phase_grid(&self, small: f64) -> Result<Vec<f64>> {
        LoopThrough::phase_grid(self, small)
    }

    fn unstable_at(&self, scale: f64) -> Result<bool> {
        Ok(self.scaled(scale).unstable_poles()? > 0)
    }
}

/// How far the gain margin is searched.
pub const MARGIN_SEARCH: f64 = 1000.0;

/// The factor on a controller's output at which its loop goes unstable:
/// bracketed, then bisected to 1e-4 relative (stable at `lo`, unstable at
/// `hi`); none when it stays stable up to [`MARGIN_SEARCH`].
pub fn margin(stable: bool, unstable_at: impl Fn(f64) -> Result<bool>) -> Result<Option<f64>> {
    let bisect = |lo: f64, hi: f64| -> Result<f64> {
        let done = |lo: f64, hi: f64| hi - lo <= 1e-4 * hi;
        Ok(search::bisect(&unstable_at, (lo, hi), done, 1100)?.1)
    };
    if !stable {
        return Ok(Some(bisect(0.0, 1.0)?));
    }
    let mut hi = 2.0;
    while hi <= MARGIN_SEARCH && !unstable_at(hi)? {
        hi *= 2.0;
    }
    if hi > MARGIN_SEARCH {
        Ok(None)
    } else {
        Ok(Some(bisect(hi / 2.0, hi)?))
    }
}

/// How far either side of a critical gain the two confirming counts are
/// taken: the margin's relative precision.
const CONFIRM: f64 = 1e-6;

/// The gain margin of `closed`: for one pair at a crossing of the
/// negative real axis by the loop gain ([`critical_gains`]), confirmed by
/// two counts (stable just below it, unstable just above). A stable loop
/// takes the lowest such crossing above 1, an unstable one the highest
/// below 1 under which it is stable (a conditionally stable loop crosses
/// several times). Where nothing is confirmed or a count fails there,
/// and for several pairs, by [`margin`]'s bisection.
pub(crate) fn gain_margin(closed: &impl Nyquist, stable: bool) -> Result<Option<f64>> {
    let unstable_at = |k: f64| closed.unstable_at(k);
    // A count that fails near a crossing (a pole too close to the axis)
    // leaves the margin to the bisection, which reports its own failure.
    if closed.pairs() == 1
        && let Ok(Some(decided)) = crossing_margin(closed, stable, &unstable_at)
    {
        return Ok(decided);
    }
    margin(stable, unstable_at)
}

/// The margin at a confirmed crossing (`Some(Some(k))`), or no margin up
/// to [`MARGIN_SEARCH`] (`Some(None)`); `None` when the crossings decide
/// nothing.
fn crossing_margin(
    closed: &impl Nyquist,
    stable: bool,
    unstable_at: &impl Fn(f64) -> Result<bool>,
) -> Result<Option<Option<f64>>> {
    let gains = critical_gains(closed)?;
    let candidates: Vec<f64> = if stable {
        let within = |k: &f64| *k > 1.0 && *k <= MARGIN_SEARCH;
        gains.into_iter().filter(within).collect()
    } else {
        gains.into_iter().rev().filter(|&k| k < 1.0).collect()
    };
    for k in candidates {
        let stable_below = !unstable_at(k * (1.0 - CONFIRM))?;
        if stable && !stable_below {
            // A crossing the grid missed: the bisection decides.
            return Ok(None);
        }
        if stable_below && unstable_at(k * (1.0 + CONFIRM))? {
            return Ok(Some(Some(k)));
        }
    }
    // No crossing destabilises it up to the search's end: one count there
    // confirms.
    Ok((stable && !unstable_at(MARGIN_SEARCH)?).then_some(None))
}

/// The scales `k` at which `1 + k·L(jω)` vanishes for some `ω > 0`, `L`
/// the one-pair loop gain: where `L` crosses the negative real axis,
/// `k = −1/L` (closed-loop poles cross the imaginary axis only there).
/// Found as sign changes of `Im L` on [`LoopThrough::phase_grid`], refined
/// by bisection, and the grid's last point where `L` is real there (the
/// unit circle's Nyquist end, `z = −1`); ascending.
fn critical_gains(closed: &impl Nyquist) -> Result<Vec<f64>> {
    let l = |w: f64| closed.loop_gain(w)[(0, 0)];
    let grid = closed.phase_grid(1.0 / MARGIN_SEARCH)?;
    let mut gains = Vec::new();
    let mut previous = (grid[0], l(grid[0]));
    for &w in &grid[1..] {
        let here = l(w);
        let crosses = (previous.1.im < 0.0) != (here.im < 0.0);
        if crosses && (previous.1.re < 0.0 || here.re < 0.0) {
            // Positive on the side of `previous`.
            let side = if previous.1.im < 0.0 { -1.0 } else { 1.0 };
            let ends = [(previous.0, side * previous.1.im), (w, side * here.im)];
            let at = l(sign_change(ends, |x| side * l(x).im));
            if at.re < 0.0 && at.re.is_finite() {
                gains.push(-1.0 / at.re);
            }
        }
        previous = (w, here);
    }
    let (_, last) = previous;
    if last.im.abs() <= 1e-12 * last.norm() && last.re < 0.0 {
        gains.push(-1.0 / last.re);
    }
    gains.sort_by(f64::total_cmp);
    Ok(gains)
}

/// Where `g` changes sign on `[a, b]`, given `g(a) > 0 ≥ g(b)`, to a few
/// ulps of `b`, at most 1100 steps (which reach the subnormals from any
/// double: a crossing at 0, as on the unit circle at `z = 1`, would
/// otherwise halve forever there, where an ulp is no longer small beside
/// the number). Found by [`RegulaFalsi`] (Illinois), which halves where
/// three probes in a row have not halved the bracket (or the chord leaves
/// it): about a dozen steps on a smooth simple crossing, where bisection
/// takes some 50, and at most about four times bisection's steps (a
/// triple root) where the chord does not help.
fn sign_change(ends: [(f64, f64); 2], mut g: impl FnMut(f64) -> f64) -> f64 {
    let [(a, ga), (b, gb)] = ends;
    let mut bracket = RegulaFalsi::new((a, Some(ga)), (b, Some(gb)), 3);
    for _ in 0..1100 {
        if bracket.width() <= 4.0 * f64::EPSILON * bracket.hi.abs() || bracket.exhausted() {
            break;
        }
        let x = bracket.next(0.0);
        let gx = g(x);
        let end = if gx > 0.0 { End::Lo } else { End::Hi };
        bracket.record(x, Some(gx), end);
    }
    0.5 * (bracket.lo + bracket.hi)
}

/// The characteristic loci of the loop gain at `ω`: the eigenvalues of
/// `K̃T̃(jω)`, largest modulus first.
fn loci(closed: &impl Nyquist, omega: f64) -> Result<Vec<c64>> {
    let l = closed.loop_gain(omega);
    let mut loci = if l.nrows() == 1 {
        vec![l[(0, 0)]]
    } else {
        l.eigenvalues()
            .map_err(|e| crate::error::Error::numerical("the phase margin", format!("{e:?}")))?
    };
    loci.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    Ok(loci)
}

/// The phase margin in degrees: where a characteristic locus `λ(jω)` of
/// the loop gain crosses the unit circle, the angle `180° − |arg λ|` by
/// which it misses the critical point −1 (the loop closes as
/// `(I + K̃T̃)⁻¹`); the least over every crossing. For one pair it is the
/// textbook margin; for several it is the characteristic-loci one (a
/// common phase lag on every channel). `None` when no locus reaches
/// modulus 1. The `i`-th largest modulus is continuous in `ω`, so each
/// of its crossings of 1 is bracketed on [`LoopThrough::phase_grid`]
/// (which goes on until `‖K̃T̃‖` stays below ½) and bisected.
pub(crate) fn phase_margin(closed: &impl Nyquist) -> Result<Option<f64>> {
    GridLoci::new(closed, 1.0)?.phase_margin(closed, 1.0)
}

/// The characteristic loci of a loop gain on its phase grid, evaluated
/// once for every scale of the feedback up to a largest: the loop gain at
/// scale `k` is `k` times the unscaled one, so its loci are `kλᵢ` in the
/// same order of modulus, and a trade-off's or a safe search's scales
/// share one pass over the grid instead of one each.
pub(crate) struct GridLoci {
    grid: Vec<f64>,
    loci: Vec<Vec<c64>>,
}

impl GridLoci {
    /// The loci of `closed`'s loop gain on a grid that resolves its phase
    /// for every scale up to `largest` (past its end `largest·‖K̃T̃‖`
    /// stays below ½).
    pub(crate) fn new(closed: &impl Nyquist, largest: f64) -> Result<Self> {
        let grid = closed.phase_grid(0.5 / largest.max(f64::MIN_POSITIVE))?;
        let loci = grid
            .iter()
            .map(|&w| loci(closed, w))
            .collect::<Result<_>>()?;
        Ok(GridLoci { grid, loci })
    }

    /// The phase margin of `closed` with its feedback scaled by `scale`
    /// (at most the largest this grid was made for).
    pub(crate) fn phase_margin(&self, closed: &impl Nyquist, scale: f64) -> Result<Option<f64>> {
        let outside = |l: &[c64], i: usize| scale * l[i].norm() >= 1.0;
        let scaled = |x: f64| -> Result<Vec<c64>> {
            Ok(loci(closed, x)?.into_iter().map(|v| v * scale).collect())
        };
        let mut least: Option<f64> = None;
        let points = self.grid.iter().zip(&self.loci);
        for ((&w0, before), (&w, here)) in points.clone().zip(points.skip(1)) {
            for i in 0..here.len() {
                if outside(before, i) == outside(here, i) {
                    continue;
                }
                // `|kλᵢ| − 1`, positive on the side of the point before.
                let side = if outside(before, i) { 1.0 } else { -1.0 };
                let mut failed = None;
                let ends = [
                    (w0, side * (scale * before[i].norm() - 1.0)),
                    (w, side * (scale * here[i].norm() - 1.0)),
                ];
                let at = sign_change(ends, |x| match scaled(x) {
                    Ok(l) => side * (l[i].norm() - 1.0),
                    Err(e) => {
                        failed = Some(e);
                        1.0
                    }
                });
                if let Some(e) = failed {
                    return Err(e);
                }
                let lambda = scaled(at)?[i];
                let margin = 180.0 - lambda.arg().abs().to_degrees();
                least = Some(least.map_or(margin, |m: f64| m.min(margin)));
            }
        }
        Ok(least)
    }
}

/// Stability, true norm, gain and phase margins of `l` behind `lag`,
/// closed by `feedback`, on the full model.
pub fn check(l: &ModalLoop, feedback: Feedback<'_>, lag: &Lag) -> Result<ChainCheck> {
    let closed = LoopThrough::new(l, lag, feedback)?;
    let unstable_poles = closed.unstable_poles()?;
    let stable = unstable_poles == 0;
    let true_norm = if stable { Some(closed.norm()?) } else { None };
    let none = match feedback {
        Feedback::Gain(g) => (0..g.nrows()).all(|i| (0..g.ncols()).all(|j| g[(i, j)] == 0.0)),
        Feedback::Controller(_) => false,
    };
    let (gain_margin, phase_margin_deg) = if none {
        (None, None)
    } else {
        let phase = if stable { phase_margin(&closed)? } else { None };
        (gain_margin(&closed, stable)?, phase)
    };
    Ok(ChainCheck {
        stable,
        unstable_poles,
        true_norm,
        gain_margin,
        phase_margin_deg,
    })
}

/// The closed loop through the lag at `jω`, by the low-rank formula
/// `(I + T F G)⁻¹ T F`.
pub fn closed_loop_through(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    lag: &Lag,
    omega: f64,
) -> Mat<c64> {
    closed_loop_through_at(l, gain, lag, c64::new(0.0, omega))
}

/// The same anywhere in the plane (an exponential window moves a
/// measurement to `s = jω + 1/τ`).
pub fn closed_loop_through_at(l: &ModalLoop, gain: MatRef<'_, f64>, lag: &Lag, s: c64) -> Mat<c64> {
    let f = lag.value(s);
    let t = l.open_loop_at(s);
    let p = l.pairs();
    let tf = Mat::from_fn(p, p, |a, b| t[(a, b)] * f);
    crate::dynamics::modal_loop::closed_by(&tf, gain)
}

/// The scale in `[top/1000, top]` of least `norm_at`: the best of a log
/// grid of [`SCALE_GRID`] scales, refined by golden section in `ln k`
/// between its neighbours to a thousandth (one new evaluation a step).
fn least_norm_scale(norm_at: impl Fn(f64) -> Result<f64>, top: f64) -> Result<f64> {
    let (lo, hi) = (top.ln() - 1e3f64.ln(), top.ln());
    let grid: Vec<f64> = (0..SCALE_GRID)
        .map(|i| lo + (hi - lo) * i as f64 / (SCALE_GRID - 1) as f64)
        .collect();
    let values = grid
        .iter()
        .map(|&x| norm_at(x.exp()))
        .collect::<Result<Vec<_>>>()?;
    let best = (0..SCALE_GRID)
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(SCALE_GRID - 1);
    let (a, b) = (
        grid[best.saturating_sub(1)],
        grid[(best + 1).min(SCALE_GRID - 1)],
    );
    // Golden section on the norm's negative: the least norm is its peak.
    let negated = |x: f64| norm_at(x.exp()).map(|v| -v);
    let peak = search::golden_max(negated, (a, b), |a, b| b - a <= 1e-3, 200)?;
    let refined = (-peak.value, peak.x);
    let (_, x) = [(values[best], grid[best]), refined]
        .into_iter()
        .min_by(|p, q| p.0.total_cmp(&q.0))
        .unwrap_or(refined);
    Ok(x.exp())
}

/// A design's gain rescaled for the real chain: the scale `k` on `G`
/// whose loop through the chain has the least true norm among those that
/// keep the required margins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ChainSafe {
    /// The factor on the designed gain.
    pub scale: f64,
    /// The rescaled loop's gain margin through the chain (none: stable
    /// up to [`MARGIN_SEARCH`]).
    pub gain_margin: Option<f64>,
    /// Its phase margin through the chain, degrees (none: its loop gain
    /// never reaches 1).
    #[serde(default)]
    pub phase_margin_deg: Option<f64>,
    /// Its certified true norm through the chain.
    pub true_norm: Norm,
    /// `1 − ‖T‖/‖T_open‖`, both through the chain.
    pub reduction: f64,
}

/// The margins a chain-safe design keeps through the chain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Required {
    /// A factor above 1 (2 = 6 dB).
    pub gain: f64,
    /// Degrees, in `[0, 90)`.
    pub phase_deg: f64,
}

impl Required {
    /// Whether a stable loop's margins hold, to the searches' resolution
    /// (the gain margin is bisected to 1e-4, the scale found to 1e-3).
    pub(crate) fn hold(&self, gain_margin: Option<f64>, phase_margin_deg: Option<f64>) -> bool {
        gain_margin.is_none_or(|m| m >= self.gain * (1.0 - 1e-3))
            && phase_margin_deg.is_none_or(|p| p >= self.phase_deg - 1e-3)
    }
}

/// Scales tried across `(0, k_max]` before the refinement.
const SCALE_GRID: usize = 12;

/// The chain-safe rescaling of `gain` ([`ChainSafe`]), given its check
/// `designed` through `lag`: scales `k ≤ m/required.gain` keep the gain
/// margin when the loop is stable on `(0, m)` (`m` the check's margin),
/// so the least norm is sought there, on a log grid of [`SCALE_GRID`]
/// scales down to a thousandth, then by golden section about the best;
/// a scale whose phase margin falls short counts as infinitely bad. The
/// chosen scale is then checked in full, and halved until both margins
/// hold (a conditionally stable loop). `None` for a zero gain or one no
/// scale makes stable. `open_norm` is the open loop's true norm through
/// the chain, for the reduction.
pub fn chain_safe(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    lag: &Lag,
    designed: &ChainCheck,
    required: Required,
    open_norm: f64,
) -> Result<Option<ChainSafe>> {
    let Some(top) = safe_search_top(designed.gain_margin, designed.stable, required) else {
        return Ok(None);
    };
    let closed = LoopThrough::new(l, lag, Feedback::Gain(gain))?;
    let loci = GridLoci::new(&closed, top)?;
    let norm_at = |k: f64| -> Result<f64> {
        let at = closed.scaled(k);
        if at.unstable_poles()? > 0 || !required.hold(None, loci.phase_margin(&closed, k)?) {
            return Ok(f64::INFINITY);
        }
        Ok(at.norm()?.value)
    };
    let confirmed = |scale: f64| -> Result<Option<ChainSafe>> {
        let scaled: Mat<f64> =
            Mat::from_fn(gain.nrows(), gain.ncols(), |i, j| scale * gain[(i, j)]);
        let full = check(l, Feedback::Gain(scaled.as_ref()), lag)?;
        let holds = required.hold(full.gain_margin, full.phase_margin_deg);
        Ok(match (full.stable, holds, full.true_norm) {
            (true, true, Some(norm)) => Some(ChainSafe {
                scale,
                gain_margin: full.gain_margin,
                phase_margin_deg: full.phase_margin_deg,
                reduction: 1.0 - norm.value / open_norm,
                true_norm: norm,
            }),
            _ => None,
        })
    };
    safe_scale(top, norm_at, confirmed)
}

/// The largest scale a safe search tries on a feedback whose loop has
/// `gain_margin` (`stable` at scale 1): scales `k ≤ m/required.gain` keep
/// the gain margin when the loop is stable on `(0, m)`. `None` when no
/// scale up to [`MARGIN_SEARCH`] is known stable.
pub(crate) fn safe_search_top(
    gain_margin: Option<f64>,
    stable: bool,
    required: Required,
) -> Option<f64> {
    match gain_margin {
        Some(m) => Some(m / required.gain),
        None if stable => Some(MARGIN_SEARCH / required.gain),
        None => None,
    }
}

/// The search both safe rescalings share (through the chain, and on the
/// target): the scale in `(0, top]` of least `norm_at` (infinite where a
/// margin falls short), then `confirmed` by a full check, halved until
/// that check holds (a conditionally stable loop); `None` when forty
/// halvings do not.
pub(crate) fn safe_scale<T>(
    top: f64,
    norm_at: impl Fn(f64) -> Result<f64>,
    confirmed: impl Fn(f64) -> Result<Option<T>>,
) -> Result<Option<T>> {
    let mut scale = least_norm_scale(norm_at, top)?;
    for _ in 0..40 {
        if let Some(found) = confirmed(scale)? {
            return Ok(Some(found));
        }
        scale *= 0.5;
    }
    Ok(None)
}

/// The true norm through the chain along one feedback's direction: the
/// feedback's output scaled by each of `scale`, and where the loop holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TradeOff {
    /// Scales on the designed feedback, ascending.
    pub scale: Vec<f64>,
    /// The certified true norm through the chain at each; none where the
    /// loop is unstable.
    pub norm: Vec<Option<f64>>,
    /// The phase margin at each stable scale, degrees (none: the loop
    /// gain stays below 1).
    pub phase_margin_deg: Vec<Option<f64>>,
    /// The scale at which the loop goes unstable (the design's gain
    /// margin), if it does up to [`MARGIN_SEARCH`].
    pub unstable_at: Option<f64>,
}

/// Scales the trade-off curve takes.
pub const TRADE_OFF_POINTS: usize = 32;

/// The trade-off of `feedback` through `lag` ([`TradeOff`]), given its
/// check `designed`: [`TRADE_OFF_POINTS`] log-spaced scales from a
/// thousandth of the largest stable one to just below it (to 10× the
/// design when nothing destabilises it). `None` when no scale was found
/// stable.
pub fn trade_off(
    l: &ModalLoop,
    feedback: Feedback<'_>,
    lag: &Lag,
    designed: &ChainCheck,
) -> Result<Option<TradeOff>> {
    let top = match designed.gain_margin {
        Some(m) => m * (1.0 - 1e-3),
        None if designed.stable => 10.0,
        None => return Ok(None),
    };
    let closed = LoopThrough::new(l, lag, feedback)?;
    let scale: Vec<f64> = (0..TRADE_OFF_POINTS)
        .map(|i| top * 1e-3f64.powf(1.0 - i as f64 / (TRADE_OFF_POINTS - 1) as f64))
        .collect();
    let mut out = TradeOff {
        unstable_at: designed.gain_margin,
        ..TradeOff::default()
    };
    let loci = GridLoci::new(&closed, top)?;
    for &k in &scale {
        let at = closed.scaled(k);
        let (norm, phase) = if at.unstable_poles()? > 0 {
            (None, None)
        } else {
            (Some(at.norm()?.value), loci.phase_margin(&closed, k)?)
        };
        out.norm.push(norm);
        out.phase_margin_deg.push(phase);
    }
    out.scale = scale;
    Ok(Some(out))
}

/// How a trade-off figure is labelled and what it marks.
pub struct TradeOffMarks<'a> {
    pub title: String,
    /// The x axis: `unit × scale` (1: the scale itself).
    pub x_label: &'a str,
    pub unit: f64,
    pub required: Required,
    /// The open loop's true norm through the chain.
    pub open_norm: f64,
    /// The chain-safe scale and its norm, when there is one.
    pub chosen: Option<(f64, f64)>,
}

impl TradeOff {
    /// The achieved norm against the scale (log), the open loop's, the
    /// gain-margin limit and the edge of stability as vertical lines, the
    /// scales short of the phase margin, the design and the chain-safe
    /// choice.
    pub fn chart(&self, marks: &TradeOffMarks<'_>) -> crate::output::figure::LineChart {
        use crate::output::figure::{Axis, LineChart, Series};
        let x = |k: f64| marks.unit * k;
        // Near the edge of stability the norm grows without bound: the
        // figure shows up to twice the open loop's, where the choice lies.
        let hi = 2.0 * marks.open_norm;
        let stable: Vec<(f64, f64)> = self
            .scale
            .iter()
            .zip(&self.norm)
            .filter_map(|(&k, n)| Some((x(k), (*n)?)))
            .filter(|p| p.1 <= hi)
            .collect();
        let (first, last) = (x(self.scale[0]), x(self.scale[self.scale.len() - 1]));
        let vertical = |k: f64| vec![(x(k), 0.0), (x(k), hi)];
        let mut series = vec![
            Series::line("true norm through the chain", stable),
            Series::line(
                "open loop through the chain",
                vec![(first, marks.open_norm), (last, marks.open_norm)],
            ),
        ];
        if let Some(m) = self.unstable_at {
            let gain = marks.required.gain;
            series.push(Series::line(
                &format!("gain margin {gain} kept below here"),
                vertical(m / gain),
            ));
            series.push(Series::line("unstable above here", vertical(m)));
        }
        let short: Vec<(f64, f64)> = self
            .scale
            .iter()
            .zip(&self.norm)
            .zip(&self.phase_margin_deg)
            .filter_map(|((&k, n), p)| {
                let short = p.is_some_and(|p| p < marks.required.phase_deg);
                short.then_some((x(k), (*n)?)).filter(|q| q.1 <= hi)
            })
            .collect();
        if !short.is_empty() {
            let label = format!("phase margin below {}°", marks.required.phase_deg);
            series.push(Series::markers(&label, short));
        }
        if let Some((k, n)) = marks.chosen {
            series.push(Series::markers("chain-safe choice", vec![(x(k), n)]));
        }
        LineChart {
            title: marks.title.clone(),
            x_label: marks.x_label.to_owned(),
            y_label: "true norm through the chain (loop units)".into(),
            x_axis: Axis::Log,
            series,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::SensorChain;
    use std::f64::consts::PI;

    /// A sign change at 0 (the unit circle's `z = 1`, where the loop gain
    /// is real) halved into the subnormals, where an ulp is the whole
    /// number: the target check hung there.
    #[test]
    fn a_crossing_at_zero_frequency_is_found_at_an_end() {
        assert!(sign_change([(0.0, 1.0), (1.0, -1.0)], |_| -1.0) <= 5e-324);
        assert!(sign_change([(0.0, 1.0), (5e-324, -1.0)], |_| 1.0) <= 5e-324);
    }

    /// A smooth crossing in a dozen steps, to a few ulps; a jump (a sign
    /// test, all that bisection used) and a triple root in at most about
    /// three times bisection's 52 steps.
    #[test]
    fn sign_changes_are_found_fast_where_smooth_and_surely_where_not() {
        let mut steps = 0;
        let root = sign_change([(0.0, 2.0), (3.0, -7.0)], |x| {
            steps += 1;
            2.0 - x * x
        });
        crate::assert_close!(root, 2.0_f64.sqrt(), eps_n = 8, scale = 3.0);
        assert!(steps <= 12, "{steps} steps");
        let (mut steps, jump) = (0, 1.0 / 3.0);
        let root = sign_change([(0.0, 1.0), (1.0, -1.0)], |x| {
            steps += 1;
            if x < jump { 1.0 } else { -1.0 }
        });
        crate::assert_close!(root, jump, eps_n = 8, scale = 1.0);
        assert!(steps <= 3 * 52, "{steps} steps");
        let mut steps = 0;
        let root = sign_change([(0.0, 0.027), (1.0, -0.343)], |x| {
            steps += 1;
            (0.3 - x).powi(3)
        });
        // A triple root is flat: its place is known to the cube root of
        // the rounding of g, about 1e-5 here.
        crate::assert_close!(root, 0.3, abs = 1e-5);
        assert!(steps <= 3 * 53, "{steps} steps");
    }

    const REQUIRED: Required = Required {
        gain: 2.0,
        phase_deg: 30.0,
    };

    #[test]
    fn the_chain_safe_scale_keeps_its_margin_at_the_least_norm_a_scan_finds() {
        // An unstable high gain and a stable low one on the paper's chain:
        // each rescaled design keeps a margin of 2, by a full check of its
        // own, and no scale of a 60-point scan that keeps that margin has
        // a lower true norm (beyond the certificate's and the search's
        // 1e-3).
        let g = crate::testing::six_mode_designs(&[50.0, 1e-3]);
        let lag = Lag::of(&SensorChain::paper()).unwrap();
        let l = &g.loop_;
        let zero = Mat::<f64>::zeros(1, 1);
        let open = check(l, Feedback::Gain(zero.as_ref()), &lag).unwrap();
        let open = open.true_norm.unwrap().value;
        for d in &g.designs {
            let designed = check(l, Feedback::Gain(d.gain.as_ref()), &lag).unwrap();
            let safe = chain_safe(l, d.gain.as_ref(), &lag, &designed, REQUIRED, open)
                .unwrap()
                .expect("a stable scale");
            let scaled =
                |k: f64| Mat::from_fn(d.gain.nrows(), d.gain.ncols(), |i, j| k * d.gain[(i, j)]);
            let own = check(l, Feedback::Gain(scaled(safe.scale).as_ref()), &lag).unwrap();
            assert!(
                own.stable && REQUIRED.hold(own.gain_margin, own.phase_margin_deg),
                "{own:?}"
            );
            assert_eq!(
                (own.gain_margin, own.phase_margin_deg),
                (safe.gain_margin, safe.phase_margin_deg)
            );
            let top = designed.gain_margin.unwrap_or(MARGIN_SEARCH) / 2.0;
            let scan = (1..=60).map(|i| top * 1e-3f64.powf(1.0 - i as f64 / 60.0));
            for k in scan {
                let c = check(l, Feedback::Gain(scaled(k).as_ref()), &lag).unwrap();
                let margins = c.gain_margin.is_none_or(|m| m >= 2.0)
                    && c.phase_margin_deg.is_none_or(|p| p >= 30.0);
                if c.stable && margins {
                    let n = c.true_norm.unwrap().value;
                    assert!(
                        safe.true_norm.value <= n * (1.0 + 1e-3),
                        "γ = {}: scale {k} gives {n}, safe {safe:?}",
                        d.gamma
                    );
                }
            }
        }
    }
    use crate::control::norm::dense;
    use crate::dynamics::{Butterworth, Differentiator};

    fn chain() -> SensorChain {
        SensorChain {
            differentiator: Some(Differentiator {
                gain_s: 0.01,
                corner_hz: 16_000.0,
            }),
            anti_alias: Some(Butterworth {
                order: 5,
                cutoff_hz: 5000.0,
            }),
        }
    }

    fn siso_transfer(f: &dense::Siso, omega: f64) -> c64 {
        let a = f.a.clone();
        let b = Mat::from_fn(f.b.len(), 1, |i, _| f.b[i]);
        let c = Mat::from_fn(1, f.c.len(), |_, j| f.c[j]);
        dense::transfer(&a, &b, &c, omega)[(0, 0)]
    }

    #[test]
    fn the_all_pole_lag_is_the_chain_over_its_differentiator() {
        let lag = Lag::of(&chain()).unwrap();
        let f = dense::realization(&chain()).unwrap();
        assert_eq!(lag.poles().len(), 1 + 5);
        for hz in [10.0, 1000.0, 5000.0, 20_000.0] {
            let w = 2.0 * PI * hz;
            // k·s/(1 + s/ω_c)·B(s) over the ideal k·s.
            let s = c64::new(0.0, w);
            let want = chain().response(s) / (s * 0.01);
            let (got, slope) = lag.value_and_derivative(c64::new(0.0, w));
            assert!(
                (got - want).norm() <= 1e-13 * want.norm(),
                "{hz} Hz: {got} vs {want}"
            );
            let dense = siso_transfer(&f, w);
            assert!(
                (dense - want).norm() <= 1e-12 * want.norm(),
                "{hz} Hz: {dense}"
            );
            // The derivative against a central difference (error O(δ²)).
            let d = 1e-4 * w;
            let (up, _) = lag.value_and_derivative(c64::new(0.0, w + d));
            let (down, _) = lag.value_and_derivative(c64::new(0.0, w - d));
            let numeric = (up - down) / c64::new(0.0, 2.0 * d);
            assert!((numeric - slope).norm() <= 1e-6 * slope.norm(), "{hz} Hz");
        }
        assert!(Lag::of(&SensorChain::default()).is_none());
    }

    #[test]
    fn the_lag_bounds_hold_on_every_interval() {
        let lag = Lag::of(&chain()).unwrap();
        for (lo, hi) in [(0.0, 100.0), (2e4, 4e4), (3e4, 3.2e4), (1e5, 1e7)] {
            let [f0, f1, f2] = lag.bounds(lo, hi);
            for k in 0..=50 {
                let w = lo + (hi - lo) * k as f64 / 50.0;
                let s = c64::new(0.0, w);
                let (f, df) = lag.value_and_derivative(s);
                let h = 1e-4 * (hi - lo) / 50.0;
                let (_, up) = lag.value_and_derivative(s + c64::new(0.0, h));
                let (_, down) = lag.value_and_derivative(s - c64::new(0.0, h));
                let ddf = ((up - down) / c64::new(0.0, 2.0 * h)).norm();
                assert!(f.norm() <= f0 && df.norm() <= f1 && ddf <= f2 * (1.0 + 1e-6));
            }
        }
    }

    fn loop_() -> ModalLoop {
        crate::testing::six_mode_loop(30.0)
    }

    #[test]
    fn the_response_through_the_lag_is_the_dense_realization() {
        let l = loop_();
        let f = dense::realization(&chain()).unwrap();
        let lag = Lag::of(&chain()).unwrap();
        let g = Mat::from_fn(1, 1, |_, _| 0.05);
        let (a, b, c) = dense::through_lag(&l, g.as_ref(), &f);
        let closed = LoopThrough::new(&l, &lag, Feedback::Gain(g.as_ref())).unwrap();
        for hz in [12.0, 48.0, 300.0, 3000.0] {
            let w = 2.0 * PI * hz;
            let full = dense::transfer(&a, &b, &c, w)[(0, 0)];
            let low = closed_loop_through(&l, g.as_ref(), &lag, w)[(0, 0)];
            let certified = closed.response(w)[(0, 0)];
            assert!(
                (full - low).norm() <= 1e-9 * low.norm(),
                "{hz} Hz: {full} vs {low}"
            );
            assert!(
                (certified - low).norm() <= 1e-12 * low.norm(),
                "{hz} Hz: {certified}"
            );
        }
    }

    #[test]
    fn a_gain_too_large_for_the_lag_is_found_unstable_with_its_margin() {
        let l = loop_();
        let lag = Lag::of(&chain()).unwrap();
        let gain = |k: f64| Mat::from_fn(1, 1, |_, _| k);
        let small = check(&l, Feedback::Gain(gain(0.01).as_ref()), &lag).unwrap();
        assert!(small.stable && small.true_norm.is_some());
        let k = small.gain_margin.expect("a lag limits the gain");
        assert!(k > 1.0);
        // At the margin the loop is on the edge; above it, unstable.
        let over = check(&l, Feedback::Gain(gain(0.01 * k * 1.01).as_ref()), &lag).unwrap();
        assert!(!over.stable && over.true_norm.is_none() && over.unstable_poles > 0);
        let under = check(&l, Feedback::Gain(gain(0.01 * k * 0.99).as_ref()), &lag).unwrap();
        assert!(under.stable);
    }

    /// Each point of the trade-off is the scaled gain checked afresh (a
    /// loop of its own, built from the scaled matrix): the same verdict,
    /// norm (within the two certificates' 1e-7) and phase margin; every
    /// scale lies below the edge of stability.
    #[test]
    fn the_trade_off_is_the_scaled_gain_checked_afresh() {
        let g = crate::testing::six_mode_designs(&[50.0, 1e-3]);
        let lag = Lag::of(&SensorChain::paper()).unwrap();
        let l = &g.loop_;
        for d in &g.designs {
            let designed = check(l, Feedback::Gain(d.gain.as_ref()), &lag).unwrap();
            let t = trade_off(l, Feedback::Gain(d.gain.as_ref()), &lag, &designed)
                .unwrap()
                .expect("a stable scale");
            assert_eq!(t.scale.len(), TRADE_OFF_POINTS);
            assert!(t.scale.windows(2).all(|w| w[0] < w[1]));
            if let Some(m) = t.unstable_at {
                assert!(t.scale.iter().all(|&k| k < m), "{m}");
            }
            for i in (0..TRADE_OFF_POINTS).step_by(6) {
                let k = t.scale[i];
                let scaled = Mat::from_fn(1, 1, |_, _| k * d.gain[(0, 0)]);
                let c = check(l, Feedback::Gain(scaled.as_ref()), &lag).unwrap();
                assert_eq!(c.stable, t.norm[i].is_some(), "scale {k}");
                if let (Some(n), Some(want)) = (t.norm[i], c.true_norm) {
                    crate::assert_close!(n, want.value, rel = 2e-7, "scale {k}");
                    assert_eq!(
                        t.phase_margin_deg[i].is_some(),
                        c.phase_margin_deg.is_some()
                    );
                    if let (Some(a), Some(b)) = (t.phase_margin_deg[i], c.phase_margin_deg) {
                        crate::assert_close!(a, b, abs = 1e-9, "scale {k}");
                    }
                }
            }
        }
    }

    /// One pair: the margin against the loop gain evaluated afresh (the
    /// modal loop's transfer times the chain's own response over its
    /// ideal differentiator), its crossings of `|L| = 1` found on a log
    /// grid of 4e5 points and interpolated: 180° − |arg L| there, to
    /// 1e-3° (the interpolation's error is second order in the step).
    #[test]
    fn the_phase_margin_is_the_angle_to_minus_one_where_the_loop_gain_is_one() {
        let (l, chain) = (loop_(), chain());
        let lag = Lag::of(&chain).unwrap();
        let mut crossed = 0;
        for k in [0.003, 0.01, 0.05, 0.2] {
            let g = Mat::from_fn(1, 1, |_, _| k);
            let closed = LoopThrough::new(&l, &lag, Feedback::Gain(g.as_ref())).unwrap();
            let got = phase_margin(&closed).unwrap();
            let loop_gain = |w: f64| {
                let s = c64::new(0.0, w);
                l.open_loop_at(s)[(0, 0)] * chain.response(s) / (s * 0.01) * k
            };
            let n = 400_000;
            let w = |i: usize| 2.0 * PI * 0.1 * 1e7f64.powf(i as f64 / n as f64);
            let mut want: Option<f64> = None;
            let mut previous = (w(0), loop_gain(w(0)).norm() - 1.0);
            for i in 1..=n {
                let here = (w(i), loop_gain(w(i)).norm() - 1.0);
                if (previous.1 < 0.0) != (here.1 < 0.0) {
                    let t = previous.1 / (previous.1 - here.1);
                    let at = previous.0 + t * (here.0 - previous.0);
                    let margin = 180.0 - loop_gain(at).arg().abs().to_degrees();
                    want = Some(want.map_or(margin, |m: f64| m.min(margin)));
                }
                previous = here;
            }
            match (got, want) {
                (Some(a), Some(b)) => {
                    crossed += 1;
                    crate::assert_close!(a, b, abs = 1e-3, "gain {k}: {a}° vs {b}°");
                }
                (a, b) => assert_eq!(a, b, "gain {k}"),
            }
        }
        assert!(crossed >= 2, "the gains must reach |L| = 1");
    }

    /// Without a lag a collocated loop is positive real: every locus of
    /// `G·T(jω)` (`G` symmetric positive definite) lies in the closed right
    /// half plane, so wherever it reaches 1 the margin is at least 90°, for
    /// one pair and for several.
    #[test]
    fn a_lag_free_collocated_loop_keeps_ninety_degrees() {
        for (l, g) in [
            (loop_(), Mat::from_fn(1, 1, |_, _| 5.0)),
            (
                crate::testing::beam_like(8, 2, 0.02, 3),
                Mat::from_fn(2, 2, |i, j| if i == j { 40.0 } else { 10.0 }),
            ),
        ] {
            let closed = LoopThrough::new(&l, &Lag::none(), Feedback::Gain(g.as_ref())).unwrap();
            let margin = phase_margin(&closed).unwrap().expect("a crossing");
            assert!(margin >= 90.0 - 1e-9, "{margin}°");
        }
    }

    /// The margin at a confirmed crossing is the one the bisection on the
    /// count brackets, for stable loops and for unstable ones (the
    /// crossing is exact; the bisection stops within 1e-4).
    #[test]
    fn the_crossing_margin_is_the_one_the_bisection_brackets() {
        let l = loop_();
        let lag = Lag::of(&chain()).unwrap();
        for k in [0.003, 0.01, 0.2, 1.0, 5.0] {
            let g = Mat::from_fn(1, 1, |_, _| k);
            let closed = LoopThrough::new(&l, &lag, Feedback::Gain(g.as_ref())).unwrap();
            let stable = closed.unstable_poles().unwrap() == 0;
            let crossing = gain_margin(&closed, stable).unwrap();
            let unstable_at = |k: f64| Ok(closed.scaled(k).unstable_poles()? > 0);
            let bisected = margin(stable, unstable_at).unwrap();
            match (crossing, bisected) {
                (Some(a), Some(b)) => assert!(
                    a <= b && b - a <= 1e-4 * b,
                    "gain {k}: crossing {a}, bisection {b}"
                ),
                (a, b) => assert_eq!(a, b, "gain {k}"),
            }
        }
    }
}
