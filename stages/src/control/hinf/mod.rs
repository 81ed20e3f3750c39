//! Static H∞ control of an externally symmetric second-order system (paper
//! §8): the analytical bound, the gains it prescribes, and the true norm
//! that certifies them ([`norm`]).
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

pub mod cases;
pub mod chain;
pub mod closed_loop;
#[cfg(test)]
pub(crate) mod dense;
pub mod design;
pub mod discrete;
pub mod dynamic;
pub mod feedback;
pub mod norm;
pub mod summary;
pub mod uncertainty;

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
