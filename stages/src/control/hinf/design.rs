//! The `model` and `gains` stages: the damped loop (from the damping fit,
//! or on assumed damping), its bound and true norm, and a static gain for each requested `γ`, each certified by
//! the closed loop's true norm.
//!
//! The loop is designed in the units the lab measures it in (sensor volts
//! through the differentiator per drive volt), as §9 did: the model's
//! `T(s)` times the fitted instrument gain and the differentiator's gain.
//! So `γ` values, the gains and the norms are all in those units, and a
//! gain is what the lab sets on its controller.

use super::{hinf_bound, modal_closed_loop_bound, modal_static_gain};
use crate::control::norm::{self, Norm};
use crate::dynamics::SensorChain;
use crate::dynamics::{FittedModes, ModalDamping, ModalLoop};
use crate::error::{Error, Result};
use crate::fitting::damping::Params;
use crate::output::table::{Table, Values};
use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The `[gains]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsConfig {
    /// Closed-loop bounds `γ`, in loop units.
    #[serde(default = "default_gammas")]
    pub gammas: Vec<f64>,
    /// Closed-loop bounds as reductions of the open loop's true norm:
    /// 0.2 asks for `γ = 0.8·‖T‖∞` (§9.1).
    #[serde(default = "default_reductions")]
    pub reductions: Vec<f64>,
    /// Also compute every norm by the reference (Bruinsma–Steinbuch)
    /// method and fail if the two disagree; by default when the loop has
    /// at most 200 modes.
    #[serde(default)]
    pub verify: Option<bool>,
}

/// The paper's cases: Figures 8-1..8-3 and Table III.
fn default_gammas() -> Vec<f64> {
    vec![10.0, 1.0, 0.1, 1.5]
}
fn default_reductions() -> Vec<f64> {
    vec![0.2]
}

impl Default for GainsConfig {
    fn default() -> Self {
        GainsConfig {
            gammas: default_gammas(),
            reductions: default_reductions(),
            verify: None,
        }
    }
}

/// How a `γ` was asked for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Request {
    Gamma(f64),
    Reduction(f64),
}

/// One design: the gain for a `γ` and what certifies it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    pub request: Request,
    pub gamma: f64,
    /// `G`, pairs × pairs, loop units (drive volts per sensor volt).
    #[serde(with = "crate::output::serde_mat")]
    pub gain: Mat<f64>,
    /// False when the open loop already meets `γ` (`γ ≥ γ0`): `G = 0`.
    pub feedback_needed: bool,
    /// The closed loop's analytical bound (8.10): `γ`, or `γ0` without feedback.
    pub bound: f64,
    /// Its true norm, certified.
    pub true_norm: Norm,
    /// The reference method's value, where computed.
    pub reference_norm: Option<f64>,
}

/// The result of the `gains` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// The damped loop in modal coordinates and loop units.
    pub loop_: ModalLoop,
    /// Loop units per model unit: the fitted instrument gain times the
    /// differentiator's gain.
    pub loop_scale: f64,
    /// `γ0 = λmax(B0ᵀ D⁻¹ B0)`, the open loop's bound.
    pub open_loop_bound: f64,
    pub open_loop_norm: Norm,
    pub open_loop_reference: Option<f64>,
    pub designs: Vec<Design>,
}

/// The `[model]` section: where the design loop's damping comes from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The damping stage's fit (the default), or assumed Rayleigh
    /// coefficients or ratios, to design before any measurement.
    #[serde(default)]
    pub damping: ModalDamping,
    /// The instrument gain an assumed design takes, measured units per
    /// model unit (a sensor's stated calibration); without it the loop is
    /// in the model's own units. A fitted design takes the fit's gain.
    #[serde(default)]
    pub gain: Option<f64>,
}

impl ModelConfig {
    /// Checks the section's values on their own.
    pub fn validate(&self) -> Result<()> {
        self.damping.validate("model.damping")?;
        match self.gain {
            Some(_) if self.damping == ModalDamping::Fitted => Err(Error::invalid(
                "model.gain",
                "a gain with fitted damping",
                "no key: a fitted design takes the fit's instrument gain",
            )),
            Some(g) if !(g.is_finite() && g > 0.0) => {
                Err(Error::invalid("model.gain", g, "a positive gain"))
            }
            _ => Ok(()),
        }
    }
}

/// The loop every design is made on, in loop units, and the factor from
/// them to the measured units (`scale`: instrument gain × differentiator
/// gain; a gain in loop units is `scale` times the measured one, since the
/// loop is quadratic in its inputs).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DesignLoop {
    pub plant: ModalLoop,
    pub scale: f64,
    /// The damping fit's upper residual on the first pair's loop, in loop
    /// units (0 on assumed damping or when none is fitted): the constant
    /// beside the modal sum that stands in for the modes above the band.
    /// The designs leave it out (through an ideal differentiator it is a
    /// term `sR`, of infinite H∞ norm); the validation, which compares the
    /// fitted loop with the lab's, closes the loop with it.
    #[serde(default)]
    pub upper_residual: f64,
}

/// The design loop in loop units: `undamped` (the model's loop under
/// every pair, undamped modes) damped as `cfg` says, its inputs scaled by
/// `√(loop scale)` (the loop is quadratic in them). Fitted, the loop takes
/// the fit's frequencies and its instrument gain; assumed, the model's
/// frequencies and `model.gain` (1, the model's own units, by default).
pub fn design_loop(
    undamped: &ModalLoop,
    cfg: &ModelConfig,
    fit: Option<&Params>,
    chain: &SensorChain,
) -> Result<DesignLoop> {
    cfg.validate()?;
    let modes = cfg.damping.modes(
        "model.damping",
        &undamped.frequencies(),
        fit.map(|f| f as &dyn FittedModes),
    )?;
    if let Some((i, m)) = modes.iter().enumerate().find(|(_, m)| m.zeta <= 0.0) {
        return Err(Error::invalid(
            "model.damping",
            format!("ζ = {} on mode {}", m.zeta, i + 1),
            "every mode damped (ζ > 0): an undamped mode has no finite H∞ norm",
        ));
    }
    let gain = match (&cfg.damping, fit) {
        (ModalDamping::Fitted, Some(f)) => f.gain,
        _ => cfg.gain.unwrap_or(1.0),
    };
    let k = chain.differentiator.map_or(1.0, |d| d.gain_s);
    let scale = gain * k;
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::numerical(
            "the loop's units",
            format!("instrument gain {gain} × differentiator gain {k}: expected a positive scale"),
        ));
    }
    let plant = undamped.with_modes(modes)?.scaled(scale.sqrt())?;
    // The fit's residual is in the modal sum's units, which the loop
    // scales by `scale` as it does every mode's weight.
    let upper_residual = match (&cfg.damping, fit) {
        (ModalDamping::Fitted, Some(f)) => f.residual * scale,
        _ => 0.0,
    };
    Ok(DesignLoop {
        plant,
        scale,
        upper_residual,
    })
}

/// The paper's loop on a bare beam of `beam` with stated Rayleigh damping
/// and the first pair of `piezo`, in model units (every mode of the mesh):
/// the case Tables II and III time.
pub fn nominal_loop(
    beam: &crate::beam::fem::BeamConfig,
    piezo: &crate::beam::piezo::PiezoConfig,
    damping: &crate::dynamics::RayleighDamping,
) -> Result<ModalLoop> {
    damping.validate("damping")?;
    let model = crate::beam::fem::run(beam)?;
    let modes = crate::beam::modal::run(&model, &crate::beam::modal::ModalConfig::default())?;
    let beam = crate::beam::piezo::Beam {
        model: &model,
        modes: &modes,
        piezo,
        bonded: None,
    };
    let undamped = ModalLoop::collocated(&beam)?;
    let modes = undamped
        .frequencies()
        .iter()
        .map(|&w| crate::dynamics::Mode {
            omega: w,
            zeta: damping.ratio(w),
        })
        .collect();
    undamped.with_modes(modes)
}

impl GainsConfig {
    /// Checks every requested bound and reduction.
    pub fn validate(&self) -> Result<()> {
        requests(self).map(|_| ())
    }
}

/// Checks the config's lists before any work.
fn requests(cfg: &GainsConfig) -> Result<Vec<Request>> {
    if cfg.gammas.is_empty() && cfg.reductions.is_empty() {
        return Err(Error::invalid(
            "gains.gammas",
            "an empty list (and no gains.reductions)",
            "at least one closed-loop bound γ to design for",
        ));
    }
    for (i, &g) in cfg.gammas.iter().enumerate() {
        if !(g.is_finite() && g > 0.0) {
            return Err(Error::invalid(
                &format!("gains.gammas[{i}]"),
                g,
                "a bound γ > 0",
            ));
        }
    }
    for (i, &r) in cfg.reductions.iter().enumerate() {
        if !(r.is_finite() && r > 0.0 && r < 1.0) {
            return Err(Error::invalid(
                &format!("gains.reductions[{i}]"),
                r,
                "a fraction of the open-loop norm between 0 and 1 (0.2 for 20 %)",
            ));
        }
    }
    Ok(cfg
        .gammas
        .iter()
        .map(|&g| Request::Gamma(g))
        .chain(cfg.reductions.iter().map(|&r| Request::Reduction(r)))
        .collect())
}

/// The true norm of `l` under `gain` by the fast method, and by the
/// reference when `verify`; a disagreement beyond 1e-6 is an error.
fn certified_norm(l: &ModalLoop, gain: &Mat<f64>, verify: bool) -> Result<(Norm, Option<f64>)> {
    let fast = norm::fast_norm(l, gain.as_ref())?;
    if !verify {
        return Ok((fast, None));
    }
    let (a, b, c) = norm::first_order(l, gain.as_ref());
    let reference = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref())?;
    if (fast.value / reference.value - 1.0).abs() > 1e-6 {
        return Err(Error::numerical(
            "the H∞ norm",
            format!(
                "the fast method gives {} at {} rad/s, the reference {} at {} rad/s",
                fast.value, fast.peak_rad_s, reference.value, reference.peak_rad_s
            ),
        ));
    }
    Ok((fast, Some(reference.value)))
}

/// Runs the `gains` stage on the fitted loop.
pub fn design(l: ModalLoop, loop_scale: f64, cfg: &GainsConfig) -> Result<Gains> {
    let requests = requests(cfg)?;
    let verify = cfg.verify.unwrap_or(l.modes.len() <= 200);
    let p = l.pairs();
    let s = l.bound_matrix()?;
    let gamma0 = hinf_bound(s.as_ref())?;
    let (open, open_ref) = certified_norm(&l, &Mat::zeros(p, p), verify)?;
    // Each design is certified on its own: in parallel.
    let designs = requests
        .par_iter()
        .map(|&request| {
            let gamma = match request {
                Request::Gamma(g) => g,
                Request::Reduction(r) => (1.0 - r) * open.value,
            };
            let gain = modal_static_gain(&l, gamma)?;
            let feedback_needed = (0..p).any(|a| (0..p).any(|b| gain[(a, b)] != 0.0));
            let bound = modal_closed_loop_bound(&l, gain.as_ref())?;
            let (true_norm, reference_norm) = certified_norm(&l, &gain, verify)?;
            if true_norm.value > bound * (1.0 + 1e-9) {
                return Err(Error::numerical(
                    "the H∞ bound",
                    format!(
                        "the closed loop's true norm {} exceeds its bound {bound} for γ = {gamma}: \
                         the loop is not externally symmetric",
                        true_norm.value
                    ),
                ));
            }
            Ok(Design {
                request,
                gamma,
                gain,
                feedback_needed,
                bound,
                true_norm,
                reference_norm,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Gains {
        loop_: l,
        loop_scale,
        open_loop_bound: gamma0,
        open_loop_norm: open,
        open_loop_reference: open_ref,
        designs,
    })
}

/// One row per design, the columns users take elsewhere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct GainRow {
    pub gamma: f64,
    /// The gain for one pair; for several, the largest eigenvalue of `G`
    /// (the matrix is in `gains.json`).
    pub gain: f64,
    pub bound: f64,
    pub true_norm: f64,
    pub peak_rad_s: f64,
}

impl Gains {
    pub fn rows(&self) -> Vec<GainRow> {
        self.designs
            .iter()
            .map(|d| GainRow {
                gamma: d.gamma,
                gain: if d.gain.nrows() == 1 {
                    d.gain[(0, 0)]
                } else {
                    d.gain
                        .self_adjoint_eigenvalues(faer::Side::Lower)
                        .ok()
                        .and_then(|v| v.last().copied())
                        .unwrap_or(f64::NAN)
                },
                bound: d.bound,
                true_norm: d.true_norm.value,
                peak_rad_s: d.true_norm.peak_rad_s,
            })
            .collect()
    }

    /// `gains.csv`: `gamma,gain,bound,true_norm,peak_rad_s`.
    pub fn table(&self) -> Table {
        let rows = self.rows();
        let col = |f: fn(&GainRow) -> f64| Values::F64(rows.iter().map(f).collect());
        Table::new("gains")
            .with("gamma", None, col(|r| r.gamma))
            .with("gain", None, col(|r| r.gain))
            .with("bound", None, col(|r| r.bound))
            .with("true_norm", None, col(|r| r.true_norm))
            .with("peak_rad_s", Some("rad/s"), col(|r| r.peak_rad_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Mode;

    /// Issue 18: a design on assumed damping is the model's loop with the
    /// stated ratios and gain, and what cannot be designed on is refused
    /// by key.
    #[test]
    fn an_assumed_design_loop_is_the_model_damped_as_stated() {
        use crate::dynamics::RayleighDamping;
        let undamped = loop_()
            .with_modes(
                loop_()
                    .modes
                    .iter()
                    .map(|m| Mode { zeta: 0.0, ..*m })
                    .collect(),
            )
            .unwrap();
        let rayleigh = RayleighDamping {
            alpha1_per_s: 1.5,
            alpha2_s: 2e-6,
        };
        let cfg = ModelConfig {
            damping: ModalDamping::Rayleigh(rayleigh),
            gain: Some(4.0),
        };
        let chain = SensorChain::paper();
        let DesignLoop {
            plant: l, scale, ..
        } = design_loop(&undamped, &cfg, None, &chain).unwrap();
        assert_eq!(scale, 4.0 * 0.01);
        for (i, (m, u)) in l.modes.iter().zip(&undamped.modes).enumerate() {
            assert_eq!(m.omega, u.omega);
            crate::assert_close!(m.zeta, rayleigh.ratio(u.omega), rel = 4.0 * f64::EPSILON);
            let b = undamped.input[(i, 0)] * scale.sqrt();
            crate::assert_close!(l.input[(i, 0)], b, rel = 4.0 * f64::EPSILON);
        }
        let refused = |damping: ModalDamping, gain: Option<f64>| {
            let cfg = ModelConfig { damping, gain };
            design_loop(&undamped, &cfg, None, &chain)
                .unwrap_err()
                .to_string()
        };
        assert!(refused(ModalDamping::Undamped, None).contains("no finite H∞ norm"));
        assert!(
            refused(ModalDamping::Ratios(vec![0.01; 3]), None).contains("model.damping.ratios")
        );
        let mut ratios = vec![0.01; 9];
        ratios[4] = 0.0;
        assert!(refused(ModalDamping::Ratios(ratios), None).contains("on mode 5"));
        assert!(refused(ModalDamping::Fitted, None).contains("a damping fit"));
        assert!(refused(ModalDamping::Fitted, Some(2.0)).contains("model.gain"));
        assert!(refused(ModalDamping::Rayleigh(rayleigh), Some(-1.0)).contains("model.gain"));
    }

    fn loop_() -> ModalLoop {
        let modes = (1..=9)
            .map(|i| Mode {
                omega: 72.0 * (i * i) as f64,
                zeta: 0.01,
            })
            .collect();
        ModalLoop::new(
            modes,
            Mat::from_fn(9, 1, |i, _| 0.2 * (1.0 + i as f64).sqrt()),
        )
        .unwrap()
    }

    #[test]
    fn each_design_meets_its_bound_and_the_open_loop_needs_none_above_gamma0() {
        let g = design(
            loop_(),
            1.0,
            &GainsConfig {
                gammas: vec![1e6, 0.05, 0.005],
                reductions: vec![0.2],
                verify: Some(true),
            },
        )
        .unwrap();
        assert!(g.open_loop_norm.value <= g.open_loop_bound);
        let first = &g.designs[0];
        assert!(!first.feedback_needed && first.gain[(0, 0)] == 0.0);
        crate::assert_close!(first.bound, g.open_loop_bound, rel = 1e-12);
        for d in &g.designs[1..] {
            assert!(d.feedback_needed);
            crate::assert_close!(d.bound, d.gamma, rel = 1e-11);
            assert!(d.true_norm.value <= d.gamma);
            let r = d.reference_norm.unwrap();
            crate::assert_close!(d.true_norm.value, r, rel = 1e-6);
        }
        let twenty = g.designs.last().unwrap();
        crate::assert_close!(twenty.gamma / g.open_loop_norm.value, 0.8, abs = 1e-15);
        assert_eq!(g.table().height(), 4);
    }

    #[test]
    fn bad_lists_are_refused_by_key() {
        let e = |cfg: GainsConfig| design(loop_(), 1.0, &cfg).unwrap_err().to_string();
        assert!(
            e(GainsConfig {
                gammas: vec![],
                reductions: vec![],
                verify: None
            })
            .contains("gains.gammas")
        );
        assert!(
            e(GainsConfig {
                gammas: vec![1.0, -2.0],
                ..GainsConfig::default()
            })
            .contains("gains.gammas[1]")
        );
        assert!(
            e(GainsConfig {
                reductions: vec![1.5],
                ..GainsConfig::default()
            })
            .contains("gains.reductions[0]")
        );
    }
}
