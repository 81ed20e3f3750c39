//! Impact handling the paper lacked: where a hammer record's pulse starts
//! and ends, whether the hammer bounced (a second hit) or the channel
//! clipped, and a force window that keeps only the pulse.
//!
//! The paper's Figure 5-3 shows response before the impact: its hammer
//! noise was simulated as force. Thresholds come from a robust estimate of
//! the record's noise (the median absolute deviation, which the few pulse
//! samples cannot move), so they hold for any hammer and amplifier.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// How an impact is found in a force record.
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

impl ImpactConfig {
    /// Checks every fraction, count and span against its range.
    pub fn validate(&self) -> Result<()> {
        let cfg = self;
        for (key, v, ok, expected) in [
            (
                "duhamel.impact.onset_fraction",
                cfg.onset_fraction,
                cfg.onset_fraction > 0.0 && cfg.onset_fraction < 1.0,
                "a fraction of the peak between 0 and 1",
            ),
            (
                "duhamel.impact.noise_sigmas",
                cfg.noise_sigmas,
                cfg.noise_sigmas > 0.0,
                "a positive number of noise deviations",
            ),
            (
                "duhamel.impact.second_hit_fraction",
                cfg.second_hit_fraction,
                cfg.second_hit_fraction > 0.0 && cfg.second_hit_fraction < 1.0,
                "a fraction of the peak between 0 and 1",
            ),
            (
                "duhamel.impact.window_pre_s",
                cfg.window_pre_s,
                (0.0..=10.0).contains(&cfg.window_pre_s),
                "a span from 0 to 10 s",
            ),
            (
                "duhamel.impact.window_post_s",
                cfg.window_post_s,
                (0.0..=10.0).contains(&cfg.window_post_s),
                "a span from 0 to 10 s",
            ),
        ] {
            if !(ok && v.is_finite()) {
                return Err(Error::invalid(key, v, expected));
            }
        }
        if self.clip_run < 2 {
            return Err(Error::invalid(
                "duhamel.impact.clip_run",
                self.clip_run,
                "at least 2 equal samples",
            ));
        }
        Ok(())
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
    /// The last sample of the last pulse, second hits included.
    pub hits_end: usize,
    /// Whether the peak sits on a run of equal samples: a clipped channel.
    pub overloaded: bool,
    /// The pulses go negative (a hammer wired or calibrated with the
    /// other sign): the fields above are then of the negated record, so
    /// that `peak_n` is the pulse's size; the record itself is unchanged.
    #[serde(default)]
    pub negative: bool,
}

impl Impact {
    /// The pulse's peak with its sign, N.
    pub fn signed_peak_n(&self) -> f64 {
        if self.negative {
            -self.peak_n
        } else {
            self.peak_n
        }
    }
}

/// Finds the main impact in a force record; `file` names it in errors.
pub fn find_impact(file: &str, force: &[f64], cfg: &ImpactConfig) -> Result<Impact> {
    cfg.validate()?;
    // The element a sort would put at len/2, by selection: O(n), where
    // sorting a 1 s record at 25.6 kHz twice a hit was most of the FRF
    // stage's time.
    let median = |mut v: Vec<f64>| {
        if v.is_empty() {
            return 0.0;
        }
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let centre = median(force.to_vec());
    let noise_n = 1.4826 * median(force.iter().map(|f| (f - centre).abs()).collect());
    // Pulses of either sign: the one that departs furthest from the
    // record's centre sets it. A negative record is searched negated, so
    // that its pulses are not read as the noise between two maxima.
    let (lo, hi) = force
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let negative = centre - lo > hi - centre;
    let negated: Vec<f64>;
    let force = if negative {
        negated = force.iter().map(|f| -f).collect();
        negated.as_slice()
    } else {
        force
    };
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
    let mut hits_end = end;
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
                hits_end = k - 1;
            }
        }
        k += 1;
    }
    Ok(Impact {
        onset,
        end,
        peak_index,
        peak_n,
        noise_n,
        threshold_n,
        second_hits,
        hits_end,
        overloaded: rail_samples(force, cfg.clip_run)[peak_index],
        negative,
    })
}

/// Which samples of a channel sit on its rails: runs of at least `run`
/// (≥ 2) equal samples at the channel's largest or smallest value, which
/// is what an overloaded converter records. A clean signal reaches its
/// extremes once.
pub fn rail_samples(values: &[f64], run: usize) -> Vec<bool> {
    let run = run.max(2);
    let mut out = vec![false; values.len()];
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let mut k = 0;
    while k < values.len() {
        let v = values[k];
        let mut j = k;
        while j < values.len() && values[j] == v {
            j += 1;
        }
        if (v == lo || v == hi) && j - k >= run {
            out[k..j].iter_mut().for_each(|o| *o = true);
        }
        k = j;
    }
    out
}

/// The first and last sample the force window keeps, in a record of
/// `samples` samples.
pub fn force_window_span(
    impact: &Impact,
    cfg: &ImpactConfig,
    interval_s: f64,
    samples: usize,
) -> (usize, usize) {
    // At least as long as asked: rounded, 0.2 ms at 2048 Hz would be no
    // sample at all, and the window would cut the first rising sample of
    // a pulse that a sampled (and anti-alias filtered) record starts
    // below the onset threshold. The 1e-9 keeps an exact multiple exact.
    let samples_in = |t: f64| (t / interval_s - 1e-9).ceil().max(0.0) as usize;
    let (pre, post) = (samples_in(cfg.window_pre_s), samples_in(cfg.window_post_s));
    (
        impact.onset.saturating_sub(pre),
        (impact.hits_end + post).min(samples.saturating_sub(1)),
    )
}

/// The force window of an impact test: the record with everything outside
/// `[onset − pre, hits_end + post]` set to zero, so hammer noise before the
/// impact and after the pulses is not simulated as force. A second hit is
/// force the beam felt, so the window keeps it (and the record is flagged).
pub fn force_window(
    force: &[f64],
    impact: &Impact,
    cfg: &ImpactConfig,
    interval_s: f64,
) -> Vec<f64> {
    let (a, b) = force_window_span(impact, cfg, interval_s, force.len());
    force
        .iter()
        .enumerate()
        .map(|(k, &f)| if (a..=b).contains(&k) { f } else { 0.0 })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 ms half-sine of `peak` N starting at sample 500 of 5000 at
    /// 25.6 kHz, on noise of 0.05 N, with an optional second hit.
    fn record(peak: f64, second: Option<(usize, f64)>) -> Vec<f64> {
        let dt = 1.0 / 25_600.0;
        let mut next = crate::testing::uniform(11);
        // On (0, 1], so that the logarithm below is finite.
        let mut uniform = move || 0.5 - next();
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
        crate::assert_close!(i.noise_n, 0.05, abs = 0.01, "{}", i.noise_n);
        assert!(i.second_hits.is_empty() && !i.overloaded);
        let i = find_impact("h.csv", &record(120.0, Some((640, 30.0))), &cfg).unwrap();
        assert_eq!(i.second_hits.len(), 1, "{i:?}");
        assert!((640..=642).contains(&i.second_hits[0].0), "{i:?}");
        crate::assert_close!(i.second_hits[0].1, 30.0, abs = 0.5);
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
    fn negative_pulses_are_one_impact_not_a_double_hit() {
        // A record whose hammer channel has the other sign: the same pulse
        // and bounce found as on the positive record, the sign stated.
        let cfg = ImpactConfig::default();
        for second in [None, Some((640, 30.0))] {
            let up = record(120.0, second);
            let down: Vec<f64> = up.iter().map(|f| -f).collect();
            let (p, n) = (
                find_impact("h.csv", &up, &cfg).unwrap(),
                find_impact("h.csv", &down, &cfg).unwrap(),
            );
            assert!(!p.negative && n.negative, "{n:?}");
            assert_eq!(
                (n.onset, n.end, n.peak_index, &n.second_hits),
                (p.onset, p.end, p.peak_index, &p.second_hits)
            );
            assert_eq!(n.signed_peak_n(), -p.peak_n);
        }
    }

    #[test]
    fn rails_are_runs_at_the_extremes() {
        let v = [0.0, 3.0, 3.0, 3.0, 1.0, -2.0, -2.0, 1.0, 1.0, 1.0, 0.5];
        let r = rail_samples(&v, 3);
        assert_eq!(
            r,
            [
                false, true, true, true, false, false, false, false, false, false, false
            ]
        );
        assert_eq!(rail_samples(&v, 2)[5..7], [true, true]);
        assert!(!rail_samples(&[1.0, 2.0, 3.0], 3).iter().any(|&b| b));
    }

    #[test]
    fn a_window_margin_shorter_than_a_sample_still_keeps_a_sample() {
        // At 2048 Hz the default 0.2 ms before the onset is 0.41 samples:
        // rounded it was none, and the window cut a pulse's first rising
        // sample below the onset threshold. An exact multiple stays exact.
        let i = Impact {
            onset: 100,
            hits_end: 104,
            ..find_impact("h.csv", &record(120.0, None), &ImpactConfig::default()).unwrap()
        };
        let cfg = ImpactConfig::default();
        assert_eq!(force_window_span(&i, &cfg, 1.0 / 2048.0, 4096), (99, 106));
        let exact = ImpactConfig {
            window_pre_s: 2e-3,
            window_post_s: 1e-3,
            ..cfg
        };
        assert_eq!(force_window_span(&i, &exact, 1e-3, 4096), (98, 105));
    }

    #[test]
    fn the_force_window_keeps_the_pulse_and_zeroes_the_noise() {
        let cfg = ImpactConfig::default();
        let f = record(120.0, Some((640, 30.0)));
        let i = find_impact("h.csv", &f, &cfg).unwrap();
        let dt = 1.0 / 25_600.0;
        let w = force_window(&f, &i, &cfg, dt);
        // At least the spans asked, in whole samples: 0.2 ms and 0.5 ms at
        // 25.6 kHz are 5.12 and 12.8 samples, so 6 and 13.
        let (from, to) = force_window_span(&i, &cfg, dt, f.len());
        assert_eq!((i.onset - from, to - i.hits_end), (6, 13));
        assert!(w[..from].iter().all(|&v| v == 0.0));
        assert!(w[to + 1..].iter().all(|&v| v == 0.0));
        assert_eq!(&w[from..=to], &f[from..=to]);
        assert_eq!(&w[i.onset..=i.hits_end], &f[i.onset..=i.hits_end]);
        // The impulse the window keeps is the two pulses', 2·peak·T/π each,
        // to the noise it still holds.
        let area: f64 = w.iter().sum::<f64>() * dt;
        crate::assert_close!(
            area,
            2.0 * (120.0 + 30.0) * 1e-3 / std::f64::consts::PI,
            abs = 2e-4,
            "{area}"
        );
        // Without a second hit, the window closes after the first pulse.
        let single = record(120.0, None);
        let i = find_impact("h.csv", &single, &cfg).unwrap();
        assert_eq!(i.hits_end, i.end);
    }
}
