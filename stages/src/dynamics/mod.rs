//! Damped modal dynamics shared by the stages that simulate or fit the
//! beam: Rayleigh damping per mode, frequency responses in modal
//! coordinates, and the analog sensor chain of the paper's rig (§9).
//!
//! With Rayleigh damping `D = α1·M + α2·K` the mass-normalised undamped
//! modes also diagonalise `D`: mode `i` has `2ζᵢωᵢ = α1 + α2·ωᵢ²` (paper eq.
//! 6.1; its ζᵢ formula carries spurious `mᵢ`, `kᵢ` factors, which are 1 and
//! ωᵢ² for mass-normalised modes). A frequency response is then a sum of
//! second-order terms, exact for the model and cheap for any grid.

pub mod duhamel;
pub mod exponential;
pub mod modal_loop;

pub use modal_loop::{ModalLoop, Motion, PointPath};

use crate::error::{Error, Result};
use faer::c64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What [`ModalDamping::Fitted`] takes its modes from: the damping fit
/// (`fitting::damping::Params`, a floor above the dynamics, which the
/// dynamics therefore know only by this).
pub trait FittedModes {
    /// The fitted modes of a model whose undamped frequencies are `omega`
    /// (rad/s, lowest first), one for each.
    fn fitted_modes(&self, omega: &[f64]) -> Vec<Mode>;
}

/// `D = α1·M + α2·K`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RayleighDamping {
    /// Mass-proportional coefficient `α1`, 1/s.
    pub alpha1_per_s: f64,
    /// Stiffness-proportional coefficient `α2`, s.
    pub alpha2_s: f64,
}

impl RayleighDamping {
    /// Refuses negative or non-finite coefficients (they would make `D`
    /// indefinite and the model unstable), naming `key`.
    pub fn validate(&self, key: &str) -> Result<()> {
        for (name, v) in [
            ("alpha1_per_s", self.alpha1_per_s),
            ("alpha2_s", self.alpha2_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    &format!("{key}.{name}"),
                    v,
                    "a finite coefficient ≥ 0",
                ));
            }
        }
        Ok(())
    }

    /// `ζ(ω) = α1/(2ω) + α2·ω/2`.
    pub fn ratio(&self, omega: f64) -> f64 {
        self.alpha1_per_s / (2.0 * omega) + self.alpha2_s * omega / 2.0
    }
}

/// Where a model's modal damping (and, when fitted, its frequencies) come
/// from: the damping stage's fit of the lab's data, or an assumption the
/// config states, so a loop can be designed before any measurement (the
/// paper's §8.3 designs on assumed damping).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ModalDamping {
    /// The damping stage's fit: its Rayleigh coefficients and its updated
    /// frequencies (stiffness factors), so the model rings at the measured
    /// resonances.
    #[default]
    Fitted,
    /// No damping at all: the model's frequencies, `ζ = 0`.
    Undamped,
    /// Given Rayleigh coefficients on the model's frequencies.
    Rayleigh(RayleighDamping),
    /// Given modal damping ratios, one per mode, lowest first.
    Ratios(Vec<f64>),
}

impl ModalDamping {
    /// Checks the values on their own, naming `key` (`duhamel.damping`).
    pub fn validate(&self, key: &str) -> Result<()> {
        match self {
            ModalDamping::Rayleigh(r) => r.validate(&format!("{key}.rayleigh")),
            ModalDamping::Ratios(z) => match z
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
            {
                Some((i, v)) => Err(Error::invalid(
                    &format!("{key}.ratios[{i}]"),
                    v,
                    "a finite ratio ≥ 0",
                )),
                None => Ok(()),
            },
            ModalDamping::Fitted | ModalDamping::Undamped => Ok(()),
        }
    }

    /// The modes of the natural frequencies `omega` (rad/s, lowest first)
    /// damped as this says; `fit` is the damping stage's result, which
    /// [`ModalDamping::Fitted`] needs. Errors name `key`.
    pub fn modes(
        &self,
        key: &str,
        omega: &[f64],
        fit: Option<&dyn FittedModes>,
    ) -> Result<Vec<Mode>> {
        self.validate(key)?;
        let with = |zeta: &dyn Fn(usize, f64) -> f64| -> Vec<Mode> {
            let each = omega.iter().enumerate();
            each.map(|(i, &w)| Mode {
                omega: w,
                zeta: zeta(i, w),
            })
            .collect()
        };
        let modes = match self {
            ModalDamping::Fitted => fit
                .ok_or_else(|| {
                    Error::invalid(
                        key,
                        "\"fitted\"",
                        "a damping fit to take the damping from; the damping stage fitted \
                         nothing (no open-loop [[response]], no hammer FRF to a point sensor): \
                         give Rayleigh coefficients or ratios",
                    )
                })?
                .fitted_modes(omega),
            ModalDamping::Undamped => with(&|_, _| 0.0),
            ModalDamping::Rayleigh(r) => with(&|_, w| r.ratio(w)),
            ModalDamping::Ratios(z) if z.len() < omega.len() => {
                return Err(Error::invalid(
                    &format!("{key}.ratios"),
                    format!("{} ratios", z.len()),
                    format!("one per mode ({}), lowest first", omega.len()),
                ));
            }
            ModalDamping::Ratios(z) => with(&|i, _| z[i]),
        };
        match modes
            .iter()
            .find(|m| !(m.omega.is_finite() && m.zeta.is_finite()))
        {
            Some(m) => Err(Error::numerical(
                "the damped modes",
                format!("a mode with ω = {} rad/s, ζ = {}", m.omega, m.zeta),
            )),
            None => Ok(modes),
        }
    }
}

/// One flexible mode: natural frequency and damping ratio.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// rad/s, > 0.
    pub omega: f64,
    /// ≥ 0; 1 and above are critically and over-damped, not unstable.
    pub zeta: f64,
}

impl Mode {
    /// `1/(s² + 2ζωs + ω²)`: the mode's receptance per unit modal force.
    pub fn receptance(&self, s: c64) -> c64 {
        (s * s + s * (2.0 * self.zeta * self.omega) + self.omega * self.omega).inv()
    }
}

/// `s = jω` for a frequency in Hz.
pub fn jw(freq_hz: f64) -> c64 {
    c64::new(0.0, 2.0 * PI * freq_hz)
}

/// The differentiator that makes the loop externally symmetric (§8.1,
/// Figure 9-1): `k·s/(1 + s/ω_c)`. An op-amp differentiator needs the
/// corner `ω_c` to stay stable; above it the output stops rising.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Differentiator {
    /// `k`, s: the gain at 1 rad/s (Figure 9-1's "−40 dB" is k = 0.01 s).
    pub gain_s: f64,
    /// `ω_c/2π`, Hz.
    pub corner_hz: f64,
}

/// An analog Butterworth low-pass (the anti-alias filter of §9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Butterworth {
    pub order: u32,
    pub cutoff_hz: f64,
}

impl Butterworth {
    /// The left-half-plane poles `ω_c·exp(jπ(2k + n − 1)/(2n))`,
    /// `k = 1..n`, rad/s: conjugates side by side, the real one (odd `n`)
    /// in the middle.
    pub fn poles(&self) -> Vec<c64> {
        let (wc, n) = (2.0 * PI * self.cutoff_hz, self.order as f64);
        (1..=self.order)
            .map(|k| c64::cis(PI * (2.0 * k as f64 + n - 1.0) / (2.0 * n)) * wc)
            .collect()
    }

    /// `Πₖ ω_c/(s − pₖ)` over [`Butterworth::poles`] (unit gain at DC):
    /// the chain with this filter alone, through its [`Lag`].
    pub fn response(&self, s: c64) -> c64 {
        let alone = SensorChain {
            differentiator: None,
            anti_alias: Some(*self),
        };
        alone.response(s)
    }

    /// `signal`, sampled every `h` seconds, through this filter made
    /// digital by the bilinear transform prewarped at the cutoff (so the
    /// half-power point stays there): one second-order section per
    /// conjugate pair, a first-order one for the real pole, run causally
    /// from rest. Well below the sampling rate it is the analog filter.
    pub fn filtered(&self, h: f64, signal: &[f64]) -> Vec<f64> {
        let wc = 2.0 * PI * self.cutoff_hz;
        let k = wc / (wc * h / 2.0).tan();
        let mut out = signal.to_vec();
        // The real pole's imaginary part is rounding (`cis(π)`'s 1e-16).
        let real = |p: &c64| p.im.abs() <= 1e-12 * wc;
        for p in self.poles().iter().filter(|p| p.im > 0.0 || real(p)) {
            // The section's `ω_c²/(s² − 2Re(p)s + ω_c²)` (or `ω_c/(s + ω_c)`)
            // with `s = k(1 − z⁻¹)/(1 + z⁻¹)`.
            let (b, a) = if !real(p) {
                let (a2, a1, a0) = (k * k, -2.0 * p.re * k, wc * wc);
                let d = a2 + a1 + a0;
                (
                    [a0 / d, 2.0 * a0 / d, a0 / d],
                    [2.0 * (a0 - a2) / d, (a2 - a1 + a0) / d],
                )
            } else {
                let d = k + wc;
                ([wc / d, wc / d, 0.0], [(wc - k) / d, 0.0])
            };
            section(&mut out, b, a);
        }
        out
    }
}

/// `y[n] = b₀x[n] + b₁x[n−1] + b₂x[n−2] − a₁y[n−1] − a₂y[n−2]` in place,
/// from rest (transposed direct form II).
fn section(x: &mut [f64], b: [f64; 3], a: [f64; 2]) {
    let (mut s1, mut s2) = (0.0, 0.0);
    for v in x.iter_mut() {
        let input = *v;
        let y = b[0] * input + s1;
        s1 = b[1] * input - a[0] * y + s2;
        s2 = b[2] * input - a[1] * y;
        *v = y;
    }
}

/// What lies between the PZT sensor and the measured (and fed-back)
/// signal: a differentiator and an anti-alias filter, either optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorChain {
    #[serde(default)]
    pub differentiator: Option<Differentiator>,
    #[serde(default)]
    pub anti_alias: Option<Butterworth>,
}

impl SensorChain {
    /// The paper's §9 chain: a differentiator of gain 0.01 s (Figure 9-1's
    /// −40 dB) with its corner at 16 kHz, and a fourth-order Butterworth
    /// anti-alias filter at 5 kHz.
    pub fn paper() -> Self {
        SensorChain {
            differentiator: Some(Differentiator {
                gain_s: 0.01,
                corner_hz: 16_000.0,
            }),
            anti_alias: Some(Butterworth {
                order: 4,
                cutoff_hz: 5000.0,
            }),
        }
    }

    /// Checks every parameter; `key` is the config section.
    pub fn validate(&self, key: &str) -> Result<()> {
        if let Some(d) = self.differentiator {
            for (name, v) in [("gain_s", d.gain_s), ("corner_hz", d.corner_hz)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::invalid(
                        &format!("{key}.differentiator.{name}"),
                        v,
                        "a positive, finite number",
                    ));
                }
            }
        }
        if let Some(f) = self.anti_alias {
            if !(1..=12).contains(&f.order) {
                return Err(Error::invalid(
                    &format!("{key}.anti_alias.order"),
                    f.order,
                    "a filter order from 1 to 12",
                ));
            }
            if !(f.cutoff_hz.is_finite() && f.cutoff_hz > 0.0) {
                return Err(Error::invalid(
                    &format!("{key}.anti_alias.cutoff_hz"),
                    f.cutoff_hz,
                    "a positive, finite frequency",
                ));
            }
        }
        Ok(())
    }

    /// The chain's transfer function at `s`: its ideal differentiator
    /// `k·s` (1 without one) through its [`Lag`].
    pub fn response(&self, s: c64) -> c64 {
        let ideal = self
            .differentiator
            .map_or(c64::new(1.0, 0.0), |d| s * d.gain_s);
        Lag::of(self).unwrap_or_default().through(ideal, s)
    }
}

/// The chain over its ideal differentiator: the lag
/// `F(s) = 1/(1 + s/ω_c) · B(s)` that the design (which took `k·s`) did
/// not see, with `F(0) = 1`. As an all-pole function it is
/// `Πⱼ (−qⱼ)/(s − qⱼ)` over the differentiator's corner `−ω_c` and the
/// Butterworth filter's poles. No poles: `F = 1`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Lag {
    /// The differentiator's corner `ω_c`, rad/s.
    corner: Option<f64>,
    /// The filter's cutoff `ω_b`, rad/s, and its poles.
    filter: Option<(f64, Vec<c64>)>,
    /// Every pole: the corner's, then the filter's.
    poles: Vec<c64>,
}

impl Lag {
    /// The chain's lag; `None` when it has neither a corner nor a filter.
    pub fn of(chain: &SensorChain) -> Option<Lag> {
        let corner = chain.differentiator.map(|d| 2.0 * PI * d.corner_hz);
        let filter = chain
            .anti_alias
            .map(|f| (2.0 * PI * f.cutoff_hz, f.poles()));
        let mut poles: Vec<c64> = corner.iter().map(|&w| c64::new(-w, 0.0)).collect();
        if let Some((_, p)) = &filter {
            poles.extend(p);
        }
        (!poles.is_empty()).then_some(Lag {
            corner,
            filter,
            poles,
        })
    }

    /// `F = 1`.
    pub fn none() -> Lag {
        Lag::default()
    }

    pub fn poles(&self) -> &[c64] {
        &self.poles
    }

    /// `x·F(s)`: a signal `x` at `s` through the lag, factor by factor,
    /// the corner's `1/(1 + s/ω_c)` then each filter pole's `ω_b/(s − p)`
    /// (the one evaluation of the chain: [`SensorChain::response`] is the
    /// ideal differentiator's `k·s` through it).
    pub fn through(&self, x: c64, s: c64) -> c64 {
        let mut h = x;
        if let Some(w) = self.corner {
            h /= s / w + 1.0;
        }
        if let Some((w, poles)) = &self.filter {
            h *= poles.iter().map(|&p| (s - p).inv() * *w).product::<c64>();
        }
        h
    }

    /// `F(s)`: the chain over its ideal differentiator.
    pub fn value(&self, s: c64) -> c64 {
        self.through(c64::new(1.0, 0.0), s)
    }

    /// `F(s)` and `F'(s) = −F(s)·Σⱼ 1/(s − qⱼ)`.
    pub fn value_and_derivative(&self, s: c64) -> (c64, c64) {
        let f = self.value(s);
        let log: c64 = self.poles.iter().map(|&q| (s - q).inv()).sum();
        (f, -f * log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_is_maximally_flat_with_half_power_at_cutoff() {
        for order in 1..=8 {
            let f = Butterworth {
                order,
                cutoff_hz: 5000.0,
            };
            // |H(jω)|² = 1/(1 + (ω/ω_c)^(2n)), exactly.
            for hz in [0.0, 100.0, 2500.0, 5000.0, 7000.0, 20_000.0] {
                let expected = 1.0 / (1.0 + (hz / 5000.0f64).powi(2 * order as i32));
                let got = f.response(jw(hz)).norm_sqr();
                crate::assert_close!(
                    got,
                    expected,
                    abs = 1e-13,
                    "n={order} {hz} Hz: {got} vs {expected}"
                );
            }
            assert!((f.response(jw(0.0)) - c64::new(1.0, 0.0)).norm() < 1e-14);
        }
        // Second order: phase −90° at the cutoff.
        let f = Butterworth {
            order: 2,
            cutoff_hz: 5000.0,
        };
        crate::assert_close!(f.response(jw(5000.0)).arg(), -PI / 2.0, abs = 1e-13);
    }

    #[test]
    fn the_digital_butterworth_is_the_analog_one_at_steady_state() {
        // A sine through the filter, after its transient, has the gain and
        // phase of the bilinear image of the analog filter: at frequency
        // `f`, the analog response at the prewarped `f_a = tan(πfh)·f_c /
        // tan(πf_c·h)`; exactly the analog response at DC and the cutoff.
        let h = 1.0 / 65_536.0;
        for order in [1, 2, 5, 8] {
            let f = Butterworth {
                order,
                cutoff_hz: 921.6,
            };
            for hz in [0.0, 300.0, 921.6, 1500.0] {
                let n = 32_768;
                let w = 2.0 * PI * hz;
                let x: Vec<f64> = (0..n).map(|i| (w * i as f64 * h).cos()).collect();
                let y = f.filtered(h, &x);
                let warped = (PI * hz * h).tan() * f.cutoff_hz / (PI * f.cutoff_hz * h).tan();
                let want = f.response(jw(warped));
                // The last cycle's projection on e^{jωt} (a whole number of
                // samples at DC; the transient has decayed by e^{−40}).
                let span = if hz == 0.0 {
                    64
                } else {
                    (1.0 / (hz * h)).round() as usize * 8
                };
                let got: c64 = (n - span..n)
                    .map(|i| c64::cis(-w * i as f64 * h) * y[i])
                    .sum::<c64>()
                    * (if hz == 0.0 { 1.0 } else { 2.0 } / span as f64);
                // The projection over a span that is not a whole number of
                // periods leaks O(1/(ω·span·h)) of the conjugate.
                let leak = if hz == 0.0 {
                    0.0
                } else {
                    1.0 / (w * span as f64 * h)
                };
                assert!(
                    (got - want).norm() <= 1e-9 + leak * want.norm(),
                    "n={order} {hz} Hz: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn differentiator_is_k_s_well_below_its_corner() {
        let chain = SensorChain {
            differentiator: Some(Differentiator {
                gain_s: 0.01,
                corner_hz: 20_000.0,
            }),
            anti_alias: None,
        };
        let h = chain.response(jw(10.0));
        let ideal = jw(10.0) * 0.01;
        assert!(
            (h / ideal - 1.0).norm() < 6e-4,
            "10 Hz is 1/2000 of the corner"
        );
        // At the corner, −3 dB and 45° short of the ideal +90°.
        let h = chain.response(jw(20_000.0)) / (jw(20_000.0) * 0.01);
        crate::assert_close!(h.norm(), 0.5f64.sqrt(), abs = 1e-14);
        crate::assert_close!(h.arg(), -PI / 4.0, abs = 1e-14);
    }

    #[test]
    fn rayleigh_ratios_are_alpha1_over_2_omega_plus_alpha2_omega_over_2() {
        let d = RayleighDamping {
            alpha1_per_s: 2.0,
            alpha2_s: 1e-5,
        };
        crate::assert_close!(d.ratio(100.0), (0.01 + 5e-4), abs = 1e-16);
        assert!(
            RayleighDamping {
                alpha1_per_s: -1.0,
                alpha2_s: 0.0
            }
            .validate("damping")
            .unwrap_err()
            .to_string()
            .contains("damping.alpha1_per_s")
        );
    }
}
