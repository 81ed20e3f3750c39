//! Hammer tests as measurements: frequency responses estimated from
//! impact-hammer time records, as pyFRF, MATLAB's `modalfrf` and every
//! modal analyzer do, so that hammer data can feed the damping fit and
//! modal identification like an analyzer's FRF.
//!
//! A measurement point is every hit at one place; each hit is screened
//! ([`screening`]), windowed (the force window of
//! [`crate::dynamics::duhamel::impact`], and optionally an exponential
//! window on both channels), transformed and summed into one set of
//! spectra per response ([`spectra`]), from which `H1`, `H2` or `Hv` and
//! the coherence follow.
//!
//! The exponential window `w(t) = e^{−(t − t₀)/τ}` starts where the force
//! window opens (`t₀`) and multiplies both channels. For a response from
//! rest that makes the estimate exactly `H(jω + 1/τ)`: the window adds
//! `1/τ` to every pole's decay rate, which the record carries
//! ([`FrequencyResponse::exponential_window_s`]) so that identification and
//! the damping fit take it back out (`λ = λ_w + 1/τ`).

pub mod analyzer;
pub mod output;
pub mod screening;
pub mod spectra;

use crate::dynamics::duhamel::impact::{self, ImpactConfig};
use crate::error::{Error, Result};
use crate::formats::hammer::HammerRecord;
use crate::formats::response::{FrequencyResponse, Role};
pub use screening::{HitScreening, Rejection};
use serde::{Deserialize, Serialize};
pub use spectra::Estimator;
use spectra::{CrossSpectra, Transform};

/// The `[frf]` section: how hammer records become FRFs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrfConfig {
    #[serde(default)]
    pub estimator: Estimator,
    /// The exponential window on both channels: a time constant `τ` in
    /// seconds, `"off"`, or `"auto"` (the default): none while every
    /// response dies out within its record, else the window that ends at
    /// 1 % ([`AUTO_WINDOW_END`]) on the shortest record, at every point.
    #[serde(default)]
    pub exponential_window_s: WindowChoice,
    /// A hit's force peak must be this many times its noise deviation.
    #[serde(default = "default_min_peak_to_noise")]
    pub min_peak_to_noise: f64,
    /// Lines above this frequency are not kept, Hz; all up to Nyquist by
    /// default. A hammer's force falls off above a few kHz, and so does
    /// what its FRFs are worth.
    #[serde(default)]
    pub max_hz: Option<f64>,
}

fn default_min_peak_to_noise() -> f64 {
    30.0
}

impl Default for FrfConfig {
    fn default() -> Self {
        FrfConfig {
            estimator: Estimator::default(),
            exponential_window_s: WindowChoice::Auto,
            min_peak_to_noise: default_min_peak_to_noise(),
            max_hz: None,
        }
    }
}

/// What `frf.exponential_window_s` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum WindowChoice {
    /// No window unless a response rings past its record's end.
    #[default]
    Auto,
    Off,
    /// A time constant, s.
    Seconds(f64),
}

impl WindowChoice {
    fn seconds(self) -> Option<f64> {
        match self {
            WindowChoice::Seconds(tau) => Some(tau),
            _ => None,
        }
    }
}

impl Serialize for WindowChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            WindowChoice::Auto => s.serialize_str("auto"),
            WindowChoice::Off => s.serialize_str("off"),
            WindowChoice::Seconds(tau) => s.serialize_f64(*tau),
        }
    }
}

impl<'de> Deserialize<'de> for WindowChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let words = [("auto", WindowChoice::Auto), ("off", WindowChoice::Off)];
        let expected = "a time constant in seconds, \"auto\" or \"off\"";
        crate::error::number_or_word(d, WindowChoice::Seconds, &words, expected)
    }
}

/// Where the automatic window ends: at 1 % (`e^{−T/τ} = 0.01`) at the
/// shortest record's end, the usual end value of modal analyzers'
/// exponential windows.
pub const AUTO_WINDOW_END: f64 = 0.01;

impl FrfConfig {
    pub fn validate(&self) -> Result<()> {
        if let Some(tau) = self.exponential_window_s.seconds()
            && !(tau.is_finite() && tau > 0.0)
        {
            return Err(Error::invalid(
                "frf.exponential_window_s",
                tau,
                "a positive time constant in seconds",
            ));
        }
        if let Some(f) = self.max_hz
            && !(f.is_finite() && f > 0.0)
        {
            return Err(Error::invalid(
                "frf.max_hz",
                f,
                "a positive frequency in Hz",
            ));
        }
        if !(self.min_peak_to_noise.is_finite() && self.min_peak_to_noise >= 1.0) {
            return Err(Error::invalid(
                "frf.min_peak_to_noise",
                self.min_peak_to_noise,
                "a ratio of at least 1",
            ));
        }
        Ok(())
    }
}

/// One response's FRF at one measurement point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HammerFrf {
    /// The estimate as a frequency response like an analyzer's: its
    /// `file` names the point and channel, its `quantity` the units.
    pub response: FrequencyResponse,
    /// How it was estimated from hammer records; none for an FRF an
    /// analyzer measured ([`analyzer`]).
    pub estimator: Option<Estimator>,
    /// `γ²` at every line; empty where the analyzer's file holds none.
    pub coherence: Vec<f64>,
    /// Hits averaged (0 for an analyzer's FRF: its file does not say).
    pub averages: usize,
    pub impact_m: f64,
    pub channel: String,
    /// What the channel measures (and so the FRF's power of `s`).
    pub measures: crate::formats::hammer::Measures,
    /// Where its sensor sits, for a point sensor.
    pub at_m: Option<f64>,
}

/// Every response's FRF at one point, and what screening said of each hit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointFrfs {
    pub point: String,
    pub impact_m: f64,
    /// The hammer's usable band at this point, Hz: up to the first line
    /// where the averaged force spectrum has fallen 20 dB below its peak
    /// (the last line if it never does). Above it the FRFs are the noise's
    /// more than the beam's.
    #[serde(default)]
    pub force_band_hz: f64,
    pub frfs: Vec<HammerFrf>,
    pub hits: Vec<HitScreening>,
}

/// The name of the FRF of `point`'s channel `channel`, which the damping
/// fit's `damping.measurements` knows it by.
pub fn frf_name(point: &str, channel: &str) -> String {
    format!("{point}: {channel}")
}

/// Estimates the FRFs of `point` from its hits (one record each, every
/// record with the same channels, length and sampling).
pub fn estimate(
    point: &str,
    hits: &[HammerRecord],
    cfg: &FrfConfig,
    impact_cfg: &ImpactConfig,
) -> Result<PointFrfs> {
    cfg.validate()?;
    let first = check_alike(point, hits)?;
    let channels = first.responses.len();
    let mut transform = Transform::new(first.force_n.len(), first.interval_s);
    let lines = transform.frequencies().len();
    let mut spectra = vec![CrossSpectra::new(lines); channels];
    let mut screenings = Vec::with_capacity(hits.len());
    let tau = cfg.exponential_window_s.seconds();
    for hit in hits {
        let channels: Vec<(&str, &[f64])> = hit
            .responses
            .iter()
            .map(|s| (s.name.as_str(), s.values.as_slice()))
            .collect();
        let screened = screening::screen(
            &hit.file,
            &hit.force_n,
            &channels,
            hit.interval_s,
            impact_cfg,
            cfg.min_peak_to_noise,
        );
        let mut screening = screened.screening;
        if let (true, Some(found)) = (screening.accepted, screened.impact) {
            let (start, _) =
                impact::force_window_span(&found, impact_cfg, hit.interval_s, hit.force_n.len());
            let window = exponential(hit.force_n.len(), start, hit.interval_s, tau);
            screening.window_span_s = (hit.force_n.len() - start) as f64 * hit.interval_s;
            let force = impact::force_window(&hit.force_n, &found, impact_cfg, hit.interval_s);
            let force = transform.spectrum(&windowed(&force, &window));
            for (c, signal) in hit.responses.iter().enumerate() {
                let response = windowed(&signal.values, &window);
                if !screening::decayed(&response[start..]) {
                    screening.undecayed.push(signal.name.clone());
                }
                let response = transform.spectrum(&response);
                spectra[c].add(&transform, &force, &response);
            }
        }
        screenings.push(screening);
    }
    let accepted = screenings.iter().filter(|s| s.accepted).count();
    if accepted == 0 {
        return Err(no_hit_accepted(point, &screenings));
    }
    let mut freq_hz = transform.frequencies();
    let kept = cfg
        .max_hz
        .map_or(freq_hz.len(), |f| freq_hz.partition_point(|&x| x <= f));
    if kept < 2 {
        return Err(Error::invalid(
            "frf.max_hz",
            cfg.max_hz.unwrap_or(0.0),
            format!(
                "a frequency above the first line, {} Hz",
                freq_hz.get(1).copied().unwrap_or(0.0)
            ),
        ));
    }
    freq_hz.truncate(kept);
    for g in &mut spectra {
        g.truncate(kept);
    }
    let force_band_hz = force_band(&freq_hz, &spectra[0].gff);
    let frfs = first
        .responses
        .iter()
        .zip(&spectra)
        .map(|(signal, g)| HammerFrf {
            response: FrequencyResponse {
                quantity: Some(format!("{} / N", signal.unit)),
                exponential_window_s: tau,
                ..FrequencyResponse::complex(
                    &frf_name(point, &signal.name),
                    Role::OpenLoop,
                    None,
                    freq_hz.clone(),
                    &g.estimate(cfg.estimator),
                )
            },
            estimator: Some(cfg.estimator),
            coherence: g.coherence(),
            averages: g.averages,
            impact_m: first.impact_m,
            channel: signal.name.clone(),
            measures: signal.measures,
            at_m: signal.at_m,
        })
        .collect();
    Ok(PointFrfs {
        point: point.to_owned(),
        impact_m: first.impact_m,
        force_band_hz,
        frfs,
        hits: screenings,
    })
}

/// Every point's FRFs, with `frf.exponential_window_s` resolved across
/// the points: `"auto"` estimates without a window and, if any accepted
/// response rings past its record's end, again with the window ending at
/// [`AUTO_WINDOW_END`] on the shortest span from a force window's start to
/// its record's end. One `τ` for every point, since the identification
/// takes one `1/τ` out of poles common to all of them. Returns the
/// estimates and the `τ` the automatic choice applied, if it did.
pub fn estimate_points(
    points: &[(String, Vec<HammerRecord>)],
    cfg: &FrfConfig,
    impact_cfg: &ImpactConfig,
) -> Result<(Vec<PointFrfs>, Option<f64>)> {
    let each = |cfg: &FrfConfig| {
        points
            .iter()
            .map(|(name, hits)| estimate(name, hits, cfg, impact_cfg))
            .collect::<Result<Vec<_>>>()
    };
    let plain = each(cfg)?;
    if cfg.exponential_window_s != WindowChoice::Auto {
        return Ok((plain, None));
    }
    let accepted = || plain.iter().flat_map(|p| &p.hits).filter(|h| h.accepted);
    if accepted().all(|h| h.undecayed.is_empty()) {
        return Ok((plain, None));
    }
    let span = accepted()
        .map(|h| h.window_span_s)
        .fold(f64::INFINITY, f64::min);
    let tau = span / (1.0 / AUTO_WINDOW_END).ln();
    let windowed = FrfConfig {
        exponential_window_s: WindowChoice::Seconds(tau),
        ..cfg.clone()
    };
    Ok((each(&windowed)?, Some(tau)))
}

/// How far the force excites: up to the first line (after DC) where the
/// force's auto-spectrum `gff` is 20 dB below its peak, or the last line.
/// Impact-testing practice: a tip is chosen so that its spectrum falls no
/// more than 10–20 dB over the band of interest.
pub fn force_band(freq_hz: &[f64], gff: &[f64]) -> f64 {
    let peak = gff.iter().copied().fold(0.0, f64::max);
    let end = (1..gff.len()).find(|&k| gff[k] < 0.01 * peak);
    let last = freq_hz.len().saturating_sub(1);
    end.map_or(freq_hz.get(last).copied().unwrap_or(0.0), |k| freq_hz[k])
}

/// The first hit, once every hit is known to share its channels, length
/// and sampling interval (their spectra must share lines to be summed).
fn check_alike<'a>(point: &str, hits: &'a [HammerRecord]) -> Result<&'a HammerRecord> {
    let Some(first) = hits.first() else {
        return Err(Error::data(
            point,
            "the measurement point",
            "no hits",
            "at least one hammer record",
        ));
    };
    for hit in &hits[1..] {
        let names = |h: &HammerRecord| {
            h.responses
                .iter()
                .map(|s| s.name.clone())
                .collect::<Vec<_>>()
        };
        let same_interval = (hit.interval_s - first.interval_s).abs() <= 1e-9 * first.interval_s;
        if hit.force_n.len() != first.force_n.len() || !same_interval || names(hit) != names(first)
        {
            return Err(Error::data(
                &hit.file,
                format!("hit of point {point:?}"),
                format!(
                    "{} samples every {:e} s with channels {:?}",
                    hit.force_n.len(),
                    hit.interval_s,
                    names(hit)
                ),
                format!(
                    "the first hit's {} samples every {:e} s with channels {:?} ({})",
                    first.force_n.len(),
                    first.interval_s,
                    names(first),
                    first.file
                ),
            ));
        }
    }
    if first.responses.is_empty() {
        return Err(Error::data(
            &first.file,
            format!("hit of point {point:?}"),
            "a force and no response",
            "at least one response channel recorded with the force",
        ));
    }
    Ok(first)
}

fn no_hit_accepted(point: &str, screenings: &[HitScreening]) -> Error {
    let reasons: Vec<String> = screenings
        .iter()
        .map(|s| {
            let why: Vec<String> = s.rejections.iter().map(|r| r.to_string()).collect();
            format!("{}: {}", s.record, why.join("; "))
        })
        .collect();
    Error::data(
        point,
        "the measurement point",
        format!("every hit rejected ({})", reasons.join(" | ")),
        "at least one clean hit to estimate an FRF from",
    )
}

/// `e^{−(t − t₀)/τ}` from sample `start` on, 1 before it (and 1
/// throughout without a window).
fn exponential(samples: usize, start: usize, interval_s: f64, tau: Option<f64>) -> Vec<f64> {
    match tau {
        None => vec![1.0; samples],
        Some(tau) => (0..samples)
            .map(|k| (-(k.saturating_sub(start) as f64) * interval_s / tau).exp())
            .collect(),
    }
}

fn windowed(values: &[f64], window: &[f64]) -> Vec<f64> {
    values.iter().zip(window).map(|(v, w)| v * w).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::duhamel::superposed_response;
    use crate::dynamics::{Mode, jw};
    use crate::formats::hammer::{Measures, Signal};
    use faer::c64;
    use std::f64::consts::PI;

    const RATE_HZ: f64 = 25_600.0;

    fn modes() -> (Vec<Mode>, Vec<f64>) {
        let mode = |hz: f64, zeta: f64| Mode {
            omega: 2.0 * PI * hz,
            zeta,
        };
        (
            vec![mode(40.0, 0.02), mode(250.0, 0.01), mode(700.0, 0.01)],
            vec![1e-1, -6e-2, 4e-2],
        )
    }

    /// `Σ wᵢ/(s² + 2ζᵢωᵢs + ωᵢ²)` at `s`, times the `sinc²(πfΔt)` by
    /// which a sampled force's spectrum differs from that of the
    /// straight-line force the simulation integrates exactly.
    fn exact(f_hz: f64, s: c64) -> c64 {
        let (modes, w) = modes();
        let x = PI * f_hz / RATE_HZ;
        let sinc2 = if x == 0.0 { 1.0 } else { (x.sin() / x).powi(2) };
        modes
            .iter()
            .zip(&w)
            .map(|(m, w)| m.receptance(s) * *w)
            .sum::<c64>()
            * sinc2
    }

    /// A 1 s hit: a 1 ms half-sine of `peak` N at 50 ms (and a second
    /// pulse where asked), the displacement it causes, and noise of
    /// `force_noise` N and `response_noise` m.
    fn hit(
        name: &str,
        peak: f64,
        second: Option<f64>,
        noise: (f64, f64),
        seed: u64,
    ) -> HammerRecord {
        let dt = 1.0 / RATE_HZ;
        let n = RATE_HZ as usize;
        let pulse = |k: usize, start: f64, p: f64| {
            let u = (k as f64 * dt - start) / 1e-3;
            if (0.0..=1.0).contains(&u) {
                p * (PI * u).sin()
            } else {
                0.0
            }
        };
        let force: Vec<f64> = (0..n)
            .map(|k| pulse(k, 0.05, peak) + second.map_or(0.0, |p| pulse(k, 0.055, p)))
            .collect();
        let (modes, w) = modes();
        let (x, _) = superposed_response(&modes, &w, dt, &force);
        let mut next = crate::testing::uniform(seed);
        let mut gauss = move || {
            let (u1, u2) = (0.5 - next(), 0.5 - next());
            (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
        };
        HammerRecord {
            file: name.to_owned(),
            impact_m: 0.3,
            start_s: 0.0,
            interval_s: dt,
            time_s: (0..n).map(|k| k as f64 * dt).collect(),
            force_n: force.iter().map(|f| f + noise.0 * gauss()).collect(),
            responses: vec![Signal {
                name: "tip".into(),
                unit: "m".into(),
                measures: Measures::TipDisplacement,
                at_m: None,
                values: x.iter().map(|x| x + noise.1 * gauss()).collect(),
            }],
        }
    }

    #[test]
    fn the_force_band_ends_20_db_below_the_peak() {
        // gff = 1/(1 + (f/100)⁴) on 1 Hz lines falls below 1 % of its peak
        // past f = 100·99^¼ = 315.4 Hz: the band ends at the 316 Hz line.
        let f: Vec<f64> = (0..2000).map(f64::from).collect();
        let gff: Vec<f64> = f
            .iter()
            .map(|x| 1.0 / (1.0 + (x / 100.0).powi(4)))
            .collect();
        assert_eq!(force_band(&f, &gff), 316.0);
        // A spectrum that never falls that far: every line.
        assert_eq!(force_band(&f, &vec![2.0; f.len()]), 1999.0);
        assert_eq!(force_band(&[], &[]), 0.0);
    }

    fn windowed_cfg() -> FrfConfig {
        FrfConfig {
            exponential_window_s: WindowChoice::Seconds(0.2),
            ..FrfConfig::default()
        }
    }

    #[test]
    fn the_automatic_window_applies_only_when_a_record_rings_and_then_everywhere() {
        let full = hit("full", 100.0, None, (0.0, 0.0), 1);
        let mut short = full.clone();
        let cut = full.time_s.len() * 3 / 10;
        short.time_s.truncate(cut);
        short.force_n.truncate(cut);
        short.responses[0].values.truncate(cut);
        let impact = ImpactConfig::default();
        let auto = FrfConfig::default();
        // Every record dies out: no window.
        let decaying = [("a".to_string(), vec![full.clone()])];
        let (plain, tau) = estimate_points(&decaying, &auto, &impact).unwrap();
        assert_eq!(tau, None);
        assert_eq!(plain[0].frfs[0].response.exponential_window_s, None);
        // One rings at its end: one window, ending at 1 % on the shortest.
        let points = [
            ("a".to_string(), vec![full]),
            ("b".to_string(), vec![short]),
        ];
        let (out, tau) = estimate_points(&points, &auto, &impact).unwrap();
        let span = out[1].hits[0].window_span_s;
        assert!(span > 0.2 && span < 0.3, "{span}");
        let tau = tau.expect("a window for a ringing record");
        crate::assert_close!((-span / tau).exp(), AUTO_WINDOW_END, rel = 1e-12);
        for p in &out {
            assert_eq!(p.frfs[0].response.exponential_window_s, Some(tau));
            assert!(p.hits[0].undecayed.is_empty(), "{}", p.point);
        }
        // Switched off, the ringing is only reported.
        let off = FrfConfig {
            exponential_window_s: WindowChoice::Off,
            ..FrfConfig::default()
        };
        let (out, tau) = estimate_points(&points, &off, &impact).unwrap();
        assert_eq!(tau, None);
        assert_eq!(out[1].hits[0].undecayed, ["tip"]);
    }

    #[test]
    fn the_window_key_takes_seconds_auto_or_off_and_names_anything_else() {
        let parse = |v: &str| toml::from_str::<FrfConfig>(&format!("exponential_window_s = {v}"));
        assert_eq!(
            parse("0.25").unwrap().exponential_window_s,
            WindowChoice::Seconds(0.25)
        );
        assert_eq!(
            parse("1").unwrap().exponential_window_s,
            WindowChoice::Seconds(1.0)
        );
        assert_eq!(
            parse("\"off\"").unwrap().exponential_window_s,
            WindowChoice::Off
        );
        assert_eq!(
            parse("\"auto\"").unwrap().exponential_window_s,
            WindowChoice::Auto
        );
        let e = parse("\"on\"").unwrap_err().to_string();
        assert!(e.contains("\"auto\" or \"off\""), "{e}");
    }

    #[test]
    fn a_clean_hit_gives_the_exact_frf_at_the_windowed_frequency() {
        // With the exponential window on both channels the estimate is
        // H(jω + 1/τ). What is left is the record's end: the slowest
        // mode, decaying at ζω + 1/τ = 15/s, is cut at e^{−15·0.95}
        // ≈ 6e-7 of its start, which near the antiresonances (|H| a
        // thousandth of its peak) is 1e-4 of |H| at most.
        let record = hit("clean", 100.0, None, (0.0, 0.0), 1);
        let cfg = FrfConfig {
            exponential_window_s: WindowChoice::Seconds(0.1),
            ..FrfConfig::default()
        };
        let out = estimate("p1", &[record], &cfg, &ImpactConfig::default()).unwrap();
        let frf = &out.frfs[0];
        let crate::formats::response::ResponseValues::Complex { re, im } = &frf.response.values
        else {
            panic!("a hammer FRF is complex");
        };
        for (k, &f) in frf.response.freq_hz.iter().enumerate().take(1001).skip(1) {
            let want = exact(f, jw(f) + 1.0 / 0.1);
            let got = c64::new(re[k], im[k]);
            crate::assert_close!((got - want).norm(), 0.0, abs = 1e-4 * want.norm(), "{f} Hz");
        }
        assert_eq!(frf.response.quantity.as_deref(), Some("m / N"));
        assert_eq!(frf.response.exponential_window_s, Some(0.1));
        assert!(out.hits[0].accepted && out.hits[0].undecayed.is_empty());
    }

    #[test]
    fn h1_from_noisy_hits_is_within_its_coherence_predicted_error() {
        // Five clean hits, a double hit and a clipped one: screening keeps
        // the five, and H1 is as close to the truth as its coherence says.
        let noise = (2e-3, 2e-8);
        let mut hits: Vec<HammerRecord> = (0..5)
            .map(|i| {
                hit(
                    &format!("hit{i}"),
                    80.0 + 10.0 * i as f64,
                    None,
                    noise,
                    10 + i,
                )
            })
            .collect();
        hits.push(hit("double", 90.0, Some(40.0), noise, 20));
        let mut clipped = hit("clipped", 90.0, None, noise, 21);
        let rail = 0.6
            * clipped.responses[0]
                .values
                .iter()
                .fold(0.0f64, |m, v| m.max(*v));
        clipped.responses[0]
            .values
            .iter_mut()
            .for_each(|v| *v = v.min(rail));
        hits.push(clipped);
        let out = estimate("p1", &hits, &windowed_cfg(), &ImpactConfig::default()).unwrap();
        let verdict: Vec<bool> = out.hits.iter().map(|h| h.accepted).collect();
        assert_eq!(verdict, [true, true, true, true, true, false, false]);
        assert!(matches!(
            out.hits[5].rejections[..],
            [Rejection::DoubleHit { .. }]
        ));
        assert!(matches!(
            out.hits[6].rejections[..],
            [Rejection::ResponseOverload { .. }]
        ));
        let frf = &out.frfs[0];
        assert_eq!(frf.averages, 5);
        let crate::formats::response::ResponseValues::Complex { re, im } = &frf.response.values
        else {
            panic!("a hammer FRF is complex");
        };
        // The 95 % confidence circle from each line's estimated coherence
        // must hold the truth at about 95 % of the lines: not far fewer
        // (the error would be larger than predicted) nor nearly all (the
        // prediction would be loose).
        let (mut inside, mut lines) = (0, 0);
        for (k, &f) in frf.response.freq_hz.iter().enumerate().take(1001).skip(1) {
            let want = exact(f, jw(f) + 1.0 / 0.2);
            let got = c64::new(re[k], im[k]);
            let radius = spectra::confidence_radius(frf.coherence[k], frf.averages, 0.05);
            inside += usize::from((got - want).norm() <= radius * got.norm());
            lines += 1;
        }
        let share = inside as f64 / lines as f64;
        assert!((0.92..=0.98).contains(&share), "{share}");
        // The noise is large enough to matter: the test is not vacuous.
        assert!(frf.coherence[1..1001].iter().filter(|&&c| c < 0.99).count() > 100);
    }

    #[test]
    fn a_point_whose_every_hit_is_rejected_says_why_for_each() {
        let quiet = hit("quiet", 0.0, None, (1e-2, 1e-9), 3);
        let double = hit("double", 90.0, Some(40.0), (1e-3, 1e-9), 4);
        let e = estimate(
            "p7",
            &[quiet, double],
            &FrfConfig::default(),
            &ImpactConfig::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("p7") && e.contains("quiet: no impact"), "{e}");
        assert!(e.contains("double: double hit"), "{e}");
    }

    #[test]
    fn hits_that_cannot_share_spectra_are_refused_by_name() {
        let a = hit("a", 90.0, None, (1e-3, 1e-9), 5);
        let mut b = hit("b", 90.0, None, (1e-3, 1e-9), 6);
        b.force_n.pop();
        b.responses[0].values.pop();
        let e = estimate(
            "p2",
            &[a, b],
            &FrfConfig::default(),
            &ImpactConfig::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("b") && e.contains("25599 samples"), "{e}");
        assert!(estimate("p3", &[], &FrfConfig::default(), &ImpactConfig::default()).is_err());
        let bad = FrfConfig {
            exponential_window_s: WindowChoice::Seconds(-1.0),
            ..FrfConfig::default()
        };
        let a = hit("a", 90.0, None, (1e-3, 1e-9), 5);
        let e = estimate("p2", &[a], &bad, &ImpactConfig::default()).unwrap_err();
        assert!(e.to_string().contains("frf.exponential_window_s"));
    }
}
