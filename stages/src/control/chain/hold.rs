//! The real-time target's hold and computation delay, for a continuous
//! design that is to run on the target.
//!
//! A zero-order hold delays the drive by half a period on average, and
//! `d` samples of computation delay add `dT`: below the Nyquist
//! frequency the loop on the target sees `e^{−sτ}`, `τ = (d + ½)T`, beside
//! the loop the continuous design assumed (the hold's magnitude droop,
//! `sinc(ωT/2)`, 0.98 at a tenth of the sample rate, is left to the exact
//! check on the target, `crate::control::target`). A design takes the delay as its
//! Padé `(n, n)` approximant `D(−sτ)/D(sτ)`, `D(x) = Σₖ cₖ xᵏ`,
//! `cₖ = (2n − k)! n! / ((2n)! k! (n − k)!)` (Baker & Graves-Morris,
//! *Padé Approximants*, 1996, §1.2): an all-pass of unit modulus on the
//! axis, whose phase follows `−ωτ` to within a degree up to [`REACH`].
//! [`Hold::new`] takes the lowest order that reaches the Nyquist frequency
//! (`ωτ = π(d + ½)`), at most [`MAX_ORDER`] (enough for three samples of
//! delay); above that the approximant's phase parts from the delay's, so
//! a longer delay is represented over a part of the band only (the check
//! on the target is exact whatever the order).
//!
//! The all-pass is realized as a cascade of first- and second-order
//! all-pass sections from the roots of `D`, in states scaled by `1/τ`.

use crate::error::{Error, Result};
use faer::{Mat, c64};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The highest Padé order taken (the roots of `D` stay well conditioned).
pub const MAX_ORDER: usize = 8;

/// `REACH[n − 1]`: the `ωτ` up to which the `(n, n)` approximant's phase
/// is within a degree of `−ωτ` (scanned in steps of 5e-4; the tests check
/// it).
pub const REACH: [f64; MAX_ORDER] = [0.604, 1.722, 3.076, 4.557, 6.12, 7.739, 9.399, 11.09];

/// The hold and delay of one target as a continuous all-pass.
#[derive(Debug, Clone, PartialEq)]
pub struct Hold {
    /// `τ = (d + ½)/f_s`, seconds.
    pub tau: f64,
    /// The Padé order.
    pub order: usize,
    /// The poles of the approximant, rad/s (left half plane).
    poles: Vec<c64>,
    /// What it stands for.
    pub target: HeldFor,
}

/// The target a design took the hold of.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct HeldFor {
    pub sample_rate_hz: f64,
    pub delay_samples: usize,
    /// The order of the Padé approximant the design took.
    pub pade_order: usize,
}

impl Hold {
    /// The target's hold at `sample_rate_hz` with `delay_samples` of
    /// computation delay.
    pub fn new(sample_rate_hz: f64, delay_samples: usize) -> Result<Hold> {
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(Error::invalid(
                "export.sample_rate_hz",
                sample_rate_hz,
                "a positive, finite sample rate",
            ));
        }
        let lag = delay_samples as f64 + 0.5;
        let tau = lag / sample_rate_hz;
        // `ωτ` at the Nyquist frequency is `π(d + ½)`.
        let nyquist = PI * lag;
        let order = REACH
            .iter()
            .position(|&r| r >= nyquist)
            .map_or(MAX_ORDER, |i| i + 1);
        let poles = normalized_poles(order)?
            .into_iter()
            .map(|q| q / tau)
            .collect();
        let target = HeldFor {
            sample_rate_hz,
            delay_samples,
            pade_order: order,
        };
        Ok(Hold {
            tau,
            order,
            poles,
            target,
        })
    }

    /// The approximant at `s`: `Πⱼ (−s − qⱼ)/(s − qⱼ)`.
    pub fn value(&self, s: c64) -> c64 {
        self.poles.iter().map(|&q| (-s - q) / (s - q)).product()
    }

    /// The approximant as a real state space `(A, B, C, D)` for `pairs`
    /// channels, each its own copy: its sections in cascade, a real pole
    /// `−a` as `(a − s)/(s + a)` and a pair `−a ± jb` (`ω² = a² + b²`) as
    /// `1 − 4as/(s² + 2as + ω²)` in states of order `ω`.
    pub(crate) fn state_space(&self, pairs: usize) -> [Mat<f64>; 4] {
        let real = |q: &c64| q.im.abs() <= 1e-12 * q.norm();
        let mut one = [
            Mat::<f64>::zeros(0, 0),
            Mat::<f64>::zeros(0, 1),
            Mat::<f64>::zeros(1, 0),
            Mat::from_fn(1, 1, |_, _| 1.0),
        ];
        for q in self.poles.iter().filter(|q| real(q) || q.im > 0.0) {
            let a = -q.re;
            let section = if real(q) {
                [
                    Mat::from_fn(1, 1, |_, _| -a),
                    Mat::from_fn(1, 1, |_, _| a),
                    Mat::from_fn(1, 1, |_, _| 2.0),
                    Mat::from_fn(1, 1, |_, _| -1.0),
                ]
            } else {
                let w = q.norm();
                let am = [[0.0, w], [-w, -2.0 * a]];
                [
                    Mat::from_fn(2, 2, |i, j| am[i][j]),
                    Mat::from_fn(2, 1, |i, _| if i == 1 { w } else { 0.0 }),
                    Mat::from_fn(1, 2, |_, j| if j == 1 { -4.0 * a / w } else { 0.0 }),
                    Mat::from_fn(1, 1, |_, _| 1.0),
                ]
            };
            one = series(&one, &section);
        }
        block_diagonal(&one, pairs)
    }
}

/// The roots of `D(x) = Σₖ cₖ xᵏ` (module notes): the eigenvalues of its
/// companion matrix, all in the left half plane.
fn normalized_poles(order: usize) -> Result<Vec<c64>> {
    let n = order;
    // cₖ by the ratio cₖ₊₁/cₖ = (n − k)/((2n − k)(k + 1)), from c₀ = 1.
    let mut c = vec![1.0];
    for k in 0..n {
        let next = c[k] * (n - k) as f64 / (((2 * n - k) * (k + 1)) as f64);
        c.push(next);
    }
    let lead = c[n];
    let companion = Mat::from_fn(n, n, |i, j| {
        if i == 0 {
            -c[n - 1 - j] / lead
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    let roots = companion
        .eigenvalues()
        .map_err(|e| Error::numerical("the hold's Padé approximant", format!("{e:?}")))?;
    if let Some(q) = roots.iter().find(|q| q.re >= 0.0) {
        return Err(Error::numerical(
            "the hold's Padé approximant",
            format!("a root of its denominator at {q:.6e} is not in the left half plane"),
        ));
    }
    Ok(roots)
}

/// `second ∘ first`: `first`'s output drives `second`.
fn series(first: &[Mat<f64>; 4], second: &[Mat<f64>; 4]) -> [Mat<f64>; 4] {
    let [a1, b1, c1, d1] = first;
    let [a2, b2, c2, d2] = second;
    let (n1, n2) = (a1.nrows(), a2.nrows());
    let b2c1 = b2 * c1;
    let a = Mat::from_fn(n1 + n2, n1 + n2, |i, j| match (i < n1, j < n1) {
        (true, true) => a1[(i, j)],
        (false, false) => a2[(i - n1, j - n1)],
        (false, true) => b2c1[(i - n1, j)],
        (true, false) => 0.0,
    });
    let b2d1 = b2 * d1;
    let b = Mat::from_fn(n1 + n2, 1, |i, _| {
        if i < n1 {
            b1[(i, 0)]
        } else {
            b2d1[(i - n1, 0)]
        }
    });
    let d2c1 = d2 * c1;
    let c = Mat::from_fn(1, n1 + n2, |_, j| {
        if j < n1 {
            d2c1[(0, j)]
        } else {
            c2[(0, j - n1)]
        }
    });
    [a, b, c, d2 * d1]
}

/// One channel's realization repeated on `pairs` channels.
fn block_diagonal([a, b, c, d]: &[Mat<f64>; 4], pairs: usize) -> [Mat<f64>; 4] {
    let n = a.nrows();
    let same = |i: usize, j: usize| i == j;
    [
        Mat::from_fn(n * pairs, n * pairs, |i, j| {
            if same(i / n, j / n) {
                a[(i % n, j % n)]
            } else {
                0.0
            }
        }),
        Mat::from_fn(n * pairs, pairs, |i, j| {
            if same(i / n, j) { b[(i % n, 0)] } else { 0.0 }
        }),
        Mat::from_fn(pairs, n * pairs, |i, j| {
            if same(i, j / n) { c[(0, j % n)] } else { 0.0 }
        }),
        Mat::from_fn(pairs, pairs, |i, j| if i == j { d[(0, 0)] } else { 0.0 }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    fn transfer([a, b, c, d]: &[Mat<f64>; 4], s: c64) -> Mat<c64> {
        let n = a.nrows();
        let m = Mat::from_fn(n, n, |i, j| {
            let e = c64::new(-a[(i, j)], 0.0);
            if i == j { e + s } else { e }
        });
        let bc = Mat::from_fn(n, b.ncols(), |i, j| c64::new(b[(i, j)], 0.0));
        let x = m.partial_piv_lu().solve(&bc);
        let cc = Mat::from_fn(c.nrows(), n, |i, j| c64::new(c[(i, j)], 0.0));
        let mut out = &cc * &x;
        for i in 0..out.nrows() {
            for j in 0..out.ncols() {
                out[(i, j)] += d[(i, j)];
            }
        }
        out
    }

    /// Padé (1, 1) and (2, 2) in closed form: `(1 − x/2)/(1 + x/2)` and
    /// `(1 − x/2 + x²/12)/(1 + x/2 + x²/12)`.
    #[test]
    fn the_approximant_is_pades_in_closed_form() {
        for (order, fs) in [(1, 1e3), (2, 2e4)] {
            let tau = 1.0 / fs;
            let poles = normalized_poles(order).unwrap();
            let hold = Hold {
                tau,
                order,
                poles: poles.iter().map(|q| q / tau).collect(),
                target: Hold::new(fs, 0).unwrap().target,
            };
            for w in [0.0, 0.3, 1.0, 4.0] {
                let x = c64::new(0.0, w);
                let d = |x: c64| match order {
                    1 => 1.0 + x / 2.0,
                    _ => 1.0 + x / 2.0 + x * x / 12.0,
                };
                let want = d(-x) / d(x);
                let got = hold.value(x / tau);
                crate::assert_close!((got - want).norm(), 0.0, abs = 64.0 * f64::EPSILON);
            }
        }
    }

    /// The realization is the approximant, an all-pass, for each order
    /// and two channels; its phase follows the delay to a degree over the
    /// band its order reaches.
    #[test]
    fn the_realization_is_an_all_pass_that_follows_the_delay() {
        for delay in [0, 1, 2, 3] {
            let hold = Hold::new(2e4, delay).unwrap();
            let ss = hold.state_space(2);
            let reach = REACH[hold.order - 1];
            assert!(reach >= PI * (delay as f64 + 0.5), "order {}", hold.order);
            for i in 0..=40 {
                let w = reach / hold.tau * f64::from(i) / 40.0;
                let s = c64::new(0.0, w);
                let h = transfer(&ss, s);
                let want = hold.value(s);
                for (a, b) in [(0, 0), (1, 1)] {
                    crate::assert_close!((h[(a, b)] - want).norm(), 0.0, abs = 1e-12);
                }
                crate::assert_close!(h[(0, 1)].norm(), 0.0, abs = 1e-15);
                crate::assert_close!(want.norm(), 1.0, rel = 1e-12);
                let error = (want * c64::cis(w * hold.tau)).arg().to_degrees();
                assert!(
                    error.abs() < 1.0,
                    "delay {delay}, ωτ = {}: {error}°",
                    w * hold.tau
                );
            }
        }
    }

    /// Each order's phase is within a degree of the delay's up to its
    /// `REACH` and more than a degree off 1 % beyond.
    #[test]
    fn the_reach_is_where_the_phase_parts_by_a_degree() {
        for order in 1..=MAX_ORDER {
            let poles = normalized_poles(order).unwrap();
            let hold = Hold {
                tau: 1.0,
                order,
                poles,
                target: Hold::new(1.0, 0).unwrap().target,
            };
            let error = |x: f64| {
                (hold.value(c64::new(0.0, x)) * c64::cis(x))
                    .arg()
                    .to_degrees()
            };
            let reach = REACH[order - 1];
            assert!(error(reach).abs() < 1.0, "order {order}: {}", error(reach));
            assert!(
                error(1.01 * reach).abs() > 1.0,
                "order {order}: {}",
                error(1.01 * reach)
            );
        }
    }

    #[test]
    fn a_bad_sample_rate_is_named() {
        let e = Hold::new(0.0, 1).unwrap_err().to_string();
        assert!(e.contains("export.sample_rate_hz"), "{e}");
    }
}
