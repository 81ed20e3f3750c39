//! Static H∞ control of an externally symmetric second-order system (paper
//! §8): the analytical bound, the gains it prescribes, and the true norm
//! that certifies them ([`crate::control::norm`]).
//!
//! The loop is `M q̈ + D q̇ + K q = B0 u`, `y = B0ᵀ q̇` (collocated pairs, a
//! differentiated sensor), so `T(s) = B0ᵀ s (M s² + D s + K)⁻¹ B0` (8.5).
//! Its H∞ norm lies below `γ0 = λmax(B0ᵀ D⁻¹ B0)` (8.7), and the feedback
//! `u = −G y` turns `D` into `D + B0 G B0ᵀ` (the paper's (8.9)–(8.10) print
//! `B0ᵀ G B0`, which does not even have the right size).
//!
//! Writing `S = B0ᵀ D⁻¹ B0`, the Woodbury identity gives the closed loop's
//! bound matrix `B0ᵀ (D + B0 G B0ᵀ)⁻¹ B0 = (S⁻¹ + G)⁻¹`, so the bound is at
//! most `γ` exactly when `G ⪰ I/γ − S⁻¹`: for one pair, `G = 1/γ − 1/γ0`.
//! (8.12) is that same matrix written without `D⁻¹`; [`static_gain`]
//! evaluates it as printed, with `B0⁺` and the left null space `B0⊥` from
//! an SVD, and the tests check it against `I/γ − S⁻¹`. (8.11) prints
//! `1/γ0` where `1/γ` belongs.
//!
//! Where `I/γ − S⁻¹` has negative eigenvalues (`γ` above some of `S`'s
//! eigenvalues, all of them when `γ ≥ γ0`) the bound needs no feedback in
//! those directions, and a negative gain there would remove damping: the
//! gain is its positive semidefinite part, the smallest dissipative gain
//! that meets the bound. For `γ ≥ γ0` that is `G = 0`.

pub mod chain_safe;
pub mod closed_loop;
pub mod design;
pub mod summary;

use crate::dynamics::ModalLoop;
use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, Side};

/// `λmax` of a symmetric matrix.
fn largest_eigenvalue(s: MatRef<'_, f64>) -> Result<f64> {
    let values = s
        .self_adjoint_eigenvalues(Side::Lower)
        .map_err(|e| Error::numerical("symmetric eigenvalues", format!("{e:?}")))?;
    values
        .last()
        .copied()
        .ok_or_else(|| Error::numerical("symmetric eigenvalues", "an empty matrix"))
}

/// The analytical bound `γ0 = λmax(B0ᵀ D⁻¹ B0)` (8.7) from `S`.
pub fn hinf_bound(s: MatRef<'_, f64>) -> Result<f64> {
    largest_eigenvalue(s)
}

/// The bound of the closed loop under `gain`: `λmax(B0ᵀ (D + B0 G B0ᵀ)⁻¹ B0)`
/// (8.10, corrected), computed directly on `(D, B0)`.
pub fn closed_loop_bound(
    d: MatRef<'_, f64>,
    b0: MatRef<'_, f64>,
    gain: MatRef<'_, f64>,
) -> Result<f64> {
    let damped = d + b0 * gain * b0.transpose();
    let llt = damped.llt(Side::Lower).map_err(|_| {
        Error::numerical(
            "the closed-loop bound",
            "D + B0·G·B0ᵀ is not positive definite: the loop lost its damping",
        )
    })?;
    let x = llt.solve(b0);
    let s = b0.transpose() * x;
    let s = Mat::from_fn(s.nrows(), s.ncols(), |a, b| 0.5 * (s[(a, b)] + s[(b, a)]));
    largest_eigenvalue(s.as_ref())
}

/// The smallest dissipative gain meeting the bound `γ` on the loop
/// `(D, B0)`: (8.11) when `B0` is square, (8.12) otherwise, then its
/// positive semidefinite part (see the module notes).
pub fn static_gain(d: MatRef<'_, f64>, b0: MatRef<'_, f64>, gamma: f64) -> Result<Mat<f64>> {
    if !(gamma.is_finite() && gamma > 0.0) {
        return Err(Error::invalid(
            "gains.gammas",
            gamma,
            "a closed-loop bound γ > 0",
        ));
    }
    let (n, p) = (b0.nrows(), b0.ncols());
    if n < p || d.nrows() != n || d.ncols() != n {
        return Err(Error::numerical(
            "the static gain",
            format!(
                "B0 is {n}×{p} and D {}×{}: expected n ≥ pairs",
                d.nrows(),
                d.ncols()
            ),
        ));
    }
    let svd = b0
        .svd()
        .map_err(|e| Error::numerical("the SVD of B0", format!("{e:?}")))?;
    let sigma: Vec<f64> = svd.S().column_vector().iter().copied().collect();
    if sigma.last().is_none_or(|&s| s <= 1e-12 * sigma[0]) {
        return Err(Error::numerical(
            "the static gain",
            format!(
                "B0 is rank deficient (singular values {sigma:?}): two pairs act alike, or one moves no mode"
            ),
        ));
    }
    let (u, v) = (svd.U(), svd.V());
    // B0⁺ = V Σ⁻¹ U₁ᵀ, with U₁ the first p columns of U.
    let pinv = Mat::from_fn(p, n, |a, q| {
        (0..p)
            .map(|k| v[(a, k)] * u[(q, k)] / sigma[k])
            .sum::<f64>()
    });
    let target = if n == p {
        // (8.11): G = I/γ − B0⁻¹ D B0⁻ᵀ.
        let mut g = -(&pinv * d * pinv.transpose());
        for a in 0..p {
            g[(a, a)] += 1.0 / gamma;
        }
        g
    } else {
        // (8.12), with B0⊥ the last n − p columns of U, transposed.
        let perp = u.subcols(p, n - p).transpose().to_owned();
        let inner = &perp * d * perp.transpose();
        let llt = inner.llt(Side::Lower).map_err(|_| {
            Error::numerical(
                "the static gain",
                "B0⊥ D B0⊥ᵀ is not positive definite (D is not)",
            )
        })?;
        let dp = d * perp.transpose();
        let projected = &dp * llt.solve(dp.transpose());
        let bracket = projected - d + (b0 * b0.transpose()) * (1.0 / gamma);
        &pinv * bracket * pinv.transpose()
    };
    positive_part(target.as_ref())
}

/// [`static_gain`] on a modal loop, where `D = diag(2ζᵢωᵢ)` is diagonal:
/// the same gain, `O(modes·pairs²)` instead of the `O(modes³)` of (8.12)'s
/// dense SVD and products (which a 3000-element model cannot afford).
///
/// With `S = B0ᵀD⁻¹B0 = VΛVᵀ`, `I/γ − S⁻¹ = V(I/γ − Λ⁻¹)Vᵀ` shares `S`'s
/// eigenvectors, so its positive semidefinite part is
/// `V max(1/γ − 1/λₖ, 0) Vᵀ`: a `pairs × pairs` eigenproblem. The tests
/// check it against (8.12) as printed. Pairs that act alike (`S`
/// numerically singular, `λmin ≤ 10⁻¹²λmax`) are refused as (8.12)
/// refuses a rank-deficient `B0`.
pub fn modal_static_gain(l: &ModalLoop, gamma: f64) -> Result<Mat<f64>> {
    if !(gamma.is_finite() && gamma > 0.0) {
        return Err(Error::invalid(
            "gains.gammas",
            gamma,
            "a closed-loop bound γ > 0",
        ));
    }
    let s = l.bound_matrix()?;
    let p = s.nrows();
    let evd = s
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::numerical("the bound matrix's eigenvalues", format!("{e:?}")))?;
    let (lambda, v) = (evd.S().column_vector(), evd.U());
    let largest = lambda[p - 1];
    let threshold = SINGULAR_BOUND_MATRIX * largest;
    if lambda[0].partial_cmp(&threshold) != Some(std::cmp::Ordering::Greater) {
        let values: Vec<f64> = lambda.iter().copied().collect();
        return Err(Error::numerical(
            "the static gain",
            format!(
                "B0ᵀD⁻¹B0 is singular (eigenvalues {values:?}): two pairs act alike, or one moves no mode"
            ),
        ));
    }
    let g: Vec<f64> = lambda
        .iter()
        .map(|&l| (1.0 / gamma - 1.0 / l).max(0.0))
        .collect();
    Ok(Mat::from_fn(p, p, |a, b| {
        (0..p).map(|k| g[k] * v[(a, k)] * v[(b, k)]).sum()
    }))
}

/// `λmin/λmax` of `B0ᵀD⁻¹B0` at or below which the pairs count as acting
/// alike: `B0`'s weighted singular values a million apart.
const SINGULAR_BOUND_MATRIX: f64 = 1e-12;

/// [`closed_loop_bound`] on a modal loop, `O(modes·pairs²)`, by a route
/// independent of [`modal_static_gain`]'s: with `S = LLᵀ` (Cholesky), the
/// Woodbury identity gives `B0ᵀ(D + B0GB0ᵀ)⁻¹B0 = L(I + LᵀGL)⁻¹Lᵀ`, and
/// `D + B0GB0ᵀ` is positive definite exactly when `I + LᵀGL` is (the
/// nonzero eigenvalues of `D^{-½}B0GB0ᵀD^{-½}` are those of `LᵀGL`).
pub fn modal_closed_loop_bound(l: &ModalLoop, gain: MatRef<'_, f64>) -> Result<f64> {
    let s = l.bound_matrix()?;
    let lost = || {
        Error::numerical(
            "the closed-loop bound",
            "D + B0·G·B0ᵀ is not positive definite: the loop lost its damping",
        )
    };
    let chol = s.llt(Side::Lower).map_err(|_| lost())?;
    let low = chol.L().to_owned();
    let mut w = low.transpose() * gain * &low;
    for a in 0..w.nrows() {
        w[(a, a)] += 1.0;
    }
    let w = Mat::from_fn(w.nrows(), w.ncols(), |a, b| 0.5 * (w[(a, b)] + w[(b, a)]));
    let x = w
        .llt(Side::Lower)
        .map_err(|_| lost())?
        .solve(low.transpose());
    let m = &low * x;
    let m = Mat::from_fn(m.nrows(), m.ncols(), |a, b| 0.5 * (m[(a, b)] + m[(b, a)]));
    largest_eigenvalue(m.as_ref())
}

/// The positive semidefinite part `V max(Λ, 0) Vᵀ` of a symmetric matrix.
fn positive_part(g: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let p = g.nrows();
    let sym = Mat::from_fn(p, p, |a, b| 0.5 * (g[(a, b)] + g[(b, a)]));
    let evd = sym
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::numerical("the gain's eigenvalues", format!("{e:?}")))?;
    let (values, vectors) = (evd.S().column_vector(), evd.U());
    Ok(Mat::from_fn(p, p, |a, b| {
        (0..p)
            .map(|k| values[k].max(0.0) * vectors[(a, k)] * vectors[(b, k)])
            .sum()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{ModalLoop, Mode};
    use faer::c64;
    use faer::linalg::solvers::DenseSolveCore;

    /// A deterministic SPD matrix and a full-rank input of the given sizes.
    fn system(n: usize, p: usize, seed: u64) -> (Mat<f64>, Mat<f64>) {
        let mut next = crate::testing::uniform(seed);
        let a = Mat::from_fn(n, n, |_, _| next());
        let mut d = &a * a.transpose();
        for i in 0..n {
            d[(i, i)] += 0.5;
        }
        let b = Mat::from_fn(n, p, |_, _| next());
        (d, b)
    }

    fn max_abs(m: MatRef<'_, f64>) -> f64 {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)].abs()))
            .fold(0.0, f64::max)
    }

    fn bound_matrix(d: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
        b.transpose() * d.llt(Side::Lower).unwrap().solve(b)
    }

    #[test]
    fn eq_8_12_is_the_identity_over_gamma_minus_the_inverse_bound_matrix() {
        for (n, p) in [(6, 1), (9, 2), (12, 3), (3, 3)] {
            let (d, b) = system(n, p, 7 + n as u64);
            let s = bound_matrix(&d, &b);
            let lo = s.self_adjoint_eigenvalues(Side::Lower).unwrap()[0];
            // Below every eigenvalue of S the target is positive definite
            // and the positive part changes nothing.
            let gamma = 0.5 * lo;
            let g = static_gain(d.as_ref(), b.as_ref(), gamma).unwrap();
            let mut want = -s.partial_piv_lu().inverse();
            for a in 0..p {
                want[(a, a)] += 1.0 / gamma;
            }
            let err = max_abs((&g - &want).as_ref()) / max_abs(want.as_ref());
            assert!(err < 1e-11, "n={n} p={p}: {err}");
            // And the closed loop's bound is γ, to rounding.
            let bound = closed_loop_bound(d.as_ref(), b.as_ref(), g.as_ref()).unwrap();
            crate::assert_close!(bound, gamma, rel = 1e-11, "n={n} p={p}: {bound} vs {gamma}");
        }
    }

    #[test]
    fn one_pair_needs_one_over_gamma_minus_one_over_gamma0() {
        let (d, b) = system(8, 1, 3);
        let gamma0 = hinf_bound(bound_matrix(&d, &b).as_ref()).unwrap();
        for gamma in [0.01 * gamma0, 0.5 * gamma0, 0.999 * gamma0] {
            let g = static_gain(d.as_ref(), b.as_ref(), gamma).unwrap()[(0, 0)];
            let want = 1.0 / gamma - 1.0 / gamma0;
            crate::assert_close!(g, want, rel = 1e-11, "{g} vs {want}");
        }
        // At or above γ0 the open loop already meets the bound.
        for gamma in [gamma0 * (1.0 + 1e-9), 10.0 * gamma0] {
            assert_eq!(
                static_gain(d.as_ref(), b.as_ref(), gamma).unwrap()[(0, 0)],
                0.0
            );
        }
    }

    #[test]
    fn between_the_eigenvalues_the_gain_is_dissipative_and_the_bound_holds() {
        let (d, b) = system(10, 2, 11);
        let s = bound_matrix(&d, &b);
        let ev = s.self_adjoint_eigenvalues(Side::Lower).unwrap();
        let gamma = (ev[0] * ev[1]).sqrt();
        let g = static_gain(d.as_ref(), b.as_ref(), gamma).unwrap();
        let gev = g.self_adjoint_eigenvalues(Side::Lower).unwrap();
        assert!(gev[1] > 0.0, "{gev:?}");
        crate::assert_close!(gev[0], 0.0, abs = 1e-12 * gev[1], "{gev:?}");
        let bound = closed_loop_bound(d.as_ref(), b.as_ref(), g.as_ref()).unwrap();
        crate::assert_close!(bound, gamma, rel = 1e-11, "{bound} vs {gamma}");
    }

    #[test]
    fn the_modal_bound_matrix_is_b0_d_inverse_b0() {
        let modes: Vec<Mode> = (1..=7)
            .map(|i| Mode {
                omega: 70.0 * (i * i) as f64,
                zeta: 0.01 + 0.002 * i as f64,
            })
            .collect();
        let input = Mat::from_fn(7, 2, |i, j| ((i + 3 * j) as f64 * 0.7).sin());
        let l = ModalLoop::new(modes, input.clone()).unwrap();
        let direct = bound_matrix(&l.damping(), &input);
        let s = l.bound_matrix().unwrap();
        assert!(max_abs((&s - &direct).as_ref()) < 1e-13 * max_abs(s.as_ref()));
        // The closed loop by the low-rank formula equals the full solve.
        let g = Mat::from_fn(2, 2, |a, b| if a == b { 0.3 } else { 0.1 });
        let damped = l.damping() + &input * &g * input.transpose();
        for w in [10.0, 70.0, 300.0, 2000.0] {
            let s = c64::new(0.0, w);
            let q = Mat::from_fn(7, 7, |i, j| {
                let k = if i == j {
                    l.modes[i].omega.powi(2)
                } else {
                    0.0
                };
                let m = if i == j { 1.0 } else { 0.0 };
                s * s * m + s * damped[(i, j)] + k
            });
            let bc = Mat::from_fn(7, 2, |i, j| c64::new(input[(i, j)], 0.0));
            let full = bc.transpose() * q.partial_piv_lu().solve(&bc) * faer::Scale(s);
            let low = l.closed_loop(g.as_ref(), w);
            for a in 0..2 {
                for b in 0..2 {
                    assert!(
                        (full[(a, b)] - low[(a, b)]).norm() < 1e-12 * full.norm_max(),
                        "ω={w}"
                    );
                }
            }
        }
    }

    /// The modal gain and bound (`O(modes·pairs²)`) against (8.12) and
    /// the bound as printed, on dense `D = diag(2ζω)`: equal to rounding,
    /// below, between and above the eigenvalues of `S`.
    #[test]
    fn modal_static_gain_is_eq_8_12_on_a_diagonal_damping() {
        for (n, p) in [(12, 1), (20, 2), (30, 3), (3, 3)] {
            let l = crate::testing::beam_like(n, p, 0.02, 5 + n as u64);
            let (d, b) = (l.damping(), l.input.clone());
            let ev = l
                .bound_matrix()
                .unwrap()
                .self_adjoint_eigenvalues(Side::Lower)
                .unwrap();
            for gamma in [0.5 * ev[0], (ev[0] * ev[p - 1]).sqrt(), 2.0 * ev[p - 1]] {
                let dense = static_gain(d.as_ref(), b.as_ref(), gamma).unwrap();
                let modal = modal_static_gain(&l, gamma).unwrap();
                let scale = max_abs(dense.as_ref()).max(1.0 / gamma);
                let off = max_abs((&modal - &dense).as_ref());
                crate::assert_close!(
                    off,
                    0.0,
                    eps_n = n * n,
                    scale = scale,
                    "n={n} p={p} γ={gamma}"
                );
                let want = closed_loop_bound(d.as_ref(), b.as_ref(), modal.as_ref()).unwrap();
                let got = modal_closed_loop_bound(&l, modal.as_ref()).unwrap();
                crate::assert_close!(
                    got,
                    want,
                    eps_n = n * n,
                    scale = want,
                    "n={n} p={p} γ={gamma}"
                );
                // The bound met: γ, or S's own largest eigenvalue above it.
                crate::assert_close!(got, gamma.min(ev[p - 1]), eps_n = n * n, scale = got);
            }
        }
    }

    #[test]
    fn modal_static_gain_refuses_pairs_that_act_alike() {
        let l = crate::testing::beam_like(8, 1, 0.02, 3);
        let twin = Mat::from_fn(8, 2, |i, _| l.input[(i, 0)]);
        let l = ModalLoop::new(l.modes.clone(), twin).unwrap();
        let e = modal_static_gain(&l, 1.0).unwrap_err().to_string();
        assert!(e.contains("two pairs act alike"), "{e}");
        for gamma in [0.0, -1.0, f64::NAN] {
            let e = modal_static_gain(&l, gamma).unwrap_err().to_string();
            assert!(e.contains("gains.gammas"), "{e}");
        }
    }

    #[test]
    fn bad_input_is_refused() {
        let (d, b) = system(5, 1, 1);
        for gamma in [0.0, -1.0, f64::NAN] {
            let e = static_gain(d.as_ref(), b.as_ref(), gamma)
                .unwrap_err()
                .to_string();
            assert!(e.contains("gains.gammas"), "{e}");
        }
        let twin = Mat::from_fn(5, 2, |i, _| b[(i, 0)]);
        let e = static_gain(d.as_ref(), twin.as_ref(), 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("rank deficient"), "{e}");
        let undamped = ModalLoop::new(
            vec![Mode {
                omega: 10.0,
                zeta: 0.0,
            }],
            Mat::from_fn(1, 1, |_, _| 1.0),
        )
        .unwrap();
        let e = undamped.bound_matrix().unwrap_err().to_string();
        assert!(e.contains("singular") && e.contains("undamped"), "{e}");
    }
}
