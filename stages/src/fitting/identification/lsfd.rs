//! Least-squares frequency-domain estimation of modal constants (LSFD):
//! with the poles fixed, every FRF is linear in its residues and residual
//! terms,
//!
//! `H(σ) = σᵏ [Σᵢ (Rᵢ/(σ − λᵢ) + Rᵢ*/(σ − λᵢ*)) + L/σ² + U]`,
//!
//! `σ = jω + 1/τ` for a record under an exponential window of time
//! constant `τ` (the estimate is `H` there, see [`crate::hammer`]) and `jω`
//! without one, `k` the FRF's power of `s` (0 receptance, 1 mobility, 2
//! accelerance). `L` (lower residual, the modes below the band and any
//! rigid-body motion) and `U` (upper residual, the modes above it) are
//! real. For a mode with real shape, `Aᵢ = Rᵢ(λᵢ − λᵢ*) = φᵢ(x_o)φᵢ(x_j)`:
//! the mass-normalised modal constant of `φ(x_s)φ(x_a)/(s² + 2ζωs + ω²)`.
//!
//! The design matrix depends on the poles and lines only, so it is
//! factored once (QR of its real and imaginary rows, columns scaled to
//! unit norm) and every FRF is one more right-hand side.

use super::plscf::FrfMatrix;
use crate::error::{Error, Result};
use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, c64};

/// Modal constants and residuals of every FRF.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalFit {
    /// The poles, window removed.
    pub poles: Vec<c64>,
    pub power: i32,
    pub outputs: usize,
    pub inputs: usize,
    /// `Rᵢ` of FRF `(o, j)` at `[(o·inputs + j)·modes + i]`.
    pub residues: Vec<c64>,
    /// `L` and `U` of FRF `(o, j)` at `[o·inputs + j]`.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

/// Fits the residues of `frfs` at `poles` (upper half plane, window
/// removed); `shift_per_s` is the window's `1/τ` (0 without one).
pub fn fit(frfs: &FrfMatrix, poles: &[c64], power: i32, shift_per_s: f64) -> Result<ModalFit> {
    frfs.validate()?;
    let (lines, m) = (frfs.freq_hz.len(), poles.len());
    let unknowns = 2 * m + 2;
    if 2 * lines < unknowns {
        return Err(Error::numerical(
            "modal constants",
            format!("{lines} lines for {m} modes and two residuals"),
        ));
    }
    let sigma = |k: usize| c64::new(shift_per_s, 2.0 * std::f64::consts::PI * frfs.freq_hz[k]);
    // Column c of the complex design matrix at line k.
    let basis = |k: usize, c: usize| -> c64 {
        let s = sigma(k);
        let sk = s.powi(power);
        let term = if c < 2 * m {
            let l = poles[c / 2];
            let (a, b) = ((s - l).inv(), (s - l.conj()).inv());
            if c.is_multiple_of(2) {
                a + b
            } else {
                (a - b) * c64::new(0.0, 1.0)
            }
        } else if c == 2 * m {
            (s * s).inv()
        } else {
            c64::new(1.0, 0.0)
        };
        sk * term
    };
    let design = Mat::from_fn(2 * lines, unknowns, |r, c| {
        let z = basis(r / 2, c);
        if r.is_multiple_of(2) { z.re } else { z.im }
    });
    let scale: Vec<f64> = (0..unknowns).map(|c| design.col(c).norm_l2()).collect();
    if let Some(c) = scale.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(Error::numerical(
            "modal constants",
            format!("basis column {c} is {} on these lines", scale[c]),
        ));
    }
    let scaled = Mat::from_fn(2 * lines, unknowns, |r, c| design[(r, c)] / scale[c]);
    let rhs_count = frfs.outputs * frfs.inputs;
    let rhs = Mat::from_fn(2 * lines, rhs_count, |r, q| {
        let (o, j) = (q / frfs.inputs, q % frfs.inputs);
        let h = frfs.at(r / 2, o, j);
        if r.is_multiple_of(2) { h.re } else { h.im }
    });
    let x = scaled.qr().solve_lstsq(&rhs);
    let mut out = ModalFit {
        poles: poles.to_vec(),
        power,
        outputs: frfs.outputs,
        inputs: frfs.inputs,
        residues: Vec::with_capacity(rhs_count * m),
        lower: Vec::with_capacity(rhs_count),
        upper: Vec::with_capacity(rhs_count),
    };
    for q in 0..rhs_count {
        let v = |c: usize| x[(c, q)] / scale[c];
        out.residues
            .extend((0..m).map(|i| c64::new(v(2 * i), v(2 * i + 1))));
        out.lower.push(v(2 * m));
        out.upper.push(v(2 * m + 1));
    }
    Ok(out)
}

impl ModalFit {
    /// `Rᵢ` of FRF `(o, j)`.
    pub fn residue(&self, o: usize, j: usize, i: usize) -> c64 {
        self.residues[(o * self.inputs + j) * self.poles.len() + i]
    }

    /// `Aᵢ = Rᵢ(λᵢ − λᵢ*)`: `φᵢ(x_o)φᵢ(x_j)` for a real mode.
    pub fn modal_constant(&self, o: usize, j: usize, i: usize) -> c64 {
        self.residue(o, j, i) * c64::new(0.0, 2.0 * self.poles[i].im)
    }

    /// The fitted FRF `(o, j)` at `f_hz`, under the window `shift_per_s`.
    pub fn synthesise(&self, o: usize, j: usize, f_hz: f64, shift_per_s: f64) -> c64 {
        let s = c64::new(shift_per_s, 2.0 * std::f64::consts::PI * f_hz);
        let q = o * self.inputs + j;
        let modal: c64 = (0..self.poles.len())
            .map(|i| {
                let (l, r) = (self.poles[i], self.residue(o, j, i));
                r / (s - l) + r.conj() / (s - l.conj())
            })
            .sum();
        s.powi(self.power) * (modal + (s * s).inv() * self.lower[q] + self.upper[q])
    }
}
