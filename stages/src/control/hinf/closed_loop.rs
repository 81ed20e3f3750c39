//! The `closed_loop` stage: frequency responses of every design beside the
//! open loop (Figures 8-1..8-3 and 9-8), ideal and through the real
//! sensor chain, with the chain check of each gain.

use crate::control::chain::feedback::Feedback;
use crate::control::chain::{self, ChainCheck};
use crate::control::hinf::design::Gains;
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::dynamics::SensorChain;
use crate::error::{Error, Result};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::names::gamma_label;
use crate::output::table::{Table, Values};
use faer::{Mat, MatRef};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The `[closed_loop]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedLoopConfig {
    /// `[low, high]`, Hz.
    #[serde(default = "default_band")]
    pub band_hz: [f64; 2],
    /// Log-spaced frequencies, to which every mode's frequency in the
    /// band is added so no resonance falls between points.
    #[serde(default = "default_points")]
    pub points: usize,
    /// The gain margin through the chain a chain-safe design keeps.
    #[serde(default = "default_required_margin")]
    pub required_gain_margin: f64,
    /// The phase margin through the chain a chain-safe design keeps,
    /// degrees.
    #[serde(default = "default_required_phase")]
    pub required_phase_margin_deg: f64,
}

fn default_required_margin() -> f64 {
    2.0
}

/// 30°: with the 6 dB of gain, the classic minimum for a loop closed on
/// a model (e.g. Skogestad & Postlethwaite, *Multivariable Feedback
/// Control*, §2.4.3: GM > 2 and PM > 30°).
fn default_required_phase() -> f64 {
    30.0
}

fn default_band() -> [f64; 2] {
    [1.0, 5000.0]
}
fn default_points() -> usize {
    2000
}

impl Default for ClosedLoopConfig {
    fn default() -> Self {
        ClosedLoopConfig {
            band_hz: default_band(),
            points: default_points(),
            required_gain_margin: default_required_margin(),
            required_phase_margin_deg: default_required_phase(),
        }
    }
}

/// One design's responses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignResponse {
    pub gamma: f64,
    /// `‖G‖` of the designed gain.
    #[serde(skip)]
    pub gain_norm: f64,
    pub bound: f64,
    pub true_norm: f64,
    /// `20 log₁₀ σmax(T_cl(jω))`.
    #[serde(skip_serializing, default)]
    pub db: Vec<f64>,
    /// The same through the real chain's lag, where the config has one
    /// and the loop through it is stable.
    #[serde(skip_serializing, default)]
    pub through_chain_db: Option<Vec<f64>>,
    pub chain: Option<ChainCheck>,
}

/// The result of the `closed_loop` stage.
///
/// The curves are the stage's table and figures; its value, what
/// downstream stages read, leaves them out (they come back empty), so the
/// cache holds them once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoops {
    #[serde(skip_serializing, default)]
    pub freq_hz: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub open_db: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub open_through_chain_db: Option<Vec<f64>>,
    pub designs: Vec<DesignResponse>,
    /// The open loop's certified true norm through the chain, where the
    /// config has one and that loop is stable.
    pub open_through_chain_norm: Option<f64>,
}

/// `20 log₁₀ σmax` of `l` closed by `gain` on `freq` (Hz).
pub fn db(l: &ModalLoop, gain: MatRef<'_, f64>, freq: &[f64]) -> Result<Vec<f64>> {
    freq.iter()
        .map(|&f| {
            let t = l.closed_loop(gain, 2.0 * PI * f);
            Ok(20.0 * sigma(t.as_ref())?.log10())
        })
        .collect()
}

/// `σmax` of a transfer matrix at one frequency.
pub fn sigma(t: MatRef<'_, faer::c64>) -> Result<f64> {
    if t.nrows() == 1 {
        return Ok(t[(0, 0)].norm());
    }
    t.singular_values()
        .map_err(|e| Error::numerical("singular values", format!("{e:?}")))
        .map(|s| s[0])
}

fn chain_db(l: &ModalLoop, gain: MatRef<'_, f64>, lag: &Lag, freq: &[f64]) -> Result<Vec<f64>> {
    freq.iter()
        .map(|&f| {
            let t = chain::closed_loop_through(l, gain, lag, 2.0 * PI * f);
            Ok(20.0 * sigma(t.as_ref())?.log10())
        })
        .collect()
}

/// Most points a response grid may have: a million already takes minutes
/// per design and is far finer than any figure or analyzer.
pub const MAX_POINTS: usize = 1_000_000;

impl ClosedLoopConfig {
    /// Checks the band and the number of points.
    pub fn validate(&self) -> Result<()> {
        let [lo, hi] = self.band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return Err(Error::invalid(
                "closed_loop.band_hz",
                format!("[{lo}, {hi}]"),
                "[low, high] with 0 < low < high, Hz",
            ));
        }
        let m = self.required_gain_margin;
        if !(m.is_finite() && m > 1.0 && m <= 100.0) {
            return Err(Error::invalid(
                "closed_loop.required_gain_margin",
                m,
                "a factor above 1 (2 = 6 dB) and at most 100",
            ));
        }
        let phase = self.required_phase_margin_deg;
        if !(phase.is_finite() && (0.0..90.0).contains(&phase)) {
            return Err(Error::invalid(
                "closed_loop.required_phase_margin_deg",
                phase,
                "degrees in [0, 90) (a collocated loop's lag-free margin is 90°)",
            ));
        }
        crate::error::count_in("closed_loop.points", self.points, 10..=MAX_POINTS)
    }

    /// The margins a chain-safe design keeps.
    pub fn required(&self) -> chain::Required {
        chain::Required {
            gain: self.required_gain_margin,
            phase_deg: self.required_phase_margin_deg,
        }
    }
}

/// The stage's frequency grid: `cfg.points` log-spaced frequencies in the
/// band, with every damped natural frequency of `l` and each of `peaks_hz`
/// that falls inside it, so no resonance or certified peak lies between
/// points. Shared with the dynamic comparison, so both draw on one grid.
pub fn grid(l: &ModalLoop, cfg: &ClosedLoopConfig, peaks_hz: &[f64]) -> Result<Vec<f64>> {
    cfg.validate()?;
    let [lo, hi] = cfg.band_hz;
    let mut freq: Vec<f64> = (0..cfg.points)
        .map(|k| lo * (hi / lo).powf(k as f64 / (cfg.points - 1) as f64))
        .collect();
    freq.extend(
        l.modes
            .iter()
            .map(|m| m.omega * (1.0 - m.zeta * m.zeta).max(0.0).sqrt() / (2.0 * PI))
            .chain(peaks_hz.iter().copied())
            .filter(|f| (lo..=hi).contains(f)),
    );
    freq.sort_by(f64::total_cmp);
    freq.dedup();
    Ok(freq)
}

/// What the `closed_loop` stage computes besides every design's checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Responses {
    /// The frequency responses on the stage's grid: its table and figures.
    Computed,
    /// None (a sweep point, which publishes neither): every curve empty.
    ChecksOnly,
}

/// Runs the `closed_loop` stage.
pub fn closed_loops(
    g: &Gains,
    chain_cfg: &SensorChain,
    cfg: &ClosedLoopConfig,
    responses: Responses,
) -> Result<ClosedLoops> {
    let l = &g.loop_;
    let peaks: Vec<f64> = g
        .designs
        .iter()
        .map(|d| d.true_norm.peak_rad_s / (2.0 * PI))
        .collect();
    let freq = match responses {
        Responses::Computed => grid(l, cfg, &peaks)?,
        Responses::ChecksOnly => cfg.validate().map(|()| Vec::new())?,
    };
    let drawn = responses == Responses::Computed;
    let p = l.pairs();
    let zero = Mat::<f64>::zeros(p, p);
    let lag = Lag::of(chain_cfg);
    let open_norm = match &lag {
        Some(f) => chain::check(l, Feedback::Gain(zero.as_ref()), f)?
            .true_norm
            .map(|n| n.value),
        None => None,
    };
    // Each design's curves and chain check are independent: in parallel.
    let designs = g
        .designs
        .par_iter()
        .map(|d| {
            let chain = match &lag {
                Some(f) => Some(chain::check(l, Feedback::Gain(d.gain.as_ref()), f)?),
                None => None,
            };
            // An unstable loop has no steady state: its frequency response
            // through the chain is not drawn, as if one existed.
            let through_chain_db = match (&lag, &chain) {
                (Some(f), Some(c)) if c.stable && drawn => {
                    Some(chain_db(l, d.gain.as_ref(), f, &freq)?)
                }
                _ => None,
            };
            Ok(DesignResponse {
                gamma: d.gamma,
                gain_norm: d.gain.norm_l2(),
                bound: d.bound,
                true_norm: d.true_norm.value,
                db: db(l, d.gain.as_ref(), &freq)?,
                through_chain_db,
                chain,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ClosedLoops {
        open_db: db(l, zero.as_ref(), &freq)?,
        open_through_chain_db: lag
            .as_ref()
            .filter(|_| drawn)
            .map(|f| chain_db(l, zero.as_ref(), f, &freq))
            .transpose()?,
        freq_hz: freq,
        designs,
        open_through_chain_norm: open_norm,
    })
}

impl ClosedLoops {
    /// `freq_hz, open_loop_db[, open_loop_chain_db], gamma_<γ>_db[, …_chain_db]`.
    pub fn table(&self) -> Table {
        let mut t = Table::new("responses")
            .with("freq_hz", Some("Hz"), Values::F64(self.freq_hz.clone()))
            .with(
                "open_loop_db",
                Some("dB"),
                Values::F64(self.open_db.clone()),
            );
        if let Some(c) = &self.open_through_chain_db {
            t = t.with("open_loop_chain_db", Some("dB"), Values::F64(c.clone()));
        }
        for d in &self.designs {
            let name = format!("gamma_{}", gamma_label(d.gamma));
            t = t.with(&format!("{name}_db"), Some("dB"), Values::F64(d.db.clone()));
            if let Some(c) = &d.through_chain_db {
                t = t.with(
                    &format!("{name}_chain_db"),
                    Some("dB"),
                    Values::F64(c.clone()),
                );
            }
        }
        t
    }

    fn line(&self, v: &[f64]) -> Vec<(f64, f64)> {
        self.freq_hz
            .iter()
            .copied()
            .zip(v.iter().copied())
            .collect()
    }

    /// Figures 8-1..8-3: one design against the open loop, with `γ`.
    pub fn chart(&self, i: usize) -> LineChart {
        let d = &self.designs[i];
        let (lo, hi) = (self.freq_hz[0], self.freq_hz[self.freq_hz.len() - 1]);
        let level = 20.0 * d.gamma.log10();
        let mut series = vec![
            Series::line("open loop", self.line(&self.open_db)),
            Series::line("closed loop (ideal differentiator)", self.line(&d.db)),
        ];
        if let Some(c) = &d.through_chain_db {
            series.push(Series::line(
                "closed loop through the sensor chain",
                self.line(c),
            ));
        }
        series.push(Series::line(
            &format!("γ = {}", d.gamma),
            vec![(lo, level), (hi, level)],
        ));
        // The title is all the width there is: an unstable loop's says so
        // in place of the ideal loop's norm (which the report's table has).
        let title = match &d.chain {
            Some(c) if !c.stable => format!(
                "Closed loop for γ = {}: UNSTABLE through the sensor chain ({})",
                d.gamma,
                c.gain_margin
                    .map_or("no gain scale stable".to_owned(), |m| format!(
                        "stable below ×{m:.3}"
                    ))
            ),
            _ => format!(
                "Closed loop for γ = {} (true norm {:.6}, bound {:.6})",
                d.gamma, d.true_norm, d.bound
            ),
        };
        LineChart {
            title,
            x_label: "frequency (Hz)".into(),
            y_label: "magnitude (dB, loop units)".into(),
            x_axis: Axis::Log,
            series,
        }
    }

    /// Every design at once.
    pub fn overview(&self) -> LineChart {
        let mut series = vec![Series::line("open loop", self.line(&self.open_db))];
        for d in &self.designs {
            series.push(Series::line(&format!("γ = {}", d.gamma), self.line(&d.db)));
        }
        LineChart {
            title: "Open and closed loops".into(),
            x_label: "frequency (Hz)".into(),
            y_label: "magnitude (dB, loop units)".into(),
            x_axis: Axis::Log,
            series,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::hinf::design::{GainsConfig, design};

    #[test]
    fn responses_peak_at_the_certified_norm_and_the_chain_is_checked() {
        let l = crate::testing::six_mode_loop(3.0);
        let g = design(
            l,
            1.0,
            &GainsConfig {
                gammas: vec![50.0],
                reductions: vec![0.2],
                verify: Some(true),
            },
        )
        .unwrap();
        let chain = SensorChain::paper();
        let c = closed_loops(
            &g,
            &chain,
            &ClosedLoopConfig::default(),
            Responses::Computed,
        )
        .unwrap();
        for d in &c.designs {
            let top = d.db.iter().fold(f64::MIN, |a, &v| a.max(v));
            // The grid holds the peak frequency, so its top is the norm.
            crate::assert_close!(top, 20.0 * d.true_norm.log10(), abs = 1e-6, "{top}");
            assert!(d.chain.as_ref().unwrap().stable);
        }
        assert_eq!(c.table().columns.len(), 2 + 1 + 2 * c.designs.len());
        let e = closed_loops(
            &g,
            &chain,
            &ClosedLoopConfig {
                band_hz: [5.0, 1.0],
                points: 100,
                ..ClosedLoopConfig::default()
            },
            Responses::Computed,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("closed_loop.band_hz"), "{e}");
    }

    #[test]
    fn checks_only_are_the_checks_of_the_computed_responses() {
        // A sweep point's stage: the same checks, no curve.
        let g = crate::testing::six_mode_designs(&[50.0, 0.5, 1e-3]);
        let (chain, cfg) = (SensorChain::paper(), ClosedLoopConfig::default());
        let full = closed_loops(&g, &chain, &cfg, Responses::Computed).unwrap();
        let checks = closed_loops(&g, &chain, &cfg, Responses::ChecksOnly).unwrap();
        assert_eq!(checks.checks(), full.checks());
        assert_eq!(checks.open_through_chain_norm, full.open_through_chain_norm);
        assert!(checks.freq_hz.is_empty() && checks.open_through_chain_db.is_none());
        assert!(
            checks
                .designs
                .iter()
                .all(|d| d.db.is_empty() && d.through_chain_db.is_none())
        );
        let bad = ClosedLoopConfig { points: 3, ..cfg };
        let e = closed_loops(&g, &chain, &bad, Responses::ChecksOnly).unwrap_err();
        assert!(e.to_string().contains("closed_loop.points"), "{e}");
    }

    #[test]
    fn an_unstable_loop_through_the_chain_is_named_not_drawn() {
        // A high gain destabilises the loop through the chain's lag: its
        // figure says so and draws no steady-state response through it,
        // while a stable design beside it keeps its curve.
        let g = crate::testing::six_mode_designs(&[50.0, 1e-3]);
        let c = closed_loops(
            &g,
            &SensorChain::paper(),
            &ClosedLoopConfig::default(),
            Responses::Computed,
        )
        .unwrap();
        let [stable, unstable] = [0, 1].map(|i| &c.designs[i]);
        assert!(stable.chain.as_ref().unwrap().stable && stable.through_chain_db.is_some());
        assert!(
            !unstable.chain.as_ref().unwrap().stable,
            "{:?}",
            unstable.chain
        );
        assert!(unstable.through_chain_db.is_none());
        let chart = c.chart(1);
        assert!(
            chart
                .title
                .contains("UNSTABLE through the sensor chain (stable below ×"),
            "{}",
            chart.title
        );
        assert!(
            !chart
                .series
                .iter()
                .any(|s| s.label.contains("through the sensor chain"))
        );
        assert_eq!(c.table().columns.len(), 2 + 1 + 2 + 1);
    }
}
