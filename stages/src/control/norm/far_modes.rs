//! The modes far above a frequency, summed at once: what makes a fine
//! mesh's every-mode loop cost `O(modes near s)` per evaluation instead of
//! `O(modes)`.
//!
//! A 3000-element beam has 3000 modes, of which a few dozen resonate below
//! the sensor chain's band; the rest (over-damped under Rayleigh damping,
//! or far above the band) are smooth there. Each branch-and-bound interval
//! of [`crate::control::chain::feedback`] and [`crate::control::norm`] nevertheless summed every
//! mode, twice (the value and slope at its centre, and the bounds of the
//! derivatives), which made the interval bounds 85 % of a fine mesh's Monte
//! Carlo.
//!
//! **The value.** With the modes ordered by the modulus of their nearer
//! pole, `ρᵢ = min(|pᵢ₁|, |pᵢ₂|)`, the modes with `ρᵢ ≥ R|s|`
//! ([`REACH`]) are summed by their power series at 0:
//! `1/Δᵢ(s) = 1/((s − pᵢ₁)(s − pᵢ₂)) = Σₖ cᵢₖ sᵏ`, so their part of `T`
//! is `s Σₖ Mₖ sᵏ` with `Mₖ = Σᵢ cᵢₖ bᵢbᵢᵀ`, kept as suffix sums over the
//! ordered modes (any split is one lookup). Writing `uⱼ = s/pᵢⱼ`
//! (`|uⱼ| ≤ θ = 1/R`), `|cᵢₖ sᵏ| ≤ (k + 1)θᵏ/ωᵢ²`, so the terms from
//! [`TERMS`] on are below `θᴷ(K + 1)/(1 − θ)²` of the modes' own size:
//! 1.5e-20 with `R = 8`, `K = 24`, beneath rounding. The slope `T'`
//! follows from the same moments. Nearer `s = 0` the ratio is smaller
//! than `1/R` and fewer terms reach the same remainder (`terms_for`).
//!
//! **The bounds.** On a segment `j[lo, hi]` with `hi ≤ ρᵢ/R` every pole is
//! at least `(1 − θ)|pᵢⱼ|` from it and at most `(1 + θ)|pᵢⱼ|`, so the
//! per-mode bounds of `norm::mode_bounds` are bounded in turn by
//! `(1 − θ)⁻ᵏ` times sums of `‖bᵢ‖²/ωᵢ²ᵐ` and `‖bᵢ‖²ζᵢ/ωᵢ²ᵐ⁻¹`, again
//! suffix sums: upper limits a little above the per-mode ones (by at most
//! `(9/8)²(8/7)⁶ ≈ 2.8` on these modes, whose part is small), still
//! rigorous.

use faer::c64;

/// A mode counts as far from `s` when its nearer pole is at least this
/// many times `|s|` from the origin.
pub(crate) const REACH: f64 = 8.0;

/// Terms of the power series kept (see the module notes for the
/// remainder).
pub(crate) const TERMS: usize = 24;

/// The terms the series needs at `θ = |s|/ρ` of the nearest far mode: the
/// fewest `K` whose remainder in the slope, `θᴷ(K + 1)²/(1 − θ)³` of the
/// modes' size, is below 1e-19, at most [`TERMS`] (which the farthest
/// point, `θ = 1/R`, takes). Near `s = 0`, where most of a loop's far
/// modes are evaluated, a few terms do.
fn terms_for(theta: f64) -> usize {
    if theta.is_nan() || theta <= 0.0 {
        return 1;
    }
    let scale = (1.0 - theta.min(0.5)).powi(3);
    let mut power = 1.0;
    for k in 1..TERMS {
        power *= theta;
        if power * ((k + 1) * (k + 1)) as f64 <= 1e-19 * scale {
            return k;
        }
    }
    TERMS
}

/// The suffix sums the far modes are evaluated and bounded from.
#[derive(Debug, Clone, Default)]
pub(crate) struct FarModes {
    /// Mode indices, ascending in `ρᵢ`.
    pub(crate) order: Vec<usize>,
    /// `ρ` of `order[k]`.
    reach: Vec<f64>,
    /// For each split `j` (0..=modes): `Mₖ` over `order[j..]`, `TERMS`
    /// row-major `p×p` blocks.
    moments: Vec<f64>,
    /// For each split: `Σ‖bᵢ‖²/ωᵢ²`, `/ωᵢ⁴`, `/ωᵢ⁶`, `Σ‖bᵢ‖²·2ζᵢωᵢ/ωᵢ⁴`,
    /// `/ωᵢ⁶`.
    sums: Vec<[f64; 5]>,
    p: usize,
}

impl FarModes {
    /// From modes `(ωᵢ, ζᵢ)`, their inputs (a row per mode) and their two
    /// poles each (`poles[2i]`, `poles[2i + 1]`).
    pub(crate) fn new(
        omega: &[f64],
        zeta: &[f64],
        b: &[Vec<f64>],
        poles: &[c64],
        p: usize,
    ) -> Self {
        let n = omega.len();
        let rho = |i: usize| poles[2 * i].norm().min(poles[2 * i + 1].norm());
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&x, &y| rho(x).total_cmp(&rho(y)));
        let reach: Vec<f64> = order.iter().map(|&i| rho(i)).collect();
        let block = TERMS * p * p;
        let mut moments = vec![0.0; (n + 1) * block];
        let mut sums = vec![[0.0; 5]; n + 1];
        for j in (0..n).rev() {
            let i = order[j];
            let (w, z) = (omega[i], zeta[i]);
            let (head, tail) = moments.split_at_mut((j + 1) * block);
            let (here, next) = (&mut head[j * block..], &tail[..block]);
            here.copy_from_slice(next);
            sums[j] = sums[j + 1];
            // A mode at ω = 0 has ρ = 0 and is never far.
            if w == 0.0 {
                continue;
            }
            let c = series(w, z);
            for (k, ck) in c.iter().enumerate() {
                for a in 0..p {
                    for e in 0..p {
                        here[(k * p + a) * p + e] += ck * b[i][a] * b[i][e];
                    }
                }
            }
            let b2: f64 = b[i].iter().map(|v| v * v).sum();
            let (w2, d) = (w * w, 2.0 * z * w);
            let add = [
                b2 / w2,
                b2 / (w2 * w2),
                b2 / (w2 * w2 * w2),
                b2 * d / (w2 * w2),
                b2 * d / (w2 * w2 * w2),
            ];
            for (s, a) in sums[j].iter_mut().zip(add) {
                *s += a;
            }
        }
        FarModes {
            order,
            reach,
            moments,
            sums,
            p,
        }
    }

    /// The first position in `order` from which every mode is far from a
    /// point of modulus `radius`.
    pub(crate) fn split(&self, radius: f64) -> usize {
        // A NaN point has every mode near: summed one by one, it stays NaN.
        if radius.is_nan() {
            return self.reach.len();
        }
        self.reach.partition_point(|&r| r < REACH * radius)
    }

    /// The far modes' part of `T(s)` and `T'(s)` from `split` on, added
    /// into `t` and `dt` (row-major `p×p`).
    pub(crate) fn add_value(&self, split: usize, s: c64, t: &mut [c64], dt: &mut [c64]) {
        let p = self.p;
        let block = TERMS * p * p;
        let m = &self.moments[split * block..(split + 1) * block];
        let terms = self.reach.get(split).map_or(0, |&nearest| {
            terms_for(super::modulus(s.re, s.im) / nearest)
        });
        // T = s Σ Mₖ sᵏ, T' = Σ (k + 1) Mₖ sᵏ, by Horner from the top.
        for e in 0..p * p {
            let (mut value, mut slope) = (c64::new(0.0, 0.0), c64::new(0.0, 0.0));
            for k in (0..terms).rev() {
                let mk = m[k * p * p + e];
                value = value * s + mk;
                slope = slope * s + mk * (k + 1) as f64;
            }
            t[e] += value * s;
            dt[e] += slope;
        }
    }

    /// Upper limits of the far modes' `Σ‖bᵢ‖² sup|tᵢ⁽ᵏ⁾|`, `k = 0, 1, 2`,
    /// on `j[lo, hi]`, from `split` on (every one of them far from `hi`).
    pub(crate) fn bounds(&self, split: usize, hi: f64) -> [f64; 3] {
        let Some(&nearest) = self.reach.get(split) else {
            return [0.0; 3];
        };
        let theta = hi / nearest;
        let [a0, a1, a2, z1, z2] = self.sums[split];
        let (lo1, up1) = (1.0 - theta, 1.0 + theta);
        let lo2 = lo1 * lo1;
        // |Δᵢ| ≥ (1 − θ)²ωᵢ² and |s − pᵢⱼ| ≤ (1 + θ)|pᵢⱼ| on the segment.
        let sup0 = hi * a0 / lo2;
        let sup1 = (a0 + hi * hi * a1) / (lo2 * lo2);
        let second = hi * up1 * up1 * a1 + 2.0 * hi * (a1 + hi * hi * a2) + z1 + hi * hi * z2;
        let sup2 = 2.0 * second / (lo2 * lo2 * lo2);
        [sup0, sup1, sup2]
    }
}

/// `cₖ` of `1/(s² + 2ζωs + ω²) = Σₖ cₖ sᵏ`: `c₀ = 1/ω²`,
/// `c₁ = −2ζω c₀/ω²`, `cₖ = −(2ζω cₖ₋₁ + cₖ₋₂)/ω²` (the series of the
/// quotient, whose dominant solution the recurrence follows).
fn series(w: f64, z: f64) -> [f64; TERMS] {
    let (w2, d) = (w * w, 2.0 * z * w);
    let mut c = [0.0; TERMS];
    c[0] = 1.0 / w2;
    if TERMS > 1 {
        c[1] = -d * c[0] / w2;
    }
    for k in 2..TERMS {
        c[k] = -(d * c[k - 1] + c[k - 2]) / w2;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::norm::{self, Reduced, distance_to_axis_segment, modulus};
    use crate::testing::rayleigh_beam;

    /// `T(s)`, `T'(s)` and `Σᵢ‖bᵢ‖²(|tᵢ| + |tᵢ'|)` mode by mode: the reference.
    fn direct(r: &Reduced, s: c64) -> (Vec<c64>, Vec<c64>, f64) {
        let p = r.p;
        let (mut t, mut dt, mut size) = (
            vec![c64::new(0.0, 0.0); p * p],
            vec![c64::new(0.0, 0.0); p * p],
            0.0,
        );
        for ((&w, &z), b) in r.omega.iter().zip(&r.zeta).zip(&r.b) {
            let q = s * s + s * (2.0 * z * w) + w * w;
            let (f, df) = (s / q, (c64::new(w * w, 0.0) - s * s) / (q * q));
            for e in 0..p * p {
                t[e] += f * b[e / p] * b[e % p];
                dt[e] += df * b[e / p] * b[e % p];
            }
            size += b.iter().map(|v| v * v).sum::<f64>() * (f.norm() + df.norm());
        }
        (t, dt, size)
    }

    /// The per-mode bounds of `norm::mode_bounds` over every mode.
    fn per_mode_bounds(r: &Reduced, poles: &[c64], lo: f64, hi: f64) -> [f64; 3] {
        let far = |q: c64| modulus(q.re, q.im - lo).max(modulus(q.re, q.im - hi));
        let mut sums = [0.0; 3];
        for i in 0..r.omega.len() {
            let (w, z) = (r.omega[i], r.zeta[i]);
            let (p1, p2) = (poles[2 * i], poles[2 * i + 1]);
            let near = distance_to_axis_segment(p1, lo, hi) * distance_to_axis_segment(p2, lo, hi);
            let b2: f64 = r.b[i].iter().map(|v| v * v).sum();
            let second = hi * far(p1) * far(p2) + (w * w + hi * hi) * (2.0 * hi + 2.0 * z * w);
            sums[0] += b2 * hi / near;
            sums[1] += b2 * (w * w + hi * hi) / (near * near);
            sums[2] += b2 * 2.0 * second / (near * near * near);
        }
        sums
    }

    fn fine_loop() -> Reduced {
        // 600 modes to 4.3 GHz, 593 of them over-damped: most are far
        // from any frequency below a few kHz.
        Reduced::exact(&rayleigh_beam(600, 2)).unwrap()
    }

    /// The series' length: the remainder criterion holds at the count
    /// chosen, it grows with `θ`, and the farthest point takes them all.
    #[test]
    fn the_series_takes_the_terms_its_remainder_needs() {
        let mut previous = 0;
        for k in 0..=60 {
            let theta = 10f64.powf(-12.0 + 0.2 * k as f64).min(1.0 / REACH);
            let terms = terms_for(theta);
            assert!(terms >= previous && terms <= TERMS, "θ = {theta}: {terms}");
            let remainder = theta.powi(terms as i32) * ((terms + 1) * (terms + 1)) as f64;
            assert!(
                terms == TERMS || remainder <= 1e-19 * (1.0 - theta).powi(3),
                "θ = {theta}"
            );
            previous = terms;
        }
        assert_eq!(terms_for(1.0 / REACH), TERMS);
        assert_eq!(terms_for(0.0), 1);
    }

    #[test]
    fn far_modes_by_their_series_are_the_mode_by_mode_sum() {
        let r = fine_loop();
        let mut far_used = 0;
        for k in 0..=90 {
            let w = 10f64.powf(k as f64 / 10.0);
            for s in [
                c64::new(0.0, w),
                c64::new(0.3 * w, w),
                c64::new(-w, 0.5 * w),
            ] {
                let (t, dt) = r.t_and_derivative(s);
                let (want, want_dt, size) = direct(&r, s);
                if r.far.split(s.norm()) < r.omega.len() {
                    far_used += 1;
                }
                for e in 0..4 {
                    let n = r.omega.len();
                    crate::assert_close!(
                        (t[(e / 2, e % 2)] - want[e]).norm(),
                        0.0,
                        eps_n = n,
                        scale = size,
                        "T at {s}"
                    );
                    crate::assert_close!(
                        (dt[(e / 2, e % 2)] - want_dt[e]).norm(),
                        0.0,
                        eps_n = n,
                        scale = size,
                        "T' at {s}"
                    );
                }
            }
        }
        // Every point below the over-damped modes' slow poles (which
        // crowd −1/α2 = −2000 rad/s here) sums them by their series: the
        // 24 frequencies to 250 rad/s, on each of the three lines.
        assert!(far_used >= 72, "{far_used}");
    }

    #[test]
    fn far_modes_bound_what_the_per_mode_bounds_bound() {
        let r = fine_loop();
        let poles = norm::open_loop_poles(&r);
        for (lo, hi) in [
            (0.0, 10.0),
            (70.0, 80.0),
            (900.0, 2e3),
            (1e4, 3e4),
            (2e5, 2.5e5),
            (1e7, 2e7),
        ] {
            let split = r.far.split(hi);
            let fast = norm::mode_bounds(&r, &poles, lo, hi);
            let slow = per_mode_bounds(&r, &poles, lo, hi);
            // Never below the per-mode bound (which bounds the truth),
            // and above it by at most the relaxation's factor on the far
            // part: (1 − θ)⁻², (1 − θ)⁻⁴, (1 + θ)²(1 − θ)⁻⁶ at θ = 1/R.
            let theta = 1.0 / REACH;
            let most = [
                (1.0 - theta).powi(-2),
                (1.0 - theta).powi(-4),
                (1.0 + theta).powi(2) * (1.0 - theta).powi(-6),
            ];
            for k in 0..3 {
                let (f, s) = (fast[k], slow[k]);
                assert!(f >= s * (1.0 - 1e-12), "k={k} on [{lo}, {hi}]: {f} < {s}");
                assert!(
                    f <= most[k] * s * (1.0 + 1e-12),
                    "k={k} on [{lo}, {hi}]: {f} vs {s}"
                );
            }
            // The true size of T on the segment lies below the bound.
            for j in 0..=50 {
                let s = c64::new(0.0, lo + (hi - lo) * j as f64 / 50.0);
                let (t, _, _) = direct(&r, s);
                let energy: f64 = t.iter().map(|v| v.norm()).fold(0.0, f64::max);
                assert!(energy <= fast[0], "|T| = {energy} above {} at {s}", fast[0]);
            }
            // Below the slow poles' crowd at 1/α2 = 2000 rad/s (over R),
            // only the seven resonant modes are summed one by one.
            if hi * REACH < 2000.0 {
                assert!(split <= 7, "[{lo}, {hi}]: split {split}");
            }
        }
    }

    #[test]
    fn the_series_recurrence_is_the_quotient() {
        // (s² + 2ζωs + ω²) Σ cₖsᵏ = 1: the product's coefficients vanish.
        for (w, z) in [(3.0, 0.01), (1e4, 2.5), (2e9, 5e5)] {
            let c = series(w, z);
            let (w2, d) = (w * w, 2.0 * z * w);
            crate::assert_close!(w2 * c[0], 1.0, eps_n = 2, scale = 1.0);
            for k in 1..TERMS {
                let back = if k >= 2 { c[k - 2] } else { 0.0 };
                let residual = w2 * c[k] + d * c[k - 1] + back;
                let size = (w2 * c[k]).abs() + (d * c[k - 1]).abs() + back.abs();
                crate::assert_close!(residual, 0.0, eps_n = 4, scale = size, "k={k}");
            }
        }
    }
}
