//! The `validate` stage (paper §9): the fitted model (its modes and the
//! damping fit's upper residual beside them), closed by the gain the lab
//! actually applied and through the same sensor chain, against each
//! measured frequency response, bin by bin on the measured grid.
//!
//! For every measurement: the RMS dB error over the band and at the
//! measured resonances. For a closed loop also, per mode, the measured and
//! the predicted peak reduction against its open-loop partner (the
//! open-loop measurement on the same grid, else the first one), and the
//! H∞ reduction achieved over the band against the one the design asked
//! for. Open loops give the baseline: the fitted model against its own
//! data (the paper's 5.03 dB).

use crate::control::hinf::design::DesignLoop;
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::dynamics::SensorChain;
use crate::error::{Error, Result};
use crate::fitting::damping::find_peaks;
use crate::formats::response::{FrequencyResponse, Role};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use faer::c64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Resonances must rise this far above their valleys, dB.
const PROMINENCE_DB: f64 = 6.0;

/// A peak's measured and predicted reduction by the feedback.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PeakReduction {
    pub freq_hz: f64,
    pub measured_db: f64,
    pub predicted_db: f64,
}

/// One measurement against the model.
///
/// The curves are the stage's tables and figures; its value, what
/// downstream stages read, leaves them out (they come back empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    pub file: String,
    pub role: Role,
    /// The gain the lab applied (closed loops).
    pub gain: Option<f64>,
    #[serde(skip_serializing, default)]
    pub freq_hz: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub measured_db: Vec<f64>,
    #[serde(skip_serializing, default)]
    pub model_db: Vec<f64>,
    /// The model's open loop on the same grid (for the figures).
    #[serde(skip_serializing, default)]
    pub model_open_db: Vec<f64>,
    pub rms_db: f64,
    pub rms_db_peaks: f64,
    /// Closed loops: the open-loop measurement compared with.
    pub open_loop_file: Option<String>,
    #[serde(skip_serializing, default)]
    pub open_loop_db: Option<Vec<f64>>,
    pub peaks: Vec<PeakReduction>,
    /// `1 − max|CL|/max|OL|` over the band, measured and predicted.
    pub hinf_reduction_measured: Option<f64>,
    pub hinf_reduction_predicted: Option<f64>,
}

/// The result of the `validate` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Validations {
    pub measurements: Vec<Validation>,
    /// The reduction the design asked for (`gains.reductions`), if any.
    pub reduction_asked: Option<f64>,
}

/// One measurement in the `validate` stage's summary.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ValidationSummary<'a> {
    pub file: &'a str,
    pub role: Role,
    pub gain: Option<f64>,
    pub rms_db: f64,
    pub rms_db_peaks: f64,
    pub open_loop_file: Option<&'a str>,
    pub peaks: &'a [PeakReduction],
    pub hinf_reduction_measured: Option<f64>,
    pub hinf_reduction_predicted: Option<f64>,
    /// The reduction the design asked for (closed loops).
    pub hinf_reduction_asked: Option<f64>,
}

impl Validations {
    pub fn summary(&self) -> Vec<ValidationSummary<'_>> {
        self.measurements
            .iter()
            .map(|m| ValidationSummary {
                file: &m.file,
                role: m.role,
                gain: m.gain,
                rms_db: m.rms_db,
                rms_db_peaks: m.rms_db_peaks,
                open_loop_file: m.open_loop_file.as_deref(),
                peaks: &m.peaks,
                hinf_reduction_measured: m.hinf_reduction_measured,
                hinf_reduction_predicted: m.hinf_reduction_predicted,
                hinf_reduction_asked: (m.role == Role::ClosedLoop)
                    .then_some(self.reduction_asked)
                    .flatten(),
            })
            .collect()
    }
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for x in v {
        sum += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

/// The first pair's fitted loop closed by `gain` on `freq`, dB: the modal
/// sum and the fit's upper residual `residual` beside it, through the chain
/// (`s` and `lag`), `T/(1 + gT)`.
fn model_db(
    (l, residual): (&ModalLoop, f64),
    gain: f64,
    lag: &Lag,
    r: &FrequencyResponse,
    freq: &[f64],
) -> Vec<f64> {
    let decay = r.exponential_window_s.map_or(0.0, |t| 1.0 / t);
    freq.iter()
        .map(|&f| {
            let s = c64::new(decay, 2.0 * PI * f);
            let t = s * (l.receptance(s, 0, 0) + residual) * lag.value(s);
            let closed = t / (t * gain + 1.0);
            20.0 * closed.norm().log10()
        })
        .collect()
}

fn same_grid(a: &FrequencyResponse, b: &FrequencyResponse) -> bool {
    a.freq_hz.len() == b.freq_hz.len()
        && a.freq_hz
            .iter()
            .zip(&b.freq_hz)
            .all(|(x, y)| (x - y).abs() <= 1e-9 * x.abs().max(1.0))
}

/// Runs the `validate` stage: the first pair's fitted loop `l` (loop
/// units, with the damping fit's upper residual) against every
/// measurement in `responses`.
pub fn validate(
    l: &DesignLoop,
    chain_cfg: &SensorChain,
    responses: &[FrequencyResponse],
    reduction_asked: Option<f64>,
) -> Result<Validations> {
    let first = (&l.plant, l.upper_residual);
    // The chain's lag, computed once for every bin of every measurement.
    let lag = Lag::of(chain_cfg).unwrap_or_default();
    let mut out = Vec::new();
    // The bins above 0 Hz (a DC line has no magnitude in dB to compare).
    let positive = |r: &FrequencyResponse, v: &[f64]| -> Vec<f64> {
        r.freq_hz
            .iter()
            .zip(v)
            .filter(|(f, _)| **f > 0.0)
            .map(|(_, v)| *v)
            .collect()
    };
    for r in responses {
        let Some(measured_db) = r.magnitude_db() else {
            continue;
        };
        let freq = positive(r, &r.freq_hz);
        let measured_db = positive(r, &measured_db);
        // A zero magnitude (−∞ dB, below the instrument's floor) is data
        // the tables carry, but no dB error can be taken to it: the RMS
        // leaves such bins out. NaN or +∞ never come from a reader.
        if let Some(k) = measured_db
            .iter()
            .position(|v| v.is_nan() || *v == f64::INFINITY)
        {
            return Err(Error::data(
                &r.file,
                format!("point {k}"),
                format!("magnitude {} dB", measured_db[k]),
                "a finite magnitude, or −∞ dB for a zero one",
            ));
        }
        let gain = match r.role {
            Role::OpenLoop => 0.0,
            Role::ClosedLoop => r.gain.ok_or_else(|| {
                Error::invalid(
                    "response.gain",
                    format!("absent for the closed loop {}", r.file),
                    "the gain the lab applied",
                )
            })?,
        };
        let model = model_db(first, gain, &lag, r, &freq);
        let model_open = if gain == 0.0 {
            model.clone()
        } else {
            model_db(first, 0.0, &lag, r, &freq)
        };
        let peaks_at = find_peaks(&measured_db, PROMINENCE_DB);
        let error = |k: usize| measured_db[k] - model[k];
        let compared = (0..freq.len()).filter(|&k| measured_db[k].is_finite());
        let rms_db = rms(compared.map(error));
        let rms_db_peaks = rms(peaks_at.iter().map(|&k| error(k)));
        let mut v = Validation {
            file: r.file.clone(),
            role: r.role,
            gain: r.gain,
            freq_hz: freq.clone(),
            measured_db: measured_db.clone(),
            model_db: model.clone(),
            model_open_db: model_open.clone(),
            rms_db,
            rms_db_peaks,
            open_loop_file: None,
            open_loop_db: None,
            peaks: Vec::new(),
            hinf_reduction_measured: None,
            hinf_reduction_predicted: None,
        };
        if r.role == Role::ClosedLoop {
            let open = responses
                .iter()
                .filter(|o| o.role == Role::OpenLoop && o.magnitude_db().is_some())
                .find(|o| same_grid(o, r) && o.exponential_window_s == r.exponential_window_s);
            if let Some(o) = open {
                let ol = positive(o, &o.magnitude_db().expect("filtered on magnitudes"));
                // Per resonance of the open loop: the closed loop's
                // highest point within ±3 % of its frequency.
                let around = |db: &[f64], k: usize| {
                    let f0 = freq[k];
                    (0..db.len())
                        .filter(|&j| (freq[j] / f0 - 1.0).abs() <= 0.03)
                        .map(|j| db[j])
                        .fold(f64::MIN, f64::max)
                };
                v.peaks = find_peaks(&ol, PROMINENCE_DB)
                    .into_iter()
                    .map(|k| PeakReduction {
                        freq_hz: freq[k],
                        measured_db: ol[k] - around(&measured_db, k),
                        predicted_db: around(&model_open, k) - around(&model, k),
                    })
                    .collect();
                let top = |db: &[f64]| db.iter().fold(f64::MIN, |a, &b| a.max(b));
                let reduction =
                    |cl: &[f64], ol: &[f64]| 1.0 - 10f64.powf((top(cl) - top(ol)) / 20.0);
                v.hinf_reduction_measured = Some(reduction(&measured_db, &ol));
                v.hinf_reduction_predicted = Some(reduction(&model, &model_open));
                v.open_loop_file = Some(o.file.clone());
                v.open_loop_db = Some(ol);
            }
        }
        out.push(v);
    }
    // No measurement yet is no error (a design on assumed damping comes
    // before the lab's); measurements none of which has a magnitude are.
    if out.is_empty() && !responses.is_empty() {
        return Err(Error::invalid(
            "response",
            "no measurement with a magnitude",
            "at least one analyzer measurement to validate against",
        ));
    }
    Ok(Validations {
        measurements: out,
        reduction_asked,
    })
}

impl Validation {
    /// `freq_hz, measured_db, model_db, model_open_db[, measured_open_db]`.
    pub fn table(&self, name: &str) -> Table {
        let mut t = Table::new(name)
            .with("freq_hz", Some("Hz"), Values::F64(self.freq_hz.clone()))
            .with(
                "measured_db",
                Some("dB"),
                Values::F64(self.measured_db.clone()),
            )
            .with("model_db", Some("dB"), Values::F64(self.model_db.clone()))
            .with(
                "model_open_db",
                Some("dB"),
                Values::F64(self.model_open_db.clone()),
            );
        if let Some(o) = &self.open_loop_db {
            t = t.with("measured_open_db", Some("dB"), Values::F64(o.clone()));
        }
        t
    }

    /// Figures 9-7 and 9-8: measured and computed, open and closed, on one axis.
    pub fn chart(&self) -> LineChart {
        // A zero magnitude's −∞ dB has no place on the axis: a gap.
        let line = |v: &[f64]| {
            self.freq_hz
                .iter()
                .copied()
                .zip(v.iter().copied())
                .filter(|(_, db)| db.is_finite())
                .collect()
        };
        let mut series = Vec::new();
        if let Some(o) = &self.open_loop_db {
            series.push(Series::line("measured open loop", line(o)));
        }
        let what = match self.role {
            Role::OpenLoop => "open loop",
            Role::ClosedLoop => "closed loop",
        };
        series.push(Series::line(
            &format!("measured {what}"),
            line(&self.measured_db),
        ));
        if self.role == Role::ClosedLoop {
            series.push(Series::line(
                "computed open loop",
                line(&self.model_open_db),
            ));
        }
        series.push(Series::line(
            &format!("computed {what}"),
            line(&self.model_db),
        ));
        LineChart {
            title: format!(
                "{}: measured and computed{} (RMS {:.2} dB)",
                self.file,
                self.gain.map_or(String::new(), |g| format!(", G = {g:.6}")),
                self.rms_db
            ),
            x_label: "frequency (Hz)".into(),
            y_label: "magnitude (dB)".into(),
            x_axis: Axis::Log,
            series,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::chain;
    use crate::dynamics::Mode;
    use crate::formats::response::ResponseValues;
    use faer::Mat;

    /// `l` as the validation's loop: loop units, no residual.
    fn fitted(l: &ModalLoop) -> DesignLoop {
        DesignLoop {
            plant: l.clone(),
            scale: 1.0,
            upper_residual: 0.0,
        }
    }

    fn chain() -> SensorChain {
        SensorChain::paper()
    }

    fn loop_() -> ModalLoop {
        crate::testing::six_mode_loop(30.0)
    }

    /// A measurement made of the model itself, times `scale` (in dB, a
    /// constant offset).
    fn measured(l: &ModalLoop, role: Role, gain: f64, scale: f64) -> FrequencyResponse {
        let freq: Vec<f64> = (0..800)
            .map(|k| 5.0 * (1000f64).powf(k as f64 / 799.0))
            .collect();
        let g = Mat::from_fn(1, 1, |_, _| gain);
        let h: Vec<c64> = freq
            .iter()
            .map(|&f| {
                let lag = Lag::of(&chain()).unwrap();
                chain::closed_loop_through(l, g.as_ref(), &lag, 2.0 * PI * f)[(0, 0)] * scale
            })
            .collect();
        FrequencyResponse::complex(
            &format!("{role:?}.dat"),
            role,
            (role == Role::ClosedLoop).then_some(gain),
            freq,
            &h,
        )
    }

    #[test]
    fn the_model_validates_against_itself_and_an_offset_is_measured() {
        let l = loop_();
        let g = 0.002;
        let data = [
            measured(&l, Role::OpenLoop, 0.0, 1.0),
            measured(&l, Role::ClosedLoop, g, 1.0),
        ];
        let v = validate(&fitted(&l), &chain(), &data, Some(0.2)).unwrap();
        for m in &v.measurements {
            assert!(m.rms_db < 1e-9, "{}: {}", m.file, m.rms_db);
        }
        let cl = &v.measurements[1];
        assert_eq!(cl.open_loop_file.as_deref(), Some("OpenLoop.dat"));
        assert!(!cl.peaks.is_empty());
        for p in &cl.peaks {
            crate::assert_close!(p.measured_db, p.predicted_db, abs = 1e-9, "{p:?}");
        }
        let (m, p) = (
            cl.hinf_reduction_measured.unwrap(),
            cl.hinf_reduction_predicted.unwrap(),
        );
        assert!(m > 0.0, "{m} {p}");
        crate::assert_close!(m, p, abs = 1e-9);
        // A measurement 2× the model: 6.02 dB everywhere.
        let off = [measured(&l, Role::OpenLoop, 0.0, 2.0)];
        let v = validate(&fitted(&l), &chain(), &off, None).unwrap();
        crate::assert_close!(v.measurements[0].rms_db, 20.0 * 2f64.log10(), abs = 1e-9);
    }

    #[test]
    fn a_closed_loop_without_its_gain_is_refused() {
        let l = loop_();
        let mut r = measured(&l, Role::ClosedLoop, 0.002, 1.0);
        r.gain = None;
        let e = validate(&fitted(&l), &chain(), &[r], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("response.gain"), "{e}");
    }

    #[test]
    fn the_validation_closes_the_loop_with_the_fits_upper_residual() {
        // The lab's loop has a seventh mode far above the band (1000 times
        // its top), whose in-band share is its static compliance R = b²/ω²
        // (0.3 of the six modes') to a relative w²/ω² ≤ 1e-6. The fitted loop has six modes and R
        // beside them: the validation must match the lab's open and closed
        // loops to that order, where the modes alone miss the band.
        let six = loop_();
        let static_compliance: f64 = (0..6)
            .map(|i| (six.input[(i, 0)] / six.modes[i].omega).powi(2))
            .sum();
        let (omega, r) = (2.0 * PI * 5e6, 0.3 * static_compliance);
        let mut modes = six.modes.clone();
        modes.push(Mode { omega, zeta: 0.01 });
        let lab = ModalLoop::new(
            modes,
            Mat::from_fn(7, 1, |i, _| {
                if i < 6 {
                    six.input[(i, 0)]
                } else {
                    omega * r.sqrt()
                }
            }),
        )
        .unwrap();
        let data = [
            measured(&lab, Role::OpenLoop, 0.0, 1.0),
            measured(&lab, Role::ClosedLoop, 0.002, 1.0),
        ];
        let with = DesignLoop {
            upper_residual: r,
            ..fitted(&six)
        };
        let v = validate(&with, &chain(), &data, None).unwrap();
        for m in &v.measurements {
            assert!(
                m.rms_db < 1e-4,
                "{}: {} dB with the residual",
                m.file,
                m.rms_db
            );
        }
        let v = validate(&fitted(&six), &chain(), &data, None).unwrap();
        for m in &v.measurements {
            assert!(m.rms_db > 1.0, "{}: {} dB without", m.file, m.rms_db);
        }
    }

    #[test]
    fn a_zero_magnitude_bin_is_carried_and_left_out_of_the_error_and_the_figure() {
        let l = loop_();
        let mut r = measured(&l, Role::OpenLoop, 0.0, 1.0);
        if let ResponseValues::Complex { re, im } = &mut r.values {
            (re[100], im[100]) = (0.0, 0.0);
        }
        let v = validate(&fitted(&l), &chain(), &[r], None).unwrap();
        let m = &v.measurements[0];
        assert_eq!(m.measured_db[100], f64::NEG_INFINITY);
        assert!(m.rms_db < 1e-9, "{}", m.rms_db);
        // Its figure draws, with a gap at the zero.
        let chart = m.chart();
        assert_eq!(chart.series[0].points.len(), m.freq_hz.len() - 1);
        let forms = crate::output::figure::Forms::Screen;
        crate::output::figure::render("v", &chart, forms).unwrap();
    }
}
