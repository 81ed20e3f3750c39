//! Stage `damping`: the Rayleigh coefficients `D = α1·M + α2·K` fitted to
//! measured open-loop frequency responses (paper §7).
//!
//! The model is the collocated PZT loop of §8.1 through the config's sensor
//! chain: `H(s) = g·B0ᵀ(Ms² + Ds + κK)⁻¹B0·C(s)`, with `C(s)` the chain
//! (or `s`, an ideal differentiator, when the config has none). The
//! instrument gain `g` and the stiffness scale `κ` are unknown on a real rig
//! and are fitted with `α1`, `α2`: a handbook modulus never matches, and a
//! peak compared at the wrong frequency says nothing about damping. In
//! modal coordinates each term is `bᵢ²/(s² + (α1 + α2κωᵢ²)s + κωᵢ²)`.
//!
//! The objective is the paper's: the RMS of the dB error between measured
//! and model magnitude. It is taken on the measured bins themselves, at
//! each resonance found in the data and its neighbours (or over the whole
//! band), never on interpolated peak maxima. A peak's height is about
//! `g·bᵢ²/cᵢ`, so heights alone cannot separate the gain from the damping;
//! the widths and off-resonance levels on the neighbouring bins can. With
//! `damping.upper_residual`, a constant `R` beside the modes (LSFD's upper
//! residual) is fitted as well, linearly, since it may take either sign.
//! The other parameters are fitted as logarithms, which keeps them positive, by
//! argmin's trust-region method on the analytic Jacobian (Gauss–Newton
//! Hessian `JᵀJ`, Steihaug steps); the start comes from the data
//! (half-power damping ratios, a line `ζ(ω) = α1/(2ω) + α2ω/2` through them,
//! levels and frequencies at the peaks). Standard uncertainties come from
//! the Jacobian at the optimum. An exponential window recorded in a file is
//! removed by evaluating the model at `s + 1/τ`, which is what the window
//! does to every mode.
//!
//! Hammer FRFs (a point force to a point sensor, [`Path::Point`]) are
//! fitted by the same objective on the same modes, alone or with the loop's:
//! each term is `φᵢ(x_a)φᵢ(x_s)·sᵏ/(s² + (α1 + α2νᵢωᵢ²)s + νᵢωᵢ²)` in
//! physical units, times one hammer gain `g_h` for them all (the sensors'
//! calibration and the model's mass, near 1 on a calibrated rig). One set
//! of Rayleigh coefficients and stiffness factors serves every path. A
//! free end's rigid-body modes (ω = 0, listed after the flexible ones) are
//! kept for hammer paths, undamped: a Rayleigh `α1` on them would be a real
//! pole at `−α1`, which a suspended specimen's mass line does not show.

use crate::dynamics::{FittedModes, ModalLoop, Mode, PointPath, RayleighDamping, SensorChain, jw};
use crate::error::{Error, Result};
use crate::fitting::assignment::{self, Assignment};
use crate::formats::response::FrequencyResponse;
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use argmin::core::{CostFunction, Executor, Gradient, Hessian, State};
use argmin::solver::trustregion::{Steihaug, TrustRegion};
use faer::c64;
use faer::linalg::solvers::DenseSolveCore;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::{LN_10, PI};

/// Which bins the objective compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Each measured resonance's bin and its neighbours.
    #[default]
    Peaks,
    /// Every bin in the band.
    Band,
}

/// The `[damping]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingConfig {
    /// The open-loop measurements to fit: files as the inventory names
    /// them, and hammer FRFs to a point sensor as `<point>: <channel>`;
    /// empty: every open-loop measurement of either kind.
    #[serde(default)]
    pub measurements: Vec<String>,
    #[serde(default)]
    pub objective: Objective,
    /// Bins on each side of a peak's bin (for `peaks`).
    #[serde(default = "default_neighbours")]
    pub peak_neighbours: usize,
    /// Frequency band to use, Hz; default the whole trace.
    #[serde(default)]
    pub band_hz: Option<[f64; 2]>,
    /// How far a peak must rise above the valleys around it to count as a
    /// resonance, dB.
    #[serde(default = "default_prominence")]
    pub min_prominence_db: f64,
    /// How the model's frequencies follow the measurement.
    #[serde(default)]
    pub frequencies: Frequencies,
    /// Include the bonded pairs' mass and bending stiffness in the model
    /// (the paper's model leaves them out; on a thin beam they shift mode
    /// shapes near the patch by several per cent).
    #[serde(default = "default_patches")]
    pub patches_in_model: bool,
    /// The model mode (1-based) of each peak of the first measurement, in
    /// ascending frequency, where the automatic match is ambiguous; by
    /// default the peaks are matched to the modes as a whole.
    #[serde(default)]
    pub peak_modes: Option<Vec<usize>>,
    /// The most trust-region iterations the fit may take before it stops,
    /// converged or not (a fit that stops unconverged says so).
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u64,
    /// Fit an upper residual beside the modes (LSFD's): a constant in the
    /// modal sum for what the model's modes above the band get wrong, so
    /// that a coarse mesh fits the band too ([`Params::residual`]). On by
    /// default: the collocated loop's modal sum converges slowly, and on
    /// the shipped data at the paper's 20 elements the modes alone leave
    /// 3.6 dB RMS over the band (the in-band anti-resonances sit where the
    /// coarse mesh's high modes put them), the residual 0.55 dB. The
    /// design keeps the modes only; the validation's model carries it
    /// ([`crate::control::designs::DesignLoop::upper_residual`]).
    #[serde(default = "default_upper_residual")]
    pub upper_residual: bool,
}

fn default_upper_residual() -> bool {
    true
}

fn default_max_iterations() -> u64 {
    ROUND_ITERATIONS * 25
}

/// The largest `damping.max_iterations` accepted.
pub const MAX_ITERATIONS: u64 = 100_000;

fn default_patches() -> bool {
    true
}

/// How the model's natural frequencies are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Frequencies {
    /// Each mode with a measured resonance gets its own stiffness factor,
    /// so every peak is compared at its own frequency; the other modes
    /// take the factors' geometric mean.
    #[default]
    PerMode,
    /// One stiffness scale `κ` for all modes.
    Scale,
    /// The model's frequencies as computed (κ = 1).
    Fixed,
}

fn default_neighbours() -> usize {
    3
}
fn default_prominence() -> f64 {
    6.0
}

impl Default for DampingConfig {
    fn default() -> Self {
        DampingConfig {
            measurements: Vec::new(),
            objective: Objective::Peaks,
            peak_neighbours: default_neighbours(),
            band_hz: None,
            min_prominence_db: default_prominence(),
            frequencies: Frequencies::PerMode,
            patches_in_model: true,
            peak_modes: None,
            max_iterations: default_max_iterations(),
            upper_residual: default_upper_residual(),
        }
    }
}

/// The fitted quantities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// The Rayleigh coefficients (`alpha1_per_s`, `alpha2_s` in the
    /// published JSON, beside the other fields).
    #[serde(flatten)]
    pub rayleigh: RayleighDamping,
    /// Instrument gain `g` of the loop, measured units per model unit; 1
    /// (the model's own coupling, not fitted) when no loop FRF is fitted.
    pub gain: f64,
    /// The hammer gain `g_h`: hammer FRFs over the model's point FRFs (both
    /// physical), when hammer FRFs are fitted.
    #[serde(default)]
    pub point_gain: Option<f64>,
    /// `κ`: the model's stiffness is `κK` (frequencies `√κ·ωᵢ`); with
    /// per-mode factors, their geometric mean, which the other modes take.
    pub stiffness_scale: f64,
    /// Per-mode stiffness factors `(mode index from 0, νⱼ)`: that mode's
    /// frequency is `√νⱼ·ωᵢ`.
    #[serde(default)]
    pub mode_scales: Vec<(usize, f64)>,
    /// The upper residual `R` (LSFD's): a constant added to the modal sum,
    /// in its units, standing in for what the model's modes above the band
    /// get wrong (a coarse mesh's are too stiff, which moves the band's
    /// anti-resonances). A fitting term only: the design model keeps the
    /// modes alone, as `sR` would make the loop's norm infinite.
    #[serde(default)]
    pub residual: f64,
}

/// The path a measured FRF runs through the beam: what the fit compares
/// it with.
#[derive(Debug, Clone, PartialEq)]
pub enum Path {
    /// The first pair's collocated loop through the sensor chain (an
    /// analyzer's piezo-to-piezo measurement), up to the loop gain `g`.
    Loop,
    /// A point force to a point sensor (a hammer test) on the fit's modes,
    /// up to the hammer gain `g_h`.
    Point(PointPath),
}

/// A measurement the fit may use, with its path.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured<'a> {
    pub response: &'a FrequencyResponse,
    pub path: Path,
}

impl<'a> Measured<'a> {
    /// An analyzer's loop measurement.
    pub fn through_loop(response: &'a FrequencyResponse) -> Self {
        Measured {
            response,
            path: Path::Loop,
        }
    }
}

/// Which gain a trace is measured through, and its modal weights' power
/// of `s` for a point path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Loop,
    Point(i32),
}

/// Where each fitted quantity sits in the parameter vector: `ln α1, ln α2`,
/// the gains fitted (`ln g` with loop FRFs, `ln g_h` with hammer FRFs),
/// then the stiffness (`ln νⱼ` per mode, `ln κ`, or nothing), then the
/// residual `R/R₀` when it is fitted (`R₀` the model's static compliance,
/// so the entry is of order one; `R` may have either sign).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Layout {
    /// The loop gain and the hammer gain: each fitted when a trace of its
    /// kind is (the other is not determined by the data).
    gains: [bool; 2],
    frequencies: Frequencies,
    /// Per-mode stiffness factors fitted (with `PerMode`).
    mode_factors: usize,
    /// `R₀`, when the residual is fitted (loop traces only).
    residual_scale: Option<f64>,
}

impl Layout {
    const ALPHA1: usize = 0;
    const ALPHA2: usize = 1;
    /// No parameter at all: for the response's value alone.
    const VALUE: Layout = Layout {
        gains: [false; 2],
        frequencies: Frequencies::Fixed,
        mode_factors: 0,
        residual_scale: None,
    };

    /// The entry of the gain `kind` is measured through, when fitted.
    fn gain(&self, kind: Kind) -> Option<usize> {
        let slot = usize::from(kind != Kind::Loop);
        self.gains[slot].then(|| 2 + usize::from(slot == 1 && self.gains[0]))
    }

    /// The stiffness entries.
    fn stiffness(&self) -> std::ops::Range<usize> {
        let n = match self.frequencies {
            Frequencies::PerMode => self.mode_factors,
            Frequencies::Scale => 1,
            Frequencies::Fixed => 0,
        };
        let start = 2 + self.gains.iter().filter(|&&g| g).count();
        start..start + n
    }

    fn residual(&self) -> Option<usize> {
        self.residual_scale.map(|_| self.stiffness().end)
    }

    fn len(&self) -> usize {
        self.stiffness().end + usize::from(self.residual_scale.is_some())
    }

    /// What each entry of the parameter vector is, with the modes of
    /// `like` (numbered from 1).
    fn names(&self, like: &Params) -> Vec<String> {
        let mut names = vec!["ln α1".to_owned(), "ln α2".to_owned()];
        if self.gains[0] {
            names.push("ln g (the loop gain)".to_owned());
        }
        if self.gains[1] {
            names.push("ln g_h (the hammer gain)".to_owned());
        }
        match self.frequencies {
            Frequencies::PerMode => names.extend(
                like.mode_scales
                    .iter()
                    .map(|m| format!("ln ν{} (mode {}'s stiffness factor)", m.0 + 1, m.0 + 1)),
            ),
            Frequencies::Scale => names.push("ln κ (the stiffness scale)".to_owned()),
            Frequencies::Fixed => {}
        }
        if self.residual_scale.is_some() {
            names.push("R/R₀ (the upper residual over the static compliance)".to_owned());
        }
        names
    }
}

/// The fit's estimate as it was made: the parameter vector of
/// logarithms (and `R/R₀`) at the optimum and its covariance
/// `s²(JᵀJ)⁻¹`. The standard uncertainties are its diagonal; the
/// Monte Carlo draws from the whole of it, so that the coefficients'
/// correlations (α1 against α2 on a narrow band; κ, the geometric mean of
/// the νⱼ, with them) are kept, and the damping summary publishes it so
/// that others can draw the same loops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// What each entry is.
    pub parameters: Vec<String>,
    pub values: Vec<f64>,
    /// Symmetric, row by row.
    pub covariance: Vec<Vec<f64>>,
    layout: Layout,
    /// The fitted parameters the entries map back onto (their modes,
    /// and what is not fitted).
    like: Params,
}

impl Estimate {
    /// The parameters at the vector `x` (in the order of
    /// [`Estimate::parameters`]).
    pub fn params_at(&self, x: &[f64]) -> Params {
        Params::from_log(x, self.layout, &self.like)
    }

    /// A lower-triangular `L` with `LLᵀ` the covariance, by Cholesky's
    /// factorisation with each pivot at or below `n·ε` of the diagonal's
    /// largest taken as zero (a parameter the data fix exactly, or a
    /// covariance positive semi-definite by rounding); an error when a
    /// pivot is clearly negative: no distribution has that covariance.
    pub fn factor(&self) -> Result<Vec<Vec<f64>>> {
        let c = &self.covariance;
        let n = c.len();
        let largest = (0..n).map(|i| c[i][i].abs()).fold(0.0, f64::max);
        let floor = (n as f64) * f64::EPSILON * largest;
        let mut l = vec![vec![0.0; n]; n];
        for j in 0..n {
            let pivot = c[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
            if pivot < -floor.max(f64::MIN_POSITIVE) || pivot.is_nan() {
                return Err(Error::numerical(
                    "the damping fit's covariance",
                    format!(
                        "not positive semi-definite: the pivot of {} is {pivot:e}",
                        self.parameters[j]
                    ),
                ));
            }
            if pivot <= floor {
                continue;
            }
            let d = pivot.sqrt();
            l[j][j] = d;
            for i in j + 1..n {
                let off = c[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
                l[i][j] = off / d;
            }
        }
        Ok(l)
    }

    /// An estimate of α1 alone (every other parameter fixed at `like`'s),
    /// `ln α1` with standard deviation `sd`: the closed-form cases of the
    /// Monte Carlo's tests.
    #[cfg(test)]
    pub(crate) fn alpha1_only(like: &Params, sd: f64) -> Estimate {
        let layout = Layout {
            gains: [false; 2],
            frequencies: Frequencies::Fixed,
            mode_factors: 0,
            residual_scale: None,
        };
        Estimate {
            parameters: layout.names(like),
            values: like.to_log(layout),
            covariance: vec![vec![sd * sd, 0.0], vec![0.0, 0.0]],
            layout,
            like: like.clone(),
        }
    }
}

impl Params {
    /// The parameter vector laid out as `layout` says.
    fn to_log(&self, layout: Layout) -> Vec<f64> {
        let mut x = vec![self.rayleigh.alpha1_per_s.ln(), self.rayleigh.alpha2_s.ln()];
        if layout.gains[0] {
            x.push(self.gain.ln());
        }
        if layout.gains[1] {
            x.push(self.point_gain.unwrap_or(1.0).ln());
        }
        match layout.frequencies {
            Frequencies::PerMode => x.extend(self.mode_scales.iter().map(|m| m.1.ln())),
            Frequencies::Scale => x.push(self.stiffness_scale.ln()),
            Frequencies::Fixed => {}
        }
        if let Some(r0) = layout.residual_scale {
            x.push(self.residual / r0);
        }
        x
    }

    /// The inverse of [`Params::to_log`], with the modes of `like`.
    fn from_log(x: &[f64], layout: Layout, like: &Params) -> Self {
        let stiffness = &x[layout.stiffness()];
        let mode_scales: Vec<(usize, f64)> = match layout.frequencies {
            Frequencies::PerMode => like
                .mode_scales
                .iter()
                .zip(stiffness)
                .map(|(m, v)| (m.0, v.exp()))
                .collect(),
            _ => Vec::new(),
        };
        let stiffness_scale = match layout.frequencies {
            Frequencies::PerMode if !mode_scales.is_empty() => {
                (stiffness.iter().sum::<f64>() / mode_scales.len() as f64).exp()
            }
            Frequencies::Scale => stiffness[0].exp(),
            _ => 1.0,
        };
        Params {
            rayleigh: RayleighDamping {
                alpha1_per_s: x[Layout::ALPHA1].exp(),
                alpha2_s: x[Layout::ALPHA2].exp(),
            },
            gain: layout.gain(Kind::Loop).map_or(like.gain, |i| x[i].exp()),
            point_gain: match layout.gain(Kind::Point(0)) {
                Some(i) => Some(x[i].exp()),
                None => like.point_gain,
            },
            stiffness_scale,
            mode_scales,
            residual: match (layout.residual(), layout.residual_scale) {
                (Some(i), Some(r0)) => x[i] * r0,
                _ => 0.0,
            },
        }
    }

    /// Mode `i`'s stiffness factor.
    fn factor(&self, i: usize) -> f64 {
        self.mode_scales
            .iter()
            .find(|m| m.0 == i)
            .map_or(self.stiffness_scale, |m| m.1)
    }

    /// The fitted Rayleigh coefficients.
    pub fn rayleigh(&self) -> RayleighDamping {
        self.rayleigh
    }
}

impl FittedModes for Params {
    /// The fitted modes of a model whose undamped frequencies are `omega`
    /// (rad/s): each frequency moved by its stiffness factor `k`, to
    /// `√k·ωᵢ`, and damped by the Rayleigh coefficients, whose modal
    /// damping `α1 + α2·k·ωᵢ²` gives `ζᵢ = (α1 + α2·k·ωᵢ²)/(2√k·ωᵢ)`. A
    /// rigid-body mode (ω = 0) stays undamped, as the fit has it.
    fn fitted_modes(&self, omega: &[f64]) -> Vec<Mode> {
        omega
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                if w == 0.0 {
                    return Mode {
                        omega: 0.0,
                        zeta: 0.0,
                    };
                }
                let k = self.factor(i);
                let fitted = k.sqrt() * w;
                // ζ(√k·ωᵢ) of the fitted coefficients: the same as
                // (α1 + α2·k·ωᵢ²)/(2√k·ωᵢ).
                Mode {
                    omega: fitted,
                    zeta: self.rayleigh().ratio(fitted),
                }
            })
            .collect()
    }
}

/// The loop's modal weights `bᵢ²`: the first pair's column of the
/// collocated loop on the model's undamped modes (the pair the analyzer
/// measured), squared.
fn loop_weights(plant: &ModalLoop) -> Vec<f64> {
    (0..plant.modes.len())
        .map(|i| plant.input[(i, 0)].powi(2))
        .collect()
}

/// What follows the modal sum: the chain, or the ideal differentiator.
fn chain_output(chain: &SensorChain, s: c64) -> c64 {
    if chain.differentiator.is_some() {
        chain.response(s)
    } else {
        s * chain.response(s)
    }
}

/// The loop's `H(s)` on `plant` (undamped modes; `params` supplies
/// frequencies and damping) through `chain`; `decay` is the exponential
/// window's `1/τ`.
pub fn response(plant: &ModalLoop, chain: &SensorChain, p: &Params, f_hz: f64, decay: f64) -> c64 {
    let weights = loop_weights(plant);
    let path = (Kind::Loop, weights.as_slice());
    response_and_gradient(plant, chain, p, path, f_hz, decay, Layout::VALUE).0
}

/// `R₀ = Σᵢ bᵢ²/(κωᵢ²)` over the flexible modes, the model's static
/// compliance at `p`'s scale: the size the upper residual is measured in.
pub fn static_compliance(plant: &ModalLoop, p: &Params) -> f64 {
    let weights = loop_weights(plant);
    plant
        .modes
        .iter()
        .enumerate()
        .filter(|(_, m)| m.omega > 0.0)
        .map(|(i, m)| weights[i] / (p.factor(i) * m.omega * m.omega))
        .sum()
}

/// `H` of a trace (its kind and modal weights) and its derivatives with
/// respect to the parameter vector laid out as `layout` says.
fn response_and_gradient(
    plant: &ModalLoop,
    chain: &SensorChain,
    p: &Params,
    (kind, weights): (Kind, &[f64]),
    f_hz: f64,
    decay: f64,
    layout: Layout,
) -> (c64, Vec<c64>) {
    let f = layout.frequencies;
    let s = jw(f_hz) + decay;
    let zero = c64::new(0.0, 0.0);
    // The residual stands in for the loop's modes above the band.
    let mut sum = c64::new(if kind == Kind::Loop { p.residual } else { 0.0 }, 0.0);
    let (mut d1, mut d2) = (zero, zero);
    let mut dk = vec![zero; layout.stiffness().len()];
    let share = 1.0 / p.mode_scales.len().max(1) as f64;
    for (i, m) in plant.modes.iter().enumerate() {
        let (w2, b) = (m.omega * m.omega, weights[i]);
        if w2 == 0.0 {
            // A rigid-body mode: undamped, no stiffness to scale.
            sum += (s * s).inv() * b;
            continue;
        }
        let k = p.factor(i);
        let c = p.rayleigh.alpha1_per_s + p.rayleigh.alpha2_s * k * w2;
        let r = (s * s + s * c + k * w2).inv();
        let rr = r * r * b;
        sum += r * b;
        // ∂r/∂c = −r²s; ∂r/∂(ln k) = −r²(1 + α2s)·kω².
        d1 -= rr * s * p.rayleigh.alpha1_per_s;
        d2 -= rr * s * (p.rayleigh.alpha2_s * k * w2);
        let dlnk = -(rr * (s * p.rayleigh.alpha2_s + 1.0) * (k * w2));
        match f {
            Frequencies::PerMode => match p.mode_scales.iter().position(|m| m.0 == i) {
                Some(j) => dk[j] += dlnk,
                // The geometric mean moves with every factor.
                None => dk.iter_mut().for_each(|d| *d += dlnk * share),
            },
            Frequencies::Scale => dk[0] += dlnk,
            Frequencies::Fixed => {}
        }
    }
    let out = match kind {
        Kind::Loop => chain_output(chain, s) * p.gain,
        Kind::Point(power) => s.powi(power) * p.point_gain.unwrap_or(1.0),
    };
    let h = sum * out;
    let mut grad = vec![zero; layout.len()];
    grad[Layout::ALPHA1] = d1 * out;
    grad[Layout::ALPHA2] = d2 * out;
    if let Some(g) = layout.gain(kind) {
        grad[g] = h;
    }
    for (j, d) in layout.stiffness().zip(dk) {
        grad[j] = d * out;
    }
    if let (Some(i), Some(r0), Kind::Loop) = (layout.residual(), layout.residual_scale, kind) {
        grad[i] = out * r0;
    }
    (h, grad)
}

/// One measurement prepared for the fit: its magnitude in dB and the
/// window decay to add to `s`.
#[derive(Debug, Clone, PartialEq)]
struct Trace {
    file: String,
    kind: Kind,
    /// Per mode of the fit's loop: `bᵢ²` or `φᵢ(x_a)φᵢ(x_s)`.
    weights: Vec<f64>,
    freq_hz: Vec<f64>,
    db: Vec<f64>,
    /// Where the trace is complex; shown, not fitted.
    phase_deg: Option<Vec<f64>>,
    decay: f64,
    peaks: Vec<usize>,
    /// Bins the objective uses.
    bins: Vec<usize>,
}

/// A resonance found in a measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Peak {
    pub file: String,
    pub freq_hz: f64,
    pub level_db: f64,
    /// The model mode (1-based) whose fitted frequency is nearest, if one
    /// is within a factor 1.25 (none: no mode kept explains the peak, as
    /// for a resonance above the highest mode `modal.modes` keeps).
    pub mode: Option<usize>,
    /// Damping ratio from the half-power bandwidth, with the exponential
    /// window's share removed; none where the bins do not resolve it.
    pub zeta_half_power: Option<f64>,
    /// `ζ(ω)` of the fitted Rayleigh line at this mode's model frequency.
    pub zeta_rayleigh: Option<f64>,
}

/// How the peaks of the first measurement were matched to the model's
/// modes before the fit ([`assignment`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Matching {
    /// Pinned by `damping.peak_modes`, or matched as a whole.
    pub pinned: bool,
    /// The 1-based mode of each peak, in ascending frequency (none: no
    /// mode within a factor 1.25).
    pub modes: Vec<Option<usize>>,
    /// Measured over model frequency, the geometric mean over the matches.
    pub frequency_scale: f64,
    /// RMS of the matched peaks' relative frequency errors after the scale.
    pub spread: f64,
    /// Model modes (1-based) the measurement should show, inside its band
    /// at the fit's frequencies and not on a node, that no peak was matched
    /// to: a sign that the peaks went to the wrong modes, or that the beam
    /// config does not describe the rig.
    #[serde(default)]
    pub passed_over: Vec<usize>,
}

/// The fit repeated on a mesh four times as fine (or the finest accepted):
/// what is left of the error there is the damping model's and the data's;
/// the difference from the study's mesh is the mesh's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct MeshCheck {
    pub elements: usize,
    pub rms_db: f64,
    pub rms_db_band: f64,
    pub alpha1_per_s: f64,
    pub alpha2_s: f64,
}

impl MeshCheck {
    pub fn of(fit: &DampingFit, elements: usize) -> MeshCheck {
        MeshCheck {
            elements,
            rms_db: fit.rms_db,
            rms_db_band: fit.rms_db_band,
            alpha1_per_s: fit.params.rayleigh.alpha1_per_s,
            alpha2_s: fit.params.rayleigh.alpha2_s,
        }
    }
}

/// Result of the `damping` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DampingFit {
    pub params: Params,
    /// Standard uncertainties, from the Jacobian at the optimum.
    pub sigma: Params,
    /// The estimate with its covariance, which the σ's summarise.
    pub estimate: Estimate,
    /// RMS dB error on the bins fitted.
    pub rms_db: f64,
    /// RMS dB error over every bin of the band, for comparison.
    pub rms_db_band: f64,
    /// The same with the upper residual set to zero at the fitted
    /// parameters, when one is fitted: what the residual absorbs.
    #[serde(default)]
    pub rms_db_band_modes_only: Option<f64>,
    pub bins: usize,
    pub iterations: u64,
    pub converged: bool,
    pub peaks: Vec<Peak>,
    /// How the first measurement's peaks were matched to modes.
    pub matching: Matching,
    /// The same fit on a finer mesh, when one is allowed: the mesh's share
    /// of the error.
    #[serde(default)]
    pub mesh_check: Option<MeshCheck>,
    /// The loop the fit was made on: the model's undamped modes under
    /// every pair (the model stage damps it with the fitted parameters).
    pub plant: ModalLoop,
    pub files: Vec<String>,
    /// Each measurement beside the fitted model, bin by bin.
    pub comparisons: Vec<TraceFit>,
}

impl DampingFit {
    /// The upper residual and its uncertainty relative to the model's
    /// static compliance `R₀` (zeros when it was not fitted).
    pub fn relative_residual(&self) -> (f64, f64) {
        let r0 = static_compliance(&self.plant, &self.params);
        (self.params.residual / r0, self.sigma.residual / r0)
    }

    /// The fitted parameters the data leave undetermined: relative
    /// standard uncertainty above 100 %, largest first. A fit that stopped
    /// unconverged with none of these was stopped by the iteration cap; with
    /// some, they are why (the peaks do not pin them down).
    pub fn undetermined(&self) -> Vec<(String, f64)> {
        let (p, s) = (&self.params, &self.sigma);
        let mut out: Vec<(String, f64)> = [
            (
                "α1".to_owned(),
                s.rayleigh.alpha1_per_s / p.rayleigh.alpha1_per_s,
            ),
            ("α2".to_owned(), s.rayleigh.alpha2_s / p.rayleigh.alpha2_s),
            ("the gain".to_owned(), s.gain / p.gain),
            (
                "the hammer gain".to_owned(),
                s.point_gain.unwrap_or(0.0) / p.point_gain.unwrap_or(1.0),
            ),
            (
                "the stiffness scale".to_owned(),
                s.stiffness_scale / p.stiffness_scale,
            ),
        ]
        .into_iter()
        .chain(
            p.mode_scales
                .iter()
                .zip(&s.mode_scales)
                .map(|(m, e)| (format!("mode {}'s stiffness factor", m.0 + 1), e.1 / m.1)),
        )
        .filter(|(_, r)| !(r.is_finite() && *r <= 1.0))
        .collect();
        out.sort_by(|a, b| b.1.total_cmp(&a.1));
        out
    }
}

/// One fitted measurement and the fitted model on its bins (in the band).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceFit {
    pub file: String,
    pub freq_hz: Vec<f64>,
    pub measured_db: Vec<f64>,
    pub model_db: Vec<f64>,
    /// Phases, degrees in (−180, 180]: the measured one where the trace is
    /// complex.
    pub measured_phase_deg: Option<Vec<f64>>,
    pub model_phase_deg: Vec<f64>,
    /// Whether each bin is in the objective.
    pub fitted: Vec<bool>,
}

/// Local maxima of `db` that rise at least `min_prominence` above the
/// higher of the two valleys separating them from higher ground.
pub fn find_peaks(db: &[f64], min_prominence: f64) -> Vec<usize> {
    let n = db.len();
    let mut out = Vec::new();
    for k in 1..n.saturating_sub(1) {
        if !(db[k] > db[k - 1] && db[k] >= db[k + 1]) {
            continue;
        }
        let valley = |range: &mut dyn Iterator<Item = usize>| {
            let mut low = db[k];
            for j in range {
                if db[j] > db[k] {
                    break;
                }
                low = low.min(db[j]);
            }
            low
        };
        let left = valley(&mut (0..k).rev());
        let right = valley(&mut (k + 1..n));
        if db[k] - left.max(right) >= min_prominence {
            out.push(k);
        }
    }
    out
}

/// `ζ ≈ (f₂ − f₁)/(2f₀)` from where the magnitude falls 3 dB below the peak
/// on either side, interpolated between bins; none when fewer than two bins
/// lie above the half-power level (the grid does not resolve the peak).
pub fn half_power_ratio(freq_hz: &[f64], db: &[f64], k: usize) -> Option<f64> {
    let level = db[k] - 10.0 * 2f64.log10();
    let cross = |range: &mut dyn Iterator<Item = usize>, step: isize| -> Option<(f64, usize)> {
        for (inside, j) in range.enumerate() {
            let next = (j as isize + step) as usize;
            if db[next] < level {
                let t = (db[j] - level) / (db[j] - db[next]);
                return Some((freq_hz[j] + t * (freq_hz[next] - freq_hz[j]), inside));
            }
        }
        None
    };
    let (f1, a) = cross(&mut (1..=k).rev(), -1)?;
    let (f2, b) = cross(&mut (k..freq_hz.len() - 1), 1)?;
    (a + b >= 2).then(|| (f2 - f1) / (2.0 * freq_hz[k]))
}

fn prepare(m: &Measured, plant: &ModalLoop, cfg: &DampingConfig) -> Result<Trace> {
    let r = m.response;
    let file = r.file.clone();
    let (kind, weights) = match &m.path {
        Path::Loop => (Kind::Loop, loop_weights(plant)),
        Path::Point(path) => {
            if path.force.len() != plant.modes.len() || path.sensor.len() != plant.modes.len() {
                return Err(Error::numerical(
                    "damping fit",
                    format!(
                        "{file}'s point path has {} force and {} sensor values for {} modes",
                        path.force.len(),
                        path.sensor.len(),
                        plant.modes.len()
                    ),
                ));
            }
            let weights = path.force.iter().zip(&path.sensor).map(|(a, x)| a * x);
            (Kind::Point(path.motion.power()), weights.collect())
        }
    };
    let db = r.magnitude_db().ok_or_else(|| {
        Error::data(
            &file,
            "the trace",
            "a real trace that is not a magnitude",
            "complex values or a magnitude (linear or dB) to fit",
        )
    })?;
    let (lo, hi) = cfg.band_hz.map_or((f64::MIN, f64::MAX), |[a, b]| (a, b));
    let in_band = |k: usize| r.freq_hz[k] > 0.0 && (lo..=hi).contains(&r.freq_hz[k]);
    if let Some(k) =
        (0..db.len()).find(|&k| in_band(k) && (db[k].is_nan() || db[k] == f64::INFINITY))
    {
        return Err(Error::data(
            &file,
            format!("point {k}"),
            format!("magnitude {} dB at {} Hz", db[k], r.freq_hz[k]),
            "a finite magnitude, or −∞ dB for a zero one",
        ));
    }
    // A zero magnitude (−∞ dB) is below the instrument's floor: no dB
    // error can be taken to it, so the fit leaves its bins out.
    let keep: Vec<usize> = (0..db.len())
        .filter(|&k| in_band(k) && db[k].is_finite())
        .collect();
    let freq_hz: Vec<f64> = keep.iter().map(|&k| r.freq_hz[k]).collect();
    let db: Vec<f64> = keep.iter().map(|&k| db[k]).collect();
    let phase_deg = r.phase_deg().map(|p| keep.iter().map(|&k| p[k]).collect());
    if db.len() < 8 {
        return Err(Error::data(
            &file,
            "the band",
            format!("{} points", db.len()),
            "at least 8 points to fit four parameters and see a resonance",
        ));
    }
    let peaks = find_peaks(&db, cfg.min_prominence_db);
    if peaks.is_empty() {
        return Err(Error::data(
            &file,
            "the band",
            "no resonance (no peak rises 6 dB or more above its valleys) — a flat trace or a band without modes",
            format!(
                "at least one resonance with a prominence of {} dB (damping.min_prominence_db)",
                cfg.min_prominence_db
            ),
        ));
    }
    let bins = match cfg.objective {
        Objective::Band => (0..db.len()).collect(),
        Objective::Peaks => {
            let n = cfg.peak_neighbours;
            let mut b: Vec<usize> = peaks
                .iter()
                .flat_map(|&k| k.saturating_sub(n)..=(k + n).min(db.len() - 1))
                .collect();
            b.sort_unstable();
            b.dedup();
            b
        }
    };
    Ok(Trace {
        file,
        kind,
        weights,
        freq_hz,
        db,
        phase_deg,
        decay: r.exponential_window_s.map_or(0.0, |t| 1.0 / t),
        peaks,
        bins,
    })
}

/// The fit's problem for argmin: cost ½Σr² over the chosen bins. A few
/// references: each round of the solver takes its own copy.
#[derive(Clone, Copy)]
struct Problem<'a> {
    plant: &'a ModalLoop,
    chain: &'a SensorChain,
    traces: &'a [Trace],
    layout: Layout,
    /// Which modes carry their own factors.
    like: &'a Params,
    /// The last point evaluated, shared by the copies.
    last: &'a LastEvaluation,
}

/// The residuals (dB) and their Jacobian rows at one point. The trust
/// region asks for the cost of a trial step and then, once the step is
/// taken, for the gradient and the Hessian at the same point: keeping the
/// last point's evaluation makes that one pass over the bins, not three,
/// with the same numbers.
struct Evaluation {
    x: Vec<f64>,
    residuals: Vec<f64>,
    jacobian: Vec<Vec<f64>>,
}

type LastEvaluation = std::sync::Mutex<Option<std::sync::Arc<Evaluation>>>;

impl Problem<'_> {
    /// The residuals and Jacobian at `x`, from [`Problem::last`] when `x`
    /// is the point evaluated last.
    fn at(&self, x: &[f64]) -> std::sync::Arc<Evaluation> {
        // The lock is not held while the bins are evaluated in parallel.
        let kept = self.last_slot().as_ref().filter(|e| e.x == x).cloned();
        if let Some(e) = kept {
            return e;
        }
        let (residuals, jacobian) = self.residuals(x);
        let e = std::sync::Arc::new(Evaluation {
            x: x.to_vec(),
            residuals,
            jacobian,
        });
        *self.last_slot() = Some(e.clone());
        e
    }

    /// The last evaluation's slot. A poisoned lock only means another copy
    /// panicked mid-update: the entry is dropped, never trusted.
    fn last_slot(&self) -> std::sync::MutexGuard<'_, Option<std::sync::Arc<Evaluation>>> {
        self.last.lock().unwrap_or_else(|e| {
            let mut guard = e.into_inner();
            *guard = None;
            guard
        })
    }

    /// Residuals (dB) and their Jacobian rows over every trace's bins;
    /// frequencies in parallel, at least 16 bins a task (a bin costs one
    /// pass over the modes, microseconds): the shipped study's 77 bins are
    /// five tasks, so the mesh check's fit, four times the modes, takes
    /// both cores once the study's own fit is done (at 64 a task, 77 bins
    /// were one).
    fn residuals(&self, x: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>) {
        let params = Params::from_log(x, self.layout, self.like);
        let to_db = 20.0 / LN_10;
        let per: Vec<(f64, Vec<f64>)> = self
            .traces
            .iter()
            .flat_map(|t| t.bins.iter().map(move |&k| (t, k)))
            .collect::<Vec<_>>()
            .par_iter()
            .with_min_len(16)
            .map(|&(t, k)| {
                let (h, d) = response_and_gradient(
                    self.plant,
                    self.chain,
                    &params,
                    (t.kind, &t.weights),
                    t.freq_hz[k],
                    t.decay,
                    self.layout,
                );
                let r = 20.0 * h.norm().log10() - t.db[k];
                let row = d.iter().map(|di| to_db * (di / h).re).collect();
                (r, row)
            })
            .collect();
        per.into_iter().unzip()
    }

    fn jtj(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let e = self.at(x);
        let n = x.len();
        let mut h = vec![vec![0.0; n]; n];
        for row in &e.jacobian {
            for a in 0..n {
                for b in 0..n {
                    h[a][b] += row[a] * row[b];
                }
            }
        }
        h
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        let e = self.at(p);
        Ok(0.5 * e.residuals.iter().map(|v| v * v).sum::<f64>())
    }
}

impl Gradient for Problem<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, p: &Vec<f64>) -> std::result::Result<Vec<f64>, argmin::core::Error> {
        let e = self.at(p);
        let mut g = vec![0.0; p.len()];
        for (ri, row) in e.residuals.iter().zip(&e.jacobian) {
            for i in 0..p.len() {
                g[i] += ri * row[i];
            }
        }
        Ok(g)
    }
}

/// Trust-region iterations per round, and rounds at most.
const ROUND_ITERATIONS: u64 = 8;

impl Hessian for Problem<'_> {
    type Param = Vec<f64>;
    type Hessian = Vec<Vec<f64>>;
    /// The Gauss–Newton Hessian `JᵀJ` (the residuals' curvature is left out,
    /// as it vanishes at a good fit).
    fn hessian(&self, p: &Vec<f64>) -> std::result::Result<Vec<Vec<f64>>, argmin::core::Error> {
        Ok(self.jtj(p))
    }
}

/// The starting point, from the data: the stiffness scale that puts the
/// strongest model mode under the strongest peak, a Rayleigh line through
/// the half-power damping ratios, and the gain that matches the levels.
/// The mode nearest `w` in frequency at scale `scale` (measured over
/// model), if one is within [`assignment::REACH`].
fn nearest_mode(plant: &ModalLoop, scale: f64, w: f64) -> Option<usize> {
    let d = |i: usize| (scale * plant.modes[i].omega / w).ln().abs();
    (0..plant.modes.len())
        .min_by(|&a, &b| d(a).total_cmp(&d(b)))
        .filter(|&i| d(i) <= assignment::REACH.ln())
}

/// Which mode each peak of the first trace is ([`assignment`]): the
/// user's `damping.peak_modes`, or the best match of the peaks as a whole.
fn assign_peaks(plant: &ModalLoop, t0: &Trace, pinned: Option<&[usize]>) -> Result<Assignment> {
    let peaks: Vec<f64> = t0.peaks.iter().map(|&k| 2.0 * PI * t0.freq_hz[k]).collect();
    // The flexible modes (the rigid ones follow them and have no peak).
    let omega: Vec<f64> = plant
        .frequencies()
        .into_iter()
        .filter(|&w| w > 0.0)
        .collect();
    if let Some(modes) = pinned {
        return assignment::pinned(&omega, &peaks, modes, "damping.peak_modes");
    }
    let level = levels(t0, &omega);
    assignment::assign(&omega, &level, &peaks).ok_or_else(|| {
        Error::data(
            &t0.file,
            "its resonances",
            format!(
                "no model mode within a factor {ANCHOR} in frequency of any of its {} peaks \
                 (the model's modes span {:.4} to {:.4} Hz)",
                peaks.len(),
                omega[0] / (2.0 * PI),
                omega[omega.len() - 1] / (2.0 * PI),
            ),
            "a beam config that describes the rig",
        )
    })
}

/// How strongly a trace shows each of the modes `omega`: a resonance's
/// height, `|wᵢ|ωᵢᵏ/(2ζᵢωᵢ²)` with ζ alike (the loop's output is a
/// velocity, k = 1).
fn levels(t: &Trace, omega: &[f64]) -> Vec<f64> {
    let power = match t.kind {
        Kind::Loop => 1,
        Kind::Point(k) => k,
    };
    (0..omega.len())
        .map(|i| t.weights[i].abs() * omega[i].powi(power - 2))
        .collect()
}

/// The flexible modes `t` should show in its band at `p`'s frequencies
/// (not on a node: [`assignment::VISIBLE`]) that no peak was matched to.
fn passed_over(plant: &ModalLoop, t: &Trace, assigned: &Assignment, p: &Params) -> Vec<usize> {
    let omega: Vec<f64> = plant
        .frequencies()
        .into_iter()
        .filter(|&w| w > 0.0)
        .collect();
    let level = levels(t, &omega);
    let top = level.iter().copied().fold(0.0, f64::max);
    let (lo, hi) = (t.freq_hz[0], t.freq_hz[t.freq_hz.len() - 1]);
    (0..omega.len())
        .filter(|&i| {
            let hz = p.factor(i).sqrt() * omega[i] / (2.0 * PI);
            level[i] >= assignment::VISIBLE * top
                && (lo..=hi).contains(&hz)
                && !assigned.modes.contains(&Some(i))
        })
        .map(|i| i + 1)
        .collect()
}

/// How far apart in frequency a peak and its mode may start ([`assignment`]).
const ANCHOR: f64 = 3.0;

fn start(
    plant: &ModalLoop,
    chain: &SensorChain,
    traces: &[Trace],
    frequencies: Frequencies,
    assigned: &Assignment,
) -> Params {
    let t0 = &traces[0];
    let w_peak = t0
        .peaks
        .iter()
        .zip(&assigned.modes)
        .find(|(_, m)| m.is_some())
        .map_or(2.0 * PI * t0.freq_hz[t0.peaks[0]], |(&k, _)| {
            2.0 * PI * t0.freq_hz[k]
        });
    let kappa = if frequencies != Frequencies::Fixed {
        assigned.scale.powi(2)
    } else {
        1.0
    };
    // Per mode: each peak's own factor; the first trace's peaks by the
    // assignment, the others' by the nearest mode within reach (the
    // stronger peak where two claim one mode).
    let mut mode_scales: Vec<(usize, f64, f64)> = Vec::new();
    if frequencies == Frequencies::PerMode {
        let mut claim = |i: usize, w: f64, db: f64| {
            let nu = (w / plant.modes[i].omega).powi(2);
            match mode_scales.iter_mut().find(|m| m.0 == i) {
                Some(m) if m.2 >= db => {}
                Some(m) => *m = (i, nu, db),
                None => mode_scales.push((i, nu, db)),
            }
        };
        for (&k, m) in t0.peaks.iter().zip(&assigned.modes) {
            if let Some(i) = *m {
                claim(i, 2.0 * PI * t0.freq_hz[k], t0.db[k]);
            }
        }
        for t in &traces[1..] {
            for &k in &t.peaks {
                let w = 2.0 * PI * t.freq_hz[k];
                if let Some(i) = nearest_mode(plant, kappa.sqrt(), w) {
                    claim(i, w, t.db[k]);
                }
            }
        }
        mode_scales.sort_by_key(|m| m.0);
    }
    let mode_scales: Vec<(usize, f64)> = mode_scales.into_iter().map(|m| (m.0, m.1)).collect();
    let kappa = if mode_scales.is_empty() {
        kappa
    } else {
        (mode_scales.iter().map(|m| m.1.ln()).sum::<f64>() / mode_scales.len() as f64).exp()
    };
    // ζ(ω) = α1/(2ω) + α2ω/2 by least squares on the resolved peaks.
    let mut pts = Vec::new();
    for t in traces {
        for &k in &t.peaks {
            if let Some(z) = half_power_ratio(&t.freq_hz, &t.db, k) {
                let w = 2.0 * PI * t.freq_hz[k];
                let z = z - t.decay / w;
                if z > 0.0 {
                    pts.push((w, z));
                }
            }
        }
    }
    let (mut a1, mut a2) = (0.0, 0.0);
    if pts.len() >= 2 {
        let (mut s11, mut s12, mut s22, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(w, z) in &pts {
            let (u, v) = (0.5 / w, 0.5 * w);
            s11 += u * u;
            s12 += u * v;
            s22 += v * v;
            y1 += u * z;
            y2 += v * z;
        }
        let det = s11 * s22 - s12 * s12;
        if det.abs() > 0.0 {
            a1 = (s22 * y1 - s12 * y2) / det;
            a2 = (s11 * y2 - s12 * y1) / det;
        }
    }
    let zeta0 = pts.first().map_or(0.01, |p| p.1);
    // Neither coefficient may start at zero (they are fitted as logarithms):
    // give a missing one a share of the first peak's damping.
    let w0 = pts.first().map_or(w_peak, |p| p.0);
    if a1.is_nan() || a1 <= 0.0 {
        a1 = 0.1 * zeta0 * 2.0 * w0;
    }
    if a2.is_nan() || a2 <= 0.0 {
        a2 = 0.1 * zeta0 * 2.0 / w0;
    }
    let mut p = Params {
        rayleigh: RayleighDamping {
            alpha1_per_s: a1,
            alpha2_s: a2,
        },
        gain: 1.0,
        point_gain: traces.iter().any(|t| t.kind != Kind::Loop).then_some(1.0),
        stiffness_scale: kappa,
        mode_scales,
        residual: 0.0,
    };
    // Each gain as matches its traces' peak levels on average (in dB).
    let level = |loop_traces: bool| {
        let mut offsets = Vec::new();
        for t in traces
            .iter()
            .filter(|t| (t.kind == Kind::Loop) == loop_traces)
        {
            for &k in &t.peaks {
                let h = trace_response(plant, chain, &p, t, t.freq_hz[k]).norm();
                offsets.push(t.db[k] - 20.0 * h.log10());
            }
        }
        offsets.sort_by(f64::total_cmp);
        offsets
            .get(offsets.len() / 2)
            .map(|db| 10f64.powf(db / 20.0))
    };
    let (loop_gain, point_gain) = (level(true), level(false));
    p.gain = loop_gain.unwrap_or(1.0);
    p.point_gain = point_gain;
    p
}

/// A trace's model response at `f_hz` at `p`.
fn trace_response(plant: &ModalLoop, chain: &SensorChain, p: &Params, t: &Trace, f_hz: f64) -> c64 {
    let path = (t.kind, t.weights.as_slice());
    response_and_gradient(plant, chain, p, path, f_hz, t.decay, Layout::VALUE).0
}

impl DampingConfig {
    /// Checks the section's values on their own (the measurements it names
    /// are checked against the inventory by the fit).
    pub fn validate(&self) -> Result<()> {
        if !(self.min_prominence_db.is_finite() && self.min_prominence_db > 0.0) {
            return Err(Error::invalid(
                "damping.min_prominence_db",
                self.min_prominence_db,
                "a positive number of dB",
            ));
        }
        if let Some([a, b]) = self.band_hz
            && !(a.is_finite() && b.is_finite() && a >= 0.0 && a < b)
        {
            return Err(Error::invalid(
                "damping.band_hz",
                format!("[{a}, {b}]"),
                "[low, high] with 0 ≤ low < high, Hz",
            ));
        }
        crate::error::count_in(
            "damping.max_iterations",
            self.max_iterations,
            1..=MAX_ITERATIONS,
        )
    }
}

/// Runs the fit on the measurements named by `cfg` (or every open-loop
/// one, analyzer's and hammer's alike). `plant` is the model's undamped
/// loop: its flexible modes, then any rigid-body modes (ω = 0), which only
/// hammer paths see; point paths give a value per mode of it.
pub fn fit(
    plant: &ModalLoop,
    chain: &SensorChain,
    measured: &[Measured],
    cfg: &DampingConfig,
) -> Result<DampingFit> {
    cfg.validate()?;
    chain.validate("sensor_chain")?;
    let chosen = chosen_measurements(measured, cfg)?;
    let flexible = plant.modes.iter().take_while(|m| m.omega > 0.0).count();
    if flexible == 0 || plant.modes[flexible..].iter().any(|m| m.omega > 0.0) {
        return Err(Error::numerical(
            "damping fit",
            "the model has no flexible mode, or a rigid-body mode before a flexible one",
        ));
    }
    let traces = chosen
        .iter()
        .map(|m| prepare(m, plant, cfg))
        .collect::<Result<Vec<_>>>()?;
    let assigned = assign_peaks(plant, &traces[0], cfg.peak_modes.as_deref())?;
    let initial = start(plant, chain, &traces, cfg.frequencies, &assigned);
    let has_loop = traces.iter().any(|t| t.kind == Kind::Loop);
    let layout = Layout {
        gains: [has_loop, initial.point_gain.is_some()],
        frequencies: cfg.frequencies,
        mode_factors: initial.mode_scales.len(),
        residual_scale: (cfg.upper_residual && has_loop)
            .then(|| static_compliance(plant, &initial)),
    };
    let last = LastEvaluation::default();
    let problem = Problem {
        plant,
        chain,
        traces: &traces,
        layout,
        like: &initial,
        last: &last,
    };
    let m: usize = traces.iter().map(|t| t.bins.len()).sum();
    if m <= layout.len() {
        return Err(Error::data(
            &traces[0].file,
            "the bins fitted",
            format!("{m} bins"),
            format!(
                "more bins than the {} parameters (widen damping.peak_neighbours or use objective = \"band\")",
                layout.len()
            ),
        ));
    }
    let minimum = minimise_staged(problem, &initial, cfg.max_iterations)?;
    let params = Params::from_log(&minimum.x, layout, &initial);
    if cfg.peak_modes.is_none() {
        stayed_at_peaks(plant, &initial, &params)?;
    }
    let (sigma, covariance, rms_db) = uncertainties(&problem, &minimum.x, &params, m)?;
    let estimate = Estimate {
        parameters: layout.names(&params),
        values: minimum.x.clone(),
        covariance,
        layout,
        like: params.clone(),
    };
    let comparisons = trace_fits(plant, chain, &traces, &params);
    let rms_db_band = band_rms(&comparisons);
    let rms_db_band_modes_only = layout.residual_scale.map(|_| {
        let modes_only = Params {
            residual: 0.0,
            ..params.clone()
        };
        band_rms(&trace_fits(plant, chain, &traces, &modes_only))
    });
    let passed_over = passed_over(plant, &traces[0], &assigned, &params);
    Ok(DampingFit {
        peaks: fitted_peaks(plant, &traces, &params),
        params,
        sigma,
        estimate,
        rms_db,
        rms_db_band,
        rms_db_band_modes_only,
        bins: m,
        iterations: minimum.iterations,
        converged: minimum.converged,
        matching: Matching {
            pinned: cfg.peak_modes.is_some(),
            modes: assigned.modes.iter().map(|m| m.map(|i| i + 1)).collect(),
            frequency_scale: assigned.scale,
            spread: assigned.spread.exp_m1(),
            passed_over,
        },
        mesh_check: None,
        plant: ModalLoop::new(
            plant.modes[..flexible].to_vec(),
            plant.input.subrows(0, flexible).to_owned(),
        )?,
        files: traces.iter().map(|t| t.file.clone()).collect(),
        comparisons,
    })
}

/// The RMS dB error over every bin of every comparison.
fn band_rms(comparisons: &[TraceFit]) -> f64 {
    let band: Vec<f64> = comparisons
        .iter()
        .flat_map(|c| c.model_db.iter().zip(&c.measured_db).map(|(m, d)| m - d))
        .collect();
    (band.iter().map(|v| v * v).sum::<f64>() / band.len() as f64).sqrt()
}

/// The measurements `cfg` names (every open-loop one when it names none).
fn chosen_measurements<'m, 'r>(
    measured: &'m [Measured<'r>],
    cfg: &DampingConfig,
) -> Result<Vec<&'m Measured<'r>>> {
    let chosen: Vec<&Measured> = if cfg.measurements.is_empty() {
        measured
            .iter()
            .filter(|m| m.response.role == crate::formats::response::Role::OpenLoop)
            .collect()
    } else {
        cfg.measurements
            .iter()
            .map(|f| {
                measured
                    .iter()
                    .find(|m| &m.response.file == f)
                    .ok_or_else(|| {
                        Error::invalid(
                            "damping.measurements",
                            format!("{f:?}"),
                            "files listed as [[response]] entries, or hammer FRFs to a \
                         point sensor named `<point>: <channel>`",
                        )
                    })
            })
            .collect::<Result<_>>()?
    };
    if chosen.is_empty() {
        return Err(Error::invalid(
            "damping.measurements",
            "no open-loop measurement",
            "at least one [[response]] with role = \"open_loop\", or a [[hammer_point]] \
             with a point sensor, to fit",
        ));
    }
    Ok(chosen)
}

/// Where the solver stopped: the log parameters, its iterations, and
/// whether the cost and the parameters had stopped changing.
struct Minimum {
    x: Vec<f64>,
    iterations: u64,
    converged: bool,
}

/// Trust-region Gauss–Newton from `x0`: the Hessian is JᵀJ and each step
/// solves the model problem by Steihaug's truncated CG. The solver has no
/// stopping test of its own, so it runs in rounds of a few iterations
/// until the cost and the parameters stop changing, or `max_iterations`.
fn minimise(problem: Problem<'_>, x0: Vec<f64>, max_iterations: u64) -> Result<Minimum> {
    let numerical =
        |e: argmin::core::Error| Error::numerical("damping fit (trust region)", e.to_string());
    let mut x = x0;
    let mut cost = problem.cost(&x).map_err(numerical)?;
    let (mut iterations, mut converged) = (0u64, false);
    for _round in 0..max_iterations.div_ceil(ROUND_ITERATIONS) {
        if iterations >= max_iterations {
            break;
        }
        let solver = TrustRegion::new(Steihaug::new().with_max_iters(20))
            .with_radius(0.5)
            .map_err(numerical)?;
        let result = Executor::new(problem, solver)
            .configure(|state| {
                let left = max_iterations - iterations;
                state.param(x.clone()).max_iters(left.min(ROUND_ITERATIONS))
            })
            .run()
            .map_err(numerical)?;
        let state = result.state();
        iterations += state.get_iter();
        let next = state.get_best_param().cloned().unwrap_or_else(|| x.clone());
        let next_cost = problem.cost(&next).map_err(numerical)?;
        let step = next
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Only a whole round is evidence: a round cut short by the cap may
        // have had every step refused (the radius not yet shrunk to fit),
        // which leaves the parameters where they were without their being
        // optimal.
        let whole_round = state.get_iter() >= ROUND_ITERATIONS;
        let settled = whole_round
            && ((cost - next_cost).abs() <= 1e-12 * cost.max(f64::MIN_POSITIVE) || step <= 1e-12);
        if next_cost <= cost {
            x = next;
            cost = next_cost;
        }
        if settled || cost == 0.0 {
            converged = true;
            break;
        }
    }
    Ok(Minimum {
        x,
        iterations,
        converged,
    })
}

/// Each per-mode factor starts where its mode sits under its peak; a
/// fitted one that moved the mode beyond [`assignment::REACH`] of that
/// peak has left the data (the cost no longer depends on it there) and
/// would carry an arbitrary mode into every design downstream. Checked
/// on the fit's own matching: peaks pinned by `damping.peak_modes` are
/// fitted as told, and a mode they leave uncovered is named in
/// `matching.passed_over`.
fn stayed_at_peaks(plant: &ModalLoop, initial: &Params, fitted: &Params) -> Result<()> {
    let hz = |i: usize, nu: f64| nu.sqrt() * plant.modes[i].omega / (2.0 * PI);
    for (&(i, start), &(_, nu)) in initial.mode_scales.iter().zip(&fitted.mode_scales) {
        if (nu / start).ln().abs() > 2.0 * assignment::REACH.ln() {
            return Err(Error::numerical(
                "damping fit",
                format!(
                    "mode {} left its peak at {:.1} Hz for {:.4e} Hz (stiffness factor {:.4e}): \
                     the fit found no minimum near the data; pin the peaks' modes \
                     (damping.peak_modes) or fit without the upper residual \
                     (damping.upper_residual = false)",
                    i + 1,
                    hz(i, start),
                    hz(i, nu),
                    nu
                ),
            ));
        }
    }
    Ok(())
}

/// The fit from `initial`, in two stages when the upper residual is
/// fitted: the modes alone first, then the residual released from their
/// optimum. Released from the start, the residual (which may take either
/// sign) can cancel a weak mode near the band's top while that mode's
/// factor runs off the band, where the cost no longer depends on it: a
/// minimum 5 dB off the data whose runaway factor the Monte Carlo cannot
/// draw from (60 and 120 elements of the shipped study did).
fn minimise_staged(problem: Problem<'_>, initial: &Params, max_iterations: u64) -> Result<Minimum> {
    let layout = problem.layout;
    if layout.residual_scale.is_none() {
        return minimise(problem, initial.to_log(layout), max_iterations);
    }
    let modes_only = Layout {
        residual_scale: None,
        ..layout
    };
    let last = LastEvaluation::default();
    let first = minimise(
        Problem {
            layout: modes_only,
            last: &last,
            ..problem
        },
        initial.to_log(modes_only),
        max_iterations,
    )?;
    let mut x0 = first.x;
    x0.push(initial.residual / layout.residual_scale.unwrap_or(1.0));
    let left = max_iterations.saturating_sub(first.iterations);
    if left == 0 {
        // The cap is the whole fit's: its last iterate, not an optimum.
        return Ok(Minimum {
            x: x0,
            iterations: first.iterations,
            converged: false,
        });
    }
    let second = minimise(problem, x0, left)?;
    Ok(Minimum {
        iterations: first.iterations + second.iterations,
        ..second
    })
}

/// The standard deviations of the fitted quantities at the optimum `best`
/// (`params` its physical values) from the covariance of the log
/// parameters, s²(JᵀJ)⁻¹ with s² = SSR/(m − p), that covariance, and the
/// RMS error in dB over the `m` fitted bins.
fn uncertainties(
    problem: &Problem<'_>,
    best: &[f64],
    params: &Params,
    m: usize,
) -> Result<(Params, Vec<Vec<f64>>, f64)> {
    let layout = problem.layout;
    let p_count = layout.len();
    let (r, j) = problem.residuals(best);
    if r.iter().any(|v| !v.is_finite()) {
        return Err(Error::numerical(
            "damping fit",
            "the model's response is not finite at the optimum",
        ));
    }
    let ssr: f64 = r.iter().map(|v| v * v).sum();
    let rms_db = (ssr / m as f64).sqrt();
    let s2 = ssr / (m - p_count) as f64;
    let jtj = faer::Mat::<f64>::from_fn(p_count, p_count, |a, b| {
        j.iter().map(|row| row[a] * row[b]).sum()
    });
    let Ok(llt) = jtj.llt(faer::Side::Lower) else {
        return Err(Error::numerical(
            "damping fit",
            "the parameters are not identifiable from these bins (JᵀJ is singular); \
             use more bins (damping.peak_neighbours) or the whole band",
        ));
    };
    let cov = llt.inverse();
    let sd = |i: usize| (s2 * cov[(i, i)]).max(0.0).sqrt();
    // κ: ln κ itself, or the mean of the ln νⱼ (variance 1ᵀC1/m²).
    let stiffness = layout.stiffness();
    let sd_kappa = match layout.frequencies {
        Frequencies::Scale => sd(stiffness.start),
        Frequencies::PerMode if !stiffness.is_empty() => {
            let total: f64 = stiffness
                .clone()
                .flat_map(|a| stiffness.clone().map(move |b| (a, b)))
                .map(|(a, b)| cov[(a, b)])
                .sum();
            (s2 * total).max(0.0).sqrt() / stiffness.len() as f64
        }
        _ => 0.0,
    };
    let sigma = Params {
        rayleigh: RayleighDamping {
            alpha1_per_s: params.rayleigh.alpha1_per_s * sd(Layout::ALPHA1),
            alpha2_s: params.rayleigh.alpha2_s * sd(Layout::ALPHA2),
        },
        gain: layout.gain(Kind::Loop).map_or(0.0, |i| params.gain * sd(i)),
        point_gain: layout
            .gain(Kind::Point(0))
            .map(|i| params.point_gain.unwrap_or(1.0) * sd(i)),
        stiffness_scale: params.stiffness_scale * sd_kappa,
        mode_scales: params
            .mode_scales
            .iter()
            .enumerate()
            .map(|(j, m)| (m.0, m.1 * sd(stiffness.start + j)))
            .collect(),
        residual: match (layout.residual(), layout.residual_scale) {
            (Some(i), Some(r0)) => r0 * sd(i),
            _ => 0.0,
        },
    };
    let covariance = (0..p_count)
        .map(|a| (0..p_count).map(|b| s2 * cov[(a, b)]).collect())
        .collect();
    Ok((sigma, covariance, rms_db))
}

/// The fitted model beside each measurement over every bin of its band,
/// for the baseline a reader compares with.
fn trace_fits(
    plant: &ModalLoop,
    chain: &SensorChain,
    traces: &[Trace],
    params: &Params,
) -> Vec<TraceFit> {
    traces
        .iter()
        .map(|t| {
            let mut fitted = vec![false; t.db.len()];
            t.bins.iter().for_each(|&k| fitted[k] = true);
            let h: Vec<c64> = t
                .freq_hz
                .iter()
                .map(|&f| trace_response(plant, chain, params, t, f))
                .collect();
            TraceFit {
                file: t.file.clone(),
                freq_hz: t.freq_hz.clone(),
                measured_db: t.db.clone(),
                model_db: h.iter().map(|v| 20.0 * v.norm().log10()).collect(),
                measured_phase_deg: t.phase_deg.clone(),
                model_phase_deg: h.iter().map(|v| v.im.atan2(v.re).to_degrees()).collect(),
                fitted,
            }
        })
        .collect()
}

/// Each measured peak with the fitted mode nearest it (within reach), its
/// half-power damping ratio (the exponential window's share removed) and
/// the fitted Rayleigh ratio of that mode.
fn fitted_peaks(plant: &ModalLoop, traces: &[Trace], params: &Params) -> Vec<Peak> {
    let rayleigh = |w: f64| params.rayleigh.ratio(w);
    let fitted = |i: usize| plant.modes[i].omega * params.factor(i).sqrt();
    let mut peaks = Vec::new();
    for t in traces {
        for &k in &t.peaks {
            let w = 2.0 * PI * t.freq_hz[k];
            let d = |i: usize| (fitted(i) / w).ln().abs();
            let mode = (0..plant.modes.len())
                .min_by(|&a, &b| d(a).total_cmp(&d(b)))
                .filter(|&i| d(i) <= assignment::REACH.ln());
            peaks.push(Peak {
                file: t.file.clone(),
                freq_hz: t.freq_hz[k],
                level_db: t.db[k],
                mode: mode.map(|i| i + 1),
                zeta_half_power: half_power_ratio(&t.freq_hz, &t.db, k).map(|z| z - t.decay / w),
                zeta_rayleigh: mode.map(|i| rayleigh(fitted(i))),
            });
        }
    }
    peaks
}

/// The fitted model beside each measurement it was fitted to:
/// `freq_hz, measured_db, model_db, fitted` (whether the bin is in the
/// objective: 1 or 0), one table per measurement.
pub fn fit_tables(fit: &DampingFit, name: impl Fn(&str) -> String) -> Vec<Table> {
    fit.comparisons
        .iter()
        .map(|c| {
            Table::new(&name(&c.file))
                .with("freq_hz", Some("Hz"), Values::F64(c.freq_hz.clone()))
                .with(
                    "measured_db",
                    Some("dB"),
                    Values::F64(c.measured_db.clone()),
                )
                .with("model_db", Some("dB"), Values::F64(c.model_db.clone()))
                .with(
                    "measured_phase_deg",
                    Some("deg"),
                    Values::OptF64(match &c.measured_phase_deg {
                        Some(p) => p.iter().map(|&v| Some(v)).collect(),
                        None => vec![None; c.freq_hz.len()],
                    }),
                )
                .with(
                    "model_phase_deg",
                    Some("deg"),
                    Values::F64(c.model_phase_deg.clone()),
                )
                .with(
                    "fitted",
                    None,
                    Values::I64(c.fitted.iter().map(|&f| i64::from(f)).collect()),
                )
        })
        .collect()
}

/// Figure 7-1: measured and fitted magnitude of the first measurement,
/// over its phase where the measurement has one (the paper showed the
/// magnitude only).
pub fn magnitude_charts(fit: &DampingFit) -> Vec<LineChart> {
    let c = &fit.comparisons[0];
    let line = |v: &[f64]| c.freq_hz.iter().copied().zip(v.iter().copied()).collect();
    let mut charts = vec![LineChart {
        title: format!(
            "Open loop: measured and fitted (α1 = {:.4} 1/s, α2 = {:.3e} s, RMS {:.2} dB)",
            fit.params.rayleigh.alpha1_per_s, fit.params.rayleigh.alpha2_s, fit.rms_db
        ),
        x_label: "frequency (Hz)".into(),
        y_label: "magnitude (dB)".into(),
        x_axis: Axis::Log,
        series: vec![
            Series::line(&format!("measured ({})", c.file), line(&c.measured_db)),
            Series::line("fitted model", line(&c.model_db)),
        ],
    }];
    if let Some(measured) = &c.measured_phase_deg {
        charts.push(LineChart {
            title: "Phase".into(),
            x_label: "frequency (Hz)".into(),
            y_label: "phase (deg)".into(),
            x_axis: Axis::Log,
            series: vec![
                Series::line("measured", line(measured)),
                Series::line("fitted model", line(&c.model_phase_deg)),
            ],
        });
    }
    charts
}

/// Damping ratio against frequency: the fitted Rayleigh line and each
/// resonance's half-power estimate, where two parameters cannot fit all.
pub fn ratio_chart(fit: &DampingFit) -> LineChart {
    let measured: Vec<(f64, f64)> = fit
        .peaks
        .iter()
        .filter_map(|p| Some((p.freq_hz, p.zeta_half_power?)))
        .collect();
    let (lo, hi) = fit.peaks.iter().fold((f64::MAX, 0.0f64), |(a, b), p| {
        (a.min(p.freq_hz), b.max(p.freq_hz))
    });
    let line = (0..=200)
        .map(|k| {
            let f = lo * 0.7 * (hi * 1.4 / (lo * 0.7)).powf(k as f64 / 200.0);
            let w = 2.0 * PI * f;
            (f, fit.params.rayleigh.ratio(w))
        })
        .collect();
    let mut series = vec![Series::line("Rayleigh fit ζ(ω) = α1/(2ω) + α2·ω/2", line)];
    if !measured.is_empty() {
        series.push(Series::markers(
            "half-power bandwidth, per resonance",
            measured,
        ));
    }
    LineChart {
        title: "Damping ratio per mode".into(),
        x_label: "frequency (Hz)".into(),
        y_label: "damping ratio ζ".into(),
        x_axis: Axis::Log,
        series,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::fem::{self, BeamConfig};
    use crate::beam::modal::{self, ModalConfig};
    use crate::beam::piezo::{self, PiezoConfig};
    use crate::formats::response::{ResponseValues, Role};

    fn chain() -> SensorChain {
        SensorChain::paper()
    }

    /// `f` of the beam `m` with its pairs bonded, as the stages build it.
    fn on_bonded<R>(m: &fem::FemModel, f: impl FnOnce(&piezo::Beam) -> R) -> R {
        let modes = modal::run(m, &ModalConfig::default()).unwrap();
        let piezo = PiezoConfig::pzt5a_at_root();
        let bonded = piezo::BondedModes::of(m, modes.eigenvalues.len(), &piezo).unwrap();
        f(&piezo::Beam {
            model: m,
            modes: &modes,
            piezo: &piezo,
            bonded: Some(&bonded),
        })
    }

    /// The collocated loop of `m` with its pairs bonded.
    fn bonded_loop(m: &fem::FemModel) -> ModalLoop {
        on_bonded(m, |b| ModalLoop::collocated(b).unwrap())
    }

    fn loop_model() -> ModalLoop {
        bonded_loop(&fem::run(&BeamConfig::paper(20)).unwrap())
    }

    fn truth() -> Params {
        Params {
            rayleigh: RayleighDamping {
                alpha1_per_s: 1.5,
                alpha2_s: 2.0e-6,
            },
            gain: 150.0,
            point_gain: None,
            stiffness_scale: 1.04,
            mode_scales: Vec::new(),
            residual: 0.0,
        }
    }

    /// A swept-sine trace of `model` at `p`, with complex noise of relative
    /// size `noise` from a fixed linear congruential stream.
    fn measured(model: &ModalLoop, p: &Params, noise: f64, seed: u64) -> FrequencyResponse {
        let n = 801;
        let freq: Vec<f64> = (0..n)
            .map(|k| 5.0 * 1000f64.powf(k as f64 / (n - 1) as f64))
            .collect();
        let mut uniform = crate::testing::uniform(seed);
        // The sum of 12 uniforms on [−½, ½): a normal good to the 4th moment.
        let mut normal = || (0..12).map(|_| uniform()).sum::<f64>();
        let h: Vec<c64> = freq
            .iter()
            .map(|&f| {
                response(model, &chain(), p, f, 0.0)
                    * (c64::new(normal(), normal()) * (noise / 2f64.sqrt()) + 1.0)
            })
            .collect();
        FrequencyResponse::complex("open.dat", Role::OpenLoop, None, freq, &h)
    }

    #[test]
    fn peaks_are_matched_to_modes_by_their_pattern_not_the_strongest_one() {
        // A rig 40 % stiffer than the model, measured from 500 Hz up. Its
        // strongest peak (mode 9) lies within a factor 1.5 of model modes 9
        // and 10, and mode 10 has the higher level, so a start anchored
        // there (as the fit's used to be) took mode 10 and put every other
        // peak one mode off. Matched as a whole, each peak gets its own
        // mode and the fit finds the rig's stiffness.
        let model = loop_model();
        let kappa = 1.4;
        let rig = Params {
            stiffness_scale: kappa,
            ..truth()
        };
        let cfg = DampingConfig {
            band_hz: Some([500.0, 4000.0]),
            ..DampingConfig::default()
        };
        let trace = measured(&model, &rig, 0.0, 1);
        let fit = super::fit(&model, &chain(), &[Measured::through_loop(&trace)], &cfg).unwrap();
        // The rig's own mode of each peak: the nearest at its stiffness.
        let own: Vec<Option<usize>> = fit
            .peaks
            .iter()
            .map(|p| {
                let w = 2.0 * PI * p.freq_hz;
                let d = |i: usize| (kappa.sqrt() * model.modes[i].omega / w).ln().abs();
                (0..model.modes.len())
                    .min_by(|&a, &b| d(a).total_cmp(&d(b)))
                    .map(|i| i + 1)
            })
            .collect();
        assert!(own.len() >= 3 && own.iter().all(Option::is_some), "{own:?}");
        assert_eq!(fit.matching.modes, own);
        assert!(!fit.matching.pinned);
        crate::assert_close!(fit.matching.frequency_scale, kappa.sqrt(), rel = 0.01);
        let modes: Vec<Option<usize>> = fit.peaks.iter().map(|p| p.mode).collect();
        assert_eq!(modes, own);
        for &(i, nu) in &fit.params.mode_scales {
            crate::assert_close!(nu, kappa, rel = 1e-3, "mode {}: {nu}", i + 1);
        }
        // Pinned one mode up, the fit does as told and says so.
        let shifted: Vec<usize> = own.iter().map(|m| m.unwrap() + 1).collect();
        let pinned = DampingConfig {
            peak_modes: Some(shifted.clone()),
            ..cfg
        };
        let forced =
            super::fit(&model, &chain(), &[Measured::through_loop(&trace)], &pinned).unwrap();
        assert!(forced.matching.pinned);
        let forced_modes: Vec<usize> = forced.matching.modes.iter().map(|m| m.unwrap()).collect();
        assert_eq!(forced_modes, shifted);
        // Matched as a whole nothing in the band is passed over; pinned one
        // mode up, a peak's own mode is (in the band the gap the shift
        // leaves), and the fit names it.
        assert!(fit.matching.passed_over.is_empty(), "{:?}", fit.matching);
        assert!(
            forced
                .matching
                .passed_over
                .iter()
                .any(|m| own.contains(&Some(*m))),
            "{:?}",
            forced.matching
        );
    }

    #[test]
    fn parameters_the_peaks_do_not_determine_are_named() {
        // Peaks from 2 kHz up say almost nothing of α1 (its share of ζ,
        // α1/(2ω), is a few per cent of α2ω/2 there): with 5 % noise its
        // uncertainty exceeds its value, and the fit says so.
        let model = loop_model();
        let cfg = DampingConfig {
            band_hz: Some([2000.0, 5000.0]),
            ..DampingConfig::default()
        };
        let fit = super::fit(
            &model,
            &chain(),
            &[Measured::through_loop(&measured(&model, &truth(), 0.05, 3))],
            &cfg,
        )
        .unwrap();
        let undetermined = fit.undetermined();
        assert_eq!(
            undetermined.first().map(|u| u.0.as_str()),
            Some("α1"),
            "{undetermined:?}"
        );
        assert!(
            undetermined.iter().all(|(name, _)| name != "α2"),
            "{undetermined:?}"
        );
        // On the whole band everything is determined.
        let fit = super::fit(
            &model,
            &chain(),
            &[Measured::through_loop(&measured(&model, &truth(), 0.05, 3))],
            &DampingConfig::default(),
        )
        .unwrap();
        assert!(fit.undetermined().is_empty(), "{:?}", fit.undetermined());
    }

    #[test]
    fn analytic_gradient_matches_central_differences() {
        let model = loop_model();
        let mut per_mode = truth();
        per_mode.mode_scales = vec![(0, 1.03), (2, 1.05), (4, 1.02)];
        per_mode.stiffness_scale = (1.03f64 * 1.05 * 1.02).powf(1.0 / 3.0);
        let mut with_residual = truth();
        with_residual.residual = 0.3 * static_compliance(&model, &with_residual);
        for (f, p, residual) in [
            (Frequencies::Scale, truth(), false),
            (Frequencies::PerMode, per_mode, false),
            (Frequencies::Scale, with_residual, true),
        ] {
            let f = Layout {
                gains: [true, false],
                frequencies: f,
                mode_factors: p.mode_scales.len(),
                residual_scale: residual.then(|| static_compliance(&model, &p)),
            };
            let weights = loop_weights(&model);
            let path = (Kind::Loop, weights.as_slice());
            assert_gradient(&model, &p, path, f, &[13.0, 80.0, 420.0, 2400.0]);
        }
    }

    /// The analytic gradient of a trace's response against central
    /// differences at each of `freqs`: to their truncation, O(step²)
    /// relative to the derivative, plus the rounding of two values of size
    /// |h| over 2·step (α2 moves a 13 Hz resonance by 1e-5 of it).
    fn assert_gradient(
        plant: &ModalLoop,
        p: &Params,
        path: (Kind, &[f64]),
        layout: Layout,
        freqs: &[f64],
    ) {
        let x = p.to_log(layout);
        let h_at = |x: &[f64], hz: f64| {
            let q = Params::from_log(x, layout, p);
            response_and_gradient(plant, &chain(), &q, path, hz, 0.3, layout).0
        };
        for &hz in freqs {
            let (h, d) = response_and_gradient(plant, &chain(), p, path, hz, 0.3, layout);
            assert_eq!(d.len(), x.len());
            for i in 0..x.len() {
                let step = 1e-6;
                let (mut a, mut b) = (x.clone(), x.clone());
                a[i] += step;
                b[i] -= step;
                let fd = (h_at(&a, hz) - h_at(&b, hz)) / (2.0 * step);
                let rounding = 8.0 * f64::EPSILON * h.norm() / step;
                assert!(
                    (fd - d[i]).norm() <= 1e-6 * d[i].norm() + rounding,
                    "{layout:?} {hz} Hz, parameter {i}: {fd} vs {}",
                    d[i]
                );
            }
        }
    }

    #[test]
    fn the_upper_residual_lets_a_coarse_mesh_fit_a_fine_meshs_band() {
        // The rig is the model at 120 elements; the fit's model has 20.
        // Without the residual the coarse modes above the band move the
        // band's anti-resonances; with it the band fits closely.
        let fine = bonded_loop(&fem::run(&BeamConfig::paper(120)).unwrap());
        let data = [measured(&fine, &truth(), 0.0, 1)];
        let coarse = loop_model();
        let run = |objective: Objective, upper_residual: bool| {
            let cfg = DampingConfig {
                objective,
                upper_residual,
                ..DampingConfig::default()
            };
            fit(&coarse, &chain(), &[Measured::through_loop(&data[0])], &cfg).unwrap()
        };
        // Over the band (anti-resonances in the objective): 2.84 → 0.45 dB,
        // and α1, α2 off by 65 % and 55 % without, by 8 % and 4 % with.
        let (without, with) = (run(Objective::Band, false), run(Objective::Band, true));
        assert!(with.params.residual > 0.0 && with.sigma.residual > 0.0);
        assert!(
            with.rms_db_band < 0.25 * without.rms_db_band,
            "band RMS {} dB with the residual, {} dB without",
            with.rms_db_band,
            without.rms_db_band
        );
        let off = |f: &DampingFit| {
            let p = truth();
            (f.params.rayleigh.alpha1_per_s / p.rayleigh.alpha1_per_s - 1.0)
                .abs()
                .max((f.params.rayleigh.alpha2_s / p.rayleigh.alpha2_s - 1.0).abs())
        };
        assert!(
            off(&with) < 0.1 && off(&without) > 0.3,
            "{} {}",
            off(&with),
            off(&without)
        );
        // At the peaks (the default objective): 3.45 → 1.68 dB.
        let (without, with) = (run(Objective::Peaks, false), run(Objective::Peaks, true));
        assert!(
            with.rms_db_band < 0.6 * without.rms_db_band,
            "band RMS {} dB with the residual, {} dB without",
            with.rms_db_band,
            without.rms_db_band
        );
    }

    #[test]
    fn noise_free_data_give_back_the_parameters_to_1e_6() {
        let model = loop_model();
        let p = truth();
        let fit = fit(
            &model,
            &chain(),
            &[Measured::through_loop(&measured(&model, &p, 0.0, 1))],
            &DampingConfig::default(),
        )
        .unwrap();
        let rel = |a: f64, b: f64| (a / b - 1.0).abs();
        assert!(
            rel(fit.params.rayleigh.alpha1_per_s, p.rayleigh.alpha1_per_s) < 1e-6,
            "{:?}",
            fit.params
        );
        assert!(
            rel(fit.params.rayleigh.alpha2_s, p.rayleigh.alpha2_s) < 1e-6,
            "{:?}",
            fit.params
        );
        crate::assert_close!(fit.params.gain, p.gain, rel = 1e-6, "{:?}", fit.params);
        assert!(
            rel(fit.params.stiffness_scale, p.stiffness_scale) < 1e-6,
            "{:?}",
            fit.params
        );
        assert!(fit.rms_db < 1e-6 && fit.converged, "{} dB", fit.rms_db);
        assert!(fit.peaks.len() >= 5, "{:?}", fit.peaks);
    }

    #[test]
    fn noisy_data_put_the_truth_within_two_standard_uncertainties() {
        let model = loop_model();
        let p = truth();
        let cfg = DampingConfig {
            objective: Objective::Band,
            ..DampingConfig::default()
        };
        let mut inside = 0;
        for seed in 1..=5 {
            let fit = fit(
                &model,
                &chain(),
                &[Measured::through_loop(&measured(&model, &p, 0.01, seed))],
                &cfg,
            )
            .unwrap();
            let ok = (fit.params.rayleigh.alpha1_per_s - p.rayleigh.alpha1_per_s).abs()
                <= 2.0 * fit.sigma.rayleigh.alpha1_per_s
                && (fit.params.rayleigh.alpha2_s - p.rayleigh.alpha2_s).abs()
                    <= 2.0 * fit.sigma.rayleigh.alpha2_s;
            inside += usize::from(ok);
            assert!(
                fit.sigma.rayleigh.alpha1_per_s > 0.0
                    && fit.sigma.rayleigh.alpha1_per_s < 0.2 * p.rayleigh.alpha1_per_s
            );
        }
        // Each of α1, α2 lies within 2σ with probability 0.95: both, in at
        // least four of five runs.
        assert!(inside >= 4, "{inside} of 5");
    }

    /// Issue 40: the estimate the σ's summarise. Its covariance's diagonal
    /// gives each σ back (relative, as the logarithm's deviation), its
    /// factor reconstructs it to rounding, the vector maps back onto the
    /// fitted parameters, and on a band of measurements α1 and α2 are
    /// correlated: what drawing them independently lost.
    #[test]
    fn the_estimate_carries_the_sigmas_with_their_correlations() {
        let model = loop_model();
        let data = measured(&model, &truth(), 0.01, 3);
        let cfg = DampingConfig::default();
        let fit = fit(&model, &chain(), &[Measured::through_loop(&data)], &cfg).unwrap();
        let (e, p, s) = (&fit.estimate, &fit.params, &fit.sigma);
        let n = e.values.len();
        assert_eq!((e.parameters.len(), e.covariance.len()), (n, n));
        assert_eq!(&e.parameters[..2], ["ln α1", "ln α2"]);
        let sd = |i: usize| e.covariance[i][i].sqrt();
        let alpha1 = s.rayleigh.alpha1_per_s / p.rayleigh.alpha1_per_s;
        crate::assert_close!(sd(0), alpha1, eps_n = 4, scale = alpha1);
        let alpha2 = s.rayleigh.alpha2_s / p.rayleigh.alpha2_s;
        crate::assert_close!(sd(1), alpha2, eps_n = 4, scale = alpha2);
        let first_factor = e
            .parameters
            .iter()
            .position(|n| n.starts_with("ln ν"))
            .unwrap();
        for (j, (m, sigma)) in p.mode_scales.iter().zip(&s.mode_scales).enumerate() {
            let relative = sigma.1 / m.1;
            crate::assert_close!(sd(first_factor + j), relative, eps_n = 4, scale = relative);
        }
        let l = e.factor().unwrap();
        let largest = (0..n).map(|i| e.covariance[i][i]).fold(0.0, f64::max);
        for i in 0..n {
            for j in 0..n {
                let llt: f64 = (0..n).map(|k| l[i][k] * l[j][k]).sum();
                let off = (llt - e.covariance[i][j]).abs();
                crate::assert_close!(off, 0.0, eps_n = 4 * n, scale = largest);
            }
        }
        let back = e.params_at(&e.values);
        crate::assert_close!(
            back.rayleigh.alpha1_per_s,
            p.rayleigh.alpha1_per_s,
            eps_n = 4,
            scale = p.rayleigh.alpha1_per_s
        );
        crate::assert_close!(
            back.stiffness_scale,
            p.stiffness_scale,
            eps_n = 4 * n,
            scale = 1.0
        );
        let correlation = e.covariance[0][1] / (sd(0) * sd(1));
        assert!(correlation.abs() > 0.1, "α1–α2 correlation {correlation}");
    }

    /// `damping.max_iterations` caps the whole fit, both of its stages:
    /// at 1 the modes-only stage takes it and the residual's is not run.
    #[test]
    fn the_iteration_cap_holds_across_the_fits_two_stages() {
        let model = loop_model();
        let trace = measured(&model, &truth(), 0.01, 3);
        for cap in [1, 2, 9] {
            let cfg = DampingConfig {
                max_iterations: cap,
                ..DampingConfig::default()
            };
            assert!(cfg.upper_residual);
            let fit =
                super::fit(&model, &chain(), &[Measured::through_loop(&trace)], &cfg).unwrap();
            assert!(
                fit.iterations <= cap,
                "{} iterations for a cap of {cap}",
                fit.iterations
            );
            assert!(!fit.converged);
        }
    }

    /// A per-mode factor that carried its mode off its peak (how the
    /// 120-element fit failed before the residual waited for the modes)
    /// is refused by the mode's number and both frequencies; one that kept
    /// it within reach passes.
    #[test]
    fn a_mode_whose_factor_left_its_peak_is_refused_by_name() {
        let plant = loop_model();
        let start = Params {
            mode_scales: vec![(11, 1.02)],
            ..truth()
        };
        let near = Params {
            mode_scales: vec![(11, 1.02 * assignment::REACH.powf(1.9))],
            ..truth()
        };
        assert!(stayed_at_peaks(&plant, &start, &near).is_ok());
        let away = Params {
            mode_scales: vec![(11, 31.9f64.exp())],
            ..truth()
        };
        let err = stayed_at_peaks(&plant, &start, &away)
            .unwrap_err()
            .to_string();
        let peak = 1.02f64.sqrt() * plant.modes[11].omega / (2.0 * PI);
        assert!(
            err.contains("mode 12 left its peak")
                && err.contains(&format!("{peak:.1} Hz"))
                && err.contains("damping.peak_modes"),
            "{err}"
        );
    }

    #[test]
    fn a_covariance_that_is_not_positive_semi_definite_is_refused_by_name() {
        let like = truth();
        let mut e = Estimate::alpha1_only(&like, 0.1);
        assert_eq!(
            e.factor().unwrap()[1],
            [0.0, 0.0],
            "a fixed entry has a zero row"
        );
        e.covariance = vec![vec![1.0, 2.0], vec![2.0, 1.0]];
        let err = e.factor().unwrap_err().to_string();
        assert!(
            err.contains("not positive semi-definite") && err.contains("ln α2"),
            "{err}"
        );
    }

    /// Issue 18: the fit's standard uncertainties are honest before the
    /// `uncertainty` stage propagates them. Over 40 seeded noisy traces
    /// (1 % complex noise) the z-scores `ln(p̂/p)/(σ/p̂)` of α1, α2, the
    /// gain and κ (the fit's own log scale), 160 in all, must have an RMS
    /// within [0.78, 1.22] and 68.3 % of them within ±1: four of their
    /// standard errors each, `1/√(2n)` for the RMS and `√(0.683·0.317/n)`
    /// for the share (0.056 and 0.037 at n = 160), so σ's inflated by √2
    /// (RMS 0.71) or deflated by it (1.41) fail, on both objectives.
    #[test]
    fn the_fits_uncertainties_are_calibrated_over_many_noisy_traces() {
        let model = loop_model();
        let p = truth();
        for objective in [Objective::Band, Objective::Peaks] {
            let cfg = DampingConfig {
                objective,
                frequencies: Frequencies::Scale,
                ..DampingConfig::default()
            };
            let mut z = Vec::new();
            for seed in 1..=40 {
                let trace = measured(&model, &p, 0.01, 100 + seed);
                let f = fit(&model, &chain(), &[Measured::through_loop(&trace)], &cfg).unwrap();
                let (fitted, sigma) = (&f.params, &f.sigma);
                for (found, truth, sd) in [
                    (
                        fitted.rayleigh.alpha1_per_s,
                        p.rayleigh.alpha1_per_s,
                        sigma.rayleigh.alpha1_per_s,
                    ),
                    (
                        fitted.rayleigh.alpha2_s,
                        p.rayleigh.alpha2_s,
                        sigma.rayleigh.alpha2_s,
                    ),
                    (fitted.gain, p.gain, sigma.gain),
                    (
                        fitted.stiffness_scale,
                        p.stiffness_scale,
                        sigma.stiffness_scale,
                    ),
                ] {
                    z.push((found / truth).ln() / (sd / found));
                }
            }
            let n = z.len() as f64;
            let rms = (z.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
            let within = z.iter().filter(|v| v.abs() <= 1.0).count() as f64 / n;
            assert!((0.78..=1.22).contains(&rms), "{objective:?}: RMS z = {rms}");
            assert!(
                (0.54..=0.83).contains(&within),
                "{objective:?}: {within} within ±1σ"
            );
        }
    }

    #[test]
    fn traces_that_cannot_be_fitted_are_refused_with_a_reason() {
        let model = loop_model();
        let refused = |t: &FrequencyResponse, cfg: &DampingConfig| {
            let only = [Measured::through_loop(t)];
            fit(&model, &chain(), &only, cfg).unwrap_err().to_string()
        };
        let mut flat = measured(&model, &truth(), 0.0, 1);
        flat.values = ResponseValues::Complex {
            re: vec![1.0; 801],
            im: vec![0.0; 801],
        };
        let e = refused(&flat, &DampingConfig::default());
        assert!(e.contains("open.dat") && e.contains("no resonance"), "{e}");
        // A band between resonances.
        let cfg = DampingConfig {
            band_hz: Some([25.0, 60.0]),
            ..DampingConfig::default()
        };
        let e = refused(&measured(&model, &truth(), 0.0, 1), &cfg);
        assert!(e.contains("no resonance"), "{e}");
        // Shorter than the parameters.
        let mut short = measured(&model, &truth(), 0.0, 1);
        short.freq_hz.truncate(5);
        short.values = ResponseValues::Complex {
            re: vec![1.0, 2.0, 9.0, 2.0, 1.0],
            im: vec![0.0; 5],
        };
        let e = refused(&short, &DampingConfig::default());
        assert!(e.contains("5 points") && e.contains("at least 8"), "{e}");
        let e = fit(&model, &chain(), &[], &DampingConfig::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("damping.measurements"), "{e}");
    }

    #[test]
    fn peaks_and_half_power_widths_of_a_known_resonance() {
        // One mode at 100 Hz with ζ = 0.02 on a fine grid.
        let f: Vec<f64> = (0..4001).map(|k| 50.0 + k as f64 * 0.025).collect();
        let db: Vec<f64> = f
            .iter()
            .map(|&x| {
                let r = x / 100.0;
                -10.0 * ((1.0 - r * r).powi(2) + (2.0 * 0.02 * r).powi(2)).log10()
            })
            .collect();
        let peaks = find_peaks(&db, 6.0);
        assert_eq!(peaks.len(), 1);
        crate::assert_close!(
            f[peaks[0]],
            100.0 * (1.0 - 2.0 * 0.02f64.powi(2)).sqrt(),
            abs = 0.02
        );
        let z = half_power_ratio(&f, &db, peaks[0]).unwrap();
        crate::assert_close!(z, 0.02, abs = 2e-4, "{z}");
        assert!(find_peaks(&vec![0.0; 50], 6.0).is_empty());
    }

    /// A beam on `root`–free supports, its fit loop (rigid modes last) and
    /// the mode shapes.
    fn beam_on(root: fem::Support) -> (fem::FemModel, ModalLoop, faer::Mat<f64>) {
        let m = fem::run(&BeamConfig {
            root,
            ..BeamConfig::paper(20)
        })
        .unwrap();
        let (plant, shapes) = on_bonded(&m, |b| ModalLoop::for_fit(b).unwrap());
        (m, plant, shapes)
    }

    /// The accelerance from `x_a` to `x_s` of `plant` damped as `p` says,
    /// times `p`'s hammer gain, by the loop type's own point FRF (an
    /// implementation independent of the fit's), on 1200 lines to 600 Hz.
    fn hammer_frf(
        plant: &ModalLoop,
        path: &PointPath,
        p: &Params,
        name: &str,
    ) -> FrequencyResponse {
        let damped = plant
            .with_modes(p.fitted_modes(&plant.frequencies()))
            .unwrap();
        let freq: Vec<f64> = (1..=2400).map(|k| 0.25 * k as f64).collect();
        let h: Vec<c64> = freq
            .iter()
            .map(|&f| damped.point_frf(path, jw(f)).unwrap() * p.point_gain.unwrap())
            .collect();
        FrequencyResponse::complex(name, Role::OpenLoop, None, freq, &h)
    }

    fn point_path(m: &fem::FemModel, shapes: &faer::Mat<f64>, at: f64) -> PointPath {
        PointPath {
            force: m.field_at(shapes.as_ref(), at),
            sensor: m.field_at(shapes.as_ref(), 0.30),
            motion: crate::dynamics::Motion::Acceleration,
        }
    }

    #[test]
    fn hammer_frfs_alone_give_back_the_parameters_on_a_clamped_and_a_free_beam() {
        // Noise-free accelerances at three points, every mode with its own
        // stiffness factor. On the free–free beam the two rigid-body modes
        // (the mass line the accelerance tends to at low frequency) are in
        // the data and the model alike.
        for root in [fem::Support::Clamped, fem::Support::Free] {
            let (m, plant, shapes) = beam_on(root);
            let rigid = plant.modes.iter().filter(|md| md.omega == 0.0).count();
            assert_eq!(rigid, if root == fem::Support::Free { 2 } else { 0 });
            let rig = Params {
                point_gain: Some(0.97),
                ..truth()
            };
            let data: Vec<(FrequencyResponse, PointPath)> = [0.08, 0.16, 0.32]
                .iter()
                .map(|&x| {
                    let path = point_path(&m, &shapes, x);
                    (
                        hammer_frf(&plant, &path, &rig, &format!("p{x}: accel")),
                        path,
                    )
                })
                .collect();
            let measured: Vec<Measured> = data
                .iter()
                .map(|(r, path)| Measured {
                    response: r,
                    path: Path::Point(path.clone()),
                })
                .collect();
            let fit = fit(&plant, &chain(), &measured, &DampingConfig::default()).unwrap();
            let rel = |a: f64, b: f64| (a / b - 1.0).abs();
            let p = &fit.params;
            assert!(
                fit.converged && fit.rms_db < 1e-6,
                "{root:?}: {} dB",
                fit.rms_db
            );
            assert!(
                rel(p.rayleigh.alpha1_per_s, rig.rayleigh.alpha1_per_s) < 1e-6,
                "{root:?}: {p:?}"
            );
            assert!(
                rel(p.rayleigh.alpha2_s, rig.rayleigh.alpha2_s) < 1e-6,
                "{root:?}: {p:?}"
            );
            crate::assert_close!(p.point_gain.unwrap(), 0.97, rel = 1e-6, "{root:?}: {p:?}");
            for &(i, nu) in &p.mode_scales {
                assert!(
                    rel(nu, rig.stiffness_scale) < 1e-6,
                    "{root:?} mode {i}: {nu}"
                );
            }
            // The loop gain is not fitted without a loop FRF, and the plant
            // the fit hands on is the flexible one.
            assert_eq!((p.gain, fit.sigma.gain), (1.0, 0.0));
            assert!(fit.plant.modes.iter().all(|md| md.omega > 0.0));
            assert_eq!(fit.plant.modes.len(), plant.modes.len() - rigid);
        }
    }

    #[test]
    fn loop_and_hammer_frfs_fit_one_set_of_coefficients_with_a_gain_each() {
        let (m, plant, shapes) = beam_on(fem::Support::Clamped);
        let rig = Params {
            point_gain: Some(1.02),
            ..truth()
        };
        let analyzer = measured(&plant, &rig, 0.0, 1);
        let path = point_path(&m, &shapes, 0.16);
        let hammer = hammer_frf(&plant, &path, &rig, "p2: accel");
        let both = [
            Measured::through_loop(&analyzer),
            Measured {
                response: &hammer,
                path: Path::Point(path),
            },
        ];
        let fit = fit(&plant, &chain(), &both, &DampingConfig::default()).unwrap();
        let (p, s) = (&fit.params, &fit.sigma);
        let rel = |a: f64, b: f64| (a / b - 1.0).abs();
        assert!(fit.converged && fit.rms_db < 1e-6, "{} dB", fit.rms_db);
        assert!(
            rel(p.rayleigh.alpha1_per_s, rig.rayleigh.alpha1_per_s) < 1e-6,
            "{p:?}"
        );
        assert!(
            rel(p.rayleigh.alpha2_s, rig.rayleigh.alpha2_s) < 1e-6,
            "{p:?}"
        );
        crate::assert_close!(p.gain, rig.gain, rel = 1e-6);
        crate::assert_close!(p.point_gain.unwrap(), 1.02, rel = 1e-6);
        assert!(s.gain > 0.0 && s.point_gain.is_some());
        assert_eq!(fit.files, ["open.dat", "p2: accel"]);
    }

    #[test]
    fn the_gradient_of_a_point_path_matches_central_differences() {
        // Rigid-body modes included: they carry no parameter.
        let (m, plant, shapes) = beam_on(fem::Support::Free);
        let path = point_path(&m, &shapes, 0.16);
        let weights: Vec<f64> = path
            .force
            .iter()
            .zip(&path.sensor)
            .map(|(a, b)| a * b)
            .collect();
        let mut p = truth();
        p.point_gain = Some(0.9);
        p.mode_scales = vec![(0, 1.03), (2, 1.05)];
        p.stiffness_scale = (1.03f64 * 1.05).sqrt();
        let layout = Layout {
            gains: [false, true],
            frequencies: Frequencies::PerMode,
            mode_factors: 2,
            residual_scale: None,
        };
        assert_gradient(
            &plant,
            &p,
            (Kind::Point(2), &weights),
            layout,
            &[13.0, 80.0, 420.0],
        );
    }
}
