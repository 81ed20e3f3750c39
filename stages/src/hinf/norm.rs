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
//! `det(I + G T(s))`, followed from the open-loop poles as the gain grows
//! from 0 (each step a few Newton iterations on `p×p` matrices); from them
//! and the null vectors of `I + G T(pₖ)` come the residues of
//! `T_cl(s) = Σₖ Rₖ/(s − pₖ)`. Two identities certify that no pole was
//! lost or found twice: `Σₖ Rₖ = B0ᵀB0` (the behaviour at infinity) and
//! `Σₖ Rₖ/pₖ = T_cl(0) = 0`. The residues then bound `σmax(T_cl(jω))` on
//! any frequency interval (its value at the midpoint plus a Lipschitz
//! term), and branch and bound over `[0, ∞)` certifies that the largest
//! value found is the norm to a stated tolerance: no peak can be missed.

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
fn transfer(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>, omega: f64) -> Mat<c64> {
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

/// The modes the pairs move, with their inputs; the others cancel from
/// every transfer function.
struct Reduced {
    omega: Vec<f64>,
    zeta: Vec<f64>,
    /// A row per kept mode.
    b: Vec<Vec<f64>>,
    p: usize,
}

impl Reduced {
    fn new(l: &ModalLoop) -> Self {
        let p = l.pairs();
        let rows: Vec<usize> = (0..l.modes.len())
            .filter(|&i| (0..p).any(|a| l.input[(i, a)] != 0.0))
            .collect();
        Reduced {
            omega: rows.iter().map(|&i| l.modes[i].omega).collect(),
            zeta: rows.iter().map(|&i| l.modes[i].zeta).collect(),
            b: rows
                .iter()
                .map(|&i| (0..p).map(|a| l.input[(i, a)]).collect())
                .collect(),
            p,
        }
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

/// `(I + λ G T(s))` and the Newton step for `det(I + λ G T(s)) = 0`:
/// `−1/tr((I + λGT)⁻¹ λ G T')`.
fn newton_step(r: &Reduced, g: &[f64], lambda: f64, s: c64) -> Option<c64> {
    let p = r.p;
    let (t, dt) = r.t_and_derivative(s);
    let mut m = vec![c64::new(0.0, 0.0); p * p];
    let mut gdt = vec![c64::new(0.0, 0.0); p * p];
    for a in 0..p {
        for c in 0..p {
            for k in 0..p {
                m[a * p + c] += t[k * p + c] * (lambda * g[a * p + k]);
                gdt[a * p + c] += dt[k * p + c] * (lambda * g[a * p + k]);
            }
        }
        m[a * p + a] += 1.0;
    }
    if p == 1 {
        // det = 1 + λgT: the step is −(1 + λgT)/(λgT').
        return Some(-m[0] / gdt[0]);
    }
    let inv = small_inverse(&m, p)?;
    let mut trace = c64::new(0.0, 0.0);
    for a in 0..p {
        for k in 0..p {
            trace += inv[a * p + k] * gdt[k * p + a];
        }
    }
    Some(-trace.inv())
}

/// The closed-loop poles, followed from the open-loop ones as the gain
/// scales from 0 to `g`.
fn closed_loop_poles(r: &Reduced, g: &[f64]) -> Result<Vec<c64>> {
    let mut poles: Vec<c64> = Vec::new();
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
    if g.iter().all(|&v| v == 0.0) {
        return Ok(poles);
    }
    let converge = |lambda: f64, start: c64| -> Option<c64> {
        let mut s = start;
        for _ in 0..30 {
            let step = newton_step(r, g, lambda, s)?;
            if !(step.re.is_finite() && step.im.is_finite()) {
                return None;
            }
            s += step;
            if step.norm() <= 1e-14 * s.norm() {
                return Some(s);
            }
        }
        None
    };
    let (mut lambda, mut dl) = (0.0f64, 1e-4f64);
    let mut previous: Option<(f64, Vec<c64>)> = None;
    let mut steps = 0;
    while lambda < 1.0 {
        steps += 1;
        if steps > 100_000 || dl < 1e-14 {
            return Err(Error::numerical(
                "the closed-loop poles",
                "the continuation in the gain did not reach the full gain",
            ));
        }
        let next = (lambda + dl).min(1.0);
        // Predict: the first step from a pole by its residue (1 + λ tr(G R)/(s − p) = 0),
        // later ones by extrapolating the last two points.
        let predicted: Vec<c64> = match &previous {
            Some((l0, p0)) => poles
                .iter()
                .zip(p0)
                .map(|(&s1, &s0)| s1 + (s1 - s0) * ((next - lambda) / (lambda - l0)))
                .collect(),
            None => poles
                .iter()
                .enumerate()
                .map(|(k, &pk)| {
                    // The mode's other pole, and its input's loop gain bᵀGb.
                    let (mode, other) = (k / 2, poles[k ^ 1]);
                    let b = &r.b[mode];
                    let bgb: f64 = (0..r.p)
                        .flat_map(|a| (0..r.p).map(move |c| (a, c)))
                        .map(|(a, c)| b[a] * g[a * r.p + c] * b[c])
                        .sum();
                    let split = pk - other;
                    if split.norm() <= 1e-9 * pk.norm() {
                        // A critically damped mode: Newton from nearby.
                        pk * (1.0 + 1e-6)
                    } else {
                        pk - pk / split * (bgb * next)
                    }
                })
                .collect(),
        };
        let corrected: Option<Vec<c64>> = predicted
            .iter()
            .zip(&poles)
            .map(|(&guess, &from)| {
                let s = converge(next, guess)?;
                // A step that moves a pole further than a tenth of its
                // distance to the nearest other pole may have jumped paths.
                let nearest = poles
                    .iter()
                    .filter(|&&q| q != from)
                    .map(|&q| (q - from).norm())
                    .fold(f64::INFINITY, f64::min);
                ((s - from).norm() <= 0.1 * nearest.min(from.norm())).then_some(s)
            })
            .collect();
        match corrected {
            Some(c) => {
                previous = Some((lambda, std::mem::replace(&mut poles, c)));
                lambda = next;
                dl *= 1.5;
            }
            None => {
                dl *= 0.25;
            }
        }
    }
    Ok(poles)
}

/// The exact `σmax(T_cl(jω))` by the low-rank closed-loop formula.
fn closed_loop_sigma(l: &ModalLoop, gain: MatRef<'_, f64>, omega: f64) -> Result<f64> {
    sigma_max(l.closed_loop(gain, omega).as_ref())
}

/// The certified norm of `loop_` closed by `gain` (see the module notes).
pub fn fast_norm(loop_: &ModalLoop, gain: MatRef<'_, f64>) -> Result<Norm> {
    let r = Reduced::new(loop_);
    let p = r.p;
    if r.omega.is_empty() {
        return Err(Error::numerical(
            "the H∞ norm",
            "the pairs move no mode: the loop's transfer function is zero",
        ));
    }
    let g: Vec<f64> = (0..p * p).map(|k| gain[(k / p, k % p)]).collect();
    let poles = closed_loop_poles(&r, &g)?;
    if let Some(pk) = poles.iter().find(|pk| pk.re >= 0.0) {
        return Err(unstable(*pk));
    }
    // Residues Rₖ = pₖ wₖwₖᵀ/nₖ with wₖ = Bᵀvₖ, vₖ = Δ(pₖ)⁻¹ B zₖ and zₖ
    // the null vector of I + G T(pₖ); kept as (scale, w) for the bound.
    let mut residues: Vec<(c64, Vec<c64>)> = Vec::with_capacity(poles.len());
    for (k, &pk) in poles.iter().enumerate() {
        // A pole the feedback leaves where it was (no gain at all, or a
        // mode the gain does not see) keeps its open-loop residue
        // `pₖ bbᵀ/(pₖ − p̄ₖ)`, taken from the pair it started in; the
        // formula below would divide by its zero `Δᵢ(pₖ)`.
        let (mode, partner) = (k / 2, poles[k ^ 1]);
        let (om, ze) = (r.omega[mode], r.zeta[mode]);
        let own = pk * pk + pk * (2.0 * ze * om) + om * om;
        if own.norm() <= 1e-10 * (om * om) && (pk - partner).norm() > 1e-9 * pk.norm() {
            residues.push((
                pk / (pk - partner),
                r.b[mode].iter().map(|&b| c64::new(b, 0.0)).collect(),
            ));
            continue;
        }
        let z = null_vector(&r, &g, pk)?;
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
    // The identities: Σ Rₖ = BᵀB and Σ Rₖ/pₖ = 0.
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
    if !(off <= 1e-8 * scale && zero <= 1e-8 * size_over) {
        return Err(Error::numerical(
            "the fast H∞ norm",
            format!(
                "the closed-loop poles do not account for the loop (residue identities off by {:.1e} and {:.1e}): a pole was lost",
                off / scale,
                zero / size_over
            ),
        ));
    }
    let weights: Vec<f64> = residues
        .iter()
        .map(|(f, w)| f.norm() * w.iter().map(|v| v.norm_sqr()).sum::<f64>())
        .collect();
    certify(loop_, gain, &poles, &weights)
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

/// Branch and bound over `[0, ∞)` with `σ(ω) ≤ σ(c) + h Σₖ ‖Rₖ‖/(dₖ |jc − pₖ|)`
/// on `[c − h, c + h]` (`dₖ` the interval's distance to `pₖ`).
fn certify(l: &ModalLoop, gain: MatRef<'_, f64>, poles: &[c64], weights: &[f64]) -> Result<Norm> {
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
            .filter(|p| (p.im - peak).abs() < 1e-9 * peak.max(1.0))
            .map(|p| p.re.abs())
            .fold(0.0, f64::max)
            .max(1e-12 * peak.max(1.0));
        let (mut a, mut b) = ((peak - 4.0 * width).max(0.0), peak + 4.0 * width);
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..100 {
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
    let bound = |c: f64, h: f64, at_c: f64| -> f64 {
        let (lo, hi) = (c - h, c + h);
        at_c + h * poles
            .iter()
            .zip(weights)
            .map(|(p, wk)| {
                let gap = if p.im < lo {
                    lo - p.im
                } else if p.im > hi {
                    p.im - hi
                } else {
                    0.0
                };
                let d = (p.re * p.re + gap * gap).sqrt();
                let at = (p.re * p.re + (c - p.im).powi(2)).sqrt();
                wk / (d * at)
            })
            .sum::<f64>()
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
        let at_c = sigma(c)?;
        if at_c > best {
            (best, peak) = (at_c, c);
        }
        let u = bound(c, h, at_c);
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
        assert!((n.peak_rad_s - std::f64::consts::SQRT_2).abs() < 1e-8, "{n:?}");
        assert!(n.upper >= n.value && n.upper <= n.value * (1.0 + 3.0 * TOLERANCE));
    }

    fn beam_like(n: usize, p: usize, zeta: f64, seed: u64) -> ModalLoop {
        let mut state = seed;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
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
