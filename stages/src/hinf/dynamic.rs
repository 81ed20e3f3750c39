//! The dynamic comparison controller of §8.3 (issue 8, in progress): the
//! standard two-Riccati output-feedback H∞ synthesis (Glover–Doyle 1988;
//! Doyle, Glover, Khargonekar, Francis, IEEE TAC 34, 1989) for this
//! generalized plant, in the loop's balanced modal states:
//!
//! ```text
//! ẋ = A x + B w₁ + B u          (disturbance at the actuator)
//! z = [C x; ρ u]                (the differentiated sensor, control effort)
//! y = C x + ε w₂                (the sensor signal with noise)
//! ```
//!
//! with `C = Bᵀ` on the velocities. Scaling `u` by `ρ` and `y` by `ε`
//! makes `D₁₂ = [0; I]` and `D₂₁ = [0, I]`, and `D₁₂ᵀC₁ = 0`, `B₁D₂₁ᵀ = 0`
//! hold, so the DGKF formulas apply as printed: for a `γ`, the stabilizing
//! `X ⪰ 0` of `AᵀX + XA − X(B̃₂B̃₂ᵀ − B₁B₁ᵀ/γ²)X + C₁ᵀC₁ = 0`, the
//! stabilizing `Y ⪰ 0` of its dual, and `ρ(XY) < γ²` give the central
//! controller, and [`optimal`] bisects for the smallest feasible γ. Not
//! yet a stage: Figure 8-4, the Table III rows and the speed goal (plain
//! sign iterations on the full 120-element loop are far from 1 s; modal
//! truncation with a stated error bound is the plan) are still to come.

use super::ModalLoop;
use super::norm;
use crate::error::{Error, Result};
use crate::riccati::care;
use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, Side};

/// A controller `ẋ_K = A_K x_K + B_K y`, `u = C_K x_K`, in the plant's units.
#[derive(Debug, Clone)]
pub struct Controller {
    pub gamma: f64,
    pub a: Mat<f64>,
    pub b: Mat<f64>,
    pub c: Mat<f64>,
}

fn stack(blocks: &[&[&Mat<f64>]]) -> Mat<f64> {
    let rows: Vec<usize> = blocks.iter().map(|r| r[0].nrows()).collect();
    let cols: Vec<usize> = blocks[0].iter().map(|b| b.ncols()).collect();
    let (n, m) = (rows.iter().sum(), cols.iter().sum());
    let mut out = Mat::zeros(n, m);
    let mut r0 = 0;
    for (bi, row) in blocks.iter().enumerate() {
        let mut c0 = 0;
        for (bj, b) in row.iter().enumerate() {
            for i in 0..rows[bi] {
                for j in 0..cols[bj] {
                    out[(r0 + i, c0 + j)] = b[(i, j)];
                }
            }
            c0 += cols[bj];
        }
        r0 += rows[bi];
    }
    out
}

/// The central controller for `gamma`, or an error saying which condition
/// fails (then `gamma` is below what this plant allows).
pub fn synthesize(l: &ModalLoop, rho: f64, eps: f64, gamma: f64) -> Result<Controller> {
    for (key, v) in [
        ("dynamic.rho", rho),
        ("dynamic.epsilon", eps),
        ("dynamic.gamma", gamma),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(key, v, "a positive, finite number"));
        }
    }
    let p = l.pairs();
    let (a, b, c) = norm::first_order(l, l.no_gain().as_ref());
    let n = a.nrows();
    let zeros_np = Mat::<f64>::zeros(n, p);
    let b1 = stack(&[&[&b, &zeros_np]]);
    let b2 = Mat::from_fn(n, p, |i, j| b[(i, j)] / rho);
    let c2 = Mat::from_fn(p, n, |i, j| c[(i, j)] / eps);
    let g2 = 1.0 / (gamma * gamma);
    let (b1b1, ctc) = (&b1 * b1.transpose(), c.transpose() * &c);
    let x = care(
        "the H∞ synthesis's X Riccati equation",
        a.as_ref(),
        (&b2 * b2.transpose() - &b1b1 * faer::Scale(g2)).as_ref(),
        ctc.as_ref(),
    )?
    .x;
    let y = care(
        "the H∞ synthesis's Y Riccati equation",
        a.transpose(),
        (c2.transpose() * &c2 - &ctc * faer::Scale(g2)).as_ref(),
        b1b1.as_ref(),
    )?
    .x;
    let min_eig = |m: &Mat<f64>, what: &str| -> Result<()> {
        let ev = m
            .self_adjoint_eigenvalues(Side::Lower)
            .map_err(|e| Error::numerical(what, format!("{e:?}")))?;
        let top = ev.last().copied().unwrap_or(0.0).abs();
        if ev[0] < -1e-9 * top.max(1e-300) {
            return Err(Error::numerical(
                "the H∞ synthesis",
                format!(
                    "{what} is not positive semidefinite (eigenvalue {:e}): γ = {gamma} is too small",
                    ev[0]
                ),
            ));
        }
        Ok(())
    };
    min_eig(&x, "X")?;
    min_eig(&y, "Y")?;
    let coupling = (&x * &y)
        .eigenvalues()
        .map_err(|e| Error::numerical("ρ(XY)", format!("{e:?}")))?
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f64::max);
    if coupling >= gamma * gamma {
        return Err(Error::numerical(
            "the H∞ synthesis",
            format!(
                "ρ(XY) = {coupling:e} ≥ γ² = {:e}: γ = {gamma} is too small",
                gamma * gamma
            ),
        ));
    }
    let f = -(b2.transpose() * &x);
    let lgain = -(&y * c2.transpose());
    let mut i_minus = -(&y * &x) * faer::Scale(g2);
    for i in 0..n {
        i_minus[(i, i)] += 1.0;
    }
    let z = i_minus.partial_piv_lu().inverse();
    let ak = &a + &b1b1 * &x * faer::Scale(g2) + &b2 * &f + &z * &lgain * &c2;
    // Back to the plant's units: u = ũ/ρ, ỹ = y/ε.
    let bk = -(&z * &lgain) * faer::Scale(1.0 / eps);
    let ck = &f * faer::Scale(1.0 / rho);
    Ok(Controller {
        gamma,
        a: ak,
        b: bk,
        c: ck,
    })
}

/// The optimal γ to within `tolerance` (relative) by bisection on the
/// synthesis's feasibility, and its controller: the upper end is raised
/// from the open loop's norm until feasible, the lower end starts at 0.
pub fn optimal(l: &ModalLoop, rho: f64, eps: f64, tolerance: f64) -> Result<Controller> {
    if !(tolerance.is_finite() && tolerance > 0.0 && tolerance < 1.0) {
        return Err(Error::invalid(
            "dynamic.tolerance",
            tolerance,
            "a relative tolerance between 0 and 1",
        ));
    }
    let open = norm::fast_norm(l, l.no_gain().as_ref())?.value;
    let mut hi = open;
    let mut best = None;
    for _ in 0..60 {
        match synthesize(l, rho, eps, hi) {
            Ok(k) => {
                best = Some(k);
                break;
            }
            Err(_) => hi *= 2.0,
        }
    }
    let mut best = best.ok_or_else(|| {
        Error::numerical(
            "the H∞ synthesis",
            format!("no γ up to {hi:e} is feasible: the plant is not stabilizable or detectable"),
        )
    })?;
    let mut lo = 0.0;
    while hi - lo > tolerance * hi {
        let mid = 0.5 * (lo + hi);
        match synthesize(l, rho, eps, mid) {
            Ok(k) => {
                hi = mid;
                best = k;
            }
            Err(_) => lo = mid,
        }
    }
    Ok(best)
}

/// The closed loop of `l` and `k` from the actuator disturbance to the
/// differentiated sensor: the channel the static design bounds, to compare
/// the two controllers on.
pub fn closed_loop(l: &ModalLoop, k: &Controller) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (a, b, c) = norm::first_order(l, l.no_gain().as_ref());
    let (n, nk, p) = (a.nrows(), k.a.nrows(), l.pairs());
    let acl = stack(&[&[&a, &(&b * &k.c)], &[&(&k.b * &c), &k.a]]);
    let bcl = stack(&[&[&b], &[&Mat::zeros(nk, p)]]);
    let ccl = stack(&[&[&c, &Mat::zeros(p, nk)]]);
    debug_assert_eq!(acl.nrows(), n + nk);
    (acl, bcl, ccl)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Mode;

    fn loop_() -> ModalLoop {
        let modes = (1..=4)
            .map(|i| Mode {
                omega: 10.0 * (i * i) as f64,
                zeta: 0.02,
            })
            .collect();
        ModalLoop::new(modes, Mat::from_fn(4, 1, |i, _| 2.0 + i as f64)).unwrap()
    }

    /// The generalized closed loop, w = [w₁; w₂] → z = [C x; ρ u].
    fn generalized(
        l: &ModalLoop,
        k: &Controller,
        rho: f64,
        eps: f64,
    ) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let (a, b, c) = norm::first_order(l, l.no_gain().as_ref());
        let (nk, p) = (k.a.nrows(), l.pairs());
        let acl = stack(&[&[&a, &(&b * &k.c)], &[&(&k.b * &c), &k.a]]);
        let n = a.nrows();
        let bcl = stack(&[
            &[&b, &Mat::zeros(n, p)],
            &[&Mat::zeros(nk, p), &(&k.b * faer::Scale(eps))],
        ]);
        let ccl = stack(&[
            &[&c, &Mat::zeros(p, nk)],
            &[&Mat::zeros(p, n), &(&k.c * faer::Scale(rho))],
        ]);
        (acl, bcl, ccl)
    }

    #[test]
    fn the_central_controller_meets_its_gamma_and_a_too_small_gamma_is_refused() {
        let l = loop_();
        let (rho, eps) = (0.1, 0.1);
        let open = norm::fast_norm(&l, l.no_gain().as_ref()).unwrap().value;
        let mut found = None;
        for gamma in [4.0 * open, 2.0 * open, open, 0.5 * open] {
            match synthesize(&l, rho, eps, gamma) {
                Ok(k) => {
                    // The generalized closed loop is stable and below γ:
                    // what the theorem promises, checked independently.
                    let (a, b, c) = generalized(&l, &k, rho, eps);
                    let n = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
                    assert!(n.value < gamma, "γ = {gamma}: {}", n.value);
                    found = Some(k);
                }
                Err(e) => {
                    let msg = e.to_string();
                    assert!(
                        msg.contains("too small") || msg.contains("Riccati"),
                        "{msg}"
                    );
                }
            }
        }
        let k = found.expect("some γ is feasible");
        let (a, b, c) = closed_loop(&l, &k);
        let n = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        assert!(n.value < k.gamma);
        // Far below the open loop's norm nothing can be done with this
        // much control penalty.
        let e = synthesize(&l, rho, eps, 1e-6 * open)
            .unwrap_err()
            .to_string();
        assert!(e.contains("too small") || e.contains("Riccati"), "{e}");
        assert!(
            synthesize(&l, -1.0, eps, open)
                .unwrap_err()
                .to_string()
                .contains("dynamic.rho")
        );
    }

    #[test]
    fn the_gamma_iteration_finds_the_edge_of_feasibility() {
        let l = loop_();
        let (rho, eps) = (0.1, 0.1);
        let k = optimal(&l, rho, eps, 1e-3).unwrap();
        // Feasible at the γ found, infeasible 1 % below it.
        assert!(synthesize(&l, rho, eps, k.gamma).is_ok());
        assert!(synthesize(&l, rho, eps, 0.99 * k.gamma).is_err());
        let (a, b, c) = generalized(&l, &k, rho, eps);
        let n = norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        assert!(
            n.value < k.gamma && n.value > 0.9 * k.gamma,
            "{} vs {}",
            n.value,
            k.gamma
        );
    }
}
