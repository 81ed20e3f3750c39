//! The damping stage on a beam: the fit on the study's modes, the same fit
//! on a mesh four times as fine (the mesh's share of the error), and what
//! the stage reports of it (summary and warnings). The analyzer's FRFs are
//! the loop's; each hammer FRF to a point sensor gets its path from the
//! mode shapes of the mesh it is fitted on.

use crate::beam::fem::{self, FemModel};
use crate::beam::modal;
use crate::beam::piezo::{Beam, BondedModes};
use crate::dynamics::{ModalLoop, Motion, PointPath, SensorChain};
use crate::error::Result;
use crate::fitting::damping::{
    self, DampingConfig, DampingFit, Matching, Measured, MeshCheck, Path, Peak,
};
use crate::formats::response::FrequencyResponse;
use crate::hammer::HammerFrf;
use crate::output::figure::LineChart;
use crate::output::names;
use serde::Serialize;

/// The most modes the mesh check solves for: beyond, it would cost more
/// than the study.
pub const MESH_CHECK_MODES: usize = 500;

/// The fit of the analyzer's `responses` and the `hammer` FRFs on the
/// modes of `beam`, with its mesh check; None when there is nothing to
/// fit and `damping.measurements` names nothing.
pub fn fit(
    beam: &Beam,
    rig: &Rig,
    responses: &[FrequencyResponse],
    hammer: &[HammerFrf],
) -> Result<Option<DampingFit>> {
    if rig.cfg.measurements.is_empty() && !anything_to_fit(beam.model, responses, hammer) {
        return Ok(None);
    }
    let data = Data { responses, hammer };
    // The check is independent of the study's fit: both at once.
    let (fit, check) = rayon::join(
        || fit_on(beam, rig, &data),
        || finer_mesh_fit(beam, rig, &data),
    );
    let mut fit = fit?;
    fit.mesh_check = check?;
    Ok(Some(fit))
}

/// Whether the lab's data offer the fit anything: an analyzer open loop
/// or a hammer FRF to a point sensor. Without, and without
/// `damping.measurements`, there is nothing to fit, which is no error:
/// the loop can still be designed on assumed damping (`model.damping`).
fn anything_to_fit(
    model: &FemModel,
    responses: &[FrequencyResponse],
    hammer: &[HammerFrf],
) -> bool {
    let length = model.beam.config.length_m;
    let open_loop = |r: &FrequencyResponse| r.role == crate::formats::response::Role::OpenLoop;
    responses.iter().any(open_loop)
        || hammer
            .iter()
            .any(|h| Motion::point_sensor(h.measures, h.at_m, length).is_some())
}

/// What the fit needs besides the beam and the measurements.
pub struct Rig<'a> {
    pub chain: &'a SensorChain,
    pub cfg: &'a DampingConfig,
}

/// The measurements offered to the fit.
struct Data<'a> {
    responses: &'a [FrequencyResponse],
    hammer: &'a [HammerFrf],
}

/// The fit on the modes of `beam`.
fn fit_on(beam: &Beam, rig: &Rig, data: &Data) -> Result<DampingFit> {
    let (plant, shapes) = ModalLoop::for_fit(beam)?;
    let measured = measurements(beam.model, shapes.as_ref(), data);
    damping::fit(&plant, rig.chain, &measured, rig.cfg)
}

/// Every measurement the fit may use: each analyzer FRF through the loop,
/// each hammer FRF to a point sensor along its path on `shapes` (the fit
/// loop's modes, in its order). Hammer FRFs to the pair's sensor are not a
/// path the fit models and are left out.
fn measurements<'a>(
    model: &FemModel,
    shapes: faer::MatRef<'_, f64>,
    data: &Data<'a>,
) -> Vec<Measured<'a>> {
    let length = model.beam.config.length_m;
    let points = data.hammer.iter().filter_map(|h| {
        let (motion, at_m) = Motion::point_sensor(h.measures, h.at_m, length)?;
        let path = PointPath {
            force: model.field_at(shapes, h.impact_m),
            sensor: model.field_at(shapes, at_m),
            motion,
        };
        Some(Measured {
            response: &h.response,
            path: Path::Point(path),
        })
    });
    data.responses
        .iter()
        .map(Measured::through_loop)
        .chain(points)
        .collect()
}

/// The same fit on a mesh four times as fine (at most the finest accepted),
/// keeping all modes if the study does (else as many): the cubic splines'
/// h⁴ convergence leaves it 1/256 of the study's discretisation error, so
/// what differs is the mesh's share. None when the study's mesh is the
/// finest already or the check would keep more than [`MESH_CHECK_MODES`].
fn finer_mesh_fit(beam: &Beam, rig: &Rig, data: &Data) -> Result<Option<MeshCheck>> {
    let (model, modes) = (beam.model, beam.modes);
    let elements = (4 * model.beam.config.elements).min(fem::MAX_ELEMENTS);
    let config = fem::BeamConfig {
        elements,
        ..model.beam.config.clone()
    };
    let fine = fem::run(&config)?;
    // As the study: all modes if it kept all, else as many.
    let kept = if modes.len() == model.dofs() {
        fine.dofs()
    } else {
        modes.len()
    };
    if elements == model.beam.config.elements || kept > MESH_CHECK_MODES {
        return Ok(None);
    }
    let keep = modal::ModalConfig {
        modes: Some(kept),
        ..modal::ModalConfig::default()
    };
    let fine_modes = modal::run(&fine, &keep)?;
    // The study's kind of modes: bonded when its are.
    let bonded = BondedModes::when(
        beam.bonded.is_some(),
        &fine,
        fine_modes.eigenvalues.len(),
        beam.piezo,
    )?;
    let fine_beam = Beam::new(&fine, &fine_modes, beam.piezo, bonded.as_ref());
    let fit = fit_on(&fine_beam, rig, data)?;
    Ok(Some(MeshCheck::of(&fit, elements)))
}

/// One mode's fitted stiffness factor (its frequency is `√factor` times
/// the model's) and its standard uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ModeStiffness {
    /// The model's mode, from 1.
    pub mode: usize,
    pub factor: f64,
    pub sigma: f64,
}

/// The fit's estimate as the summary publishes it: the parameter vector
/// (logarithms, and `R/R₀`) at the optimum with its covariance
/// `s²(JᵀJ)⁻¹`, from which the `uncertainty` stage draws its loops.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct EstimateSummary<'a> {
    /// What each entry is.
    pub parameters: &'a [String],
    pub values: &'a [f64],
    /// Symmetric, row by row.
    pub covariance: &'a [Vec<f64>],
}

/// Headline numbers of the damping fit, for users and the report.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct FitSummary<'a> {
    pub alpha1_per_s: f64,
    pub alpha1_sigma: f64,
    pub alpha2_s: f64,
    pub alpha2_sigma: f64,
    /// The loop gain (1, not fitted, when no loop FRF is: `gain_sigma` 0).
    pub gain: f64,
    pub gain_sigma: f64,
    /// The hammer gain, when hammer FRFs are fitted: their level over the
    /// model's point FRFs (sensor calibration and the model's mass).
    pub hammer_gain: Option<f64>,
    pub hammer_gain_sigma: Option<f64>,
    pub stiffness_scale: f64,
    pub stiffness_scale_sigma: f64,
    /// Each fitted mode's own stiffness factor with its standard
    /// uncertainty (`damping.frequencies = "per_mode"`; the other modes
    /// take their geometric mean): every σ the Monte Carlo draws.
    pub mode_stiffness: Vec<ModeStiffness>,
    /// The upper residual, relative to the model's static compliance (0
    /// when `damping.upper_residual` is off).
    pub upper_residual: f64,
    pub upper_residual_sigma: f64,
    /// The estimate the σ's above summarise, with their correlations.
    pub estimate: EstimateSummary<'a>,
    pub rms_db: f64,
    pub rms_db_band: f64,
    /// The band's RMS error with the upper residual set to zero at the
    /// fitted parameters (null when none is fitted): what it absorbs.
    pub rms_db_band_modes_only: Option<f64>,
    pub bins: usize,
    pub iterations: u64,
    pub converged: bool,
    pub files: &'a [String],
    pub peaks: &'a [Peak],
    pub matching: &'a Matching,
    pub mesh_check: Option<&'a MeshCheck>,
}

impl DampingFit {
    /// The stage's summary.
    pub fn summary(&self) -> FitSummary<'_> {
        let (p, s) = (&self.params, &self.sigma);
        let (residual, residual_sigma) = self.relative_residual();
        FitSummary {
            alpha1_per_s: p.rayleigh.alpha1_per_s,
            alpha1_sigma: s.rayleigh.alpha1_per_s,
            alpha2_s: p.rayleigh.alpha2_s,
            alpha2_sigma: s.rayleigh.alpha2_s,
            gain: p.gain,
            gain_sigma: s.gain,
            hammer_gain: p.point_gain,
            hammer_gain_sigma: s.point_gain,
            stiffness_scale: p.stiffness_scale,
            stiffness_scale_sigma: s.stiffness_scale,
            mode_stiffness: p
                .mode_scales
                .iter()
                .zip(&s.mode_scales)
                .map(|(&(mode, factor), &(_, sigma))| ModeStiffness {
                    mode: mode + 1,
                    factor,
                    sigma,
                })
                .collect(),
            upper_residual: residual,
            upper_residual_sigma: residual_sigma,
            estimate: EstimateSummary {
                parameters: &self.estimate.parameters,
                values: &self.estimate.values,
                covariance: &self.estimate.covariance,
            },
            rms_db: self.rms_db,
            rms_db_band: self.rms_db_band,
            rms_db_band_modes_only: self.rms_db_band_modes_only,
            bins: self.bins,
            iterations: self.iterations,
            converged: self.converged,
            files: &self.files,
            peaks: &self.peaks,
            matching: &self.matching,
            mesh_check: self.mesh_check.as_ref(),
        }
    }

    /// The stage's figures by published name: the fit over each
    /// measurement, and the damping ratios.
    pub fn figures(&self) -> Vec<(String, Vec<LineChart>)> {
        vec![
            (
                names::FIT_MAGNITUDE.to_owned(),
                damping::magnitude_charts(self),
            ),
            (
                names::DAMPING_RATIOS.to_owned(),
                vec![damping::ratio_chart(self)],
            ),
        ]
    }

    /// What a user must hear about the fit: that it stopped unconverged
    /// (and why), and every peak no model mode explains.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if !self.converged {
            out.push(self.unconverged_warning());
        }
        if !self.matching.passed_over.is_empty() {
            let modes: Vec<String> = self
                .matching
                .passed_over
                .iter()
                .map(|m| m.to_string())
                .collect();
            out.push(format!(
                "model modes {} lie in {}'s band at the fit's frequencies and should show, but no \
                 peak was matched to them: the peaks may sit on the wrong modes, or the beam \
                 config does not describe the rig (compare the correlation stage's MAC, or pin \
                 damping.peak_modes)",
                modes.join(", "),
                self.files[0],
            ));
        }
        if self.params.point_gain.is_some() && self.sigma.gain == 0.0 {
            out.push(
                "no loop FRF is fitted (only hammer FRFs): the loop's gain is the model's \
                 own coupling (1), not a measured one, and the designs downstream are in \
                 the model's units; add an analyzer's open-loop FRF to damping.measurements"
                    .to_owned(),
            );
        }
        let hz = |m: Option<&crate::dynamics::Mode>| {
            m.map_or(0.0, |m| m.omega) * self.params.stiffness_scale.sqrt() / std::f64::consts::TAU
        };
        let (lowest, highest) = (hz(self.plant.modes.first()), hz(self.plant.modes.last()));
        for p in self.peaks.iter().filter(|p| p.mode.is_none()) {
            // The end of the model's range the peak is beyond.
            let (end, at) = if p.freq_hz < lowest {
                ("lowest", lowest)
            } else {
                ("highest", highest)
            };
            out.push(format!(
                "the peak at {:.4} Hz in {} has no model mode within 25 % of it \
                 (the {end} of the {} modes kept is at {at:.4} Hz; modal.modes, \
                 damping.band_hz): it is not fitted to a mode",
                p.freq_hz,
                p.file,
                self.plant.modes.len(),
            ));
        }
        out
    }

    fn unconverged_warning(&self) -> String {
        let undetermined = self.undetermined();
        let why = if undetermined.is_empty() {
            "every parameter is determined by the data, so the cap stopped it: \
             raise damping.max_iterations"
                .to_owned()
        } else {
            let named: Vec<String> = undetermined
                .iter()
                .map(|(name, r)| format!("{name} (±{:.0} %)", 100.0 * r))
                .collect();
            format!(
                "the peaks do not determine {}: widen damping.band_hz, fit another \
                 measurement, or fix the frequencies (damping.frequencies)",
                named.join(", ")
            )
        };
        let (p, s) = (&self.params, &self.sigma);
        format!(
            "the damping fit did not converge in {} iteration{} (damping.max_iterations; \
             RMS {:.2} dB on {} bins; α1 = {:.4e} ± {:.1e} 1/s, α2 = {:.4e} ± {:.1e} s): \
             its damping is the last iterate's, not an optimum; {why}",
            self.iterations,
            if self.iterations == 1 { "" } else { "s" },
            self.rms_db,
            self.bins,
            p.rayleigh.alpha1_per_s,
            s.rayleigh.alpha1_per_s,
            p.rayleigh.alpha2_s,
            s.rayleigh.alpha2_s,
        )
    }
}
