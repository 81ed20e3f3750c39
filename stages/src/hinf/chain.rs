//! The designed gain on the rig: the loop closed through the real sensor
//! chain (§9) instead of the ideal differentiator the design assumed.
//!
//! The chain is `k·s/(1 + s/ω_c)` times a Butterworth anti-alias filter;
//! the design took `k·s`. What is left over, `F(s) = 1/(1 + s/ω_c) ·
//! B(s)`, is a lag that makes the loop no longer externally symmetric, so
//! the bound guarantees nothing: the closed loop through `F` is checked for
//! stability, its true norm computed by the reference method, and the gain
//! margin (how far `G` can be scaled before the loop goes unstable)
//! reported, so a user sees before the experiment whether the gain is safe.

use super::ModalLoop;
use super::norm::{self, Norm};
use crate::dynamics::SensorChain;
use crate::error::{Error, Result};
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A single-input single-output realization `(A, b, c)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Siso {
    pub a: Mat<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
}

/// `a` followed by `b`: `b`'s input is `a`'s output.
fn series(first: Siso, second: Siso) -> Siso {
    let (n1, n2) = (first.b.len(), second.b.len());
    let a = Mat::from_fn(n1 + n2, n1 + n2, |i, j| match (i < n1, j < n1) {
        (true, true) => first.a[(i, j)],
        (false, false) => second.a[(i - n1, j - n1)],
        (false, true) => second.b[i - n1] * first.c[j],
        (true, false) => 0.0,
    });
    let mut b = first.b;
    b.extend(std::iter::repeat_n(0.0, n2));
    let mut c = vec![0.0; n1];
    c.extend(second.c);
    Siso { a, b, c }
}

/// The chain's lag `F(s)` as a state-space, in balanced states (entries
/// O(ω)); `None` when the chain has neither a corner nor a filter.
pub fn lag(chain: &SensorChain) -> Option<Siso> {
    let mut sections = Vec::new();
    if let Some(d) = chain.differentiator {
        let wc = 2.0 * PI * d.corner_hz;
        sections.push(Siso {
            a: Mat::from_fn(1, 1, |_, _| -wc),
            b: vec![wc],
            c: vec![1.0],
        });
    }
    if let Some(f) = chain.anti_alias {
        let wb = 2.0 * PI * f.cutoff_hz;
        let n = f.order;
        for k in 1..=n.div_ceil(2) {
            let p = c64::cis(PI * (2.0 * k as f64 + n as f64 - 1.0) / (2.0 * n as f64));
            if 2 * k - 1 == n {
                // The real pole −1 of an odd order: ω_b/(s + ω_b).
                sections.push(Siso {
                    a: Mat::from_fn(1, 1, |_, _| -wb),
                    b: vec![wb],
                    c: vec![1.0],
                });
            } else {
                // ω_b²/(s² − 2Re(p)ω_b s + ω_b²) in states (z, ż/ω_b).
                sections.push(Siso {
                    a: Mat::from_fn(2, 2, |i, j| match (i, j) {
                        (0, 1) => wb,
                        (1, 0) => -wb,
                        (1, 1) => 2.0 * p.re * wb,
                        _ => 0.0,
                    }),
                    b: vec![0.0, wb],
                    c: vec![1.0, 0.0],
                });
            }
        }
    }
    sections.into_iter().reduce(series)
}

/// `F(jω)`: the chain over its ideal differentiator.
pub fn lag_response(chain: &SensorChain, omega: f64) -> c64 {
    lag_at(chain, c64::new(0.0, omega))
}

/// `F(s)` anywhere in the plane.
pub fn lag_at(chain: &SensorChain, s: c64) -> c64 {
    match chain.differentiator {
        // k·s/(1 + s/ω_c)·B(s) over k·s.
        Some(d) => chain.response(s) / (s * d.gain_s),
        // Without a differentiator the loop's s is ideal; only the filter lags.
        None => chain
            .anti_alias
            .map_or(c64::new(1.0, 0.0), |f| f.response(s)),
    }
}

/// The loop closed by `gain` through the lag on every pair's sensor:
/// input at the actuators, output after the chain.
pub fn through_lag(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    f: &Siso,
) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (ap, bp, cp) = norm::first_order(l, Mat::<f64>::zeros(l.pairs(), l.pairs()).as_ref());
    let (np, p, nf) = (ap.nrows(), l.pairs(), f.b.len());
    let n = np + p * nf;
    // States: plant, then each channel's filter.
    let mut a = Mat::<f64>::zeros(n, n);
    for i in 0..np {
        for j in 0..np {
            a[(i, j)] = ap[(i, j)];
        }
    }
    for ch in 0..p {
        let o = np + ch * nf;
        for i in 0..nf {
            for j in 0..nf {
                a[(o + i, o + j)] = f.a[(i, j)];
            }
            // The filter's input: the plant's output on this channel.
            for j in 0..np {
                a[(o + i, j)] += f.b[i] * cp[(ch, j)];
            }
        }
    }
    // u = −G y_m: the plant's input from every channel's filter output.
    for i in 0..np {
        for ch in 0..p {
            let o = np + ch * nf;
            let drive: f64 = (0..p).map(|a_| bp[(i, a_)] * gain[(a_, ch)]).sum();
            for j in 0..nf {
                a[(i, o + j)] -= drive * f.c[j];
            }
        }
    }
    let b = Mat::from_fn(n, p, |i, j| if i < np { bp[(i, j)] } else { 0.0 });
    let c = Mat::from_fn(p, n, |ch, j| {
        let o = np + ch * nf;
        if (o..o + nf).contains(&j) {
            f.c[j - o]
        } else {
            0.0
        }
    });
    (a, b, c)
}

/// The designed gain through the real chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainCheck {
    pub stable: bool,
    /// The rightmost closed-loop pole's real part, 1/s.
    pub rightmost_re: f64,
    /// The true norm through the chain, where stable.
    pub true_norm: Option<Norm>,
    /// The factor on `G` at which the loop through the chain goes
    /// unstable; none if it stays stable up to `MARGIN_SEARCH`.
    pub gain_margin: Option<f64>,
}

/// How far the gain margin is searched.
pub const MARGIN_SEARCH: f64 = 1000.0;

/// The factor on a controller's output at which its loop goes unstable:
/// bracketed, then bisected to 1e-4 relative (stable at `lo`, unstable at
/// `hi`); none when it stays stable up to [`MARGIN_SEARCH`].
pub fn margin(stable: bool, unstable_at: impl Fn(f64) -> Result<bool>) -> Result<Option<f64>> {
    let bisect = |mut lo: f64, mut hi: f64| -> Result<f64> {
        while hi - lo > 1e-4 * hi {
            let mid = 0.5 * (lo + hi);
            if unstable_at(mid)? {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(hi)
    };
    if !stable {
        return Ok(Some(bisect(0.0, 1.0)?));
    }
    let mut hi = 2.0;
    while hi <= MARGIN_SEARCH && !unstable_at(hi)? {
        hi *= 2.0;
    }
    if hi > MARGIN_SEARCH {
        Ok(None)
    } else {
        Ok(Some(bisect(hi / 2.0, hi)?))
    }
}

/// The rightmost eigenvalue's real part of a closed loop's `A`.
pub fn rightmost(a: MatRef<'_, f64>) -> Result<f64> {
    let ev = a
        .eigenvalues()
        .map_err(|e| Error::numerical("the closed loop's poles", format!("{e:?}")))?;
    Ok(ev.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max))
}

/// Stability, true norm and gain margin of `gain` through the chain's lag.
pub fn check(l: &ModalLoop, gain: MatRef<'_, f64>, f: &Siso) -> Result<ChainCheck> {
    let scaled = |k: f64| Mat::from_fn(gain.nrows(), gain.ncols(), |a, b| k * gain[(a, b)]);
    let unstable_at = |k: f64| -> Result<bool> {
        let (a, _, _) = through_lag(l, scaled(k).as_ref(), f);
        Ok(rightmost(a.as_ref())? >= 0.0)
    };
    let (a, b, c) = through_lag(l, gain, f);
    let right = rightmost(a.as_ref())?;
    let stable = right < 0.0;
    let true_norm = if stable {
        Some(norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref())?)
    } else {
        None
    };
    let zero = (0..gain.nrows()).all(|i| (0..gain.ncols()).all(|j| gain[(i, j)] == 0.0));
    let gain_margin = if zero {
        None
    } else {
        margin(stable, unstable_at)?
    };
    Ok(ChainCheck {
        stable,
        rightmost_re: right,
        true_norm,
        gain_margin,
    })
}

/// The closed loop through the chain at `jω`, by the low-rank formula
/// `(I + T F G)⁻¹ T F`.
pub fn closed_loop_through(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    chain: &SensorChain,
    omega: f64,
) -> Mat<c64> {
    closed_loop_through_at(l, gain, chain, c64::new(0.0, omega))
}

/// The same anywhere in the plane.
pub fn closed_loop_through_at(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    chain: &SensorChain,
    s: c64,
) -> Mat<c64> {
    let f = lag_at(chain, s);
    let t = l.open_loop_at(s);
    let p = l.pairs();
    let tf = Mat::from_fn(p, p, |a, b| t[(a, b)] * f);
    let g = Mat::from_fn(p, p, |a, b| c64::new(gain[(a, b)], 0.0));
    let mut lhs = &tf * &g;
    for a in 0..p {
        lhs[(a, a)] += 1.0;
    }
    use faer::linalg::solvers::Solve;
    lhs.partial_piv_lu().solve(&tf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Butterworth, Differentiator};

    fn chain() -> SensorChain {
        SensorChain {
            differentiator: Some(Differentiator {
                gain_s: 0.01,
                corner_hz: 16_000.0,
            }),
            anti_alias: Some(Butterworth {
                order: 5,
                cutoff_hz: 5000.0,
            }),
        }
    }

    fn transfer(f: &Siso, omega: f64) -> c64 {
        let n = f.b.len();
        let m = Mat::from_fn(n, n, |i, j| {
            let d = if i == j {
                c64::new(0.0, omega)
            } else {
                c64::new(0.0, 0.0)
            };
            d - f.a[(i, j)]
        });
        let b = Mat::from_fn(n, 1, |i, _| c64::new(f.b[i], 0.0));
        use faer::linalg::solvers::Solve;
        let x = m.partial_piv_lu().solve(&b);
        (0..n).map(|i| x[(i, 0)] * f.c[i]).sum()
    }

    #[test]
    fn the_lag_realization_is_the_chain_over_its_differentiator() {
        let f = lag(&chain()).unwrap();
        assert_eq!(f.b.len(), 1 + 5);
        for hz in [10.0, 1000.0, 5000.0, 20_000.0] {
            let w = 2.0 * PI * hz;
            let (got, want) = (transfer(&f, w), lag_response(&chain(), w));
            assert!(
                (got - want).norm() <= 1e-12 * want.norm(),
                "{hz} Hz: {got} vs {want}"
            );
        }
        assert!(lag(&SensorChain::default()).is_none());
    }

    fn loop_() -> ModalLoop {
        crate::testing::six_mode_loop(30.0)
    }

    #[test]
    fn the_state_space_closed_loop_matches_the_low_rank_formula() {
        let l = loop_();
        let f = lag(&chain()).unwrap();
        let g = Mat::from_fn(1, 1, |_, _| 0.05);
        let (a, b, c) = through_lag(&l, g.as_ref(), &f);
        for hz in [12.0, 48.0, 300.0, 3000.0] {
            let w = 2.0 * PI * hz;
            let full = norm::transfer(a.as_ref(), b.as_ref(), c.as_ref(), w)[(0, 0)];
            let low = closed_loop_through(&l, g.as_ref(), &chain(), w)[(0, 0)];
            assert!(
                (full - low).norm() <= 1e-9 * low.norm(),
                "{hz} Hz: {full} vs {low}"
            );
        }
    }

    #[test]
    fn a_gain_too_large_for_the_lag_is_found_unstable_with_its_margin() {
        let l = loop_();
        let f = lag(&chain()).unwrap();
        let small = check(&l, Mat::from_fn(1, 1, |_, _| 0.01).as_ref(), &f).unwrap();
        assert!(small.stable && small.true_norm.is_some());
        let k = small.gain_margin.expect("a lag limits the gain");
        assert!(k > 1.0);
        // At the margin the loop is on the edge; above it, unstable.
        let over = check(&l, Mat::from_fn(1, 1, |_, _| 0.01 * k * 1.01).as_ref(), &f).unwrap();
        assert!(!over.stable && over.true_norm.is_none());
        let under = check(&l, Mat::from_fn(1, 1, |_, _| 0.01 * k * 0.99).as_ref(), &f).unwrap();
        assert!(under.stable);
    }
}
