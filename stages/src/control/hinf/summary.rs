//! What the control stages report (their `summary.json` and detail files)
//! and warn about, as types beside the computations: `model` (the exported
//! loop), `gains`, `closed_loop` and `dynamic`.

use super::chain::{ChainCheck, ChainSafe};
use super::closed_loop::ClosedLoops;
use super::design::{Design, Gains, Request};
use super::dynamic::{
    Controller, ControllerComparison, DesignOrder, DynamicDesign, DynamicStudy, PaperCase,
};
use super::hinf_bound;
use crate::dynamics::ModalLoop;
use crate::error::Result;
use crate::formats::export::rows;
use crate::output::number::{Digits, Number, Trim};
use faer::Mat;
use serde::Serialize;

/// What `results/model/` says about the exported matrices.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct LoopExport {
    pub coordinates: &'static str,
    pub units: &'static str,
    pub modes: usize,
    pub pairs: usize,
    pub loop_scale: f64,
    /// γ0 = λmax(B0ᵀD⁻¹B0), loop units.
    pub open_loop_bound: f64,
    pub frequencies_hz: Vec<f64>,
    pub damping_ratios: Vec<f64>,
}

impl LoopExport {
    pub fn of(l: &ModalLoop, loop_scale: f64) -> Result<Self> {
        Ok(LoopExport {
            coordinates: "modal (mass-normalised): M = I, K = diag(K_diag) = diag(ω²), D = diag(D_diag) = diag(2ζω)",
            units: "B0 in √(loop units): T(s) = B0ᵀ s (M s² + D s + K)⁻¹ B0 is sensor volts (through the differentiator) per drive volt",
            modes: l.modes.len(),
            pairs: l.pairs(),
            loop_scale,
            open_loop_bound: hinf_bound(l.bound_matrix()?.as_ref())?,
            frequencies_hz: l
                .modes
                .iter()
                .map(|m| m.omega / std::f64::consts::TAU)
                .collect(),
            damping_ratios: l.modes.iter().map(|m| m.zeta).collect(),
        })
    }
}

/// `gains.json`: the open loop and every design in full.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GainsDetail {
    pub open_loop: OpenLoopDetail,
    pub loop_scale: f64,
    pub designs: Vec<DesignDetail>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OpenLoopDetail {
    pub bound: f64,
    pub true_norm: f64,
    pub reference_norm: Option<f64>,
    pub peak_rad_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignDetail {
    pub gamma: f64,
    pub request: Request,
    pub feedback_needed: bool,
    /// `G`, row by row.
    pub gain: Vec<Vec<f64>>,
    pub bound: f64,
    pub true_norm: f64,
    pub true_norm_upper: f64,
    pub reference_norm: Option<f64>,
    pub peak_rad_s: f64,
    /// True norm over bound.
    pub tightness: f64,
}

impl DesignDetail {
    fn of(d: &Design) -> Self {
        DesignDetail {
            gamma: d.gamma,
            request: d.request,
            feedback_needed: d.feedback_needed,
            gain: rows(&d.gain),
            bound: d.bound,
            true_norm: d.true_norm.value,
            true_norm_upper: d.true_norm.upper,
            reference_norm: d.reference_norm,
            peak_rad_s: d.true_norm.peak_rad_s,
            tightness: d.true_norm.value / d.bound,
        }
    }
}

impl Gains {
    pub fn detail(&self) -> GainsDetail {
        GainsDetail {
            open_loop: OpenLoopDetail {
                bound: self.open_loop_bound,
                true_norm: self.open_loop_norm.value,
                reference_norm: self.open_loop_reference,
                peak_rad_s: self.open_loop_norm.peak_rad_s,
            },
            loop_scale: self.loop_scale,
            designs: self.designs.iter().map(DesignDetail::of).collect(),
        }
    }
}

/// One design's checks: `closed_loop` in `results/summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ClosedLoopCheck<'a> {
    pub gamma: f64,
    pub bound: f64,
    pub true_norm: f64,
    pub through_chain: Option<&'a ChainCheck>,
    /// The gain rescaled for the chain's required margin.
    pub chain_safe: Option<&'a ChainSafe>,
}

impl ClosedLoops {
    pub fn checks(&self) -> Vec<ClosedLoopCheck<'_>> {
        self.designs
            .iter()
            .map(|d| ClosedLoopCheck {
                gamma: d.gamma,
                bound: d.bound,
                true_norm: d.true_norm,
                through_chain: d.chain.as_ref(),
                chain_safe: d.chain_safe.as_ref(),
            })
            .collect()
    }

    /// A warning for every static gain unstable through the chain.
    pub fn warnings(&self) -> Vec<String> {
        self.designs
            .iter()
            .filter_map(|d| {
                let chain = d.chain.as_ref().filter(|c| !c.stable)?;
                let warning =
                    chain.unstable_warning(&format!("the static gain for γ = {}", d.gamma));
                Some(match &d.chain_safe {
                    Some(safe) => format!(
                        "{warning}; scaled by {} it keeps {} through the chain with a true \
                         norm of {} there (`closed_loop[].chain_safe` in results/summary.json)",
                        significant(3).format(safe.scale),
                        margins(safe.gain_margin, safe.phase_margin_deg),
                        significant(4).format(safe.true_norm.value)
                    ),
                    None => warning,
                })
            })
            .collect()
    }
}

/// A stable loop's margins through the chain, as the warnings and the
/// report say them: "gain margin 3.156, phase margin 61.2°".
pub fn margins(gain: Option<f64>, phase_deg: Option<f64>) -> String {
    let gain = gain.map_or("over 1000".to_owned(), |m| format!("{m:.3}"));
    let phase = phase_deg.map_or("unbounded (loop gain below 1)".to_owned(), |p| {
        format!("{p:.1}°")
    });
    format!("gain margin {gain}, phase margin {phase}")
}

/// A γ in a label: four decimals, or four figures for a loop in the
/// model's own units (γ of order 1e-7), where decimals would print zeros.
const SHORT: Number = Number::decimals(4)
    .plain_in(1e-3, f64::INFINITY, 3)
    .trim(Trim::Keep);

pub fn short(x: f64) -> String {
    SHORT.format(x)
}

impl Design {
    /// What the design was asked as: `γ = 1.0000`, `20 % reduction (γ = 11.2079)`.
    pub fn label(&self) -> String {
        match self.request {
            Request::Gamma(_) => format!("γ = {}", SHORT.trim(Trim::Plain).format(self.gamma)),
            Request::Reduction(x) => format!(
                "{} % reduction (γ = {})",
                significant(3).trim(Trim::Plain).format(100.0 * x),
                SHORT.trim(Trim::Plain).format(self.gamma)
            ),
        }
    }
}

/// `digits` significant figures: the chain-safe search finds its scale
/// to a thousandth, so more figures would be noise.
fn significant(digits: usize) -> Number {
    Number::decimals(0)
        .digits(Digits::Significant(digits))
        .trim(Trim::Keep)
}

impl ChainCheck {
    /// The warning for a design whose loop through the chain is unstable.
    pub fn unstable_warning(&self, what: &str) -> String {
        format!(
            "{what} is unstable through the sensor chain ({} closed-loop poles in the right \
             half plane; {}): the lab must not apply it",
            self.unstable_poles,
            self.stable_below()
        )
    }

    /// For an unstable loop, the scale on its gain under which it would be
    /// stable, said as a reader acts on it (the margin of an unstable loop
    /// is below 1: not a margin to spare but a cut to make).
    pub fn stable_below(&self) -> String {
        match self.gain_margin {
            Some(m) if m >= 1e-3 => format!("stable only with the gain scaled below {m:.3}"),
            Some(m) => format!("stable only with the gain scaled below {m:.1e}"),
            None => "no scale of the gain searched is stable".to_owned(),
        }
    }
}

/// The `dynamic` stage's summary.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ComparisonSummary<'a> {
    pub enabled: bool,
    pub gamma: f64,
    pub request: Request,
    pub rho: f64,
    pub epsilon: f64,
    pub design_modes: usize,
    /// `dynamic.modes` as asked: a count, or none for `"auto"`.
    pub requested_modes: Option<usize>,
    pub model_modes: usize,
    /// The γ-iteration's optimum; `optimal.gamma` is
    /// `γ*·(1 + optimal_margin)`, where that controller is designed.
    pub gamma_star: f64,
    pub optimal_margin: f64,
    pub dropped_norm: f64,
    #[serde(rename = "static")]
    pub static_gain: StaticSummary<'a>,
    pub dynamic: DynamicSummary<'a>,
    pub optimal: DynamicSummary<'a>,
    /// The controller designed with the chain in the plant (null without
    /// a chain).
    pub chain_aware: Option<ChainAwareSummary<'a>>,
}

/// The chain-aware controller: where it was designed and its loop
/// through the chain on the full model.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ChainAwareSummary<'a> {
    pub gamma_star: f64,
    pub gamma: f64,
    pub order: usize,
    pub conditioning: f64,
    pub through_chain: &'a ChainCheck,
    /// The target whose hold and computation delay it was designed with.
    pub held_for: Option<super::hold::HeldFor>,
}

#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct StaticSummary<'a> {
    pub gain: Vec<Vec<f64>>,
    pub true_norm: f64,
    pub peak_rad_s: f64,
    pub through_chain: Option<&'a ChainCheck>,
}

#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct DynamicSummary<'a> {
    pub gamma: f64,
    pub order: usize,
    pub true_norm: f64,
    pub true_norm_upper: f64,
    pub peak_rad_s: f64,
    pub spillover: f64,
    pub spillover_excluded: bool,
    /// The condition number of `I − YX/γ²` its formula inverted.
    pub conditioning: f64,
    pub through_chain: Option<&'a ChainCheck>,
}

impl<'a> DynamicSummary<'a> {
    fn of(d: &'a DynamicDesign) -> Self {
        DynamicSummary {
            gamma: d.controller.gamma,
            order: d.controller.a.nrows(),
            true_norm: d.true_norm.value,
            true_norm_upper: d.true_norm.upper,
            peak_rad_s: d.true_norm.peak_rad_s,
            spillover: d.spillover,
            spillover_excluded: d.spillover < 1.0,
            conditioning: d.controller.conditioning,
            through_chain: d.through_chain.as_ref(),
        }
    }
}

/// The `dynamic` stage's summary: the configured comparison's keys, and
/// the paper's comparison under `paper` (null when not asked for).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct StudySummary<'a> {
    #[serde(flatten)]
    pub comparison: ComparisonSummary<'a>,
    pub paper: Option<PaperSummary<'a>>,
}

/// The paper's comparison, or why the loop refuses it.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum PaperSummary<'a> {
    Designed(Box<ComparisonSummary<'a>>),
    Refused { refused: &'a str },
}

impl DynamicStudy {
    pub fn summary(&self) -> StudySummary<'_> {
        StudySummary {
            comparison: self.comparison.summary(),
            paper: self.paper.as_ref().map(|p| match p {
                PaperCase::Designed(c) => PaperSummary::Designed(Box::new(c.summary())),
                PaperCase::Refused(why) => PaperSummary::Refused { refused: why },
            }),
        }
    }
}

impl ControllerComparison {
    /// Every dynamic controller, named: the central one at γ, the optimum
    /// and, with a chain, the one designed through it.
    pub fn controllers(&self) -> Vec<(&'static str, &Controller)> {
        let mut all = vec![
            ("dynamic, central", &self.suboptimal.controller),
            ("dynamic, optimal", &self.optimal.controller),
        ];
        if let Some(a) = &self.chain_aware {
            all.push(("dynamic, designed through the chain", &a.controller));
        }
        all
    }

    pub fn summary(&self) -> ComparisonSummary<'_> {
        ComparisonSummary {
            enabled: true,
            gamma: self.gamma,
            request: self.request,
            rho: self.rho,
            epsilon: self.epsilon,
            design_modes: self.truncation.kept,
            requested_modes: match self.order {
                DesignOrder::Auto => None,
                DesignOrder::Modes(n) => Some(n),
            },
            model_modes: self.truncation.of,
            gamma_star: self.gamma_star,
            optimal_margin: self.optimal_margin,
            dropped_norm: self.truncation.dropped_norm,
            static_gain: StaticSummary {
                gain: rows(&self.static_gain),
                true_norm: self.static_norm.value,
                peak_rad_s: self.static_norm.peak_rad_s,
                through_chain: self.static_through_chain.as_ref(),
            },
            dynamic: DynamicSummary::of(&self.suboptimal),
            optimal: DynamicSummary::of(&self.optimal),
            chain_aware: self.chain_aware.as_ref().map(|c| ChainAwareSummary {
                gamma_star: c.gamma_star,
                gamma: c.controller.gamma,
                order: c.controller.a.nrows(),
                conditioning: c.controller.conditioning,
                through_chain: &c.through_chain,
                held_for: c.held_for,
            }),
        }
    }

    /// "γ = 1.8646, 1 % above γ* = 1.8461": where the reported optimum
    /// was designed (`optimal`'s margin), for warnings and figures.
    pub fn optimum_label(&self) -> String {
        if self.optimal_margin == 0.0 {
            return format!("γ* = {}", short(self.gamma_star));
        }
        format!(
            "γ = {}, {} % above γ* = {}",
            short(self.optimal.controller.gamma),
            significant(3)
                .trim(Trim::Plain)
                .format(100.0 * self.optimal_margin),
            short(self.gamma_star)
        )
    }

    /// `controller.mat`'s matrices: both controllers' `(A_K, B_K, C_K)`.
    pub fn matrices(&self) -> [(&'static str, &Mat<f64>); 6] {
        let (k, opt) = (&self.suboptimal.controller, &self.optimal.controller);
        [
            ("AK", &k.a),
            ("BK", &k.b),
            ("CK", &k.c),
            ("AK_optimal", &opt.a),
            ("BK_optimal", &opt.b),
            ("CK_optimal", &opt.c),
        ]
    }

    /// Every design unstable through the chain, and every controller whose
    /// spillover the small-gain test cannot rule out.
    pub fn warnings(&self) -> Vec<String> {
        // Each design is named with the γ it was made for: the comparison's
        // for the static gain and the central controller, γ* for the optimum.
        let gamma = self.gamma;
        let checks = [
            (
                format!("the static gain for γ = {gamma:.4}"),
                self.static_through_chain.as_ref(),
            ),
            (
                format!("the central dynamic controller for γ = {gamma:.4}"),
                self.suboptimal.through_chain.as_ref(),
            ),
            (
                format!("the optimal dynamic controller ({})", self.optimum_label()),
                self.optimal.through_chain.as_ref(),
            ),
        ];
        let mut out: Vec<String> = checks
            .into_iter()
            .filter_map(|(what, chain)| Some(chain.filter(|c| !c.stable)?.unstable_warning(&what)))
            .collect();
        for (what, d) in [("central", &self.suboptimal), ("optimal", &self.optimal)] {
            if d.spillover >= 1.0 {
                out.push(format!(
                    "the {what} dynamic controller's spillover product is {:.3} ≥ 1: the \
                     small-gain test cannot rule out destabilising the {} modes left out of \
                     its design (raise dynamic.modes)",
                    d.spillover,
                    self.truncation.of - self.truncation.kept
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unstable(gain_margin: Option<f64>) -> ChainCheck {
        ChainCheck {
            stable: false,
            unstable_poles: 2,
            true_norm: None,
            gain_margin,
            phase_margin_deg: None,
        }
    }

    #[test]
    fn an_unstable_loop_says_how_far_to_scale_its_gain_down() {
        let w = unstable(Some(0.8581)).unstable_warning("the gain");
        assert!(
            w.contains("2 closed-loop poles in the right half plane; stable only with the gain scaled below 0.858"),
            "{w}"
        );
    }

    #[test]
    fn a_tiny_stable_scale_is_not_printed_as_zero() {
        let said = unstable(Some(2.4e-5)).stable_below();
        assert_eq!(said, "stable only with the gain scaled below 2.4e-5");
    }
}
