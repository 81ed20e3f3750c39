//! Stage `correlation`: the modes identified from hammer FRFs without a
//! model (stage `modal_id`) against the model's, as test–analysis
//! correlation does it. Each identified mode is paired with a model mode:
//! among those within 25 % of it in fitted frequency, the one whose shape
//! over the roving points it matches best by the modal assurance
//! criterion (Allemang & Brown, 1982),
//!
//! ```text
//! MAC(ψ, φ) = |ψᴴφ|² / ((ψᴴψ)(φᵀφ)),
//! ```
//!
//! with `ψ` the identified modal constants over the points (one response
//! channel: `ψₚ ∝ φ(x_p)φ(x_s)`, the sensor's factor common to all) and `φ`
//! the model's mass-normalised shape at the points. Beside each pair: the
//! model's frequency as it stands (Galerkin), the damping fit's frequency
//! (moved by its stiffness factor) and its Rayleigh ratio. With one point
//! there is no shape to compare, and pairs are by frequency alone.

use crate::beam::piezo::Beam;
use crate::dynamics::{FittedModes, ModalLoop};
use crate::error::{Error, Result};
use crate::fitting::assignment;
use crate::fitting::damping::Params;
use crate::fitting::identification::measured::IdentificationSummary;
use crate::output::figure::MatrixChart;
use crate::output::table::{Table, Values};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// A pair whose MAC is below this is reported: the shapes disagree.
pub const MAC_AGREES: f64 = 0.9;

/// One identified mode and the model mode it pairs with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ModePair {
    /// The identified mode (1-based), its frequency and damping ratio.
    pub identified: usize,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    /// The model mode (1-based), none when none is within 25 % in fitted
    /// frequency.
    pub model_mode: Option<usize>,
    /// Their shapes' MAC over the points (none with one point).
    pub mac: Option<f64>,
    /// The model mode's frequency as the Galerkin model has it.
    pub model_hz: Option<f64>,
    /// Its frequency and Rayleigh ratio as the damping fit has them.
    pub fitted_hz: Option<f64>,
    pub fitted_zeta: Option<f64>,
}

/// What the stage finds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Correlation {
    pub points: Vec<String>,
    /// The model modes compared (1-based): every flexible mode up to 25 %
    /// above the identification's band.
    pub model_modes: Vec<usize>,
    /// MAC of each identified mode (rows) against each model mode compared
    /// (columns); empty with one point.
    pub mac: Vec<Vec<f64>>,
    pub pairs: Vec<ModePair>,
}

/// The model's side: every flexible mode's frequency, as the Galerkin
/// model and (with a damping fit) as the fit has it with its ratio, and
/// its shape at the points.
struct ModelModes {
    model_hz: Vec<f64>,
    fitted_hz: Option<Vec<f64>>,
    fitted_zeta: Option<Vec<f64>>,
    /// Per mode, its values at the points.
    shapes: Vec<Vec<f64>>,
}

impl ModelModes {
    /// The frequencies modes are paired by: the fit's, else the model's.
    fn pairing_hz(&self) -> &[f64] {
        self.fitted_hz.as_deref().unwrap_or(&self.model_hz)
    }
}

fn model_modes(beam: &Beam, fit: Option<&Params>, positions_m: &[f64]) -> Result<ModelModes> {
    let (plant, shapes) = ModalLoop::for_fit(beam)?;
    let model = beam.model;
    // The fit's own modes (the same model, pairs and order, so its
    // stiffness factors index them alike); the rigid ones follow.
    let flexible = plant.modes.iter().take_while(|m| m.omega > 0.0).count();
    let omega: Vec<f64> = plant.modes[..flexible].iter().map(|m| m.omega).collect();
    let fitted = fit.map(|f| f.fitted_modes(&omega));
    let at: Vec<Vec<f64>> = positions_m
        .iter()
        .map(|&x| model.field_at(shapes.as_ref(), x))
        .collect();
    Ok(ModelModes {
        model_hz: omega.iter().map(|w| w / TAU).collect(),
        fitted_hz: fitted
            .as_ref()
            .map(|f| f.iter().map(|m| m.omega / TAU).collect()),
        fitted_zeta: fitted.as_ref().map(|f| f.iter().map(|m| m.zeta).collect()),
        shapes: (0..flexible)
            .map(|i| at.iter().map(|row| row[i]).collect())
            .collect(),
    })
}

/// `|ψᴴφ|²/((ψᴴψ)(φᵀφ))`; 0 when either shape is zero at every point.
pub fn mac(psi: &[faer::c64], phi: &[f64]) -> f64 {
    let cross: faer::c64 = psi.iter().zip(phi).map(|(p, f)| p.conj() * *f).sum();
    let (pp, ff): (f64, f64) = (
        psi.iter().map(|p| p.norm_sqr()).sum(),
        phi.iter().map(|f| f * f).sum(),
    );
    if pp == 0.0 || ff == 0.0 {
        0.0
    } else {
        cross.norm_sqr() / (pp * ff)
    }
}

/// The identified modes of `id` against the modes of `beam` as the damping
/// fit's parameters `fit` have them, or as the model has them where
/// nothing was fitted (an analyzer's modal test on its own).
pub fn correlate(
    id: &IdentificationSummary,
    beam: &Beam,
    fit: Option<&Params>,
) -> Result<Correlation> {
    if id.positions_m.len() != id.points.len() {
        return Err(Error::numerical(
            "correlation",
            format!(
                "{} points with {} positions",
                id.points.len(),
                id.positions_m.len()
            ),
        ));
    }
    let m = model_modes(beam, fit, &id.positions_m)?;
    let top = assignment::REACH * id.band_hz[1];
    let pairing_hz = m.pairing_hz();
    let compared: Vec<usize> = (0..pairing_hz.len())
        .filter(|&i| pairing_hz[i] <= top)
        .collect();
    let shaped = id.points.len() >= 2;
    let macs: Vec<Vec<f64>> = id
        .modes
        .iter()
        .map(|row| {
            let psi = row.found.constants();
            compared.iter().map(|&i| mac(&psi, &m.shapes[i])).collect()
        })
        .collect();
    let pairs = id
        .modes
        .iter()
        .zip(&macs)
        .map(|(row, row_macs)| {
            let near = |&(_, &i): &(usize, &usize)| {
                (pairing_hz[i] / row.found.frequency_hz).ln().abs() <= assignment::REACH.ln()
            };
            let distance = |i: usize| (pairing_hz[i] / row.found.frequency_hz).ln().abs();
            // Best shape among the near ones; by frequency with one point.
            let best = compared.iter().enumerate().filter(near).max_by(|a, b| {
                if shaped {
                    row_macs[a.0].total_cmp(&row_macs[b.0])
                } else {
                    distance(*b.1).total_cmp(&distance(*a.1))
                }
            });
            ModePair {
                identified: row.mode,
                frequency_hz: row.found.frequency_hz,
                damping_ratio: row.found.damping_ratio,
                model_mode: best.map(|(_, &i)| i + 1),
                mac: best.filter(|_| shaped).map(|(j, _)| row_macs[j]),
                model_hz: best.map(|(_, &i)| m.model_hz[i]),
                fitted_hz: best.and_then(|(_, &i)| Some(m.fitted_hz.as_ref()?[i])),
                fitted_zeta: best.and_then(|(_, &i)| Some(m.fitted_zeta.as_ref()?[i])),
            }
        })
        .collect();
    Ok(Correlation {
        points: id.points.clone(),
        model_modes: compared.iter().map(|i| i + 1).collect(),
        mac: if shaped { macs } else { Vec::new() },
        pairs,
    })
}

impl Correlation {
    /// What a user must hear: identified modes no model mode explains, and
    /// pairs whose shapes disagree.
    pub fn warnings(&self) -> Vec<String> {
        self.pairs
            .iter()
            .filter_map(|p| match (p.model_mode, p.mac) {
                (None, _) => Some(format!(
                    "the identified mode at {:.4} Hz has no model mode within 25 % of it in \
                     frequency (modal.modes, or a mode the model does not have)",
                    p.frequency_hz
                )),
                (Some(i), Some(mac)) if mac < MAC_AGREES => Some(format!(
                    "the identified mode at {:.4} Hz and model mode {i} ({:.4} Hz {}) \
                     are paired, but their shapes over the points disagree (MAC {mac:.3} < \
                     {MAC_AGREES}): a point's position, the model or the identification is off",
                    p.frequency_hz,
                    p.fitted_hz.or(p.model_hz).unwrap_or(0.0),
                    if p.fitted_hz.is_some() {
                        "fitted"
                    } else {
                        "in the model"
                    },
                )),
                _ => None,
            })
            .collect()
    }

    /// The pairs as a table.
    pub fn pairs_table(&self) -> Table {
        let opt = |f: &dyn Fn(&ModePair) -> Option<f64>| {
            Values::OptF64(self.pairs.iter().map(f).collect())
        };
        Table::new("mode_pairs")
            .with(
                "identified",
                None,
                Values::F64(self.pairs.iter().map(|p| p.identified as f64).collect()),
            )
            .with(
                "frequency_hz",
                Some("Hz"),
                Values::F64(self.pairs.iter().map(|p| p.frequency_hz).collect()),
            )
            .with(
                "damping_ratio",
                None,
                Values::F64(self.pairs.iter().map(|p| p.damping_ratio).collect()),
            )
            .with("model_mode", None, opt(&|p| p.model_mode.map(|i| i as f64)))
            .with("mac", None, opt(&|p| p.mac))
            .with("model_hz", Some("Hz"), opt(&|p| p.model_hz))
            .with("fitted_hz", Some("Hz"), opt(&|p| p.fitted_hz))
            .with("fitted_zeta", None, opt(&|p| p.fitted_zeta))
    }

    /// The MAC matrix as a figure, when there are shapes to compare.
    pub fn mac_chart(&self) -> Option<MatrixChart> {
        (!self.mac.is_empty()).then(|| MatrixChart {
            title: format!("MAC over {} points", self.points.len()),
            x_label: "model mode".into(),
            y_label: "identified mode".into(),
            columns: self.model_modes.iter().map(|m| m.to_string()).collect(),
            rows: (1..=self.mac.len()).map(|i| i.to_string()).collect(),
            values: self.mac.clone(),
        })
    }

    /// The MAC matrix as a table: a row per identified mode, a column per
    /// model mode compared.
    pub fn mac_table(&self) -> Table {
        let mut t = Table::new("mac").with(
            "identified",
            None,
            Values::F64((1..=self.mac.len()).map(|i| i as f64).collect()),
        );
        for (j, mode) in self.model_modes.iter().enumerate() {
            t = t.with(
                &format!("model_{mode}"),
                None,
                Values::F64(self.mac.iter().map(|row| row[j]).collect()),
            );
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::fem::{self, BeamConfig, FemModel};
    use crate::beam::modal::ModalAnalysis;
    use crate::beam::modal::{self, ModalConfig};
    use crate::beam::piezo::{BondedModes, PiezoConfig};
    use crate::dynamics::RayleighDamping;
    use crate::fitting::identification::IdentifiedMode;
    use crate::fitting::identification::measured::ModeRow;
    use faer::c64;

    #[test]
    fn mac_is_one_for_proportional_shapes_and_a_squared_cosine_otherwise() {
        let phi = [0.3, -1.2, 0.8];
        let scaled: Vec<c64> = phi.iter().map(|&f| c64::new(0.4, -2.5) * f).collect();
        crate::assert_close!(mac(&scaled, &phi), 1.0, abs = 4.0 * f64::EPSILON);
        let real = |v: &[f64]| v.iter().map(|&x| c64::new(x, 0.0)).collect::<Vec<_>>();
        assert_eq!(mac(&real(&[1.0, 0.0]), &[0.0, 2.0]), 0.0);
        // cos² of 45°.
        crate::assert_close!(
            mac(&real(&[1.0, 0.0]), &[1.0, 1.0]),
            0.5,
            abs = 4.0 * f64::EPSILON
        );
        assert_eq!(mac(&real(&[0.0, 0.0]), &[1.0, 1.0]), 0.0);
    }

    struct Rig {
        model: FemModel,
        modes: ModalAnalysis,
        piezo: PiezoConfig,
        bonded: BondedModes,
    }

    impl Rig {
        fn beam(&self) -> Beam<'_> {
            Beam {
                model: &self.model,
                modes: &self.modes,
                piezo: &self.piezo,
                bonded: Some(&self.bonded),
            }
        }
    }

    fn rig() -> Rig {
        let model = fem::run(&BeamConfig::paper(20)).unwrap();
        let modes = modal::run(&model, &ModalConfig::default()).unwrap();
        let piezo = PiezoConfig::pzt5a_at_root();
        let bonded = BondedModes::of(&model, modes.eigenvalues.len(), &piezo).unwrap();
        Rig {
            model,
            modes,
            piezo,
            bonded,
        }
    }

    fn params() -> Params {
        Params {
            rayleigh: RayleighDamping {
                alpha1_per_s: 1.5,
                alpha2_s: 2e-6,
            },
            gain: 1.0,
            point_gain: Some(1.0),
            stiffness_scale: 1.02,
            mode_scales: Vec::new(),
            residual: 0.0,
        }
    }

    /// What identification would find of the model's own modes `chosen`
    /// (0-based) at `points`: their fitted frequencies 0.5 % off, and
    /// constants `c·φ(x_p)φ(x_s)` with an arbitrary complex `c`.
    fn identified(r: &Rig, chosen: &[usize], points: &[f64]) -> IdentificationSummary {
        let beam = r.beam();
        let m = model_modes(&beam, Some(&params()), points).unwrap();
        let sensor = model_modes(&beam, Some(&params()), &[0.30]).unwrap();
        let modes = chosen
            .iter()
            .enumerate()
            .map(|(j, &i)| {
                let c = c64::new(1.0 + j as f64, -0.7) * sensor.shapes[i][0];
                let constants: Vec<c64> = m.shapes[i].iter().map(|&f| c * f).collect();
                ModeRow {
                    mode: j + 1,
                    found: IdentifiedMode {
                        frequency_hz: 1.005 * m.pairing_hz()[i],
                        damping_ratio: m.fitted_zeta.as_ref().unwrap()[i],
                        constants_re: constants.iter().map(|z| z.re).collect(),
                        constants_im: constants.iter().map(|z| z.im).collect(),
                    },
                }
            })
            .collect();
        IdentificationSummary {
            points: (1..=points.len()).map(|k| format!("p{k}")).collect(),
            roving: crate::fitting::identification::measured::Roving::Hammer,
            positions_m: points.to_vec(),
            channels: 1,
            band_hz: [5.0, 600.0],
            max_order: 40,
            window_decay_per_s: 0.0,
            modes,
            at_band_edges: Vec::new(),
            unexplained_peaks: Vec::new(),
            synthesis_error: Vec::new(),
        }
    }

    fn correlated(r: &Rig, id: &IdentificationSummary) -> Correlation {
        correlate(id, &r.beam(), Some(&params())).unwrap()
    }

    #[test]
    fn the_models_own_modes_pair_with_themselves_at_a_mac_of_one() {
        // Modes 1, 3 and 4 (mode 2 missed, as on a node of the sensor):
        // each pairs with itself, the MAC 1 to rounding, and nothing warns.
        let r = rig();
        let points = [0.08, 0.16, 0.24, 0.32];
        let c = correlated(&r, &identified(&r, &[0, 2, 3], &points));
        let paired: Vec<Option<usize>> = c.pairs.iter().map(|p| p.model_mode).collect();
        assert_eq!(paired, [Some(1), Some(3), Some(4)]);
        for p in &c.pairs {
            crate::assert_close!(p.mac.unwrap(), 1.0, abs = 64.0 * f64::EPSILON, "{p:?}");
        }
        assert_eq!(c.mac.len(), 3);
        assert_eq!(c.mac[0].len(), c.model_modes.len());
        assert!(c.warnings().is_empty(), "{:?}", c.warnings());
        assert!(c.mac_chart().is_some());
    }

    #[test]
    fn one_point_pairs_by_frequency_and_a_stray_mode_is_named() {
        let r = rig();
        let mut id = identified(&r, &[0, 1], &[0.32]);
        // A mode no model mode is near: 3.3 times the first.
        let mut stray = id.modes[0].clone();
        stray.found.frequency_hz *= 3.3;
        id.modes.insert(1, stray);
        let c = correlated(&r, &id);
        let paired: Vec<Option<usize>> = c.pairs.iter().map(|p| p.model_mode).collect();
        assert_eq!(paired, [Some(1), None, Some(2)]);
        assert!(c.pairs.iter().all(|p| p.mac.is_none()) && c.mac.is_empty());
        assert!(c.mac_chart().is_none());
        let w = c.warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("no model mode within 25 %"), "{w:?}");
    }

    #[test]
    fn a_shape_measured_at_the_wrong_points_is_flagged() {
        // The identified shapes of modes 2–4 as seen at other points than
        // the summary says: paired by frequency still, the MAC says no.
        let r = rig();
        let mut id = identified(&r, &[1, 2, 3], &[0.05, 0.11, 0.20, 0.27]);
        id.positions_m = vec![0.08, 0.16, 0.24, 0.32];
        let c = correlated(&r, &id);
        let w = c.warnings();
        assert!(
            w.iter()
                .any(|m| m.contains("shapes over the points disagree")),
            "{:?} {w:?}",
            c.pairs
        );
    }
}
