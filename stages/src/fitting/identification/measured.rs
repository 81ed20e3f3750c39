//! Identification of a hammer test's FRFs, as the `identification` stage
//! runs it, and what it publishes: tables of the modes and the diagram,
//! the stabilisation diagram over the FRFs' sum, and the synthesised FRFs
//! over the measured ones.
//!
//! A roving-hammer test forces each point in turn and reads fixed
//! sensors. By reciprocity (`H_sa = H_as`) that is a test with the
//! sensors as references and the points as outputs, so the FRF matrix has
//! a row per point and a column per response channel; with several
//! channels the estimate is polyreference.

use super::peaks::Peak;
use super::{FrfMatrix, Identification, IdentificationConfig, IdentifiedMode, Stability, identify};
use crate::error::{Error, Result};
use crate::formats::response::ResponseValues;
use crate::hammer::PointFrfs;
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use faer::c64;
use serde::{Deserialize, Serialize};

/// The FRF matrix of every point's FRFs (rows: points; columns: channels),
/// their common power of `s` and window.
pub fn frf_matrix(points: &[PointFrfs]) -> Result<(FrfMatrix, i32, Option<f64>)> {
    let Some(first) = points.first().and_then(|p| p.frfs.first()) else {
        return Err(Error::numerical(
            "modal identification",
            "no hammer FRFs to identify",
        ));
    };
    let (freq_hz, power, window) = (
        first.response.freq_hz.clone(),
        first.measures.power(),
        first.response.exponential_window_s,
    );
    let channels: Vec<&str> = points[0].frfs.iter().map(|f| f.channel.as_str()).collect();
    for p in points {
        let names: Vec<&str> = p.frfs.iter().map(|f| f.channel.as_str()).collect();
        // Lines of files whose time base was printed to a few digits (an
        // LVM's Delta_X) differ in their last digits; 1e-6 is the same line.
        let same_lines = |f: &[f64]| {
            let top = freq_hz.last().copied().unwrap_or(0.0);
            f.len() == freq_hz.len()
                && f.iter()
                    .zip(&freq_hz)
                    .all(|(a, b)| (a - b).abs() <= 1e-6 * top)
        };
        let alike = p.frfs.iter().all(|f| {
            same_lines(&f.response.freq_hz)
                && f.measures.power() == power
                && f.response.exponential_window_s == window
        });
        if names != channels || !alike {
            return Err(Error::data(
                &p.point,
                "its FRFs",
                format!(
                    "channels {names:?}, {} lines to {} Hz, {:?}, window {:?}",
                    p.frfs[0].response.freq_hz.len(),
                    p.frfs[0].response.freq_hz.last().copied().unwrap_or(0.0),
                    p.frfs[0].measures,
                    p.frfs[0].response.exponential_window_s
                ),
                format!(
                    "the first point's channels {channels:?}, lines, motion and window, so that \
                     every point's FRFs can be identified together"
                ),
            ));
        }
    }
    let inputs = channels.len();
    let mut values = Vec::with_capacity(freq_hz.len() * points.len() * inputs);
    for k in 0..freq_hz.len() {
        for p in points {
            for f in &p.frfs {
                let ResponseValues::Complex { re, im } = &f.response.values else {
                    return Err(Error::numerical(
                        "modal identification",
                        "a real-valued FRF",
                    ));
                };
                values.push(c64::new(re[k], im[k]));
            }
        }
    }
    let m = FrfMatrix {
        freq_hz,
        outputs: points.len(),
        inputs,
        values,
    };
    Ok((m, power, window))
}

/// Identifies the modes of every point's FRFs together: over
/// `modal_id.band_hz`, or by default up to the narrowest of the points'
/// force bands ([`PointFrfs::force_band_hz`]), where the hammer still
/// excites the beam.
pub fn identify_points(
    points: &[PointFrfs],
    cfg: &IdentificationConfig,
) -> Result<(Identification, FrfMatrix)> {
    let (m, power, window) = frf_matrix(points)?;
    let top = points
        .iter()
        .map(|p| p.force_band_hz)
        .fold(f64::INFINITY, f64::min);
    let cfg = IdentificationConfig {
        band_hz: cfg.band_hz.or(Some([0.0, top])),
        ..cfg.clone()
    };
    Ok((identify(&m, power, window, &cfg)?, m))
}

/// What moved between the points of a modal test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Roving {
    /// The force moved, the sensors stayed (or there is one point).
    Hammer,
    /// The sensor moved, the force stayed.
    Sensor,
}

/// What moved between `points`, and where each point is. By reciprocity
/// a row's modal constants are `φ(x_row)φ(x_fixed)` either way, so the
/// identification is the same; the correlation needs the moving end's
/// places. A test where both moved has no common reference, and is
/// refused with both positions named.
pub fn positions(points: &[PointFrfs]) -> Result<(Roving, Vec<f64>)> {
    let sensors = |p: &PointFrfs| -> Vec<Option<f64>> { p.frfs.iter().map(|f| f.at_m).collect() };
    let first = &points[0];
    let impacts: Vec<f64> = points.iter().map(|p| p.impact_m).collect();
    if points.iter().all(|p| sensors(p) == sensors(first)) {
        return Ok((Roving::Hammer, impacts));
    }
    let single_sensor = |p: &PointFrfs| match p.frfs.as_slice() {
        [f] => f.at_m,
        _ => None,
    };
    let sensor_m: Option<Vec<f64>> = points.iter().map(single_sensor).collect();
    match sensor_m {
        Some(at) if impacts.iter().all(|&x| x == impacts[0]) => Ok((Roving::Sensor, at)),
        _ => Err(Error::data(
            points
                .iter()
                .find(|p| sensors(p) != sensors(first))
                .map_or(first.point.as_str(), |p| p.point.as_str()),
            "its excitation and response positions",
            format!(
                "excitation at {:?} m, responses at {:?} m against the first point's",
                impacts,
                points.iter().map(sensors).collect::<Vec<_>>()
            ),
            "a roving-hammer test (responses where the first point's are) or a roving-sensor \
             test (one sensor, the force at one place)",
        )),
    }
}

/// One identified mode as the summary and table give it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ModeRow {
    pub mode: usize,
    /// Its frequency, damping ratio and modal constants over the points.
    #[serde(flatten)]
    pub found: IdentifiedMode,
}

/// What the stage reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct IdentificationSummary {
    pub points: Vec<String>,
    /// What moved from point to point.
    pub roving: Roving,
    /// Where each point is, m from the root: where the hammer struck in a
    /// roving-hammer test, where the sensor sat in a roving-sensor test.
    pub positions_m: Vec<f64>,
    pub channels: usize,
    pub band_hz: [f64; 2],
    pub max_order: usize,
    /// The window's decay taken out of every damping ratio, 1/s.
    pub window_decay_per_s: f64,
    pub modes: Vec<ModeRow>,
    /// Stable poles left out because the band cuts off their resonance.
    #[serde(default)]
    pub at_band_edges: Vec<EdgePole>,
    /// Significant peaks of the FRFs' sum that no mode explains.
    #[serde(default)]
    pub unexplained_peaks: Vec<Peak>,
    /// The synthesised FRFs' RMS error at every point, relative to the
    /// measured ones' (`‖H − Ĥ‖/‖H‖` over the band).
    #[serde(default)]
    pub synthesis_error: Vec<f64>,
}

/// A point's synthesis error above which the modes do not explain its
/// FRFs: a fifth of their RMS. Hammer FRFs with a few per cent of noise
/// synthesise to a few per cent.
pub const SYNTHESIS_WARNING: f64 = 0.2;

/// A stable pole at the band's edge, not taken for a mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EdgePole {
    pub frequency_hz: f64,
    /// Without the exponential window's share.
    pub damping_ratio: f64,
}

impl IdentificationSummary {
    /// One warning per stable pole left out at the band's edges, per
    /// unexplained peak and per point whose synthesis is poor.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = self.edge_warnings();
        w.extend(self.unexplained_peaks.iter().map(|p| {
            format!(
                "the FRFs' sum has a peak at {:.2} Hz ({:.1} dB above its valleys) that no \
                 identified mode explains at model orders up to {}: look at the stabilisation \
                 diagram there; raise modal_id.max_order (\"auto\" raises it up to {}) or \
                 loosen modal_id.stability",
                p.frequency_hz,
                p.prominence_db,
                self.max_order,
                super::MAX_ORDER
            )
        }));
        w.extend(
            self.points
                .iter()
                .zip(&self.synthesis_error)
                .filter(|(_, e)| **e > SYNTHESIS_WARNING)
                .map(|(p, e)| {
                    format!(
                        "{p}: the identified modes synthesise its FRFs to {:.0} % RMS error over \
                         the band (above {:.0} %): a mode is missing there, or the FRFs are \
                         noisy (see synthesis and the coherence)",
                        100.0 * e,
                        100.0 * SYNTHESIS_WARNING
                    )
                }),
        );
        w
    }

    fn edge_warnings(&self) -> Vec<String> {
        let [lo, hi] = self.band_hz;
        self.at_band_edges
            .iter()
            .map(|p| {
                format!(
                    "a stable pole at {:.2} Hz (damping ratio {:.3}) is not taken for a mode: \
                     the fitted band, {lo:.1} to {hi:.1} Hz, cuts off its resonance (at a band's \
                     edge such poles stand for the rolled-off force or the modes beyond); to \
                     identify a mode there, widen the band (frf.max_hz, modal_id.band_hz)",
                    p.frequency_hz, p.damping_ratio
                )
            })
            .collect()
    }
}

impl Identification {
    pub fn summary(&self, points: &[PointFrfs]) -> Result<IdentificationSummary> {
        let (roving, positions_m) = positions(points)?;
        Ok(IdentificationSummary {
            points: points.iter().map(|p| p.point.clone()).collect(),
            roving,
            positions_m,
            channels: self.fit.inputs,
            band_hz: self.band_hz,
            max_order: self.max_order,
            window_decay_per_s: self.shift_per_s,
            modes: self
                .modes
                .iter()
                .enumerate()
                .map(|(i, m)| ModeRow {
                    mode: i + 1,
                    found: m.clone(),
                })
                .collect(),
            at_band_edges: self
                .at_band_edges
                .iter()
                .map(|p| EdgePole {
                    frequency_hz: p.frequency_hz(),
                    damping_ratio: p.damping_ratio(),
                })
                .collect(),
            unexplained_peaks: self.unexplained.clone(),
            synthesis_error: self.synthesis_error.clone(),
        })
    }

    /// `mode`, `frequency_hz`, `damping_ratio` and the modal constant at
    /// every point for the first reference.
    pub fn modes_table(&self, points: &[PointFrfs]) -> Table {
        let n = self.modes.len();
        let mut t = Table::new("identified_modes")
            .with(
                "mode",
                None,
                Values::F64((1..=n).map(|i| i as f64).collect()),
            )
            .with(
                "frequency_hz",
                Some("Hz"),
                Values::F64(self.modes.iter().map(|m| m.frequency_hz).collect()),
            )
            .with(
                "damping_ratio",
                None,
                Values::F64(self.modes.iter().map(|m| m.damping_ratio).collect()),
            );
        for (o, p) in points.iter().enumerate() {
            let name = crate::output::names::output_stem(&p.point);
            t = t
                .with(
                    &format!("{name}_re"),
                    None,
                    Values::F64(self.modes.iter().map(|m| m.constants_re[o]).collect()),
                )
                .with(
                    &format!("{name}_im"),
                    None,
                    Values::F64(self.modes.iter().map(|m| m.constants_im[o]).collect()),
                );
        }
        t
    }

    /// Every pole of the diagram: order, frequency, damping, stability.
    pub fn diagram_table(&self) -> Table {
        let d = &self.diagram;
        Table::new("stabilisation")
            .with(
                "order",
                None,
                Values::F64(d.iter().map(|p| p.order as f64).collect()),
            )
            .with(
                "frequency_hz",
                Some("Hz"),
                Values::F64(d.iter().map(|p| p.frequency_hz).collect()),
            )
            .with(
                "damping_ratio",
                None,
                Values::F64(d.iter().map(|p| p.damping_ratio).collect()),
            )
            .with(
                "stable",
                None,
                Values::F64(d.iter().map(|p| f64::from(p.stability as u8)).collect()),
            )
    }

    /// The stabilisation diagram over the sum of the FRFs' magnitudes.
    pub fn stabilisation_charts(&self, m: &FrfMatrix) -> Vec<LineChart> {
        let sum: Vec<(f64, f64)> = (0..m.freq_hz.len())
            .map(|k| {
                let s: f64 = (0..m.outputs)
                    .flat_map(|o| (0..m.inputs).map(move |j| (o, j)))
                    .map(|(o, j)| m.at(k, o, j).norm())
                    .sum();
                (m.freq_hz[k], 20.0 * s.log10())
            })
            .collect();
        let of = |s: Stability| -> Vec<(f64, f64)> {
            self.diagram
                .iter()
                .filter(|p| p.stability == s && p.frequency_hz <= self.band_hz[1])
                .map(|p| (p.frequency_hz, p.order as f64))
                .collect()
        };
        let mut modes: Vec<(f64, f64)> =
            self.modes.iter().map(|md| (md.frequency_hz, 0.0)).collect();
        modes.sort_by(|a, b| a.0.total_cmp(&b.0));
        vec![
            LineChart {
                title: "sum of the FRFs' magnitudes".into(),
                x_label: "frequency (Hz)".into(),
                y_label: "Σ|H| (dB)".into(),
                x_axis: Axis::Linear,
                series: vec![Series::line("Σ|H|", sum)],
            },
            LineChart {
                title: format!("stabilisation diagram: {} modes selected", self.modes.len()),
                x_label: "frequency (Hz)".into(),
                y_label: "model order".into(),
                x_axis: Axis::Linear,
                series: vec![
                    Series::markers("new", of(Stability::New)),
                    Series::markers("stable frequency", of(Stability::Frequency)),
                    Series::markers("stable frequency, damping", of(Stability::Damping)),
                    Series::markers("stable (f, ζ, shape)", of(Stability::Stable)),
                    Series::markers("selected", modes),
                ],
            },
        ]
    }

    /// The synthesised FRF over the measured one at every point, first
    /// reference, magnitude in dB.
    pub fn synthesis_charts(&self, m: &FrfMatrix, points: &[PointFrfs]) -> Vec<LineChart> {
        (0..m.outputs)
            .map(|o| {
                let db = |z: c64| 20.0 * z.norm().log10();
                let [lo, hi] = self.band_hz;
                let lines =
                    || (0..m.freq_hz.len()).filter(move |&k| (lo..=hi).contains(&m.freq_hz[k]));
                let measured = lines().map(|k| (m.freq_hz[k], db(m.at(k, o, 0)))).collect();
                let fitted = lines()
                    .map(|k| {
                        let f = m.freq_hz[k];
                        (f, db(self.fit.synthesise(o, 0, f, self.shift_per_s)))
                    })
                    .collect();
                LineChart {
                    title: format!("{}: measured and synthesised", points[o].point),
                    x_label: "frequency (Hz)".into(),
                    y_label: "|H| (dB)".into(),
                    x_axis: Axis::Linear,
                    series: vec![
                        Series::line("measured", measured),
                        Series::line("synthesised (LSFD)", fitted),
                    ],
                }
            })
            .collect()
    }
}
