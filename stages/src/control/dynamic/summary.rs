//! What the `dynamic` stage reports (its `summary.json`) and warns about,
//! as types beside the computation.

use super::{ControllerComparison, DesignOrder, DynamicDesign, DynamicStudy, PaperCase};
use crate::control::chain::ChainCheck;
use crate::control::chain::feedback::Controller;
use crate::control::hinf::design::Request;
use crate::control::hinf::summary::{short, significant};
use crate::formats::export::rows;
use crate::output::number::Trim;
use faer::Mat;
use serde::Serialize;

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
    pub held_for: Option<crate::control::chain::hold::HeldFor>,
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
