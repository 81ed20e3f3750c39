//! Modal tests measured by an analyzer: FRFs read from the analyzer's own
//! files (UFF 58, SDF, MAT, CSV) as the points of a roving-hammer or
//! roving-sensor test, made the same [`PointFrfs`] the hammer records
//! give, so that modal identification, the correlation with the model and
//! the damping fit take either.
//!
//! A `[[analyzer_point]]` entry is one FRF: where the force was applied
//! (`excitation_m`), where the response was measured (`response_m`), what
//! it measures and which trace of which file holds it. Entries sharing a
//! `name` are one point's channels (a polyreference set). In a roving
//! hammer test the excitation moves and the sensor stays; in a roving
//! sensor test the other way round; by reciprocity identification treats
//! both alike ([`crate::fitting::identification::measured`]).

use super::{HammerFrf, PointFrfs};
use crate::error::{Error, Result};
use crate::formats::hammer::Measures;
use crate::formats::response::{
    self, Format, FrequencyResponse, MatVariables, ResponseConfig, ResponseValues, Role,
};
use serde::{Deserialize, Serialize};

/// One `[[analyzer_point]]` entry: an FRF the analyzer measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyzerPoint {
    /// The point's name (`p3`); entries with one name are its channels.
    pub name: String,
    /// The file, relative to the raw-data directory.
    pub file: String,
    #[serde(default)]
    pub format: Option<Format>,
    /// Which trace (SDF, MAT column) or dataset 58 (UFF) of the file, from 0.
    #[serde(default)]
    pub trace: usize,
    /// MAT-files: the variables of the frequencies and the FRF.
    #[serde(default)]
    pub variables: Option<MatVariables>,
    /// Where the force was applied, m from the root.
    pub excitation_m: f64,
    /// Where the response was measured, m from the root.
    pub response_m: f64,
    /// What the response measures: `displacement`, `velocity` or
    /// `acceleration` (the FRF's power of `s`).
    pub measures: Measures,
    /// The channel's name, the same at every point for one sensor.
    #[serde(default = "default_channel")]
    pub channel: String,
    /// The FRF's unit, e.g. `"m/s^2 / N"`.
    #[serde(default)]
    pub quantity: Option<String>,
    /// The analyzer's exponential window, s, where the file does not say
    /// (SDF files do): its damping is taken back out.
    #[serde(default)]
    pub exponential_window_s: Option<f64>,
}

fn default_channel() -> String {
    "response".into()
}

impl AnalyzerPoint {
    /// The `[[response]]`-style entry the file is read with.
    fn reading(&self) -> ResponseConfig {
        ResponseConfig {
            format: self.format,
            trace: self.trace,
            variables: self.variables.clone(),
            quantity: self.quantity.clone(),
            ..ResponseConfig::new(&self.file, Role::OpenLoop)
        }
    }

    /// The files the entry reads.
    pub fn files(&self) -> Vec<String> {
        self.reading().files()
    }
}

/// Checks the `[[analyzer_point]]` entries on their own: formats, places
/// on the beam, point motions, windows, and one excitation per point.
pub fn validate(points: &[AnalyzerPoint], length_m: f64) -> Result<()> {
    for (i, p) in points.iter().enumerate() {
        let key = |f: &str| format!("analyzer_point[{i}].{f}");
        p.reading().validate(&format!("analyzer_point[{i}]"))?;
        for (name, x) in [
            ("excitation_m", p.excitation_m),
            ("response_m", p.response_m),
        ] {
            if !(x.is_finite() && (0.0..=length_m).contains(&x)) {
                return Err(Error::invalid(
                    &key(name),
                    x,
                    format!("a place on the beam, 0 to {length_m} m"),
                ));
            }
        }
        if !p.measures.is_point_motion() {
            return Err(Error::invalid(
                &key("measures"),
                format!("{:?}", p.measures),
                "displacement, velocity or acceleration: a modal test's response",
            ));
        }
        if let Some(tau) = p.exponential_window_s
            && !(tau.is_finite() && tau > 0.0)
        {
            return Err(Error::invalid(
                &key("exponential_window_s"),
                tau,
                "a positive time constant in seconds",
            ));
        }
        let earlier = points[..i].iter().position(|q| q.name == p.name);
        if let Some(j) = earlier {
            let q = &points[j];
            if q.excitation_m != p.excitation_m || q.channel == p.channel {
                return Err(Error::invalid(
                    &key("name"),
                    format!("{:?}", p.name),
                    format!(
                        "a new name, or another channel of analyzer_point[{j}]'s point: the \
                         same excitation_m ({}) and a channel of its own (not {:?})",
                        q.excitation_m, q.channel
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The points of `entries`, each entry's FRF read from `raw` (the file's
/// bytes): one [`PointFrfs`] per name, its channels in entry order.
pub fn points(entries: &[AnalyzerPoint], raw: &dyn Fn(&str) -> Vec<u8>) -> Result<Vec<PointFrfs>> {
    let mut out: Vec<PointFrfs> = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        let frf = read(i, e, raw)?;
        match out.iter_mut().find(|p| p.point == e.name) {
            Some(p) => p.frfs.push(frf),
            None => out.push(PointFrfs {
                point: e.name.clone(),
                impact_m: e.excitation_m,
                force_band_hz: frf.response.freq_hz.last().copied().unwrap_or(0.0),
                frfs: vec![frf],
                hits: Vec::new(),
            }),
        }
    }
    Ok(out)
}

/// Entry `i`'s FRF: complex, as identification needs.
fn read(i: usize, e: &AnalyzerPoint, raw: &dyn Fn(&str) -> Vec<u8>) -> Result<HammerFrf> {
    let r = response::read(&e.reading(), raw)?;
    if !matches!(r.values, ResponseValues::Complex { .. }) {
        return Err(Error::data(
            &e.file,
            format!("trace {} (analyzer_point[{i}])", e.trace),
            "a real-valued trace (a magnitude, a power or a phase alone)",
            "a complex FRF: modal identification needs its real and imaginary parts",
        ));
    }
    let window = e.exponential_window_s.or(r.exponential_window_s);
    Ok(HammerFrf {
        response: FrequencyResponse {
            file: super::frf_name(&e.name, &e.channel),
            exponential_window_s: window,
            ..r
        },
        estimator: None,
        coherence: Vec::new(),
        averages: 0,
        impact_m: e.excitation_m,
        channel: e.channel.clone(),
        measures: e.measures,
        at_m: Some(e.response_m),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fitting::identification::measured::{Roving, positions};

    fn entry(name: &str, excitation_m: f64, response_m: f64) -> AnalyzerPoint {
        AnalyzerPoint {
            name: name.into(),
            file: "modal/set.csv".into(),
            format: None,
            trace: 0,
            variables: None,
            excitation_m,
            response_m,
            measures: Measures::Acceleration,
            channel: default_channel(),
            quantity: None,
            exponential_window_s: None,
        }
    }

    /// Accelerances as an analyzer's CSV, one file per entry.
    fn csv(_: &str) -> Vec<u8> {
        let mut s = String::from("freq_hz,re,im\n");
        for k in 1..=50 {
            s.push_str(&format!("{},{},{}\n", k as f64, 1.0 / k as f64, -0.5));
        }
        s.into_bytes()
    }

    #[test]
    fn careless_entries_are_refused_by_key() {
        let cases = [
            (entry("p1", 0.5, 0.1), "analyzer_point[0].excitation_m"),
            (
                AnalyzerPoint {
                    measures: Measures::Sensor,
                    ..entry("p1", 0.1, 0.1)
                },
                "analyzer_point[0].measures",
            ),
            (
                AnalyzerPoint {
                    exponential_window_s: Some(-1.0),
                    ..entry("p1", 0.1, 0.1)
                },
                "analyzer_point[0].exponential_window_s",
            ),
        ];
        for (e, key) in cases {
            let err = validate(&[e], 0.33).unwrap_err().to_string();
            assert!(err.contains(key), "{err}");
        }
        // A second channel must be another channel at the same excitation.
        let twice = [entry("p1", 0.1, 0.2), entry("p1", 0.1, 0.3)];
        let err = validate(&twice, 0.33).unwrap_err().to_string();
        assert!(err.contains("analyzer_point[1].name"), "{err}");
        let two_channels = [
            entry("p1", 0.1, 0.2),
            AnalyzerPoint {
                channel: "second".into(),
                ..entry("p1", 0.1, 0.3)
            },
        ];
        validate(&two_channels, 0.33).unwrap();
    }

    #[test]
    fn entries_become_points_and_say_what_moved() {
        let roving_sensor = [
            entry("a", 0.3, 0.1),
            entry("b", 0.3, 0.2),
            entry("c", 0.3, 0.3),
        ];
        let p = points(&roving_sensor, &csv).unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(
            positions(&p).unwrap(),
            (Roving::Sensor, vec![0.1, 0.2, 0.3])
        );
        let roving_hammer = [entry("a", 0.1, 0.3), entry("b", 0.2, 0.3)];
        let p = points(&roving_hammer, &csv).unwrap();
        assert_eq!(positions(&p).unwrap(), (Roving::Hammer, vec![0.1, 0.2]));
        // Both moved: no common reference.
        let both = [entry("a", 0.1, 0.3), entry("b", 0.2, 0.1)];
        let err = positions(&points(&both, &csv).unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("roving-hammer test") && err.contains("b"),
            "{err}"
        );
        // A magnitude alone cannot be identified.
        let magnitude = |_: &str| b"freq_hz,mag_db\n1,0\n2,1\n".to_vec();
        let real = [AnalyzerPoint {
            file: "modal/magnitude.csv".into(),
            ..entry("a", 0.1, 0.3)
        }];
        let err = points(&real, &magnitude)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(err.contains("a complex FRF"), "{err}");
    }
}
