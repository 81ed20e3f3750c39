//! `pipeline inspect` and `pipeline convert`: look at a lab file the way the
//! pipeline will see it, and turn it into CSV or Parquet.
//!
//! The reading is the stages' own readers; this module only picks one by
//! the file's extension, describes what it returned and writes tables.

use crate::artifact::encode_table;
use crate::error::{Error, Result};
use stages::formats::{mat, response, sdf, tdms, uff};
use stages::output::table::{Recording, Table, Values};
use std::fmt::Write as _;
use std::path::Path;

/// The formats `inspect` and `convert` read (`--format`); by default the
/// file's extension says, and a CSV's header says whether it is a hammer
/// record or a frequency response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LabFormat {
    /// HP SDF (`.dat`, `.sdf`).
    Sdf,
    /// UFF datasets 58/58b (`.uff`, `.unv`).
    Uff,
    /// The HP 35670A ASCII export: a `.TXT` of values and its `.X` twin.
    #[value(name = "hp_ascii")]
    HpAscii,
    /// A frequency-response CSV, as `[[response]]` reads it.
    #[value(name = "response_csv")]
    ResponseCsv,
    /// A hammer record CSV (`time_s`, `force_N` and response columns).
    #[value(name = "hammer_csv")]
    HammerCsv,
    /// An MCAP recording.
    Mcap,
    /// A LabVIEW measurement file (`.lvm`): one segment per acquisition.
    Lvm,
    /// An NI TDMS file (`.tdms`): groups of channels.
    Tdms,
    /// A MATLAB MAT-file, level 5 (`.mat`): numeric arrays by name.
    Mat,
}

/// How to read a file: its format and, for a real-valued trace, what it
/// holds (`--holds`, as the `holds` key of a `[[response]]` entry).
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadAs {
    pub format: Option<LabFormat>,
    pub holds: Option<response::RealTrace>,
    /// The trace (SDF) or dataset (UFF), from 0.
    pub trace: usize,
}

/// A lab file, read by the reader the pipeline's stages use.
enum Contents {
    Sdf(sdf::SdfFile),
    Uff(Vec<uff::Function>),
    /// A frequency response as the `response` stage reads it (HP ASCII,
    /// CSV; SDF and UFF traces too when converted).
    Response(response::FrequencyResponse),
    /// A hammer record as the `hammer` stage reads it.
    Record(stages::formats::hammer::HammerRecord),
    /// An MCAP recording's topics (hammer records).
    Mcap(std::collections::BTreeMap<String, stages::formats::hammer::Topic>),
    /// A LabVIEW measurement file's segments.
    Lvm(stages::formats::lvm::LvmFile),
    Tdms(tdms::TdmsFile),
    Mat(mat::MatFile),
}

fn name_of(path: &Path) -> String {
    path.display().to_string()
}

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// A lab file's bytes; a device, FIFO or directory is refused before it is
/// opened (`/dev/zero` never ends, a FIFO blocks).
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    let kind = std::fs::metadata(path).map_err(|e| Error::io(path, "read", e))?;
    if !kind.is_file() {
        return Err(Error::Input {
            path: path.to_owned(),
            message: "is not a regular file (a device, FIFO or directory); expected a lab file"
                .into(),
        });
    }
    std::fs::read(path).map_err(|e| Error::io(path, "read", e))
}

/// The extensions the readers take ([`format_of`]): what makes a file
/// under the raw data a lab file (`pipeline status` lists those no config
/// entry reads).
pub const LAB_EXTENSIONS: &[&str] = &[
    "dat", "sdf", "uff", "unv", "txt", "x", "mcap", "lvm", "tdms", "mat", "csv",
];

/// The format `--format` names, or the one the extension (and a CSV's
/// header) implies; `command` (`inspect`, `convert`) says what else the
/// command reads when the extension is none of the lab's.
pub(crate) fn format_of(
    command: &str,
    path: &Path,
    bytes: &[u8],
    stated: Option<LabFormat>,
) -> Result<LabFormat> {
    if let Some(f) = stated {
        return Ok(f);
    }
    Ok(match extension(path).as_str() {
        "dat" | "sdf" => LabFormat::Sdf,
        "uff" | "unv" => LabFormat::Uff,
        "txt" | "x" => LabFormat::HpAscii,
        "mcap" => LabFormat::Mcap,
        "lvm" => LabFormat::Lvm,
        "tdms" => LabFormat::Tdms,
        "mat" => LabFormat::Mat,
        "csv" => {
            let text = String::from_utf8_lossy(bytes);
            if stages::formats::csv::header(&text)
                .iter()
                .any(|c| c == "freq_hz")
            {
                LabFormat::ResponseCsv
            } else {
                LabFormat::HammerCsv
            }
        }
        ext => {
            let parquet = if command == "convert" {
                ", .mcap, or .parquet (a table the pipeline published)"
            } else {
                " or .mcap"
            };
            return Err(Error::Input {
                path: path.to_owned(),
                message: format!(
                    "cannot tell the format from the extension {ext:?}: expected .dat or .sdf \
                     (HP SDF), .uff or .unv (UFF 58/58b), .txt or .x (HP ASCII export), \
                     .lvm (LabVIEW), .tdms (NI TDMS), .mat (MATLAB), .csv{parquet}; or say \
                     which with --format"
                ),
            });
        }
    })
}

/// The HP ASCII export's two files: the `.TXT` of values and its `.X`
/// twin of abscissas, from either one's path.
pub(crate) fn hp_ascii_pair(path: &Path) -> Result<(std::path::PathBuf, std::path::PathBuf)> {
    let name = name_of(path);
    let pair = if extension(path) == "x" {
        let stem = path.with_extension("");
        let txt = ["TXT", "txt"]
            .iter()
            .map(|e| stem.with_extension(e))
            .find(|p| p.exists())
            .ok_or_else(|| Error::Input {
                path: path.to_owned(),
                message: "the abscissa file of an HP ASCII export: its values' .TXT twin is \
                          not beside it"
                    .into(),
            })?;
        (txt, path.to_owned())
    } else {
        (
            path.to_owned(),
            std::path::PathBuf::from(response::x_file(&name)),
        )
    };
    if !pair.1.exists() {
        return Err(Error::Input {
            path: pair.0.clone(),
            message: format!(
                "an HP ASCII export needs its abscissas beside it in {}, which is missing",
                pair.1.display()
            ),
        });
    }
    Ok(pair)
}

/// Reads a response with the `response` stage's reader, as an open-loop
/// `[[response]]` entry of `format` would be read.
fn read_response(
    command: &'static str,
    files: &[(String, Vec<u8>)],
    format: response::Format,
    how: ReadAs,
) -> Result<response::FrequencyResponse> {
    let mut cfg = response::ResponseConfig::new(&files[0].0, response::Role::OpenLoop);
    cfg.format = Some(format);
    cfg.holds = how.holds;
    cfg.trace = how.trace;
    let raw = |f: &str| {
        files
            .iter()
            .find(|(n, _)| n == f)
            .map(|(_, b)| b.clone())
            .unwrap_or_default()
    };
    response::read(&cfg, &raw).map_err(|source| match source {
        stages::Error::InvalidParameter { key, expected, .. } if key == "response.holds" => {
            Error::Input {
                path: files[0].0.clone().into(),
                message: format!(
                    "a real-valued trace: say what it holds with --holds ({})",
                    expected.trim_start_matches("what the trace holds: one of ")
                ),
            }
        }
        source => Error::Command { command, source },
    })
}

fn read(command: &'static str, path: &Path, how: ReadAs) -> Result<Contents> {
    let bytes = read_bytes(path)?;
    let name = name_of(path);
    let failed = |source| Error::Command { command, source };
    match format_of(command, path, &bytes, how.format)? {
        LabFormat::Sdf => sdf::read(&name, &bytes).map(Contents::Sdf).map_err(failed),
        LabFormat::Uff => uff::read(&name, &bytes).map(Contents::Uff).map_err(failed),
        LabFormat::HpAscii => {
            let (txt, x) = hp_ascii_pair(path)?;
            let files = [
                (name_of(&txt), read_bytes(&txt)?),
                (name_of(&x), read_bytes(&x)?),
            ];
            read_response(command, &files, response::Format::HpAscii, how).map(Contents::Response)
        }
        LabFormat::ResponseCsv => {
            read_response(command, &[(name, bytes)], response::Format::Csv, how)
                .map(Contents::Response)
        }
        LabFormat::HammerCsv => {
            // Every column but time and force is a response, so the record
            // is read with the checks `run` applies (header, numbers,
            // uniform sampling).
            let text = String::from_utf8_lossy(&bytes);
            let mut cfg = stages::formats::hammer::HammerConfig::new(&name, 0.0);
            cfg.responses = stages::formats::csv::header(&text)
                .into_iter()
                .filter(|c| *c != cfg.time_column && *c != cfg.force_column)
                .map(|column| stages::formats::hammer::ResponseColumn {
                    column,
                    unit: String::new(),
                    measures: Default::default(),
                    at_m: None,
                })
                .collect();
            stages::formats::hammer::read_csv(&cfg, &bytes)
                .map(Contents::Record)
                .map_err(failed)
        }
        LabFormat::Mcap => stages::formats::hammer::mcap_topics(&name, &bytes)
            .map(Contents::Mcap)
            .map_err(failed),
        LabFormat::Lvm => stages::formats::lvm::read(&name, &bytes)
            .map(Contents::Lvm)
            .map_err(failed),
        LabFormat::Tdms => tdms::read(&name, &bytes)
            .map(Contents::Tdms)
            .map_err(failed),
        LabFormat::Mat => mat::read(&name, &bytes).map(Contents::Mat).map_err(failed),
    }
}

fn range(x: &[f64]) -> String {
    match (x.first(), x.last()) {
        (Some(a), Some(b)) => format!("{a} to {b}"),
        _ => "empty".into(),
    }
}

/// The header fields and a summary of each trace, as text.
pub fn inspect(path: &Path, how: ReadAs) -> Result<String> {
    let mut s = String::new();
    match read("inspect", path, how)? {
        Contents::Sdf(f) => {
            let h = &f.file;
            let _ = writeln!(
                s,
                "HP SDF revision {}, instrument code {}, firmware {}",
                h.revision, h.application, h.application_version
            );
            let _ = writeln!(
                s,
                "saved {:04}-{:02}-{:02} {:02}:{:02}",
                h.year,
                h.month_day / 100,
                h.month_day % 100,
                h.hour_minute / 100,
                h.hour_minute % 100
            );
            let m = &f.measurement;
            let _ = writeln!(
                s,
                "measurement type {}: centre {} Hz, span {} Hz, block {}, valid lines {}..={}, averages {} (type {})",
                m.measurement_type,
                m.center_hz,
                m.span_hz,
                m.block_size,
                m.start_index,
                m.stop_index,
                m.average_count,
                m.average_type
            );
            for (i, c) in f.channels.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "channel {i}: {:?} {} {}, range {}, unit {:?}, window {} (τ = {} s), overloaded {}",
                    c.label,
                    c.module_id,
                    c.serial,
                    c.range,
                    c.engineering_unit.label,
                    c.window.kind,
                    c.window.time_constant_s,
                    c.overloaded
                );
            }
            for (i, t) in f.traces.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "trace {i}: {:?}, data type {}, {} {} points, x {} {}, channels {:?} powers {:?}",
                    t.title,
                    t.data_type,
                    t.x.len(),
                    if t.im.is_some() { "complex" } else { "real" },
                    range(&t.x),
                    t.x_unit.label,
                    t.vector.channels,
                    t.vector.powers
                );
            }
        }
        Contents::Lvm(f) => {
            let _ = writeln!(
                s,
                "LabVIEW measurement file: {} segment(s)",
                f.segments.len()
            );
            for (i, seg) in f.segments.iter().enumerate() {
                let _ = writeln!(s, "segment {i} (data from line {}):", seg.line);
                for c in &seg.channels {
                    let _ = writeln!(
                        s,
                        "  {:?} [{}]: {} samples, x0 {} s, Δx {} s{}",
                        c.name,
                        c.unit,
                        c.values.len(),
                        c.x0,
                        c.delta_x,
                        if c.x.is_some() {
                            ", with its X column"
                        } else {
                            ""
                        }
                    );
                }
                for c in &seg.skipped {
                    let _ = writeln!(
                        s,
                        "  {:?}: skipped, its field is empty from line {}",
                        c.name, c.line
                    );
                }
            }
        }
        Contents::Tdms(f) => describe_tdms(&mut s, &f),
        Contents::Mat(f) => describe_mat(&mut s, &f),
        Contents::Uff(fs) => {
            let _ = writeln!(s, "UFF: {} function dataset(s) 58", fs.len());
            for (i, f) in fs.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "dataset {i} (line {}{}): function type {}, ordinate type {}, {} points, {} spacing, x {} {} ({}), y {} ({}), id {:?}",
                    f.line,
                    if f.binary { ", binary" } else { "" },
                    f.function_type,
                    f.ordinate_type,
                    f.x.len(),
                    if f.even { "even" } else { "uneven" },
                    range(&f.x),
                    f.abscissa.units,
                    f.abscissa.label,
                    f.numerator.units,
                    f.numerator.label,
                    f.ids.first().map(String::as_str).unwrap_or("")
                );
                if let Some([l, fo, t]) = f.si_factors {
                    let _ = writeln!(
                        s,
                        "  values converted to SI by dataset 164: length ÷{l}, force ÷{fo}, temperature ÷{t}"
                    );
                }
            }
        }
        Contents::Response(r) => {
            let what = match &r.values {
                response::ResponseValues::Complex { .. } => "complex".to_owned(),
                response::ResponseValues::Real { holds, .. } => {
                    format!("real, holding {}", holds.column().0)
                }
            };
            let _ = writeln!(
                s,
                "frequency response: {} points, {what}, {} Hz",
                r.freq_hz.len(),
                range(&r.freq_hz)
            );
            if let Some(db) = r.magnitude_db() {
                let (lo, hi) = db
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                        (l.min(*v), h.max(*v))
                    });
                let _ = writeln!(s, "magnitude {lo:.2} to {hi:.2} dB");
            }
        }
        Contents::Record(r) => {
            let names: Vec<&str> = std::iter::once("force_N")
                .chain(r.responses.iter().map(|c| c.name.as_str()))
                .collect();
            let peak = r.force_n.iter().fold(0.0f64, |a, f| a.max(f.abs()));
            let _ = writeln!(
                s,
                "hammer record: {} samples every {:e} s from {} s, columns time_s, {}; peak force {peak} N",
                r.time_s.len(),
                r.interval_s,
                r.start_s,
                names.join(", ")
            );
        }
        Contents::Mcap(topics) => {
            let _ = writeln!(s, "MCAP: {} topic(s)", topics.len());
            for (name, t) in topics {
                let times: Vec<f64> = t
                    .samples
                    .iter()
                    .map(|&(ns, _)| ns as f64 * 1e-9 + t.offset_s)
                    .collect();
                let values: Vec<f64> = t.samples.iter().map(|&(_, v)| v).collect();
                let _ = writeln!(
                    s,
                    "topic {name}: {} messages, t {} s, values {} {}",
                    t.samples.len(),
                    range(&times),
                    range(&values),
                    t.unit.as_deref().unwrap_or("(no unit)")
                );
            }
        }
    }
    Ok(s)
}

/// A response as the table `convert` writes: the columns a `[[response]]`
/// CSV is read from (`freq_hz` with `re`, `im`, or with the column its
/// real trace is named by), so a converted file can be used as it is.
fn response_table(r: &response::FrequencyResponse) -> Table {
    let t = Table::new("converted").with("freq_hz", Some("Hz"), Values::F64(r.freq_hz.clone()));
    match &r.values {
        response::ResponseValues::Complex { re, im } => t
            .with("re", None, Values::F64(re.clone()))
            .with("im", None, Values::F64(im.clone())),
        response::ResponseValues::Real { holds, values } => {
            let (column, unit) = holds.column();
            t.with(column, unit, Values::F64(values.clone()))
        }
    }
}

fn describe_tdms(s: &mut String, f: &tdms::TdmsFile) {
    let _ = writeln!(
        s,
        "NI TDMS: {} segment(s), {} group(s)",
        f.segments,
        f.groups.len()
    );
    for (name, value) in &f.properties {
        let _ = writeln!(s, "  {name}: {value}");
    }
    for (i, g) in f.groups.iter().enumerate() {
        let _ = writeln!(s, "group {i} {:?}:", g.name);
        for (name, value) in &g.properties {
            let _ = writeln!(s, "    {name}: {value}");
        }
        for c in &g.channels {
            let unit = match c.property("unit_string") {
                Some(tdms::PropertyValue::Text(u)) => u.as_str(),
                _ => "",
            };
            let timing = c
                .number("wf_increment")
                .map_or(String::new(), |dt| format!(", Δt {dt} s"));
            let _ = writeln!(
                s,
                "  {:?} [{unit}]: {} {} values{timing}",
                c.name,
                c.values.len(),
                c.data_type
            );
        }
    }
}

fn describe_mat(s: &mut String, f: &mat::MatFile) {
    let _ = writeln!(s, "MATLAB MAT-file (level 5): {}", f.description);
    for v in &f.variables {
        let dims: Vec<String> = v.dims.iter().map(|d| d.to_string()).collect();
        let (complex, text) = match &v.values {
            mat::MatValues::Numeric { im: Some(_), .. } => ("complex ", String::new()),
            mat::MatValues::Numeric { .. } => ("", String::new()),
            mat::MatValues::Text(t) => ("", format!(" {t:?}")),
        };
        let _ = writeln!(
            s,
            "  {}: {} {complex}{}{text}",
            v.name,
            dims.join(" × "),
            v.class
        );
    }
    for (name, class) in &f.skipped {
        let _ = writeln!(
            s,
            "  {name}: {class} (not read: only numeric and text arrays are)"
        );
    }
}

/// A TDMS group as a table: `time_s` (the first channel's waveform timing)
/// and every numeric channel by name, all of one length.
fn tdms_table(path: &Path, g: &tdms::TdmsGroup) -> Result<Table> {
    let columns: Vec<(&tdms::TdmsChannel, &Vec<f64>)> = g
        .channels
        .iter()
        .filter_map(|c| match &c.values {
            tdms::ChannelValues::Real(v) => Some((c, v)),
            _ => None,
        })
        .collect();
    let bad = |message: String| Error::Input {
        path: path.to_owned(),
        message,
    };
    let Some(&(first, values)) = columns.first() else {
        return Err(bad(format!("group {:?} has no numeric channel", g.name)));
    };
    if let Some((c, v)) = columns.iter().find(|(_, v)| v.len() != values.len()) {
        return Err(bad(format!(
            "group {:?}: channel {:?} has {} values and {:?} {}; a table needs one length",
            g.name,
            c.name,
            v.len(),
            first.name,
            values.len()
        )));
    }
    let mut t = Table::new("converted");
    if let Some(dt) = first.number("wf_increment") {
        let t0 = first.number("wf_start_offset").unwrap_or(0.0);
        let time = (0..values.len()).map(|k| t0 + k as f64 * dt).collect();
        t = t.with("time_s", Some("s"), Values::F64(time));
    }
    for (c, v) in columns {
        let unit = match c.property("unit_string") {
            Some(tdms::PropertyValue::Text(u)) if !u.is_empty() => Some(u.as_str()),
            _ => None,
        };
        t = t.with(&c.name, unit, Values::F64(v.clone()));
    }
    Ok(t)
}

/// A MAT-file's numeric arrays with as many rows as the first one of
/// more than one row, a column each (`force_N_2` for a matrix's second,
/// `frf_re` and `frf_im` for a complex one); a row vector counts as a
/// column.
fn mat_table(path: &Path, f: &mat::MatFile) -> Result<Table> {
    let shape = |v: &mat::MatVariable| match v.rows_cols() {
        Some((1, n)) => Some((n, 1)),
        rc => rc,
    };
    let numeric = |v: &&mat::MatVariable| matches!(v.values, mat::MatValues::Numeric { .. });
    let Some(rows) = f
        .variables
        .iter()
        .filter(numeric)
        .filter_map(shape)
        .map(|(r, _)| r)
        .find(|&r| r > 1)
    else {
        return Err(Error::Input {
            path: path.to_owned(),
            message: "has no numeric vector or matrix to tabulate".into(),
        });
    };
    let mut t = Table::new("converted");
    for v in &f.variables {
        let (mat::MatValues::Numeric { re, im }, Some((r, cols))) = (&v.values, shape(v)) else {
            continue;
        };
        if r != rows {
            continue;
        }
        for k in 0..cols {
            let name = if cols == 1 {
                v.name.clone()
            } else {
                format!("{}_{}", v.name, k + 1)
            };
            let part = |x: &Vec<f64>| Values::F64(x[k * rows..(k + 1) * rows].to_vec());
            t = match im {
                Some(im) => t.with(&format!("{name}_re"), None, part(re)).with(
                    &format!("{name}_im"),
                    None,
                    part(im),
                ),
                None => t.with(&name, None, part(re)),
            };
        }
    }
    Ok(t)
}

/// An LVM segment as a table: `time_s` (the first channel's X column, or
/// its `X0` and `Delta_X`) and every channel by name.
fn lvm_table(seg: &stages::formats::lvm::LvmSegment) -> Table {
    let first = &seg.channels[0];
    let time = first.x.clone().unwrap_or_else(|| {
        (0..first.values.len())
            .map(|k| first.x0 + k as f64 * first.delta_x)
            .collect()
    });
    let mut t = Table::new("converted").with("time_s", Some("s"), Values::F64(time));
    for c in &seg.channels {
        t = t.with(&c.name, Some(&c.unit), Values::F64(c.values.clone()));
    }
    t
}

/// A time-domain trace as a table: `time_s` and its values.
fn time_table(x: &[f64], re: &[f64], im: Option<&Vec<f64>>) -> Table {
    let mut t = Table::new("converted")
        .with("time_s", Some("s"), Values::F64(x.to_vec()))
        .with("value", None, Values::F64(re.to_vec()));
    if let Some(im) = im {
        t = t.with("value_im", None, Values::F64(im.clone()));
    }
    t
}

/// The table `convert` writes: trace (or dataset) `how.trace` of the file.
fn table_of(path: &Path, how: ReadAs) -> Result<Table> {
    let pick = |n: usize| Error::Input {
        path: path.to_owned(),
        message: format!("--trace {}: the file has {n}", how.trace),
    };
    let as_response = |format| -> Result<Table> {
        let r = read_response(
            "convert",
            &[(name_of(path), read_bytes(path)?)],
            format,
            how,
        )?;
        Ok(response_table(&r))
    };
    Ok(match read("convert", path, how)? {
        Contents::Sdf(f) => {
            let n = f.traces.len();
            let tr = f.traces.get(how.trace).ok_or_else(|| pick(n))?;
            if tr.domain == 0 {
                as_response(response::Format::Sdf)?
            } else {
                time_table(&tr.x, &tr.re, tr.im.as_ref())
            }
        }
        Contents::Uff(fs) => {
            let n = fs.len();
            let f = fs.get(how.trace).ok_or_else(|| pick(n))?;
            if f.abscissa.data_type == 17 {
                time_table(&f.x, &f.re, f.im.as_ref())
            } else {
                as_response(response::Format::Uff)?
            }
        }
        Contents::Response(r) => response_table(&r),
        Contents::Record(r) => stages::formats::hammer::record_table("converted", &r),
        Contents::Lvm(f) => {
            let n = f.segments.len();
            let seg = f.segments.get(how.trace).ok_or_else(|| pick(n))?;
            lvm_table(seg)
        }
        Contents::Tdms(f) => {
            let n = f.groups.len();
            tdms_table(path, f.groups.get(how.trace).ok_or_else(|| pick(n))?)?
        }
        Contents::Mat(f) => mat_table(path, &f)?,
        Contents::Mcap(topics) => {
            // One row per sample time; every topic must share the first's.
            let mut it = topics.iter();
            let Some((_, first)) = it.next() else {
                return Err(Error::Input {
                    path: path.to_owned(),
                    message: "the recording has no topics".into(),
                });
            };
            let time: Vec<f64> = first
                .samples
                .iter()
                .map(|&(ns, _)| ns as f64 * 1e-9 + first.offset_s)
                .collect();
            let mut t = Table::new("converted").with("time_s", Some("s"), Values::F64(time));
            for (name, topic) in &topics {
                if topic
                    .samples
                    .iter()
                    .map(|s| s.0)
                    .ne(first.samples.iter().map(|s| s.0))
                {
                    return Err(Error::Input {
                        path: path.to_owned(),
                        message: format!(
                            "topic {name} is sampled at other times than the first topic; a table needs one time column"
                        ),
                    });
                }
                let values = topic.samples.iter().map(|&(_, v)| v).collect();
                t = t.with(
                    name.trim_start_matches('/'),
                    topic.unit.as_deref(),
                    Values::F64(values),
                );
            }
            t
        }
    })
}

/// A table the pipeline published in Parquet (a long simulation's
/// histories) as CSV.
fn convert_parquet(fence: &crate::fence::Fence, input: &Path, output: &Path) -> Result<String> {
    if extension(output) != "csv" {
        return Err(Error::Input {
            path: output.to_owned(),
            message: "a Parquet table converts to .csv only".into(),
        });
    }
    let bytes = read_bytes(input)?;
    let unreadable = |why: String| Error::Input {
        path: input.to_owned(),
        message: format!("is not a readable Parquet table: {why}"),
    };
    // Polars' own checks come first; a panic on what they miss is still
    // an error naming the file.
    let csv = std::panic::catch_unwind(|| crate::artifact::parquet_to_csv(&bytes))
        .map_err(|_| unreadable("the reader gave up on its content".into()))?
        .map_err(|e| unreadable(e.to_string()))?;
    crate::store::write_atomic(fence, output, &csv)?;
    let rows = csv
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        .saturating_sub(1);
    Ok(format!("wrote {rows} rows to {}\n", output.display()))
}

/// Converts `input` (a lab file, or a table the pipeline published in
/// Parquet) to `output` (`.csv`, `.parquet`, or `.mcap` for a time
/// record), refusing to write inside the raw-data directory.
pub fn convert(input: &Path, output: &Path, how: ReadAs, raw_dir: &Path) -> Result<String> {
    let fence = crate::fence::Fence::all_but(raw_dir)?;
    fence.check(output)?;
    let failed = |message: String| Error::Artifact {
        stage: "convert",
        message,
    };
    if extension(input) == "parquet" {
        return convert_parquet(&fence, input, output);
    }
    let table = table_of(input, how)?;
    let bytes = match output.extension().and_then(|e| e.to_str()) {
        Some(ext @ ("csv" | "parquet")) => {
            let (csv, parquet) = encode_table(&table).map_err(|e| failed(e.to_string()))?;
            if ext == "csv" { csv } else { parquet }
        }
        Some("mcap") => {
            let recording = Recording::of_time_table(&table).ok_or_else(|| Error::Input {
                path: input.to_owned(),
                message: "holds no time record (a first column time_s), so it has no MCAP form; \
                          convert it to .csv or .parquet"
                    .into(),
            })?;
            stages::output::table::encode_mcap(&recording, mcap::Compression::Zstd)
                .map_err(|e| failed(e.to_string()))?
        }
        _ => {
            return Err(Error::Input {
                path: output.to_owned(),
                message: "the output must end .csv, .parquet or .mcap (a time record)".into(),
            });
        }
    };
    crate::store::write_atomic(&fence, output, &bytes)?;
    Ok(format!(
        "wrote {} rows to {}\n",
        table.height(),
        output.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The list `status` judges lab files by is the readers' own: every
    /// extension in it has a format, and one outside it has none.
    #[test]
    fn every_lab_extension_has_a_reader() {
        for ext in LAB_EXTENSIONS {
            let path = std::path::PathBuf::from(format!("x.{ext}"));
            let found = format_of("inspect", &path, b"time_s,force_N\n", None);
            assert!(found.is_ok(), "{ext}: {found:?}");
        }
        assert!(format_of("inspect", Path::new("x.md"), b"", None).is_err());
    }
}
