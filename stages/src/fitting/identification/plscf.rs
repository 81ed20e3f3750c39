//! The polyreference least-squares complex-frequency estimator (pLSCF,
//! "PolyMAX": Peeters, Van der Auweraer, Guillaume & Leuridan, *Shock
//! and Vibration* 11, 2004; Guillaume et al., IMAC 2003).
//!
//! Each output's row of FRFs is modelled as a right matrix fraction
//! `Hₒ(ω) = Bₒ(z) A(z)⁻¹` in `z = e^{jωΔt}`, `Δt = 1/(2 f_max)`, with
//! matrix polynomials `A(z) = Σᵣ zʳ αᵣ` (`αᵣ`: inputs × inputs) and
//! `Bₒ(z) = Σᵣ zʳ βₒᵣ`, real coefficients. The linearised error
//! `Bₒ − Hₒ A` is least squares in the coefficients; eliminating each
//! output's `βₒ` leaves the reduced normal equations
//! `M = Σₒ (Tₒ − Sₒᵀ Rₒ⁻¹ Sₒ)` in the denominator alone, solved with
//! `α_n = I`. Because the basis is `zʳ` on the unit circle, every block of
//! `R`, `S`, `T` depends only on `s − r`: one pass over the lines computes
//! the sums for every order at once, and each order is then a few small
//! dense solves.
//!
//! The poles are the eigenvalues `zᵢ` of the block companion matrix of
//! `A`, `λᵢ = ln(zᵢ)/Δt`; the eigenvector's first block is the
//! participation vector `vᵢ`, and `Bₒ(zᵢ)vᵢ` over the outputs is the mode
//! shape up to a factor common to all outputs, which is all the
//! stabilisation diagram's MAC needs.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, c64};

/// FRFs on one set of lines: `values[(k·outputs + o)·inputs + j]` is
/// `H_oj` at line `k`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrfMatrix {
    pub freq_hz: Vec<f64>,
    pub outputs: usize,
    pub inputs: usize,
    pub values: Vec<c64>,
}

impl FrfMatrix {
    pub fn at(&self, line: usize, output: usize, input: usize) -> c64 {
        self.values[(line * self.outputs + output) * self.inputs + input]
    }

    /// Checks that the sizes agree and every value is finite.
    pub fn validate(&self) -> Result<()> {
        let lines = self.freq_hz.len();
        if self.outputs == 0
            || self.inputs == 0
            || self.values.len() != lines * self.outputs * self.inputs
        {
            return Err(Error::numerical(
                "modal identification",
                format!(
                    "{} values for {lines} lines, {} outputs and {} inputs",
                    self.values.len(),
                    self.outputs,
                    self.inputs
                ),
            ));
        }
        if let Some(k) = (0..lines).find(|&k| {
            !self.freq_hz[k].is_finite()
                || (0..self.outputs * self.inputs).any(|i| {
                    let v = self.values[k * self.outputs * self.inputs + i];
                    !(v.re.is_finite() && v.im.is_finite())
                })
        }) {
            return Err(Error::numerical(
                "modal identification",
                format!(
                    "line {k} ({} Hz) holds a value that is not finite",
                    self.freq_hz[k]
                ),
            ));
        }
        Ok(())
    }
}

/// One pole of one model order.
#[derive(Debug, Clone, PartialEq)]
pub struct Pole {
    /// `λ`, rad/s, in the upper half plane.
    pub lambda: c64,
    /// `Bₒ(z)v` over the outputs: the mode shape up to a common factor.
    pub shape: Vec<c64>,
    /// The participation vector `v` over the inputs.
    pub participation: Vec<c64>,
}

impl Pole {
    /// `|λ|/2π`, Hz.
    pub fn frequency_hz(&self) -> f64 {
        self.lambda.norm() / (2.0 * std::f64::consts::PI)
    }

    /// `−Re λ/|λ|`.
    pub fn damping_ratio(&self) -> f64 {
        -self.lambda.re / self.lambda.norm()
    }
}

/// The lag sums every order's normal equations are made of:
/// `r(d) = Σₖ zₖᵈ`, `sₒ(d) = Σₖ zₖᵈ Hₒ(k)` and `tₒ(d) = Σₖ zₖᵈ Hₒ(k)ᴴHₒ(k)`
/// for `d = −p … p`.
pub struct LagSums {
    max_order: usize,
    outputs: usize,
    inputs: usize,
    interval_s: f64,
    r: Vec<c64>,
    s: Vec<c64>,
    t: Vec<c64>,
}

impl LagSums {
    /// One pass over the lines, for every order up to `max_order`.
    pub fn new(frfs: &FrfMatrix, max_order: usize) -> Result<Self> {
        frfs.validate()?;
        let f_max = frfs.freq_hz.iter().fold(0.0f64, |m, &f| m.max(f));
        if frfs.freq_hz.len() < 2 || f_max <= 0.0 {
            return Err(Error::numerical(
                "modal identification",
                format!(
                    "{} lines up to {f_max} Hz: no band to fit",
                    frfs.freq_hz.len()
                ),
            ));
        }
        let interval_s = 1.0 / (2.0 * f_max);
        let (no, ni) = (frfs.outputs, frfs.inputs);
        let lags = 2 * max_order + 1;
        let mut sums = LagSums {
            max_order,
            outputs: no,
            inputs: ni,
            interval_s,
            r: vec![c64::new(0.0, 0.0); lags],
            s: vec![c64::new(0.0, 0.0); lags * no * ni],
            t: vec![c64::new(0.0, 0.0); lags * no * ni * ni],
        };
        let mut powers = vec![c64::new(0.0, 0.0); lags];
        for (k, &f) in frfs.freq_hz.iter().enumerate() {
            let z = c64::cis(2.0 * std::f64::consts::PI * f * interval_s);
            // zᵈ for d = −p … p, by powers of z and of its conjugate (the
            // inverse on the unit circle).
            powers[max_order] = c64::new(1.0, 0.0);
            for d in 1..=max_order {
                powers[max_order + d] = powers[max_order + d - 1] * z;
                powers[max_order - d] = powers[max_order - d + 1] * z.conj();
            }
            for (l, p) in powers.iter().enumerate() {
                sums.r[l] += *p;
                for o in 0..no {
                    for i in 0..ni {
                        let h_oi = frfs.at(k, o, i);
                        sums.s[(l * no + o) * ni + i] += *p * h_oi;
                        for j in 0..ni {
                            sums.t[((l * no + o) * ni + i) * ni + j] +=
                                *p * h_oi.conj() * frfs.at(k, o, j);
                        }
                    }
                }
            }
        }
        Ok(sums)
    }

    pub fn interval_s(&self) -> f64 {
        self.interval_s
    }

    fn lag(&self, d: isize) -> usize {
        (self.max_order as isize + d) as usize
    }

    /// The poles of the model of order `n` (`1 ≤ n ≤ max_order`): the
    /// stable ones in the upper half plane, by ascending frequency.
    pub fn poles(&self, n: usize) -> Result<Vec<Pole>> {
        if n == 0 || n > self.max_order {
            return Err(Error::numerical(
                "modal identification",
                format!("order {n} outside 1 … {}", self.max_order),
            ));
        }
        let ni = self.inputs;
        let size = n + 1;
        let r = Mat::from_fn(size, size, |a, b| {
            self.r[self.lag(b as isize - a as isize)].re
        });
        let r_lu = r.partial_piv_lu();
        let mut m = Mat::<f64>::zeros(size * ni, size * ni);
        let mut betas = Vec::with_capacity(self.outputs);
        for o in 0..self.outputs {
            let s = self.s_block(o, size);
            let r_inv_s = r_lu.solve(&s);
            let t = self.t_block(o, size);
            m += &t - s.transpose() * &r_inv_s;
            betas.push(r_inv_s);
        }
        // A singular order (noise-free data past the true order can make
        // one) has no poles; the diagram goes on with the next.
        let Some(alpha) = denominator(&m, n, ni) else {
            return Ok(Vec::new());
        };
        let companion = companion(&alpha, n, ni);
        let eigen = companion.eigen().map_err(|e| {
            Error::numerical(
                "modal identification",
                format!("order {n}: companion eigenvalues: {e:?}"),
            )
        })?;
        let mut poles = Vec::new();
        for i in 0..n * ni {
            let z = eigen.S()[i];
            let lambda = z.ln() / self.interval_s;
            if !(lambda.im > 0.0 && lambda.re < 0.0 && lambda.re.is_finite()) {
                continue;
            }
            let v: Vec<c64> = (0..ni).map(|j| eigen.U()[(j, i)]).collect();
            // βₒ = −Rₒ⁻¹ Sₒ α, so Bₒ(z)v = −Σᵣ zʳ (Rₒ⁻¹Sₒ · αv)ᵣ.
            let av: Vec<c64> = (0..size * ni)
                .map(|row| (0..ni).map(|j| v[j] * alpha[(row, j)]).sum())
                .collect();
            let shape = betas
                .iter()
                .map(|rs| {
                    let mut zr = c64::new(1.0, 0.0);
                    let mut b = c64::new(0.0, 0.0);
                    for row in 0..size {
                        let beta_v: c64 = (0..size * ni).map(|c| av[c] * rs[(row, c)]).sum();
                        b -= zr * beta_v;
                        zr *= z;
                    }
                    b
                })
                .collect();
            poles.push(Pole {
                lambda,
                shape,
                participation: v,
            });
        }
        poles.sort_by(|a, b| a.lambda.norm().total_cmp(&b.lambda.norm()));
        Ok(poles)
    }

    /// `S[r, (s, j)] = −Re sₒ(s − r)ⱼ`.
    fn s_block(&self, o: usize, size: usize) -> Mat<f64> {
        let (no, ni) = (self.outputs, self.inputs);
        Mat::from_fn(size, size * ni, |r, c| {
            let (s, j) = (c / ni, c % ni);
            -self.s[(self.lag(s as isize - r as isize) * no + o) * ni + j].re
        })
    }

    /// `T[(r, i), (s, j)] = Re tₒ(s − r)ᵢⱼ`.
    fn t_block(&self, o: usize, size: usize) -> Mat<f64> {
        let (no, ni) = (self.outputs, self.inputs);
        Mat::from_fn(size * ni, size * ni, |a, b| {
            let (r, i, s, j) = (a / ni, a % ni, b / ni, b % ni);
            self.t[((self.lag(s as isize - r as isize) * no + o) * ni + i) * ni + j].re
        })
    }
}

/// `α` (`(n+1)·inputs × inputs`) with `α_n = I`: `α_low = −M_aa⁻¹ M_ab`;
/// none when the equations are singular.
fn denominator(m: &Mat<f64>, n: usize, ni: usize) -> Option<Mat<f64>> {
    let low = n * ni;
    let m_aa = m.submatrix(0, 0, low, low).to_owned();
    let m_ab = m.submatrix(0, low, low, ni).to_owned();
    let solved = m_aa.partial_piv_lu().solve(&m_ab);
    let mut alpha = Mat::<f64>::zeros(low + ni, ni);
    for i in 0..low {
        for j in 0..ni {
            alpha[(i, j)] = -solved[(i, j)];
        }
    }
    for j in 0..ni {
        alpha[(low + j, j)] = 1.0;
    }
    let finite = (0..low).all(|i| (0..ni).all(|j| alpha[(i, j)].is_finite()));
    finite.then_some(alpha)
}

/// The block companion matrix of `A(z) = Σᵣ zʳαᵣ`, `α_n = I`: identity
/// blocks above the diagonal and `−α₀ … −α_{n−1}` in the last block row,
/// so that `[v; zv; …; zⁿ⁻¹v]` is an eigenvector for `z` when `A(z)v = 0`.
fn companion(alpha: &Mat<f64>, n: usize, ni: usize) -> Mat<f64> {
    let size = n * ni;
    Mat::from_fn(size, size, |a, b| {
        if a < size - ni {
            if b == a + ni { 1.0 } else { 0.0 }
        } else {
            let i = a - (size - ni);
            -alpha[((b / ni) * ni + i, b % ni)]
        }
    })
}
