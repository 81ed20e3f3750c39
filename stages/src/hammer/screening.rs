//! Screening of each hit before it enters an average: a double hit, a
//! clipped channel or a force too weak above the noise makes a hit's
//! spectra wrong in ways averaging cannot repair, so such a hit is
//! rejected with its reason and never summed.
//!
//! Detection is the Duhamel stage's ([`crate::dynamics::duhamel::impact`]):
//! the same pulse, second hits and rails, from the same thresholds.

use crate::dynamics::duhamel::impact::{self, Impact, ImpactConfig};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Why a hit was left out of the average.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Rejection {
    /// No pulse clears the noise (what [`impact::find_impact`] said).
    NoImpact { detail: String },
    /// The pulse clears the detection threshold but not the ratio of peak
    /// to noise the FRF needs.
    WeakForce { peak_to_noise: f64, required: f64 },
    /// The hammer bounced: a second pulse at `after_s` from the first.
    DoubleHit { after_s: f64, peak_n: f64 },
    /// The force sits on its converter's rail at the peak.
    ForceOverload,
    /// A response channel sits on its rail.
    ResponseOverload { channel: String },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::NoImpact { detail } => write!(f, "no impact: {detail}"),
            Rejection::WeakForce {
                peak_to_noise,
                required,
            } => write!(
                f,
                "weak force: peak {peak_to_noise:.1} × the noise, {required} × needed"
            ),
            Rejection::DoubleHit { after_s, peak_n } => write!(
                f,
                "double hit: a second pulse of {peak_n:.3} N {:.2} ms after the first",
                after_s * 1e3
            ),
            Rejection::ForceOverload => write!(f, "force overload: clipped at its peak"),
            Rejection::ResponseOverload { channel } => {
                write!(f, "response overload: {channel:?} clipped")
            }
        }
    }
}

/// What screening found in one hit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct HitScreening {
    /// The record, as its reader names it (a file, or a file's segment).
    pub record: String,
    pub accepted: bool,
    /// Every reason that applies; empty when accepted.
    pub rejections: Vec<Rejection>,
    /// The pulse's peak with its sign (negative for a hammer whose pulses
    /// go negative) and the force's noise, N (0 without an impact).
    pub peak_n: f64,
    pub noise_n: f64,
    /// Response channels whose windowed record has not decayed by its end
    /// (leakage): accepted, but the FRF is smeared near resonances.
    pub undecayed: Vec<String>,
    /// From the force window's start to the record's end, s (0 for a
    /// rejected hit): the span an exponential window acts over.
    #[serde(default)]
    pub window_span_s: f64,
}

/// A hit's screening and, when it has one, its impact.
pub struct Screened {
    pub screening: HitScreening,
    pub impact: Option<Impact>,
}

/// Screens one hit: `force` and the named `responses`, every `interval_s`.
pub fn screen(
    record: &str,
    force: &[f64],
    responses: &[(&str, &[f64])],
    interval_s: f64,
    impact_cfg: &ImpactConfig,
    min_peak_to_noise: f64,
) -> Screened {
    let mut rejections = Vec::new();
    let found = impact::find_impact(record, force, impact_cfg);
    let (peak_n, noise_n) = found
        .as_ref()
        .map_or((0.0, 0.0), |i| (i.signed_peak_n(), i.noise_n));
    match &found {
        Err(e) => rejections.push(Rejection::NoImpact {
            detail: e.to_string(),
        }),
        Ok(i) => {
            let ratio = i.peak_n / i.noise_n;
            if ratio < min_peak_to_noise {
                rejections.push(Rejection::WeakForce {
                    peak_to_noise: ratio,
                    required: min_peak_to_noise,
                });
            }
            if let Some(&(at, peak)) = i.second_hits.first() {
                rejections.push(Rejection::DoubleHit {
                    after_s: (at - i.onset) as f64 * interval_s,
                    peak_n: peak,
                });
            }
            if i.overloaded {
                rejections.push(Rejection::ForceOverload);
            }
        }
    }
    for (name, values) in responses {
        if clipped(values, impact_cfg.clip_run) {
            rejections.push(Rejection::ResponseOverload {
                channel: (*name).to_owned(),
            });
        }
    }
    Screened {
        screening: HitScreening {
            record: record.to_owned(),
            accepted: rejections.is_empty(),
            rejections,
            peak_n,
            noise_n,
            undecayed: Vec::new(),
            window_span_s: 0.0,
        },
        impact: found.ok(),
    }
}

/// Whether a response sits on a rail: a run of `run` equal samples at its
/// extreme that the signal stepped onto by more than 4 of its quanta (its
/// smallest nonzero step). The step tells clipping from a slow peak held
/// by quantisation: a 5 Hz mode sampled at 25.6 kHz repeats its top code
/// for dozens of samples, but arrives there by one code, while a clipped
/// signal runs into its rail with its full slope.
pub fn clipped(values: &[f64], run: usize) -> bool {
    let rails = impact::rail_samples(values, run);
    let quantum = values
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    (1..values.len())
        .any(|k| rails[k] && !rails[k - 1] && (values[k] - values[k - 1]).abs() > 4.0 * quantum)
}

/// Whether a windowed record has decayed: the RMS of its last 5 % below
/// 1 % of its largest magnitude.
pub fn decayed(values: &[f64]) -> bool {
    let tail = &values[values.len() - (values.len() / 20).max(1).min(values.len())..];
    let peak = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let rms = (tail.iter().map(|v| v * v).sum::<f64>() / tail.len().max(1) as f64).sqrt();
    rms <= 0.01 * peak
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_is_a_jump_onto_a_rail_not_a_slow_quantised_peak() {
        // A slow sine quantised to 1e-4 holds its top code for many
        // samples; the same sine clipped at 0.8 jumps onto its rail.
        let slow: Vec<f64> = (0..5000)
            .map(|k| ((k as f64 * 2e-4 * std::f64::consts::PI).sin() * 1e4).round() / 1e4)
            .collect();
        assert!(!clipped(&slow, 3));
        let fast: Vec<f64> = (0..500)
            .map(|k| (k as f64 * 0.3).sin().clamp(-0.8, 0.8))
            .collect();
        assert!(clipped(&fast, 3));
        // Clipped when oversampled, too: a 40 Hz ring at 25.6 kHz, held
        // at 0.6 of its peak, steps onto the rail by 1 % of its amplitude.
        let ring: Vec<f64> = (0..5000)
            .map(|k| {
                ((k as f64 * 2.0 * std::f64::consts::PI * 40.0 / 25_600.0).sin() * 1e4).round()
                    / 1e4
            })
            .map(|v: f64| v.min(0.6))
            .collect();
        assert!(clipped(&ring, 3));
    }

    #[test]
    fn decay_is_judged_on_the_records_tail() {
        let ringing: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.3).sin()).collect();
        assert!(!decayed(&ringing));
        let dying: Vec<f64> = (0..1000)
            .map(|k| (k as f64 * 0.3).sin() * (-(k as f64) / 80.0).exp())
            .collect();
        assert!(decayed(&dying));
        assert!(decayed(&[0.0]));
    }

    #[test]
    fn every_reason_is_reported_with_its_numbers() {
        let r = Rejection::DoubleHit {
            after_s: 2.5e-3,
            peak_n: 12.0,
        };
        assert_eq!(
            r.to_string(),
            "double hit: a second pulse of 12.000 N 2.50 ms after the first"
        );
        let w = Rejection::WeakForce {
            peak_to_noise: 7.31,
            required: 30.0,
        };
        assert_eq!(
            w.to_string(),
            "weak force: peak 7.3 × the noise, 30 × needed"
        );
    }
}
