//! The continuous algebraic Riccati equation `AᵀX + XA − XRX + Q = 0`
//! (`R`, `Q` symmetric), solved for its stabilizing solution through the
//! stable invariant subspace of the Hamiltonian `H = [[A, −R], [−Q, −Aᵀ]]`.
//!
//! The subspace comes from the matrix sign function, by Newton's iteration
//! `Z ← (cZ + (cZ)⁻¹)/2` with Byers' determinant scaling `c = |det Z|^(−1/2n)`
//! (Byers, *Solving the algebraic Riccati equation with the matrix sign
//! function*, Linear Algebra Appl. 85, 1987): with `S = sign(H)`, the
//! stabilizing `X` solves `[S₁₂; S₂₂ + I] X = −[S₁₁ + I; S₂₁]`, taken in
//! the least-squares sense. The iteration needs no Schur form (faer's is
//! not public) and converges quadratically once scaled.
//!
//! Nothing is trusted unchecked: an `H` with eigenvalues on or near the
//! imaginary axis (no stabilizing solution, or a γ too small in H∞
//! synthesis) is refused with an error, and every solution is checked for
//! symmetry, its relative residual and the stability of `A − RX`.
//! The dynamic H∞ synthesis ([`crate::control::dynamic`]) solves two of
//! these per γ.

use crate::error::{Error, Result};
use faer::linalg::solvers::{DenseSolveCore, SolveLstsq};
use faer::{Mat, MatRef};
use std::sync::atomic::{AtomicBool, Ordering};

/// Relative residual an accepted solution must reach.
pub const RESIDUAL: f64 = 1e-9;

/// A stabilizing solution and the figures that vouch for it.
#[derive(Debug, Clone)]
pub struct Solution {
    pub x: Mat<f64>,
    /// `‖AᵀX + XA − XRX + Q‖_F` over the sum of its terms' norms.
    pub residual: f64,
    /// The largest real part among the eigenvalues of `A − RX` (< 0).
    pub closed_loop_abscissa: f64,
    pub iterations: usize,
}

fn frobenius(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}

/// The sign iteration stops at this relative change, or one step after the
/// change has fallen below [`QUADRATIC`] and then below [`SETTLED`].
const CONVERGED: f64 = 1e-13;
/// The change below which the iteration is taken to be in its quadratic
/// phase: the next change is then about this one squared.
const QUADRATIC: f64 = 1e-4;
/// In the quadratic phase, a change this small leaves the iterate within
/// about its square (below 1e-18) of the sign: one more step would only
/// confirm it, at the cost of a whole step (an LU and an inverse of `2n`).
const SETTLED: f64 = 1e-9;

/// `‖Z² − I‖_F` estimated from [`PROBES`] sign vectors `v` (Hutchinson:
/// for independent ±1 entries, `E‖(Z² − I)v‖² = ‖Z² − I‖_F²`), at
/// `O(n²)` where the square would cost a whole step. A bound from the
/// step itself (`Z₊² − I = (Z − Z₊)²` unscaled) is exact but carries
/// `‖Z‖²`, which the assumed-damping design's non-normal sign makes 4e14: it
/// refused solutions the square accepts.
fn off_square(z: MatRef<'_, f64>) -> f64 {
    let n = z.nrows();
    let total: f64 = (0..PROBES)
        .map(|k| {
            let v = Mat::from_fn(n, 1, |i, _| probe_sign(i, k));
            let w = z * (z * &v) - &v;
            frobenius(w.as_ref()).powi(2)
        })
        .sum();
    (total / PROBES as f64).sqrt()
}

/// The probe vectors of [`off_square`].
const PROBES: usize = 4;

/// Entry `i` of probe `k`: ±1 from the top bit of a multiplicative hash
/// (Knuth's golden-ratio constant), fixed so that a run is reproducible.
fn probe_sign(i: usize, k: usize) -> f64 {
    let h = ((i as u64) ^ ((k as u64) << 40)).wrapping_add(1);
    if h.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 63 == 1 {
        1.0
    } else {
        -1.0
    }
}

/// `sign(H)` by the scaled Newton iteration, and the number of steps;
/// `sign(H)² = I` is checked by [`off_square`]. `None` once `abandon` is
/// raised (looked at before each step).
fn sign(
    mut z: Mat<f64>,
    fail: &dyn Fn(String) -> Error,
    abandon: &AtomicBool,
) -> Option<Result<(Mat<f64>, usize)>> {
    let size = z.nrows();
    let mut previous = f64::INFINITY;
    for iterations in 1..=100 {
        if abandon.load(Ordering::Relaxed) {
            return None;
        }
        let lu = z.partial_piv_lu();
        let u = lu.U();
        let log_det: f64 = (0..size).map(|i| u[(i, i)].abs().ln()).sum();
        if !log_det.is_finite() {
            return Some(Err(fail(
                "the Hamiltonian is singular: it has an eigenvalue at zero, on the imaginary axis (no stabilizing solution)".into(),
            )));
        }
        // Unscaled once quadratic (Higham, *Functions of Matrices*, §5.5):
        // the scale is about 1 there and only slows the last steps.
        let c = if previous < QUADRATIC {
            1.0
        } else {
            (-log_det / size as f64).exp()
        };
        let inverse = lu.inverse();
        let next = Mat::from_fn(size, size, |i, j| {
            0.5 * (c * z[(i, j)] + inverse[(i, j)] / c)
        });
        let norm = frobenius(next.as_ref());
        let change = frobenius((&next - &z).as_ref()) / norm;
        z = next;
        if !change.is_finite() {
            return Some(Err(fail(
                "the sign iteration diverged: the Hamiltonian has eigenvalues on or near the imaginary axis (no stabilizing solution)".into(),
            )));
        }
        if change < CONVERGED || (previous < QUADRATIC && change < SETTLED) {
            // sign(H)² = I to the iteration's accuracy: eigenvalues near
            // the axis leave it far off.
            if off_square(z.as_ref()) > 1e-6 * size as f64 {
                return Some(Err(fail(
                    "sign(H)² is not the identity: the Hamiltonian has eigenvalues near the imaginary axis"
                        .into(),
                )));
            }
            return Some(Ok((z, iterations)));
        }
        previous = change;
    }
    Some(Err(fail(
        "the sign iteration did not converge: the Hamiltonian has eigenvalues on or near the imaginary axis (no stabilizing solution)".into(),
    )))
}

/// The stabilizing solution of `AᵀX + XA − XRX + Q = 0`; `what` names the
/// equation in errors.
pub fn care(
    what: &str,
    a: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
) -> Result<Solution> {
    let never = AtomicBool::new(false);
    // Never raised, so never abandoned.
    care_unless(what, (a, r, q), &never)
        .unwrap_or_else(|| Err(Error::numerical(what, "abandoned without being asked to")))
}

/// [`care`], given up (`None`) as soon as `abandon` is raised: for a solve
/// run beside another whose failure alone decides (the H∞ synthesis's `Y`
/// beside its `X`). Raised before it starts, it costs nothing.
pub fn care_unless(
    what: &str,
    (a, r, q): (MatRef<'_, f64>, MatRef<'_, f64>, MatRef<'_, f64>),
    abandon: &AtomicBool,
) -> Option<Result<Solution>> {
    let n = a.nrows();
    if a.ncols() != n || r.nrows() != n || r.ncols() != n || q.nrows() != n || q.ncols() != n {
        return Some(Err(Error::numerical(
            what,
            "A, R and Q must be square and of one size",
        )));
    }
    let fail = |detail: String| Error::numerical(what, detail);
    let h = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)],
        (true, false) => -r[(i, j - n)],
        (false, true) => -q[(i - n, j)],
        (false, false) => -a[(j - n, i - n)],
    });
    let signed = sign(h, &fail, abandon)?;
    Some(signed.and_then(|(z, iterations)| stabilizing(&fail, (a, r, q), &z, iterations)))
}

/// The stabilizing solution from `z = sign(H)`, checked.
fn stabilizing(
    fail: &dyn Fn(String) -> Error,
    (a, r, q): (MatRef<'_, f64>, MatRef<'_, f64>, MatRef<'_, f64>),
    z: &Mat<f64>,
    iterations: usize,
) -> Result<Solution> {
    let n = a.nrows();
    let lhs = Mat::from_fn(2 * n, n, |i, j| {
        if i < n {
            z[(i, n + j)]
        } else {
            z[(i, n + j)] + if i - n == j { 1.0 } else { 0.0 }
        }
    });
    let rhs = Mat::from_fn(2 * n, n, |i, j| {
        -(z[(i, j)] + if i == j { 1.0 } else { 0.0 })
    });
    let x = lhs.qr().solve_lstsq(&rhs);
    let x = Mat::from_fn(n, n, |i, j| 0.5 * (x[(i, j)] + x[(j, i)]));
    let (ax, xr) = (a.transpose() * &x, &x * r);
    let xrx = &xr * &x;
    let res = &ax + ax.transpose() - &xrx + q;
    let scale = 2.0 * frobenius(ax.as_ref()) + frobenius(xrx.as_ref()) + frobenius(q);
    let residual = frobenius(res.as_ref()) / scale.max(f64::MIN_POSITIVE);
    // A NaN residual is refused too.
    if residual.is_nan() || residual > RESIDUAL {
        return Err(fail(format!(
            "the solution's relative residual is {residual:.1e} (accepted: {RESIDUAL:.0e})"
        )));
    }
    let closed = a - r * &x;
    let abscissa = closed
        .eigenvalues()
        .map_err(|e| fail(format!("{e:?}")))?
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if abscissa >= 0.0 {
        return Err(fail(format!(
            "the solution does not stabilize A − RX (an eigenvalue with real part {abscissa:e})"
        )));
    }
    Ok(Solution {
        x,
        residual,
        closed_loop_abscissa: abscissa,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: &[&[f64]]) -> Mat<f64> {
        Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    }

    #[test]
    fn scalar_equation_has_its_closed_form() {
        // 2ax − rx² + q = 0: x = (a + √(a² + rq))/r, stabilizing.
        for (a, r, q) in [
            (1.0, 1.0, 1.0),
            (-3.0, 0.5, 2.0),
            (0.0, 2.0, 8.0),
            (5.0, 1e-2, 1e-3),
        ] {
            let s = care(
                "test",
                m(&[&[a]]).as_ref(),
                m(&[&[r]]).as_ref(),
                m(&[&[q]]).as_ref(),
            )
            .unwrap();
            let want = (a + (a * a + r * q).sqrt()) / r;
            crate::assert_close!(
                s.x[(0, 0)],
                want,
                rel = 1e-12,
                "{a} {r} {q}: {} vs {want}",
                s.x[(0, 0)]
            );
        }
    }

    #[test]
    fn the_double_integrators_lqr_solution() {
        // A = [[0, 1], [0, 0]], B = [0, 1]ᵀ, Q = I, R = BBᵀ: X = [[√3, 1], [1, √3]].
        let a = m(&[&[0.0, 1.0], &[0.0, 0.0]]);
        let r = m(&[&[0.0, 0.0], &[0.0, 1.0]]);
        let q = m(&[&[1.0, 0.0], &[0.0, 1.0]]);
        let s = care("lqr", a.as_ref(), r.as_ref(), q.as_ref()).unwrap();
        let want = m(&[&[3f64.sqrt(), 1.0], &[1.0, 3f64.sqrt()]]);
        for i in 0..2 {
            for j in 0..2 {
                crate::assert_close!(s.x[(i, j)], want[(i, j)], abs = 1e-12, "{:?}", s.x);
            }
        }
        assert!(s.residual < 1e-14 && s.closed_loop_abscissa < 0.0);
    }

    #[test]
    fn the_sign_of_a_similar_diagonal_is_its_closed_form() {
        // sign(T D T⁻¹) = T sign(D) T⁻¹: eigenvalues from 1e-3 to 1e3 on
        // both sides of the axis, as a lightly damped plant's spread them,
        // so that the iteration takes its linear phase before it stops
        // early in the quadratic one.
        let n = 8;
        let mut next = crate::testing::uniform(11u64);
        let t = Mat::from_fn(n, n, |i, j| f64::from(u8::from(i == j)) + 0.3 * next());
        let t_inv = t.partial_piv_lu().inverse();
        let d = |sign: bool| {
            Mat::from_fn(n, n, |i, j| {
                let l = 10f64.powf(-3.0 + 6.0 * i as f64 / (n - 1) as f64);
                let s = if i % 2 == 0 { 1.0 } else { -1.0 };
                if i != j {
                    0.0
                } else if sign {
                    s
                } else {
                    s * l
                }
            })
        };
        let h = &t * d(false) * &t_inv;
        let want = &t * d(true) * &t_inv;
        let never = AtomicBool::new(false);
        let (got, steps) = sign(h, &|d| Error::numerical("test", d), &never)
            .unwrap()
            .unwrap();
        assert!(steps < 100);
        // The sign is as well conditioned as the eigenvector basis: ε·n
        // relative to ‖sign‖·κ(T) for each step's inverse (rounding adds
        // up over the steps; the reference's own is one more).
        let scale = want.norm_l2() * t.norm_l2() * t_inv.norm_l2();
        for i in 0..n {
            for j in 0..n {
                crate::assert_close!(
                    got[(i, j)],
                    want[(i, j)],
                    eps_n = (steps + 1) * n,
                    scale = scale
                );
            }
        }
    }

    #[test]
    fn the_square_check_estimates_the_frobenius_norm() {
        // Hutchinson's estimate against ‖Z² − I‖_F itself, for matrices
        // near a sign and far from one.
        let mut next = crate::testing::uniform(3u64);
        for (n, off) in [(6, 1e-8), (40, 1e-3), (120, 0.5)] {
            let z = Mat::from_fn(n, n, |i, j| f64::from(u8::from(i == j)) + off * next());
            let mut square = &z * &z;
            for i in 0..n {
                square[(i, i)] -= 1.0;
            }
            let (exact, estimate) = (frobenius(square.as_ref()), off_square(z.as_ref()));
            assert!(
                (exact / 3.0..3.0 * exact).contains(&estimate),
                "n = {n}: {estimate:e} against {exact:e}"
            );
        }
    }

    #[test]
    fn an_abandoned_solve_stops_and_an_unraised_one_is_care() {
        let a = m(&[&[0.0, 1.0], &[-4.0, -0.1]]);
        let (r, q) = (m(&[&[0.0, 0.0], &[0.0, 1.0]]), Mat::<f64>::identity(2, 2));
        let equation = (a.as_ref(), r.as_ref(), q.as_ref());
        let raised = AtomicBool::new(true);
        assert!(care_unless("raised", equation, &raised).is_none());
        let never = AtomicBool::new(false);
        let beside = care_unless("never", equation, &never).unwrap().unwrap();
        let alone = care("never", a.as_ref(), r.as_ref(), q.as_ref()).unwrap();
        assert_eq!(beside.x, alone.x);
        assert_eq!(beside.iterations, alone.iterations);
    }

    #[test]
    fn carex_example_1_has_its_published_solution() {
        // Benner, Laub and Mehrmann, "A collection of benchmark examples for
        // the numerical solution of algebraic Riccati equations I:
        // continuous-time case" (1995), Example 1: X = [[2, 1], [1, 2]].
        let a = m(&[&[0.0, 1.0], &[0.0, 0.0]]);
        let r = m(&[&[0.0, 0.0], &[0.0, 1.0]]);
        let q = m(&[&[1.0, 0.0], &[0.0, 2.0]]);
        let s = care("carex 1", a.as_ref(), r.as_ref(), q.as_ref()).unwrap();
        let want = m(&[&[2.0, 1.0], &[1.0, 2.0]]);
        for i in 0..2 {
            for j in 0..2 {
                crate::assert_close!(s.x[(i, j)], want[(i, j)], abs = 1e-13, "{:?}", s.x);
            }
        }
    }

    #[test]
    fn random_stabilizable_equations_pass_the_property_checks() {
        let mut next = crate::testing::uniform(5u64);
        for n in [3, 6, 10] {
            let a = Mat::from_fn(n, n, |_, _| 2.0 * next());
            let b = Mat::from_fn(n, 2, |_, _| next());
            let c = Mat::from_fn(2, n, |_, _| next());
            let (r, q) = (
                &b * b.transpose(),
                c.transpose() * &c + Mat::<f64>::identity(n, n) * faer::Scale(1e-2),
            );
            let s = care("random", a.as_ref(), r.as_ref(), q.as_ref()).unwrap();
            assert!(s.residual <= RESIDUAL && s.closed_loop_abscissa < 0.0);
            // X is positive semidefinite for Q ⪰ 0.
            let ev = s.x.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
            assert!(ev[0] > -1e-10 * ev[n - 1], "{ev:?}");
        }
    }

    #[test]
    fn imaginary_axis_eigenvalues_are_refused() {
        // An undamped oscillator that nothing can act on: H has ±j.
        let a = m(&[&[0.0, 1.0], &[-1.0, 0.0]]);
        let zero = Mat::<f64>::zeros(2, 2);
        let e = care("oscillator", a.as_ref(), zero.as_ref(), zero.as_ref())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("oscillator") && e.contains("imaginary axis"),
            "{e}"
        );
    }
}
