//! The collocated loop in modal coordinates: the one type for it.
//!
//! Every stage that works on the piezo-to-piezo path uses this type: the
//! damping fit (on the undamped modes, supplying damping from its
//! parameters), the model stage's fitted loop, the static and dynamic
//! designs, the closed-loop and sensor-chain checks, and the virtual lab's
//! truth. All build it with [`ModalLoop::of_shapes`] (or rescale one built
//! so), so `B = XᵀB0` is computed in one place.
//!
//! The type is the modal state space `q̈ + D q̇ + K q = B u` with `M = I`,
//! `K = diag(ωᵢ²)` and `D = diag(2ζᵢωᵢ)`; the collocated loop reads
//! `y = Bᵀ q̇`. A point force at `x_a` is one more input column `φ(x_a)`
//! and a sensor at `x_s` one more output row, so point-force FRFs extend
//! this type with an output matrix rather than copying it.

use crate::beam::piezo::{self, Beam};
use crate::dynamics::Mode;
use crate::error::{Error, Result};
use crate::formats::hammer::Measures;
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};

/// A collocated velocity-output loop in modal coordinates: `M = I`,
/// `K = diag(ωᵢ²)`, `D = diag(2ζᵢωᵢ)`, inputs `B = Xᵀ B0` (a row per
/// mode, a column per pair), so that `T(s) = Σᵢ bᵢbᵢᵀ s/(s² + 2ζᵢωᵢs + ωᵢ²)`.
/// With every mode of the model kept, this is the model itself, and its
/// `B0ᵀ D⁻¹ B0` is exact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModalLoop {
    pub modes: Vec<Mode>,
    #[serde(with = "crate::output::serde_mat")]
    pub input: Mat<f64>,
}

impl ModalLoop {
    /// The collocated loop of [`Beam::flexible_modes`] under every pair,
    /// undamped (whoever uses it supplies the damping: the fit, the
    /// design's Rayleigh coefficients, the virtual lab's truth).
    pub fn collocated(beam: &Beam) -> Result<ModalLoop> {
        let (omega, shapes) = beam.flexible_modes();
        let b0 = piezo::forcing(beam.model, beam.piezo)?;
        ModalLoop::of_shapes(&omega, shapes.as_ref(), b0.as_ref(), |_| 0.0)
    }

    /// The damping fit's loop: [`ModalLoop::collocated`]'s flexible modes
    /// followed by the rigid-body modes the supports admit (ω = 0; the
    /// pairs, which act on curvature, do not move them), and every mode's
    /// mass-normalised shape as a column in the same order, for the point
    /// paths of hammer tests.
    pub fn for_fit(beam: &Beam) -> Result<(ModalLoop, Mat<f64>)> {
        let (omega, shapes) = beam.kept_modes(true);
        let b0 = piezo::forcing(beam.model, beam.piezo)?;
        let plant = ModalLoop::of_shapes(&omega, shapes.as_ref(), b0.as_ref(), |_| 0.0)?;
        Ok((plant, shapes))
    }

    /// The loop of mass-normalised shapes `X` (a column per mode, undamped
    /// frequencies `omega` in rad/s) under the pairs' forcing `B0` (a column
    /// per pair): inputs `B = XᵀB0`, mode `i` damped by `zeta(ωᵢ)`. The one
    /// constructor every collocated loop comes from.
    pub fn of_shapes(
        omega: &[f64],
        shapes: MatRef<'_, f64>,
        b0: MatRef<'_, f64>,
        zeta: impl Fn(f64) -> f64,
    ) -> Result<Self> {
        if shapes.ncols() != omega.len() || shapes.nrows() != b0.nrows() {
            return Err(Error::numerical(
                "the collocated loop",
                format!(
                    "{} frequencies, shapes of {}×{} and forcing of {}×{}",
                    omega.len(),
                    shapes.nrows(),
                    shapes.ncols(),
                    b0.nrows(),
                    b0.ncols()
                ),
            ));
        }
        let modes = omega
            .iter()
            .map(|&w| Mode {
                omega: w,
                zeta: zeta(w),
            })
            .collect();
        Self::new(modes, shapes.transpose() * b0)
    }

    /// The same inputs on other modes (the fit's frequencies and damping).
    pub fn with_modes(&self, modes: Vec<Mode>) -> Result<Self> {
        Self::new(modes, self.input.clone())
    }

    /// The loop with every input scaled by `factor` (the loop, quadratic in
    /// them, by `factor²`).
    pub fn scaled(&self, factor: f64) -> Result<Self> {
        let input = Mat::from_fn(self.input.nrows(), self.input.ncols(), |i, j| {
            factor * self.input[(i, j)]
        });
        Self::new(self.modes.clone(), input)
    }

    /// Each mode's undamped frequency, rad/s.
    pub fn frequencies(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.omega).collect()
    }

    /// `Σᵢ bᵢₐ bᵢᵦ/(s² + 2ζᵢωᵢs + ωᵢ²)`: the displacement-output loop from
    /// pair `b` to pair `a` (the velocity loop is `s` times it).
    pub fn receptance(&self, s: c64, a: usize, b: usize) -> c64 {
        self.modes
            .iter()
            .enumerate()
            .map(|(i, m)| m.receptance(s) * (self.input[(i, a)] * self.input[(i, b)]))
            .sum()
    }

    /// Checks sizes and values.
    pub fn new(modes: Vec<Mode>, input: Mat<f64>) -> Result<Self> {
        if input.nrows() != modes.len() || input.ncols() == 0 {
            return Err(Error::numerical(
                "the collocated loop",
                format!(
                    "{} modes against an input matrix of {}×{}",
                    modes.len(),
                    input.nrows(),
                    input.ncols()
                ),
            ));
        }
        // A rigid-body mode (a free end's) is ω = 0; it has no damping
        // ratio, and is taken undamped: its receptance is 1/s².
        let rigid = |m: &Mode| m.omega == 0.0 && m.zeta == 0.0;
        if let Some((i, m)) = modes.iter().enumerate().find(|(_, m)| {
            !(rigid(m)
                || m.omega.is_finite() && m.omega > 0.0 && m.zeta.is_finite() && m.zeta >= 0.0)
        }) {
            return Err(Error::numerical(
                "the collocated loop",
                format!(
                    "mode {} has ω = {} rad/s, ζ = {}: expected ω > 0 and ζ ≥ 0, \
                     or ω = ζ = 0 for a rigid-body mode",
                    i + 1,
                    m.omega,
                    m.zeta
                ),
            ));
        }
        if (0..input.nrows()).any(|i| (0..input.ncols()).any(|j| !input[(i, j)].is_finite())) {
            return Err(Error::numerical(
                "the collocated loop",
                "a modal input is not finite",
            ));
        }
        Ok(ModalLoop { modes, input })
    }

    pub fn pairs(&self) -> usize {
        self.input.ncols()
    }

    /// The open loop's gain: `pairs × pairs` zeros.
    pub fn no_gain(&self) -> Mat<f64> {
        Mat::zeros(self.pairs(), self.pairs())
    }

    /// The diagonals of `K = diag(ωᵢ²)` and `D = diag(2ζᵢωᵢ)` as columns
    /// (`M = I`), for export.
    pub fn diagonals(&self) -> (Mat<f64>, Mat<f64>) {
        let n = self.modes.len();
        let k = Mat::from_fn(n, 1, |i, _| self.modes[i].omega.powi(2));
        let d = Mat::from_fn(n, 1, |i, _| 2.0 * self.modes[i].zeta * self.modes[i].omega);
        (k, d)
    }

    /// The modal damping matrix `D = diag(2ζᵢωᵢ)`.
    pub fn damping(&self) -> Mat<f64> {
        let n = self.modes.len();
        Mat::from_fn(n, n, |i, j| {
            if i == j {
                2.0 * self.modes[i].zeta * self.modes[i].omega
            } else {
                0.0
            }
        })
    }

    /// `S = B0ᵀ D⁻¹ B0`; an error when a mode the pairs move has no
    /// damping (the undamped model has no bound: its norm is infinite).
    pub fn bound_matrix(&self) -> Result<Mat<f64>> {
        let p = self.pairs();
        let mut s = Mat::zeros(p, p);
        for (i, m) in self.modes.iter().enumerate() {
            let c = 2.0 * m.zeta * m.omega;
            let moved = (0..p).any(|a| self.input[(i, a)] != 0.0);
            if moved && c == 0.0 {
                return Err(Error::numerical(
                    "the H∞ bound",
                    format!(
                        "the damping matrix is singular: mode {} ({:.2} Hz) is undamped; \
                         the bound needs the damped model (fit damping or give ratios)",
                        i + 1,
                        m.omega / (2.0 * std::f64::consts::PI)
                    ),
                ));
            }
            if moved {
                for a in 0..p {
                    for b in 0..p {
                        s[(a, b)] += self.input[(i, a)] * self.input[(i, b)] / c;
                    }
                }
            }
        }
        Ok(s)
    }

    /// `T(jω)`, a pair-by-pair matrix.
    pub fn open_loop(&self, omega: f64) -> Mat<c64> {
        self.open_loop_at(c64::new(0.0, omega))
    }

    /// `T(s)` anywhere in the plane (an exponential window moves a
    /// measurement to `s = jω + 1/τ`).
    pub fn open_loop_at(&self, s: c64) -> Mat<c64> {
        let p = self.pairs();
        Mat::from_fn(p, p, |a, b| s * self.receptance(s, a, b))
    }

    /// The closed loop under `u = −G y + w`: `(I + T G)⁻¹ T` at `jω`, which
    /// is `B0ᵀ s (M s² + (D + B0 G B0ᵀ) s + K)⁻¹ B0` without an `n×n` solve.
    pub fn closed_loop(&self, gain: MatRef<'_, f64>, omega: f64) -> Mat<c64> {
        closed_by(&self.open_loop(omega), gain)
    }
}

/// What a point sensor reads of the beam's motion, and so which FRF a
/// hammer test at that point measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// A displacement probe: receptance, m/N.
    Displacement,
    /// A laser vibrometer: mobility, m/(s·N).
    Velocity,
    /// An accelerometer: accelerance, m/(s²·N).
    Acceleration,
}

impl Motion {
    /// The point motion a lab file's column measures; none for the pair's
    /// sensor.
    pub fn of(measures: Measures) -> Option<Motion> {
        match measures {
            Measures::Displacement => Some(Motion::Displacement),
            Measures::Velocity => Some(Motion::Velocity),
            Measures::Acceleration => Some(Motion::Acceleration),
            _ => None,
        }
    }

    /// What a point sensor reading `measures` reads, and where (`at_m`, or
    /// the tip of a beam `length_m` long): the path of a hammer FRF the
    /// damping fit can model. None for the pair's sensor.
    pub fn point_sensor(
        measures: Measures,
        at_m: Option<f64>,
        length_m: f64,
    ) -> Option<(Motion, f64)> {
        match measures {
            Measures::TipDisplacement => Some((Motion::Displacement, length_m)),
            Measures::TipVelocity => Some((Motion::Velocity, length_m)),
            m => Some((Motion::of(m)?, at_m?)),
        }
    }

    /// `k` of the `sᵏ` that turns a receptance into this motion's FRF.
    pub fn power(self) -> i32 {
        match self {
            Motion::Displacement => 0,
            Motion::Velocity => 1,
            Motion::Acceleration => 2,
        }
    }

    /// The FRF's name and unit.
    pub fn frf(self) -> (&'static str, &'static str) {
        match self {
            Motion::Displacement => ("receptance", "m/N"),
            Motion::Velocity => ("mobility", "m/(s·N)"),
            Motion::Acceleration => ("accelerance", "m/(s²·N)"),
        }
    }
}

/// A hammer test's path through the beam: a point force at `x_a` and a
/// point sensor at `x_s`, as the mass-normalised shapes' values there (a
/// value per mode of the loop). It is the loop's one more input column
/// and one more output row; the modes are the loop's own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointPath {
    /// `φᵢ(x_a)`.
    pub force: Vec<f64>,
    /// `φᵢ(x_s)`.
    pub sensor: Vec<f64>,
    pub motion: Motion,
}

impl ModalLoop {
    /// `H(s) = Σᵢ φᵢ(x_s)φᵢ(x_a)·sᵏ/(s² + 2ζᵢωᵢs + ωᵢ²)`: the point-force
    /// FRF of `path` on this loop's modes; an error when the path's values
    /// are not one per mode.
    pub fn point_frf(&self, path: &PointPath, s: c64) -> Result<c64> {
        let n = self.modes.len();
        if path.force.len() != n || path.sensor.len() != n {
            return Err(Error::numerical(
                "the point-force FRF",
                format!(
                    "{} modes against {} force and {} sensor values",
                    n,
                    path.force.len(),
                    path.sensor.len()
                ),
            ));
        }
        let receptance: c64 = self
            .modes
            .iter()
            .zip(path.force.iter().zip(&path.sensor))
            .map(|(m, (a, x))| m.receptance(s) * (a * x))
            .sum();
        Ok(receptance * s.powi(path.motion.power()))
    }
}

/// `(I + T G)⁻¹ T`: the `p×p` transfer `t` closed by the static gain `G`
/// (`u = −G y + w`), by a division for one pair.
pub fn closed_by(t: &Mat<c64>, gain: MatRef<'_, f64>) -> Mat<c64> {
    let p = t.nrows();
    if p == 1 {
        let g = gain[(0, 0)];
        return Mat::from_fn(1, 1, |_, _| t[(0, 0)] / (t[(0, 0)] * g + 1.0));
    }
    let g = Mat::from_fn(p, p, |a, b| c64::new(gain[(a, b)], 0.0));
    let mut lhs = t * &g;
    for a in 0..p {
        lhs[(a, a)] += 1.0;
    }
    lhs.partial_piv_lu().solve(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn receptance_peaks_at_resonance_with_one_over_2_zeta_omega_squared() {
        let modes = vec![Mode {
            omega: 100.0,
            zeta: 0.01,
        }];
        let l = ModalLoop::new(modes, Mat::from_fn(1, 2, |_, j| [2.0, 3.0][j])).unwrap();
        // At s = jω: 1/(2jζω²), times b₀·b₁ = 6.
        let r = l.receptance(c64::new(0.0, 100.0), 0, 1);
        let expected = c64::new(0.0, -6.0 / (2.0 * 0.01 * 1e4));
        assert!((r - expected).norm() <= 4.0 * f64::EPSILON * expected.norm());
        // The velocity loop is s times it, symmetric in the pairs.
        let t = l.open_loop(100.0);
        assert!((t[(1, 0)] - c64::new(0.0, 100.0) * expected).norm() <= 1e-13);
        assert_eq!(t[(0, 1)], t[(1, 0)]);
    }

    #[test]
    fn a_point_force_frf_is_the_modal_sum_times_s_to_the_motions_power() {
        // One flexible mode and one rigid-body mode: at s = jω the
        // receptance is φφ/(ω₁² − ω² + 2jζω₁ω) + φφ/(−ω²), and the
        // mobility and accelerance are jω and −ω² times it.
        let modes = vec![
            Mode {
                omega: 0.0,
                zeta: 0.0,
            },
            Mode {
                omega: 100.0,
                zeta: 0.02,
            },
        ];
        let l = ModalLoop::new(modes, Mat::from_fn(2, 1, |i, _| i as f64)).unwrap();
        let path = |motion| PointPath {
            force: vec![0.5, 2.0],
            sensor: vec![0.5, -1.5],
            motion,
        };
        let w = 80.0;
        let s = c64::new(0.0, w);
        let receptance = c64::new(1e4 - w * w, 2.0 * 0.02 * 100.0 * w).inv() * -3.0
            + c64::new(-1.0 / (w * w), 0.0) * 0.25;
        for (motion, factor) in [
            (Motion::Displacement, c64::new(1.0, 0.0)),
            (Motion::Velocity, s),
            (Motion::Acceleration, s * s),
        ] {
            let h = l.point_frf(&path(motion), s).unwrap();
            let want = receptance * factor;
            crate::assert_close!((h - want).norm(), 0.0, eps_n = 8, scale = want.norm());
        }
        let short = PointPath {
            force: vec![1.0],
            ..path(Motion::Velocity)
        };
        assert!(l.point_frf(&short, s).is_err());
        // A rigid-body mode must be undamped: ω = 0 with a ratio is refused.
        let damped_rigid = vec![Mode {
            omega: 0.0,
            zeta: 0.1,
        }];
        assert!(ModalLoop::new(damped_rigid, Mat::zeros(1, 1)).is_err());
    }

    #[test]
    fn of_shapes_is_xt_b0_and_refuses_mismatched_sizes() {
        let x = Mat::from_fn(3, 2, |q, i| (q + 2 * i) as f64 + 0.5);
        let b0 = Mat::from_fn(3, 1, |q, _| 1.0 - q as f64);
        let l = ModalLoop::of_shapes(&[10.0, 20.0], x.as_ref(), b0.as_ref(), |w| 1.0 / w).unwrap();
        for i in 0..2 {
            let b: f64 = (0..3).map(|q| x[(q, i)] * b0[(q, 0)]).sum();
            crate::assert_close!(l.input[(i, 0)], b, abs = 4.0 * f64::EPSILON * b.abs());
        }
        assert_eq!(l.modes[1].zeta, 0.05);
        assert_eq!(l.frequencies(), vec![10.0, 20.0]);
        let wrong = Mat::<f64>::zeros(4, 1);
        assert!(ModalLoop::of_shapes(&[10.0, 20.0], x.as_ref(), wrong.as_ref(), |_| 0.0).is_err());
        let scaled = l.scaled(3.0).unwrap();
        assert_eq!(scaled.input[(1, 0)], 3.0 * l.input[(1, 0)]);
    }
}
