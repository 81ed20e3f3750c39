//! What the `frf` stage publishes of a measurement point: a table of every
//! FRF with its coherence, the same as UFF dataset 58 (function type 4,
//! and type 6 for the coherence) so that other modal tools read them, a
//! figure of magnitude, phase and coherence, and a summary with every
//! hit's screening.

use super::{HitScreening, PointFrfs};
use crate::formats::response::ResponseValues;
use crate::formats::uff;
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::names::output_stem;
use crate::output::table::{Table, Values};
use serde::Serialize;

/// Real and imaginary parts. Estimates are always complex; a real trace
/// (which no estimate makes) reads as its values with no imaginary part,
/// so every column keeps the lines' length.
fn re_im(values: &ResponseValues) -> (Vec<f64>, Vec<f64>) {
    match values {
        ResponseValues::Complex { re, im } => (re.clone(), im.clone()),
        ResponseValues::Real { values, .. } => (values.clone(), vec![0.0; values.len()]),
    }
}

/// `freq_hz`, then `<channel>_re`, `_im` and `_coherence` per response.
pub fn table(p: &PointFrfs) -> Table {
    let freq = p
        .frfs
        .first()
        .map_or_else(Vec::new, |f| f.response.freq_hz.clone());
    let mut t = Table::new(&crate::output::names::frf(&p.point)).with(
        "freq_hz",
        Some("Hz"),
        Values::F64(freq),
    );
    for f in &p.frfs {
        let (re, im) = re_im(&f.response.values);
        let unit = f.response.quantity.as_deref();
        let name = output_stem(&f.channel);
        t = t.with(&format!("{name}_re"), unit, Values::F64(re)).with(
            &format!("{name}_im"),
            unit,
            Values::F64(im),
        );
        if !f.coherence.is_empty() {
            t = t.with(
                &format!("{name}_coherence"),
                None,
                Values::F64(f.coherence.clone()),
            );
        }
    }
    t
}

/// How an FRF came about, for its UFF ID line: `H1 of 5 hits, force at
/// 0.08 m`, or `analyzer FRF, force at 0.08 m`.
fn provenance(f: &super::HammerFrf, impact_m: f64) -> String {
    match f.estimator {
        Some(e) => format!("{} of {} hits, force at {impact_m} m", e.name(), f.averages),
        None => format!("analyzer FRF, force at {impact_m} m"),
    }
}

/// Every FRF of the point and its coherence as UFF 58 functions.
pub fn uff_functions(p: &PointFrfs) -> Vec<uff::Function> {
    let mut out = Vec::new();
    for f in &p.frfs {
        let (re, im) = re_im(&f.response.values);
        let unit = f.response.quantity.clone().unwrap_or_default();
        let ids = |what: &str| {
            vec![
                format!("{}: {} {what}", p.point, f.channel),
                provenance(f, p.impact_m),
                "NONE".into(),
                "NONE".into(),
                "NONE".into(),
            ]
        };
        let function = |function_type: i32,
                        ordinate_type: i32,
                        ids: Vec<String>,
                        im: Option<Vec<f64>>,
                        re: &[f64],
                        axes: [uff::AxisInfo; 2]| {
            let [numerator, denominator] = axes;
            uff::Function {
                ids,
                function_type,
                response: (f.channel.clone(), 2, 1),
                reference: (p.point.clone(), 1, 1),
                ordinate_type,
                even: true,
                abscissa: uff::AxisInfo::plain(18, "Frequency", "Hz"),
                numerator,
                denominator,
                x: f.response.freq_hz.clone(),
                re: re.to_vec(),
                im,
                binary: false,
                si_factors: None,
                line: 0,
            }
        };
        // The FRF's quantity is the response's unit over the force's
        // (`… / N`, see `hammer::estimate`); the numerator axis is the
        // response's alone.
        let response_unit = unit.strip_suffix(" / N").unwrap_or(&unit);
        let response = uff::AxisInfo::measured(f.measures, &f.channel, response_unit);
        let frf = [response, uff::AxisInfo::force()];
        out.push(function(4, 6, ids("FRF"), Some(im), &re, frf));
        if f.coherence.is_empty() {
            continue;
        }
        let coherence = [
            uff::AxisInfo::plain(1, "Coherence", ""),
            uff::AxisInfo::plain(1, "NONE", ""),
        ];
        out.push(function(
            6,
            4,
            ids("coherence"),
            None,
            &f.coherence,
            coherence,
        ));
    }
    out
}

/// Magnitude (dB), phase and coherence of every FRF of the point.
pub fn charts(p: &PointFrfs) -> Vec<LineChart> {
    let chart = |what: &str, y_label: &str, series: Vec<Series>| LineChart {
        title: format!("{} (force at {} m): {what}", p.point, p.impact_m),
        x_label: "frequency (Hz)".into(),
        y_label: y_label.into(),
        x_axis: Axis::Linear,
        series,
    };
    let per_frf = |value: &dyn Fn(f64, f64, usize) -> f64| -> Vec<Series> {
        p.frfs
            .iter()
            .map(|f| {
                let (re, im) = re_im(&f.response.values);
                let points = (1..f.response.freq_hz.len())
                    .map(|k| {
                        (
                            f.response.freq_hz[k],
                            value(re[k], im.get(k).copied().unwrap_or(0.0), k),
                        )
                    })
                    .collect();
                Series::line(&f.channel, points)
            })
            .collect()
    };
    let unit = p
        .frfs
        .first()
        .and_then(|f| f.response.quantity.clone())
        .unwrap_or_default();
    let coherence: Vec<Series> = p
        .frfs
        .iter()
        .filter(|f| !f.coherence.is_empty())
        .map(|f| {
            let points = (1..f.coherence.len())
                .map(|k| (f.response.freq_hz[k], f.coherence[k]))
                .collect();
            Series::line(&f.channel, points)
        })
        .collect();
    let mut charts = vec![
        chart(
            "magnitude",
            &format!("|H| (dB re 1 {unit})"),
            per_frf(&|r, i, _| 10.0 * (r * r + i * i).log10()),
        ),
        chart(
            "phase",
            "phase (deg)",
            per_frf(&|r, i, _| i.atan2(r).to_degrees()),
        ),
    ];
    if !coherence.is_empty() {
        charts.push(chart("coherence", "γ²", coherence));
    }
    charts
}

/// What the summary says of a point.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PointSummary {
    pub point: String,
    pub impact_m: f64,
    /// The stem of its table, UFF file and figure.
    pub outputs: String,
    pub hits: usize,
    pub accepted: usize,
    pub lines: usize,
    pub last_hz: f64,
    /// The hammer's usable band, Hz ([`PointFrfs::force_band_hz`]).
    pub force_band_hz: f64,
    pub exponential_window_s: Option<f64>,
    /// Per response: the lowest coherence in the band, and its median.
    pub coherence: Vec<(String, f64, f64)>,
    pub screening: Vec<HitScreening>,
}

impl PointFrfs {
    pub fn summary(&self) -> PointSummary {
        let coherence = self
            .frfs
            .iter()
            .filter(|f| !f.coherence.is_empty())
            .map(|f| {
                let mut c: Vec<f64> = f.coherence[1..].to_vec();
                c.sort_by(f64::total_cmp);
                let (low, median) = (
                    c.first().copied().unwrap_or(0.0),
                    c.get(c.len() / 2).copied().unwrap_or(0.0),
                );
                (f.channel.clone(), low, median)
            })
            .collect();
        let first = self.frfs.first();
        PointSummary {
            point: self.point.clone(),
            impact_m: self.impact_m,
            outputs: crate::output::names::frf(&self.point),
            hits: self.hits.len(),
            accepted: self.hits.iter().filter(|h| h.accepted).count(),
            lines: first.map_or(0, |f| f.response.freq_hz.len()),
            last_hz: first
                .and_then(|f| f.response.freq_hz.last().copied())
                .unwrap_or(0.0),
            force_band_hz: self.force_band_hz,
            exponential_window_s: first.and_then(|f| f.response.exponential_window_s),
            coherence,
            screening: self.hits.clone(),
        }
    }

    /// A warning per rejected hit, and one for the point's hits whose
    /// responses ring past the record's end.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for h in &self.hits {
            if !h.accepted {
                let why: Vec<String> = h.rejections.iter().map(|r| r.to_string()).collect();
                out.push(format!(
                    "{}: {} left out of the average ({})",
                    self.point,
                    h.record,
                    why.join("; ")
                ));
            }
        }
        let ringing: Vec<&HitScreening> = self
            .hits
            .iter()
            .filter(|h| !h.undecayed.is_empty())
            .collect();
        if let Some(first) = ringing.first() {
            out.push(format!(
                "{}: {} still ringing at the record's end in {} of {} hits (leakage smears the \
                 FRF near resonances); set frf.exponential_window_s to \"auto\" or a time \
                 constant",
                self.point,
                first.undecayed.join(", "),
                ringing.len(),
                self.hits.len()
            ));
        }
        out
    }
}

/// The warning that the automatic exponential window was applied.
pub fn auto_window_warning(tau_s: f64) -> String {
    format!(
        "responses ring past their records' end: every point's FRFs are estimated with an \
         exponential window of τ = {tau_s:.4} s (1 % at the shortest record's end), whose \
         added damping modal_id and the damping fit take back out; set \
         frf.exponential_window_s to choose τ, or to \"off\""
    )
}
