//! The loop that runs on the real-time target, checked exactly: the whole
//! modal plant and the sensor chain sampled by a zero-order hold at the
//! target's rate, closed by the exported discrete design (the very
//! coefficients of `controllers.h`) one computation later.
//!
//! **The sampled plant.** Between samples the drive is held, so each mode
//! behind the chain is a linear system driven by a constant, and its exact
//! one-period map comes from one exponential of Van Loan's block matrix
//! (*Computing integrals involving the matrix exponential*, IEEE TAC 1978):
//! with the mode's states `(ωq, q̇)` (entries of order `ωT`, as in the
//! Duhamel kernel), the chain's states `x_f` driven by `q̇`, and the held
//! input appended,
//!
//! `exp(T·[[A_m, 0, e₂], [b_f e₂ᵀ, A_f, 0], [0, 0, 0]]) =
//!  [[Φ_m, 0, Γ_m], [F, Φ_f, Γ_f], [0, 0, 1]]`.
//!
//! Because the chain is linear and one copy per pair, the chain's state is
//! the sum of what each mode puts into it, so a mode costs one small
//! exponential (`3 + n_f` square, `n_f` the chain's order) and the
//! sampled transfer at `z` is
//!
//! `P_d(z) = Σᵢ bᵢbᵢᵀ · c_f(zI − Φ_f)⁻¹[F(zI − Φ_m)⁻¹Γ_m + Γ_f]`,
//!
//! `O(modes·n_f)` per point once `c_f(zI − Φ_f)⁻¹` is solved: cheap at a
//! fine mesh's thousands of modes, every one of them kept (the modes above
//! the Nyquist frequency alias onto the band; none is dropped). The
//! formula holds for any poles, repeated or coincident with the chain's.
//!
//! **The loop.** With `d` samples of computation delay, the loop gain is
//! `L(z) = z⁻ᵈ K̃_d(z) P_d(z)` (`K̃_d = G` for a gain, `−K_d` for a
//! controller adding `K_d y`), the loop closing as `(I + L)⁻¹`.
//! Stability by the argument principle on the unit circle: `f = det(I +
//! L)` has as many zeros as poles (`f(∞) = 1`, `L` strictly proper), so the
//! closed loop's poles outside the circle number `P − W`, `P` the
//! controller's poles there (the plant's and the delay's lie inside) and
//! `W` the turns of `f(e^{jθ})` about 0 as `θ` goes once round; `f`'s
//! real coefficients make the lower half the upper's mirror, so
//! `W = Δarg_{[0, π]} f / π`. The argument is followed interval by
//! interval from a grid that resolves every pole near the circle, and an
//! interval is halved until `f` moves by less than half its own size
//! across it (so the chord between its ends keeps away from 0 and the
//! principal difference of the arguments is the true one). This is a
//! resolved grid, not an interval bound as the continuous loop's count is
//! (`crate::control::chain::feedback`); the dense closed-loop eigenvalues of the tests are
//! its check.
//!
//! **Margins and norm.** The gain and phase margins are `crate::control::chain`'s
//! searches on the circle (a scale, and a common phase lag, on the
//! feedback's output). The norm is the largest `σ(P_d(I + L)⁻¹)` on the
//! grid, refined by golden section about its peaks: the discrete H∞ norm
//! from a held disturbance at the actuators to the sampled measurement.
//!
//! **Cost.** `P_d` on the plant's fine grid is computed once, with the
//! plant; every pass of every check (the count, the margins' scans, the
//! norm's) reads it there, and sums over the modes only where it refines
//! (the bisections, the golden sections, the count's halvings). The
//! searches for a target-safe gain, dozens of checks of one plant, cost
//! little more than one. Where the sum is taken it runs over the modes as
//! columns ([`ModeSums`]), the part that does not depend on `z` summed
//! once; a loop of one pair is read as numbers, without matrices.
//!
//! **What it does not cover**: what happens between samples (a mode
//! excited at a multiple of the sample rate and seen only between them),
//! the converters' quantisation and the arithmetic of the target (the
//! coefficients are checked as doubles).

pub mod discrete;

use crate::control::chain::{self, Nyquist, Required};
use crate::control::target::discrete::DiscreteController;
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::dynamics::exponential::expm;
use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One mode under the hold: its own one-period map and what it puts into
/// the chain (serialized as a mode of [`SampledPlantDetail`]).
#[derive(Debug, Clone, Serialize)]
pub struct HeldMode {
    /// `Φ_m` on `(ωq, q̇)`.
    step: [[f64; 2]; 2],
    /// `Γ_m`: the states after a period of unit modal force.
    held: [f64; 2],
    /// `F`, row by row (`n_f` rows), and `Γ_f`.
    into_chain: Vec<[f64; 2]>,
    held_chain: Vec<f64>,
    /// `bᵢ`, one entry per pair.
    input: Vec<f64>,
    /// The sampled poles `e^{pT}` of the mode (its upper one).
    #[serde(skip)]
    pole: c64,
}

impl HeldMode {
    /// What the chain's row `k` reads of the mode under unit modal force,
    /// `Fₖ(zI − Φ_m)⁻¹Γ_m + Γ_f,k = (αₖz + βₖ)/Δ(z) + γₖ` with `Δ(z) =
    /// det(zI − Φ_m)`, for each row `Fₖ` of `F` (or `(0, 1)`, the rate
    /// itself, without a chain): with `adj(zI − Φ) = [[z − φ₁₁, φ₀₁],
    /// [φ₁₀, z − φ₀₀]]`, the numerator is `z(f₀h₀ + f₁h₁) + f₀(φ₀₁h₁ −
    /// φ₁₁h₀) + f₁(φ₁₀h₀ − φ₀₀h₁)`; `[αₖ, βₖ, γₖ]` row by row.
    fn reads(&self) -> Vec<[f64; 3]> {
        let ([[s00, s01], [s10, s11]], [h0, h1]) = (self.step, self.held);
        let row = |[f0, f1]: [f64; 2], g: f64| {
            let alpha = f0 * h0 + f1 * h1;
            let beta = f0 * (s01 * h1 - s11 * h0) + f1 * (s10 * h0 - s00 * h1);
            [alpha, beta, g]
        };
        if self.into_chain.is_empty() {
            return vec![row([0.0, 1.0], 0.0)];
        }
        (self.into_chain.iter().zip(&self.held_chain))
            .map(|(f, &g)| row(*f, g))
            .collect()
    }
}

/// The plant and the chain under a zero-order hold at one sample rate.
#[derive(Debug, Clone)]
pub struct SampledPlant {
    sample_rate_hz: f64,
    pairs: usize,
    modes: Vec<HeldMode>,
    /// The same modes laid out for the sum `P_d(z)` over them.
    sums: ModeSums,
    /// `Φ_f` and `c_f` of one pair's chain (`n_f = 0`: no chain, the
    /// measurement is `q̇` itself).
    chain_step: Mat<f64>,
    chain_out: Vec<f64>,
    chain_poles: Vec<c64>,
    /// `P_d(e^{jθ})` on the plant's fine grid ([`angles`] with
    /// [`FINE_GRID`]), ascending in `θ`: every pass of every check over
    /// that grid (the count, the margins, the norm) reads it, so a check
    /// evaluates the sum over the modes only where it refines.
    on_grid: Vec<(f64, Mat<c64>)>,
}

/// The fine grid every pass of a check takes: `512` uniform angles and,
/// about each pole within a tenth of the circle, six of its distances to
/// the circle either side.
const FINE_GRID: (usize, i32) = (512, 6);

/// Angles on `[0, π]` that resolve a loop with `poles`: a uniform grid
/// of `uniform` intervals and, about every pole within a tenth of the
/// circle, points half its distance to the circle apart over `reach`
/// distances either side; ascending, without repeats.
fn angles(uniform: usize, reach: i32, poles: impl Iterator<Item = c64>) -> Vec<f64> {
    let mut grid: Vec<f64> = (0..=uniform)
        .map(|i| PI * i as f64 / uniform as f64)
        .collect();
    for q in poles {
        let (angle, gap) = (q.arg().abs(), (1.0 - q.norm()).abs());
        if gap < 0.1 {
            let step = 0.5 * gap.max(1e-12);
            grid.extend(
                (-2 * reach..=2 * reach)
                    .map(|t| angle + step * f64::from(t))
                    .filter(|a| (0.0..=PI).contains(a)),
            );
        }
    }
    grid.sort_by(f64::total_cmp);
    grid.dedup();
    grid
}

/// The held modes as the sum `P_d(z) = Σₖ vₖ(z)·[Σᵢ bᵢbᵢᵀ (αᵢₖz + βᵢₖ)/Δᵢ(z)
/// + Σᵢ bᵢbᵢᵀ γᵢₖ]` reads them ([`HeldMode::reads`], `v = c_f(zI − Φ_f)⁻¹`):
/// column by column over the modes, so that the numerators are built row
/// by row in loops the compiler vectorizes, and the `γ` part, the same
/// at every `z`, summed once.
#[derive(Debug, Clone)]
struct ModeSums {
    /// `Φ_m`'s entries mode by mode: `φ₀₀`, `φ₁₁` and `φ₀₁φ₁₀`.
    diagonal: [Vec<f64>; 2],
    cross: Vec<f64>,
    /// `αᵢₖ` and `βᵢₖ`, the chain's row `k` after row `k − 1`, modes along.
    alpha: Vec<f64>,
    beta: Vec<f64>,
    /// `bᵢ`, pair `j`'s column after `j − 1`'s, modes along.
    input: Vec<f64>,
    pairs: usize,
    /// `Σᵢ bᵢbᵢᵀ γᵢₖ`, row `k` after `k − 1`, each `p×p` row-major.
    direct: Vec<f64>,
}

impl ModeSums {
    fn new(modes: &[HeldMode], pairs: usize) -> Self {
        let reads: Vec<Vec<[f64; 3]>> = modes.iter().map(HeldMode::reads).collect();
        let rows = reads.first().map_or(0, Vec::len);
        let column = |k: usize, part: usize| reads.iter().map(move |r| r[k][part]);
        let mut direct = vec![0.0; rows * pairs * pairs];
        for (m, r) in modes.iter().zip(&reads) {
            for (k, [_, _, gamma]) in r.iter().enumerate() {
                for i in 0..pairs {
                    for j in 0..pairs {
                        direct[(k * pairs + i) * pairs + j] += gamma * m.input[i] * m.input[j];
                    }
                }
            }
        }
        ModeSums {
            diagonal: [0, 1].map(|d| modes.iter().map(|m| m.step[d][d]).collect()),
            cross: modes.iter().map(|m| m.step[0][1] * m.step[1][0]).collect(),
            alpha: (0..rows).flat_map(|k| column(k, 0)).collect(),
            beta: (0..rows).flat_map(|k| column(k, 1)).collect(),
            input: (0..pairs)
                .flat_map(|j| modes.iter().map(move |m| m.input[j]))
                .collect(),
            pairs,
            direct,
        }
    }

    fn modes(&self) -> usize {
        self.cross.len()
    }

    /// Each mode's `(αz + β)·v / Δ(z)` summed over the chain's rows, as
    /// real and imaginary parts.
    fn reads(&self, z: c64, reader: &[c64]) -> (Vec<f64>, Vec<f64>) {
        let n = self.modes();
        let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
        for (k, v) in reader.iter().enumerate() {
            let u = z * v;
            let (alpha, beta) = (&self.alpha[k * n..][..n], &self.beta[k * n..][..n]);
            for (((re, im), a), b) in re.iter_mut().zip(&mut im).zip(alpha).zip(beta) {
                *re += u.re * a + v.re * b;
                *im += u.im * a + v.im * b;
            }
        }
        let [d0, d1] = &self.diagonal;
        for ((((re, im), d0), d1), cross) in
            re.iter_mut().zip(&mut im).zip(d0).zip(d1).zip(&self.cross)
        {
            // Δ = (z − φ₀₀)(z − φ₁₁) − φ₀₁φ₁₀, factored: near z = 1 a slow
            // mode's expanded polynomial would cancel to a few digits.
            let (x0, x1) = (z.re - d0, z.re - d1);
            let det_re = x0 * x1 - z.im * z.im - cross;
            let det_im = z.im * (x0 + x1);
            // numerator/Δ with one division: numerator·Δ̄/|Δ|².
            let scale = 1.0 / (det_re * det_re + det_im * det_im);
            let (n_re, n_im) = (*re, *im);
            *re = (n_re * det_re + n_im * det_im) * scale;
            *im = (n_im * det_re - n_re * det_im) * scale;
        }
        (re, im)
    }

    /// The direct part `Σₖ vₖ Σᵢ bᵢbᵢᵀγᵢₖ`, entry `(i, j)` of `p×p`.
    fn direct(&self, reader: &[c64], i: usize, j: usize) -> c64 {
        (reader.iter().enumerate())
            .map(|(k, v)| v * self.direct[(k * self.pairs + i) * self.pairs + j])
            .sum()
    }

    /// `P_d(z)` for one pair.
    fn scalar(&self, z: c64, reader: &[c64]) -> c64 {
        let (re, im) = self.reads(z, reader);
        let weight = &self.input;
        let (mut sum_re, mut sum_im) = (0.0, 0.0);
        for ((re, im), b) in re.iter().zip(&im).zip(weight) {
            let w = b * b;
            sum_re += w * re;
            sum_im += w * im;
        }
        c64::new(sum_re, sum_im) + self.direct(reader, 0, 0)
    }

    /// `P_d(z)`, `p×p`.
    fn matrix(&self, z: c64, reader: &[c64]) -> Mat<c64> {
        let (n, p) = (self.modes(), self.pairs);
        let (re, im) = self.reads(z, reader);
        Mat::from_fn(p, p, |i, j| {
            let (bi, bj) = (&self.input[i * n..][..n], &self.input[j * n..][..n]);
            let (mut sum_re, mut sum_im) = (0.0, 0.0);
            for (((re, im), bi), bj) in re.iter().zip(&im).zip(bi).zip(bj) {
                sum_re += bi * bj * re;
                sum_im += bi * bj * im;
            }
            c64::new(sum_re, sum_im) + self.direct(reader, i, j)
        })
    }
}

impl SampledPlant {
    /// `l` behind `lag`, held and sampled at `sample_rate_hz`.
    pub fn new(l: &ModalLoop, lag: &Lag, sample_rate_hz: f64) -> Result<Self> {
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(Error::invalid(
                "export.sample_rate_hz",
                sample_rate_hz,
                "a positive, finite sample rate",
            ));
        }
        let period = 1.0 / sample_rate_hz;
        let (af, bf, cf) = lag.state_space(1);
        let nf = af.nrows();
        let pairs = l.pairs();
        let mut modes = Vec::new();
        for (i, m) in l.modes.iter().enumerate() {
            let input: Vec<f64> = (0..pairs).map(|j| l.input[(i, j)]).collect();
            if input.iter().all(|&b| b == 0.0) {
                continue; // neither moved nor seen: not in the loop
            }
            if m.omega * m.zeta == 0.0 {
                return Err(Error::numerical(
                    "the target's loop",
                    format!(
                        "mode {} ({:.2} Hz) is undamped and the pairs move it: its sampled pole \
                         lies on the unit circle",
                        i + 1,
                        m.omega / (2.0 * PI)
                    ),
                ));
            }
            modes.push(held_mode(m.omega, m.zeta, input, (&af, &bf), period)?);
        }
        if modes.is_empty() {
            return Err(Error::numerical(
                "the target's loop",
                "the pairs move no mode: the loop's transfer function is zero",
            ));
        }
        let chain_step = expm(&Mat::from_fn(nf, nf, |r, c| af[(r, c)] * period));
        let mut plant = SampledPlant {
            sample_rate_hz,
            pairs,
            sums: ModeSums::new(&modes, pairs),
            modes,
            chain_step,
            chain_out: (0..nf).map(|c| cf[(0, c)]).collect(),
            chain_poles: lag.poles().iter().map(|q| (*q * period).exp()).collect(),
            on_grid: Vec::new(),
        };
        let grid = angles(FINE_GRID.0, FINE_GRID.1, plant.poles());
        plant.on_grid = grid
            .into_iter()
            .map(|t| (t, plant.at(c64::cis(t))))
            .collect();
        Ok(plant)
    }

    /// `P_d(e^{jθ})`, read from the fine grid where `θ` is one of its
    /// angles.
    fn at_angle(&self, theta: f64) -> Mat<c64> {
        match self.on_grid.binary_search_by(|(t, _)| t.total_cmp(&theta)) {
            Ok(i) => self.on_grid[i].1.clone(),
            Err(_) => self.at(c64::cis(theta)),
        }
    }

    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    pub fn pairs(&self) -> usize {
        self.pairs
    }

    /// `P_d(z)`, pair by pair.
    pub fn at(&self, z: c64) -> Mat<c64> {
        let p = self.pairs;
        let reader = self.reader(z);
        if p == 1 {
            return Mat::from_fn(1, 1, |_, _| self.sums.scalar(z, &reader));
        }
        self.sums.matrix(z, &reader)
    }

    /// `P_d(z)` of a loop of one pair, as a number.
    fn scalar_at(&self, z: c64) -> c64 {
        debug_assert_eq!(self.pairs, 1);
        self.sums.scalar(z, &self.reader(z))
    }

    /// `c_f(zI − Φ_f)⁻¹`, or `[1]` without a chain (the rate itself).
    fn reader(&self, z: c64) -> Vec<c64> {
        self.chain_reader(z)
            .unwrap_or_else(|| vec![c64::new(1.0, 0.0)])
    }

    /// `c_f(zI − Φ_f)⁻¹`, none without a chain.
    fn chain_reader(&self, z: c64) -> Option<Vec<c64>> {
        let nf = self.chain_out.len();
        if nf == 0 {
            return None;
        }
        // (zI − Φ_f)ᵀ v = c_fᵀ.
        let mut lhs: Vec<c64> = (0..nf * nf)
            .map(|k| {
                let (r, c) = (k / nf, k % nf);
                let e = c64::new(-self.chain_step[(c, r)], 0.0);
                if r == c { e + z } else { e }
            })
            .collect();
        let mut v: Vec<c64> = self.chain_out.iter().map(|&c| c64::new(c, 0.0)).collect();
        solve_small(&mut lhs, &mut v);
        Some(v)
    }

    /// The sampled poles of the plant and the chain (upper ones).
    fn poles(&self) -> impl Iterator<Item = c64> + '_ {
        self.modes
            .iter()
            .map(|m| m.pole)
            .chain(self.chain_poles.iter().copied())
    }
}

/// The sampled plant as `sampled_plant.json` holds it: the loop every
/// target check closed, for a lab's own simulation of the target (the C
/// harness of the tests closes it with `controllers.h`). Each mode `i`
/// with its states `m = (ωq, q̇)` and one chain state `x_f` per pair `j`
/// (the chain's order `n_f`, none without a chain) step as
///
/// `m[k+1] = Φ_m m[k] + Γ_m (bᵢ·u[k])`,
/// `x_f,j[k+1] = Φ_f x_f,j[k] + Σᵢ bᵢⱼ (F m[k] + Γ_f (bᵢ·u[k]))`,
/// `y_j[k] = c_f x_f,j[k]` (`Σᵢ bᵢⱼ q̇ᵢ[k]` without a chain),
///
/// `u[k]` the drive held over the period, and the loop closes with
/// `delay_samples` samples of computation between `y` and `u`.
#[derive(Debug, Clone, Serialize)]
pub struct SampledPlantDetail<'a> {
    pub sample_rate_hz: f64,
    pub delay_samples: usize,
    pub pairs: usize,
    /// `Φ_f`, row by row (empty without a chain).
    pub chain_step: Vec<Vec<f64>>,
    /// `c_f`.
    pub chain_output: &'a [f64],
    /// The modes the pairs move or see (the others are not in the loop):
    /// `input` (`bᵢ`), `step` (`Φ_m`), `held` (`Γ_m`), `into_chain`
    /// (`F`, a row of two per chain state) and `held_chain` (`Γ_f`).
    pub modes: &'a [HeldMode],
}

impl SampledPlant {
    /// What `sampled_plant.json` holds, with the loop's computation delay.
    pub fn detail(&self, delay_samples: usize) -> SampledPlantDetail<'_> {
        let nf = self.chain_out.len();
        SampledPlantDetail {
            sample_rate_hz: self.sample_rate_hz,
            delay_samples,
            pairs: self.pairs,
            chain_step: (0..nf)
                .map(|r| (0..nf).map(|c| self.chain_step[(r, c)]).collect())
                .collect(),
            chain_output: &self.chain_out,
            modes: &self.modes,
        }
    }
}

/// `x` with `A x = b` in place of `b`, `A` row-major `n×n` (`n` the
/// chain's order, a handful of states): Gaussian elimination with partial
/// pivoting, without a library's dispatch for a matrix this small. `zI −
/// Φ_f` on the unit circle is regular, `Φ_f`'s eigenvalues lying inside.
fn solve_small(a: &mut [c64], b: &mut [c64]) {
    let n = b.len();
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&i, &j| a[i * n + col].norm().total_cmp(&a[j * n + col].norm()))
            .unwrap_or(col);
        if pivot != col {
            for k in 0..n {
                a.swap(pivot * n + k, col * n + k);
            }
            b.swap(pivot, col);
        }
        let d = a[col * n + col];
        for row in col + 1..n {
            let f = a[row * n + col] / d;
            for k in col..n {
                let v = a[col * n + k];
                a[row * n + k] -= f * v;
            }
            let v = b[col];
            b[row] -= f * v;
        }
    }
    for row in (0..n).rev() {
        let mut acc = b[row];
        for k in row + 1..n {
            acc -= a[row * n + k] * b[k];
        }
        b[row] = acc / a[row * n + row];
    }
}

/// One mode's block exponential (module notes).
fn held_mode(
    omega: f64,
    zeta: f64,
    input: Vec<f64>,
    (af, bf): (&Mat<f64>, &Mat<f64>),
    period: f64,
) -> Result<HeldMode> {
    let nf = af.nrows();
    let n = 3 + nf;
    let u = n - 1;
    let mut x = Mat::<f64>::zeros(n, n);
    x[(0, 1)] = omega * period;
    x[(1, 0)] = -omega * period;
    x[(1, 1)] = -2.0 * zeta * omega * period;
    x[(1, u)] = period;
    for r in 0..nf {
        x[(2 + r, 1)] = bf[(r, 0)] * period;
        for c in 0..nf {
            x[(2 + r, 2 + c)] = af[(r, c)] * period;
        }
    }
    let e = expm(&x);
    if (0..n).any(|r| (0..n).any(|c| !e[(r, c)].is_finite())) {
        return Err(Error::numerical(
            "the target's loop",
            format!(
                "the sampled map of the mode at {:.4e} Hz is not finite",
                omega / (2.0 * PI)
            ),
        ));
    }
    // p = ω(−ζ ± √(ζ² − 1)), the upper (or the slower real) one.
    let root = c64::new(zeta * zeta - 1.0, 0.0).sqrt();
    let pole = ((c64::new(-zeta, 0.0) + root) * (omega * period)).exp();
    Ok(HeldMode {
        step: [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]],
        held: [e[(0, u)], e[(1, u)]],
        into_chain: (0..nf).map(|r| [e[(2 + r, 0)], e[(2 + r, 1)]]).collect(),
        held_chain: (0..nf).map(|r| e[(2 + r, u)]).collect(),
        input,
        pole,
    })
}

/// What closes the loop on the target.
#[derive(Debug, Clone, Copy)]
pub enum OnTarget<'a> {
    /// `u = −G y`.
    Gain(MatRef<'a, f64>),
    /// `u = K_d(z) y`, the exported sections.
    Controller(&'a DiscreteController),
}

impl OnTarget<'_> {
    /// `K̃_d(e^{jθ})`.
    fn at(&self, theta: f64, fs: f64) -> Mat<c64> {
        match self {
            OnTarget::Gain(g) => {
                Mat::from_fn(g.nrows(), g.ncols(), |i, j| c64::new(g[(i, j)], 0.0))
            }
            OnTarget::Controller(k) => {
                let kd = k.at(theta * fs);
                Mat::from_fn(kd.nrows(), kd.ncols(), |i, j| -kd[(i, j)])
            }
        }
    }

    /// `K̃_d(e^{jθ})` of one pair, as a number.
    fn scalar_at(&self, theta: f64, fs: f64) -> c64 {
        match self {
            OnTarget::Gain(g) => c64::new(g[(0, 0)], 0.0),
            OnTarget::Controller(k) => -k.entry_at(theta * fs, 0, 0),
        }
    }

    /// The feedback's poles (upper ones), none for a gain.
    fn poles(&self) -> Vec<c64> {
        match self {
            OnTarget::Gain(_) => Vec::new(),
            OnTarget::Controller(k) => k.poles(),
        }
    }

    fn is_zero(&self) -> bool {
        match self {
            OnTarget::Gain(g) => (0..g.nrows()).all(|i| (0..g.ncols()).all(|j| g[(i, j)] == 0.0)),
            OnTarget::Controller(_) => false,
        }
    }
}

/// The sampled loop: the plant, the feedback, the delay and a scale on
/// the feedback's output, with both parts on the loop's fine grid.
#[derive(Clone, Copy)]
struct SampledLoop<'a> {
    plant: &'a SampledPlant,
    feedback: OnTarget<'a>,
    grid: &'a LoopGrid,
    delay: usize,
    scale: f64,
}

/// `P_d` and `K̃_d` (unscaled, undelayed) on the fine grid of the plant's
/// and the feedback's poles, computed once for a feedback: every pass of
/// its check (the count, each of the gain margin's scaled counts, the
/// phase margin's and the norm's scans) and of a target-safe search over
/// its scales reads them here, where a controller's own poles would
/// otherwise send each pass back to the sum over the modes.
struct LoopGrid {
    angles: Vec<f64>,
    plant: Vec<Mat<c64>>,
    /// `z⁻ᵈK̃_d P_d` there, unscaled: what every count and margin reads,
    /// so that a pass over the grid multiplies no matrices (and, for one
    /// pair, allocates none and takes no sine).
    loop_gain: Vec<Mat<c64>>,
}

impl LoopGrid {
    fn new(plant: &SampledPlant, feedback: OnTarget<'_>, delay: usize) -> Self {
        let (uniform, reach) = FINE_GRID;
        let angles = angles(uniform, reach, plant.poles().chain(feedback.poles()));
        let fs = plant.sample_rate_hz;
        let plant: Vec<Mat<c64>> = angles.iter().map(|&t| plant.at_angle(t)).collect();
        let loop_gain = angles
            .iter()
            .zip(&plant)
            .map(|(&t, p)| {
                let delay = c64::cis(-t * delay as f64);
                if p.nrows() == 1 {
                    let l = delay * feedback.scalar_at(t, fs) * p[(0, 0)];
                    return Mat::from_fn(1, 1, |_, _| l);
                }
                faer::Scale(delay) * (feedback.at(t, fs) * p)
            })
            .collect();
        LoopGrid {
            angles,
            plant,
            loop_gain,
        }
    }

    /// The index of `theta` when it is one of the grid's angles.
    fn index(&self, theta: f64) -> Option<usize> {
        self.angles.binary_search_by(|t| t.total_cmp(&theta)).ok()
    }
}

impl<'a> SampledLoop<'a> {
    fn new(
        plant: &'a SampledPlant,
        feedback: OnTarget<'a>,
        grid: &'a LoopGrid,
        delay: usize,
    ) -> Self {
        SampledLoop {
            plant,
            feedback,
            grid,
            delay,
            scale: 1.0,
        }
    }
}

/// Intervals the argument may take before the count gives up (a loop on
/// the edge of stability halves one interval about 45 times).
const MAX_PIECES: usize = 2_000_000;

impl SampledLoop<'_> {
    /// `z⁻ᵈ·scale` at `z = e^{jθ}`: the delay and the scale on `K̃_d`.
    fn factor(&self, theta: f64) -> c64 {
        c64::cis(-theta * self.delay as f64) * self.scale
    }

    /// `(P_d, K̃_d z⁻ᵈ·scale · P_d)` at `e^{jθ}`: the plant and the loop
    /// gain, read from the grid on it (where the delay is in already).
    fn parts(&self, theta: f64) -> (Mat<c64>, Mat<c64>) {
        let g = self.grid;
        match g.index(theta) {
            Some(i) => (
                g.plant[i].clone(),
                faer::Scale(c64::new(self.scale, 0.0)) * &g.loop_gain[i],
            ),
            None => {
                let k = self.feedback.at(theta, self.plant.sample_rate_hz);
                let p = self.plant.at(c64::cis(theta));
                let l = faer::Scale(self.factor(theta)) * (&k * &p);
                (p, l)
            }
        }
    }

    /// For one pair, `(P_d, L)` as numbers (read from the grid on it):
    /// no matrices made.
    fn scalar_parts(&self, theta: f64) -> Option<(c64, c64)> {
        if self.plant.pairs != 1 {
            return None;
        }
        let g = self.grid;
        if let Some(i) = g.index(theta) {
            return Some((g.plant[i][(0, 0)], g.loop_gain[i][(0, 0)] * self.scale));
        }
        let k = self.feedback.scalar_at(theta, self.plant.sample_rate_hz);
        let p = self.plant.scalar_at(c64::cis(theta));
        Some((p, self.factor(theta) * k * p))
    }

    fn determinant(&self, theta: f64) -> c64 {
        if let Some((_, l)) = self.scalar_parts(theta) {
            return l + 1.0;
        }
        let (_, mut m) = self.parts(theta);
        for i in 0..m.nrows() {
            m[(i, i)] += 1.0;
        }
        m.as_ref().determinant()
    }

    /// The fine grid ([`FINE_GRID`]) of the plant's and the feedback's
    /// poles.
    fn grid(&self) -> &[f64] {
        &self.grid.angles
    }

    /// The closed loop's poles outside the unit circle (module notes).
    fn unstable_poles(&self) -> Result<usize> {
        let poles = self.feedback.poles();
        if let Some(q) = poles.iter().find(|q| (q.norm() - 1.0).abs() <= 1e-12) {
            return Err(Error::numerical(
                "the target's loop",
                format!("the controller has a pole on the unit circle ({q:.6e})"),
            ));
        }
        // Each complex pole stands for its conjugate too.
        let open: usize = poles
            .iter()
            .filter(|q| q.norm() > 1.0)
            .map(|q| if q.im.abs() > 0.0 { 2 } else { 1 })
            .sum();
        let turns = self.argument_change()? / PI;
        let whole = turns.round();
        if (turns - whole).abs() > 0.25 {
            return Err(Error::numerical(
                "the target's loop",
                format!(
                    "the argument of det(I + L) turned {turns:.3} half-turns over the upper half circle, not a whole number"
                ),
            ));
        }
        let z = open as f64 - whole;
        if z < 0.0 {
            return Err(Error::numerical(
                "the target's loop",
                format!("the argument principle counts {z} unstable poles"),
            ));
        }
        Ok(z as usize)
    }

    /// `Δarg det(I + L(e^{jθ}))` over `[0, π]`.
    fn argument_change(&self) -> Result<f64> {
        let edges = self.grid();
        let values: Vec<c64> = edges.iter().map(|&t| self.determinant(t)).collect();
        // Popped leftmost first: (a, b, f(b)).
        let mut stack: Vec<(f64, f64, c64)> = (1..edges.len())
            .rev()
            .map(|i| (edges[i - 1], edges[i], values[i]))
            .collect();
        let (mut previous, mut change, mut pieces) = (values[0], 0.0, 0usize);
        while let Some((a, b, fb)) = stack.pop() {
            pieces += 1;
            // |fb − previous| ≤ ½ min(|fb|, |previous|), squared: no square roots.
            let settled =
                (fb - previous).norm_sqr() <= 0.25 * fb.norm_sqr().min(previous.norm_sqr());
            if settled {
                change += (fb / previous).arg();
                previous = fb;
            } else if b - a <= 1e-14 * PI || pieces > MAX_PIECES {
                return Err(Error::numerical(
                    "the target's loop",
                    format!(
                        "det(I + L) vanishes near {:.6} Hz: a closed-loop pole on the unit \
                         circle (the sampled loop is on the edge of stability)",
                        0.5 * (a + b) * self.plant.sample_rate_hz / (2.0 * PI)
                    ),
                ));
            } else {
                let mid = 0.5 * (a + b);
                let fm = self.determinant(mid);
                stack.push((mid, b, fb));
                stack.push((a, mid, fm));
            }
        }
        Ok(change)
    }

    /// `σ(P_d (I + L)⁻¹)` at `e^{jθ}`.
    fn sigma(&self, theta: f64) -> Result<f64> {
        if let Some((p, l)) = self.scalar_parts(theta) {
            return Ok((p / (l + 1.0)).norm());
        }
        let (p, mut m) = self.parts(theta);
        for i in 0..m.nrows() {
            m[(i, i)] += 1.0;
        }
        // H = P M⁻¹ = (M⁻ᵀ Pᵀ)ᵀ.
        let h = m.transpose().partial_piv_lu().solve(p.transpose());
        crate::control::norm::sigma_max(h.as_ref())
    }

    /// The largest `σ` on the grid, refined by golden section between the
    /// neighbours of its three highest local peaks; `(value, θ)`.
    fn norm(&self) -> Result<(f64, f64)> {
        let grid = self.grid();
        let values = grid
            .iter()
            .map(|&t| self.sigma(t))
            .collect::<Result<Vec<_>>>()?;
        let mut peaks: Vec<usize> = (0..grid.len())
            .filter(|&i| {
                (i == 0 || values[i] >= values[i - 1])
                    && (i + 1 == grid.len() || values[i] >= values[i + 1])
            })
            .collect();
        peaks.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
        let mut best = (values[peaks[0]], grid[peaks[0]]);
        for &i in peaks.iter().take(3) {
            let (lo, hi) = (grid[i.saturating_sub(1)], grid[(i + 1).min(grid.len() - 1)]);
            let found = golden_max(|t| self.sigma(t), lo, hi)?;
            if found.0 > best.0 {
                best = found;
            }
        }
        Ok(best)
    }
}

/// The largest value of `f` on `[lo, hi]` by golden section to `1e-10`
/// of the interval's place (`f` unimodal there), with its argument.
fn golden_max(f: impl Fn(f64) -> Result<f64>, lo: f64, hi: f64) -> Result<(f64, f64)> {
    let done = |a: f64, b: f64| b - a <= 1e-10 * b.max(1e-300);
    let peak = crate::search::golden_max(f, (lo, hi), done, 200)?;
    Ok((peak.value, peak.x))
}

impl Nyquist for SampledLoop<'_> {
    fn pairs(&self) -> usize {
        self.plant.pairs
    }

    fn loop_gain(&self, theta: f64) -> Mat<c64> {
        if let Some((_, l)) = self.scalar_parts(theta) {
            return Mat::from_fn(1, 1, |_, _| l);
        }
        self.parts(theta).1
    }

    /// The whole upper half circle, finely.
    fn phase_grid(&self, _small: f64) -> Result<Vec<f64>> {
        Ok(self.grid().to_vec())
    }

    fn unstable_at(&self, scale: f64) -> Result<bool> {
        let scaled = SampledLoop {
            scale: self.scale * scale,
            ..*self
        };
        Ok(scaled.unstable_poles()? > 0)
    }
}

/// A design on the target: the sampled loop's stability, margins and norm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TargetCheck {
    pub sample_rate_hz: f64,
    /// Samples between a measurement and the drive computed from it.
    pub delay_samples: usize,
    pub stable: bool,
    /// Closed-loop poles outside the unit circle.
    pub unstable_poles: usize,
    /// The factor on the feedback's output at which the sampled loop goes
    /// unstable (none: stable up to `chain::MARGIN_SEARCH`; below 1 for an
    /// unstable loop, the factor under which it is stable).
    pub gain_margin: Option<f64>,
    /// The common phase lag at the feedback's output that takes the stable
    /// sampled loop to the edge, degrees; none when its loop gain never
    /// reaches 1 (or the loop is unstable).
    pub phase_margin_deg: Option<f64>,
    /// The discrete H∞ norm from a held actuator disturbance to the sampled
    /// measurement, where stable, and where it peaks, Hz.
    pub norm: Option<f64>,
    pub peak_hz: Option<f64>,
}

impl TargetCheck {
    /// Whether the loop is stable on the target with the required margins.
    pub fn holds(&self, required: &Required) -> bool {
        self.stable && required.hold(self.gain_margin, self.phase_margin_deg)
    }

    /// Why `design` should not go on the target, if it should not.
    pub fn shortfall(&self, design: &str, required: &Required) -> Option<String> {
        let at = format!(
            "on the target at {} Hz (export.sample_rate_hz) with {} sample(s) of computation \
             delay (export.delay_samples)",
            self.sample_rate_hz, self.delay_samples
        );
        if !self.stable {
            return Some(format!(
                "{design} is unstable {at}: {} closed-loop pole(s) outside the unit circle",
                self.unstable_poles
            ));
        }
        if self.holds(required) {
            return None;
        }
        let show =
            |v: Option<f64>, unit: &str| v.map_or("none".to_owned(), |v| format!("{v:.3}{unit}"));
        Some(format!(
            "{design} keeps a gain margin of {} and a phase margin of {} {at}, short of the \
             required {} and {}° (closed_loop.required_gain_margin, required_phase_margin_deg)",
            show(self.gain_margin, ""),
            show(self.phase_margin_deg, "°"),
            required.gain,
            required.phase_deg
        ))
    }
}

/// `feedback` closed round `plant` with `delay` samples of computation
/// delay.
pub fn check(plant: &SampledPlant, feedback: OnTarget<'_>, delay: usize) -> Result<TargetCheck> {
    if let OnTarget::Controller(k) = feedback
        && (k.sample_rate_hz != plant.sample_rate_hz || k.pairs != plant.pairs)
    {
        return Err(Error::numerical(
            "the target's loop",
            format!(
                "a controller for {} pairs at {} Hz closed round a plant of {} pairs sampled at {} Hz",
                k.pairs, k.sample_rate_hz, plant.pairs, plant.sample_rate_hz
            ),
        ));
    }
    let grid = LoopGrid::new(plant, feedback, delay);
    let closed = SampledLoop::new(plant, feedback, &grid, delay);
    let unstable_poles = closed.unstable_poles()?;
    let stable = unstable_poles == 0;
    let (gain_margin, phase_margin_deg) = if feedback.is_zero() {
        (None, None)
    } else {
        let phase = if stable {
            chain::phase_margin(&closed)?
        } else {
            None
        };
        (chain::gain_margin(&closed, stable)?, phase)
    };
    let (norm, peak_hz) = if stable {
        let (value, theta) = closed.norm()?;
        (Some(value), Some(theta * plant.sample_rate_hz / (2.0 * PI)))
    } else {
        (None, None)
    };
    Ok(TargetCheck {
        sample_rate_hz: plant.sample_rate_hz,
        delay_samples: delay,
        stable,
        unstable_poles,
        gain_margin,
        phase_margin_deg,
        norm,
        peak_hz,
    })
}

/// A gain rescaled for the target: the factor on it whose sampled loop
/// has the least discrete norm among those that keep the required
/// margins there, and that loop's check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TargetSafe {
    pub scale: f64,
    pub target: TargetCheck,
}

/// The target-safe rescaling of `gain` ([`TargetSafe`]), given its check
/// `designed` on the target: the chain-safe search (`chain::chain_safe`)
/// on the sampled loop, the discrete norm in place of the true norm
/// through the chain. `None` for a gain no scale makes stable there with
/// the required margins.
pub fn target_safe(
    plant: &SampledPlant,
    gain: MatRef<'_, f64>,
    delay: usize,
    designed: &TargetCheck,
    required: Required,
) -> Result<Option<TargetSafe>> {
    let top = chain::safe_search_top(designed.gain_margin, designed.stable, required);
    let Some(top) = top.filter(|_| !OnTarget::Gain(gain).is_zero()) else {
        return Ok(None);
    };
    let grid = LoopGrid::new(plant, OnTarget::Gain(gain), delay);
    let unscaled = SampledLoop::new(plant, OnTarget::Gain(gain), &grid, delay);
    let loci = chain::GridLoci::new(&unscaled, top)?;
    let norm_at = |k: f64| -> Result<f64> {
        let at = SampledLoop {
            scale: k,
            ..SampledLoop::new(plant, OnTarget::Gain(gain), &grid, delay)
        };
        if at.unstable_poles()? > 0 || !required.hold(None, loci.phase_margin(&unscaled, k)?) {
            return Ok(f64::INFINITY);
        }
        Ok(at.norm()?.0)
    };
    let confirmed = |scale: f64| -> Result<Option<TargetSafe>> {
        let scaled = gain * faer::Scale(scale);
        let full = check(plant, OnTarget::Gain(scaled.as_ref()), delay)?;
        Ok(full.holds(&required).then_some(TargetSafe {
            scale,
            target: full,
        }))
    };
    chain::safe_scale(top, norm_at, confirmed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::dynamic;
    use crate::control::norm::dense;
    use crate::control::target::discrete::{prewarp_frequency, tustin};
    use crate::dynamics::{Butterworth, Differentiator, Mode, SensorChain};

    const FS: f64 = 20_000.0;

    /// Five modes for `pairs` pairs: lightly damped ones in the band, an
    /// over-damped one, and one above the Nyquist frequency that aliases.
    fn beam(pairs: usize) -> ModalLoop {
        let modes = [
            (12.0, 0.02),
            (75.0, 0.01),
            (610.0, 0.03),
            (2_400.0, 1.6),
            (13_000.0, 0.05),
        ]
        .map(|(f, zeta)| Mode {
            omega: 2.0 * PI * f,
            zeta,
        });
        let input = Mat::from_fn(5, pairs, |i, j| {
            [60.0, -45.0, 30.0, 20.0, 12.0][i] * (1.0 + 0.3 * j as f64)
        });
        ModalLoop::new(modes.to_vec(), input).unwrap()
    }

    /// The paper's chain, and one whose corner sits on the filter's real
    /// pole (a double pole).
    fn chains() -> [SensorChain; 2] {
        let double = SensorChain {
            differentiator: Some(Differentiator {
                gain_s: 0.01,
                corner_hz: 4_000.0,
            }),
            anti_alias: Some(Butterworth {
                order: 3,
                cutoff_hz: 4_000.0,
            }),
        };
        [SensorChain::paper(), double]
    }

    /// The independent realization: every state of the plant and the chain
    /// in one matrix, held and sampled by one exponential.
    fn dense_sampled(l: &ModalLoop, chain: &SensorChain) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let f = dense::realization(chain).unwrap();
        let zero = Mat::<f64>::zeros(l.pairs(), l.pairs());
        let (a, b, c) = dense::through_lag(l, zero.as_ref(), &f);
        let (phi, gamma) = dense::held(&a, &b, 1.0 / FS);
        (phi, gamma, c)
    }

    fn largest(m: &Mat<c64>) -> f64 {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| (i, j)))
            .map(|(i, j)| m[(i, j)].norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_sampled_plant_is_the_whole_realization_held_and_sampled() {
        for pairs in [1, 2] {
            for chain in chains() {
                let l = beam(pairs);
                let plant = SampledPlant::new(&l, &Lag::of(&chain).unwrap(), FS).unwrap();
                let (phi, gamma, c) = dense_sampled(&l, &chain);
                let d = Mat::<f64>::zeros(pairs, pairs);
                for k in 0..40 {
                    let z = c64::cis(PI * k as f64 / 39.0) * (0.9 + 0.2 * (k % 3) as f64);
                    let (got, want) = (
                        plant.at(z),
                        dense::discrete_transfer(&phi, &gamma, &c, &d, z),
                    );
                    let scale = largest(&want);
                    for i in 0..pairs {
                        for j in 0..pairs {
                            // Two exponentials of different sizes (up to 20
                            // states) and squaring counts, then two solves
                            // near lightly damped poles: the largest seen is
                            // 1.8e3·ε of the peak; 8192·ε allowed.
                            crate::assert_close!(
                                got[(i, j)].re,
                                want[(i, j)].re,
                                eps_n = 8192,
                                scale = scale
                            );
                            crate::assert_close!(
                                got[(i, j)].im,
                                want[(i, j)].im,
                                eps_n = 8192,
                                scale = scale
                            );
                        }
                    }
                }
            }
        }
    }

    /// Without a chain, one mode's hold equivalent in closed form:
    /// `P_d(z) = b²(z − 1)/(2jω_d)·[1/(z − λ) − 1/(z − λ̄)]`, `λ = e^{pT}`
    /// (the step-invariant transform of `b²s/(s² + 2ζωs + ω²)`).
    #[test]
    fn one_held_mode_is_the_step_invariant_transform() {
        let (omega, zeta, b) = (2.0 * PI * 900.0, 0.04, 2.5);
        let l = ModalLoop::new(vec![Mode { omega, zeta }], Mat::from_fn(1, 1, |_, _| b)).unwrap();
        let plant = SampledPlant::new(&l, &Lag::none(), FS).unwrap();
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        let lambda = (c64::new(-zeta * omega, wd) / FS).exp();
        for k in 1..50 {
            let z = c64::cis(PI * k as f64 / 50.0);
            let want = (z - 1.0) * (b * b) / c64::new(0.0, 2.0 * wd)
                * ((z - lambda).inv() - (z - lambda.conj()).inv());
            let got = plant.at(z)[(0, 0)];
            crate::assert_close!(got.re, want.re, eps_n = 64, scale = want.norm());
            crate::assert_close!(got.im, want.im, eps_n = 64, scale = want.norm());
        }
    }

    fn gain(pairs: usize, value: f64) -> Mat<f64> {
        Mat::from_fn(
            pairs,
            pairs,
            |i, j| if i == j { value } else { 0.1 * value },
        )
    }

    /// The negative-feedback gain as the dense loop's `v = D y` form.
    fn as_feedback(g: &Mat<f64>) -> [Mat<f64>; 4] {
        let p = g.nrows();
        [
            Mat::zeros(0, 0),
            Mat::zeros(0, p),
            Mat::zeros(p, 0),
            Mat::from_fn(p, p, |i, j| -g[(i, j)]),
        ]
    }

    #[test]
    fn the_target_count_agrees_with_the_dense_closed_loop_eigenvalues() {
        for pairs in [1, 2] {
            let (l, chain) = (beam(pairs), SensorChain::paper());
            let plant = SampledPlant::new(&l, &Lag::of(&chain).unwrap(), FS).unwrap();
            let sampled = dense_sampled(&l, &chain);
            for value in [1e-4, 3e-3, 3e-2, 0.3, 3.0] {
                for delay in [0, 1, 3] {
                    let g = gain(pairs, value);
                    let fast = check(&plant, OnTarget::Gain(g.as_ref()), delay).unwrap();
                    let m = dense::sampled_loop(
                        (&sampled.0, &sampled.1, &sampled.2),
                        &as_feedback(&g),
                        delay,
                        1.0,
                    );
                    let (count, radius) = dense::outside(&m);
                    assert_eq!(
                        fast.unstable_poles, count,
                        "{pairs} pairs, G = {value}, delay {delay}: spectral radius {radius}"
                    );
                }
            }
        }
    }

    /// The factor at which the dense sampled loop's spectral radius reaches
    /// 1, bisected to 1e-10.
    fn dense_gain_margin(closed: impl Fn(f64) -> Mat<f64>) -> f64 {
        let unstable = |k: f64| dense::outside(&closed(k)).0 > 0;
        let mut hi = 2.0;
        while !unstable(hi) {
            hi *= 2.0;
        }
        let mut lo = hi / 2.0;
        while hi - lo > 1e-10 * hi {
            let mid = 0.5 * (lo + hi);
            if unstable(mid) { hi = mid } else { lo = mid }
        }
        hi
    }

    /// The phase margin of a one-pair loop gain from a dense transfer, on a
    /// fine grid with each crossing of |L| = 1 bisected.
    fn dense_phase_margin(loop_gain: impl Fn(f64) -> c64) -> Option<f64> {
        let n = 200_000;
        let mut least: Option<f64> = None;
        let mut previous = (0.0, loop_gain(0.0).norm() >= 1.0);
        for i in 1..=n {
            let t = PI * i as f64 / n as f64;
            let here = loop_gain(t).norm() >= 1.0;
            if here != previous.1 {
                let (mut a, mut b) = (previous.0, t);
                while b - a > 1e-15 {
                    let mid = 0.5 * (a + b);
                    if (loop_gain(mid).norm() >= 1.0) == previous.1 {
                        a = mid;
                    } else {
                        b = mid;
                    }
                }
                let pm = 180.0 - loop_gain(0.5 * (a + b)).arg().abs().to_degrees();
                least = Some(least.map_or(pm, |m| m.min(pm)));
            }
            previous = (t, here);
        }
        least
    }

    /// A DGKF controller for the lowest three modes, at 5 % above its
    /// optimum, discretised for the target.
    fn discrete_controller(l: &ModalLoop, lag: &Lag) -> DiscreteController {
        let (design, _) = dynamic::truncate(l, 3).unwrap();
        let open = 60.0;
        let k = dynamic::optimal(&design, 0.1 * open, 0.1 * open, 1e-3, 0.05)
            .unwrap()
            .controller;
        let wc = prewarp_frequency(l, &k, lag).unwrap();
        tustin(&k, FS, wc).unwrap()
    }

    #[test]
    fn the_target_margins_agree_with_the_dense_sampled_loop() {
        let (l, chain) = (beam(1), SensorChain::paper());
        let lag = Lag::of(&chain).unwrap();
        let plant = SampledPlant::new(&l, &lag, FS).unwrap();
        let (phi, gamma, c) = dense_sampled(&l, &chain);
        let kd = discrete_controller(&l, &lag);
        let g = gain(1, 3e-3);
        let designs = [
            (OnTarget::Gain(g.as_ref()), as_feedback(&g)),
            (OnTarget::Controller(&kd), dense::sections(&kd)),
        ];
        for (feedback, realization) in &designs {
            for delay in [0, 1] {
                let fast = check(&plant, *feedback, delay).unwrap();
                assert!(fast.stable, "{fast:?}");
                let closed =
                    |k: f64| dense::sampled_loop((&phi, &gamma, &c), realization, delay, k);
                let want = dense_gain_margin(closed);
                crate::assert_close!(fast.gain_margin.unwrap(), want, rel = 1e-4);
                let [ak, bk, ck, dk] = realization;
                let d = Mat::<f64>::zeros(1, 1);
                let loop_gain = |t: f64| {
                    let z = c64::cis(t);
                    let p = dense::discrete_transfer(&phi, &gamma, &c, &d, z)[(0, 0)];
                    let k = if ak.nrows() == 0 {
                        c64::new(dk[(0, 0)], 0.0)
                    } else {
                        dense::discrete_transfer(ak, bk, ck, dk, z)[(0, 0)]
                    };
                    -k * p * c64::cis(-t * delay as f64)
                };
                match (fast.phase_margin_deg, dense_phase_margin(loop_gain)) {
                    (Some(got), Some(want)) => crate::assert_close!(got, want, abs = 1e-6),
                    (got, want) => assert_eq!(got, want),
                }
            }
        }
    }

    /// An unstable gain and a stable one on one pair, one sample of
    /// delay: each target-safe rescaling is stable on the dense sampled
    /// loop with a gain margin of 2 there (to the dense bisection's
    /// 1e-4), and no scale of a 40-point scan that keeps the required
    /// margins on the target has a lower norm there (beyond the
    /// search's 1e-3).
    #[test]
    fn the_target_safe_scale_keeps_its_margin_at_the_least_norm_a_scan_finds() {
        let (l, chain) = (beam(1), SensorChain::paper());
        let lag = Lag::of(&chain).unwrap();
        let plant = SampledPlant::new(&l, &lag, FS).unwrap();
        let (phi, gamma, c) = dense_sampled(&l, &chain);
        let required = Required {
            gain: 2.0,
            phase_deg: 30.0,
        };
        for value in [3.0, 3e-3] {
            let g = gain(1, value);
            let designed = check(&plant, OnTarget::Gain(g.as_ref()), 1).unwrap();
            let safe = target_safe(&plant, g.as_ref(), 1, &designed, required)
                .unwrap()
                .expect("a scale that holds");
            assert!(safe.target.holds(&required), "{safe:?}");
            let scaled = &g * faer::Scale(safe.scale);
            let realization = as_feedback(&scaled);
            let closed = |k: f64| dense::sampled_loop((&phi, &gamma, &c), &realization, 1, k);
            assert!(dense_gain_margin(closed) >= 2.0 * (1.0 - 1e-4), "{safe:?}");
            let top = designed.gain_margin.unwrap() / 2.0;
            for i in 1..=40 {
                let k = top * 1e-3f64.powf(1.0 - f64::from(i) / 40.0);
                let at = check(&plant, OnTarget::Gain((&g * faer::Scale(k)).as_ref()), 1).unwrap();
                if at.holds(&required) {
                    let norm = at.norm.unwrap();
                    assert!(
                        safe.target.norm.unwrap() <= norm * (1.0 + 1e-3),
                        "gain {value}: scale {k} gives {norm}, safe {safe:?}"
                    );
                }
            }
        }
    }

    /// The delay costs margin: one sample less is never worse.
    #[test]
    fn a_sample_of_delay_costs_gain_margin() {
        let (l, lag) = (beam(1), Lag::of(&SensorChain::paper()).unwrap());
        let plant = SampledPlant::new(&l, &lag, FS).unwrap();
        let g = gain(1, 3e-3);
        let margins: Vec<f64> = (0..3)
            .map(|d| {
                check(&plant, OnTarget::Gain(g.as_ref()), d)
                    .unwrap()
                    .gain_margin
                    .unwrap()
            })
            .collect();
        assert!(
            margins[0] > margins[1] && margins[1] > margins[2],
            "{margins:?}"
        );
    }
}
