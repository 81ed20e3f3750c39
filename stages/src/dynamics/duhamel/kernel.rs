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
use crate::dynamics::exponential::expm;
use faer::{Mat, c64};

/// One mode's exact one-step map for piecewise-linear forcing at step `h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RampStep {
    phi: [[f64; 2]; 2],
    /// Response to the force at the start of the step, `Γa − Γb` (with
    /// `Γa` the response to a force held at 1 and `Γb` to one rising from 0
    /// to 1), and to the force at its end, `Γb`: `f0·Γa + (f1 − f0)·Γb`
    /// regrouped, one operation less per step.
    from_start: [f64; 2],
    from_end: [f64; 2],
}

/// `exp(X)` of the 4×4 block matrix ([`crate::dynamics::exponential`]).
fn expm4(x: [[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let e = expm(&Mat::from_fn(4, 4, |i, j| x[i][j]));
    std::array::from_fn(|i| std::array::from_fn(|j| e[(i, j)]))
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
                from_start: [h * h / 3.0, h / 2.0],
                from_end: [h * h / 6.0, h / 2.0],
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
        let (gamma_a, gamma_b) = ([e[0][2] / w2, e[1][2] / w], [e[0][3] / w2, e[1][3] / w]);
        RampStep {
            phi: [[e[0][0], e[0][1] / w], [w * e[1][0], e[1][1]]],
            from_start: [gamma_a[0] - gamma_b[0], gamma_a[1] - gamma_b[1]],
            from_end: gamma_b,
        }
    }

    /// Advances the state `(x, ẋ)` over one interval in which the force
    /// goes linearly from `f0` to `f1`.
    #[inline]
    pub fn advance(&self, s: [f64; 2], f0: f64, f1: f64) -> [f64; 2] {
        // The same operations in the same order as the superposition
        // kernel's, so the two agree to the last bit mode by mode.
        [
            self.phi[0][0] * s[0]
                + self.phi[0][1] * s[1]
                + self.from_start[0] * f0
                + self.from_end[0] * f1,
            self.phi[1][0] * s[0]
                + self.phi[1][1] * s[1]
                + self.from_start[1] * f0
                + self.from_end[1] * f1,
        ]
    }
}

impl RampStep {
    /// The map's transfer from force samples to the state at `z`:
    /// `(zI − Φ)⁻¹ (Γa − Γb + zΓb)`, i.e. what `advance` does to a sampled
    /// force, in the frequency domain. At `z = e^{sh}` it is the record-
    /// to-record transfer a simulated test has: the mode's receptance
    /// `1/(s² + 2ζωs + ω²)` (and `s` times it) as `h → 0`, and at finite
    /// `h` the receptance seen through the straight-line hold between
    /// samples (a `sinc²` and its aliases).
    pub fn transfer(&self, z: c64) -> [c64; 2] {
        let p = &self.phi;
        let (a, b) = (z - p[0][0], -p[0][1]);
        let (c, d) = (-p[1][0], z - p[1][1]);
        let r = [
            self.from_start[0] + self.from_end[0] * z,
            self.from_start[1] + self.from_end[1] * z,
        ];
        let det = a * d - b * c;
        [(d * r[0] - b * r[1]) / det, (a * r[1] - c * r[0]) / det]
    }
}

/// States below this are flushed to zero (see [`modal_response`]).
const TINY: f64 = 1e-200;

/// How often [`superposed_response`] flushes decayed states.
const FLUSH_EVERY: usize = 128;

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
            // a hundred times more per operation; below 1e-200 it is zero.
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
/// All modes advance together sample by sample, laid out in groups of four
/// lanes with a partial sum each, so the inner loop is straight-line
/// arithmetic over whole vector registers: O(modes × samples) time and
/// O(samples) memory. On x86-64 processors with AVX the same loop is
/// compiled a second time for 256-bit registers and chosen at run time;
/// both compute the same operations in the same order (Rust never fuses a
/// multiply and an add on its own), so the result does not depend on the
/// processor.
pub fn superposed_response(
    modes: &[Mode],
    weights: &[f64],
    h: f64,
    force: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let groups = groups(modes, weights, h);
    let mut disp = vec![0.0; force.len()];
    let mut vel = vec![0.0; force.len()];
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor supports AVX, checked just above.
        unsafe { superpose_avx(&groups, force, &mut disp, &mut vel) };
        return (disp, vel);
    }
    superpose(&groups, force, &mut disp, &mut vel);
    (disp, vel)
}

const LANES: usize = 4;

/// Four modes' step coefficients and output weights, side by side.
#[derive(Debug, Clone, Copy, Default)]
struct Group {
    p00: [f64; LANES],
    p01: [f64; LANES],
    p10: [f64; LANES],
    p11: [f64; LANES],
    a0: [f64; LANES],
    a1: [f64; LANES],
    b0: [f64; LANES],
    b1: [f64; LANES],
    w: [f64; LANES],
}

/// The step coefficients of `modes` in groups of [`LANES`], padded with
/// idle modes of weight 0.
fn groups(modes: &[Mode], weights: &[f64], h: f64) -> Vec<Group> {
    let m = modes.len().min(weights.len());
    // Modes in groups of LANES (padded with idle ones of weight 0), so each
    // lane keeps its own partial sums: no single chain of additions runs
    // through all modes, and the lanes can go side by side.
    (0..m.div_ceil(LANES))
        .map(|g| {
            let mut group = Group::default();
            for j in 0..LANES {
                let i = g * LANES + j;
                if i < m {
                    let s = RampStep::new(modes[i], h);
                    group.p00[j] = s.phi[0][0];
                    group.p01[j] = s.phi[0][1];
                    group.p10[j] = s.phi[1][0];
                    group.p11[j] = s.phi[1][1];
                    group.a0[j] = s.from_start[0];
                    group.a1[j] = s.from_start[1];
                    group.b0[j] = s.from_end[0];
                    group.b1[j] = s.from_end[1];
                    group.w[j] = weights[i];
                }
            }
            group
        })
        .collect()
}

/// [`superpose`] on 256-bit registers, written with intrinsics because the
/// compiler's own vectorisation of it shuffles lanes and loses half the
/// speed. Each operation is the scalar loop's, lane for lane and in the
/// same order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn superpose_avx(groups: &[Group], force: &[f64], disp: &mut [f64], vel: &mut [f64]) {
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_set1_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };
    let load = |a: &[f64; LANES]| {
        // SAFETY: the pointer is to a [f64; 4], the 32 bytes an unaligned
        // load reads.
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    };
    let store = |r: __m256d| {
        let mut a = [0.0; LANES];
        // SAFETY: the pointer is to a [f64; 4], the 32 bytes an unaligned
        // store writes.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), r) };
        a
    };
    let coefficients: Vec<[__m256d; 9]> = groups
        .iter()
        .map(|g| [g.p00, g.p01, g.p10, g.p11, g.a0, g.a1, g.b0, g.b1, g.w].map(|c| load(&c)))
        .collect();
    let mut states = vec![[_mm256_setzero_pd(); 2]; groups.len()];
    let mut k = 1;
    while k < force.len() {
        let block = (k + FLUSH_EVERY).min(force.len());
        for k in k..block {
            let (f0, f1) = (_mm256_set1_pd(force[k - 1]), _mm256_set1_pd(force[k]));
            let (mut dsum, mut vsum) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            for ([p00, p01, p10, p11, a0, a1, b0, b1, w], [x, v]) in
                coefficients.iter().zip(states.iter_mut())
            {
                let nx = _mm256_add_pd(
                    _mm256_add_pd(
                        _mm256_add_pd(_mm256_mul_pd(*p00, *x), _mm256_mul_pd(*p01, *v)),
                        _mm256_mul_pd(*a0, f0),
                    ),
                    _mm256_mul_pd(*b0, f1),
                );
                let nv = _mm256_add_pd(
                    _mm256_add_pd(
                        _mm256_add_pd(_mm256_mul_pd(*p10, *x), _mm256_mul_pd(*p11, *v)),
                        _mm256_mul_pd(*a1, f0),
                    ),
                    _mm256_mul_pd(*b1, f1),
                );
                (*x, *v) = (nx, nv);
                dsum = _mm256_add_pd(dsum, _mm256_mul_pd(*w, nx));
                vsum = _mm256_add_pd(vsum, _mm256_mul_pd(*w, nv));
            }
            let (d, s) = (store(dsum), store(vsum));
            disp[k] = (d[0] + d[1]) + (d[2] + d[3]);
            vel[k] = (s[0] + s[1]) + (s[2] + s[3]);
        }
        for [x, v] in &mut states {
            let flush = |r: __m256d| load(&store(r).map(|s| if s.abs() < TINY { 0.0 } else { s }));
            (*x, *v) = (flush(*x), flush(*v));
        }
        k = block;
    }
}

/// The loop of [`superposed_response`]; `disp` and `vel` come zeroed.
fn superpose(groups: &[Group], force: &[f64], disp: &mut [f64], vel: &mut [f64]) {
    let n = groups.len();
    let (mut x, mut v) = (vec![[0.0; LANES]; n], vec![[0.0; LANES]; n]);
    let mut k = 1;
    while k < force.len() {
        // Decayed states are flushed to zero before they turn subnormal
        // (a hundred times slower per operation), once per block of
        // FLUSH_EVERY samples: off the inner loop, and often enough that a
        // state spends at most a few steps among the subnormals.
        let block = (k + FLUSH_EVERY).min(force.len());
        for k in k..block {
            let (f0, f1) = (force[k - 1], force[k]);
            let (mut dsum, mut vsum) = ([0.0; LANES], [0.0; LANES]);
            for ((g, xg), vg) in groups.iter().zip(x.iter_mut()).zip(v.iter_mut()) {
                for j in 0..LANES {
                    let nx = g.p00[j] * xg[j] + g.p01[j] * vg[j] + g.a0[j] * f0 + g.b0[j] * f1;
                    let nv = g.p10[j] * xg[j] + g.p11[j] * vg[j] + g.a1[j] * f0 + g.b1[j] * f1;
                    xg[j] = nx;
                    vg[j] = nv;
                    dsum[j] += g.w[j] * nx;
                    vsum[j] += g.w[j] * nv;
                }
            }
            disp[k] = (dsum[0] + dsum[1]) + (dsum[2] + dsum[3]);
            vel[k] = (vsum[0] + vsum[1]) + (vsum[2] + vsum[3]);
        }
        for s in x.iter_mut().chain(v.iter_mut()).flatten() {
            if s.abs() < TINY {
                *s = 0.0;
            }
        }
        k = block;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sampled_transfer_tends_to_the_receptance_and_matches_the_recursion() {
        let mode = Mode {
            omega: 2.0 * std::f64::consts::PI * 40.0,
            zeta: 0.02,
        };
        // Fine sampling: the receptance and its rate, to O((ωh)²).
        let h = 1e-5;
        let step = RampStep::new(mode, h);
        let s = c64::new(3.0, 2.0 * std::f64::consts::PI * 55.0);
        let [x, v] = step.transfer((s * h).exp());
        let r = mode.receptance(s);
        crate::assert_close!((x - r).norm(), 0.0, abs = 1e-6 * r.norm());
        crate::assert_close!((v - s * r).norm(), 0.0, abs = 1e-6 * (s * r).norm());
        // Coarse sampling: the transfer is the recursion's own. Driven by
        // f_k = z^k, the state settles to transfer(z)·z^k.
        let h = 1.0 / 300.0;
        let step = RampStep::new(mode, h);
        let z = c64::cis(2.0 * std::f64::consts::PI * 90.0 * h) * 0.999;
        let want = step.transfer(z);
        let (mut state, mut zk) = ([c64::new(0.0, 0.0); 2], c64::new(1.0, 0.0));
        for _ in 0..20_000 {
            let next = zk * z;
            let p = &step.phi;
            state = [
                state[0] * p[0][0]
                    + state[1] * p[0][1]
                    + zk * step.from_start[0]
                    + next * step.from_end[0],
                state[0] * p[1][0]
                    + state[1] * p[1][1]
                    + zk * step.from_start[1]
                    + next * step.from_end[1],
            ];
            zk = next;
        }
        for i in 0..2 {
            let settled = state[i] / zk;
            crate::assert_close!((settled - want[i]).norm(), 0.0, abs = 1e-9 * want[i].norm());
        }
    }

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
            crate::assert_close!(d[k], de[k], abs = 1e-14 * scale, "k={k}");
            crate::assert_close!(v[k], ve[k], abs = 1e-14 * scale, "k={k}");
        }
    }

    #[test]
    fn the_vector_kernel_computes_exactly_what_the_portable_one_does() {
        let modes: Vec<Mode> = (1..=11)
            .map(|i| Mode {
                omega: 60.0 * (i * i) as f64,
                zeta: 0.004 * i as f64,
            })
            .collect();
        let weights: Vec<f64> = (0..11)
            .map(|i| (-1.0f64).powi(i) / (1 + i) as f64)
            .collect();
        let force: Vec<f64> = (0..1000).map(|k| if k < 9 { 40.0 } else { 0.0 }).collect();
        let groups = groups(&modes, &weights, 5e-5);
        let (mut dp, mut vp) = (vec![0.0; 1000], vec![0.0; 1000]);
        superpose(&groups, &force, &mut dp, &mut vp);
        // The public entry point must give the portable result whichever
        // kernel it picks …
        assert_eq!(
            superposed_response(&modes, &weights, 5e-5, &force),
            (dp.clone(), vp.clone())
        );
        // … and the vector kernel is called by name, so this compares the
        // two kernels and not the portable one with itself.
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            let (mut da, mut va) = (vec![0.0; 1000], vec![0.0; 1000]);
            // SAFETY: the processor supports AVX, checked just above.
            unsafe { superpose_avx(&groups, &force, &mut da, &mut va) };
            assert_eq!((da, va), (dp, vp), "bit for bit");
            return;
        }
        eprintln!(
            "skipped: this processor has no AVX, so the vector kernel cannot run; \
             only the portable kernel was checked"
        );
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
                crate::assert_close!(
                    xk,
                    e,
                    abs = 1e-12 / (w * w),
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
            crate::assert_close!(x[k], e, abs = 1e-7 / wd, "t={t}: {} vs {e}", x[k]);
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
            crate::assert_close!(x[k], e, abs = 1e-9 * scale, "k={k}: {} vs {e}", x[k]);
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
