//! Exact response of damped modes to a sampled force (the paper's Duhamel
//! integral, eq. 5.6 and 6.3), without quadrature.
//!
//! Between two samples the force is taken as the straight line through
//! them, and over one such ramp a mode `ẍ + 2ζωẋ + ω²x = f(t)` has a
//! closed-form solution. Writing it as `s_{k+1} = Φ s_k + Γa f_k + Γb (f_{k+1}
//! − f_k)` for the state `s = (x, ẋ)`, the matrices come from one
//! exponential of a 4×4 block matrix (Van Loan, *Computing integrals
//! involving the matrix exponential*, IEEE TAC 1978):
//! `exp([[Ah, e₂h, 0], [0, 0, 1], [0, 0, 0]]) = [[Φ, Γa, Γb], [0, 1, 1], [0, 0, 1]]`.
//! That one formula covers under-, critically and over-damped and undamped
//! modes alike (the paper's §6 read ζ ≥ 1 as instability; it is not), and
//! each step costs a handful of flops: O(modes × samples).

use crate::dynamics::Mode;

/// One mode's exact one-step map for piecewise-linear forcing at step `h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RampStep {
    phi: [[f64; 2]; 2],
    /// Response to the force at the start of the step.
    gamma_a: [f64; 2],
    /// Response to the force's rise over the step.
    gamma_b: [f64; 2],
}

/// `exp(X)` of a 4×4 matrix by scaling and squaring a Taylor series: with
/// the norm scaled below ½, 20 terms reach a truncation error under 1e-25.
fn expm4(x: [[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let norm = x
        .iter()
        .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scale = 0.5f64.powi(squarings);
    let a = x.map(|r| r.map(|v| v * scale));
    let mul = |p: &[[f64; 4]; 4], q: &[[f64; 4]; 4]| {
        let mut out = [[0.0; 4]; 4];
        for i in 0..4 {
            for k in 0..4 {
                for j in 0..4 {
                    out[i][j] += p[i][k] * q[k][j];
                }
            }
        }
        out
    };
    let mut term = [[0.0; 4]; 4];
    let mut sum = [[0.0; 4]; 4];
    for i in 0..4 {
        term[i][i] = 1.0;
        sum[i][i] = 1.0;
    }
    for n in 1..=20 {
        term = mul(&term, &a).map(|r| r.map(|v| v / n as f64));
        for i in 0..4 {
            for j in 0..4 {
                sum[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        sum = mul(&sum, &sum);
    }
    sum
}

impl RampStep {
    /// The map for `mode` at sampling interval `h` (s, > 0).
    ///
    /// The exponential is taken in balanced variables, so that every entry
    /// of the block matrix is O(ωh) or 1 and rounding does not build up
    /// over millions of steps: the state `(x, ẋ/ω)`, the force as the static
    /// deflection `f/ω²` it would cause, and time within a step as `τ/h`.
    pub fn new(mode: Mode, h: f64) -> Self {
        let (w, z) = (mode.omega, mode.zeta);
        if w == 0.0 {
            // A rigid-body mode, ẍ = f: the ramp integrates in closed form.
            return RampStep {
                phi: [[1.0, h], [0.0, 1.0]],
                gamma_a: [h * h / 2.0, h],
                gamma_b: [h * h / 6.0, h / 2.0],
            };
        }
        let wh = w * h;
        let e = expm4([
            [0.0, wh, 0.0, 0.0],
            [-wh, -2.0 * z * wh, wh, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 0.0],
        ]);
        // Back to (x, ẋ) and the force itself: x = y₁, ẋ = ω·y₂, g = f/ω².
        let w2 = w * w;
        RampStep {
            phi: [[e[0][0], e[0][1] / w], [w * e[1][0], e[1][1]]],
            gamma_a: [e[0][2] / w2, e[1][2] / w],
            gamma_b: [e[0][3] / w2, e[1][3] / w],
        }
    }

    /// Advances the state `(x, ẋ)` over one interval in which the force
    /// goes linearly from `f0` to `f1`.
    #[inline]
    pub fn advance(&self, s: [f64; 2], f0: f64, f1: f64) -> [f64; 2] {
        let rise = f1 - f0;
        [
            self.phi[0][0] * s[0]
                + self.phi[0][1] * s[1]
                + self.gamma_a[0] * f0
                + self.gamma_b[0] * rise,
            self.phi[1][0] * s[0]
                + self.phi[1][1] * s[1]
                + self.gamma_a[1] * f0
                + self.gamma_b[1] * rise,
        ]
    }
}

/// States below this are flushed to zero (see [`modal_response`]).
const TINY: f64 = 1e-280;

/// Displacement and velocity of one mode, from rest, under the modal force
/// `force` sampled every `h` seconds.
pub fn modal_response(mode: Mode, h: f64, force: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let step = RampStep::new(mode, h);
    let mut x = Vec::with_capacity(force.len());
    let mut v = Vec::with_capacity(force.len());
    let mut s = [0.0, 0.0];
    if let Some(&first) = force.first() {
        x.push(0.0);
        v.push(0.0);
        let mut f0 = first;
        for &f1 in &force[1..] {
            s = step.advance(s, f0, f1);
            // A decayed mode would sink into subnormal numbers, which cost
            // a hundred times more per operation; below 1e-280 it is zero.
            for v in &mut s {
                if v.abs() < TINY {
                    *v = 0.0;
                }
            }
            x.push(s[0]);
            v.push(s[1]);
            f0 = f1;
        }
    }
    (x, v)
}

/// `Σᵢ wᵢ·xᵢ(t)` and `Σᵢ wᵢ·ẋᵢ(t)` over `modes` from rest under the modal
/// forces `fᵢ(t) = force(t)` (scale a mode's force into its weight): the
/// response at one point, without storing any mode's history.
///
/// All modes advance together sample by sample, their step matrices laid
/// out in groups of four, so the inner loop is straight-line arithmetic
/// the compiler can vectorise: O(modes × samples) time and O(samples)
/// memory.
pub fn superposed_response(
    modes: &[Mode],
    weights: &[f64],
    h: f64,
    force: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    const LANES: usize = 4;
    let m = modes.len().min(weights.len());
    // Modes in groups of LANES (padded with idle ones of weight 0), so each
    // lane keeps its own partial sums: no single chain of additions runs
    // through all modes, and the lanes can go side by side.
    let groups = m.div_ceil(LANES);
    let idle = RampStep {
        phi: [[0.0; 2]; 2],
        gamma_a: [0.0; 2],
        gamma_b: [0.0; 2],
    };
    let steps: Vec<RampStep> = (0..groups * LANES)
        .map(|i| {
            if i < m {
                RampStep::new(modes[i], h)
            } else {
                idle
            }
        })
        .collect();
    let lanes = |f: fn(&RampStep) -> f64| -> Vec<[f64; LANES]> {
        (0..groups)
            .map(|g| std::array::from_fn(|j| f(&steps[g * LANES + j])))
            .collect()
    };
    let (p00, p01) = (lanes(|s| s.phi[0][0]), lanes(|s| s.phi[0][1]));
    let (p10, p11) = (lanes(|s| s.phi[1][0]), lanes(|s| s.phi[1][1]));
    let (a0, a1) = (lanes(|s| s.gamma_a[0]), lanes(|s| s.gamma_a[1]));
    let (b0, b1) = (lanes(|s| s.gamma_b[0]), lanes(|s| s.gamma_b[1]));
    let w: Vec<[f64; LANES]> = (0..groups)
        .map(|g| {
            std::array::from_fn(|j| {
                if g * LANES + j < m {
                    weights[g * LANES + j]
                } else {
                    0.0
                }
            })
        })
        .collect();
    let (mut x, mut v) = (vec![[0.0; LANES]; groups], vec![[0.0; LANES]; groups]);
    let mut disp = Vec::with_capacity(force.len());
    let mut vel = Vec::with_capacity(force.len());
    if force.is_empty() {
        return (disp, vel);
    }
    disp.push(0.0);
    vel.push(0.0);
    for k in 1..force.len() {
        let (f0, rise) = (force[k - 1], force[k] - force[k - 1]);
        let (mut dsum, mut vsum) = ([0.0; LANES], [0.0; LANES]);
        for g in 0..groups {
            for j in 0..LANES {
                let nx =
                    p00[g][j] * x[g][j] + p01[g][j] * v[g][j] + a0[g][j] * f0 + b0[g][j] * rise;
                let nv =
                    p10[g][j] * x[g][j] + p11[g][j] * v[g][j] + a1[g][j] * f0 + b1[g][j] * rise;
                // Flush decayed states before they turn subnormal (slow).
                x[g][j] = if nx.abs() < TINY { 0.0 } else { nx };
                v[g][j] = if nv.abs() < TINY { 0.0 } else { nv };
                dsum[j] += w[g][j] * x[g][j];
                vsum[j] += w[g][j] * v[g][j];
            }
        }
        disp.push(dsum.iter().sum());
        vel.push(vsum.iter().sum());
    }
    (disp, vel)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unit-step response of `ẍ + 2ζωẋ + ω²x = 1` from rest, in closed form
    /// for each damping regime.
    fn step_closed_form(w: f64, z: f64, t: f64) -> f64 {
        let static_x = 1.0 / (w * w);
        if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            static_x * (1.0 - (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin()))
        } else if z == 1.0 {
            static_x * (1.0 - (-w * t).exp() * (1.0 + w * t))
        } else {
            let r = (z * z - 1.0).sqrt();
            let (s1, s2) = (-w * (z - r), -w * (z + r));
            static_x * (1.0 + (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s1 - s2))
        }
    }

    #[test]
    fn superposed_response_is_the_weighted_sum_of_each_modes_own() {
        let h = 1e-4;
        let force: Vec<f64> = (0..3000)
            .map(|k| ((k * 13 % 7) as f64 - 3.0) + if k < 12 { 50.0 } else { 0.0 })
            .collect();
        let modes = [
            Mode {
                omega: 0.0,
                zeta: 0.0,
            },
            Mode {
                omega: 80.0,
                zeta: 0.02,
            },
            Mode {
                omega: 900.0,
                zeta: 1.0,
            },
            Mode {
                omega: 5000.0,
                zeta: 3.0,
            },
        ];
        let w = [0.3, -1.5, 2.0, 0.7];
        let (d, v) = superposed_response(&modes, &w, h, &force);
        let (mut de, mut ve) = (vec![0.0; force.len()], vec![0.0; force.len()]);
        for (m, wi) in modes.iter().zip(w) {
            let (x, xd) = modal_response(*m, h, &force);
            for k in 0..force.len() {
                de[k] += wi * x[k];
                ve[k] += wi * xd[k];
            }
        }
        let scale = de.iter().chain(&ve).fold(0.0f64, |a, x| a.max(x.abs()));
        for k in 0..force.len() {
            assert!(
                (d[k] - de[k]).abs() <= 1e-14 * scale && (v[k] - ve[k]).abs() <= 1e-14 * scale,
                "k={k}"
            );
        }
    }

    #[test]
    fn step_force_matches_the_closed_form_in_every_damping_regime() {
        // A force held at 1 from rest at t = 0 is a unit step, exactly.
        let (w, h) = (2.0 * std::f64::consts::PI * 50.0, 1e-4);
        for z in [0.0, 0.01, 0.5, 1.0, 2.0] {
            let force = vec![1.0; 2001];
            let (x, _) = modal_response(Mode { omega: w, zeta: z }, h, &force);
            for (k, xk) in x.iter().enumerate().step_by(97) {
                let e = step_closed_form(w, z, k as f64 * h);
                assert!(
                    (xk - e).abs() <= 1e-12 / (w * w),
                    "ζ={z} t={}: {xk} vs {e}",
                    k as f64 * h
                );
            }
        }
    }

    #[test]
    fn short_pulse_reproduces_the_impulse_response_of_eq_5_4_and_6_2() {
        // A triangular pulse of area I far shorter than the period acts as
        // an impulse: x(t) = I/ω_d · e^(−ζωt) sin(ω_d t) after it.
        let (w, z, h) = (300.0, 0.02, 1e-6);
        let mut force = vec![0.0; 40_001];
        force[1] = 1.0 / h; // area 1: two ramps of half a sample each
        let (x, _) = modal_response(Mode { omega: w, zeta: z }, h, &force);
        let wd = w * (1.0 - z * z).sqrt();
        for k in (1000..40_001).step_by(1000) {
            let t = (k - 1) as f64 * h; // the pulse's centroid is sample 1
            let e = (-z * w * t).exp() * (wd * t).sin() / wd;
            // The pulse's width (2h) shifts the answer by O((ωh)²).
            assert!((x[k] - e).abs() <= 1e-7 / wd, "t={t}: {} vs {e}", x[k]);
        }
    }

    /// Reference: the Duhamel convolution `x(t) = ∫ g(t − τ) f(τ) dτ` with the
    /// impulse response `g`, by composite Simpson on a fine sub-grid of the
    /// piecewise-linear force.
    fn convolution(w: f64, z: f64, h: f64, force: &[f64], k: usize) -> f64 {
        let wd = w * (1.0 - z * z).sqrt();
        let g = |t: f64| (-z * w * t).exp() * (wd * t).sin() / wd;
        let t = k as f64 * h;
        let sub = 64;
        let mut sum = 0.0;
        for j in 0..k {
            for s in 0..sub {
                let (a, b) = (
                    j as f64 * h + s as f64 * h / sub as f64,
                    j as f64 * h + (s + 1) as f64 * h / sub as f64,
                );
                let f = |tau: f64| {
                    let u = (tau - j as f64 * h) / h;
                    (force[j] * (1.0 - u) + force[j + 1] * u) * g(t - tau)
                };
                sum += (b - a) / 6.0 * (f(a) + 4.0 * f(0.5 * (a + b)) + f(b));
            }
        }
        sum
    }

    #[test]
    fn recursion_matches_direct_convolution() {
        let (w, z, h) = (2.0 * std::f64::consts::PI * 120.0, 0.03, 2e-4);
        // A hammer-like half-sine pulse with noise-like wiggles.
        let force: Vec<f64> = (0..400)
            .map(|k| {
                let t = k as f64 * h;
                let pulse = if t < 1.2e-3 {
                    (std::f64::consts::PI * t / 1.2e-3).sin()
                } else {
                    0.0
                };
                100.0 * pulse + 0.3 * ((k * 37 % 11) as f64 - 5.0)
            })
            .collect();
        let (x, _) = modal_response(Mode { omega: w, zeta: z }, h, &force);
        let scale = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for k in [5, 17, 60, 150, 399] {
            let e = convolution(w, z, h, &force, k);
            assert!((x[k] - e).abs() <= 1e-9 * scale, "k={k}: {} vs {e}", x[k]);
        }
    }

    #[test]
    fn undamped_mode_conserves_energy_after_the_force_ends() {
        let (w, h) = (2.0 * std::f64::consts::PI * 80.0, 5e-5);
        let mut force = vec![0.0; 100_000];
        for (k, f) in force.iter_mut().enumerate().take(30) {
            *f = (std::f64::consts::PI * k as f64 / 29.0).sin();
        }
        let (x, v) = modal_response(
            Mode {
                omega: w,
                zeta: 0.0,
            },
            h,
            &force,
        );
        let energy = |k: usize| 0.5 * v[k] * v[k] + 0.5 * w * w * x[k] * x[k];
        let e0 = energy(30);
        // Φ is a rotation to rounding: det Φ = 1 within a few ulps, so the
        // energy may drift by at most that much per step.
        for k in (30..100_000).step_by(9_999) {
            let drift = (energy(k) / e0 - 1.0).abs();
            assert!(
                drift <= 4.0 * f64::EPSILON * (k - 30) as f64 + 1e-15,
                "k={k}: {drift}"
            );
        }
    }
}
