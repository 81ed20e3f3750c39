//! The `chain_safe` stage: every static design rescaled for the real
//! sensor chain, and the trade-off curve of its direction.
//!
//! A design unstable through the chain (or short of the margins
//! `closed_loop.required_*` asks) is useless on the bench as designed;
//! along its direction there is a scale that keeps the margins at the
//! least true norm through the chain ([`chain::chain_safe`]). The search
//! and the curve are most of what checking the designs costs, so they are
//! a stage of their own after `closed_loop`: a sweep that asks only for
//! the designs' checks (`stages = ["gains", "closed_loop"]`) does not pay
//! for them.

use crate::control::chain::feedback::Feedback;
use crate::control::chain::{self, ChainSafe, TradeOff};
use crate::control::hinf::closed_loop::{ClosedLoopConfig, ClosedLoops};
use crate::control::hinf::design::Gains;
use crate::control::hinf::summary::{margins, significant};
use crate::dynamics::{Lag, SensorChain};
use crate::error::{Error, Result};
use crate::output::figure::LineChart;
use crate::output::names::{CHAIN_SAFE, safe_gain_name};
use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One design's rescaling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SafeDesign {
    pub gamma: f64,
    /// `‖G‖` of the designed gain.
    #[serde(skip)]
    pub gain_norm: f64,
    /// The gain rescaled to keep the required margins through the chain
    /// at the least true norm there; none where nothing was searched (no
    /// feedback, no chain) or no scale keeps them.
    pub chain_safe: Option<ChainSafe>,
    /// The norm through the chain along this gain's direction, for the
    /// first design of each direction (the figure's curve).
    #[serde(skip)]
    pub trade_off: Option<TradeOff>,
}

/// The result of the `chain_safe` stage, one entry per design of `gains`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ChainSafeDesigns {
    pub designs: Vec<SafeDesign>,
    /// The margins the rescaled designs keep.
    pub required: chain::Required,
    /// The open loop's certified true norm through the chain, where the
    /// config has one and that loop is stable.
    pub open_through_chain_norm: Option<f64>,
}

/// Runs the `chain_safe` stage: each design of `g`, checked through the
/// chain by `loops`, rescaled. Gains along one direction (every design of
/// a one-pair loop) share one search: it runs over the same physical
/// gains for each, so it runs once per direction, the directions in
/// parallel, and the others take its result with their own scale.
pub fn chain_safe_designs(
    g: &Gains,
    loops: &ClosedLoops,
    chain_cfg: &SensorChain,
    cfg: &ClosedLoopConfig,
) -> Result<ChainSafeDesigns> {
    cfg.validate()?;
    if loops.designs.len() != g.designs.len() {
        return Err(Error::numerical(
            "the chain-safe search",
            format!(
                "{} designs checked through the chain for {} designed",
                loops.designs.len(),
                g.designs.len()
            ),
        ));
    }
    let mut designs: Vec<SafeDesign> = g
        .designs
        .iter()
        .map(|d| SafeDesign {
            gamma: d.gamma,
            gain_norm: d.gain.norm_l2(),
            chain_safe: None,
            trade_off: None,
        })
        .collect();
    let open = loops.open_through_chain_norm;
    if let (Some(lag), Some(open)) = (Lag::of(chain_cfg), open) {
        search_directions(g, loops, &mut designs, &lag, cfg.required(), open)?;
    }
    Ok(ChainSafeDesigns {
        designs,
        required: cfg.required(),
        open_through_chain_norm: open,
    })
}

/// The search and the curve of each direction's first design, shared by
/// the designs along it.
fn search_directions(
    g: &Gains,
    loops: &ClosedLoops,
    out: &mut [SafeDesign],
    lag: &Lag,
    required: chain::Required,
    open: f64,
) -> Result<()> {
    let l = &g.loop_;
    let unit = |m: &Mat<f64>| {
        let n = m.norm_l2();
        Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] / n)
    };
    let units: Vec<Mat<f64>> = g.designs.iter().map(|d| unit(&d.gain)).collect();
    let searched = |i: usize| {
        let size = out[i].gain_norm;
        loops.designs[i].chain.is_some() && size != 0.0 && size.is_finite()
    };
    // The first searched design along each design's direction.
    let first: Vec<Option<usize>> = (0..g.designs.len())
        .map(|i| {
            let same = |j: &usize| (&units[*j] - &units[i]).norm_max() <= 1e-12;
            searched(i)
                .then(|| (0..=i).filter(|&j| searched(j)).find(same))
                .flatten()
        })
        .collect();
    let leaders: Vec<usize> = (0..g.designs.len())
        .filter(|&i| first[i] == Some(i))
        .collect();
    let found = leaders
        .par_iter()
        .map(|&i| {
            let gain = g.designs[i].gain.as_ref();
            let c = loops.designs[i].chain.as_ref();
            let c = c.ok_or_else(|| Error::numerical("the chain-safe search", "no chain check"))?;
            let safe = chain::chain_safe(l, gain, lag, c, required, open)?;
            Ok((i, safe, chain::trade_off(l, Feedback::Gain(gain), lag, c)?))
        })
        .collect::<Result<Vec<_>>>()?;
    for (i, safe, trade_off) in found {
        let leader = out[i].gain_norm;
        out[i].trade_off = trade_off;
        for (k, r) in out.iter_mut().enumerate() {
            if first[k] == Some(i) {
                r.chain_safe = safe.clone().map(|s| ChainSafe {
                    scale: s.scale * leader / r.gain_norm,
                    ..s
                });
            }
        }
    }
    Ok(())
}

impl ChainSafeDesigns {
    /// The chain-safe rescalings of `gains`' designs, one per distinct gain
    /// (one pair's designs all rescale to the same gain), named by the
    /// designs they serve.
    pub fn chain_safe_gains(&self, gains: &Gains) -> Vec<(String, Mat<f64>)> {
        let named = self.chain_safe_labelled(gains).into_iter();
        named
            .map(|(labels, g)| (safe_gain_name(CHAIN_SAFE, &labels), g))
            .collect()
    }

    /// The same, each with the labels of the designs it serves.
    pub fn chain_safe_labelled(&self, gains: &Gains) -> Vec<(Vec<String>, Mat<f64>)> {
        let mut distinct: Vec<(Vec<String>, Mat<f64>)> = Vec::new();
        for (d, l) in gains.designs.iter().zip(&self.designs) {
            let Some(safe) = &l.chain_safe else { continue };
            let g = &d.gain * faer::Scale(safe.scale);
            let same = |h: &Mat<f64>| (h - &g).norm_max() <= 1e-12 * g.norm_max();
            match distinct.iter_mut().find(|(_, h)| same(h)) {
                Some((names, _)) => names.push(d.label()),
                None => distinct.push((vec![d.label()], g)),
            }
        }
        distinct
    }

    /// What the rescaling does for each design unstable through the chain
    /// (`loops`' warning says it is unstable).
    pub fn warnings(&self, loops: &ClosedLoops) -> Vec<String> {
        let unstable = |i: usize| {
            let c = loops.designs.get(i).and_then(|d| d.chain.as_ref());
            c.is_some_and(|c| !c.stable)
        };
        let each = self.designs.iter().enumerate();
        each.filter(|(i, _)| unstable(*i))
            .filter_map(|(_, d)| {
                let safe = d.chain_safe.as_ref()?;
                Some(format!(
                    "the static gain for γ = {}, unstable through the chain, scaled by {} keeps \
                     {} there with a true norm of {} (`chain_safe.designs[].chain_safe` in \
                     results/summary.json)",
                    d.gamma,
                    significant(3).format(safe.scale),
                    margins(safe.gain_margin, safe.phase_margin_deg),
                    significant(4).format(safe.true_norm.value)
                ))
            })
            .collect()
    }

    /// The norm through the chain against the gain applied, one figure
    /// per gain direction (one for a single pair: every design lies on
    /// it), with the margin limits and the chain-safe choice.
    pub fn trade_off_charts(&self) -> Vec<(String, Vec<LineChart>)> {
        let Some(open) = self.open_through_chain_norm else {
            return Vec::new();
        };
        let each: Vec<_> = self
            .designs
            .iter()
            .filter(|d| d.trade_off.is_some())
            .collect();
        let several = each.len() > 1;
        each.into_iter()
            .enumerate()
            .filter_map(|(i, d)| {
                let t = d.trade_off.as_ref()?;
                let direction = if several {
                    format!(" (the direction of γ = {})", d.gamma)
                } else {
                    String::new()
                };
                let marks = chain::TradeOffMarks {
                    title: format!(
                        "Static gain through the sensor chain: true norm against the gain{direction}"
                    ),
                    x_label: "gain applied, ‖G‖ (loop units)",
                    unit: d.gain_norm,
                    required: self.required,
                    open_norm: open,
                    chosen: d.chain_safe.as_ref().map(|s| (s.scale, s.true_norm.value)),
                };
                Some((crate::output::names::trade_off(i), vec![t.chart(&marks)]))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::hinf::closed_loop::{Responses, closed_loops};

    fn rescaled(gammas: &[f64]) -> (Gains, ClosedLoops, ChainSafeDesigns) {
        let g = crate::testing::six_mode_designs(gammas);
        let (chain, cfg) = (SensorChain::paper(), ClosedLoopConfig::default());
        let c = closed_loops(&g, &chain, &cfg, Responses::Computed).unwrap();
        let s = chain_safe_designs(&g, &c, &chain, &cfg).unwrap();
        (g, c, s)
    }

    #[test]
    fn an_unstable_design_is_rescaled_and_one_needing_no_feedback_is_not() {
        let (_, c, s) = rescaled(&[50.0, 1e-3]);
        let [stable, unstable] = [0, 1].map(|i| &s.designs[i]);
        // γ = 50 needs no feedback: nothing to rescale, no curve.
        assert!(stable.chain_safe.is_none() && stable.trade_off.is_none());
        assert!(unstable.chain_safe.is_some() && unstable.trade_off.is_some());
        let safe = unstable.chain_safe.as_ref().unwrap();
        assert!(s.required.hold(safe.gain_margin, safe.phase_margin_deg));
        let w = s.warnings(&c);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("γ = 0.001, unstable through the chain, scaled by"),
            "{w:?}"
        );
    }

    #[test]
    fn designs_along_one_direction_share_one_search_and_one_curve() {
        // Two nonzero one-pair gains: both land on one physical gain, and
        // the first design's trade-off curve is the one drawn.
        let (g, _, s) = rescaled(&[0.5, 1e-3]);
        let applied: Vec<f64> = s
            .designs
            .iter()
            .map(|d| d.chain_safe.as_ref().unwrap().scale * d.gain_norm)
            .collect();
        crate::assert_close!(applied[0], applied[1], rel = 1e-12);
        assert!(s.designs[0].trade_off.is_some() && s.designs[1].trade_off.is_none());
        assert_eq!(s.trade_off_charts().len(), 1);
        assert_eq!(s.chain_safe_gains(&g).len(), 1);
    }

    #[test]
    fn checks_of_other_designs_are_refused() {
        let (g, c, _) = rescaled(&[0.5, 1e-3]);
        let other = crate::testing::six_mode_designs(&[0.5]);
        let (chain, cfg) = (SensorChain::paper(), ClosedLoopConfig::default());
        assert!(chain_safe_designs(&g, &c, &chain, &cfg).is_ok());
        let e = chain_safe_designs(&other, &c, &chain, &cfg).unwrap_err();
        assert!(e.to_string().contains("2 designs checked"), "{e}");
    }
}
