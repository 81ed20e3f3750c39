//! Closed-form natural frequencies of a uniform Euler–Bernoulli beam.
//!
//! `ωₙ = (βₙL)² √(EI / (ρA L⁴))`, with `βₙL` the roots of the frequency
//! equation of the two supports (e.g. Blevins, *Formulas for Natural
//! Frequency and Mode Shape*, table 8-1):
//!
//! | supports | frequency equation | rigid-body modes |
//! |---|---|---|
//! | clamped–free | `1 + cos βL cosh βL = 0` | 0 |
//! | clamped–clamped, free–free | `cos βL cosh βL = 1` | 0, 2 |
//! | pinned–pinned | `sin βL = 0` | 0 |
//! | clamped–pinned, pinned–free | `tan βL = tanh βL` | 0, 1 |
//!
//! These are the references the Galerkin model is tested against.

use crate::beam::fem::{Beam, Support};

/// Characteristic functions, divided by `cosh βL` so they stay bounded.
fn characteristic(a: Support, b: Support) -> (fn(f64) -> f64, usize) {
    use Support::*;
    let cantilever: fn(f64) -> f64 = |x| x.cos() + 1.0 / x.cosh();
    let fixed_or_free: fn(f64) -> f64 = |x| x.cos() - 1.0 / x.cosh();
    let pinned_pinned: fn(f64) -> f64 = |x| x.sin();
    let propped: fn(f64) -> f64 = |x| x.sin() - x.cos() * x.tanh();
    match (a, b) {
        (Clamped, Free) | (Free, Clamped) => (cantilever, 0),
        (Clamped, Clamped) => (fixed_or_free, 0),
        (Free, Free) => (fixed_or_free, 2),
        (Pinned, Pinned) => (pinned_pinned, 0),
        (Clamped, Pinned) | (Pinned, Clamped) => (propped, 0),
        (Pinned, Free) | (Free, Pinned) => (propped, 1),
    }
}

/// The first `count` roots `βₙL` (rigid-body modes as 0) for the two supports.
pub fn beta_l(root: Support, tip: Support, count: usize) -> Vec<f64> {
    let (f, rigid) = characteristic(root, tip);
    let mut out = vec![0.0; rigid.min(count)];
    // Roots are about π apart; a step of 0.05 cannot jump over two of them.
    let step = 0.05;
    let mut lo = 0.5;
    while out.len() < count {
        let hi = lo + step;
        let (flo, fhi) = (f(lo), f(hi));
        if flo == 0.0 {
            out.push(lo);
        } else if flo * fhi < 0.0 {
            // The root where `f` leaves the sign it has at `lo`.
            let turned = |m: f64| Ok::<_, std::convert::Infallible>(f(m) * flo <= 0.0);
            let done = |a: f64, b: f64| b - a < 1e-15 * 0.5 * (a + b);
            let Ok((a, b)) = crate::search::bisect(turned, (lo, hi), done, 200);
            out.push(0.5 * (a + b));
        }
        lo = hi;
    }
    out
}

/// The first `count` natural frequencies of `beam` in rad/s.
pub fn natural_frequencies(beam: &Beam, count: usize) -> Vec<f64> {
    let c = &beam.config;
    let scale = (beam.bending_stiffness / (beam.mass_per_length * c.length_m.powi(4))).sqrt();
    beta_l(c.root, c.tip, count)
        .into_iter()
        .map(|b| b * b * scale)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use Support::*;

    #[test]
    fn textbook_roots() {
        // Blevins, table 8-1, to the printed digits.
        let cases: [(Support, Support, &[f64]); 5] = [
            (
                Clamped,
                Free,
                &[1.875_104_07, 4.694_091_13, 7.854_757_44, 10.995_540_7],
            ),
            (
                Clamped,
                Clamped,
                &[4.730_040_74, 7.853_204_62, 10.995_607_8],
            ),
            (Free, Free, &[0.0, 0.0, 4.730_040_74, 7.853_204_62]),
            (Clamped, Pinned, &[3.926_602_31, 7.068_582_75, 10.210_176_1]),
            (Pinned, Free, &[0.0, 3.926_602_31, 7.068_582_75]),
        ];
        for (a, b, want) in cases {
            let got = beta_l(a, b, want.len());
            for (g, w) in got.iter().zip(want) {
                crate::assert_close!(g, w, abs = 1e-7, "{a:?}-{b:?}: {got:?}");
            }
        }
        let pp = beta_l(Pinned, Pinned, 5);
        for (n, b) in pp.iter().enumerate() {
            crate::assert_close!(b, (n + 1) as f64 * std::f64::consts::PI, abs = 1e-12);
        }
    }

    #[test]
    fn high_roots_approach_their_asymptotes() {
        let cf = beta_l(Clamped, Free, 30);
        let n = 30.0;
        crate::assert_close!(
            cf[29],
            (2.0 * n - 1.0) * std::f64::consts::FRAC_PI_2,
            abs = 1e-12
        );
    }
}
