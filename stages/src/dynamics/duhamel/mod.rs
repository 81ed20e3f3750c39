//! The `duhamel` stage: each recorded hammer force through the beam's
//! damped modes (paper §5–6), at the PZT sensor and at the tip, with the
//! measured response beside the simulated one.
//!
//! An impact `F(t)` at `x = a` forces mode `i` with `φᵢ(a)·F(t)` (eq.
//! 5.1–5.3, mass-normalised shapes), so a point's response is
//! `Σᵢ cᵢ·φᵢ(a)·ηᵢ(t)` with `cᵢ` the mode's value there and `ηᵢ` its
//! response to `F` (`kernel`, exact for a piecewise-linear force). The
//! sensor is the first pair's slope difference `ψ'(r2) − ψ'(r1)` (rad),
//! which its voltage follows (§4.1); the tip is the deflection at `x = L`.
//!
//! Each record is simulated twice: with the force as recorded, and with
//! the force window of `impact`, which zeroes the hammer noise before
//! the impact and after the pulse. The paper's Figure 5-3 shows the first
//! kind's artefact: response before the impact.

pub mod impact;
mod kernel;

pub use impact::{Impact, ImpactConfig, find_impact, force_window, rail_samples};
pub use kernel::{RampStep, modal_response, superposed_response};

use crate::beam::fem::FemModel;
use crate::beam::piezo::PiezoConfig;
use crate::dynamics::{FittedModes, ModalDamping, Mode, Motion};
use crate::error::{Error, Result};
use crate::formats::hammer::{self, HammerRecord, Measures};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One history of a simulation's outputs: recorded (kept in double
/// precision, as read) or simulated.
struct Signal {
    name: String,
    unit: String,
    values: Vec<f64>,
    simulated: bool,
}

/// The `[duhamel]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DuhamelConfig {
    #[serde(default)]
    pub damping: ModalDamping,
    /// How many of the lowest flexible modes are superposed (all if absent).
    #[serde(default)]
    pub modes: Option<usize>,
    #[serde(default)]
    pub impact: ImpactConfig,
    /// The span of the response figures after the force window opens, s.
    #[serde(default = "default_figure_s")]
    pub figure_s: f64,
    /// How many of the lowest modes' contributions are tabulated and drawn.
    #[serde(default = "default_shown_modes")]
    pub shown_modes: usize,
    /// Records up to this many samples also publish their histories as
    /// MCAP (and as CSV with `history_csv`); longer ones in Parquet only.
    #[serde(default = "default_csv_mcap_max_samples")]
    pub csv_mcap_max_samples: usize,
    /// Also publish the histories as CSV. Off by default: Parquet holds
    /// them for analysis and MCAP for viewing, and a CSV copy of every
    /// record would be the largest part of `results/`; `pipeline convert
    /// <file>.parquet <file>.csv` writes one when it is wanted.
    #[serde(default)]
    pub history_csv: bool,
}

fn default_csv_mcap_max_samples() -> usize {
    200_000
}

fn default_figure_s() -> f64 {
    0.1
}
fn default_shown_modes() -> usize {
    4
}

impl DuhamelConfig {
    /// Checks the section's values on their own (the mode counts against
    /// the model when it is known).
    pub fn validate(&self) -> Result<()> {
        self.impact.validate()?;
        if self.modes == Some(0) {
            return Err(Error::invalid(
                "duhamel.modes",
                0,
                "at least one mode (or no key, for all of them)",
            ));
        }
        if !(self.figure_s.is_finite() && self.figure_s > 0.0) {
            return Err(Error::invalid(
                "duhamel.figure_s",
                self.figure_s,
                "a positive span, s",
            ));
        }
        self.damping.validate("duhamel.damping")
    }
}

impl Default for DuhamelConfig {
    fn default() -> Self {
        DuhamelConfig {
            damping: ModalDamping::default(),
            modes: None,
            impact: ImpactConfig::default(),
            figure_s: default_figure_s(),
            shown_modes: default_shown_modes(),
            csv_mcap_max_samples: default_csv_mcap_max_samples(),
            history_csv: false,
        }
    }
}

/// The damped modes to simulate: the lowest `cfg.modes` of `omega` (the
/// model's flexible frequencies, rad/s) with the damping `cfg` asks for;
/// `fit` is the damping stage's result, needed for [`ModalDamping::Fitted`].
pub fn damped_modes(
    omega: &[f64],
    cfg: &DuhamelConfig,
    fit: Option<&dyn FittedModes>,
) -> Result<Vec<Mode>> {
    let count = cfg.modes.unwrap_or(omega.len());
    if count == 0 || count > omega.len() {
        return Err(Error::invalid(
            "duhamel.modes",
            count,
            format!("between 1 and the model's {} flexible modes", omega.len()),
        ));
    }
    if let ModalDamping::Ratios(z) = &cfg.damping
        && z.len() < count
    {
        return Err(Error::invalid(
            "duhamel.damping.ratios",
            format!("{} ratios", z.len()),
            format!("one per simulated mode ({count}); or set duhamel.modes"),
        ));
    }
    cfg.damping.modes("duhamel.damping", &omega[..count], fit)
}

/// The beam as a hammer test sees it: its damped modes and each mode's
/// value at the sensor and at the tip.
#[derive(Debug, Clone)]
pub struct HammerModel<'a> {
    pub modes: Vec<Mode>,
    /// Each mode's slope difference across the first pair, rad per unit
    /// modal coordinate.
    pub sensor: Vec<f64>,
    /// Each mode's deflection at the tip, m per unit modal coordinate.
    pub tip: Vec<f64>,
    model: &'a FemModel,
    shapes: &'a faer::Mat<f64>,
}

impl<'a> HammerModel<'a> {
    /// `modes` are the damped modes of the mass-normalised `shapes`
    /// (columns over `model`'s degrees of freedom, in the same order).
    pub fn new(
        model: &'a FemModel,
        shapes: &'a faer::Mat<f64>,
        modes: Vec<Mode>,
        piezo: &PiezoConfig,
    ) -> Result<Self> {
        piezo.validate(model.beam.config.length_m)?;
        let pair = &piezo.pairs[0];
        let (r1, r2) = (
            model.dof_values(pair.start_m),
            model.dof_values(pair.start_m + pair.length_m),
        );
        let tip = model.dof_values(model.beam.config.length_m);
        let along = |i: usize, f: &dyn Fn(usize) -> f64| -> f64 {
            (0..shapes.nrows()).map(|q| shapes[(q, i)] * f(q)).sum()
        };
        let m = modes.len().min(shapes.ncols());
        Ok(HammerModel {
            sensor: (0..m)
                .map(|i| along(i, &|q| r2[q].slope - r1[q].slope))
                .collect(),
            tip: (0..m).map(|i| along(i, &|q| tip[q].value)).collect(),
            modes: modes[..m].to_vec(),
            model,
            shapes,
        })
    }

    /// Each mode's deflection at `x`, m per unit modal coordinate: the
    /// modal force of a unit impact there.
    pub fn at(&self, x: f64) -> Vec<f64> {
        let kept = self.shapes.as_ref().subcols(0, self.modes.len());
        self.model.field_at(kept, x)
    }
}

/// The simulated signals of one force history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Signals {
    /// Slope difference across the first pair, rad, and its rate, rad/s.
    pub sensor_rad: Vec<f64>,
    pub sensor_rad_s: Vec<f64>,
    /// Tip deflection, m, and velocity, m/s.
    pub tip_m: Vec<f64>,
    pub tip_m_s: Vec<f64>,
    /// The motion of each point sensor of the record, by response column
    /// (empty for the columns that are not point sensors).
    #[serde(default)]
    pub points: Vec<Vec<f64>>,
}

impl Signals {
    /// The simulated signal response column `column` measures.
    fn of(&self, measures: Measures, column: usize) -> &[f64] {
        match measures {
            Measures::Sensor => &self.sensor_rad,
            Measures::SensorRate => &self.sensor_rad_s,
            Measures::TipDisplacement => &self.tip_m,
            Measures::TipVelocity => &self.tip_m_s,
            Measures::Displacement | Measures::Velocity | Measures::Acceleration => {
                self.points.get(column).map_or(&[][..], Vec::as_slice)
            }
        }
    }
}

/// The model unit of a simulated signal.
fn model_unit(measures: Measures) -> &'static str {
    match measures {
        Measures::Sensor => "rad",
        Measures::SensorRate => "rad/s",
        Measures::TipDisplacement | Measures::Displacement => "m",
        Measures::TipVelocity | Measures::Velocity => "m/s",
        Measures::Acceleration => "m/s²",
    }
}

/// How well a scaled simulation matches a measured response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// The least-squares scale from the simulated signal to the measured
    /// one (the instrument's sensitivity), measured unit per model unit.
    pub scale: f64,
    /// RMS of the difference over the RMS of the measurement.
    pub relative_error: f64,
    /// Correlation coefficient of the two (about zero).
    pub correlation: f64,
}

/// A recorded response against the simulation, over the samples from the
/// force window's start to the end of the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordComparison {
    pub column: String,
    pub unit: String,
    pub measures: Measures,
    /// First compared sample.
    pub from: usize,
    /// Samples left out because the channel sat on its rails (overloaded).
    pub clipped: usize,
    pub raw: Agreement,
    pub windowed: Agreement,
}

/// Each simulated mode's part in the windowed response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModeShare {
    pub mode: usize,
    pub freq_hz: f64,
    pub zeta: f64,
    /// Largest contribution to the tip's deflection, m, and to the sensor, rad.
    pub tip_peak_m: f64,
    pub sensor_peak_rad: f64,
}

/// One hammer record, simulated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Simulation {
    pub file: String,
    pub impact_m: f64,
    pub impact: Impact,
    pub time_s: Vec<f64>,
    pub force_n: Vec<f64>,
    pub window_n: Vec<f64>,
    /// With the force as recorded, and with the force window.
    pub raw: Signals,
    pub windowed: Signals,
    /// The lowest modes' contributions to the tip's deflection (windowed), m.
    pub contributions: Vec<Vec<f64>>,
    pub shares: Vec<ModeShare>,
    pub comparisons: Vec<RecordComparison>,
    /// The recorded responses, as compared.
    pub measured: Vec<(String, String, Vec<f64>)>,
}

fn simulate_signals(
    hm: &HammerModel,
    at: &[f64],
    h: f64,
    force: &[f64],
    columns: &[hammer::Signal],
) -> Signals {
    let weights = |c: &[f64]| -> Vec<f64> { c.iter().zip(at).map(|(c, a)| c * a).collect() };
    let ((sensor_rad, sensor_rad_s), (tip_m, tip_m_s)) = rayon::join(
        || superposed_response(&hm.modes, &weights(&hm.sensor), h, force),
        || superposed_response(&hm.modes, &weights(&hm.tip), h, force),
    );
    let points = columns
        .iter()
        .map(|c| match (Motion::of(c.measures), c.at_m) {
            (Some(motion), Some(x)) => {
                point_motion(&hm.modes, &weights(&hm.at(x)), motion, h, force)
            }
            _ => Vec::new(),
        })
        .collect();
    Signals {
        sensor_rad,
        sensor_rad_s,
        tip_m,
        tip_m_s,
        points,
    }
}

/// `Σᵢ wᵢ ηᵢ(t)` (or its first or second derivative) for modal weights
/// `wᵢ = φᵢ(x_a)φᵢ(x_s)`. The acceleration follows from each mode's own
/// equation, `η̈ᵢ = F − 2ζᵢωᵢη̇ᵢ − ωᵢ²ηᵢ`, as two more superpositions
/// (weights `2ζᵢωᵢwᵢ` on the velocities, `ωᵢ²wᵢ` on the displacements),
/// exact like the others.
pub fn point_motion(modes: &[Mode], w: &[f64], motion: Motion, h: f64, force: &[f64]) -> Vec<f64> {
    match motion {
        Motion::Displacement => superposed_response(modes, w, h, force).0,
        Motion::Velocity => superposed_response(modes, w, h, force).1,
        Motion::Acceleration => {
            let scaled = |f: &dyn Fn(&Mode) -> f64| -> Vec<f64> {
                modes.iter().zip(w).map(|(m, w)| f(m) * w).collect()
            };
            let damping = scaled(&|m| 2.0 * m.zeta * m.omega);
            let stiffness = scaled(&|m| m.omega * m.omega);
            let (_, v) = superposed_response(modes, &damping, h, force);
            let (x, _) = superposed_response(modes, &stiffness, h, force);
            let direct: f64 = w.iter().sum();
            (0..force.len())
                .map(|k| direct * force[k] - v[k] - x[k])
                .collect()
        }
    }
}

/// Least-squares scale, relative error and correlation of `simulated`
/// against `measured` over the samples `keep` marks; `file` and `column`
/// name them in errors.
fn agreement(
    file: &str,
    column: &str,
    measured: &[f64],
    simulated: &[f64],
    keep: &[bool],
) -> Result<Agreement> {
    let kept = || {
        measured
            .iter()
            .zip(simulated)
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| p)
    };
    let (mut mm, mut ss, mut ms) = (0.0, 0.0, 0.0);
    for (m, s) in kept() {
        mm += m * m;
        ss += s * s;
        ms += m * s;
    }
    if !(mm > 0.0 && mm.is_finite()) {
        return Err(Error::data(
            file,
            format!("column {column}"),
            "a response that is zero over the compared samples",
            "the sensor's response to the impact",
        ));
    }
    if !(ss > 0.0 && ss.is_finite()) {
        return Err(Error::numerical(
            format!("the simulation of {file}"),
            "the simulated signal is zero: no simulated mode moves at the impact point",
        ));
    }
    let scale = ms / ss;
    let residual: f64 = kept().map(|(m, s)| (m - scale * s).powi(2)).sum();
    Ok(Agreement {
        scale,
        relative_error: (residual / mm).sqrt(),
        correlation: ms / (mm * ss).sqrt(),
    })
}

/// Simulates one hammer record on `hm`.
pub fn simulate(
    hm: &HammerModel,
    record: &HammerRecord,
    cfg: &DuhamelConfig,
) -> Result<Simulation> {
    if !(cfg.figure_s.is_finite() && cfg.figure_s > 0.0) {
        return Err(Error::invalid(
            "duhamel.figure_s",
            cfg.figure_s,
            "a span > 0 s",
        ));
    }
    let h = record.interval_s;
    let impact = find_impact(&record.file, &record.force_n, &cfg.impact)?;
    let window_n = force_window(&record.force_n, &impact, &cfg.impact, h);
    let at = hm.at(record.impact_m);
    let largest = hm.tip.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if at.iter().all(|a| a.abs() <= 1e-9 * largest) {
        return Err(Error::data(
            &record.file,
            "impact_m",
            format!("{} m", record.impact_m),
            "an impact point that moves the simulated modes (not the clamped root)",
        ));
    }
    let (raw, windowed) = rayon::join(
        || simulate_signals(hm, &at, h, &record.force_n, &record.responses),
        || simulate_signals(hm, &at, h, &window_n, &record.responses),
    );
    let from = window_start(&impact, &cfg.impact, h);
    // Each mode's history once: its peak for the shares, and for the
    // lowest `shown_modes` its part of the tip, kept whole.
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let mut contributions = Vec::new();
    let mut shares = Vec::with_capacity(hm.modes.len());
    for (i, &mode) in hm.modes.iter().enumerate() {
        let (x, _) = modal_response(mode, h, &window_n);
        let p = peak(&x) * at[i].abs();
        shares.push(ModeShare {
            mode: i + 1,
            freq_hz: mode.omega / (2.0 * PI),
            zeta: mode.zeta,
            tip_peak_m: p * hm.tip[i].abs(),
            sensor_peak_rad: p * hm.sensor[i].abs(),
        });
        if i < cfg.shown_modes {
            contributions.push(x.iter().map(|v| v * at[i] * hm.tip[i]).collect());
        }
    }
    let mut comparisons = Vec::new();
    let mut measured = Vec::new();
    for (column, s) in record.responses.iter().enumerate() {
        let measures = s.measures;
        let m = &s.values[from..];
        // An overloaded channel's flat tops are the converter's limits,
        // not the beam's motion.
        let keep: Vec<bool> = rail_samples(m, cfg.impact.clip_run)
            .iter()
            .map(|r| !r)
            .collect();
        comparisons.push(RecordComparison {
            column: s.name.clone(),
            unit: s.unit.clone(),
            measures,
            from,
            clipped: keep.iter().filter(|k| !**k).count(),
            raw: agreement(
                &record.file,
                &s.name,
                m,
                &raw.of(measures, column)[from..],
                &keep,
            )?,
            windowed: agreement(
                &record.file,
                &s.name,
                m,
                &windowed.of(measures, column)[from..],
                &keep,
            )?,
        });
        measured.push((s.name.clone(), s.unit.clone(), s.values.clone()));
    }
    Ok(Simulation {
        file: record.file.clone(),
        impact_m: record.impact_m,
        impact,
        time_s: record.time_s.clone(),
        force_n: record.force_n.clone(),
        window_n,
        raw,
        windowed,
        contributions,
        shares,
        comparisons,
        measured,
    })
}

/// The first sample the force window keeps.
fn window_start(impact: &Impact, cfg: &ImpactConfig, h: f64) -> usize {
    impact::force_window_span(impact, cfg, h, impact.onset + 1).0
}

/// What users and the report need of a simulation, without its histories.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationSummary {
    pub file: String,
    pub impact_m: f64,
    pub samples: usize,
    pub onset_s: f64,
    pub pulse_s: f64,
    pub peak_force_n: f64,
    pub force_noise_n: f64,
    /// Later pulses: (time, peak N).
    pub second_hits: Vec<(f64, f64)>,
    pub overloaded: bool,
    /// The largest tip deflection, m, with the force as recorded and windowed.
    pub tip_peak_m: f64,
    pub tip_peak_windowed_m: f64,
    /// RMS tip deflection before the impact (from hammer noise treated as
    /// force; zero when windowed), m: the artefact of the paper's Fig. 5-3.
    pub pre_impact_rms_m: f64,
    pub shares: Vec<ModeShare>,
    pub comparisons: Vec<RecordComparison>,
    /// The files its histories were published in (named by the engine).
    #[serde(default)]
    pub history_files: Vec<String>,
}

impl Simulation {
    pub fn summary(&self) -> SimulationSummary {
        let i = &self.impact;
        let t = |k: usize| self.time_s[k];
        let peak = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let pre = &self.raw.tip_m[..i.onset];
        SimulationSummary {
            file: self.file.clone(),
            impact_m: self.impact_m,
            samples: self.time_s.len(),
            onset_s: t(i.onset),
            pulse_s: t(i.end) - t(i.onset),
            peak_force_n: i.signed_peak_n(),
            force_noise_n: i.noise_n,
            second_hits: i.second_hits.iter().map(|&(k, p)| (t(k), p)).collect(),
            overloaded: i.overloaded,
            tip_peak_m: peak(&self.raw.tip_m),
            tip_peak_windowed_m: peak(&self.windowed.tip_m),
            pre_impact_rms_m: if pre.is_empty() {
                0.0
            } else {
                (pre.iter().map(|v| v * v).sum::<f64>() / pre.len() as f64).sqrt()
            },
            shares: self.shares.clone(),
            comparisons: self.comparisons.clone(),
            history_files: Vec::new(),
        }
    }

    /// Every simulated signal with the force and the measurements, sample
    /// by sample, under `name`; scaled simulations of each measured column
    /// sit beside it as `<column>_simulated`.
    fn signals(&self) -> Vec<Signal> {
        let recorded = |name: &str, unit: &str, v: &[f64]| Signal {
            name: name.to_owned(),
            unit: unit.to_owned(),
            values: v.to_vec(),
            simulated: false,
        };
        let simulated = |name: String, unit: &str, values: Vec<f64>| Signal {
            name,
            unit: unit.to_owned(),
            values,
            simulated: true,
        };
        let mut out = vec![
            recorded("force_N", "N", &self.force_n),
            simulated("force_window_N".into(), "N", self.window_n.clone()),
        ];
        for (suffix, s) in [("", &self.raw), ("_windowed", &self.windowed)] {
            for (name, unit, v) in [
                ("sensor", "rad", &s.sensor_rad),
                ("sensor_rate", "rad/s", &s.sensor_rad_s),
                ("tip", "m", &s.tip_m),
                ("tip_velocity", "m/s", &s.tip_m_s),
            ] {
                let unit_name = unit.replace('/', "_");
                out.push(simulated(
                    format!("{name}{suffix}_{unit_name}"),
                    unit,
                    v.clone(),
                ));
            }
        }
        let columns = self.measured.iter().zip(&self.comparisons).enumerate();
        for (k, ((column, unit, values), c)) in columns {
            out.push(recorded(column, unit, values));
            let sim = self.windowed.of(c.measures, k);
            out.push(simulated(
                format!("{column}_simulated"),
                unit,
                sim.iter().map(|v| v * c.windowed.scale).collect(),
            ));
        }
        out
    }

    /// The signals as a table: what was recorded in double precision, as
    /// read; what was computed in single precision (see [`Values::F32`]).
    pub fn table(&self, name: &str) -> Table {
        self.signals().into_iter().fold(
            Table::new(name).with("time_s", Some("s"), Values::F64(self.time_s.clone())),
            |t, s| {
                let values = if s.simulated {
                    Values::single(&s.values)
                } else {
                    Values::F64(s.values)
                };
                t.with(&s.name, Some(&s.unit), values)
            },
        )
    }

    /// The lowest modes' contributions to the tip, as a table.
    pub fn contribution_table(&self, name: &str) -> Table {
        self.contributions.iter().enumerate().fold(
            Table::new(name).with("time_s", Some("s"), Values::F64(self.time_s.clone())),
            |t, (i, v)| {
                t.with(
                    &format!("mode_{}_tip_m", i + 1),
                    Some("m"),
                    Values::single(v),
                )
            },
        )
    }

    fn stem(&self) -> &str {
        self.file.rsplit('/').next().unwrap_or(&self.file)
    }

    fn span(&self, from_s: f64, to_s: f64, v: &[f64], scale: f64) -> Vec<(f64, f64)> {
        self.time_s
            .iter()
            .zip(v)
            .filter(|(t, _)| (from_s..=to_s).contains(*t))
            .map(|(&t, &y)| (t * scale, y))
            .collect()
    }

    /// Figure 5-2: the hammer's force around the impact, as recorded and
    /// windowed, in milliseconds; below it, what the window removes over
    /// the whole record (the hammer channel's noise).
    pub fn force_charts(&self) -> Vec<LineChart> {
        let i = &self.impact;
        let (a, b) = (self.time_s[i.onset] - 2e-3, self.time_s[i.hits_end] + 8e-3);
        let removed: Vec<f64> = self
            .force_n
            .iter()
            .zip(&self.window_n)
            .map(|(f, w)| f - w)
            .collect();
        let (t0, t1) = (self.time_s[0], self.time_s[self.time_s.len() - 1]);
        vec![
            LineChart {
                title: format!(
                    "Hammer force, {} ({:.0} N peak{}{})",
                    self.stem(),
                    i.signed_peak_n(),
                    match i.second_hits.len() {
                        0 => String::new(),
                        n => format!(", {n} second hit{}", if n > 1 { "s" } else { "" }),
                    },
                    if i.overloaded { ", overloaded" } else { "" }
                ),
                x_label: "time (ms)".into(),
                y_label: "force (N)".into(),
                x_axis: Axis::Linear,
                series: vec![
                    Series::line("recorded", self.span(a, b, &self.force_n, 1e3)),
                    Series::line("force window", self.span(a, b, &self.window_n, 1e3)),
                ],
            },
            LineChart {
                title: format!(
                    "Removed by the window: the channel's noise ({:.3} N robust deviation)",
                    i.noise_n
                ),
                x_label: "time (s)".into(),
                y_label: "force (N)".into(),
                x_axis: Axis::Linear,
                series: vec![Series::line(
                    "recorded − window",
                    self.span(t0, t1, &removed, 1.0),
                )],
            },
        ]
    }

    /// Figure 5-3: the tip's simulated deflection from the record's start,
    /// with the force as recorded and windowed; below it, the time before
    /// the impact, where the recorded force's noise moves the beam (the
    /// paper's figure shows this response before the impact).
    pub fn tip_charts(&self, figure_s: f64) -> Vec<LineChart> {
        let (a, b) = (self.time_s[0], self.window_start_s() + figure_s);
        let before = self.time_s[self.impact.onset.saturating_sub(1)];
        let curves = |from: f64, to: f64| {
            vec![
                Series::line(
                    "force as recorded",
                    self.span(from, to, &self.raw.tip_m, 1.0),
                )
                .scaled_y(1e3),
                Series::line(
                    "force window",
                    self.span(from, to, &self.windowed.tip_m, 1.0),
                )
                .scaled_y(1e3),
            ]
        };
        vec![
            LineChart {
                title: format!("Simulated tip deflection, {}", self.stem()),
                x_label: "time (s)".into(),
                y_label: "deflection (mm)".into(),
                x_axis: Axis::Linear,
                series: curves(a, b),
            },
            LineChart {
                title: "Before the impact".into(),
                x_label: "time (s)".into(),
                y_label: "deflection (mm)".into(),
                x_axis: Axis::Linear,
                series: curves(a, before),
            },
        ]
    }

    fn window_start_s(&self) -> f64 {
        self.comparisons
            .first()
            .map_or(self.time_s[self.impact.onset], |c| self.time_s[c.from])
    }

    /// The lowest modes' parts of the tip's deflection.
    pub fn contribution_chart(&self, figure_s: f64) -> LineChart {
        let (a, b) = (self.window_start_s(), self.window_start_s() + figure_s);
        LineChart {
            title: format!("Modal contributions to the tip, {}", self.stem()),
            x_label: "time (s)".into(),
            y_label: "deflection (mm)".into(),
            x_axis: Axis::Linear,
            series: self
                .contributions
                .iter()
                .zip(&self.shares)
                .map(|(v, s)| {
                    Series::line(
                        &format!("mode {} ({:.1} Hz)", s.mode, s.freq_hz),
                        self.span(a, b, v, 1.0),
                    )
                    .scaled_y(1e3)
                })
                .collect(),
        }
    }

    /// Each measured response against the windowed simulation scaled by
    /// its least-squares sensitivity.
    pub fn comparison_charts(&self, figure_s: f64) -> Vec<(String, LineChart)> {
        self.measured
            .iter()
            .zip(&self.comparisons)
            .enumerate()
            .map(|(k, ((column, unit, values), c))| {
                let (a, b) = (self.time_s[c.from], self.time_s[c.from] + figure_s);
                let sim: Vec<f64> = self
                    .windowed
                    .of(c.measures, k)
                    .iter()
                    .map(|v| v * c.windowed.scale)
                    .collect();
                let chart = LineChart {
                    title: format!(
                        "{column}, {}: measured and simulated ({:.3e} {unit}/{}, error {:.1} %)",
                        self.stem(),
                        c.windowed.scale,
                        model_unit(c.measures),
                        100.0 * c.windowed.relative_error
                    ),
                    x_label: "time (s)".into(),
                    y_label: format!("{column} ({unit})"),
                    x_axis: Axis::Linear,
                    series: vec![
                        Series::line("measured", self.span(a, b, values, 1.0)),
                        Series::line("simulated, scaled", self.span(a, b, &sim, 1.0)),
                    ],
                };
                (column.clone(), chart)
            })
            .collect()
    }
}

/// The simulations of every record on the flexible modes of `beam` (those
/// the damping fit was made on), damped as `cfg.damping` says (`fit` for
/// the fitted damping).
pub fn simulate_records(
    beam: &crate::beam::piezo::Beam,
    cfg: &DuhamelConfig,
    fit: Option<&dyn FittedModes>,
    records: &[HammerRecord],
) -> Result<Vec<Simulation>> {
    cfg.validate()?;
    if records.is_empty() {
        // Nothing to simulate, so no damping to find (a fitted one may not
        // exist when the lab has measured nothing yet).
        return Ok(Vec::new());
    }
    let (omega, shapes) = beam.flexible_modes();
    let damped = damped_modes(&omega, cfg, fit)?;
    let hm = HammerModel::new(beam.model, &shapes, damped, beam.piezo)?;
    records.iter().map(|r| simulate(&hm, r, cfg)).collect()
}

/// Which copies beside Parquet a simulation's histories are published in:
/// MCAP (and, with `duhamel.history_csv`, CSV) up to
/// `duhamel.csv_mcap_max_samples`, since a CSV of a million samples is
/// several times the record and past what spreadsheets open; Parquet holds
/// every history whole.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HistoryFormats {
    pub mcap: bool,
    pub csv: bool,
}

impl HistoryFormats {
    pub fn of(sim: &Simulation, cfg: &DuhamelConfig) -> Self {
        let small = sim.time_s.len() <= cfg.csv_mcap_max_samples;
        HistoryFormats {
            mcap: small,
            csv: cfg.history_csv && small,
        }
    }

    /// The files the histories of the record `file` are written to.
    pub fn files(&self, file: &str) -> Vec<String> {
        use crate::output::names;
        let (sim, modes) = (names::simulation(file), names::modal_contributions(file));
        let mut files = vec![format!("{sim}.parquet"), format!("{modes}.parquet")];
        if self.csv {
            files.extend([format!("{sim}.csv"), format!("{modes}.csv")]);
        }
        if self.mcap {
            files.push(format!("{sim}.mcap"));
        }
        files
    }
}

/// What the `duhamel` stage publishes of one simulation.
pub struct SimulationOutputs {
    /// Tables published as CSV and Parquet.
    pub tables: Vec<Table>,
    /// Tables published as Parquet alone (too long for CSV).
    pub parquet: Vec<Table>,
    pub recording: Option<crate::output::table::Recording>,
    /// Figures by published name, each a stack of panels.
    pub figures: Vec<(String, Vec<LineChart>)>,
}

impl Simulation {
    /// Its histories in the formats [`HistoryFormats`] picks, and its
    /// figures.
    pub fn outputs(&self, cfg: &DuhamelConfig) -> Result<SimulationOutputs> {
        use crate::output::names;
        let formats = HistoryFormats::of(self, cfg);
        let histories = self.table(&names::simulation(&self.file));
        let recording = match formats.mcap {
            true => Some(
                crate::output::table::Recording::of_time_table(&histories).ok_or_else(|| {
                    Error::numerical(
                        "the MCAP recording",
                        format!("{} is not a time table", histories.name),
                    )
                })?,
            ),
            false => None,
        };
        let tables = vec![
            histories,
            self.contribution_table(&names::modal_contributions(&self.file)),
        ];
        let (tables, parquet) = if formats.csv {
            (tables, Vec::new())
        } else {
            (Vec::new(), tables)
        };
        Ok(SimulationOutputs {
            tables,
            parquet,
            recording,
            figures: self.figures(cfg.figure_s),
        })
    }

    /// The stage's summary of it, with the files its histories are in.
    pub fn published_summary(&self, cfg: &DuhamelConfig) -> SimulationSummary {
        SimulationSummary {
            history_files: HistoryFormats::of(self, cfg).files(&self.file),
            ..self.summary()
        }
    }

    /// Every figure of the simulation, by published name: force, tip,
    /// modal contributions, and each measured response against the model.
    pub fn figures(&self, figure_s: f64) -> Vec<(String, Vec<LineChart>)> {
        use crate::output::names;
        let file = &self.file;
        let mut figures = vec![
            (names::force(file), self.force_charts()),
            (names::tip(file), self.tip_charts(figure_s)),
            (
                names::modal_contributions(file),
                vec![self.contribution_chart(figure_s)],
            ),
        ];
        for (column, chart) in self.comparison_charts(figure_s) {
            figures.push((names::recorded_response(&column, file), vec![chart]));
        }
        figures
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::RayleighDamping;
    use crate::fitting::damping::Params;

    #[test]
    fn a_point_acceleration_is_the_derivative_of_its_velocity() {
        // Two modes under a 1 ms sin² pulse: the acceleration from the
        // modal equations against the exact velocity. The kernel takes the
        // force as straight between samples, so the acceleration is too
        // (its direct term is the force), and the velocity's central
        // difference is the trapezoid mean (a[k−1] + 2a[k] + a[k+1])/4,
        // exact for the direct term and within h²ω²/12 ≈ 1.1e-4 for the
        // 300 Hz mode.
        let modes = [
            Mode {
                omega: 2.0 * PI * 40.0,
                zeta: 0.02,
            },
            Mode {
                omega: 2.0 * PI * 300.0,
                zeta: 0.01,
            },
        ];
        let (w, h) = ([0.7, -0.4], 1.0 / 51_200.0);
        let force: Vec<f64> = (0..4096)
            .map(|k| {
                let u = (k as f64 * h - 0.005) / 1e-3;
                if (0.0..=1.0).contains(&u) {
                    50.0 * (PI * u).sin().powi(2)
                } else {
                    0.0
                }
            })
            .collect();
        let a = point_motion(&modes, &w, Motion::Acceleration, h, &force);
        let v = point_motion(&modes, &w, Motion::Velocity, h, &force);
        let peak = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for k in 1..force.len() - 1 {
            let derivative = (v[k + 1] - v[k - 1]) / (2.0 * h);
            let mean = (a[k - 1] + 2.0 * a[k] + a[k + 1]) / 4.0;
            crate::assert_close!(mean, derivative, abs = 2e-4 * peak, "sample {k}");
        }
        assert_eq!(point_motion(&modes, &w, Motion::Velocity, h, &force), v);
    }
    use crate::beam::fem::{self, BeamConfig};
    use crate::beam::modal::{self, ModalConfig};
    use crate::beam::piezo;
    use crate::formats::hammer::Signal;
    use crate::output::table::Recording;

    struct Beam {
        model: FemModel,
        omega: Vec<f64>,
        shapes: faer::Mat<f64>,
    }

    impl Beam {
        /// The hammer model of this beam with the damping `cfg` asks for.
        fn hammer(&self, cfg: &DuhamelConfig) -> HammerModel<'_> {
            let modes = damped_modes(&self.omega, cfg, None).unwrap();
            HammerModel::new(
                &self.model,
                &self.shapes,
                modes,
                &PiezoConfig::pzt5a_at_root(),
            )
            .unwrap()
        }
    }

    fn beam() -> Beam {
        let model = fem::run(&BeamConfig::paper(20)).unwrap();
        let modes = modal::run(&model, &ModalConfig::default()).unwrap();
        let bare = piezo::Beam {
            model: &model,
            modes: &modes,
            piezo: &PiezoConfig::pzt5a_at_root(),
            bonded: None,
        };
        let (omega, shapes) = bare.flexible_modes();
        Beam {
            model,
            omega,
            shapes,
        }
    }

    /// A 1 ms half-sine of 100 N at 25.6 kHz after 10 ms, on a small
    /// deterministic noise, with the given response columns.
    fn record(impact_m: f64, responses: Vec<Signal>) -> HammerRecord {
        let h = 1.0 / 25_600.0;
        let n = 6400;
        let force_n = (0..n)
            .map(|k| {
                let u = (k as f64 * h - 0.01) / 1e-3;
                let pulse = if (0.0..=1.0).contains(&u) {
                    100.0 * (PI * u).sin()
                } else {
                    0.0
                };
                pulse + 0.02 * (((k * 7919) % 13) as f64 - 6.0)
            })
            .collect();
        HammerRecord {
            file: "hammer/test.csv".into(),
            impact_m,
            start_s: 0.0,
            interval_s: h,
            time_s: (0..n).map(|k| k as f64 * h).collect(),
            force_n,
            responses,
        }
    }

    #[test]
    fn a_point_response_is_the_modal_sum_at_that_point() {
        let b = beam();
        let cfg = DuhamelConfig {
            damping: ModalDamping::Rayleigh(RayleighDamping {
                alpha1_per_s: 1.5,
                alpha2_s: 2e-6,
            }),
            modes: Some(6),
            ..DuhamelConfig::default()
        };
        let modes = damped_modes(&b.omega, &cfg, None).unwrap();
        let piezo = PiezoConfig::pzt5a_at_root();
        let hm = HammerModel::new(&b.model, &b.shapes, modes.clone(), &piezo).unwrap();
        let r = record(0.33, Vec::new());
        let sim = simulate(&hm, &r, &cfg).unwrap();
        // Reference: each mode's own history, mapped back to the degrees
        // of freedom, and the field evaluated at the tip and across the pair.
        let n = r.force_n.len();
        let at = hm.at(0.33);
        let mut q = vec![vec![0.0; b.model.dofs()]; n];
        for (i, &mode) in modes.iter().enumerate() {
            let (x, _) = modal_response(mode, r.interval_s, &sim.window_n);
            for k in 0..n {
                for (dof, qk) in q[k].iter_mut().enumerate() {
                    *qk += b.shapes[(dof, i)] * at[i] * x[k];
                }
            }
        }
        let pair = &piezo.pairs[0];
        let peak = sim
            .windowed
            .tip_m
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let peak_sensor = sim
            .windowed
            .sensor_rad
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        for k in (0..n).step_by(97) {
            let tip = b.model.deflection(&q[k], 0.33).value;
            let slope = b
                .model
                .deflection(&q[k], pair.start_m + pair.length_m)
                .slope
                - b.model.deflection(&q[k], pair.start_m).slope;
            crate::assert_close!(sim.windowed.tip_m[k], tip, abs = 1e-12 * peak, "k={k}");
            crate::assert_close!(
                sim.windowed.sensor_rad[k],
                slope,
                abs = 1e-12 * peak_sensor,
                "k={k}"
            );
        }
        // With every mode shown, the contributions add up to the tip.
        let all = simulate(
            &hm,
            &r,
            &DuhamelConfig {
                shown_modes: 6,
                ..cfg
            },
        )
        .unwrap();
        assert_eq!(all.contributions.len(), 6);
        for k in (0..n).step_by(89) {
            let sum: f64 = all.contributions.iter().map(|c| c[k]).sum();
            crate::assert_close!(sum, sim.windowed.tip_m[k], abs = 1e-12 * peak, "k={k}");
        }
    }

    #[test]
    fn the_window_removes_response_before_the_impact() {
        let b = beam();
        let cfg = DuhamelConfig {
            damping: ModalDamping::Undamped,
            ..DuhamelConfig::default()
        };
        let hm = b.hammer(&cfg);
        let sim = simulate(&hm, &record(0.3, Vec::new()), &cfg).unwrap();
        let s = sim.summary();
        assert!(
            s.pre_impact_rms_m > 0.0,
            "hammer noise moves the raw simulation"
        );
        let from = window_start(&sim.impact, &cfg.impact, 1.0 / 25_600.0);
        assert!(sim.windowed.tip_m[..from].iter().all(|&v| v == 0.0));
        crate::assert_close!(s.onset_s, 0.01, abs = 2.0 / 25_600.0, "{}", s.onset_s);
        // The pulse dominates: the two simulations agree to the noise's share.
        crate::assert_close!(s.tip_peak_m, s.tip_peak_windowed_m, rel = 0.05);
    }

    #[test]
    fn a_measured_response_is_matched_with_its_sensitivity() {
        let b = beam();
        let cfg = DuhamelConfig {
            damping: ModalDamping::Ratios(vec![0.01; 21]),
            ..DuhamelConfig::default()
        };
        let hm = b.hammer(&cfg);
        // A "measurement" made of the simulation itself at 150 V/rad: the
        // comparison returns that sensitivity and no error.
        let clean = simulate(&hm, &record(0.32, Vec::new()), &cfg).unwrap();
        let volts: Vec<f64> = clean
            .windowed
            .sensor_rad
            .iter()
            .map(|v| 150.0 * v)
            .collect();
        let r = record(
            0.32,
            vec![Signal {
                name: "sensor_V".into(),
                unit: "V".into(),
                measures: Measures::Sensor,
                at_m: None,
                values: volts,
            }],
        );
        let sim = simulate(&hm, &r, &cfg).unwrap();
        let c = &sim.comparisons[0];
        crate::assert_close!(c.windowed.scale, 150.0, rel = 1e-12, "{c:?}");
        assert!(c.windowed.relative_error < 1e-10, "{c:?}");
        crate::assert_close!(c.windowed.correlation, 1.0, abs = 1e-12);
        assert!(c.raw.relative_error > c.windowed.relative_error);
        assert_eq!(c.clipped, 0);
        // The same measurement through a converter that overloads at 60 %
        // of the peak: its flat tops are left out, and what is left still
        // gives the sensitivity.
        let top = 0.6
            * r.responses[0]
                .values
                .iter()
                .fold(0.0f64, |a, v| a.max(v.abs()));
        let mut clipped = r.clone();
        clipped.responses[0]
            .values
            .iter_mut()
            .for_each(|v| *v = v.clamp(-top, top));
        let c = &simulate(&hm, &clipped, &cfg).unwrap().comparisons[0];
        assert!(c.clipped > 10, "{c:?}");
        crate::assert_close!(c.windowed.scale, 150.0, rel = 1e-12, "{c:?}");
        let t = sim.table("sim");
        assert!(t.columns.iter().any(|c| c.name == "sensor_V_simulated"));
        let rec = Recording::of_time_table(&t).expect("a time table");
        assert_eq!(rec.channels.len(), t.columns.len() - 1);
        // A simulated column is kept in f32; its recording carries the
        // same values, exactly widened, not their shortest f32 decimals.
        let simulated = t
            .columns
            .iter()
            .position(|c| matches!(c.values, Values::F32(_)));
        let k = simulated.expect("simulated in f32");
        let Values::F32(v) = &t.columns[k].values else {
            unreachable!()
        };
        assert!(
            rec.channels[k - 1]
                .values
                .iter()
                .zip(v)
                .all(|(a, b)| *a == f64::from(*b))
        );
    }

    #[test]
    fn bad_settings_and_records_are_refused_by_name() {
        let b = beam();
        let e = |cfg: DuhamelConfig| damped_modes(&b.omega, &cfg, None).unwrap_err().to_string();
        assert!(e(DuhamelConfig::default()).contains("duhamel.damping"));
        assert!(
            e(DuhamelConfig {
                damping: ModalDamping::Undamped,
                modes: Some(99),
                ..DuhamelConfig::default()
            })
            .contains("duhamel.modes")
        );
        assert!(
            e(DuhamelConfig {
                damping: ModalDamping::Ratios(vec![0.01, -0.1]),
                modes: Some(2),
                ..DuhamelConfig::default()
            })
            .contains("duhamel.damping.ratios[1]")
        );
        assert!(
            e(DuhamelConfig {
                damping: ModalDamping::Ratios(vec![0.01]),
                modes: Some(2),
                ..DuhamelConfig::default()
            })
            .contains("one per simulated mode")
        );
        let cfg = DuhamelConfig {
            damping: ModalDamping::Undamped,
            ..DuhamelConfig::default()
        };
        let hm = b.hammer(&cfg);
        let dead = record(
            0.32,
            vec![Signal {
                name: "sensor_V".into(),
                unit: "V".into(),
                measures: Measures::Sensor,
                at_m: None,
                values: vec![0.0; 6400],
            }],
        );
        let msg = simulate(&hm, &dead, &cfg).unwrap_err().to_string();
        assert!(
            msg.contains("hammer/test.csv") && msg.contains("sensor_V"),
            "{msg}"
        );
        // An impact at the clamped root moves no mode.
        let msg = simulate(
            &hm,
            &record(
                0.0,
                vec![Signal {
                    name: "sensor_V".into(),
                    unit: "V".into(),
                    measures: Measures::Sensor,
                    at_m: None,
                    values: vec![1.0; 6400],
                }],
            ),
            &cfg,
        )
        .unwrap_err()
        .to_string();
        assert!(
            msg.contains("impact_m") && msg.contains("clamped root"),
            "{msg}"
        );
    }

    #[test]
    fn fitted_modes_are_the_fits_frequencies_and_rayleigh_ratios() {
        let b = beam();
        let p = Params {
            rayleigh: RayleighDamping {
                alpha1_per_s: 1.5,
                alpha2_s: 2e-6,
            },
            gain: 1.0,
            point_gain: None,
            stiffness_scale: 1.04,
            mode_scales: vec![(1, 0.98)],
            residual: 0.0,
        };
        let modes = damped_modes(&b.omega, &DuhamelConfig::default(), Some(&p)).unwrap();
        for (i, m) in modes.iter().enumerate() {
            let k: f64 = if i == 1 { 0.98 } else { 1.04 };
            let w = k.sqrt() * b.omega[i];
            crate::assert_close!(m.omega, w, rel = 1e-15);
            // The modal damping α1 + α2·kω² is 2ζω of the fitted mode.
            let c = 1.5 + 2e-6 * k * b.omega[i].powi(2);
            crate::assert_close!(2.0 * m.zeta * m.omega, c, rel = 1e-14);
        }
    }
}
