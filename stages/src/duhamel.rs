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
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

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
    // SAFETY (loads and stores): every pointer is to a [f64; 4].
    let load = |a: &[f64; LANES]| unsafe { _mm256_loadu_pd(a.as_ptr()) };
    let store = |r: __m256d| {
        let mut a = [0.0; LANES];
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

/// How an impact is found in a force record (the paper's Figure 5-3 shows
/// response before the impact: its hammer noise was simulated as force).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpactConfig {
    /// A pulse starts and ends where the force crosses this fraction of
    /// its peak (or `noise_sigmas` noise deviations, if higher).
    #[serde(default = "default_onset_fraction")]
    pub onset_fraction: f64,
    /// How many standard deviations of the record's noise a pulse must clear.
    #[serde(default = "default_noise_sigmas")]
    pub noise_sigmas: f64,
    /// A later pulse above this fraction of the peak is a second hit.
    #[serde(default = "default_second_hit_fraction")]
    pub second_hit_fraction: f64,
    /// The force window keeps this long before the onset, s.
    #[serde(default = "default_pre_s")]
    pub window_pre_s: f64,
    /// and this long after the pulse's end, s.
    #[serde(default = "default_post_s")]
    pub window_post_s: f64,
    /// This many equal samples at the peak mean the channel clipped.
    #[serde(default = "default_clip_run")]
    pub clip_run: usize,
}

fn default_onset_fraction() -> f64 {
    0.02
}
fn default_noise_sigmas() -> f64 {
    6.0
}
fn default_second_hit_fraction() -> f64 {
    0.1
}
fn default_pre_s() -> f64 {
    2e-4
}
fn default_post_s() -> f64 {
    5e-4
}
fn default_clip_run() -> usize {
    3
}

impl Default for ImpactConfig {
    fn default() -> Self {
        ImpactConfig {
            onset_fraction: default_onset_fraction(),
            noise_sigmas: default_noise_sigmas(),
            second_hit_fraction: default_second_hit_fraction(),
            window_pre_s: default_pre_s(),
            window_post_s: default_post_s(),
            clip_run: default_clip_run(),
        }
    }
}

/// What [`find_impact`] found in a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Impact {
    /// First and last sample of the main pulse above the threshold.
    pub onset: usize,
    pub end: usize,
    pub peak_index: usize,
    pub peak_n: f64,
    /// The force's robust noise deviation (from the median absolute
    /// deviation of the whole record, which is mostly noise), N.
    pub noise_n: f64,
    /// The threshold used, N.
    pub threshold_n: f64,
    /// Later pulses: (first sample, peak N).
    pub second_hits: Vec<(usize, f64)>,
    /// Whether the peak sits on a run of equal samples: a clipped channel.
    pub overloaded: bool,
}

/// Finds the main impact in a force record; `file` names it in errors.
pub fn find_impact(file: &str, force: &[f64], cfg: &ImpactConfig) -> Result<Impact> {
    for (key, v, ok) in [
        (
            "duhamel.impact.onset_fraction",
            cfg.onset_fraction,
            cfg.onset_fraction > 0.0 && cfg.onset_fraction < 1.0,
        ),
        (
            "duhamel.impact.noise_sigmas",
            cfg.noise_sigmas,
            cfg.noise_sigmas > 0.0,
        ),
        (
            "duhamel.impact.second_hit_fraction",
            cfg.second_hit_fraction,
            cfg.second_hit_fraction > 0.0 && cfg.second_hit_fraction < 1.0,
        ),
        (
            "duhamel.impact.window_pre_s",
            cfg.window_pre_s,
            cfg.window_pre_s >= 0.0,
        ),
        (
            "duhamel.impact.window_post_s",
            cfg.window_post_s,
            cfg.window_post_s >= 0.0,
        ),
    ] {
        if !(ok && v.is_finite()) {
            return Err(Error::invalid(
                key,
                v,
                "a value in its range (see the README's config keys)",
            ));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let centre = median(force.to_vec());
    let noise_n = 1.4826 * median(force.iter().map(|f| (f - centre).abs()).collect());
    let Some((peak_index, &peak_n)) = force.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))
    else {
        return Err(Error::data(
            file,
            "the record",
            "no samples",
            "a force record",
        ));
    };
    let threshold_n = (cfg.onset_fraction * peak_n).max(cfg.noise_sigmas * noise_n);
    if peak_n <= threshold_n || peak_n <= 0.0 {
        return Err(Error::data(
            file,
            "the force column",
            format!("a peak of {peak_n} N against noise of {noise_n:.3e} N"),
            format!(
                "an impact rising {} noise deviations above the record's noise",
                cfg.noise_sigmas
            ),
        ));
    }
    let mut onset = peak_index;
    while onset > 0 && force[onset - 1] > threshold_n {
        onset -= 1;
    }
    let mut end = peak_index;
    while end + 1 < force.len() && force[end + 1] > threshold_n {
        end += 1;
    }
    let mut second_hits = Vec::new();
    let mut k = end + 1;
    while k < force.len() {
        if force[k] > threshold_n {
            let start = k;
            let mut top = force[k];
            while k < force.len() && force[k] > threshold_n {
                top = top.max(force[k]);
                k += 1;
            }
            if top >= cfg.second_hit_fraction * peak_n {
                second_hits.push((start, top));
            }
        }
        k += 1;
    }
    let at_peak = force
        .iter()
        .filter(|&&f| (f - peak_n).abs() <= 1e-12 * peak_n.abs())
        .count();
    Ok(Impact {
        onset,
        end,
        peak_index,
        peak_n,
        noise_n,
        threshold_n,
        second_hits,
        overloaded: at_peak >= cfg.clip_run.max(2),
    })
}

/// The force window of an impact test: the record with everything outside
/// `[onset − pre, end + post]` set to zero, so hammer noise before the
/// impact and after the pulse (and any second hit) is not simulated as
/// force.
pub fn force_window(
    force: &[f64],
    impact: &Impact,
    cfg: &ImpactConfig,
    interval_s: f64,
) -> Vec<f64> {
    let pre = (cfg.window_pre_s / interval_s).round() as usize;
    let post = (cfg.window_post_s / interval_s).round() as usize;
    let (a, b) = (
        impact.onset.saturating_sub(pre),
        (impact.end + post).min(force.len().saturating_sub(1)),
    );
    force
        .iter()
        .enumerate()
        .map(|(k, &f)| if (a..=b).contains(&k) { f } else { 0.0 })
        .collect()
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
                "k={k}: {:e} {:e}",
                (d[k] - de[k]).abs() / scale,
                (v[k] - ve[k]).abs() / scale
            );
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
        let (d, v) = superposed_response(&modes, &weights, 5e-5, &force);
        let groups = groups(&modes, &weights, 5e-5);
        let (mut dp, mut vp) = (vec![0.0; 1000], vec![0.0; 1000]);
        superpose(&groups, &force, &mut dp, &mut vp);
        assert_eq!((d, v), (dp, vp), "bit for bit");
    }

    /// A 1 ms half-sine of `peak` N starting at sample 500 of 5000 at
    /// 25.6 kHz, on noise of 0.05 N, with an optional second hit.
    fn record(peak: f64, second: Option<(usize, f64)>) -> Vec<f64> {
        let dt = 1.0 / 25_600.0;
        let mut state = 11u64;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) + 1) as f64 / (1u64 << 53) as f64
        };
        (0..5000)
            .map(|k| {
                // Gaussian, by Box–Muller: the noise the MAD estimate assumes.
                let (u1, u2) = (uniform(), uniform());
                let noise =
                    0.05 * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
                let half_sine = |start: usize, p: f64| {
                    let u = (k as f64 - start as f64) * dt / 1e-3;
                    if (0.0..=1.0).contains(&u) {
                        p * (std::f64::consts::PI * u).sin()
                    } else {
                        0.0
                    }
                };
                half_sine(500, peak) + second.map_or(0.0, |(s, p)| half_sine(s, p)) + noise
            })
            .collect()
    }

    #[test]
    fn impacts_are_found_with_their_onset_second_hits_and_clipping() {
        let cfg = ImpactConfig::default();
        let i = find_impact("h.csv", &record(120.0, None), &cfg).unwrap();
        // The threshold is 2 % of the peak; a half-sine of 25.6 samples
        // crosses it within a sample of its start and end.
        assert!((500..=502).contains(&i.onset), "{i:?}");
        assert!((523..=526).contains(&i.end), "{i:?}");
        assert!((i.noise_n - 0.05).abs() < 0.01, "{}", i.noise_n);
        assert!(i.second_hits.is_empty() && !i.overloaded);
        let i = find_impact("h.csv", &record(120.0, Some((640, 30.0))), &cfg).unwrap();
        assert_eq!(i.second_hits.len(), 1, "{i:?}");
        assert!(
            (640..=642).contains(&i.second_hits[0].0) && (i.second_hits[0].1 - 30.0).abs() < 0.5
        );
        let clipped: Vec<f64> = record(300.0, None).iter().map(|f| f.min(250.0)).collect();
        assert!(find_impact("h.csv", &clipped, &cfg).unwrap().overloaded);
        let e = find_impact("h.csv", &record(0.0, None), &cfg)
            .unwrap_err()
            .to_string();
        assert!(e.contains("h.csv") && e.contains("noise deviations"), "{e}");
        let bad = ImpactConfig {
            onset_fraction: 1.5,
            ..cfg
        };
        assert!(
            find_impact("h.csv", &record(120.0, None), &bad)
                .unwrap_err()
                .to_string()
                .contains("duhamel.impact.onset_fraction")
        );
    }

    #[test]
    fn the_force_window_keeps_the_pulse_and_zeroes_the_noise() {
        let cfg = ImpactConfig::default();
        let f = record(120.0, Some((640, 30.0)));
        let i = find_impact("h.csv", &f, &cfg).unwrap();
        let dt = 1.0 / 25_600.0;
        let w = force_window(&f, &i, &cfg, dt);
        let pre = (cfg.window_pre_s / dt).round() as usize;
        assert!(w[..i.onset - pre].iter().all(|&v| v == 0.0));
        assert!(
            w[i.end + 20..].iter().all(|&v| v == 0.0),
            "the second hit is cut"
        );
        assert_eq!(&w[i.onset..=i.end], &f[i.onset..=i.end]);
        // The impulse the window keeps is the pulse's, 2·peak·T/π, to the
        // noise it still holds.
        let area: f64 = w.iter().sum::<f64>() * dt;
        assert!(
            (area - 2.0 * 120.0 * 1e-3 / std::f64::consts::PI).abs() < 2e-4,
            "{area}"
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
