//! The `export` stage's computation: every design for a real-time target
//! at the sample rate `export.sample_rate_hz`. A static gain is exported
//! as it is; a dynamic controller is discretised by Tustin's rule as
//! parallel second-order sections, each prewarped where it departs least
//! from the continuous one: at the loop's gain crossover, or at its own
//! pole's frequency ([`tustin_per_section`]), which keeps a lightly
//! damped pole where it is.
//!
//! Tustin's rule substitutes `s = c(z − 1)/(z + 1)` with
//! `c = ω_p/tan(ω_p T/2)`, so the discrete response at `ω_p` is exactly
//! the continuous one there (Franklin, Powell & Workman, *Digital Control
//! of Dynamic Systems*, §6.3). On the controller's modal form
//! `K(s) = Σⱼ Rⱼ/(s − pⱼ)` the substitution is exact term by term:
//!
//! `Rⱼ/(s − pⱼ) = Rⱼ/(c − pⱼ) + [2c·Rⱼ/(c − pⱼ)²]/(z − λⱼ)`,
//! `λⱼ = (c + pⱼ)/(c − pⱼ)`,
//!
//! so `K_d(z) = D + Σⱼ R̃ⱼ/(z − λⱼ)`, and each conjugate pair of terms is
//! one real second-order section `(b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²)`
//! with `b₁ = 2 Re R̃`, `b₂ = −2 Re(R̃ λ̄)`, `a₁ = −2 Re λ`, `a₂ = |λ|²`;
//! a real pole is a first-order section (`b₂ = a₂ = 0`). Parallel sections
//! keep each pole's accuracy on its own, where a cascade of a high-order
//! polynomial would not.
//!
//! Every design is then checked on the target itself (`crate::control::target`):
//! the whole modal plant and the chain sampled by the zero-order hold,
//! `export.delay_samples` samples of computation delay, and the discrete
//! controller with exactly the coefficients the header holds. (An earlier
//! check closed the *continuous* controller behind a four-pole lag
//! standing for 1.5 samples: the lag's magnitude hid crossovers near the
//! Nyquist frequency and Tustin's warp was not in the loop at all, so a
//! 7° margin read as 66°.) Tustin's frequency warp is also stated apart,
//! as the largest departure of `K_d` from `K` below a tenth of the
//! crossover: a modal controller's lightly damped poles make it large
//! unless the rate is high, the warp moving a pole at `ω` by about
//! `(ωT)²/12` of itself, which against a damping ratio `ζ` is a shift of
//! `(ωT)²/(12ζ)` half-bandwidths.

use crate::control::chain::feedback::Controller;
use crate::control::chain::feedback::{Feedback, LoopThrough, ModalController};
use crate::control::chain::{self, Required};
use crate::control::designs::{self, Candidate};
use crate::control::dynamic::{DynamicStudy, PaperCase};
use crate::control::hinf::chain_safe::ChainSafeDesigns;
use crate::control::hinf::design::Gains;
use crate::control::target::{self, OnTarget, SampledPlant, SampledPlantDetail, TargetCheck};
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::dynamics::SensorChain;
use crate::error::{Error, Result};
use crate::formats::c_header;
use crate::output::names::{CHAIN_SAFE, TARGET_SAFE, safe_gain_name};
use faer::{Mat, c64};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The `[export]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportConfig {
    /// The real-time target's sample rate, Hz.
    #[serde(default = "default_sample_rate_hz")]
    pub sample_rate_hz: f64,
    /// Samples between a measurement and the drive computed from it: 1
    /// when the drive is written at the next sample tick, 0 when it is
    /// written as soon as it is computed (and the computation is short
    /// beside the period).
    #[serde(default = "default_delay_samples")]
    pub delay_samples: usize,
}

fn default_delay_samples() -> usize {
    1
}

/// 20 kHz: four times the anti-alias filter's 5 kHz corner, a common
/// rate for a DSP board's control loop.
fn default_sample_rate_hz() -> f64 {
    20_000.0
}

impl Default for ExportConfig {
    fn default() -> Self {
        ExportConfig {
            sample_rate_hz: default_sample_rate_hz(),
            delay_samples: default_delay_samples(),
        }
    }
}

/// The discrete controller's largest departure from the continuous one
/// below a tenth of the crossover that passes without a warning.
pub const LOW_FREQUENCY_TOLERANCE: f64 = 0.05;
/// The longest computation delay accepted, samples.
pub const MAX_DELAY_SAMPLES: usize = 1000;

/// The fastest target accepted: 10 MHz.
pub const MAX_SAMPLE_RATE_HZ: f64 = 1e7;

impl ExportConfig {
    pub fn validate(&self) -> Result<()> {
        let fs = self.sample_rate_hz;
        // Above 10 MHz no DSP board closes a loop, and the sampled poles
        // e^(sT) of the beam's modes round to 1 (at 1e308 Hz the check
        // failed with "a pole on the imaginary axis").
        if !(fs.is_finite() && (1.0..=MAX_SAMPLE_RATE_HZ).contains(&fs)) {
            return Err(Error::invalid(
                "export.sample_rate_hz",
                fs,
                format!("a sample rate from 1 Hz to {MAX_SAMPLE_RATE_HZ:e} Hz"),
            ));
        }
        if self.delay_samples > MAX_DELAY_SAMPLES {
            return Err(Error::invalid(
                "export.delay_samples",
                self.delay_samples,
                format!("a computation delay of at most {MAX_DELAY_SAMPLES} samples"),
            ));
        }
        Ok(())
    }
}

/// One second-order section, `(b₀ + b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²)`,
/// stored as `[b₀, b₁, b₂, 1, a₁, a₂]` (MATLAB's and SciPy's `sos` row).
pub type Section = [f64; 6];

/// A controller at a sample rate: for each channel (output `i`, input
/// `j`, row-major) its feedthrough and its parallel sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DiscreteController {
    pub sample_rate_hz: f64,
    /// The prewarping frequency, Hz: the loop's gain crossover, or where
    /// its loop gain peaks when it never reaches 1.
    pub prewarp_hz: f64,
    pub pairs: usize,
    /// `D[i][j]`.
    pub feedthrough: Vec<Vec<f64>>,
    /// `sections[i][j]`: channel `(i, j)`'s parallel sections.
    pub sections: Vec<Vec<Vec<Section>>>,
}

impl DiscreteController {
    /// `K_d(e^{jωT})`, from the sections.
    pub fn at(&self, omega: f64) -> Mat<c64> {
        let p = self.pairs;
        Mat::from_fn(p, p, |i, j| self.entry_at(omega, i, j))
    }

    /// Entry `(i, j)` of [`DiscreteController::at`].
    pub fn entry_at(&self, omega: f64, i: usize, j: usize) -> c64 {
        let z1 = c64::cis(-omega / self.sample_rate_hz);
        let z2 = z1 * z1;
        let each = self.sections[i][j]
            .iter()
            .map(|s| (z1 * s[1] + z2 * s[2] + s[0]) / (z1 * s[4] + z2 * s[5] + 1.0));
        each.fold(c64::new(self.feedthrough[i][j], 0.0), |a, v| a + v)
    }

    /// The poles' largest modulus: below 1 for a stable controller.
    pub fn spectral_radius(&self) -> f64 {
        self.poles().iter().map(|q| q.norm()).fold(0.0, f64::max)
    }

    /// The controller's poles, one of each conjugate pair (the upper), from
    /// its first channel's sections: every channel holds every pole
    /// ([`tustin`] writes a section per pole into each).
    pub fn poles(&self) -> Vec<c64> {
        let Some(first) = self.sections.first().and_then(|row| row.first()) else {
            return Vec::new();
        };
        first.iter().flat_map(section_poles).collect()
    }
}

/// The roots of a section's `z² + a₁z + a₂` (a first-order section's
/// `z + a₁`), the upper one of a complex pair.
fn section_poles(s: &Section) -> Vec<c64> {
    let (a1, a2) = (s[4], s[5]);
    if a2 == 0.0 {
        return vec![c64::new(-a1, 0.0)];
    }
    let disc = a1 * a1 - 4.0 * a2;
    if disc < 0.0 {
        vec![c64::new(-a1 / 2.0, (-disc).sqrt() / 2.0)]
    } else {
        let r = disc.sqrt();
        vec![
            c64::new((-a1 - r) / 2.0, 0.0),
            c64::new((r - a1) / 2.0, 0.0),
        ]
    }
}

/// `k` discretised at `fs` Hz by Tustin's rule prewarped at `prewarp`
/// rad/s (which must lie below the Nyquist frequency), every section at
/// the same frequency.
pub fn tustin(k: &Controller, fs: f64, prewarp: f64) -> Result<DiscreteController> {
    discretise(k, fs, prewarp, |_, _| tustin_constant(prewarp, fs))
}

/// `c = ω_p/tan(ω_pT/2)`: the substitution's constant for prewarping at
/// `ω_p`.
fn tustin_constant(prewarp: f64, fs: f64) -> f64 {
    prewarp / (prewarp / (2.0 * fs)).tan()
}

/// `k` discretised at `fs` Hz by Tustin's rule with each section
/// prewarped where it departs least: at `crossover` (rad/s, below the
/// Nyquist frequency), or at its own pole's frequency `|q|` when that lies
/// below 0.9 of the Nyquist frequency. The departure is the section's
/// largest `|ΔR|` over `band` (rad/s) and the crossover. Prewarping at a
/// pole's own frequency keeps a lightly damped pole where it is (one
/// prewarped at a 2.4 kHz crossover moves a 60 Hz pole by 4.7 %, five
/// half-bandwidths at ζ = 0.01).
pub fn tustin_per_section(
    k: &Controller,
    fs: f64,
    crossover: f64,
    band: &[f64],
) -> Result<DiscreteController> {
    let at_crossover = tustin_constant(crossover, fs);
    let mut points = band.to_vec();
    points.push(crossover);
    discretise(k, fs, crossover, |q, r| {
        let own = q.norm();
        if !(own > 0.0 && own < 0.9 * PI * fs) {
            return at_crossover;
        }
        let at_own = tustin_constant(own, fs);
        let departure = |c: f64| section_departure(q, r, c, fs, &points);
        if departure(at_own) < departure(at_crossover) {
            at_own
        } else {
            at_crossover
        }
    })
}

/// The largest `|R/(jω − q) − [R/(c − q) + R̃/(e^{jωT} − λ)]|` over
/// `points` and the residue's entries (with the conjugate term for a
/// complex pole).
fn section_departure(q: c64, r: &[c64], c: f64, fs: f64, points: &[f64]) -> f64 {
    let cc = c64::new(c, 0.0);
    let lambda = (q + c) / (cc - q);
    let real = q.im.abs() <= 1e-9 * q.norm();
    let term = |re: c64, pole: c64, lam: c64, w: f64| {
        let continuous = re / (c64::new(0.0, w) - pole);
        let discrete = re / (cc - pole)
            + re * (2.0 * c) / ((cc - pole) * (cc - pole)) / (c64::cis(w / fs) - lam);
        continuous - discrete
    };
    points
        .iter()
        .flat_map(|&w| {
            r.iter().map(move |&re| {
                let mut d = term(re, q, lambda, w);
                if !real {
                    d += term(re.conj(), q.conj(), lambda.conj(), w);
                }
                d.norm()
            })
        })
        .fold(0.0, f64::max)
}

/// `k` in parallel sections, the pole `q` (residue `R`) substituted with
/// `s = c(z − 1)/(z + 1)`, `c = constant(q, R)`.
fn discretise(
    k: &Controller,
    fs: f64,
    prewarp: f64,
    constant: impl Fn(c64, &[c64]) -> f64,
) -> Result<DiscreteController> {
    let nyquist = PI * fs;
    if !(prewarp > 0.0 && prewarp < nyquist) {
        return Err(Error::invalid(
            "export.sample_rate_hz",
            fs,
            format!(
                "a Nyquist frequency above the crossover, {:.1} Hz",
                prewarp / (2.0 * PI)
            ),
        ));
    }
    let ModalController { poles, residues, p } = ModalController::new(k)?;
    let mut feedthrough = vec![vec![0.0; p]; p];
    let mut sections = vec![vec![Vec::new(); p]; p];
    for (&q, r) in poles.iter().zip(&residues) {
        let real = q.im.abs() <= 1e-9 * q.norm();
        if !real && q.im < 0.0 {
            continue; // its conjugate's section holds it
        }
        let c = constant(q, r);
        let lambda = (q + c) / (c64::new(c, 0.0) - q);
        for e in 0..p * p {
            let (i, j) = (e / p, e % p);
            let direct = r[e] / (c64::new(c, 0.0) - q);
            let rt = r[e] * (2.0 * c) / ((c64::new(c, 0.0) - q) * (c64::new(c, 0.0) - q));
            if real {
                feedthrough[i][j] += direct.re;
                sections[i][j].push([0.0, rt.re, 0.0, 1.0, -lambda.re, 0.0]);
            } else {
                feedthrough[i][j] += 2.0 * direct.re;
                let b2 = -2.0 * (rt * lambda.conj()).re;
                let a = [-2.0 * lambda.re, lambda.norm_sqr()];
                sections[i][j].push([0.0, 2.0 * rt.re, b2, 1.0, a[0], a[1]]);
            }
        }
    }
    Ok(DiscreteController {
        sample_rate_hz: fs,
        prewarp_hz: prewarp / (2.0 * PI),
        pairs: p,
        feedthrough,
        sections,
    })
}

/// Where to prewarp: the gain crossover of `l` closed by `k` through
/// `lag` (the highest frequency where the loop gain's largest singular
/// value falls through 1, on the loop's phase grid), or where the loop
/// gain peaks when it never reaches 1.
pub fn prewarp_frequency(l: &ModalLoop, k: &Controller, lag: &Lag) -> Result<f64> {
    let grid = LoopThrough::new(l, lag, Feedback::Controller(k))?.phase_grid(0.5)?;
    let form = ModalController::new(k)?;
    let gain = |w: f64| {
        let t = l.open_loop_at(c64::new(0.0, w));
        let f = lag.value(c64::new(0.0, w));
        let kt = form.on_axis(w) * Mat::from_fn(t.nrows(), t.ncols(), |a, b| t[(a, b)] * f);
        crate::control::hinf::closed_loop::sigma(kt.as_ref()).unwrap_or(0.0)
    };
    let mut highest = None;
    let Some(&first) = grid.first() else {
        return Err(Error::numerical(
            "the loop's crossover",
            "an empty frequency grid",
        ));
    };
    let mut previous = (first, gain(first));
    let mut peak = previous;
    for &w in &grid[1..] {
        let here = gain(w);
        if previous.1 >= 1.0 && here < 1.0 {
            // Bisect the crossing to 1e-9 relative.
            let below_one = |x: f64| Ok::<_, std::convert::Infallible>(gain(x) < 1.0);
            let done = |lo: f64, hi: f64| hi - lo <= 1e-9 * hi;
            let Ok((lo, hi)) = crate::search::bisect(below_one, (previous.0, w), done, 200);
            highest = Some(0.5 * (lo + hi));
        }
        previous = (w, here);
        if here > peak.1 {
            peak = previous;
        }
    }
    Ok(highest.unwrap_or(peak.0))
}

/// What sampling does to a dynamic design's loop through the chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SampledCheck {
    pub controller: DiscreteController,
    /// The largest difference `σ(K_d − K)` up to a tenth of the crossover
    /// over the largest `σ(K)` there, and `σ(K_d − K)/σ(K)` at the
    /// crossover itself (0 with every section prewarped there; small, not
    /// 0, with some at their own poles).
    pub low_frequency_error: f64,
    pub crossover_error: f64,
    /// The phase the hold's half sample and the computation delay cost at
    /// the crossover, degrees.
    pub delay_phase_deg: f64,
    /// The exported controller on the target ([`target::check`]).
    pub target: TargetCheck,
    /// The continuous design through the chain.
    pub continuous: chain::ChainCheck,
}

/// `k` at `cfg`'s sample rate, and its loop on the target `plant` (`l`
/// behind `lag`, sampled at that rate) and, continuous, through `lag`.
pub fn sampled(
    l: &ModalLoop,
    k: &Controller,
    plant: &SampledPlant,
    lag: &Lag,
    cfg: &ExportConfig,
) -> Result<SampledCheck> {
    cfg.validate()?;
    let wc = prewarp_frequency(l, k, lag)?;
    let fs = cfg.sample_rate_hz;
    // The band the departure is stated over, below a tenth of the
    // crossover.
    let low: Vec<f64> = (1..=400).map(|i| wc / 10.0 * i as f64 / 400.0).collect();
    let controller = tustin_per_section(k, fs, wc, &low)?;
    let form = ModalController::new(k)?;
    let size = |m: &Mat<c64>| {
        crate::control::hinf::closed_loop::sigma(m.as_ref()).unwrap_or(f64::INFINITY)
    };
    let difference = |w: f64| {
        let (kd, kc) = (controller.at(w), form.on_axis(w));
        size(&Mat::from_fn(kd.nrows(), kd.ncols(), |a, b| {
            kd[(a, b)] - kc[(a, b)]
        }))
    };
    // Relative to the controller's largest response on the band: a
    // pointwise ratio would be dominated by the controller's notches.
    let peak = low
        .iter()
        .map(|&w| size(&form.on_axis(w)))
        .fold(0.0, f64::max);
    let low_frequency_error = low.iter().map(|&w| difference(w)).fold(0.0, f64::max) / peak;
    let lag_samples = cfg.delay_samples as f64 + 0.5;
    Ok(SampledCheck {
        low_frequency_error,
        crossover_error: difference(wc) / size(&form.on_axis(wc)),
        delay_phase_deg: (wc * lag_samples / fs).to_degrees(),
        target: target::check(plant, OnTarget::Controller(&controller), cfg.delay_samples)?,
        continuous: chain::check(l, Feedback::Controller(k), lag)?,
        controller,
    })
}

/// The static gains for the target, each checked there.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetGains {
    /// What the header holds: the gains handed in, then the target-safe
    /// ones.
    pub gains: Vec<(String, Mat<f64>)>,
    /// Their checks, in the same order.
    pub summary: Vec<GainSummary>,
    /// The gains short of the required margins on the target, and the
    /// chain-safe gains no scale keeps there.
    pub warnings: Vec<String>,
}

/// The static gains on the target: each of `gains` checked there, then
/// the target-safe rescaling (`target::target_safe`) of each chain-safe
/// gain of `chain_safe` (the labels of the designs it serves, and the
/// gain; it is among `gains` under its `chain-safe, for …` name), named
/// `target-safe, for …` after them: the gain to apply where the
/// chain-safe one falls short on the target.
pub fn gains_on_target(
    plant: &SampledPlant,
    mut gains: Vec<(String, Mat<f64>)>,
    chain_safe: &[(Vec<String>, Mat<f64>)],
    cfg: &ExportConfig,
    required: Required,
) -> Result<TargetGains> {
    let delay = cfg.delay_samples;
    let mut summary = gains
        .par_iter()
        .map(|(name, g)| {
            Ok(GainSummary {
                design: name.clone(),
                target: target::check(plant, OnTarget::Gain(g.as_ref()), delay)?,
                rescales: None,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let mut warnings: Vec<String> = summary
        .iter()
        .filter_map(|g| g.target.shortfall(&g.design, &required))
        .collect();
    let searched = chain_safe
        .par_iter()
        .filter_map(|(labels, g)| {
            let from = safe_gain_name(CHAIN_SAFE, labels);
            let designed = summary.iter().find(|c| c.design == from)?;
            let found = target::target_safe(plant, g.as_ref(), delay, &designed.target, required);
            Some(found.map(|f| (labels, g, from, f)))
        })
        .collect::<Result<Vec<_>>>()?;
    for (labels, g, from, found) in searched {
        let Some(safe) = found else {
            warnings.push(format!(
                "no scale of {from} keeps the required margins on the target at {} Hz with {} \
                 sample(s) of delay: no target-safe gain for it",
                cfg.sample_rate_hz, delay
            ));
            continue;
        };
        let name = safe_gain_name(TARGET_SAFE, labels);
        gains.push((name.clone(), g * faer::Scale(safe.scale)));
        summary.push(GainSummary {
            design: name,
            target: safe.target,
            rescales: Some(Rescaling {
                design: from,
                scale: safe.scale,
            }),
        });
    }
    Ok(TargetGains {
        gains,
        summary,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::SensorChain;

    /// `K(s) = C(sI − A)⁻¹B` of a lightly damped second-order controller
    /// plus a real pole, one pair.
    fn controller() -> Controller {
        let a = Mat::from_fn(3, 3, |i, j| match (i, j) {
            (0, 1) => 1.0,
            (1, 0) => -(400.0f64).powi(2),
            (1, 1) => -2.0 * 0.05 * 400.0,
            (2, 2) => -900.0,
            _ => 0.0,
        });
        Controller {
            gamma: 1.0,
            a,
            b: Mat::from_fn(3, 1, |i, _| [0.0, 1.0, 2.0][i]),
            c: Mat::from_fn(1, 3, |_, j| [3e4, 50.0, 700.0][j]),
            conditioning: 1.0,
        }
    }

    /// Issue 18: the discrete controller against the continuous one. At
    /// low frequency Tustin's rule is `K(jω̃)` at `ω̃ = c·tan(ωT/2) =
    /// ω(1 + O((ωT)²))`, so the error falls with the square of the sample
    /// period; at the prewarping frequency it is exact.
    #[test]
    fn the_discrete_controller_is_the_continuous_one_at_low_frequency() {
        let k = controller();
        let wp = 2.0 * PI * 150.0;
        for fs in [5e3, 2e4, 8e4] {
            let d = tustin(&k, fs, wp).unwrap();
            let at = |w: f64| (d.at(w)[(0, 0)] - k.at(w)[(0, 0)]).norm() / k.at(w)[(0, 0)].norm();
            assert!(
                at(wp) < 1e-10,
                "fs = {fs}: {} at the prewarping frequency",
                at(wp)
            );
            // The frequency warp, against the closed form of the map.
            let w = 2.0 * PI * 40.0;
            let c = wp / (wp / (2.0 * fs)).tan();
            let warped = c * (w / (2.0 * fs)).tan();
            let expected =
                (d.at(w)[(0, 0)] - k.at(warped)[(0, 0)]).norm() / k.at(warped)[(0, 0)].norm();
            assert!(expected < 1e-10, "fs = {fs}: {expected}");
            assert!(
                at(w) < 40.0 * (w / fs).powi(2),
                "fs = {fs}: {} at 40 Hz",
                at(w)
            );
            assert!(d.spectral_radius() < 1.0);
        }
    }

    /// One mode at 60 Hz, the pair's loop of [`controller`]'s scale.
    fn one_mode() -> ModalLoop {
        let mode = crate::dynamics::Mode {
            omega: 2.0 * PI * 60.0,
            zeta: 0.01,
        };
        ModalLoop::new(vec![mode], Mat::from_fn(1, 1, |_, _| 3.0)).unwrap()
    }

    /// A controller whose loop gain never reaches 1 is still exported,
    /// prewarped where its loop gain peaks; and sampling four times faster
    /// cuts the low-frequency departure by about sixteen, Tustin's warp
    /// being second order in the sample period.
    #[test]
    fn every_controller_is_exported_and_faster_sampling_departs_less() {
        let (l, chain) = (one_mode(), SensorChain::paper());
        let mut quiet = controller();
        quiet.c = &quiet.c * faer::Scale(1e-9);
        let lag = Lag::of(&chain).unwrap_or_default();
        let at = |k: &Controller, fs: f64| {
            let cfg = ExportConfig {
                sample_rate_hz: fs,
                ..ExportConfig::default()
            };
            let plant = SampledPlant::new(&l, &lag, fs).unwrap();
            sampled(&l, k, &plant, &lag, &cfg).unwrap()
        };
        let q = at(&quiet, 2e4);
        assert!(q.target.stable && q.controller.prewarp_hz.is_finite());
        let (slow, fast) = (at(&controller(), 2e4), at(&controller(), 8e4));
        assert_eq!(slow.controller.prewarp_hz, fast.controller.prewarp_hz);
        let ratio = slow.low_frequency_error / fast.low_frequency_error;
        assert!((12.0..20.0).contains(&ratio), "{ratio}");
        assert!(
            (fast.delay_phase_deg * 4.0 - slow.delay_phase_deg).abs() < 1e-9 * slow.delay_phase_deg
        );
    }

    /// Issue 37: a controller pole at 60 Hz with ζ = 0.01, prewarped at a
    /// 2.4 kHz crossover at 20 kHz, moves by 4.7 % (five half-bandwidths),
    /// and the controller departs from the continuous one by most of its
    /// response below a tenth of the crossover; with that section
    /// prewarped at its own frequency the pole stays, the response at it
    /// is the continuous one and the departure is a small fraction.
    #[test]
    fn each_section_prewarped_where_it_departs_least_keeps_a_lightly_damped_pole() {
        let (w0, zeta, fast) = (2.0 * PI * 60.0, 0.01, 2.0 * PI * 3000.0);
        let k = Controller {
            gamma: 1.0,
            a: Mat::from_fn(3, 3, |i, j| match (i, j) {
                (0, 1) => 1.0,
                (1, 0) => -w0 * w0,
                (1, 1) => -2.0 * zeta * w0,
                (2, 2) => -fast,
                _ => 0.0,
            }),
            b: Mat::from_fn(3, 1, |i, _| [0.0, 1.0, 1.0][i]),
            c: Mat::from_fn(1, 3, |_, j| [0.0, 2.0 * zeta * w0, fast][j]),
            conditioning: 1.0,
        };
        let (fs, wc) = (2e4, 2.0 * PI * 2400.0);
        let band: Vec<f64> = (1..=400).map(|i| wc / 10.0 * i as f64 / 400.0).collect();
        let departure = |d: &DiscreteController| {
            let peak = band
                .iter()
                .map(|&w| k.at(w)[(0, 0)].norm())
                .fold(0.0, f64::max);
            let worst = band
                .iter()
                .map(|&w| (d.at(w)[(0, 0)] - k.at(w)[(0, 0)]).norm());
            worst.fold(0.0, f64::max) / peak
        };
        let single = tustin(&k, fs, wc).unwrap();
        let per = tustin_per_section(&k, fs, wc, &band).unwrap();
        let (before, after) = (departure(&single), departure(&per));
        assert!(before > 0.3, "{before}");
        assert!(after < 0.02 * before, "{after} against {before}");
        // At the pole's own frequency the response is the continuous one.
        let at = |w: f64| (per.at(w)[(0, 0)] - k.at(w)[(0, 0)]).norm() / k.at(w)[(0, 0)].norm();
        assert!(at(w0) < 1e-3, "{}", at(w0));
    }

    /// The header holds every design under its own name, each number
    /// reading back as the same double.
    #[test]
    fn the_header_names_every_design_and_keeps_every_digit() {
        let (l, lag) = (one_mode(), Lag::of(&SensorChain::paper()).unwrap());
        let cfg = ExportConfig::default();
        let plant = SampledPlant::new(&l, &lag, cfg.sample_rate_hz).unwrap();
        let s = sampled(&l, &controller(), &plant, &lag, &cfg).unwrap();
        let g = Mat::from_fn(1, 1, |_, _| 0.1 + 1e-17);
        let h = c_header(
            "test",
            2e4,
            1,
            &[("static, γ = 1".into(), g.clone())],
            &[("dynamic, central".into(), s.clone())],
        );
        assert!(h.contains("static const double beam_hinf_static_0[1][1]"));
        assert!(
            h.contains("#define BEAM_HINF_DYNAMIC_0_SECTIONS_0_0 2\n"),
            "{h}"
        );
        assert!(h.trim_end().ends_with("#endif"));
        // Every number read back is the same double.
        let exact = crate::output::number::Number::scientific(16);
        for x in [s.controller.sections[0][0][0][1], g[(0, 0)]] {
            assert!(h.contains(&exact.format(x)), "{x:e} not in {h}");
            assert_eq!(exact.format(x).parse::<f64>().unwrap(), x);
        }
    }

    #[test]
    fn a_sample_rate_below_the_crossover_is_refused() {
        let e = tustin(&controller(), 100.0, 2.0 * PI * 150.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("export.sample_rate_hz"), "{e}");
        let bad = ExportConfig {
            sample_rate_hz: -1.0,
            ..ExportConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("export.sample_rate_hz")
        );
    }
}

/// What the `export` stage computes from its inputs.
pub struct ExportInputs<'a> {
    pub l: &'a ModalLoop,
    pub gains: &'a Gains,
    pub safe: &'a ChainSafeDesigns,
    pub dynamic: Option<&'a DynamicStudy>,
    pub chain: &'a SensorChain,
    pub cfg: &'a ExportConfig,
    pub required: Required,
}

/// Every design for the target, each checked there.
pub struct Exported {
    /// The gains in the header: the applicable ones, then the
    /// target-safe rescalings.
    pub gains: Vec<(String, Mat<f64>)>,
    /// The dynamic controllers (the paper's case's too), discretised and
    /// checked.
    pub sampled: Vec<(String, SampledCheck)>,
    pub summary: ExportSummary,
    pub warnings: Vec<String>,
    /// The loop's actuator–sensor pairs.
    pub pairs: usize,
    /// The plant every check closed its loop on.
    pub plant: SampledPlant,
}

impl Exported {
    /// `controllers.h`.
    pub fn header(&self, about: &str) -> String {
        let fs = self.summary.sample_rate_hz;
        c_header(about, fs, self.pairs, &self.gains, &self.sampled)
    }

    /// `sampled_plant.json`.
    pub fn plant_detail(&self) -> SampledPlantDetail<'_> {
        self.plant.detail(self.summary.delay_samples)
    }

    /// `controllers.json`.
    pub fn detail(&self) -> ExportDetail<'_> {
        ExportDetail::of(self.summary.sample_rate_hz, &self.gains, &self.sampled)
    }
}

/// The `export` stage: the applicable static gains and their chain-safe
/// rescalings as they are, the dynamic controllers (the paper's case's
/// too) by Tustin's rule per section; each checked on the target, the
/// plant and the chain sampled at its rate with its computation delay,
/// and the chain-safe gains rescaled for it.
pub fn export(i: &ExportInputs<'_>) -> Result<Exported> {
    let (l, cfg) = (i.l, i.cfg);
    let chain_safe = i.safe.chain_safe_gains(i.gains);
    let comparison = i.dynamic.map(|d| &d.comparison);
    let (mut gains, mut controllers) = (Vec::new(), Vec::new());
    for c in designs::applicable(i.gains, &chain_safe, comparison) {
        match c {
            Candidate::Gain(name, g) => gains.push((name, g.clone())),
            Candidate::Controller(name, k) => controllers.push((name, k)),
        }
    }
    if let Some(PaperCase::Designed(paper)) = i.dynamic.and_then(|d| d.paper.as_ref()) {
        let named = paper.controllers().into_iter();
        controllers.extend(named.map(|(n, k)| (format!("paper's case, {n}"), k)));
    }
    let lag = Lag::of(i.chain).unwrap_or_default();
    let plant = SampledPlant::new(l, &lag, cfg.sample_rate_hz)?;
    let labelled = i.safe.chain_safe_labelled(i.gains);
    let (on_target, sampled) = rayon::join(
        || gains_on_target(&plant, gains, &labelled, cfg, i.required),
        || {
            let each = controllers.par_iter();
            each.map(|(_, k)| sampled(l, k, &plant, &lag, cfg))
                .collect::<Vec<_>>()
        },
    );
    let on_target = on_target?;
    let sampled: Vec<(String, SampledCheck)> = controllers
        .iter()
        .zip(sampled)
        .map(|((n, _), s)| Ok((n.clone(), s?)))
        .collect::<Result<_>>()?;
    let dynamic_warnings = sampled.iter().flat_map(|(n, s)| s.warnings(n, &i.required));
    let warnings = on_target
        .warnings
        .into_iter()
        .chain(dynamic_warnings)
        .collect();
    let summary = ExportSummary {
        sample_rate_hz: cfg.sample_rate_hz,
        delay_samples: cfg.delay_samples,
        gains: on_target.summary,
        dynamic: sampled.iter().map(|(n, s)| s.summary(n)).collect(),
    };
    Ok(Exported {
        gains: on_target.gains,
        sampled,
        summary,
        warnings,
        pairs: l.pairs(),
        plant,
    })
}

/// `controllers.json`: the same numbers as the C header.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportDetail<'a> {
    pub sample_rate_hz: f64,
    #[serde(rename = "static")]
    pub gains: Vec<ExportedGain<'a>>,
    pub dynamic: Vec<ExportedController<'a>>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportedGain<'a> {
    pub design: &'a str,
    /// `G[i][j]`, `u = −G y`.
    pub gain: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportedController<'a> {
    pub design: &'a str,
    pub controller: &'a DiscreteController,
}

impl<'a> ExportDetail<'a> {
    pub fn of(
        fs: f64,
        gains: &'a [(String, Mat<f64>)],
        sampled: &'a [(String, SampledCheck)],
    ) -> Self {
        ExportDetail {
            sample_rate_hz: fs,
            gains: gains
                .iter()
                .map(|(n, g)| ExportedGain {
                    design: n,
                    gain: crate::formats::export::rows(g),
                })
                .collect(),
            dynamic: sampled
                .iter()
                .map(|(n, s)| ExportedController {
                    design: n,
                    controller: &s.controller,
                })
                .collect(),
        }
    }
}

/// A C99 header with every design, for a DSP board or a
/// microcontroller's control loop ([`crate::formats::c_header`]): the
/// static `gains` and the `sampled` controllers' sections. `about` opens
/// the header's comment.
pub fn c_header(
    about: &str,
    fs: f64,
    pairs: usize,
    gains: &[(String, Mat<f64>)],
    sampled: &[(String, SampledCheck)],
) -> String {
    let controllers = (sampled.iter())
        .map(|(name, s)| c_header::Controller {
            name,
            prewarp_hz: s.controller.prewarp_hz,
            pairs: s.controller.pairs,
            feedthrough: &s.controller.feedthrough,
            sections: &s.controller.sections,
        })
        .collect();
    c_header::write(&c_header::Header {
        about,
        sample_rate_hz: fs,
        pairs,
        gains: gains.iter().map(|(n, g)| (n.as_str(), g)).collect(),
        controllers,
    })
}

/// A dynamic controller's line in the `export` stage's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SampledSummary {
    pub design: String,
    pub prewarp_hz: f64,
    pub sections: usize,
    pub low_frequency_error: f64,
    pub crossover_error: f64,
    pub delay_phase_deg: f64,
    pub continuous_phase_margin_deg: Option<f64>,
    pub continuous_gain_margin: Option<f64>,
    pub target: TargetCheck,
}

/// A static gain's line in the `export` stage's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct GainSummary {
    pub design: String,
    pub target: TargetCheck,
    /// For a target-safe gain: the exported gain it rescales, and by what.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rescales: Option<Rescaling>,
}

/// A gain exported as another one scaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Rescaling {
    pub design: String,
    pub scale: f64,
}

/// The `export` stage's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ExportSummary {
    pub sample_rate_hz: f64,
    pub delay_samples: usize,
    /// The static gains exported, each on the target.
    pub gains: Vec<GainSummary>,
    pub dynamic: Vec<SampledSummary>,
}

impl ExportSummary {
    /// A design's check on the target, by its name in the export.
    pub fn on_target(&self, design: &str) -> Option<&TargetCheck> {
        let gains = self.gains.iter().map(|g| (&g.design, &g.target));
        let dynamic = self.dynamic.iter().map(|d| (&d.design, &d.target));
        gains
            .chain(dynamic)
            .find(|(n, _)| *n == design)
            .map(|(_, t)| t)
    }
}

impl SampledCheck {
    pub fn summary(&self, design: &str) -> SampledSummary {
        let sections = self
            .controller
            .sections
            .iter()
            .flatten()
            .map(Vec::len)
            .sum();
        SampledSummary {
            design: design.to_owned(),
            prewarp_hz: self.controller.prewarp_hz,
            sections,
            low_frequency_error: self.low_frequency_error,
            crossover_error: self.crossover_error,
            delay_phase_deg: self.delay_phase_deg,
            continuous_phase_margin_deg: self.continuous.phase_margin_deg,
            continuous_gain_margin: self.continuous.gain_margin,
            target: self.target.clone(),
        }
    }

    /// Warnings: the loop on the target unstable or short of the required
    /// margins; the discrete controller far from the continuous one.
    pub fn warnings(&self, design: &str, required: &Required) -> Vec<String> {
        let mut out = Vec::from_iter(self.target.shortfall(design, required));
        if self.low_frequency_error > LOW_FREQUENCY_TOLERANCE {
            out.push(format!(
                "{design} discretised at {} Hz (export.sample_rate_hz) departs from the continuous \
                 controller by {:.1} % of its largest response below a tenth of the crossover: \
                 Tustin's frequency warp moves its lightly damped poles; sample faster",
                self.controller.sample_rate_hz,
                100.0 * self.low_frequency_error
            ));
        }
        out
    }
}
