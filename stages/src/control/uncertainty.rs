//! The `uncertainty` stage: every design applied, unchanged, to loops
//! sampled from the damping fit's standard uncertainties (Monte Carlo,
//! seeded, in parallel), through the real sensor chain: how likely each is
//! to stay stable, and how its true norm spreads.
//!
//! The fit estimates its parameters in logarithms, `x = (ln α1, ln α2,
//! ln g, …, ln νⱼ or ln κ, R/R₀)`, and publishes the estimate `x̂` with
//! its covariance `Σ = s²(JᵀJ)⁻¹` ([`crate::fitting::damping::Estimate`],
//! in the damping summary). Each sample is `x = x̂ + Lz`, `LLᵀ = Σ`,
//! `z` standard normal: the parameters jointly lognormal, positive as the
//! fit keeps them, with their correlations (α1 and α2 trade off on a
//! narrow band; the modes' stiffness factors move the geometric mean the
//! other modes take). Drawing each σ independently, as this stage did
//! before issue 40, widened the spread and drew κ apart from the factors
//! it is the mean of.
//!
//! A design that is stable on the nominal loop but in fewer than
//! `uncertainty.min_probability` of the samples is flagged: it is stable
//! on the nominal model only.

use crate::control::chain::feedback::{LoopThrough, OpenPlant, intervals_between};
use crate::control::designs::Candidate;
use crate::control::hinf::design::{self, ModelConfig};
use crate::control::norm::{Norm, Resolution};
use crate::dynamics::Lag;
use crate::dynamics::{ModalLoop, SensorChain};
use crate::error::{Error, Result};
use crate::fitting::damping::{Estimate, Params};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use crate::random::SplitMix64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The `[uncertainty]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyConfig {
    /// Sampled loops; 0 switches the stage off.
    #[serde(default = "default_samples")]
    pub samples: usize,
    /// The seed of the draws: the same seed, the same samples.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// A design stable on the nominal loop but in fewer of the samples
    /// than this is flagged as stable on the nominal model only.
    #[serde(default = "default_min_probability")]
    pub min_probability: f64,
}

/// 200: the 95th percentile within about ±1.5 percentile points (its
/// binomial standard error), at about 0.2 s on the shipped study; the
/// benchmark times 1000.
fn default_samples() -> usize {
    200
}
fn default_seed() -> u64 {
    1
}
fn default_min_probability() -> f64 {
    0.95
}

/// The most samples accepted: a million loops take hours, and the
/// percentiles are at their sampling error well before.
pub const MAX_SAMPLES: usize = 100_000;

impl Default for UncertaintyConfig {
    fn default() -> Self {
        UncertaintyConfig {
            samples: default_samples(),
            seed: default_seed(),
            min_probability: default_min_probability(),
        }
    }
}

impl UncertaintyConfig {
    /// Checks the section's values on their own.
    pub fn validate(&self) -> Result<()> {
        if self.samples > MAX_SAMPLES {
            return Err(Error::invalid(
                "uncertainty.samples",
                self.samples,
                format!("at most {MAX_SAMPLES} samples (0 switches the stage off)"),
            ));
        }
        if !(self.min_probability > 0.0 && self.min_probability <= 1.0) {
            return Err(Error::invalid(
                "uncertainty.min_probability",
                self.min_probability,
                "a probability in (0, 1]",
            ));
        }
        Ok(())
    }
}

/// One design over the samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Spread {
    pub design: String,
    /// On the nominal (fitted) loop through the chain: stable, and its
    /// true norm there.
    pub nominal_stable: bool,
    pub nominal_norm: Option<f64>,
    /// The share of the samples whose loop through the chain is stable.
    pub probability_stable: f64,
    /// The true norm's median and 95th percentile over the stable
    /// samples (none when no sample is stable).
    pub median_norm: Option<f64>,
    pub p95_norm: Option<f64>,
    /// Stable on the nominal loop, but in fewer than
    /// `uncertainty.min_probability` of the samples.
    pub nominal_only: bool,
    /// The stable samples' norms, ascending (the figure's curve).
    #[serde(skip)]
    pub norms: Vec<f64>,
}

/// The result of the `uncertainty` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Uncertainty {
    pub samples: usize,
    pub seed: u64,
    /// The relative width each sampled loop's norm is certified to
    /// ([`SAMPLE_RESOLUTION`]; the nominal loops' to
    /// [`crate::control::norm::TOLERANCE`]).
    pub resolution: f64,
    pub min_probability: f64,
    pub designs: Vec<Spread>,
}

impl Uncertainty {
    /// These designs followed by `more`'s, sampled on the same loops (the
    /// same draws, seed and resolution): how the static gains' Monte Carlo
    /// and the dynamic controllers', two stages, become one table. Two
    /// runs of different draws are refused, not mixed.
    pub fn followed_by(mut self, more: Uncertainty) -> Result<Uncertainty> {
        let draws = |u: &Uncertainty| (u.samples, u.seed, u.resolution, u.min_probability);
        if draws(&self) != draws(&more) {
            return Err(Error::numerical(
                "the Monte Carlo",
                format!(
                    "the static gains were sampled as (samples, seed, resolution, min \
                     probability) = {:?}, the controllers as {:?}",
                    draws(&self),
                    draws(&more)
                ),
            ));
        }
        self.designs.extend(more.designs);
        Ok(self)
    }
}

/// The fit's estimate with its covariance factored once.
pub struct Draws<'a> {
    estimate: &'a Estimate,
    factor: Vec<Vec<f64>>,
}

impl<'a> Draws<'a> {
    pub fn new(estimate: &'a Estimate) -> Result<Self> {
        Ok(Draws {
            estimate,
            factor: estimate.factor()?,
        })
    }

    /// One sample of the fit's parameters, `x̂ + Lz`; an error when an
    /// entry comes out beyond the floating-point range of its exponential
    /// (an uncertainty hundreds of times its value: a fit that identifies
    /// nothing of that parameter), naming it.
    pub fn sample(&self, rng: &mut SplitMix64) -> Result<Params> {
        let (e, l) = (self.estimate, &self.factor);
        let z: Vec<f64> = (0..l.len()).map(|_| rng.normal()).collect();
        let mut x = e.values.clone();
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += (0..=i).map(|k| l[i][k] * z[k]).sum::<f64>();
        }
        // A logarithm's exponential leaves the range beyond ±709; R/R₀
        // enters linearly but is held to the same range.
        const RANGE: f64 = 700.0;
        let out_of_range =
            |i: &usize| x[*i] != e.values[*i] && (x[*i].is_nan() || x[*i].abs() >= RANGE);
        if let Some(i) = (0..x.len()).find(out_of_range) {
            let sd = e.covariance[i][i].max(0.0).sqrt();
            return Err(Error::numerical(
                "uncertainty",
                format!(
                    "{} = {:e} with standard deviation {sd:e} was drawn as {:e}: the fit leaves it \
                     unidentified, so no loop can be sampled from it",
                    e.parameters[i], e.values[i], x[i]
                ),
            ));
        }
        Ok(e.params_at(&x))
    }
}

/// The stream of sample `i`: its own seed, so that a sample does not
/// depend on how the samples are split between threads.
fn stream(seed: u64, i: usize) -> SplitMix64 {
    SplitMix64::stream(seed, i as u64)
}

/// The relative resolution of each sampled loop's certified norm: finer
/// than the four figures the report gives its percentiles, and far finer
/// than their sampling error (a 95th percentile of 200 samples is uncertain
/// by about ±1.5 percentile points). A peak's intervals shrink as the
/// square root of the tolerance, so this costs a thirtieth of the
/// [`crate::control::norm::TOLERANCE`] the nominal loops are certified to.
pub const SAMPLE_RESOLUTION: f64 = 1e-4;

/// Where a design's sampled certificates start: its nominal loop's peak
/// and the leaves of its nominal certificate at [`SAMPLE_RESOLUTION`].
/// A sample's loop is the nominal one moved by a fraction of a percent,
/// so its certificate settles on nearly the same intervals; started from
/// them it evaluates each about once instead of bisecting down to it.
struct SampleStart {
    near: Option<f64>,
    leaves: Vec<f64>,
}

impl SampleStart {
    fn resolution(&self) -> Resolution<'_> {
        Resolution {
            tolerance: SAMPLE_RESOLUTION,
            near: self.near,
            start: &self.leaves,
        }
    }
}

fn sample_start(nominal: &LoopThrough, norm: Option<&Norm>) -> Result<SampleStart> {
    let mut start = SampleStart {
        near: norm.map(|n| n.peak_rad_s),
        leaves: Vec::new(),
    };
    if norm.is_some() {
        let mut leaves = Vec::new();
        nominal.stable_norm(start.resolution(), Some(&mut leaves))?;
        start.leaves = leaves;
    }
    Ok(start)
}

/// The intervals the designs' sampled certificates start from, each
/// once: the union of their nominal leaves'.
fn shared_intervals(starts: &[SampleStart]) -> Vec<(f64, f64)> {
    let mut all: Vec<(f64, f64)> = starts
        .iter()
        .flat_map(|s| intervals_between(&s.leaves))
        .collect();
    all.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    all.dedup();
    all
}

/// Each candidate on the nominal loop of `params` and on `cfg.samples`
/// loops drawn from `estimate`; `plant` is the fit's undamped loop.
pub fn propagate(
    plant: &ModalLoop,
    fitted: (&Params, &Estimate),
    chain: &SensorChain,
    candidates: &[Candidate<'_>],
    cfg: &UncertaintyConfig,
) -> Result<Uncertainty> {
    cfg.validate()?;
    let (params, estimate) = fitted;
    let draws = Draws::new(estimate)?;
    let lag = Lag::of(chain).unwrap_or_default();
    let fitted_loop =
        |p: &Params| design::design_loop(plant, &ModelConfig::default(), Some(p), chain);
    let nominal_loop = fitted_loop(params)?.plant;
    // Each design's feedback prepared once, on the nominal loop.
    let closed: Vec<LoopThrough> = candidates
        .iter()
        .map(|c| LoopThrough::new(&nominal_loop, &lag, c.feedback()))
        .collect::<Result<_>>()?;
    let nominal: Vec<Option<Norm>> = closed
        .iter()
        .map(|c| c.stable_norm(Resolution::FULL, None))
        .collect::<Result<_>>()?;
    let starts = closed
        .iter()
        .zip(&nominal)
        .map(|(c, n)| sample_start(c, n.as_ref()))
        .collect::<Result<Vec<_>>>()?;
    let closed: Vec<LoopThrough> = closed
        .iter()
        .zip(&starts)
        .map(|(c, start)| c.remembering(&start.leaves))
        .collect();
    let shared = shared_intervals(&starts);
    // Every design around one sampled plant, each norm started from the
    // design's nominal certificate at the samples' resolution, the plant's
    // values on those intervals computed once for all of them.
    let on = |l: &ModalLoop| -> Result<Vec<Option<f64>>> {
        let plant = OpenPlant::new(l)?.tabulating(shared.clone());
        let designs = closed.iter().zip(&starts);
        designs
            .map(|(c, start)| {
                let sampled = c.around(&plant);
                // A design unstable on the nominal loop is counted first:
                // most of its samples are unstable too, and a count costs
                // half a certificate, whose norm they would throw away.
                if start.near.is_none() && sampled.unstable_poles()? > 0 {
                    return Ok(None);
                }
                let norm = sampled.stable_norm(start.resolution(), None)?;
                Ok(norm.map(|n| n.value))
            })
            .collect()
    };
    let sampled: Vec<Vec<Option<f64>>> = (0..cfg.samples)
        .into_par_iter()
        .map(|i| on(&fitted_loop(&draws.sample(&mut stream(cfg.seed, i))?)?.plant))
        .collect::<Result<_>>()?;
    let designs = candidates
        .iter()
        .enumerate()
        .map(|(j, c)| {
            let at_nominal = nominal[j].map(|n| n.value);
            spread(c.name(), at_nominal, sampled.iter().map(|s| s[j]), cfg)
        })
        .collect();
    Ok(Uncertainty {
        samples: cfg.samples,
        seed: cfg.seed,
        resolution: SAMPLE_RESOLUTION,
        min_probability: cfg.min_probability,
        designs,
    })
}

/// One design's statistics from its nominal result and its samples'.
fn spread(
    name: &str,
    nominal: Option<f64>,
    samples: impl Iterator<Item = Option<f64>>,
    cfg: &UncertaintyConfig,
) -> Spread {
    let (mut norms, mut count) = (Vec::new(), 0usize);
    for s in samples {
        count += 1;
        norms.extend(s);
    }
    norms.sort_by(f64::total_cmp);
    let probability_stable = if count == 0 {
        0.0
    } else {
        norms.len() as f64 / count as f64
    };
    Spread {
        design: name.to_owned(),
        nominal_stable: nominal.is_some(),
        nominal_norm: nominal,
        probability_stable,
        median_norm: quantile(&norms, 0.5),
        p95_norm: quantile(&norms, 0.95),
        nominal_only: nominal.is_some() && probability_stable < cfg.min_probability,
        norms,
    }
}

/// The `q`-quantile of ascending `sorted`, linear between order
/// statistics (Hyndman & Fan's type 7, the default of R and NumPy).
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let h = q * last as f64;
    let (lo, frac) = (h.floor() as usize, h - h.floor());
    let hi = (lo + 1).min(last);
    Some(sorted[lo] + frac * (sorted[hi] - sorted[lo]))
}

impl Uncertainty {
    /// `design, nominal_stable, nominal_norm, probability_stable,
    /// median_norm, p95_norm, nominal_only`.
    pub fn table(&self) -> Table {
        let d = &self.designs;
        let optional = |f: fn(&Spread) -> Option<f64>| Values::OptF64(d.iter().map(f).collect());
        let flag =
            |f: fn(&Spread) -> bool| Values::I64(d.iter().map(|s| i64::from(f(s))).collect());
        Table::new("uncertainty")
            .with(
                "design",
                None,
                Values::Str(d.iter().map(|s| s.design.clone()).collect()),
            )
            .with("nominal_stable", None, flag(|s| s.nominal_stable))
            .with("nominal_norm", None, optional(|s| s.nominal_norm))
            .with(
                "probability_stable",
                None,
                Values::F64(d.iter().map(|s| s.probability_stable).collect()),
            )
            .with("median_norm", None, optional(|s| s.median_norm))
            .with("p95_norm", None, optional(|s| s.p95_norm))
            .with("nominal_only", None, flag(|s| s.nominal_only))
    }

    /// Each design's empirical distribution of the true norm through the
    /// chain: the share of all samples at or below each norm, so a curve
    /// that levels off below 1 leaves the rest unstable.
    pub fn chart(&self) -> LineChart {
        let n = self.samples.max(1) as f64;
        let series = self
            .designs
            .iter()
            .filter(|d| !d.norms.is_empty())
            .map(|d| {
                let points = d.norms.iter().enumerate();
                let points = points.map(|(k, &v)| (v, (k + 1) as f64 / n)).collect();
                Series::line(&d.design, points)
            })
            .collect();
        LineChart {
            title: format!(
                "True norm through the chain over {} loops sampled from the fit's uncertainties",
                self.samples
            ),
            x_label: "true norm through the chain (loop units)".into(),
            y_label: "share of the samples stable at or below it".into(),
            x_axis: Axis::Log,
            series,
        }
    }

    /// A warning for each design stable on the nominal model only.
    pub fn warnings(&self) -> Vec<String> {
        self.designs
            .iter()
            .filter(|d| d.nominal_only)
            .map(|d| {
                format!(
                    "{} is stable through the chain on the nominal model only: {:.1} % of {} \
                     loops sampled from the fit's uncertainties are stable (below \
                     uncertainty.min_probability = {})",
                    d.design,
                    100.0 * d.probability_stable,
                    self.samples,
                    self.min_probability
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Mode, RayleighDamping};
    use faer::Mat;

    /// `Φ(x)` by its Taylor series `½ + φ(x)·Σ x^(2k+1)/(2k+1)!!`, which
    /// converges for every `x` (to 1e-16 within 80 terms for |x| < 4).
    fn normal_cdf(x: f64) -> f64 {
        let (mut term, mut sum) = (x, x);
        for k in 1..80 {
            term *= x * x / (2 * k + 1) as f64;
            sum += term;
        }
        0.5 + sum * (-x * x / 2.0).exp() / std::f64::consts::TAU.sqrt()
    }

    /// The standard normal's `q`-quantile, by bisection on [`normal_cdf`].
    fn normal_quantile(q: f64) -> f64 {
        let above = |x: f64| Ok::<_, std::convert::Infallible>(normal_cdf(x) >= q);
        let Ok((lo, hi)) = crate::search::bisect(above, (-8.0, 8.0), |_, _| false, 100);
        0.5 * (lo + hi)
    }

    /// One mode, undamped in the plant, damped by α1 alone: with a static
    /// gain `G` its closed loop is `b²s/(s² + (α1 + G b²)s + ω²)`, stable
    /// iff `α1 + G b² > 0`, of norm `b²/(α1 + G b²)`.
    fn one_mode(b: f64) -> ModalLoop {
        let mode = Mode {
            omega: 300.0,
            zeta: 0.0,
        };
        ModalLoop::new(vec![mode], Mat::from_fn(1, 1, |_, _| b)).unwrap()
    }

    fn fitted(alpha1: f64, sd_of_ln: f64) -> (Params, Estimate) {
        let params = Params {
            rayleigh: RayleighDamping {
                alpha1_per_s: alpha1,
                alpha2_s: 0.0,
            },
            gain: 1.0,
            point_gain: None,
            stiffness_scale: 1.0,
            mode_scales: Vec::new(),
            residual: 0.0,
        };
        let estimate = Estimate::alpha1_only(&params, sd_of_ln);
        (params, estimate)
    }

    /// Found by a sweep over the pair's length: a fit that identifies
    /// nothing of a parameter reports a σ hundreds of times its value, and
    /// the lognormal draw overflowed into a loop with ω = inf. The draw is
    /// refused instead, naming the parameter.
    #[test]
    fn an_unidentified_parameter_is_named_not_drawn_as_infinity() {
        let (_, estimate) = fitted(1.5, 1e3);
        let draws = Draws::new(&estimate).unwrap();
        let mut rng = SplitMix64(1);
        let drawn: Vec<Result<Params>> = (0..64).map(|_| draws.sample(&mut rng)).collect();
        let e = drawn
            .iter()
            .find_map(|d| d.as_ref().err())
            .expect("an overflow in 64 draws");
        let named = format!("ln α1 = {:e} with standard deviation 1e3", 1.5f64.ln());
        assert!(e.to_string().contains(&named), "{e}");
        for d in drawn.iter().flatten() {
            assert!(d.rayleigh.alpha1_per_s.is_finite() && d.rayleigh.alpha1_per_s > 0.0);
        }
        let (_, estimate) = fitted(1.5, 0.1);
        let draws = Draws::new(&estimate).unwrap();
        assert!((0..1000).all(|_| draws.sample(&mut rng).is_ok()));
    }

    /// Issue 40: the draws have the estimate's covariance. On a 2×2
    /// covariance with correlation −0.8, 20,000 draws of `(ln α1, ln α2)`
    /// give back each variance within four of its standard errors
    /// (`σ²√(2/n)`) and the correlation within four of its
    /// (`(1 − ρ²)/√n`); independent draws would give ρ ≈ 0.
    #[test]
    fn the_draws_have_the_fits_correlations() {
        let (params, mut estimate) = fitted(6.0, 0.2);
        estimate.values[1] = 1e-6f64.ln();
        let (s1, s2, rho) = (0.2, 0.3, -0.8);
        estimate.covariance = vec![vec![s1 * s1, rho * s1 * s2], vec![rho * s1 * s2, s2 * s2]];
        let draws = Draws::new(&estimate).unwrap();
        let n = 20_000;
        let x: Vec<(f64, f64)> = (0..n)
            .map(|i| {
                let p = draws.sample(&mut stream(5, i)).unwrap();
                (p.rayleigh.alpha1_per_s.ln(), p.rayleigh.alpha2_s.ln())
            })
            .collect();
        let mean = |f: &dyn Fn(&(f64, f64)) -> f64| x.iter().map(f).sum::<f64>() / n as f64;
        let (m1, m2) = (mean(&|v| v.0), mean(&|v| v.1));
        let v1 = mean(&|v| (v.0 - m1).powi(2));
        let v2 = mean(&|v| (v.1 - m2).powi(2));
        let c = mean(&|v| (v.0 - m1) * (v.1 - m2));
        let se = (2.0 / n as f64).sqrt();
        crate::assert_close!(v1, s1 * s1, abs = 4.0 * se * s1 * s1);
        crate::assert_close!(v2, s2 * s2, abs = 4.0 * se * s2 * s2);
        let found = c / (v1 * v2).sqrt();
        crate::assert_close!(
            found,
            rho,
            abs = 4.0 * (1.0 - rho * rho) / (n as f64).sqrt()
        );
        crate::assert_close!(
            m1,
            params.rayleigh.alpha1_per_s.ln(),
            abs = 4.0 * s1 / (n as f64).sqrt()
        );
    }

    /// Issue 18: the Monte Carlo against the one-mode loop's closed forms.
    /// With α1 lognormal, `ln α1 ~ N(ln μ, s²)`, the norm falls as α1 rises:
    /// its median is the norm at `α1 = μ`, its 95th percentile the norm at
    /// `α1 = μ·exp(s·z₀.₀₅)`, and a gain `G = −μ/(2b²)` is stable with
    /// probability `Φ(ln 2 / s)`. Each estimate must lie within four of its
    /// standard errors: `√(q(1−q)/n)/φ(z_q)` for a quantile in `z`, and
    /// `√(p(1−p)/n)` for the probability.
    #[test]
    fn the_monte_carlo_matches_the_one_mode_closed_forms() {
        let (b, mu, s, n) = (2.0, 6.0, 0.5, 4000);
        let plant = one_mode(b);
        let (params, estimate) = fitted(mu, s);
        let chain = SensorChain {
            differentiator: None,
            anti_alias: None,
        };
        let (damping, destabilising) = (
            Mat::from_fn(1, 1, |_, _| 1.5),
            Mat::from_fn(1, 1, |_, _| -mu / (2.0 * b * b)),
        );
        let candidates = [
            Candidate::Gain("G = 1.5".into(), &damping),
            Candidate::Gain("G < 0".into(), &destabilising),
        ];
        let cfg = UncertaintyConfig {
            samples: n,
            seed: 7,
            min_probability: 0.95,
        };
        let u = propagate(&plant, (&params, &estimate), &chain, &candidates, &cfg).unwrap();
        let norm = |alpha1: f64, g: f64| b * b / (alpha1 + g * b * b);
        let phi = |z: f64| (-z * z / 2.0).exp() / std::f64::consts::TAU.sqrt();
        for (d, g) in u.designs.iter().zip([1.5, -mu / (2.0 * b * b)]) {
            crate::assert_close!(d.nominal_norm.unwrap(), norm(mu, g), rel = 1e-9);
            for (q, found) in [(0.5, d.median_norm), (0.95, d.p95_norm)] {
                // The norm's q-quantile is α1's (1 − q)-quantile, among the
                // stable samples (α1 above the threshold, for the second).
                let stable = if g < 0.0 {
                    normal_cdf(std::f64::consts::LN_2 / s)
                } else {
                    1.0
                };
                let q_alpha = 1.0 - q * stable;
                let z = normal_quantile(q_alpha);
                let se = (q * (1.0 - q) / (stable * n as f64)).sqrt() * stable / phi(z);
                let (lo, hi) = (
                    norm(mu * (s * (z + 4.0 * se)).exp(), g),
                    norm(mu * (s * (z - 4.0 * se)).exp(), g),
                );
                let found = found.unwrap();
                assert!(
                    lo <= found && found <= hi,
                    "{}: q = {q}: {found} outside [{lo}, {hi}]",
                    d.design
                );
            }
        }
        assert_eq!(u.designs[0].probability_stable, 1.0);
        let p = normal_cdf(std::f64::consts::LN_2 / s);
        let found = u.designs[1].probability_stable;
        assert!(
            (found - p).abs() < 4.0 * (p * (1.0 - p) / n as f64).sqrt(),
            "{found} against {p}"
        );
        assert!(u.designs[1].nominal_only && !u.designs[0].nominal_only);
        assert_eq!(u.warnings().len(), 1);
    }

    #[test]
    fn the_samples_depend_on_the_seed_alone() {
        let plant = one_mode(2.0);
        let (params, estimate) = fitted(6.0, 0.5);
        let chain = SensorChain::paper();
        let g = Mat::from_fn(1, 1, |_, _| 1.5);
        let run = |seed: u64, threads: usize| {
            let cfg = UncertaintyConfig {
                samples: 64,
                seed,
                ..UncertaintyConfig::default()
            };
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let candidates = [Candidate::Gain("G".into(), &g)];
            pool.install(|| {
                propagate(&plant, (&params, &estimate), &chain, &candidates, &cfg).unwrap()
            })
        };
        assert_eq!(run(3, 1), run(3, 2));
        assert_ne!(run(3, 1), run(4, 1));
    }

    /// The static gains' table and the controllers' join only when drawn
    /// alike; otherwise the mismatch is named, not published as one.
    #[test]
    fn two_monte_carlos_join_only_on_the_same_draws() {
        let run = |seed, name: &str| Uncertainty {
            samples: 10,
            seed,
            resolution: SAMPLE_RESOLUTION,
            min_probability: 0.95,
            designs: vec![spread(
                name,
                Some(1.0),
                [Some(1.0), None].into_iter(),
                &UncertaintyConfig::default(),
            )],
        };
        let joined = run(1, "static").followed_by(run(1, "dynamic")).unwrap();
        let names: Vec<&str> = joined.designs.iter().map(|d| d.design.as_str()).collect();
        assert_eq!(names, ["static", "dynamic"]);
        let err = run(1, "static")
            .followed_by(run(2, "dynamic"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("the controllers as (10, 2,"), "{err}");
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 4.0, 8.0, 16.0];
        assert_eq!(quantile(&v, 0.5), Some(4.0));
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(16.0));
        assert_eq!(quantile(&v, 0.875), Some(12.0));
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn bad_settings_are_named() {
        let too_many = UncertaintyConfig {
            samples: MAX_SAMPLES + 1,
            ..UncertaintyConfig::default()
        };
        assert!(
            too_many
                .validate()
                .unwrap_err()
                .to_string()
                .contains("uncertainty.samples")
        );
        let never = UncertaintyConfig {
            min_probability: 0.0,
            ..UncertaintyConfig::default()
        };
        assert!(
            never
                .validate()
                .unwrap_err()
                .to_string()
                .contains("uncertainty.min_probability")
        );
    }
}
