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
//! `O(modes²)` on `p×p` matrices (the dense eigenvalues of the first-order
//! matrix if it does not settle); from them and the null vectors of
//! `I + G T(pₖ)` come the residues of
//! `T_cl(s) = Σₖ Rₖ/(s − pₖ)`. Two identities certify that no pole was
//! lost or found twice: `Σₖ Rₖ = B0ᵀB0` (the behaviour at infinity) and
//! `Σₖ Rₖ/pₖ = T_cl(0) = 0`. The residues then bound `σmax(T_cl(jω))` on
//! any frequency interval (by its value and slope at the midpoint and a
//! curvature term), and branch and bound over `[0, ∞)` certifies that
//! the largest value found is the norm to a stated tolerance: no peak can
//! be missed.

use super::ModalLoop;
use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};

/// An H∞ norm and where it peaks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

fn sigma_max(t: MatRef<'_, c64>) -> Result<f64> {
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
    let sigma = |w: f64| sigma_max(transfer(a, b, c, w).as_ref());
    // The most lightly damped pole: largest |Im λ / (Re λ |λ|)|.
    let lightest = poles
        .iter()
        .max_by(|x, y| {
            let r = |p: &c64| (p.im / (p.re * p.norm())).abs();
            r(x).total_cmp(&r(y))
        })
        .map_or(0.0, |p| if p.im == 0.0 { p.norm() } else { p.im.abs() });
    let (mut lower, mut peak) = (sigma(0.0)?, 0.0);
    let at = sigma(lightest)?;
    if at > lower {
        (lower, peak) = (at, lightest);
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
struct Reduced {
    omega: Vec<f64>,
    zeta: Vec<f64>,
    /// A row per kept mode.
    b: Vec<Vec<f64>>,
    p: usize,
    /// The kept modes as a loop of their own.
    kept: ModalLoop,
    /// What the left-out modes can add to any norm.
    dropped: f64,
}

impl Reduced {
    fn new(l: &ModalLoop) -> Result<Self> {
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
            (0..l.modes.len()).partition(|&i| share(i) > 1e-13 * total);
        let kept = ModalLoop::new(
            rows.iter().map(|&i| l.modes[i]).collect(),
            Mat::from_fn(rows.len(), p, |k, a| l.input[(rows[k], a)]),
        )?;
        Ok(Reduced {
            omega: rows.iter().map(|&i| l.modes[i].omega).collect(),
            zeta: rows.iter().map(|&i| l.modes[i].zeta).collect(),
            b: rows
                .iter()
                .map(|&i| (0..p).map(|a| l.input[(i, a)]).collect())
                .collect(),
            p,
            kept,
            dropped: left.iter().map(|&i| share(i)).sum(),
        })
    }

    /// `T(s)` and `T'(s)`, row-major `p×p`.
    fn t_and_derivative(&self, s: c64) -> (Vec<c64>, Vec<c64>) {
        let p = self.p;
        let (mut t, mut dt) = (
            vec![c64::new(0.0, 0.0); p * p],
            vec![c64::new(0.0, 0.0); p * p],
        );
        for ((w, z), b) in self.omega.iter().zip(&self.zeta).zip(&self.b) {
            let q = s * s + s * (2.0 * z * w) + w * w;
            let r = q.inv();
            let (f, df) = (s * r, (c64::new(w * w, 0.0) - s * s) * r * r);
            for a in 0..p {
                for c in 0..p {
                    let bb = b[a] * b[c];
                    t[a * p + c] += f * bb;
                    dt[a * p + c] += df * bb;
                }
            }
        }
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
                m[a * p + c] += t[k * p + c] * g[a * p + k];
                gdt[a * p + c] += dt[k * p + c] * g[a * p + k];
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
fn open_loop_poles(r: &Reduced) -> Vec<c64> {
    let mut poles = Vec::with_capacity(2 * r.omega.len());
    for (&w, &z) in r.omega.iter().zip(&r.zeta) {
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
    // Aberth's roots if they account for the loop, else the dense route:
    // the kept loop's first-order matrix's eigenvalues.
    let fast = closed_loop_poles(&r, &g).and_then(|poles| {
        let residues = residues(&r, &g, &poles).ok()?;
        Some((poles, residues))
    });
    let (poles, residues) = match fast {
        Some(found) => found,
        None => {
            let (a, _, _) = first_order(&r.kept, gain);
            let poles = a
                .eigenvalues()
                .map_err(|e| Error::numerical("the closed-loop poles", format!("{e:?}")))?;
            let residues = residues(&r, &g, &poles)?;
            (poles, residues)
        }
    };
    if let Some(pk) = poles.iter().find(|pk| pk.re >= 0.0) {
        return Err(unstable(*pk));
    }
    let mut norm = certify(&r.kept, gain, &poles, &residues)?;
    norm.upper += r.dropped;
    Ok(norm)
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
        let mut v: c64 = (0..p).map(|k| t[k * p + c] * g[a * p + k]).sum();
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

/// Branch and bound over `[0, ∞)`. On `[c − h, c + h]`, Taylor's theorem
/// with the residues gives `σ(ω) ≤ max(σ(T(c) ± h T'(c))) + ½h² Σₖ 2‖Rₖ‖/dₖ³`
/// (`σ` of an affine function is convex, so its largest value is at an
/// end; `dₖ` is the interval's distance to `pₖ`, and `2‖Rₖ‖/dₖ³` bounds
/// that pole's part of `|T''|`). The bound closes on `σ` quadratically in
/// `h`, so a peak needs intervals only `√tolerance` of its width fine.
fn certify(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    poles: &[c64],
    residues: &[(c64, Vec<c64>)],
) -> Result<Norm> {
    let p = l.pairs();
    let weights: Vec<f64> = residues
        .iter()
        .map(|(f, w)| f.norm() * w.iter().map(|v| v.norm_sqr()).sum::<f64>())
        .collect();
    let evaluations = std::cell::Cell::new(0usize);
    let sigma = |w: f64| {
        evaluations.set(evaluations.get() + 1);
        closed_loop_sigma(l, gain, w)
    };
    let top = poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
    // Good lower values first: at each resonance, polished by golden section.
    let (mut best, mut peak) = (0.0f64, 0.0);
    let mut breaks: Vec<f64> = poles.iter().filter(|p| p.im > 0.0).map(|p| p.im).collect();
    breaks.sort_by(f64::total_cmp);
    for &w in &breaks {
        let s = sigma(w)?;
        if s > best {
            (best, peak) = (s, w);
        }
    }
    {
        let width = poles
            .iter()
            .filter(|p| p.im > 0.0)
            .min_by(|a, b| (a.im - peak).abs().total_cmp(&(b.im - peak).abs()))
            .map_or(1e-12, |p| p.re.abs())
            .max(1e-12 * peak.max(1.0));
        let (mut a, mut b) = ((peak - 4.0 * width).max(0.0), peak + 4.0 * width);
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..60 {
            let (c, d) = (b - ratio * (b - a), a + ratio * (b - a));
            if sigma(c)? > sigma(d)? {
                b = d;
            } else {
                a = c;
            }
        }
        let w = 0.5 * (a + b);
        let s = sigma(w)?;
        if s > best {
            (best, peak) = (s, w);
        }
    }
    let bound = |c: f64, h: f64| -> Result<(f64, f64)> {
        let t = l.closed_loop(gain, c);
        evaluations.set(evaluations.get() + 1);
        let jc = c64::new(0.0, c);
        let mut slope = Mat::<c64>::zeros(p, p);
        let mut curvature = 0.0;
        let (lo, hi) = (c - h, c + h);
        for ((pk, (f, w)), wk) in poles.iter().zip(residues).zip(&weights) {
            let d = jc - pk;
            // d/dω of Rₖ/(jω − pₖ) is −j Rₖ/(jω − pₖ)².
            let scale = -c64::new(0.0, 1.0) * *f / (d * d);
            for a in 0..p {
                for b in 0..p {
                    slope[(a, b)] += scale * w[a] * w[b];
                }
            }
            let gap = if pk.im < lo {
                lo - pk.im
            } else if pk.im > hi {
                pk.im - hi
            } else {
                0.0
            };
            let dist = (pk.re * pk.re + gap * gap).sqrt();
            curvature += 2.0 * wk / (dist * dist * dist);
        }
        let at = sigma_max(t.as_ref())?;
        let step = Mat::from_fn(p, p, |a, b| slope[(a, b)] * h);
        let plus = sigma_max((&t + &step).as_ref())?;
        let minus = sigma_max((&t - &step).as_ref())?;
        Ok((at, plus.max(minus) + 0.5 * h * h * curvature))
    };
    // The tail [W, ∞): |jω − pₖ| ≥ ω/2 there when W ≥ 2 max|pₖ|.
    let total: f64 = weights.iter().sum();
    let mut tail = 2.0 * top;
    while 2.0 * total / tail > best * (1.0 + TOLERANCE) {
        tail *= 2.0;
        if !tail.is_finite() {
            return Err(Error::numerical(
                "the fast H∞ norm",
                "the tail bound does not close",
            ));
        }
    }
    let mut upper = best;
    let mut edges = vec![0.0];
    edges.extend(breaks.iter().copied().filter(|&w| w < tail));
    edges.push(tail);
    let mut stack: Vec<(f64, f64)> = edges.windows(2).map(|e| (e[0], e[1])).collect();
    while let Some((a, b)) = stack.pop() {
        if b - a <= 1e-15 * b {
            continue;
        }
        let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
        let (at_c, u) = bound(c, h)?;
        if at_c > best {
            (best, peak) = (at_c, c);
        }
        if u <= best * (1.0 + TOLERANCE) {
            upper = upper.max(u);
        } else {
            stack.push((a, c));
            stack.push((c, b));
        }
        if evaluations.get() > 5_000_000 {
            return Err(Error::numerical(
                "the fast H∞ norm",
                "the certificate did not close within 5 million evaluations",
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Mode;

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
        assert!((n.value / 5.000000001e5 - 1.0).abs() < 1e-9, "{n:?}");
        // At ω = 1.414213562 rad/s (√2, the third oscillator).
        assert!(
            (n.peak_rad_s - std::f64::consts::SQRT_2).abs() < 1e-8,
            "{n:?}"
        );
        assert!(n.upper >= n.value && n.upper <= n.value * (1.0 + 3.0 * TOLERANCE));
    }

    fn beam_like(n: usize, p: usize, zeta: f64, seed: u64) -> ModalLoop {
        let mut next = crate::testing::uniform(seed);
        let modes = (1..=n)
            .map(|i| Mode {
                omega: 70.0 * (i * i) as f64 * (1.0 + 0.1 * next()),
                zeta: zeta * (1.0 + 0.5 * next()),
            })
            .collect();
        ModalLoop::new(modes, Mat::from_fn(n, p, |_, _| next())).unwrap()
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
            let l = beam_like(n, p, zeta, seed as u64 + 1);
            let gamma0 = super::super::hinf_bound(l.bound_matrix().unwrap().as_ref()).unwrap();
            for fraction in [1.0, 0.5, 0.1] {
                let g = if fraction == 1.0 {
                    Mat::zeros(p, p)
                } else {
                    super::super::static_gain(
                        l.damping().as_ref(),
                        l.input.as_ref(),
                        fraction * gamma0,
                    )
                    .unwrap()
                };
                let (fast, reference) = both(&l, &g);
                assert!(
                    (fast.value / reference.value - 1.0).abs() < 1e-6,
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

    #[test]
    fn near_undamped_modes_are_not_missed() {
        let l = beam_like(10, 1, 1e-6, 42);
        let (fast, reference) = both(&l, &Mat::zeros(1, 1));
        assert!(
            (fast.value / reference.value - 1.0).abs() < 1e-6,
            "{fast:?} vs {reference:?}"
        );
    }

    #[test]
    fn an_unstable_loop_is_a_verdict_not_a_number() {
        let l = beam_like(4, 1, 0.01, 3);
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
