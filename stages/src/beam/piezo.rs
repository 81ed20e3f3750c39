//! Collocated piezoceramic patch pairs: their forcing vector `B0` (paper
//! §4.1, eq. 4.2) and the mass and stiffness they add to the beam.
//!
//! A pair is two identical patches bonded on opposite faces over
//! `[r1, r2]`: one drives, the other senses. A voltage `V` on the actuator
//! bends the beam with a moment `C_a·V` over the patch, `C_a = ½·E_a·d31·w·
//! (t_a + t_b)`, and the Galerkin projection of `C_a V χ''(x)` onto a shape
//! `ψ` is `C_a V [ψ'(r2) − ψ'(r1)]`. The sensor's output is the same
//! functional of the deflection, so output and input matrices are transposes
//! of each other, which is what makes the loop symmetric (§8.1).

use crate::beam::banded::SymBanded;
use crate::beam::fem::{self, FemModel};
use crate::beam::modal;
use crate::error::{Error, Result, plausible};
use serde::{Deserialize, Serialize};

/// One pair's place on the beam.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchPair {
    /// Where the patch begins, m from the root (`r1`).
    pub start_m: f64,
    /// Its length along the beam, m (`r2 − r1`).
    pub length_m: f64,
}

/// The `[piezo]` section: the patch material and the pairs bonded on the beam.
/// Every key left out takes its value from [`PiezoConfig::pzt5a_at_root`],
/// key by key, so `[[piezo.pairs]]` alone moves the pair and keeps PZT-5A.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default = "PiezoConfig::pzt5a_at_root")]
pub struct PiezoConfig {
    /// Young's modulus of the ceramic `E_a`, Pa.
    pub youngs_modulus_pa: f64,
    /// Magnitude of the strain constant `d31` (the paper's `d13`), m/V.
    pub d31_m_per_v: f64,
    /// Patch width `w`, m.
    pub width_m: f64,
    /// Thickness of one patch `t_a`, m.
    pub thickness_m: f64,
    /// Density of the ceramic, kg/m³.
    pub density_kg_m3: f64,
    /// The pairs, in the order of the inputs and outputs.
    pub pairs: Vec<PatchPair>,
}

/// The most patch pairs a config may list.
pub const MAX_PAIRS: usize = 8;

impl PiezoConfig {
    /// PZT-5A patches of a size commonly bonded on such beams (46 mm long,
    /// 31.8 mm wide, 0.127 mm thick): the paper gives no patch data, so
    /// these are the project's stated defaults, with the pair at the root
    /// that §4.2 chose.
    pub fn pzt5a_at_root() -> Self {
        PiezoConfig {
            youngs_modulus_pa: 6.6e10,
            d31_m_per_v: 1.9e-10,
            width_m: 0.0318,
            thickness_m: 1.27e-4,
            density_kg_m3: 7800.0,
            pairs: vec![PatchPair {
                start_m: 0.0,
                length_m: 0.046,
            }],
        }
    }

    /// Checks every parameter against the beam it is bonded to.
    ///
    /// At most [`MAX_PAIRS`] pairs: the certificates' interval bounds loosen
    /// with the loop's size, and past a few pairs a design's certified norm
    /// costs seconds to minutes instead of milliseconds.
    pub fn validate(&self, beam_length_m: f64) -> Result<()> {
        // From PVDF films (E ≈ 2 GPa, d31 ≈ 2e-11 m/V) to single-crystal
        // PMN-PT (d31 ≈ 1e-9 m/V), with room on either side.
        for (key, v, lo, hi, unit) in [
            (
                "piezo.youngs_modulus_pa",
                self.youngs_modulus_pa,
                1e8,
                1e12,
                "Pa",
            ),
            ("piezo.d31_m_per_v", self.d31_m_per_v, 1e-13, 1e-8, "m/V"),
            ("piezo.width_m", self.width_m, 1e-5, 10.0, "m"),
            ("piezo.thickness_m", self.thickness_m, 1e-6, 0.1, "m"),
            (
                "piezo.density_kg_m3",
                self.density_kg_m3,
                1.0,
                25e3,
                "kg/m³",
            ),
        ] {
            plausible(key, v, lo, hi, unit)?;
        }
        if self.pairs.is_empty() || self.pairs.len() > MAX_PAIRS {
            return Err(Error::invalid(
                "piezo.pairs",
                format!("{} pairs", self.pairs.len()),
                format!(
                    "1 to {MAX_PAIRS} patch pairs (each design, norm and margin works on a \
                     pairs × pairs loop at every frequency; a bench has a few)"
                ),
            ));
        }
        for (i, p) in self.pairs.iter().enumerate() {
            let end = p.start_m + p.length_m;
            if !(p.start_m.is_finite() && p.start_m >= 0.0) {
                return Err(Error::invalid(
                    &format!("piezo.pairs[{i}].start_m"),
                    p.start_m,
                    "a position on the beam, ≥ 0 m",
                ));
            }
            if !(p.length_m.is_finite() && p.length_m > 0.0 && end <= beam_length_m * (1.0 + 1e-12))
            {
                return Err(Error::invalid(
                    &format!("piezo.pairs[{i}].length_m"),
                    p.length_m,
                    format!(
                        "a positive length that keeps the patch on the {beam_length_m} m beam \
                         (it starts at {} m)",
                        p.start_m
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The actuator constant `C_a = ½·E_a·d31·w·(t_a + t_b)`, N·m/V, on a beam
    /// of thickness `t_b`.
    pub fn moment_per_volt(&self, beam_thickness_m: f64) -> f64 {
        0.5 * self.youngs_modulus_pa
            * self.d31_m_per_v
            * self.width_m
            * (self.thickness_m + beam_thickness_m)
    }

    /// Mass per length a pair adds (both patches), kg/m.
    pub fn added_mass_per_length(&self) -> f64 {
        2.0 * self.density_kg_m3 * self.width_m * self.thickness_m
    }

    /// Bending stiffness a pair adds about the beam's mid-plane (both
    /// patches, perfectly bonded), N·m²: `E_a·w·⅔·[(t_b/2 + t_a)³ − (t_b/2)³]`.
    pub fn added_bending_stiffness(&self, beam_thickness_m: f64) -> f64 {
        let c = beam_thickness_m / 2.0;
        self.youngs_modulus_pa
            * self.width_m
            * (2.0 / 3.0)
            * ((c + self.thickness_m).powi(3) - c.powi(3))
    }
}

/// The forcing matrix `B0` over the model's degrees of freedom: one column
/// per pair, `B0[q, p] = C_a [ψ_q'(r2) − ψ_q'(r1)]` (N per volt per unit of
/// `q`).
pub fn forcing(model: &FemModel, piezo: &PiezoConfig) -> Result<faer::Mat<f64>> {
    piezo.validate(model.beam.config.length_m)?;
    let ca = piezo.moment_per_volt(model.beam.config.thickness_m);
    let mut b0 = faer::Mat::zeros(model.dofs(), piezo.pairs.len());
    for (p, pair) in piezo.pairs.iter().enumerate() {
        let r1 = model.dof_values(pair.start_m);
        let r2 = model.dof_values(pair.start_m + pair.length_m);
        for q in 0..model.dofs() {
            b0[(q, p)] = ca * (r2[q].slope - r1[q].slope);
        }
    }
    Ok(b0)
}

/// The mass and stiffness the bonded pairs add, over the model's degrees
/// of freedom: what a model that ignores them (the paper's) leaves out.
pub fn added_mass_and_stiffness(
    model: &FemModel,
    piezo: &PiezoConfig,
) -> Result<(SymBanded, SymBanded)> {
    piezo.validate(model.beam.config.length_m)?;
    let n = model.basis.len();
    let (mut mass, mut stiff) = (SymBanded::zeros(n, 3), SymBanded::zeros(n, 3));
    let (rho_a, ei) = (
        piezo.added_mass_per_length(),
        piezo.added_bending_stiffness(model.beam.config.thickness_m),
    );
    for pair in &piezo.pairs {
        let (m, k) = fem::span_integrals(&model.basis, pair.start_m, pair.start_m + pair.length_m);
        for i in 0..n {
            for j in i.saturating_sub(3)..=i {
                mass.add(i, j, rho_a * m.get(i, j));
                stiff.add(i, j, ei * k.get(i, j));
            }
        }
    }
    Ok((
        model.transform.reduce(&mass),
        model.transform.reduce(&stiff),
    ))
}

/// The `count` lowest modes of the beam with its bonded pairs,
/// `(K + ΔK, M + ΔM)`: ascending `ω²` and mass-normalised shapes, by the
/// same solver choice as the modal stage's `auto` ([`modal::lowest_modes`]):
/// only the modes kept are computed, and the lowest keep their digits on
/// any mesh.
pub fn bonded_modes(
    model: &FemModel,
    piezo: &PiezoConfig,
    count: usize,
) -> Result<(Vec<f64>, faer::Mat<f64>)> {
    let (dm, dk) = added_mass_and_stiffness(model, piezo)?;
    let kd = model.mass.kd().max(dm.kd());
    let sum = |a: &SymBanded, b: &SymBanded| {
        let mut out = SymBanded::zeros(a.n(), kd);
        for i in 0..a.n() {
            for j in i.saturating_sub(kd)..=i {
                out.add(i, j, a.get(i, j) + b.get(i, j));
            }
        }
        out
    };
    let (m, k) = (sum(&model.mass, &dm), sum(&model.stiffness, &dk));
    let count = count.clamp(1, k.n());
    let singular = model.rigid_body_modes() > 0;
    let (pairs, _, _) = modal::lowest_modes(&k, &m, count, singular, modal::Solver::Auto)?;
    Ok((pairs.eigenvalues, pairs.vectors))
}

/// The modes of the beam carrying its pairs ([`bonded_modes`]), as many
/// as the modal stage kept: the `bonded` stage's value, computed once for
/// every stage that builds on them (`damping.patches_in_model`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BondedModes {
    /// `ω²` in rad²/s², ascending.
    pub eigenvalues: Vec<f64>,
    /// Mass-normalised shapes over the model's degrees of freedom (columns).
    #[serde(with = "crate::output::serde_mat")]
    pub shapes: faer::Mat<f64>,
}

/// What the `bonded` stage reports: whether the loops are built on the
/// bonded beam, and its natural frequencies when they are.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct BondedSummary {
    pub bonded: bool,
    /// Ascending, rigid-body modes at 0; empty without the pairs in the
    /// model.
    pub freq_hz: Vec<f64>,
}

impl BondedSummary {
    /// The summary of the stage's value.
    pub fn of(bonded: Option<&BondedModes>) -> Self {
        let hz = |w2: &f64| w2.max(0.0).sqrt() / std::f64::consts::TAU;
        BondedSummary {
            bonded: bonded.is_some(),
            freq_hz: bonded.map_or_else(Vec::new, |b| b.eigenvalues.iter().map(hz).collect()),
        }
    }
}

impl BondedModes {
    /// The `bonded` stage: the bonded beam's modes when the pairs are in
    /// the model (`damping.patches_in_model`), else none (the bare beam's
    /// are the ones to use).
    pub fn when(
        patches_in_model: bool,
        model: &FemModel,
        count: usize,
        piezo: &PiezoConfig,
    ) -> Result<Option<Self>> {
        patches_in_model
            .then(|| Self::of(model, count, piezo))
            .transpose()
    }

    /// The bonded beam's `count` lowest modes: as many as the modal stage
    /// keeps ([`modal::kept`]).
    pub fn of(model: &FemModel, count: usize, piezo: &PiezoConfig) -> Result<Self> {
        let (eigenvalues, shapes) = bonded_modes(model, piezo, count)?;
        Ok(BondedModes {
            eigenvalues,
            shapes,
        })
    }
}

/// The beam the loops and hammer paths are built on: its model and modes,
/// the pairs, and the bonded beam's modes when those are the ones to use
/// (`damping.patches_in_model`, as the damping fit's are); without, the
/// bare beam's modes (the paper's model).
pub struct Beam<'a> {
    pub model: &'a FemModel,
    pub modes: &'a modal::ModalAnalysis,
    pub piezo: &'a PiezoConfig,
    pub bonded: Option<&'a BondedModes>,
}

impl<'a> Beam<'a> {
    pub fn new(
        model: &'a FemModel,
        modes: &'a modal::ModalAnalysis,
        piezo: &'a PiezoConfig,
        bonded: Option<&'a BondedModes>,
    ) -> Self {
        Beam {
            model,
            modes,
            piezo,
            bonded,
        }
    }

    /// The flexible modes a loop or a hammer test is simulated on, as
    /// many as the modal stage kept (`modal.modes`), so a user who
    /// truncates the model truncates every loop built on it. Rigid-body
    /// modes are left out; returns `ωᵢ` (rad/s) and the mass-normalised
    /// shapes as columns.
    pub fn flexible_modes(&self) -> (Vec<f64>, faer::Mat<f64>) {
        self.kept_modes(false)
    }

    /// [`Beam::flexible_modes`], followed with `rigid` by the rigid-body
    /// modes the supports admit, at ω = 0 exactly.
    pub fn kept_modes(&self, rigid: bool) -> (Vec<f64>, faer::Mat<f64>) {
        let (omega2, shapes) = match self.bonded {
            Some(b) => (&b.eigenvalues, &b.shapes),
            None => (&self.modes.eigenvalues, &self.modes.shapes),
        };
        let rigid_modes = self.model.rigid_body_modes();
        let kept = self.modes.eigenvalues.len().min(omega2.len());
        let mut chosen: Vec<usize> = (rigid_modes..kept).filter(|&i| omega2[i] > 0.0).collect();
        let flexible = chosen.len();
        if rigid {
            chosen.extend(0..rigid_modes.min(kept));
        }
        let columns =
            faer::Mat::from_fn(shapes.nrows(), chosen.len(), |q, j| shapes[(q, chosen[j])]);
        let omega = (0..chosen.len())
            .map(|j| {
                if j < flexible {
                    omega2[chosen[j]].sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        (omega, columns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::fem::BeamConfig;

    fn model(elements: usize) -> FemModel {
        fem::run(&BeamConfig::paper(elements)).unwrap()
    }

    #[test]
    fn forcing_is_the_slope_difference_across_the_patch() {
        // For any displacement q, B0ᵀq = C_a [w'(r2) − w'(r1)] of the field w.
        let m = model(20);
        let mut piezo = PiezoConfig::pzt5a_at_root();
        piezo.pairs.push(PatchPair {
            start_m: 0.1074,
            length_m: 0.046,
        });
        let b0 = forcing(&m, &piezo).unwrap();
        let q: Vec<f64> = (0..m.dofs())
            .map(|i| ((i * 7 % 5) as f64 - 2.0) * 1e-3)
            .collect();
        let ca = piezo.moment_per_volt(m.beam.config.thickness_m);
        for (p, pair) in piezo.pairs.iter().enumerate() {
            let lhs: f64 = (0..m.dofs()).map(|i| b0[(i, p)] * q[i]).sum();
            let rhs = ca
                * (m.deflection(&q, pair.start_m + pair.length_m).slope
                    - m.deflection(&q, pair.start_m).slope);
            crate::assert_close!(
                lhs,
                rhs,
                abs = 1e-13 * rhs.abs().max(1e-12),
                "{lhs} vs {rhs}"
            );
        }
        // A clamped root has no slope: the root pair sees only r2.
        for v in m.dof_values(0.0) {
            crate::assert_close!(v.slope, 0.0, abs = 1e-12);
        }
    }

    #[test]
    fn added_matrices_integrate_the_patch_section_exactly() {
        // Over the whole beam the added matrices are the beam's own, scaled
        // by the ratio of section properties.
        let m = model(12);
        let mut piezo = PiezoConfig::pzt5a_at_root();
        piezo.pairs[0].length_m = m.beam.config.length_m;
        let (dm, dk) = added_mass_and_stiffness(&m, &piezo).unwrap();
        let t = m.beam.config.thickness_m;
        let (rm, rk) = (
            piezo.added_mass_per_length() / m.beam.mass_per_length,
            piezo.added_bending_stiffness(t) / m.beam.bending_stiffness,
        );
        for i in 0..m.dofs() {
            for j in 0..=i {
                let (em, ek) = (rm * m.mass.get(i, j), rk * m.stiffness.get(i, j));
                crate::assert_close!(dm.get(i, j), em, abs = 1e-12 * m.mass.get(i, i).abs());
                crate::assert_close!(
                    dk.get(i, j),
                    ek,
                    abs = 1e-11 * rk * m.stiffness.get(i, i).abs()
                );
            }
        }
        // Two halves of a patch add up to the whole, wherever the cut falls
        // within an element.
        let whole = PiezoConfig {
            pairs: vec![PatchPair {
                start_m: 0.013,
                length_m: 0.05,
            }],
            ..PiezoConfig::pzt5a_at_root()
        };
        let halves = PiezoConfig {
            pairs: vec![
                PatchPair {
                    start_m: 0.013,
                    length_m: 0.0217,
                },
                PatchPair {
                    start_m: 0.0347,
                    length_m: 0.0283,
                },
            ],
            ..whole.clone()
        };
        let (m1, k1) = added_mass_and_stiffness(&m, &whole).unwrap();
        let (m2, k2) = added_mass_and_stiffness(&m, &halves).unwrap();
        for i in 0..m.dofs() {
            for j in i.saturating_sub(3)..=i {
                crate::assert_close!(m1.get(i, j), m2.get(i, j), abs = 1e-12 * m1.get(i, i).abs());
                crate::assert_close!(k1.get(i, j), k2.get(i, j), abs = 1e-12 * k1.get(i, i).abs());
            }
        }
    }

    #[test]
    fn a_beam_builds_its_loops_on_the_bonded_modes_when_it_has_them() {
        let m = model(20);
        let p = PiezoConfig::pzt5a_at_root();
        let modes = modal::run(&m, &modal::ModalConfig::default()).unwrap();
        let bonded = BondedModes::of(&m, modes.eigenvalues.len(), &p).unwrap();
        assert_eq!(bonded.eigenvalues.len(), modes.eigenvalues.len());
        let on = |bonded| Beam {
            model: &m,
            modes: &modes,
            piezo: &p,
            bonded,
        };
        let (bare, with) = (on(None), on(Some(&bonded)));
        let (w_bare, _) = bare.flexible_modes();
        let (w_with, shapes) = with.flexible_modes();
        for (i, w) in w_with.iter().enumerate() {
            assert_eq!(*w, bonded.eigenvalues[i].sqrt());
            assert_eq!(shapes.col(i), bonded.shapes.col(i));
            assert_eq!(w_bare[i], modes.omega[i]);
        }
        // The pairs stiffen the root more than they load it.
        assert!(w_with[0] > w_bare[0]);
        let l = crate::dynamics::ModalLoop::collocated(&with).unwrap();
        assert_eq!(l.frequencies(), w_with);
    }

    #[test]
    fn bonded_modes_solve_their_pencil_and_stiffen_the_root() {
        let m = model(120);
        let p = PiezoConfig::pzt5a_at_root();
        let (w2, x) = bonded_modes(&m, &p, usize::MAX).unwrap();
        let (dm, dk) = added_mass_and_stiffness(&m, &p).unwrap();
        let (mm, kk) = (
            m.mass.to_dense() + dm.to_dense(),
            m.stiffness.to_dense() + dk.to_dense(),
        );
        // All modes are wanted: dense, the lowest recomputed by the banded
        // solver as `auto` does for the modal stage.
        let polished = (0..w2.len())
            .take_while(|&i| f64::EPSILON * w2[w2.len() - 1] > 1e-10 * w2[i])
            .count();
        assert!(polished > 0);
        for i in [0, 1, 4, 11, 12, 30] {
            let v = x.col(i);
            let r = &kk * v - (&mm * v) * w2[i];
            // Backward error: the residual against ‖K‖‖x‖, the size of its
            // own rounding (‖Kx‖ would be far smaller for a low mode). The
            // banded modes stop at the subspace iteration's acceptance
            // level; the dense ones are at rounding, near 1e-15.
            let scale = kk.norm_l2() * v.norm_l2();
            let tolerance = if i < polished {
                crate::beam::subspace::STALL_TOLERANCE
            } else {
                1e-13
            };
            assert!(
                r.norm_l2() <= tolerance * scale,
                "mode {i}: {}",
                r.norm_l2() / scale
            );
            let mass = (v.transpose() * (&mm * v)).abs();
            crate::assert_close!(mass, 1.0, abs = 1e-10, "mode {i} mass-normalised: {mass}");
        }
        // A stiff, heavy patch at the clamped root raises the first mode.
        let bare = modal::run(&m, &modal::ModalConfig::default()).unwrap();
        assert!(w2[0].sqrt() > bare.omega[0]);
    }

    #[test]
    fn more_pairs_than_a_design_can_afford_are_refused_by_key() {
        let mut cfg = PiezoConfig::pzt5a_at_root();
        let pair = cfg.pairs[0].clone();
        cfg.pairs = vec![pair; MAX_PAIRS + 1];
        let e = cfg.validate(0.33).unwrap_err().to_string();
        assert!(
            e.contains("piezo.pairs") && e.contains("1 to 8 patch pairs"),
            "{e}"
        );
        cfg.pairs.clear();
        assert!(cfg.validate(0.33).is_err());
    }

    #[test]
    fn bad_patches_are_refused_by_key() {
        let m = model(10);
        let mut p = PiezoConfig::pzt5a_at_root();
        p.pairs[0].length_m = 0.4;
        let e = forcing(&m, &p).unwrap_err().to_string();
        assert!(e.contains("piezo.pairs[0].length_m"), "{e}");
        let mut p = PiezoConfig::pzt5a_at_root();
        p.d31_m_per_v = f64::NAN;
        assert!(
            forcing(&m, &p)
                .unwrap_err()
                .to_string()
                .contains("piezo.d31_m_per_v")
        );
        p = PiezoConfig::pzt5a_at_root();
        p.pairs.clear();
        assert!(
            forcing(&m, &p)
                .unwrap_err()
                .to_string()
                .contains("piezo.pairs")
        );
    }
}
