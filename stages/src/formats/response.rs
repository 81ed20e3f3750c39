//! Stage `response`: analyzer frequency responses, from whichever format the
//! lab saved, as one typed [`FrequencyResponse`] each.
//!
//! Formats: HP SDF ([`crate::formats::sdf`]), UFF 58/58b ([`crate::formats::uff`]), the HP
//! 35670A ASCII export (a `.TXT` of y values and a `.X` of abscissas, whose
//! display unit the config must state) and CSV (`freq_hz` with `mag_db`
//! `phase_deg` or `re`, `im`). The inventory in the config says what each
//! file is: open or closed loop, the gain applied, what a real trace holds.

use crate::error::{Error, Result};
use crate::formats::{sdf, uff};
use crate::output::table::{Table, Values};
use polars::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Cursor;

/// Whether a measurement was taken with the controller off or on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    OpenLoop,
    ClosedLoop,
}

/// The file's format; by default from its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    Sdf,
    Uff,
    HpAscii,
    Csv,
    /// A MATLAB MAT-file (level 5): a frequency vector and a response
    /// array, by variable name.
    Mat,
}

/// What a real-valued trace holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RealTrace {
    DbMagnitude,
    Magnitude,
    /// A power spectrum or squared magnitude (an analyzer's "Pwr Spec",
    /// V² peak): the magnitude is its square root.
    Power,
    PhaseDeg,
    Real,
    Imaginary,
}

impl RealTrace {
    /// The config and command-line names, in the order of the variants.
    pub const NAMES: &[&str] = &[
        "db_magnitude",
        "magnitude",
        "power",
        "phase_deg",
        "real",
        "imaginary",
    ];
    /// The CSV column that holds each, in the same order.
    const COLUMNS: &[&str] = &["mag_db", "magnitude", "power", "phase_deg", "re", "im"];
    const ALL: [RealTrace; 6] = [
        RealTrace::DbMagnitude,
        RealTrace::Magnitude,
        RealTrace::Power,
        RealTrace::PhaseDeg,
        RealTrace::Real,
        RealTrace::Imaginary,
    ];

    /// The trace a CSV column holds.
    pub fn from_column(column: &str) -> Option<RealTrace> {
        Self::COLUMNS
            .iter()
            .position(|c| *c == column)
            .map(|i| Self::ALL[i])
    }

    /// The CSV column this trace is written as, and its unit.
    pub fn column(self) -> (&'static str, Option<&'static str>) {
        let i = Self::ALL.iter().position(|t| *t == self).unwrap_or(0);
        let unit = match self {
            RealTrace::DbMagnitude => Some("dB"),
            RealTrace::PhaseDeg => Some("deg"),
            _ => None,
        };
        (Self::COLUMNS[i], unit)
    }

    /// Its config name (`db_magnitude`, …).
    pub fn name(self) -> &'static str {
        let i = Self::ALL.iter().position(|t| *t == self).unwrap_or(0);
        Self::NAMES[i]
    }

    /// The trace named `name` (`db_magnitude`, …), as the config spells it.
    pub fn from_name(name: &str) -> Option<RealTrace> {
        Self::NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| Self::ALL[i])
    }
}

/// One `[[response]]` entry of the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResponseConfig {
    /// The file, relative to the raw-data directory (for the HP ASCII
    /// export, the `.TXT`; its `.X` beside it is read too).
    pub file: String,
    pub role: Role,
    /// The feedback gain actually applied during a closed-loop measurement.
    #[serde(default)]
    pub gain: Option<f64>,
    #[serde(default)]
    pub format: Option<Format>,
    /// What a real-valued trace holds (required for the HP ASCII export).
    #[serde(default)]
    pub holds: Option<RealTrace>,
    /// Which trace (SDF) or dataset 58 (UFF) of the file, from 0.
    #[serde(default)]
    pub trace: usize,
    /// The measured quantity and its unit, e.g. "sensor V / actuator V".
    #[serde(default)]
    pub quantity: Option<String>,
    /// MAT-files: the variables of the frequencies (Hz) and of the
    /// response (a vector, or a matrix of frequencies × traces whose
    /// column `trace` is taken).
    #[serde(default)]
    pub variables: Option<MatVariables>,
}

/// The variable names a MAT-file response is read from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatVariables {
    #[serde(default = "default_freq_variable")]
    pub frequency: String,
    #[serde(default = "default_response_variable")]
    pub response: String,
}

fn default_freq_variable() -> String {
    "freq_hz".into()
}

fn default_response_variable() -> String {
    "frf".into()
}

impl Default for MatVariables {
    fn default() -> Self {
        MatVariables {
            frequency: default_freq_variable(),
            response: default_response_variable(),
        }
    }
}

impl ResponseConfig {
    /// A measurement in `file` with the given role and every optional key
    /// at its default.
    pub fn new(file: &str, role: Role) -> Self {
        ResponseConfig {
            file: file.to_owned(),
            role,
            gain: None,
            format: None,
            holds: None,
            trace: 0,
            quantity: None,
            variables: None,
        }
    }

    /// The format, stated or from the extension.
    pub fn format(&self) -> Result<Format> {
        if let Some(f) = self.format {
            return Ok(f);
        }
        let ext = self
            .file
            .rsplit_once('.')
            .map(|(_, e)| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("dat" | "sdf") => Ok(Format::Sdf),
            Some("uff" | "unv") => Ok(Format::Uff),
            Some("txt") => Ok(Format::HpAscii),
            Some("csv") => Ok(Format::Csv),
            Some("mat") => Ok(Format::Mat),
            _ => Err(Error::invalid(
                "response.format",
                format!("absent for {:?}", self.file),
                "sdf, uff, hp_ascii, csv or mat (or a file ending .dat, .sdf, .uff, .unv, .txt, \
                 .csv, .mat)",
            )),
        }
    }

    /// Checks the entry's keys on their own; `key` names it (`response[2]`).
    pub fn validate(&self, key: &str) -> Result<()> {
        self.format().map_err(|e| match e {
            Error::InvalidParameter {
                found, expected, ..
            } => Error::InvalidParameter {
                key: format!("{key}.format"),
                found,
                expected,
            },
            e => e,
        })?;
        if self.variables.is_some() && self.format()? != Format::Mat {
            return Err(Error::invalid(
                &format!("{key}.variables"),
                format!("given for {:?}", self.file),
                "no variables: they name a MAT-file's arrays, and this file is not one",
            ));
        }
        match (self.role, self.gain) {
            (Role::ClosedLoop, None) => Err(Error::invalid(
                &format!("{key}.gain"),
                format!("absent for the closed-loop {:?}", self.file),
                "the feedback gain applied during the measurement",
            )),
            (_, Some(g)) if !g.is_finite() => Err(Error::invalid(
                &format!("{key}.gain"),
                g,
                "a finite feedback gain",
            )),
            _ => Ok(()),
        }
    }

    /// The raw files this entry reads.
    pub fn files(&self) -> Vec<String> {
        match self.format() {
            Ok(Format::HpAscii) => vec![self.file.clone(), x_file(&self.file)],
            _ => vec![self.file.clone()],
        }
    }
}

/// The `.X` file of an HP ASCII export, beside its `.TXT`.
pub fn x_file(txt: &str) -> String {
    match txt.rsplit_once('.') {
        Some((stem, ext)) if ext.chars().all(|c| c.is_ascii_uppercase()) => format!("{stem}.X"),
        Some((stem, _)) => format!("{stem}.x"),
        None => format!("{txt}.X"),
    }
}

/// The values of a response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ResponseValues {
    Complex { re: Vec<f64>, im: Vec<f64> },
    Real { holds: RealTrace, values: Vec<f64> },
}

/// A frequency response as measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyResponse {
    pub file: String,
    pub role: Role,
    pub gain: Option<f64>,
    pub quantity: Option<String>,
    pub freq_hz: Vec<f64>,
    pub values: ResponseValues,
    /// Time constant of an exponential window, s, where the file records one.
    pub exponential_window_s: Option<f64>,
}

/// What the `response` stage reports of one ingested response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResponseSummary {
    pub file: String,
    /// The stem of its published table.
    pub table: String,
    pub role: Role,
    pub gain: Option<f64>,
    pub points: usize,
    pub first_hz: f64,
    pub last_hz: f64,
    pub complex: bool,
    pub exponential_window_s: Option<f64>,
}

impl FrequencyResponse {
    /// Its size, band and kind, and the name of its table.
    pub fn summary(&self) -> ResponseSummary {
        ResponseSummary {
            file: self.file.clone(),
            table: crate::output::names::output_stem(&self.file),
            role: self.role,
            gain: self.gain,
            points: self.freq_hz.len(),
            first_hz: self.freq_hz.first().copied().unwrap_or(f64::NAN),
            last_hz: self.freq_hz.last().copied().unwrap_or(f64::NAN),
            complex: matches!(self.values, ResponseValues::Complex { .. }),
            exponential_window_s: self.exponential_window_s,
        }
    }

    /// A complex trace with no window, as a simulation or a test makes it.
    pub fn complex(
        file: &str,
        role: Role,
        gain: Option<f64>,
        freq_hz: Vec<f64>,
        values: &[faer::c64],
    ) -> Self {
        FrequencyResponse {
            file: file.to_owned(),
            role,
            gain,
            quantity: None,
            freq_hz,
            values: ResponseValues::Complex {
                re: values.iter().map(|v| v.re).collect(),
                im: values.iter().map(|v| v.im).collect(),
            },
            exponential_window_s: None,
        }
    }

    /// Magnitude in dB, where the values determine it.
    pub fn magnitude_db(&self) -> Option<Vec<f64>> {
        match &self.values {
            ResponseValues::Complex { re, im } => Some(
                re.iter()
                    .zip(im)
                    .map(|(r, i)| 10.0 * (r * r + i * i).log10())
                    .collect(),
            ),
            ResponseValues::Real {
                holds: RealTrace::DbMagnitude,
                values,
            } => Some(values.clone()),
            ResponseValues::Real {
                holds: RealTrace::Magnitude,
                values,
            } => Some(values.iter().map(|m| 20.0 * m.log10()).collect()),
            ResponseValues::Real {
                holds: RealTrace::Power,
                values,
            } => Some(values.iter().map(|p| 10.0 * p.log10()).collect()),
            ResponseValues::Real { .. } => None,
        }
    }

    /// Phase in degrees, (−180, 180], where the values are complex.
    pub fn phase_deg(&self) -> Option<Vec<f64>> {
        match &self.values {
            ResponseValues::Complex { re, im } => Some(
                re.iter()
                    .zip(im)
                    .map(|(r, i)| i.atan2(*r).to_degrees())
                    .collect(),
            ),
            ResponseValues::Real { .. } => None,
        }
    }
}

fn real(cfg: &ResponseConfig, what: &str) -> Result<RealTrace> {
    cfg.holds.ok_or_else(|| {
        Error::invalid(
            "response.holds",
            format!("absent for the real-valued {what} {:?}", cfg.file),
            format!(
                "what the trace holds: one of {}",
                RealTrace::NAMES.join(", ")
            ),
        )
    })
}

/// Complex values where the file has imaginary parts, else a real trace of
/// the kind the config says it holds.
fn values_of(
    cfg: &ResponseConfig,
    re: Vec<f64>,
    im: Option<Vec<f64>>,
    what: &str,
) -> Result<ResponseValues> {
    Ok(match im {
        Some(im) => ResponseValues::Complex { re, im },
        None => ResponseValues::Real {
            holds: real(cfg, what)?,
            values: re,
        },
    })
}

/// Refuses what no measurement of a real trace can be. A magnitude or
/// power of zero is a measurement (below the instrument's floor): its dB
/// is −∞, which the tables carry and the comparisons leave out; a
/// negative one, or a NaN or infinity anywhere but a dB trace's −∞, is a
/// damaged file or a wrong `response.holds`.
fn check_real_values(file: &str, values: &ResponseValues) -> Result<()> {
    let ResponseValues::Real { holds, values: v } = values else {
        return Ok(());
    };
    let (bad, expected): (fn(f64) -> bool, &str) = match holds {
        RealTrace::Magnitude | RealTrace::Power => (
            |x| !(x.is_finite() && x >= 0.0),
            "a value of zero or more (its dB is its logarithm)",
        ),
        RealTrace::DbMagnitude => (
            |x| x.is_nan() || x == f64::INFINITY,
            "a finite dB value, or -inf for a zero magnitude",
        ),
        _ => (|x| !x.is_finite(), "a finite value"),
    };
    match v.iter().position(|&x| bad(x)) {
        Some(k) => Err(Error::data(
            file,
            format!("point {k}"),
            format!("{} {}", holds.column().0, v[k]),
            expected,
        )),
        None => Ok(()),
    }
}

/// What an SDF trace's header says a real trace holds: an auto-power
/// spectrum (data type 2, or a vector of one channel to the power 2, in
/// 48ths 96) is a power, a linear spectrum (1) a magnitude; None for the
/// others, which `response.holds` must name.
fn sdf_holds(data_type: i16, powers: [i16; 2]) -> Option<RealTrace> {
    match (data_type, powers) {
        (2, _) | (_, [96, 0]) => Some(RealTrace::Power),
        (1, _) => Some(RealTrace::Magnitude),
        _ => None,
    }
}

/// An SDF trace's values: complex where the file has imaginary parts,
/// else what its header says it holds (`response.holds`, if given, must
/// agree), else what `response.holds` says.
fn sdf_values(
    cfg: &ResponseConfig,
    data_type: i16,
    powers: [i16; 2],
    re: Vec<f64>,
    im: Option<Vec<f64>>,
) -> Result<ResponseValues> {
    let Some(header) = im.is_none().then(|| sdf_holds(data_type, powers)).flatten() else {
        return values_of(cfg, re, im, "SDF trace");
    };
    match cfg.holds {
        Some(said) if said != header => Err(Error::invalid(
            "response.holds",
            format!(
                "{} for {:?}, whose trace {} the header says holds {} (data type {data_type})",
                said.name(),
                cfg.file,
                cfg.trace,
                header.name()
            ),
            format!(
                "{} or no response.holds (the header says it)",
                header.name()
            ),
        )),
        _ => Ok(ResponseValues::Real {
            holds: header,
            values: re,
        }),
    }
}

/// Reads one numeric column per line (HP ASCII `.TXT` and `.X`).
fn column_file(file: &str, bytes: &[u8]) -> Result<Vec<f64>> {
    let text = crate::formats::csv::as_text(file, bytes)?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let v: f64 = l.trim().parse().map_err(|_| {
                Error::data(
                    file,
                    format!("line {}", i + 1),
                    format!("{:?}", l.trim()),
                    "a number",
                )
            })?;
            // −∞ may be a displayed dB of a zero magnitude; what the
            // trace holds decides (`check_real_values`).
            if v.is_finite() || v == f64::NEG_INFINITY {
                Ok(v)
            } else {
                Err(Error::data(
                    file,
                    format!("line {}", i + 1),
                    l.trim().to_owned(),
                    "a finite number",
                ))
            }
        })
        .collect()
}

/// The columns a frequency-response CSV may have.
const CSV_COLUMNS: &[&str] = &[
    "freq_hz",
    "re",
    "im",
    "mag_db",
    "phase_deg",
    "magnitude",
    "power",
];

fn csv_response(file: &str, bytes: &[u8]) -> Result<(Vec<f64>, ResponseValues)> {
    crate::formats::csv::check_fields(file, bytes)?;
    let text = crate::formats::csv::as_text(file, bytes)?;
    let header = crate::formats::csv::header(text);
    crate::formats::csv::check_columns(file, &header, CSV_COLUMNS)?;
    crate::formats::csv::require_column(
        file,
        &header,
        "freq_hz",
        format!(
            "a column `freq_hz`, with some of {}",
            CSV_COLUMNS[1..].join(", ")
        ),
    )?;
    let df = crate::formats::csv::parse_guarded(file, || {
        CsvReadOptions::default()
            .with_has_header(true)
            .into_reader_with_file_handle(Cursor::new(bytes))
            .finish()
    })?
    .map_err(|e| {
        Error::data(
            file,
            "the CSV",
            format!("unparsable content ({e})"),
            "a CSV table with a header",
        )
    })?;
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    let shape = || {
        Error::data(
            file,
            "header (line 1)",
            format!("columns {}", names.join(", ")),
            format!(
                "`freq_hz` with `re` and `im`, with `mag_db` and `phase_deg`, or with one of {}",
                RealTrace::COLUMNS.join(", ")
            ),
        )
    };
    let col = |name: &str| -> Result<Vec<f64>> {
        let c = df.column(name).map_err(|_| {
            Error::data(
                file,
                "header (line 1)",
                format!("columns {}", names.join(", ")),
                format!("a column `{name}`"),
            )
        })?;
        let c = c
            .cast(&DataType::Float64)
            .map_err(|e| Error::data(file, format!("column {name}"), e.to_string(), "numbers"))?;
        let ca = c
            .f64()
            .map_err(|e| Error::data(file, format!("column {name}"), e.to_string(), "numbers"))?;
        ca.iter()
            .enumerate()
            .map(|(row, v)| match v {
                // A dB column's −∞ is a zero magnitude, a measurement.
                Some(x) if x.is_finite() || (name == "mag_db" && x == f64::NEG_INFINITY) => Ok(x),
                Some(x) => Err(Error::data(
                    file,
                    format!("line {}, column {name}", row + 2),
                    x.to_string(),
                    "a finite number",
                )),
                None => Err(Error::data(
                    file,
                    format!("line {}, column {name}", row + 2),
                    "an empty or non-numeric cell",
                    "a number",
                )),
            })
            .collect()
    };
    let freq = col("freq_hz")?;
    let has = |n: &str| names.iter().any(|c| c == n);
    let real = |holds: RealTrace, name: &str| -> Result<ResponseValues> {
        Ok(ResponseValues::Real {
            holds,
            values: col(name)?,
        })
    };
    let values = if has("re") && has("im") {
        ResponseValues::Complex {
            re: col("re")?,
            im: col("im")?,
        }
    } else if has("mag_db") && has("phase_deg") {
        let (db, ph) = (col("mag_db")?, col("phase_deg")?);
        let (re, im) = db
            .iter()
            .zip(&ph)
            .map(|(d, p)| {
                let m = 10f64.powf(d / 20.0);
                let r = p.to_radians();
                (m * r.cos(), m * r.sin())
            })
            .unzip();
        ResponseValues::Complex { re, im }
    } else if names.len() == 2 {
        // One real trace beside the frequencies, named by what it holds.
        let name = names
            .iter()
            .find(|c| *c != "freq_hz")
            .map_or("", String::as_str);
        real(RealTrace::from_column(name).ok_or_else(shape)?, name)?
    } else {
        return Err(shape());
    };
    Ok((freq, values))
}

/// A MAT-file's frequencies and column `cfg.trace` of its response.
fn mat_response(cfg: &ResponseConfig, bytes: &[u8]) -> Result<(Vec<f64>, ResponseValues)> {
    use crate::formats::mat::{self, MatValues};
    let file = cfg.file.as_str();
    let names = cfg.variables.clone().unwrap_or_default();
    let parsed = mat::read(file, bytes)?;
    let get = |name: &str| {
        let v = parsed.variable(name).ok_or_else(|| {
            Error::data(
                file,
                "the file",
                format!("variables {}", parsed.names().join(", ")),
                format!("a variable `{name}` (response.variables names them)"),
            )
        })?;
        match (&v.values, v.rows_cols()) {
            (MatValues::Numeric { re, im }, Some((r, c))) => Ok((re, im, r, c)),
            _ => Err(Error::data(
                file,
                format!("variable {name:?}"),
                format!("a {} array of dimensions {:?}", v.class, v.dims),
                "a numeric vector or matrix",
            )),
        }
    };
    let (freq, _, fr, fc) = get(&names.frequency)?;
    let n = freq.len();
    if fr.min(fc) > 1 {
        return Err(Error::data(
            file,
            format!("variable {:?}", names.frequency),
            format!("a {fr} × {fc} matrix"),
            "a vector of frequencies, Hz",
        ));
    }
    let (re, im, rows, cols) = get(&names.response)?;
    // A vector either way round is one trace; a matrix has a trace a column.
    let traces = if rows.min(cols) == 1 { 1 } else { cols };
    if re.len() != n * traces {
        return Err(Error::data(
            file,
            format!("variable {:?}", names.response),
            format!("{rows} × {cols}"),
            format!("{n} values (one per frequency), or a {n} × traces matrix"),
        ));
    }
    if cfg.trace >= traces {
        return Err(Error::invalid(
            "response.trace",
            cfg.trace,
            format!(
                "a column below the {traces} of {:?} in {file:?}",
                names.response
            ),
        ));
    }
    let column = |v: &[f64]| v[cfg.trace * n..(cfg.trace + 1) * n].to_vec();
    let values = values_of(cfg, column(re), im.as_deref().map(column), "MAT-file array")?;
    Ok((freq.clone(), values))
}

/// Reads one response; `raw` gives the bytes of each of `cfg.files()`.
pub fn read(cfg: &ResponseConfig, raw: &dyn Fn(&str) -> Vec<u8>) -> Result<FrequencyResponse> {
    let file = cfg.file.as_str();
    let pick = |n: usize, what: &str| {
        Error::invalid(
            "response.trace",
            cfg.trace,
            format!("an index below the {n} {what} in {file:?}"),
        )
    };
    let (freq_hz, values, window) = match cfg.format()? {
        Format::Sdf => {
            let f = sdf::read(file, &raw(file))?;
            let n = f.traces.len();
            let t = f
                .traces
                .into_iter()
                .nth(cfg.trace)
                .ok_or_else(|| pick(n, "traces"))?;
            if t.domain != 0 {
                return Err(Error::data(
                    file,
                    format!("trace {}", cfg.trace),
                    "a time-domain trace",
                    "a frequency-domain trace",
                ));
            }
            let values = sdf_values(cfg, t.data_type, t.vector.powers, t.re, t.im)?;
            (t.x, values, t.exponential_window_s)
        }
        Format::Uff => {
            let fs = uff::read(file, &raw(file))?;
            let n = fs.len();
            let f = fs
                .into_iter()
                .nth(cfg.trace)
                .ok_or_else(|| pick(n, "datasets 58"))?;
            if f.abscissa.data_type == 17 {
                return Err(Error::data(
                    file,
                    format!("dataset 58 at line {}", f.line),
                    "a time abscissa (type 17)",
                    "a frequency abscissa",
                ));
            }
            let values = values_of(cfg, f.re, f.im, "UFF function")?;
            (f.x, values, None)
        }
        Format::HpAscii => {
            let xf = x_file(file);
            let (y, x) = (column_file(file, &raw(file))?, column_file(&xf, &raw(&xf))?);
            if x.len() != y.len() {
                return Err(Error::data(
                    file,
                    "the whole file",
                    format!("{} values against {} in {xf}", y.len(), x.len()),
                    "one y value for each abscissa",
                ));
            }
            (
                x,
                ResponseValues::Real {
                    holds: real(cfg, "HP ASCII export")?,
                    values: y,
                },
                None,
            )
        }
        Format::Csv => {
            let (f, v) = csv_response(file, &raw(file))?;
            (f, v, None)
        }
        Format::Mat => {
            let (f, v) = mat_response(cfg, &raw(file))?;
            (f, v, None)
        }
    };
    if freq_hz.is_empty() {
        return Err(Error::data(
            file,
            "the data",
            "no points",
            "at least one frequency",
        ));
    }
    check_real_values(file, &values)?;
    // A frequency response is measured at 0 Hz or above; a negative or
    // non-finite line is a column mix-up or a damaged file, never data.
    if let Some(k) = freq_hz.iter().position(|f| !(f.is_finite() && *f >= 0.0)) {
        return Err(Error::data(
            file,
            format!("point {k}"),
            format!("frequency {} Hz", freq_hz[k]),
            "a finite frequency of 0 Hz or more",
        ));
    }
    if let Some(k) = (1..freq_hz.len()).find(|&k| freq_hz[k] <= freq_hz[k - 1]) {
        return Err(Error::data(
            file,
            format!("point {k}"),
            format!("{} Hz after {} Hz", freq_hz[k], freq_hz[k - 1]),
            "increasing frequencies",
        ));
    }
    if cfg.role == Role::ClosedLoop && cfg.gain.is_none() {
        return Err(Error::invalid(
            "response.gain",
            format!("absent for the closed-loop {file:?}"),
            "the feedback gain applied during the measurement",
        ));
    }
    Ok(FrequencyResponse {
        file: cfg.file.clone(),
        role: cfg.role,
        gain: cfg.gain,
        quantity: cfg.quantity.clone(),
        freq_hz,
        values,
        exponential_window_s: window,
    })
}

/// The response as a table: `freq_hz` with `re, im` or the real values, and
/// `mag_db` where it is determined.
pub fn response_table(name: &str, r: &FrequencyResponse) -> Table {
    let mut t = Table::new(name).with("freq_hz", Some("Hz"), Values::F64(r.freq_hz.clone()));
    match &r.values {
        ResponseValues::Complex { re, im } => {
            t = t.with("re", None, Values::F64(re.clone())).with(
                "im",
                None,
                Values::F64(im.clone()),
            );
        }
        ResponseValues::Real { holds, values } => {
            let (name, unit) = holds.column();
            t = t.with(name, unit, Values::F64(values.clone()));
        }
    }
    if let (Some(db), false) = (
        r.magnitude_db(),
        matches!(
            r.values,
            ResponseValues::Real {
                holds: RealTrace::DbMagnitude,
                ..
            }
        ),
    ) {
        t = t.with("mag_db", Some("dB"), Values::F64(db));
    }
    t
}

/// Encodes a response as the CSV this module reads: `freq_hz,re,im` for
/// complex values, `freq_hz` and the column a real trace is named by
/// ([`RealTrace::column`]: `mag_db`, `magnitude`, `power`, …) otherwise.
/// Numbers are written in the shortest form that reads back to the same
/// `f64`.
pub fn write_csv(freq_hz: &[f64], values: &ResponseValues) -> Result<Vec<u8>> {
    let n = freq_hz.len();
    let mut out = String::new();
    match values {
        ResponseValues::Complex { re, im } if re.len() == n && im.len() == n => {
            out.push_str("freq_hz,re,im\n");
            for k in 0..n {
                out.push_str(&format!("{},{},{}\n", freq_hz[k], re[k], im[k]));
            }
        }
        ResponseValues::Real { holds, values } if values.len() == n => {
            out.push_str(&format!("freq_hz,{}\n", holds.column().0));
            for (f, v) in freq_hz.iter().zip(values) {
                out.push_str(&format!("{f},{v}\n"));
            }
        }
        _ => {
            return Err(Error::data(
                "CSV output",
                "the values",
                "lengths that differ from the frequencies",
                "one value per frequency",
            ));
        }
    }
    Ok(out.into_bytes())
}

/// Encodes one displayed trace as the HP 35670A ASCII export: the `.TXT`
/// (y values) and the `.X` (abscissas), one value a line with CRLF line
/// ends and seven significant digits, as the instrument prints them.
pub fn write_hp_ascii(freq_hz: &[f64], y: &[f64]) -> Result<(Vec<u8>, Vec<u8>)> {
    if freq_hz.len() != y.len() || y.iter().chain(freq_hz).any(|v| !v.is_finite()) {
        return Err(Error::data(
            "HP ASCII output",
            "the values",
            format!(
                "{} values for {} frequencies, or a value that is not finite",
                y.len(),
                freq_hz.len()
            ),
            "one finite value per frequency",
        ));
    }
    let column = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.6E}\r\n"))
            .collect::<String>()
            .into_bytes()
    };
    Ok((column(y), column(freq_hz)))
}

#[cfg(test)]
mod tests {
    use super::*;

    static SDF: &[u8] = include_bytes!("../../../tests/data/external/HP35665A.DAT");
    static PSD: &[u8] = include_bytes!("../../../tests/data/external/sample_dataset58_psd.uff");
    static TIME: &[u8] = include_bytes!("../../../tests/data/external/binary8byte.uff");

    fn cfg(file: &str) -> ResponseConfig {
        ResponseConfig::new(file, Role::OpenLoop)
    }

    fn from(files: &[(&str, &[u8])]) -> impl Fn(&str) -> Vec<u8> + use<> {
        let files: Vec<(String, Vec<u8>)> = files
            .iter()
            .map(|(n, b)| (n.to_string(), b.to_vec()))
            .collect();
        move |name| {
            files
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, b)| b.clone())
                .unwrap_or_default()
        }
    }

    #[test]
    fn a_mat_file_response_is_its_named_vectors_or_a_column_of_a_matrix() {
        let bytes = include_bytes!("../../../tests/data/mat/scipy_v5.mat").to_vec();
        let c = ResponseConfig::new("scipy.mat", Role::OpenLoop);
        let r = read(&c, &|_| bytes.clone()).unwrap();
        assert_eq!(r.freq_hz, [10.0, 20.0, 40.0]);
        let ResponseValues::Complex { re, im } = &r.values else {
            panic!("{:?}", r.values)
        };
        assert_eq!((re[1], im[2]), (-0.5, -1e-4));
        // force_N is 6 × 3 against time_s's 6: column 2 of three traces.
        let picked = ResponseConfig {
            variables: Some(MatVariables {
                frequency: "time_s".into(),
                response: "force_N".into(),
            }),
            holds: Some(RealTrace::Real),
            trace: 2,
            ..c.clone()
        };
        let r = read(&picked, &|_| bytes.clone()).unwrap();
        let ResponseValues::Real { values, .. } = &r.values else {
            panic!("{:?}", r.values)
        };
        assert_eq!(values[1], -10.5);
        let e = read(&ResponseConfig { trace: 3, ..picked }, &|_| bytes.clone())
            .unwrap_err()
            .to_string();
        assert!(e.contains("below the 3"), "{e}");
        let e = ResponseConfig {
            variables: Some(MatVariables::default()),
            ..ResponseConfig::new("a.csv", Role::OpenLoop)
        }
        .validate("response[1]")
        .unwrap_err()
        .to_string();
        assert!(e.contains("response[1].variables"), "{e}");
    }

    #[test]
    fn written_csv_and_hp_ascii_read_back() {
        let f: Vec<f64> = (1..=401).map(|k| 2.5 * k as f64).collect();
        let re: Vec<f64> = f.iter().map(|x| (x / 100.0).sin() / 3.0).collect();
        let im: Vec<f64> = f.iter().map(|x| -(x / 70.0).cos() * 1e-3).collect();
        let complex = ResponseValues::Complex { re: re.clone(), im };
        let csv = write_csv(&f, &complex).unwrap();
        let back = read(&cfg("a.csv"), &from(&[("a.csv", &csv)])).unwrap();
        assert_eq!(
            (back.freq_hz.as_slice(), &back.values),
            (f.as_slice(), &complex),
            "exact"
        );
        let db = ResponseValues::Real {
            holds: RealTrace::DbMagnitude,
            values: re.clone(),
        };
        let back = read(
            &cfg("b.csv"),
            &from(&[("b.csv", &write_csv(&f, &db).unwrap())]),
        )
        .unwrap();
        assert_eq!(back.values, db);
        // Every real trace is written under its own column and reads back
        // as what it holds (what `pipeline convert` relies on).
        for (i, name) in RealTrace::NAMES.iter().enumerate() {
            let holds = RealTrace::from_name(name).unwrap();
            let trace = ResponseValues::Real {
                holds,
                values: re.iter().map(|v| v.abs() + i as f64).collect(),
            };
            let file = format!("{name}.csv");
            let bytes = write_csv(&f, &trace).unwrap();
            let back = read(&cfg(&file), &from(&[(file.as_str(), bytes.as_slice())])).unwrap();
            assert_eq!(back.values, trace, "{name}");
        }
        assert!(write_csv(&f[1..], &db).is_err());
        // A power spectrum is a squared magnitude: 10 log10, not 20.
        let power = FrequencyResponse {
            values: ResponseValues::Real {
                holds: RealTrace::Power,
                values: vec![100.0, 1e-4],
            },
            freq_hz: vec![1.0, 2.0],
            ..back.clone()
        };
        assert_eq!(power.magnitude_db().unwrap(), [20.0, -40.0]);
        let e = read(
            &cfg("p.csv"),
            &from(&[("p.csv", b"freq_hz,power\n1,4\n2,-1e-9\n")]),
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "p.csv, point 1: found power -0.000000001, expected a value of zero or more (its dB is its logarithm)"
        );
        // A zero power is a measurement below the floor: −∞ dB, carried.
        let zero = read(
            &cfg("z.csv"),
            &from(&[("z.csv", b"freq_hz,power\n1,4\n2,0\n")]),
        )
        .unwrap();
        assert_eq!(
            zero.magnitude_db().unwrap(),
            [10.0 * 4f64.log10(), f64::NEG_INFINITY]
        );
        let db = read(
            &cfg("d.csv"),
            &from(&[("d.csv", b"freq_hz,mag_db\n1,-3\n2,-inf\n")]),
        )
        .unwrap();
        assert_eq!(db.magnitude_db().unwrap(), [-3.0, f64::NEG_INFINITY]);
        let e = read(
            &cfg("n.csv"),
            &from(&[("n.csv", b"freq_hz,mag_db\n1,NaN\n")]),
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "n.csv, line 2, column mag_db: found NaN, expected a finite number"
        );

        let (txt, x) = write_hp_ascii(&f, &re).unwrap();
        assert!(txt.ends_with(b"\r\n"));
        let mut c = cfg("T.TXT");
        c.holds = Some(RealTrace::DbMagnitude);
        let back = read(&c, &from(&[("T.TXT", &txt), ("T.X", &x)])).unwrap();
        let ResponseValues::Real { values, .. } = &back.values else {
            panic!("real")
        };
        for k in 0..f.len() {
            crate::assert_close!(back.freq_hz[k], f[k], abs = 5e-7 * f[k]);
            crate::assert_close!(values[k], re[k], abs = 5e-7 * re[k].abs());
        }
        assert!(write_hp_ascii(&f, &re[1..]).is_err());
    }

    #[test]
    fn every_format_reads_to_the_same_type() {
        let r = read(&cfg("open.DAT"), &from(&[("open.DAT", SDF)])).unwrap();
        assert_eq!(r.freq_hz.len(), 401);
        let db = r.magnitude_db().unwrap();
        assert!(db.iter().cloned().fold(f64::MIN, f64::max) > 7.0);

        let psd = read(&cfg("psd.uff"), &from(&[("psd.uff", PSD)])).unwrap();
        assert_eq!(psd.freq_hz.len(), 3201 - 1 + 1);

        let mut hp = cfg("OPEN.TXT");
        hp.holds = Some(RealTrace::DbMagnitude);
        let r = read(
            &hp,
            &from(&[
                ("OPEN.TXT", b"-3.5\r\n7.25\r\n"),
                ("OPEN.X", b"10\r\n20\r\n"),
            ]),
        )
        .unwrap();
        assert_eq!(
            (r.freq_hz.clone(), r.magnitude_db().unwrap()),
            (vec![10.0, 20.0], vec![-3.5, 7.25])
        );
        assert_eq!(hp.files(), ["OPEN.TXT", "OPEN.X"]);

        let r = read(
            &cfg("a.csv"),
            &from(&[("a.csv", b"freq_hz,mag_db,phase_deg\n10,20,90\n20,0,180\n")]),
        )
        .unwrap();
        let ResponseValues::Complex { re, im } = &r.values else {
            panic!()
        };
        crate::assert_close!(re[0], 0.0, abs = 1e-12);
        crate::assert_close!(im[0], 10.0, abs = 1e-12);
        crate::assert_close!(re[1], -1.0, abs = 1e-12);
        let r = read(
            &cfg("b.csv"),
            &from(&[("b.csv", b"freq_hz,re,im\n10,3,4\n")]),
        )
        .unwrap();
        crate::assert_close!(
            r.magnitude_db().unwrap()[0],
            20.0 * 5f64.log10(),
            abs = 1e-12
        );
        assert_eq!(response_table("b", &r).columns.len(), 4);
    }

    #[test]
    fn inventory_mistakes_are_named() {
        let e = read(&cfg("t.uff"), &from(&[("t.uff", TIME)]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a time abscissa"), "{e}");
        let e = read(
            &cfg("OPEN.TXT"),
            &from(&[("OPEN.TXT", b"1\n"), ("OPEN.X", b"1\n")]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("response.holds"), "{e}");
        let mut c = cfg("open.DAT");
        c.role = Role::ClosedLoop;
        let e = read(&c, &from(&[("open.DAT", SDF)]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("response.gain"), "{e}");
        c.trace = 3;
        let e = read(&c, &from(&[("open.DAT", SDF)]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("response.trace") && e.contains("1 traces"),
            "{e}"
        );
        let e = read(&cfg("x.bin"), &from(&[])).unwrap_err().to_string();
        assert!(e.contains("response.format"), "{e}");
        let e = read(&cfg("c.csv"), &from(&[("c.csv", b"freq_hz,gain\n1,2\n")]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`gain`, which is not one it reads"), "{e}");
        let e = read(
            &cfg("c.csv"),
            &from(&[("c.csv", b"freq_hz,re,mag_db\n1,2,3\n")]),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("`freq_hz` with `re` and `im`, with `mag_db` and"),
            "{e}"
        );
        let e = read(
            &cfg("d.csv"),
            &from(&[("d.csv", b"freq_hz,mag_db\n2,1\n1,1\n")]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("increasing frequencies"), "{e}");
        let e = read(
            &cfg("e.csv"),
            &from(&[("e.csv", b"freq_hz,mag_db\n1,\n2,1\n")]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("line 2, column mag_db"), "{e}");
        let e = read(
            &cfg("n.csv"),
            &from(&[("n.csv", b"freq_hz,re,im\n1,NaN,0\n")]),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("line 2, column re") && e.contains("finite"),
            "{e}"
        );
        // The HP ASCII pair: a bad number, a truncated `.X`.
        let mut c = cfg("T.TXT");
        c.holds = Some(RealTrace::DbMagnitude);
        let e = read(
            &c,
            &from(&[
                ("T.TXT", b"1.0\r\n-2.5E+01\r\nx\r\n"),
                ("T.X", b"1\n2\n3\n"),
            ]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("T.TXT, line 3") && e.contains("a number"), "{e}");
        let e = read(&c, &from(&[("T.TXT", b"1\n2\n3\n"), ("T.X", b"1\n2\n")]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("3 values against 2 in T.X"), "{e}");
    }

    #[test]
    fn an_sdf_power_spectrum_holds_what_its_header_says() {
        // The real 35665A file's trace made an auto-power spectrum (data
        // type 2, channel 1 to the power 2), with a zero line: read without
        // response.holds as a power, its zero as −∞ dB.
        let real = include_bytes!("../../../tests/data/external/HP35665A.DAT");
        let mut f = sdf::read("HP35665A.DAT", real).unwrap();
        let t = &mut f.traces[0];
        let im = t.im.take().unwrap();
        t.re = t.re.iter().zip(&im).map(|(r, i)| r * r + i * i).collect();
        t.re[5] = 0.0;
        (t.data_type, t.vector) = (
            2,
            sdf::VectorHeader {
                channels: [0, -1],
                powers: [96, 0],
            },
        );
        let bytes = sdf::write(&f, sdf::Abscissa::Stored, false).unwrap();
        let files = from(&[("P.DAT", bytes.as_slice())]);
        let r = read(&cfg("P.DAT"), &files).unwrap();
        let ResponseValues::Real { holds, values } = &r.values else {
            panic!("a real trace")
        };
        assert_eq!(*holds, RealTrace::Power);
        let db = r.magnitude_db().unwrap();
        assert_eq!(db[5], f64::NEG_INFINITY);
        assert!(db.iter().enumerate().all(|(k, v)| k == 5 || v.is_finite()));
        assert_eq!(values.len(), f.traces[0].re.len());
        // A config that says otherwise is refused, naming the header's.
        let mut said = cfg("P.DAT");
        said.holds = Some(RealTrace::Magnitude);
        let e = read(&said, &files).unwrap_err().to_string();
        assert!(
            e.contains("response.holds") && e.contains("holds power"),
            "{e}"
        );
        said.holds = Some(RealTrace::Power);
        assert!(read(&said, &files).is_ok());
    }
}
