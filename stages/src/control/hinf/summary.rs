//! What the static designs' stages report (their `summary.json` and
//! detail files) and warn about, as types beside the computations:
//! `model` (the exported loop), `gains` and `closed_loop`; the `dynamic`
//! stage's are in `control::dynamic::summary`.

use crate::control::chain::ChainCheck;
use crate::control::hinf::closed_loop::ClosedLoops;
use crate::control::hinf::design::{Design, Gains, Request};
use crate::control::hinf::hinf_bound;
use crate::dynamics::ModalLoop;
use crate::error::Result;
use crate::formats::export::rows;
use crate::output::number::{Digits, Number, Trim};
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
            })
            .collect()
    }

    /// A warning for every static gain unstable through the chain.
    pub fn warnings(&self) -> Vec<String> {
        self.designs
            .iter()
            .filter_map(|d| {
                let chain = d.chain.as_ref().filter(|c| !c.stable)?;
                Some(chain.unstable_warning(&format!("the static gain for γ = {}", d.gamma)))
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
pub(crate) fn significant(digits: usize) -> Number {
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
