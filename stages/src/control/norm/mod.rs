//! The true H∞ norm `sup_ω σmax(T(jω))`, two ways, each checking the other.
//!
//! [`reference_norm`] is the Bruinsma–Steinbuch level-set iteration (Syst.
//! Control Lett. 14, 1990) on any stable first-order realization: `γ` is a
//! singular value of `T(jω)` exactly when `jω` is an eigenvalue of the
//! Hamiltonian `[[A, BBᵀ/γ], [−CᵀC/γ, −Aᵀ]]`, so each iteration takes the
//! imaginary eigenvalues, evaluates `T` between them and raises `γ`; it
//! converges quadratically. It starts from the most lightly damped pole,
//! where a structural loop peaks.
//!
//! [`fast_norm`] uses what the collocated loop is: modal coordinates, a
//! low-rank static feedback. The closed-loop poles are the roots of
//! `Πᵢ(s² + 2ζᵢωᵢs + ωᵢ²)·det(I + G T(s))`, all found at once by the
//! Aberth–Ehrlich iteration from beside the open-loop poles, each sweep
//! `O(modes²)` on `p×p` matrices; from them and the null vectors of
//! `I + G T(pₖ)` come the residues of
//! `T_cl(s) = Σₖ Rₖ/(s − pₖ)`. Two identities certify that no pole was
//! lost or found twice: `Σₖ Rₖ = B0ᵀB0` (the behaviour at infinity) and
//! `Σₖ Rₖ/pₖ = T_cl(0) = 0`. The residues then bound `σmax(T_cl(jω))` on
//! any frequency interval (by its value and slope at the midpoint and a
//! curvature term), and branch and bound over `[0, ∞)` certifies that
//! the largest value found is the norm to a stated tolerance: no peak can
//! be missed.
//!
//! Where the closed-loop poles cannot be resolved one by one (a fine
//! mesh's over-damped modes put hundreds of slow poles within 1e-7 of
//! `−1/α2`, a numerically multiple cluster no root finder separates in
//! double precision; or the identities fail for any other reason), the
//! same branch and bound runs on a bound from the open loop's modes, whose
//! poles are known in closed form (`OpenLoopBound`): second order in the
//! interval's width like the residue bound, one pass over the modes per
//! interval, and stability then follows from the loop's structure
//! (collocated dissipative feedback) rather than from the poles. The dense
//! eigenvalues are left only for a gain that is not dissipative.

#[cfg(test)]
pub(crate) mod dense;
mod far_modes;
pub(crate) mod small;

use crate::control::norm::far_modes::FarModes;
use crate::control::norm::small::{Block, Square};
use crate::dynamics::ModalLoop;
use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// An H∞ norm and where it peaks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Norm {
    /// The largest `σmax(T(jω))` found.
    pub value: f64,
    /// A certified upper limit: the norm lies in `[value, upper]`.
    pub upper: f64,
    /// Where `value` was found, rad/s.
    pub peak_rad_s: f64,
    /// Evaluations of `T(jω)` (the reference: iterations).
    pub evaluations: usize,
}

/// The relative width of `[value, upper]` both methods aim for.
pub const TOLERANCE: f64 = 1e-7;

/// How finely [`certify_counting`] resolves a norm, and where it looks first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Resolution<'a> {
    /// The relative width of `[value, upper]`.
    pub tolerance: f64,
    /// Where a loop like this one peaks (a Monte Carlo's nominal loop):
    /// a first lower value from there, if it beats the resonances'.
    pub near: Option<f64>,
    /// The edges of a like loop's certificate at this tolerance (its
    /// leaves, [`certify_counting`]'s `leaves`): the branch and bound
    /// starts from them beside its own, instead of bisecting down to them
    /// again. Any edges give a certificate to the same tolerance; a like
    /// loop's save it about half its evaluations.
    pub start: &'a [f64],
}

impl Resolution<'_> {
    /// [`TOLERANCE`], from the loop's resonances alone.
    pub const FULL: Resolution<'static> = Resolution {
        tolerance: TOLERANCE,
        near: None,
        start: &[],
    };
}

pub(crate) fn sigma_max(t: MatRef<'_, c64>) -> Result<f64> {
    if t.nrows() == 1 && t.ncols() == 1 {
        return Ok(t[(0, 0)].norm());
    }
    let s = t
        .singular_values()
        .map_err(|e| Error::numerical("singular values", format!("{e:?}")))?;
    Ok(s.first().copied().unwrap_or(0.0))
}

/// The first-order realization `(A, B, C)` of `loop_` closed by `gain`, in
/// balanced modal states `(Ωq, q̇)`: `A = [[0, Ω], [−Ω, −(D + B G Bᵀ)]]`,
/// input and output on the velocities. Entries stay O(ω), not O(ω²).
pub fn first_order(loop_: &ModalLoop, gain: MatRef<'_, f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let n = loop_.modes.len();
    let p = loop_.pairs();
    let b = &loop_.input;
    let coupling = b * gain * b.transpose();
    let a = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, false) if j - n == i => loop_.modes[i].omega,
        (false, true) if i - n == j => -loop_.modes[j].omega,
        (false, false) => {
            let (r, c) = (i - n, j - n);
            let own = if r == c {
                2.0 * loop_.modes[r].zeta * loop_.modes[r].omega
            } else {
                0.0
            };
            -(own + coupling[(r, c)])
        }
        _ => 0.0,
    });
    let bb = Mat::from_fn(2 * n, p, |i, j| if i >= n { b[(i - n, j)] } else { 0.0 });
    let cc = bb.transpose().to_owned();
    (a, bb, cc)
}

/// `C (jωI − A)⁻¹ B` by a complex LU.
pub(crate) fn transfer(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    omega: f64,
) -> Mat<c64> {
    let n = a.nrows();
    let m = Mat::from_fn(n, n, |i, j| {
        let d = if i == j {
            c64::new(0.0, omega)
        } else {
            c64::new(0.0, 0.0)
        };
        d - a[(i, j)]
    });
    let bc = Mat::from_fn(n, b.ncols(), |i, j| c64::new(b[(i, j)], 0.0));
    let cc = Mat::from_fn(c.nrows(), n, |i, j| c64::new(c[(i, j)], 0.0));
    cc * m.partial_piv_lu().solve(&bc)
}

/// `(A, B, C)` with `A` reduced to upper Hessenberg form by an orthogonal
/// similarity (Householder reflections, `H = QᵀAQ`, `QᵀB`, `CQ`), so that
/// `C(jωI − A)⁻¹B = CQ(jωI − H)⁻¹QᵀB` costs `O(n²)` per frequency rather
/// than a dense LU's `O(n³)` (Laub, IEEE Trans. Autom. Control 26, 1981).
struct HessenbergForm {
    h: Mat<f64>,
    b: Mat<f64>,
    c: Mat<f64>,
}

impl HessenbergForm {
    fn new(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Self {
        let n = a.nrows();
        let (mut h, mut b, mut c) = (a.to_owned(), b.to_owned(), c.to_owned());
        let mut v = vec![0.0; n];
        for k in 0..n.saturating_sub(2) {
            // The reflection I − 2vvᵀ that zeroes column k below row k + 1.
            let norm = (k + 1..n)
                .map(|i| h[(i, k)] * h[(i, k)])
                .sum::<f64>()
                .sqrt();
            if norm == 0.0 {
                continue;
            }
            let lead = h[(k + 1, k)];
            let alpha = if lead >= 0.0 { -norm } else { norm };
            for i in k + 1..n {
                v[i] = h[(i, k)];
            }
            v[k + 1] -= alpha;
            let vv = (k + 1..n).map(|i| v[i] * v[i]).sum::<f64>();
            if vv == 0.0 {
                continue;
            }
            let scale = 2.0 / vv;
            // From the left on H's rows k+1.. and B; from the right on
            // H's columns k+1.. and C.
            let left = |m: &mut Mat<f64>, from: usize| {
                for j in from..m.ncols() {
                    let d = scale * (k + 1..n).map(|i| v[i] * m[(i, j)]).sum::<f64>();
                    for i in k + 1..n {
                        m[(i, j)] -= d * v[i];
                    }
                }
            };
            left(&mut h, k);
            left(&mut b, 0);
            for m in [&mut h, &mut c] {
                // Column by column: faer's matrices are column-major.
                let mut d = vec![0.0; m.nrows()];
                for j in k + 1..n {
                    for (i, di) in d.iter_mut().enumerate() {
                        *di += m[(i, j)] * v[j];
                    }
                }
                for j in k + 1..n {
                    for (i, di) in d.iter().enumerate() {
                        m[(i, j)] -= scale * di * v[j];
                    }
                }
            }
            for i in k + 2..n {
                h[(i, k)] = 0.0;
            }
        }
        HessenbergForm { h, b, c }
    }

    /// `C(jωI − A)⁻¹B`, by Gaussian elimination on the Hessenberg matrix
    /// with partial pivoting between neighbouring rows.
    fn transfer(&self, omega: f64) -> Mat<c64> {
        let (n, p) = (self.h.nrows(), self.b.ncols());
        let mut m = Mat::from_fn(n, n, |i, j| {
            if j + 1 < i {
                c64::new(0.0, 0.0)
            } else if i == j {
                c64::new(-self.h[(i, j)], omega)
            } else {
                c64::new(-self.h[(i, j)], 0.0)
            }
        });
        let mut x = Mat::from_fn(n, p, |i, j| c64::new(self.b[(i, j)], 0.0));
        for k in 0..n.saturating_sub(1) {
            if m[(k + 1, k)].norm() > m[(k, k)].norm() {
                for j in k..n {
                    let t = m[(k, j)];
                    m[(k, j)] = m[(k + 1, j)];
                    m[(k + 1, j)] = t;
                }
                for j in 0..p {
                    let t = x[(k, j)];
                    x[(k, j)] = x[(k + 1, j)];
                    x[(k + 1, j)] = t;
                }
            }
            let f = m[(k + 1, k)] / m[(k, k)];
            if f.norm() != 0.0 {
                for j in k..n {
                    let t = m[(k, j)];
                    m[(k + 1, j)] -= f * t;
                }
                for j in 0..p {
                    let t = x[(k, j)];
                    x[(k + 1, j)] -= f * t;
                }
            }
        }
        for j in 0..p {
            for i in (0..n).rev() {
                let mut v = x[(i, j)];
                for l in i + 1..n {
                    v -= m[(i, l)] * x[(l, j)];
                }
                x[(i, j)] = v / m[(i, i)];
            }
        }
        Mat::from_fn(self.c.nrows(), p, |r, j| {
            (0..n).map(|i| x[(i, j)] * self.c[(r, i)]).sum()
        })
    }
}

/// The Bruinsma–Steinbuch iteration on a stable `(A, B, C)` with no
/// feedthrough; an error names an unstable pole.
pub fn reference_norm(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Result<Norm> {
    let n = a.nrows();
    let poles = a
        .eigenvalues()
        .map_err(|e| Error::numerical("the poles", format!("{e:?}")))?;
    if let Some(p) = poles.iter().find(|p| p.re >= 0.0) {
        return Err(unstable(*p));
    }
    let hessenberg = HessenbergForm::new(a, b, c);
    let sigma = |w: f64| sigma_max(hessenberg.transfer(w).as_ref());
    // The most lightly damped pole: largest |Im λ / (Re λ |λ|)|.
    let lightest = poles
        .iter()
        .max_by(|x, y| {
            let r = |p: &c64| (p.im / (p.re * p.norm())).abs();
            r(x).total_cmp(&r(y))
        })
        .map_or(0.0, |p| if p.im == 0.0 { p.norm() } else { p.im.abs() });
    let (mut lower, mut peak) = (sigma(0.0)?, 0.0);
    let width = poles
        .iter()
        .map(|p| p.re.abs())
        .fold(f64::INFINITY, f64::min)
        .min(lightest);
    let (at, w) = polished(&sigma, lightest, width)?;
    if at > lower {
        (lower, peak) = (at, w);
    }
    if lower == 0.0 {
        return Err(Error::numerical(
            "the H∞ norm",
            "the transfer function is zero at its poles: no input reaches the output",
        ));
    }
    let bbt = b * b.transpose();
    let ctc = c.transpose() * c;
    let scale = a.norm_l2().max(bbt.norm_l2()).max(ctc.norm_l2());
    for iteration in 1..=60 {
        let gamma = (1.0 + 2.0 * TOLERANCE) * lower;
        let h = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
            (true, true) => a[(i, j)],
            (true, false) => bbt[(i, j - n)] / gamma,
            (false, true) => -ctc[(i - n, j)] / gamma,
            (false, false) => -a[(j - n, i - n)],
        });
        let ev = h
            .eigenvalues()
            .map_err(|e| Error::numerical("the Hamiltonian's eigenvalues", format!("{e:?}")))?;
        let mut imaginary: Vec<f64> = ev
            .iter()
            .filter(|l| l.im > 0.0 && l.re.abs() <= 1e-9 * l.norm() + 1e3 * f64::EPSILON * scale)
            .map(|l| l.im)
            .collect();
        imaginary.sort_by(f64::total_cmp);
        if imaginary.is_empty() {
            return Ok(Norm {
                value: lower,
                upper: gamma,
                peak_rad_s: peak,
                evaluations: iteration,
            });
        }
        // Between crossings σ may rise above γ; the geometric middle of
        // each pair of neighbours is where Bruinsma–Steinbuch look.
        let mut candidates: Vec<f64> = imaginary.windows(2).map(|w| (w[0] * w[1]).sqrt()).collect();
        candidates.extend_from_slice(&imaginary);
        let mut raised = false;
        for w in candidates {
            let s = sigma(w)?;
            if s > lower {
                (lower, peak, raised) = (s, w, true);
            }
        }
        if raised {
            // Near the top the two crossings of a peak are a numerically
            // double eigenvalue that rounding pushes off the axis, so the
            // next level's test cannot be trusted to see them: the best
            // value is polished within its crossings' spacing first.
            let gap = imaginary
                .iter()
                .map(|w| (w - peak).abs())
                .filter(|&d| d > 0.0)
                .fold(f64::INFINITY, f64::min)
                .min(peak);
            let (s, w) = polished(&sigma, peak, gap)?;
            if s > lower {
                (lower, peak) = (s, w);
            }
        }
        if !raised {
            // The crossings were rounding at the peak itself.
            return Ok(Norm {
                value: lower,
                upper: gamma,
                peak_rad_s: peak,
                evaluations: iteration,
            });
        }
    }
    Err(Error::numerical(
        "the H∞ norm",
        "the level-set iteration did not converge in 60 iterations",
    ))
}

/// The largest `σ` by golden section on `[w − width, w + width]` (within
/// `[0, ∞)`), with `σ(w)` itself when that is larger.
fn polished(sigma: &impl Fn(f64) -> Result<f64>, w: f64, width: f64) -> Result<(f64, f64)> {
    let at = sigma(w)?;
    if !(width.is_finite() && width > 0.0) {
        return Ok((at, w));
    }
    let best = golden_section_max(sigma, (w - width).max(0.0), w + width, 0.0)?;
    let there = sigma(best)?;
    Ok(if there > at { (there, best) } else { (at, w) })
}

fn unstable(p: c64) -> Error {
    Error::numerical(
        "the closed loop",
        format!(
            "unstable: a pole at {:.6e} {:+.6e}j (real part ≥ 0); this gain destabilises the loop",
            p.re, p.im
        ),
    )
}

/// The modes the pairs move, with their inputs. A mode whose largest
/// possible part in any closed loop, `‖bᵢ‖²/(2ζᵢωᵢ)` (collocated feedback
/// only damps), is below 1e-13 of the bound `Σ‖bᵢ‖²/(2ζᵢωᵢ)` is left out
/// (a node of its shape on the patch's edges leaves such rounding
/// residue), and that amount is added to the certified upper limit.
#[derive(Debug)]
pub(crate) struct Reduced {
    pub(crate) omega: Vec<f64>,
    pub(crate) zeta: Vec<f64>,
    /// A row per kept mode.
    pub(crate) b: Vec<Vec<f64>>,
    /// `‖bᵢ‖²` per kept mode.
    energy: Vec<f64>,
    pub(crate) p: usize,
    /// The kept modes as a loop of their own.
    kept: ModalLoop,
    /// What the left-out modes can add to any norm.
    dropped: f64,
    /// The kept modes far above a frequency, summed at once.
    pub(crate) far: FarModes,
}

impl Reduced {
    fn new(l: &ModalLoop) -> Result<Self> {
        Self::keeping(l, 1e-13)
    }

    /// Every mode the pairs move at all: nothing is left out, so nothing
    /// needs accounting for (the loops of [`crate::control::chain::feedback`], where a
    /// left-out mode's effect is not simply additive).
    pub(crate) fn exact(l: &ModalLoop) -> Result<Self> {
        Self::keeping(l, 0.0)
    }

    /// The modes whose share of `Σ‖bᵢ‖²/(2ζᵢωᵢ)` is above `threshold`
    /// of the total (with `0.0`, every mode with a nonzero input).
    fn keeping(l: &ModalLoop, threshold: f64) -> Result<Self> {
        let p = l.pairs();
        let share = |i: usize| {
            let m = l.modes[i];
            let b2: f64 = (0..p).map(|a| l.input[(i, a)].powi(2)).sum();
            if b2 == 0.0 {
                0.0
            } else {
                b2 / (2.0 * m.zeta * m.omega)
            }
        };
        let total: f64 = (0..l.modes.len()).map(share).sum();
        let (rows, left): (Vec<usize>, Vec<usize>) =
            (0..l.modes.len()).partition(|&i| share(i) > threshold * total);
        let kept = ModalLoop::new(
            rows.iter().map(|&i| l.modes[i]).collect(),
            Mat::from_fn(rows.len(), p, |k, a| l.input[(rows[k], a)]),
        )?;
        let omega: Vec<f64> = rows.iter().map(|&i| l.modes[i].omega).collect();
        let zeta: Vec<f64> = rows.iter().map(|&i| l.modes[i].zeta).collect();
        let b: Vec<Vec<f64>> = rows
            .iter()
            .map(|&i| (0..p).map(|a| l.input[(i, a)]).collect())
            .collect();
        let far = FarModes::new(&omega, &zeta, &b, &poles_of(&omega, &zeta), p);
        let energy = b.iter().map(|b| b.iter().map(|v| v * v).sum()).collect();
        Ok(Reduced {
            omega,
            zeta,
            b,
            energy,
            p,
            kept,
            dropped: left.iter().map(|&i| share(i)).sum(),
            far,
        })
    }

    /// `Σᵢ‖bᵢ‖²` over the kept modes.
    pub(crate) fn input_energy(&self) -> f64 {
        self.b.iter().flatten().map(|v| v * v).sum()
    }

    /// `T(s)` and `T'(s)`.
    pub(crate) fn t_and_derivative(&self, s: c64) -> (Square, Square) {
        let p = self.p;
        let (mut t, mut dt) = (Square::zeros(p), Square::zeros(p));
        // The modes near `s` one by one, those far above it by their series.
        let split = self.far.split(modulus(s.re, s.im));
        for &i in &self.far.order[..split] {
            let (w, z, b) = (self.omega[i], self.zeta[i], &self.b[i]);
            let q = s * s + s * (2.0 * z * w) + w * w;
            let r = q.inv();
            let (f, df) = (s * r, (c64::new(w * w, 0.0) - s * s) * r * r);
            for a in 0..p {
                for c in 0..p {
                    let bb = b[a] * b[c];
                    t[(a, c)] += f * bb;
                    dt[(a, c)] += df * bb;
                }
            }
        }
        self.far
            .add_value(split, s, t.entries_mut(), dt.entries_mut());
        (t, dt)
    }
}

/// `M⁻¹` of a small complex matrix (row-major), by Gauss–Jordan with
/// partial pivoting; `None` when singular.
fn small_inverse(m: &[c64], p: usize) -> Option<Vec<c64>> {
    let mut a = m.to_vec();
    let mut inv = vec![c64::new(0.0, 0.0); p * p];
    for i in 0..p {
        inv[i * p + i] = c64::new(1.0, 0.0);
    }
    for col in 0..p {
        let pivot =
            (col..p).max_by(|&x, &y| a[x * p + col].norm().total_cmp(&a[y * p + col].norm()))?;
        if a[pivot * p + col].norm() == 0.0 {
            return None;
        }
        for k in 0..p {
            a.swap(col * p + k, pivot * p + k);
            inv.swap(col * p + k, pivot * p + k);
        }
        let d = a[col * p + col].inv();
        for k in 0..p {
            a[col * p + k] *= d;
            inv[col * p + k] *= d;
        }
        for r in 0..p {
            if r != col {
                let f = a[r * p + col];
                for k in 0..p {
                    let (ak, ik) = (a[col * p + k], inv[col * p + k]);
                    a[r * p + k] -= f * ak;
                    inv[r * p + k] -= f * ik;
                }
            }
        }
    }
    Some(inv)
}

/// `P'/P` at `s` for `P(s) = Πᵢ Δᵢ(s) · det(I + G T(s))`, the closed-loop
/// characteristic polynomial (`Δᵢ(s) = s² + 2ζᵢωᵢs + ωᵢ²`), without
/// forming it: `Σᵢ Δᵢ'/Δᵢ + tr((I + GT)⁻¹ G T')` by Jacobi's formula.
fn log_derivative(r: &Reduced, g: &[f64], s: c64) -> Option<c64> {
    let p = r.p;
    let mut sum = c64::new(0.0, 0.0);
    for (&w, &z) in r.omega.iter().zip(&r.zeta) {
        let q = s * s + s * (2.0 * z * w) + w * w;
        sum += (s * 2.0 + 2.0 * z * w) / q;
    }
    let (t, dt) = r.t_and_derivative(s);
    let mut m = vec![c64::new(0.0, 0.0); p * p];
    let mut gdt = vec![c64::new(0.0, 0.0); p * p];
    for a in 0..p {
        for c in 0..p {
            for k in 0..p {
                m[a * p + c] += t[(k, c)] * g[a * p + k];
                gdt[a * p + c] += dt[(k, c)] * g[a * p + k];
            }
        }
        m[a * p + a] += 1.0;
    }
    let inv = small_inverse(&m, p)?;
    for a in 0..p {
        for k in 0..p {
            sum += inv[a * p + k] * gdt[k * p + a];
        }
    }
    (sum.re.is_finite() && sum.im.is_finite()).then_some(sum)
}

/// The open-loop poles, two per mode.
pub(crate) fn open_loop_poles(r: &Reduced) -> Vec<c64> {
    poles_of(&r.omega, &r.zeta)
}

/// The poles of modes `(ωᵢ, ζᵢ)`, two per mode.
fn poles_of(omega: &[f64], zeta: &[f64]) -> Vec<c64> {
    let mut poles = Vec::with_capacity(2 * omega.len());
    for (&w, &z) in omega.iter().zip(zeta) {
        if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            poles.push(c64::new(-z * w, wd));
            poles.push(c64::new(-z * w, -wd));
        } else {
            let d = w * (z * z - 1.0).sqrt();
            poles.push(c64::new(-z * w - d, 0.0));
            poles.push(c64::new(-z * w + d, 0.0));
        }
    }
    poles
}

/// The closed-loop poles: all roots of `P` at once by the Aberth–Ehrlich
/// iteration (Aberth, Math. Comp. 27, 1973), started beside the open-loop
/// poles. Each sweep moves every root by `N/(1 − N Σⱼ 1/(sₖ − sⱼ))` with
/// `N = P/P'`; the sum keeps roots from converging onto each other, so
/// clusters and the collisions of a pair turning over-damped cause no
/// trouble. `None` if it does not settle.
fn closed_loop_poles(r: &Reduced, g: &[f64]) -> Option<Vec<c64>> {
    let open = open_loop_poles(r);
    if g.iter().all(|&v| v == 0.0) {
        return Some(open);
    }
    let count = open.len();
    // Start each root where first-order perturbation puts it, a pole p
    // of mode bᵢ moving by −(bᵢᵀGbᵢ)·p/(p − p') (p' its mode's other
    // pole), held within a third of the way to the nearest other pole;
    // and a little off the pole itself, where P's factors are infinite.
    let mut roots: Vec<c64> = open
        .iter()
        .enumerate()
        .map(|(k, &pk)| {
            let b = &r.b[k / 2];
            let bgb: f64 = (0..r.p)
                .flat_map(|a| (0..r.p).map(move |c| (a, c)))
                .map(|(a, c)| b[a] * g[a * r.p + c] * b[c])
                .sum();
            let other = open[k ^ 1];
            let nearest = open
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != k)
                .map(|(_, &q)| (q - pk).norm())
                .fold(f64::INFINITY, f64::min);
            let reach = nearest / 3.0;
            let mut step = if (pk - other).norm() > 1e-9 * pk.norm() {
                -pk / (pk - other) * bgb
            } else {
                c64::new(0.0, 0.0)
            };
            if step.norm() > reach {
                step *= reach / step.norm();
            }
            let turn = c64::from_polar(
                1.0,
                0.7 + 2.0 * std::f64::consts::PI * k as f64 / count as f64,
            );
            pk + step + turn * (1e-6 * pk.norm())
        })
        .collect();
    for _ in 0..500 {
        let mut largest = 0.0f64;
        for k in 0..count {
            let n = log_derivative(r, g, roots[k])?.inv();
            let repulsion: c64 = (0..count)
                .filter(|&j| j != k)
                .map(|j| (roots[k] - roots[j]).inv())
                .sum();
            let step = n / (1.0 - n * repulsion);
            if !(step.re.is_finite() && step.im.is_finite()) {
                return None;
            }
            roots[k] -= step;
            largest = largest.max(step.norm() / roots[k].norm());
        }
        if largest < 1e-14 {
            return Some(roots);
        }
    }
    None
}

/// The exact `σmax(T_cl(jω))` by the low-rank closed-loop formula.
fn closed_loop_sigma(l: &ModalLoop, gain: MatRef<'_, f64>, omega: f64) -> Result<f64> {
    sigma_max(l.closed_loop(gain, omega).as_ref())
}

/// The certified norm of `loop_` closed by `gain` (see the module notes).
pub fn fast_norm(loop_: &ModalLoop, gain: MatRef<'_, f64>) -> Result<Norm> {
    let r = Reduced::new(loop_)?;
    let p = r.p;
    if r.omega.is_empty() {
        return Err(Error::numerical(
            "the H∞ norm",
            "the pairs move no mode: the loop's transfer function is zero",
        ));
    }
    if r.omega.iter().zip(&r.zeta).any(|(w, z)| w * z == 0.0) {
        return Err(Error::numerical(
            "the H∞ norm",
            "an undamped mode the pairs move: the open loop's norm is infinite",
        ));
    }
    let g: Vec<f64> = (0..p * p).map(|k| gain[(k / p, k % p)]).collect();
    // Aberth's roots if they account for the loop; else the open loop's
    // modes bound the closed loop, once it is known to be stable.
    let fast = (!crowded(&open_loop_poles(&r)))
        .then(|| closed_loop_poles(&r, &g))
        .flatten()
        .and_then(|poles| {
            let residues = residues(&r, &g, &poles).ok()?;
            Some((poles, residues))
        });
    let mut norm = match fast {
        Some((poles, residues)) => {
            if let Some(pk) = poles.iter().find(|pk| pk.re >= 0.0) {
                return Err(unstable(*pk));
            }
            certify(&ResidueBound::new(&r.kept, gain, &poles, &residues))?
        }
        None => {
            ensure_stable(&r, gain)?;
            certify(&OpenLoopBound::new(&r, &g)?)?
        }
    };
    norm.upper += r.dropped;
    Ok(norm)
}

/// Whether two open-loop poles lie within [`CROWDED`] of each other,
/// relative to their size: a numerically multiple cluster (the slow poles
/// of the over-damped modes of a fine mesh, all near `−1/α2`), which
/// Aberth's iteration resolves only linearly and, in double precision,
/// not to the residue identities.
fn crowded(poles: &[c64]) -> bool {
    let mut sorted = poles.to_vec();
    sorted.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    sorted
        .windows(2)
        .any(|w| (w[1] - w[0]).norm() <= CROWDED * w[0].norm().max(w[1].norm()))
}

/// Whether `D + B·sym(G)·Bᵀ ≻ 0` follows from `sym(G)`'s lowest eigenvalue
/// alone (see [`ensure_stable`]).
fn structurally_stable(r: &Reduced, gain: MatRef<'_, f64>) -> Result<bool> {
    let p = r.p;
    let symmetric = Mat::from_fn(p, p, |a, b| 0.5 * (gain[(a, b)] + gain[(b, a)]));
    let lowest = symmetric
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .map_err(|e| Error::numerical("the gain's eigenvalues", format!("{e:?}")))?
        .first()
        .copied()
        .unwrap_or(0.0);
    let input = r.input_energy();
    let damping = r
        .omega
        .iter()
        .zip(&r.zeta)
        .map(|(w, z)| 2.0 * z * w)
        .fold(f64::INFINITY, f64::min);
    Ok((-lowest).max(0.0) * input < damping)
}

/// See [`crowded`].
const CROWDED: f64 = 1e-6;

/// Stability without the poles where it follows from the structure: with
/// `D ≻ 0` (every mode damped) and `G + Gᵀ ⪰ 0`, the first-order matrix
/// has `A + Aᵀ = diag(0, −(2D + B(G + Gᵀ)Bᵀ)) ⪯ 0`, and no eigenvector can
/// sit on the imaginary axis (its velocities would vanish, and with them
/// its positions): collocated dissipative feedback cannot destabilise.
/// Any other gain is checked by the dense eigenvalues.
///
/// Rounding can leave a semidefinite gain's lowest eigenvalue at −1e-18;
/// `G + Gᵀ ⪰ −2μI` with `μΣ‖bᵢ‖² < minᵢ 2ζᵢωᵢ` still keeps
/// `D + B·sym(G)·Bᵀ ≻ 0`, which is all the argument uses.
fn ensure_stable(r: &Reduced, gain: MatRef<'_, f64>) -> Result<()> {
    if structurally_stable(r, gain)? {
        return Ok(());
    }
    let (a, _, _) = first_order(&r.kept, gain);
    let poles = a
        .eigenvalues()
        .map_err(|e| Error::numerical("the closed-loop poles", format!("{e:?}")))?;
    match poles.iter().find(|pk| pk.re >= 0.0) {
        Some(pk) => Err(unstable(*pk)),
        None => Ok(()),
    }
}

/// The residues `Rₖ = pₖ wₖwₖᵀ/nₖ` of the closed loop at its poles, with
/// `wₖ = Bᵀvₖ`, `vₖ = Δ(pₖ)⁻¹ B zₖ` and `zₖ` the null vector of
/// `I + G T(pₖ)`, kept as `(pₖ/nₖ, wₖ)`; an error unless they satisfy
/// `Σₖ Rₖ = BᵀB` and `Σₖ Rₖ/pₖ = 0`.
fn residues(r: &Reduced, g: &[f64], poles: &[c64]) -> Result<Vec<(c64, Vec<c64>)>> {
    let p = r.p;
    let mut residues: Vec<(c64, Vec<c64>)> = Vec::with_capacity(poles.len());
    for &pk in poles {
        // A pole the feedback leaves where it was (no gain at all, or a
        // mode the gain does not see) keeps its open-loop residue
        // `pₖ bbᵀ/(pₖ − p')`, with `p' = ω²/pₖ` its mode's other pole; the
        // formula below would divide by its zero `Δᵢ(pₖ)`.
        let (mode, own) = r
            .omega
            .iter()
            .zip(&r.zeta)
            .map(|(om, ze)| (pk * pk + pk * (2.0 * ze * om) + om * om).norm() / (om * om))
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("the loop has modes");
        let partner = r.omega[mode].powi(2) / pk;
        if own <= 1e-10 && (pk - partner).norm() > 1e-9 * pk.norm() {
            residues.push((
                pk / (pk - partner),
                r.b[mode].iter().map(|&b| c64::new(b, 0.0)).collect(),
            ));
            continue;
        }
        let z = null_vector(r, g, pk)?;
        let (mut w, mut n_k) = (vec![c64::new(0.0, 0.0); p], c64::new(0.0, 0.0));
        for ((om, ze), b) in r.omega.iter().zip(&r.zeta).zip(&r.b) {
            let bz: c64 = (0..p).map(|a| z[a] * b[a]).sum();
            let v = bz / (pk * pk + pk * (2.0 * ze * om) + om * om);
            for a in 0..p {
                w[a] += v * b[a];
            }
            n_k += v * v * (pk * 2.0 + 2.0 * ze * om);
        }
        for a in 0..p {
            for c in 0..p {
                n_k += w[a] * w[c] * g[a * p + c];
            }
        }
        residues.push((pk / n_k, w));
    }
    let btb: Vec<f64> = (0..p * p)
        .map(|k| r.b.iter().map(|b| b[k / p] * b[k % p]).sum())
        .collect();
    let scale = btb.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let (mut sum, mut sum_over) = (
        vec![c64::new(0.0, 0.0); p * p],
        vec![c64::new(0.0, 0.0); p * p],
    );
    let mut size_over = 0.0;
    for (&pk, (f, w)) in poles.iter().zip(&residues) {
        for k in 0..p * p {
            let rk = *f * w[k / p] * w[k % p];
            sum[k] += rk;
            sum_over[k] += rk / pk;
            size_over += (rk / pk).norm();
        }
    }
    let off = (0..p * p)
        .map(|k| (sum[k] - btb[k]).norm())
        .fold(0.0, f64::max);
    let zero = sum_over.iter().map(|v| v.norm()).fold(0.0, f64::max);
    if poles.len() != 2 * r.omega.len() || !(off <= 1e-8 * scale && zero <= 1e-8 * size_over) {
        return Err(Error::numerical(
            "the fast H∞ norm",
            format!(
                "the closed-loop poles do not account for the loop (residue identities off by {:.1e} and {:.1e}): a pole was lost",
                off / scale,
                zero / size_over
            ),
        ));
    }
    Ok(residues)
}

/// A null vector of `I + G T(pₖ)`.
fn null_vector(r: &Reduced, g: &[f64], pk: c64) -> Result<Vec<c64>> {
    let p = r.p;
    if p == 1 {
        return Ok(vec![c64::new(1.0, 0.0)]);
    }
    let (t, _) = r.t_and_derivative(pk);
    let m = Mat::from_fn(p, p, |a, c| {
        let mut v: c64 = (0..p).map(|k| t[(k, c)] * g[a * p + k]).sum();
        if a == c {
            v += 1.0;
        }
        v
    });
    let svd = m
        .svd()
        .map_err(|e| Error::numerical("the closed-loop residues", format!("{e:?}")))?;
    Ok((0..p).map(|a| svd.V()[(a, p - 1)]).collect())
}

/// A way to bound `σmax(T_cl(jω))` on a frequency interval: what the
/// branch and bound of [`certify`] needs from a representation of the
/// closed loop.
pub(crate) trait IntervalBound {
    /// The exact `σmax(T_cl(jω))`.
    fn sigma(&self, omega: f64) -> Result<f64>;
    /// `σ` at the centre `c` and an upper limit of `σ` on `[c − h, c + h]`
    /// (infinite when this interval is too wide to say).
    fn bound(&self, c: f64, h: f64) -> Result<(f64, f64)>;
    /// Where the loop resonates, with a width for each: the seeds of the
    /// search and the first edges of its intervals.
    fn resonances(&self) -> Vec<(f64, f64)>;
    /// A frequency above which `σ` stays below `level`.
    fn tail(&self, level: f64) -> Result<f64>;
    /// [`IntervalBound::bound`] with, for a count by the argument
    /// principle on the same intervals ([`Winding`]), `det M(jc)` and the
    /// `q` that holds `det M`'s argument on the interval to within
    /// `p·asin q` of the centre's; none for a bound that counts nothing.
    fn bound_and_det(&self, c: f64, h: f64) -> Result<(f64, f64, Option<Det>)> {
        let (sigma, upper) = self.bound(c, h)?;
        Ok((sigma, upper, None))
    }
}

/// `det M(jc)` at an interval's centre, and the `q` that holds `det M`'s
/// argument on the interval to within `p·asin q` of `arg det M(jc)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Det {
    pub value: c64,
    pub q: f64,
}

/// The argument principle's count, taken on a certificate's intervals
/// ([`certify_counting`]) instead of a pass of its own: on `[0, top)` an
/// interval is a leaf only when `det M` keeps within `p·asin q < 0.45π`
/// of its centre's argument, so consecutive leaves' arguments differ by
/// less than `π` and their principal differences add up to the change.
/// The leaves come from the top of the line down.
#[derive(Debug, Clone)]
pub(crate) struct Winding {
    /// Above it `det M` stays within `0.45π` of argument zero.
    pub top: f64,
    pairs: f64,
    previous: c64,
    change: f64,
}

impl Winding {
    pub(crate) fn new(top: f64, pairs: usize) -> Self {
        Winding {
            top,
            pairs: pairs as f64,
            previous: c64::new(1.0, 0.0),
            change: 0.0,
        }
    }

    /// Whether an interval whose `det M` keeps within `p·asin q` of its
    /// centre's argument is fine enough.
    fn holds(&self, q: f64) -> bool {
        q < 1.0 && self.pairs * q.asin() < 0.45 * PI
    }

    fn take(&mut self, det: c64) {
        self.change += (self.previous / det).arg();
        self.previous = det;
    }

    /// `Δarg det M(jω)` over `[0, top]` (`M(0) = I`).
    pub(crate) fn change(&self) -> f64 {
        self.change + self.previous.arg()
    }
}

/// The closed loop by its poles and residues. On `[c − h, c + h]`,
/// Taylor's theorem gives `σ(ω) ≤ max(σ(T(c) ± h T'(c))) + ½h² Σₖ
/// 2‖Rₖ‖/dₖ³` (`σ` of an affine function is convex, so its largest value is
/// at an end; `dₖ` is the interval's distance to `pₖ`, and `2‖Rₖ‖/dₖ³`
/// bounds that pole's part of `|T''|`). The bound closes on `σ`
/// quadratically in `h`, so a peak needs intervals only `√tolerance` of
/// its width fine.
struct ResidueBound<'a> {
    l: &'a ModalLoop,
    gain: MatRef<'a, f64>,
    poles: &'a [c64],
    residues: &'a [(c64, Vec<c64>)],
    /// `|pₖ/nₖ|·‖wₖ‖²`, the size of each residue.
    weights: Vec<f64>,
}

impl<'a> ResidueBound<'a> {
    fn new(
        l: &'a ModalLoop,
        gain: MatRef<'a, f64>,
        poles: &'a [c64],
        residues: &'a [(c64, Vec<c64>)],
    ) -> Self {
        let weights = residues
            .iter()
            .map(|(f, w)| f.norm() * w.iter().map(|v| v.norm_sqr()).sum::<f64>())
            .collect();
        ResidueBound {
            l,
            gain,
            poles,
            residues,
            weights,
        }
    }
}

/// The distance from `p` to the segment `j[lo, hi]` of the imaginary axis.
pub(crate) fn distance_to_axis_segment(p: c64, lo: f64, hi: f64) -> f64 {
    let gap = if p.im < lo {
        lo - p.im
    } else if p.im > hi {
        p.im - hi
    } else {
        0.0
    };
    modulus(p.re, gap)
}

/// `√(x² + y²)` by the square root where the squares neither overflow nor
/// lose digits to underflow, by `hypot` elsewhere: the same value to an
/// ulp, without `hypot`'s scaling, which dominated the interval bounds of
/// fine meshes (a third of a 3000-element run).
pub(crate) fn modulus(x: f64, y: f64) -> f64 {
    let squared = x * x + y * y;
    if (1e-290..=1e290).contains(&squared) {
        squared.sqrt()
    } else {
        x.hypot(y)
    }
}

impl IntervalBound for ResidueBound<'_> {
    fn sigma(&self, omega: f64) -> Result<f64> {
        closed_loop_sigma(self.l, self.gain, omega)
    }

    fn bound(&self, c: f64, h: f64) -> Result<(f64, f64)> {
        let p = self.l.pairs();
        let t = self.l.closed_loop(self.gain, c);
        let jc = c64::new(0.0, c);
        let mut slope = Mat::<c64>::zeros(p, p);
        let mut curvature = 0.0;
        for ((pk, (f, w)), wk) in self.poles.iter().zip(self.residues).zip(&self.weights) {
            let d = jc - pk;
            // d/dω of Rₖ/(jω − pₖ) is −j Rₖ/(jω − pₖ)².
            let scale = -c64::new(0.0, 1.0) * *f / (d * d);
            for a in 0..p {
                for b in 0..p {
                    slope[(a, b)] += scale * w[a] * w[b];
                }
            }
            let dist = distance_to_axis_segment(*pk, c - h, c + h);
            curvature += 2.0 * wk / (dist * dist * dist);
        }
        let at = sigma_max(t.as_ref())?;
        let step = Mat::from_fn(p, p, |a, b| slope[(a, b)] * h);
        Ok((at, at_the_ends(&t, &step)? + 0.5 * h * h * curvature))
    }

    fn resonances(&self) -> Vec<(f64, f64)> {
        resonances_of(self.poles)
    }

    /// `|jω − pₖ| ≥ ω/2` above [`clear_of`] the poles, so there
    /// `σ ≤ 2Σ‖Rₖ‖/ω`.
    fn tail(&self, level: f64) -> Result<f64> {
        let total: f64 = self.weights.iter().sum();
        doubling(clear_of(self.poles), |w| 2.0 * total / w <= level)
    }
}

/// Each pole in the upper half plane as a resonance: its frequency and
/// its width.
pub(crate) fn resonances_of(poles: &[c64]) -> Vec<(f64, f64)> {
    poles
        .iter()
        .filter(|p| p.im > 0.0)
        .map(|p| (p.im, p.re.abs()))
        .collect()
}

/// The frequency from which every pole of `poles` lies at least `ω/2`
/// from `jω`: `2 max|Im pₖ|`, since `|jω − pₖ| ≥ |ω − Im pₖ| ≥ ω/2` there.
/// The tails' bounds (`|tᵢ| ≤ 4/ω`, `|Rₖ/(jω − pₖ)| ≤ 2|Rₖ|/ω`) hold
/// from it. A real pole is that far at every frequency, so the over-damped
/// modes of a fine mesh, whose fast poles reach 10¹³ rad/s, do not raise
/// it: with the largest modulus instead, every certificate of a
/// 3000-element loop ran its octaves up to 10¹⁴ rad/s, each interval there
/// summing every mode.
pub(crate) fn clear_of(poles: &[c64]) -> f64 {
    2.0 * poles.iter().map(|p| p.im.abs()).fold(0.0, f64::max)
}

pub(crate) fn largest_modulus(poles: &[c64]) -> f64 {
    poles.iter().map(|p| p.norm()).fold(0.0, f64::max)
}

/// Edges an octave apart above the highest resonance `from` and below
/// `to`: there a loop changes over octaves, not over a resonance's width,
/// and halving `[from, to]` linearly (to spans ten decades on a fine mesh)
/// spends dozens of intervals on the way down to a width that resolves it.
/// At most 2100 edges (the ratio of two finite doubles).
pub(crate) fn octaves(from: Option<f64>, to: f64) -> Vec<f64> {
    let mut edges = Vec::new();
    let Some(mut w) = from.filter(|&w| w > 0.0) else {
        return edges;
    };
    while 2.0 * w < to {
        w *= 2.0;
        edges.push(w);
    }
    edges
}

/// `max σ(T ± S)`: the largest `σ` of the affine `T + tS` on `t ∈ [−1, 1]`
/// (`σ` of an affine function is convex).
pub(crate) fn at_the_ends(t: &Mat<c64>, step: &Mat<c64>) -> Result<f64> {
    Ok(sigma_max((t + step).as_ref())?.max(sigma_max((t - step).as_ref())?))
}

/// The first of `start·2ᵏ` where `holds`; an error if none is finite.
pub(crate) fn doubling(start: f64, holds: impl Fn(f64) -> bool) -> Result<f64> {
    let mut w = start.max(f64::MIN_POSITIVE);
    while !holds(w) {
        w *= 2.0;
        if !w.is_finite() {
            return Err(Error::numerical(
                "the fast H∞ norm",
                "the tail bound does not close",
            ));
        }
    }
    Ok(w)
}

/// The closed loop by the open loop's modes, whose poles are known in
/// closed form, for loops whose closed-loop poles cannot be resolved one
/// by one: a numerically multiple cluster (the over-damped modes of a
/// fine mesh, whose slow poles all lie near `−1/α2`) or a pole the root
/// finder lost. On `[c − h, c + h]` the open loop is
/// `T(jω) = T₀ + (ω − c)T₀' + E` with `‖E‖ ≤ ½h²K` (`K` a bound of
/// `‖T''‖` there, mode by mode from the distances to its poles), so
/// `Δ = T − T₀` has `‖Δ‖ ≤ δ = h‖T₀'‖ + ½h²K`. With `M₀ = I + GT₀`,
/// `T_cl₀ = T₀M₀⁻¹` and `P = I − T_cl₀G`, the closed loop is exactly
/// `T_cl = T_cl₀ + PΔM₀⁻¹ − PΔM₀⁻¹GΔ(M₀ + GΔ)⁻¹`, hence
/// `σ(T_cl(jω)) ≤ max σ(T_cl₀ ± hPT₀'M₀⁻¹) + ‖P‖‖M₀⁻¹‖(½h²K +
/// δ²‖M₀⁻¹G‖/(1 − δ‖M₀⁻¹G‖))`, quadratic in `h` like the residue bound.
/// Each interval costs one pass over the modes.
struct OpenLoopBound<'a> {
    r: &'a Reduced,
    /// `Σᵢ‖bᵢ‖²`.
    total: f64,
    /// `G` and `‖G‖₂`.
    gain: Mat<f64>,
    gain_square: Square,
    gain_norm: f64,
    /// The open-loop poles, two per mode.
    poles: Vec<c64>,
}

impl<'a> OpenLoopBound<'a> {
    fn new(r: &'a Reduced, g: &[f64]) -> Result<Self> {
        let p = r.p;
        let total = r.input_energy();
        let gm = Mat::from_fn(p, p, |a, b| c64::new(g[a * p + b], 0.0));
        Ok(OpenLoopBound {
            r,
            total,
            gain: Mat::from_fn(p, p, |a, b| g[a * p + b]),
            gain_square: Square::real(g, p, 1.0),
            gain_norm: sigma_max(gm.as_ref())?,
            poles: open_loop_poles(r),
        })
    }

    /// `Σᵢ ‖bᵢ‖² sup |tᵢ''|` on `j[lo, hi]` ([`mode_bounds`]).
    fn curvature(&self, lo: f64, hi: f64) -> f64 {
        mode_bounds(self.r, &self.poles, lo, hi)[2]
    }
}

/// `Σᵢ ‖bᵢ‖² sup |tᵢ⁽ᵏ⁾|` on `j[lo, hi]` for `k = 0, 1, 2`, with
/// `tᵢ(s) = s/Δᵢ(s)`, `tᵢ' = (ωᵢ² − s²)/Δᵢ²` and
/// `tᵢ'' = −2(sΔᵢ + (ωᵢ² − s²)Δᵢ')/Δᵢ³`: `|Δᵢ|` is bounded below and
/// above by the nearest and farthest distances to its poles (`poles`, two
/// per mode as [`open_loop_poles`] gives them). One pass over the modes
/// near the segment; those far above it come from [`FarModes`]' sums.
pub(crate) fn mode_bounds(r: &Reduced, poles: &[c64], lo: f64, hi: f64) -> [f64; 3] {
    // The modes near the segment one by one, those far above it at once.
    let split = r.far.split(hi);
    let mut sums = r.far.bounds(split, hi);
    for &i in &r.far.order[..split] {
        let (w, z, b2) = (r.omega[i], r.zeta[i], r.energy[i]);
        let (p1, p2) = (poles[2 * i], poles[2 * i + 1]);
        let (near, far) = nearest_and_farthest(p1, p2, lo, hi);
        let second = hi * far + (w * w + hi * hi) * (2.0 * hi + 2.0 * z * w);
        let inv = 1.0 / near;
        sums[0] += b2 * hi * inv;
        sums[1] += b2 * (w * w + hi * hi) * inv * inv;
        sums[2] += b2 * 2.0 * second * inv * inv * inv;
    }
    sums
}

/// The products of two poles' nearest and of their farthest distances to
/// the segment `j[lo, hi]`: bounds of `|Δᵢ(jω)|` there. Each product is
/// one square root of the product of squares (two where six moduli were
/// taken: a fifth of the Monte Carlo's time), by [`modulus`] one factor
/// at a time where the squares would leave the floating-point range.
fn nearest_and_farthest(p1: c64, p2: c64, lo: f64, hi: f64) -> (f64, f64) {
    let gap = |q: c64| {
        if q.im < lo {
            lo - q.im
        } else if q.im > hi {
            q.im - hi
        } else {
            0.0
        }
    };
    let near2 = |q: c64| q.re * q.re + gap(q) * gap(q);
    let far2 = |q: c64| q.re * q.re + (q.im - lo).abs().max((q.im - hi).abs()).powi(2);
    let (near, far) = (near2(p1) * near2(p2), far2(p1) * far2(p2));
    let representable = |x: f64| (1e-290..=1e290).contains(&x);
    if representable(near) && representable(far) {
        return (near.sqrt(), far.sqrt());
    }
    let far_one = |q: c64| modulus(q.re, q.im - lo).max(modulus(q.re, q.im - hi));
    (
        distance_to_axis_segment(p1, lo, hi) * distance_to_axis_segment(p2, lo, hi),
        far_one(p1) * far_one(p2),
    )
}

impl IntervalBound for OpenLoopBound<'_> {
    fn sigma(&self, omega: f64) -> Result<f64> {
        closed_loop_sigma(&self.r.kept, self.gain.as_ref(), omega)
    }

    fn bound(&self, c: f64, h: f64) -> Result<(f64, f64)> {
        let (t0, dt) = self.r.t_and_derivative(c64::new(0.0, c));
        // d/dω = j d/ds.
        let slope = dt.scaled(c64::new(0.0, 1.0));
        let g = &self.gain_square;
        let Some(m0_inv) = (g * &t0).plus_identity().inverse_and_determinant().0 else {
            // A closed-loop pole at jc itself.
            return Ok((f64::INFINITY, f64::INFINITY));
        };
        let closed = &t0 * &m0_inv;
        let projector = &Square::identity(self.r.p) - &(&closed * g);
        let at = closed.sigma_max()?;
        let curvature = self.curvature(c - h, c + h);
        let delta = h * slope.frobenius() + 0.5 * h * h * curvature;
        let inv_g = (&m0_inv * g).sigma_max()?;
        let q = delta * inv_g;
        if q.is_nan() || q >= 1.0 {
            return Ok((at, f64::INFINITY));
        }
        let step = (&(&projector * &slope) * &m0_inv).scaled(c64::new(h, 0.0));
        let linear = closed.sigma_at_the_ends(&step)?;
        let remainder = projector.sigma_max()?
            * m0_inv.sigma_max()?
            * (0.5 * h * h * curvature + delta * delta * inv_g / (1.0 - q));
        Ok((at, linear + remainder))
    }

    fn resonances(&self) -> Vec<(f64, f64)> {
        resonances_of(&self.poles)
    }

    /// Above [`clear_of`] the poles, `|tᵢ(jω)| ≤ 4/ω`, so
    /// `‖T‖ ≤ τ = 4Σ‖bᵢ‖²/ω` and `‖T_cl‖ ≤ τ/(1 − ‖G‖τ)`.
    fn tail(&self, level: f64) -> Result<f64> {
        doubling(clear_of(&self.poles), |w| {
            let tau = 4.0 * self.total / w;
            self.gain_norm * tau < 1.0 && tau / (1.0 - self.gain_norm * tau) <= level
        })
    }
}

/// The Frobenius norm, an upper limit of `σmax`.
pub(crate) fn sigma_frobenius(m: MatRef<'_, c64>) -> f64 {
    let mut s = 0.0;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            s += m[(i, j)].norm_sqr();
        }
    }
    s.sqrt()
}

/// How many evaluations the certificate may spend per resonance of the
/// loop before it gives up with a reason.
const EVALUATIONS_PER_RESONANCE: usize = 20_000;

/// [`certify_counting`] at [`Resolution::FULL`], counting nothing.
pub(crate) fn certify(bounds: &impl IntervalBound) -> Result<Norm> {
    certify_counting(bounds, Resolution::FULL, None, None)
}

/// Branch and bound over `[0, ∞)` with `bounds`, after good lower values
/// from the resonances and `resolution.near` (the best one polished by
/// golden section to what the tolerance needs): the largest `σ` found is
/// the norm once every interval's upper limit is within
/// `resolution.tolerance` of it, so no peak can be missed. A peak needs
/// intervals `√tolerance` of its width (the bounds are quadratic in it),
/// so a coarser tolerance costs fewer of them.
///
/// With a `winding`, the argument principle is counted on the same
/// intervals: each is split until both the norm's bound and, below
/// `winding.top`, the argument's hold, so a loop's stability and its norm
/// cost one pass over the line (the `uncertainty` stage's loops; issue
/// 40). The norm is that of the loop as given whatever the count says;
/// stable or not is the caller's to conclude from [`Winding::change`].
/// With `leaves`, the ends of the intervals it settled on are pushed
/// there (a like loop's [`Resolution::start`]).
pub(crate) fn certify_counting(
    bounds: &impl IntervalBound,
    resolution: Resolution<'_>,
    mut winding: Option<&mut Winding>,
    mut leaves: Option<&mut Vec<f64>>,
) -> Result<Norm> {
    let tolerance = resolution.tolerance;
    let evaluations = std::cell::Cell::new(0usize);
    let sigma = |w: f64| {
        evaluations.set(evaluations.get() + 1);
        bounds.sigma(w)
    };
    let mut resonances = bounds.resonances();
    resonances.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut best, mut peak) = first_value(&sigma, &resonances, resolution)?;
    let tail = bounds.tail(best * (1.0 + tolerance))?;
    let reach = winding.as_ref().map_or(0.0, |w| w.top);
    let mut upper = best;
    let edges = first_edges(&resonances, resolution.start, tail, reach);
    let mut stack: Vec<(f64, f64)> = edges.windows(2).map(|e| (e[0], e[1])).collect();
    // A loop whose bounds close needs a few dozen intervals a resonance
    // (`√tolerance` of its width, halved): far more says they will not,
    // and is said at once instead of after minutes.
    let limit = EVALUATIONS_PER_RESONANCE * (resonances.len() + 10);
    while let Some((a, b)) = stack.pop() {
        let counting = winding.is_some() && a < reach;
        // Below the resolution of its end: nothing left to bound there.
        let tiny = b - a <= 1e-15 * b;
        if tiny && !counting {
            continue;
        }
        let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
        let (at_c, u, det) = bounds.bound_and_det(c, h)?;
        evaluations.set(evaluations.get() + 1);
        if at_c > best {
            (best, peak) = (at_c, c);
        }
        let bounded = a >= tail || tiny || u <= best * (1.0 + tolerance);
        let wound = match (&winding, det) {
            (Some(w), Some(d)) if counting => w.holds(d.q),
            _ => true,
        };
        if bounded && wound {
            if a < tail && !tiny {
                upper = upper.max(u);
            }
            if let (Some(w), Some(d), true) = (winding.as_deref_mut(), det, counting) {
                w.take(d.value);
            }
            if let Some(leaves) = leaves.as_deref_mut() {
                leaves.extend([a, b]);
            }
        } else if !wound && h <= 1e-13 * c {
            return Err(Error::numerical(
                "the loop's stability",
                format!(
                    "det(I + K̃T̃) vanishes near {:.6} Hz: a closed-loop pole on the imaginary \
                     axis (the loop is on the edge of stability)",
                    c / (2.0 * PI)
                ),
            ));
        } else {
            stack.push((a, c));
            stack.push((c, b));
        }
        if evaluations.get() > limit {
            return Err(Error::numerical(
                "the fast H∞ norm",
                format!(
                    "the certificate did not close within {limit} evaluations \
                     ({EVALUATIONS_PER_RESONANCE} per resonance): on [{a:.6e}, {b:.6e}] rad/s \
                     its bound is still {u:.6e} against the largest σ found, {best:.6e}; the \
                     interval bounds of this loop are too loose to certify (too many inputs, \
                     or modes too close)"
                ),
            ));
        }
    }
    Ok(Norm {
        value: best,
        upper: upper.max(best),
        peak_rad_s: peak,
        evaluations: evaluations.get(),
    })
}

/// The largest `σ` found before the branch and bound, and where: at the
/// resonances and `resolution.near`, the best polished by golden section.
/// A like loop's certificate to start from ([`Resolution::start`]) has
/// its peak in `near`: the resonances are not evaluated then (a sample
/// whose peak moved to another resonance only starts from a lower value,
/// which its intervals then raise; the resonances were about twenty of a
/// sample's three hundred evaluations).
fn first_value(
    sigma: &impl Fn(f64) -> Result<f64>,
    resonances: &[(f64, f64)],
    resolution: Resolution<'_>,
) -> Result<(f64, f64)> {
    let (mut best, mut peak) = (0.0f64, 0.0);
    let started = !resolution.start.is_empty() && resolution.near.is_some();
    let at_resonances = resonances.iter().map(|r| r.0).filter(|_| !started);
    let seeds = at_resonances.chain(resolution.near);
    for w in seeds.filter(|w| w.is_finite() && *w >= 0.0) {
        let s = sigma(w)?;
        if s > best {
            (best, peak) = (s, w);
        }
    }
    let width = resonances
        .iter()
        .min_by(|a, b| (a.0 - peak).abs().total_cmp(&(b.0 - peak).abs()))
        .map_or(1e-12, |r| r.1)
        .max(1e-12 * peak.max(1.0));
    let (a, b) = ((peak - 4.0 * width).max(0.0), peak + 4.0 * width);
    let w = golden_section_max(sigma, a, b, resolution.tolerance)?;
    let s = sigma(w)?;
    if s > best {
        (best, peak) = (s, w);
    }
    Ok((best, peak))
}

/// The intervals the branch and bound starts from, as their edges: `0`,
/// the tail and the winding's reach, and between them the resonances and
/// octaves above the highest, or a like loop's leaves (`start`) instead.
/// Any edges give the same certificate; the leaves are the ones a like
/// loop settled on, and the sample's own resonances and octaves would
/// only cut them into more intervals to evaluate.
fn first_edges(resonances: &[(f64, f64)], start: &[f64], tail: f64, reach: f64) -> Vec<f64> {
    let end = tail.max(reach);
    let inside = |w: &f64| *w > 0.0 && *w < end;
    let mut edges = vec![0.0, tail, end];
    if reach > 0.0 {
        edges.push(reach);
    }
    if start.is_empty() {
        let mut breaks: Vec<f64> = resonances.iter().map(|r| r.0).filter(inside).collect();
        breaks.sort_by(f64::total_cmp);
        edges.extend(octaves(breaks.last().copied(), end));
        edges.extend(breaks);
    } else {
        edges.extend(start.iter().copied().filter(inside));
    }
    edges.sort_by(f64::total_cmp);
    edges.dedup();
    edges
}

/// Where `f` peaks on `[a, b]` by golden section (`f` is taken unimodal
/// there; a wrong guess only costs a lower starting value). Each step
/// keeps one of its two probes for the next, so a step costs one
/// evaluation; the search ends when the bracket is down to the resolution
/// of its midpoint or to `tolerance` of its first width (near a smooth
/// peak `σ` then lies within about `tolerance²` of the top, far inside
/// the certificate's `tolerance`), or after 60 steps (a bracket 3·10⁻¹³
/// of its width).
fn golden_section_max(
    f: &impl Fn(f64) -> Result<f64>,
    a: f64,
    b: f64,
    tolerance: f64,
) -> Result<f64> {
    let width = b - a;
    let done = |a: f64, b: f64| {
        b - a <= (4.0 * f64::EPSILON * (0.5 * (a + b)).abs()).max(tolerance * width)
    };
    Ok(crate::search::golden_max(f, (a, b), done, 60)?.midpoint())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-root products against the moduli taken one at a time, for
    /// a resonant pair, an over-damped pair, a segment through a pole's
    /// height, and poles whose squares leave the range (the fallback).
    #[test]
    fn nearest_and_farthest_are_the_products_of_the_distances() {
        let far_one =
            |q: c64, lo: f64, hi: f64| modulus(q.re, q.im - lo).max(modulus(q.re, q.im - hi));
        let pair = |re: f64, im: f64| (c64::new(re, im), c64::new(re, -im));
        let cases = [
            (pair(-0.5, 300.0), 250.0, 290.0),
            (pair(-0.5, 300.0), 299.0, 301.0),
            ((c64::new(-1e3, 0.0), c64::new(-1e5, 0.0)), 0.0, 10.0),
            (pair(-1e-150, 1e-150), 0.0, 1e-150),
            (pair(-1e150, 1e150), 1e149, 2e149),
        ];
        for ((p1, p2), lo, hi) in cases {
            let (near, far) = nearest_and_farthest(p1, p2, lo, hi);
            let want_near =
                distance_to_axis_segment(p1, lo, hi) * distance_to_axis_segment(p2, lo, hi);
            let want_far = far_one(p1, lo, hi) * far_one(p2, lo, hi);
            crate::assert_close!(
                near,
                want_near,
                eps_n = 4,
                scale = want_near,
                "{p1} {lo} {hi}"
            );
            crate::assert_close!(far, want_far, eps_n = 4, scale = want_far, "{p1} {lo} {hi}");
        }
    }

    #[test]
    fn golden_section_finds_a_resonance_peak_with_one_evaluation_per_step() {
        // |1/(1 − x² + 2jζx)| peaks at x = √(1 − 2ζ²), to the square root of
        // the rounding a flat top allows.
        for zeta in [0.3, 1e-2, 1e-4] {
            let calls = std::cell::Cell::new(0);
            let f = |x: f64| {
                calls.set(calls.get() + 1);
                Ok(1.0 / ((1.0 - x * x).powi(2) + (2.0 * zeta * x).powi(2)).sqrt())
            };
            let want = (1.0 - 2.0 * zeta * zeta).sqrt();
            let got = golden_section_max(&f, want - 3.0 * zeta, want + 2.0 * zeta, 0.0).unwrap();
            crate::assert_close!(got, want, abs = 4.0 * f64::EPSILON.sqrt() * zeta);
            assert!(calls.get() <= 62, "{} evaluations", calls.get());
        }
    }

    #[test]
    fn the_hessenberg_transfer_is_the_dense_one() {
        let mut next = crate::testing::uniform(5);
        for (n, p) in [(1, 1), (2, 1), (7, 2), (40, 3)] {
            let a = Mat::from_fn(n, n, |i, j| next() - if i == j { 3.0 } else { 0.0 });
            let b = Mat::from_fn(n, p, |_, _| next());
            let c = Mat::from_fn(p, n, |_, _| next());
            let form = HessenbergForm::new(a.as_ref(), b.as_ref(), c.as_ref());
            assert!((0..n).all(|i| (0..i.saturating_sub(1)).all(|j| form.h[(i, j)] == 0.0)));
            for w in [0.0, 0.3, 2.0, 50.0] {
                let (fast, dense) = (
                    form.transfer(w),
                    transfer(a.as_ref(), b.as_ref(), c.as_ref(), w),
                );
                let size = sigma_frobenius(dense.as_ref());
                let off = sigma_frobenius((&fast - &dense).as_ref());
                assert!(
                    off <= 100.0 * n as f64 * f64::EPSILON * size,
                    "n={n} ω={w}: {off:e} of {size:e}"
                );
            }
        }
    }

    /// Interval bounds that never tighten (2 against a σ of 1 everywhere):
    /// the certificate must give up with its reason after its allowance of
    /// evaluations, not run for minutes as it did at 5 million.
    struct NeverCloses;

    impl IntervalBound for NeverCloses {
        fn sigma(&self, _: f64) -> Result<f64> {
            Ok(1.0)
        }
        fn bound(&self, _: f64, _: f64) -> Result<(f64, f64)> {
            Ok((1.0, 2.0))
        }
        fn resonances(&self) -> Vec<(f64, f64)> {
            vec![(1.0, 0.1), (3.0, 0.1)]
        }
        fn tail(&self, _: f64) -> Result<f64> {
            Ok(10.0)
        }
    }

    #[test]
    fn a_certificate_that_cannot_close_fails_fast_with_its_reason() {
        let e = certify(&NeverCloses).unwrap_err().to_string();
        let limit = EVALUATIONS_PER_RESONANCE * 12;
        assert!(
            e.contains(&format!("did not close within {limit} evaluations")),
            "{e}"
        );
        assert!(
            e.contains("its bound is still 2.000000e0 against the largest σ found, 1.000000e0"),
            "{e}"
        );
    }

    #[test]
    fn slicot_ab13dd_example() {
        // SLICOT AB13DD documentation example: three lightly damped
        // oscillators, B = [1 0 1 0 1 0]ᵀ, C = Bᵀ, D = 0.
        let mut a = Mat::<f64>::zeros(6, 6);
        for (k, (stiff, damp)) in [(0.5, 2e-4), (1.0, 2e-5), (2.0, 2e-6)].iter().enumerate() {
            a[(2 * k, 2 * k + 1)] = 1.0;
            a[(2 * k + 1, 2 * k)] = -stiff;
            a[(2 * k + 1, 2 * k + 1)] = -damp;
        }
        let b = Mat::from_fn(6, 1, |i, _| if i % 2 == 0 { 1.0 } else { 0.0 });
        let c = b.transpose().to_owned();
        let n = reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        crate::assert_close!(n.value, 5.000000001e5, rel = 1e-9, "{n:?}");
        // At ω = 1.414213562 rad/s (√2, the third oscillator).
        crate::assert_close!(n.peak_rad_s, std::f64::consts::SQRT_2, abs = 1e-8, "{n:?}");
        assert!(n.upper >= n.value && n.upper <= n.value * (1.0 + 3.0 * TOLERANCE));
    }

    fn both(l: &ModalLoop, g: &Mat<f64>) -> (Norm, Norm) {
        let fast = fast_norm(l, g.as_ref()).unwrap();
        let (a, b, c) = first_order(l, g.as_ref());
        let reference = reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        (fast, reference)
    }

    #[test]
    fn fast_and_reference_agree_on_random_collocated_loops() {
        for (seed, (n, p, zeta)) in [
            (8, 1, 0.01),
            (12, 1, 0.002),
            (6, 2, 0.02),
            (10, 2, 0.005),
            (5, 3, 0.05),
        ]
        .into_iter()
        .enumerate()
        {
            let l = crate::testing::beam_like(n, p, zeta, seed as u64 + 1);
            let gamma0 =
                crate::control::hinf::hinf_bound(l.bound_matrix().unwrap().as_ref()).unwrap();
            for fraction in [1.0, 0.5, 0.1] {
                let g = if fraction == 1.0 {
                    Mat::zeros(p, p)
                } else {
                    crate::control::hinf::static_gain(
                        l.damping().as_ref(),
                        l.input.as_ref(),
                        fraction * gamma0,
                    )
                    .unwrap()
                };
                let (fast, reference) = both(&l, &g);
                crate::assert_close!(
                    fast.value,
                    reference.value,
                    rel = 1e-6,
                    "n={n} p={p} γ/γ0={fraction}: {fast:?} vs {reference:?}"
                );
                assert!(
                    fast.upper <= fast.value * (1.0 + 2.0 * TOLERANCE)
                        && fast.upper >= reference.value * (1.0 - 1e-9)
                );
                // The bound certifies the closed loop.
                assert!(
                    fast.value <= fraction * gamma0 * (1.0 + 1e-9),
                    "{fast:?} above γ = {}",
                    fraction * gamma0
                );
            }
        }
    }

    fn gains_for(l: &ModalLoop) -> Vec<Mat<f64>> {
        let gamma0 = crate::control::hinf::hinf_bound(l.bound_matrix().unwrap().as_ref()).unwrap();
        let mut gains = vec![l.no_gain()];
        for fraction in [0.5, 0.1, 0.02] {
            gains.push(
                crate::control::hinf::static_gain(
                    l.damping().as_ref(),
                    l.input.as_ref(),
                    fraction * gamma0,
                )
                .unwrap(),
            );
        }
        gains
    }

    fn assert_certified(fast: &Norm, reference: &Norm, what: &str) {
        crate::assert_close!(
            fast.value,
            reference.value,
            rel = 1e-6,
            "{what}: {fast:?} vs {reference:?}"
        );
        assert!(
            fast.upper <= fast.value * (1.0 + 2.0 * TOLERANCE)
                && fast.upper >= reference.value * (1.0 - 1e-9),
            "{what}: {fast:?} vs {reference:?}"
        );
    }

    #[test]
    fn the_open_loop_certificate_agrees_with_the_reference() {
        for (seed, (n, p, zeta)) in [(8, 1, 0.01), (12, 1, 0.002), (10, 2, 0.005), (5, 3, 0.05)]
            .into_iter()
            .enumerate()
        {
            let l = crate::testing::beam_like(n, p, zeta, seed as u64 + 1);
            for g in gains_for(&l) {
                let r = Reduced::new(&l).unwrap();
                let flat: Vec<f64> = (0..p * p).map(|k| g[(k / p, k % p)]).collect();
                let bounds = OpenLoopBound::new(&r, &flat).unwrap();
                let fast = certify(&bounds).unwrap();
                let (a, b, c) = first_order(&l, g.as_ref());
                let reference = reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
                assert_certified(&fast, &reference, &format!("n={n} p={p}"));
            }
        }
    }

    #[test]
    fn a_cluster_of_over_damped_poles_is_certified() {
        // Regression: at 1000 elements with every mode kept, the slow
        // poles of the over-damped modes form a numerically multiple
        // cluster; the roots found for it failed the residue identities
        // ("a pole was lost"), and so did the dense eigenvalues.
        for p in [1, 2] {
            let l = crate::testing::rayleigh_beam(120, p);
            let r = Reduced::new(&l).unwrap();
            assert!(crowded(&open_loop_poles(&r)), "the fixture has its cluster");
            for g in gains_for(&l) {
                let (fast, reference) = both(&l, &g);
                assert_certified(&fast, &reference, &format!("120 modes, {p} pairs"));
            }
        }
    }

    #[test]
    fn the_tails_start_where_every_pole_is_half_a_frequency_away() {
        // Regression: the tails started at twice the largest modulus, which
        // the fast poles of over-damped modes put at 1e14 rad/s on a
        // 3000-element loop; every certificate ran its octaves up to there.
        let poles = [
            c64::new(-1e13, 0.0),
            c64::new(-5.0, 0.0),
            c64::new(-0.1, 300.0),
            c64::new(-0.1, -300.0),
            c64::new(-3.0, -1e4),
            c64::new(2.0, 7e3),
        ];
        let from = clear_of(&poles);
        assert_eq!(from, 2e4);
        for k in 0..400 {
            let w = from * 1.1f64.powi(k);
            let nearest = poles
                .iter()
                .map(|p| (c64::new(0.0, w) - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest >= 0.5 * w, "ω = {w:e}: {nearest:e}");
        }
        let l = crate::testing::rayleigh_beam(120, 1);
        let poles = open_loop_poles(&Reduced::new(&l).unwrap());
        assert!(clear_of(&poles) < 1e-3 * largest_modulus(&poles));
    }

    #[test]
    fn a_gain_rounded_below_semidefinite_needs_no_dense_poles() {
        // A gain whose symmetric part is −1e-18·I, rounding of a
        // semidefinite one, still certifies the loop stable by structure.
        let l = crate::testing::beam_like(6, 2, 0.01, 9);
        let r = Reduced::new(&l).unwrap();
        let g = Mat::from_fn(2, 2, |a, b| if a == b { -1e-18 } else { 0.0 });
        assert!(structurally_stable(&r, g.as_ref()).unwrap());
        let g = Mat::from_fn(2, 2, |a, b| if a == b { -1e3 } else { 0.0 });
        assert!(!structurally_stable(&r, g.as_ref()).unwrap());
    }

    #[test]
    fn near_undamped_modes_are_not_missed() {
        let l = crate::testing::beam_like(10, 1, 1e-6, 42);
        let (fast, reference) = both(&l, &Mat::zeros(1, 1));
        crate::assert_close!(
            fast.value,
            reference.value,
            rel = 1e-6,
            "{fast:?} vs {reference:?}"
        );
    }

    #[test]
    fn an_unstable_loop_is_a_verdict_not_a_number() {
        let l = crate::testing::beam_like(4, 1, 0.01, 3);
        // Positive feedback strong enough to undo the damping: D + g·bbᵀ
        // is indefinite.
        let g = Mat::from_fn(1, 1, |_, _| -1000.0);
        let e = fast_norm(&l, g.as_ref()).unwrap_err().to_string();
        assert!(e.contains("unstable"), "{e}");
        let (a, b, c) = first_order(&l, g.as_ref());
        let e = reference_norm(a.as_ref(), b.as_ref(), c.as_ref())
            .unwrap_err()
            .to_string();
        assert!(e.contains("unstable"), "{e}");
    }
}
