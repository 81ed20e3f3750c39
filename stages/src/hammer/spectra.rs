//! Spectra of a hammer test and the three FRF estimators, with their
//! conventions written down once.
//!
//! - **Transform.** `X(f_k) = Δt · Σₙ xₙ e^{−j2πkn/N}`, `f_k = k/(NΔt)`,
//!   `k = 0 … ⌊N/2⌋`: the record's Fourier integral by rectangles, so a
//!   transient's spectrum keeps its physical units (N·s for a force) for
//!   any record length.
//! - **Cross spectrum.** `G_xy = (2/T)·X* Y` (one-sided, `T = NΔt`; the DC
//!   line and, for even `N`, the Nyquist line carry `1/T`, having no
//!   mirror image). The conjugate is on the **first** index: `G_fx`, from
//!   force to response, is `F* X`, so that `H1 = G_fx/G_ff` is `X/F` for
//!   one clean hit. Swapping the order conjugates `H1` and turns every
//!   phase lag into a lead (the pyFRF defect the issue recalls).
//! - **Estimators** (Bendat & Piersol, *Random Data*, 4th ed., §9.1–9.2):
//!   `H1 = G_fx/G_ff` (unbiased by response noise), `H2 = G_xx/G_xf`
//!   (unbiased by force noise) and `Hv`, the total-least-squares estimate
//!   for equal noise on both channels,
//!   `Hv = (G_xx − G_ff + √((G_ff − G_xx)² + 4|G_fx|²)) / (2 G_xf)`, which
//!   lies between `H1` and `H2` in magnitude and, unlike them, depends on
//!   the channels' relative scaling (it assumes their noises are equal in
//!   the units given).
//! - **Coherence** `γ² = |G_fx|²/(G_ff G_xx)`, in `[0, 1]`; `H1 = γ²·H2`.
//!
//! Averaging is linear: the spectra of every accepted hit are summed
//! before the ratios are taken, so each hit weighs by its energy, as in
//! every analyzer.

use faer::c64;
use realfft::RealFftPlanner;
use serde::{Deserialize, Serialize};

/// Which FRF estimator to report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimator {
    /// `G_fx/G_ff`: noise on the response averages out (the usual choice
    /// for hammer tests, whose force is clean).
    #[default]
    H1,
    /// `G_xx/G_xf`: noise on the force averages out (better at
    /// resonances, where the force spectrum dips).
    H2,
    /// Total least squares: noise on both, assumed equal.
    Hv,
}

impl Estimator {
    pub fn name(self) -> &'static str {
        match self {
            Estimator::H1 => "H1",
            Estimator::H2 => "H2",
            Estimator::Hv => "Hv",
        }
    }
}

/// One-sided transforms of equal-length records, planned once.
pub struct Transform {
    fft: std::sync::Arc<dyn realfft::RealToComplex<f64>>,
    scratch: Vec<realfft::num_complex::Complex<f64>>,
    input: Vec<f64>,
    output: Vec<realfft::num_complex::Complex<f64>>,
    interval_s: f64,
}

impl Transform {
    /// A transform of records of `samples` samples taken every
    /// `interval_s` seconds.
    pub fn new(samples: usize, interval_s: f64) -> Self {
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(samples.max(1));
        Transform {
            scratch: fft.make_scratch_vec(),
            input: fft.make_input_vec(),
            output: fft.make_output_vec(),
            fft,
            interval_s,
        }
    }

    /// The frequencies of the lines, Hz.
    pub fn frequencies(&self) -> Vec<f64> {
        let n = self.input.len();
        let df = 1.0 / (n as f64 * self.interval_s);
        (0..self.output.len()).map(|k| k as f64 * df).collect()
    }

    /// `X(f_k) = Δt·Σ xₙ e^{−j2πkn/N}` of `x` (of the planned length).
    pub fn spectrum(&mut self, x: &[f64]) -> Vec<c64> {
        self.input.copy_from_slice(x);
        // The lengths are the planned ones, which is all `process` checks.
        let planned =
            self.fft
                .process_with_scratch(&mut self.input, &mut self.output, &mut self.scratch);
        debug_assert!(planned.is_ok());
        self.output
            .iter()
            .map(|z| c64::new(z.re * self.interval_s, z.im * self.interval_s))
            .collect()
    }

    /// The one-sided density factor of line `k`: `2/T`, or `1/T` at DC
    /// and at the Nyquist line of an even record.
    pub fn density_factor(&self, k: usize) -> f64 {
        let n = self.input.len();
        let t = n as f64 * self.interval_s;
        let mirrorless = k == 0 || (n.is_multiple_of(2) && k == n / 2);
        if mirrorless { 1.0 / t } else { 2.0 / t }
    }
}

/// The auto and cross spectra of a force and one response, summed over
/// hits: `G_ff`, `G_xx` (real) and `G_fx = F* X`.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossSpectra {
    pub gff: Vec<f64>,
    pub gxx: Vec<f64>,
    pub gfx: Vec<c64>,
    /// Hits summed.
    pub averages: usize,
}

impl CrossSpectra {
    pub fn new(lines: usize) -> Self {
        CrossSpectra {
            gff: vec![0.0; lines],
            gxx: vec![0.0; lines],
            gfx: vec![c64::new(0.0, 0.0); lines],
            averages: 0,
        }
    }

    /// Keeps the first `lines` lines.
    pub fn truncate(&mut self, lines: usize) {
        self.gff.truncate(lines);
        self.gxx.truncate(lines);
        self.gfx.truncate(lines);
    }

    /// Adds one hit's transforms (linear averaging: the ratios are taken
    /// after every hit is in).
    pub fn add(&mut self, t: &Transform, force: &[c64], response: &[c64]) {
        for (k, (f, x)) in force.iter().zip(response).enumerate() {
            let g = t.density_factor(k);
            self.gff[k] += g * f.norm_sqr();
            self.gxx[k] += g * x.norm_sqr();
            self.gfx[k] += f.conj() * x * g;
        }
        self.averages += 1;
    }

    /// The estimate at every line; lines where the force has no energy
    /// (an `H1` of 0/0) are NaN, which [`Self::coherence`] marks 0.
    pub fn estimate(&self, estimator: Estimator) -> Vec<c64> {
        (0..self.gff.len())
            .map(|k| {
                let (gff, gxx, gfx) = (self.gff[k], self.gxx[k], self.gfx[k]);
                match estimator {
                    Estimator::H1 => gfx / gff,
                    Estimator::H2 => c64::new(gxx, 0.0) / gfx.conj(),
                    Estimator::Hv => {
                        let root = ((gff - gxx).powi(2) + 4.0 * gfx.norm_sqr()).sqrt();
                        c64::new(gxx - gff + root, 0.0) / (gfx.conj() * 2.0)
                    }
                }
            })
            .collect()
    }

    /// `γ² = |G_fx|²/(G_ff G_xx)`, clamped to `[0, 1]` against rounding;
    /// 0 where either channel has no energy.
    pub fn coherence(&self) -> Vec<f64> {
        (0..self.gff.len())
            .map(|k| {
                let den = self.gff[k] * self.gxx[k];
                if den > 0.0 {
                    (self.gfx[k].norm_sqr() / den).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// The radius, relative to `|Ĥ1|`, of the `1 − alpha` confidence circle
/// about an `H1` estimate from `averages` hits at estimated coherence
/// `gamma2`: `|H − Ĥ1|² ≤ (2/(2n − 2))·F(2, 2n − 2; α)·(1 − γ̂²)/γ̂²·|Ĥ1|²`
/// (Bendat & Piersol, *Random Data*, 4th ed., §9.2.4). With two numerator
/// degrees of freedom the F quantile has the closed form
/// `F(2, m; α) = (m/2)(α^{−2/m} − 1)`, so the radius² is
/// `(α^{−1/(n−1)} − 1)(1 − γ̂²)/γ̂²`; for many averages it tends to
/// `ln(1/α)(1 − γ²)/(nγ²)`, the Gaussian circle of the familiar random
/// error `√(1 − γ²)/(|γ|√(2n))`. Infinite with fewer than two hits or no
/// coherence: one hit's coherence is 1 whatever the noise.
pub fn confidence_radius(gamma2: f64, averages: usize, alpha: f64) -> f64 {
    if averages < 2 || gamma2 <= 0.0 {
        return f64::INFINITY;
    }
    let quantile = alpha.powf(-1.0 / (averages as f64 - 1.0)) - 1.0;
    (quantile * (1.0 - gamma2).max(0.0) / gamma2).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn the_transform_is_the_fourier_integral_of_a_transient() {
        // x(t) = e^{−at} for t ≥ 0 has the Fourier integral 1/(a + jω),
        // and its rectangle sum Δt·Σ e^{−(a+jω)kΔt} is, in closed form,
        // Δt/(1 − e^{−(a+jω)Δt}) (the record is long enough, e^{−aT} =
        // e^{−100}, to count as infinite).
        let (a, dt, n) = (50.0, 1e-4, 20_000);
        let x: Vec<f64> = (0..n).map(|k| (-a * k as f64 * dt).exp()).collect();
        let mut t = Transform::new(n, dt);
        let spectrum = t.spectrum(&x);
        let f = t.frequencies();
        for k in [0, 1, 10, 100, 500, 9999] {
            let z = (c64::new(-a, -2.0 * PI * f[k]) * dt).exp();
            let sum = dt / (1.0 - z);
            crate::assert_close!((spectrum[k] - sum).norm(), 0.0, eps_n = 4 * n, scale = dt);
            // …which is the integral to O(Δt): 1/(a + jω) + Δt/2 + O(Δt²).
            let integral = c64::new(a, 2.0 * PI * f[k]).inv();
            if k <= 100 {
                crate::assert_close!(
                    (spectrum[k] - integral - dt / 2.0).norm(),
                    0.0,
                    abs = 0.02 * dt
                );
            }
        }
        assert_eq!(f.len(), n / 2 + 1);
        crate::assert_close!(f[1], 0.5, eps_n = 1, scale = 0.5);
    }

    #[test]
    fn a_pure_delay_has_a_phase_lag_not_a_lead() {
        // x(t) = f(t − τ): H = e^{−j2πfτ}. The cross spectrum's order is
        // what decides the sign; the conjugated estimate would lead.
        let (dt, n, lag) = (1e-3, 1000, 5);
        let mut next = crate::testing::uniform(3);
        let force: Vec<f64> = (0..n).map(|_| next()).collect();
        let response: Vec<f64> = (0..n)
            .map(|k| force[(k + n - lag) % n]) // circular, so exact
            .collect();
        let mut t = Transform::new(n, dt);
        let mut g = CrossSpectra::new(n / 2 + 1);
        let (ff, xx) = (t.spectrum(&force), t.spectrum(&response));
        g.add(&t, &ff, &xx);
        let f = t.frequencies();
        for estimator in [Estimator::H1, Estimator::H2, Estimator::Hv] {
            let h = g.estimate(estimator);
            for k in [1, 37, 200] {
                let exact = c64::cis(-2.0 * PI * f[k] * lag as f64 * dt);
                crate::assert_close!((h[k] - exact).norm(), 0.0, abs = 1e-12, "{estimator:?}");
            }
        }
        for &c in &g.coherence()[1..] {
            crate::assert_close!(c, 1.0, abs = 1e-12);
        }
    }

    #[test]
    fn one_sided_density_integrates_to_the_mean_square() {
        // Parseval: Σ_k G_xx(f_k)·Δf = (1/N)·Σ xₙ² for the one-sided
        // density with DC and Nyquist counted once, for even and odd N.
        for n in [1000, 1001] {
            let dt = 1e-3;
            let mut next = crate::testing::uniform(n as u64);
            let x: Vec<f64> = (0..n).map(|_| next()).collect();
            let mut t = Transform::new(n, dt);
            let mut g = CrossSpectra::new(n / 2 + 1);
            let s = t.spectrum(&x);
            g.add(&t, &s, &s);
            let df = 1.0 / (n as f64 * dt);
            let power: f64 = g.gxx.iter().sum::<f64>() * df;
            let mean_square = x.iter().map(|v| v * v).sum::<f64>() / n as f64;
            crate::assert_close!(power, mean_square, eps_n = 4 * n, scale = mean_square);
        }
    }

    #[test]
    fn noise_on_each_channel_biases_the_estimator_that_should_not_see_it() {
        // x = 2f with uncorrelated noise on x: H1 stays at 2 and H2 is
        // biased up by 1/γ²; with the noise on f instead, H2 stays and H1
        // is biased down by γ². Hv lies between them; H1 = γ²·H2 always.
        let (n, dt, hits) = (512, 1e-3, 400);
        let mut next = crate::testing::uniform(17);
        let mut t = Transform::new(n, dt);
        let mut on_response = CrossSpectra::new(n / 2 + 1);
        let mut on_force = CrossSpectra::new(n / 2 + 1);
        for _ in 0..hits {
            let f: Vec<f64> = (0..n).map(|_| next()).collect();
            let noise: Vec<f64> = (0..n).map(|_| 0.5 * next()).collect();
            let x: Vec<f64> = f.iter().zip(&noise).map(|(f, e)| 2.0 * f + e).collect();
            let (ff, xx) = (t.spectrum(&f), t.spectrum(&x));
            on_response.add(&t, &ff, &xx);
            let fn_: Vec<f64> = f.iter().zip(&noise).map(|(f, e)| f + 0.25 * e).collect();
            let x_clean: Vec<f64> = f.iter().map(|f| 2.0 * f).collect();
            let (ff, xx) = (t.spectrum(&fn_), t.spectrum(&x_clean));
            on_force.add(&t, &ff, &xx);
        }
        let mean = |h: &[c64]| h[1..].iter().map(|z| z.re).sum::<f64>() / (h.len() - 1) as f64;
        let (h1, h2) = (
            on_response.estimate(Estimator::H1),
            on_response.estimate(Estimator::H2),
        );
        // The response's noise has 1/16 of the force's power, the signal
        // 4 times it: γ² = 4/(4 + 1/4).
        let gamma2 = 4.0 / 4.25;
        crate::assert_close!(mean(&h1), 2.0, rel = 5e-3);
        crate::assert_close!(mean(&h2), 2.0 / gamma2, rel = 5e-3);
        let hv = on_response.estimate(Estimator::Hv);
        assert!(mean(&hv) > mean(&h1) && mean(&hv) < mean(&h2));
        let (h1, h2) = (
            on_force.estimate(Estimator::H1),
            on_force.estimate(Estimator::H2),
        );
        crate::assert_close!(mean(&h2), 2.0, rel = 5e-3);
        // The force's noise is 0.25·0.5·u: 1/64 of its power.
        crate::assert_close!(mean(&h1), 2.0 / (1.0 + 1.0 / 64.0), rel = 5e-3);
        let gamma = on_force.coherence();
        for k in 1..h1.len() {
            let reconstructed = h2[k] * gamma[k];
            crate::assert_close!(
                (h1[k] - reconstructed).norm(),
                0.0,
                eps_n = 16,
                scale = h1[k].norm()
            );
        }
    }

    #[test]
    fn the_confidence_radius_has_its_closed_form_and_gaussian_limit() {
        assert_eq!(confidence_radius(1.0, 5, 0.05), 0.0);
        assert!(confidence_radius(0.0, 5, 0.05).is_infinite());
        assert!(confidence_radius(0.9, 1, 0.05).is_infinite());
        // Two hits: F(2, 2; α) = 1/α − 1, radius² = (1/α − 1)(1 − γ²)/γ².
        crate::assert_close!(
            confidence_radius(0.5, 2, 0.05),
            19f64.sqrt(),
            eps_n = 4,
            scale = 5.0
        );
        // Many hits: the Gaussian circle, ln(1/α)(1 − γ²)/(nγ²).
        let n = 100_000;
        let gaussian = (20f64.ln() * 0.25 / n as f64).sqrt();
        crate::assert_close!(confidence_radius(0.8, n, 0.05), gaussian, rel = 1e-4);
    }
}
