//! Stage `hammer`: impact-hammer force records read from the lab's CSV files
//! (paper §5.3: a PCB hammer's force against time, saved by the analyzer).
//!
//! A record is a time column, a force column and optionally response
//! columns (a sensor voltage, an acceleration) recorded with it. The reader
//! is a pure function from the file's bytes to a typed [`HammerRecord`];
//! parsing is polars', so a million-sample record reads in a fraction of a
//! second, and validation is one pass over the parsed columns. Every problem
//! is reported with the file, the line and the column.

use crate::error::{Error, Result};
use crate::formats::budget::Budget;
use crate::formats::units;
use crate::output::table::{Table, Values};
use polars::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Cursor;

/// One `[[hammer]]` entry of the config: a record and what it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HammerConfig {
    /// The CSV file, relative to the raw-data directory.
    pub file: String,
    /// Where along the beam the hammer struck, m from the root.
    pub impact_m: f64,
    /// Name of the time column (seconds).
    #[serde(default = "default_time")]
    pub time_column: String,
    /// Name of the force column.
    #[serde(default = "default_force")]
    pub force_column: String,
    /// The force column's unit ([`crate::formats::units::force_factor`]).
    #[serde(default = "default_force_unit")]
    pub force_unit: String,
    /// The hammer's sensitivity, N per recorded unit, for a force recorded
    /// in a unit that is not a force (V, mV, g).
    #[serde(default)]
    pub force_n_per_unit: Option<f64>,
    /// Response columns recorded with the force, with their units.
    #[serde(default)]
    pub responses: Vec<ResponseColumn>,
    /// Largest accepted deviation of a time step from the mean step, as a
    /// fraction of it (timestamps are printed with finite digits).
    #[serde(default = "default_time_tolerance")]
    pub time_tolerance: f64,
}

impl HammerConfig {
    /// A record in `file`, struck at `impact_m`, with the default column
    /// names, no response columns and the default time tolerance.
    pub fn new(file: &str, impact_m: f64) -> Self {
        HammerConfig {
            file: file.to_owned(),
            impact_m,
            time_column: default_time(),
            force_column: default_force(),
            force_unit: default_force_unit(),
            force_n_per_unit: None,
            responses: Vec::new(),
            time_tolerance: default_time_tolerance(),
        }
    }
}

/// One `[[hammer_point]]` entry: every hit of an impact test at one place
/// (a roving hammer's point, or a fixed one), in one or more files. Each
/// file is read as a [`HammerConfig`] record would be; an `.lvm` file
/// gives one hit per segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HammerPoint {
    /// The point's name in outputs and the report (`p3`, `tip`).
    pub name: String,
    /// Where the hammer struck, m from the root.
    pub impact_m: f64,
    /// The record files, relative to the raw-data directory.
    pub files: Vec<String>,
    #[serde(default = "default_time")]
    pub time_column: String,
    #[serde(default = "default_force")]
    pub force_column: String,
    #[serde(default = "default_force_unit")]
    pub force_unit: String,
    #[serde(default)]
    pub force_n_per_unit: Option<f64>,
    /// The responses recorded with the force (point sensors, usually).
    pub responses: Vec<ResponseColumn>,
    #[serde(default = "default_time_tolerance")]
    pub time_tolerance: f64,
}

impl HammerPoint {
    /// The record entry `file` of this point is read with.
    pub fn hit(&self, file: &str) -> HammerConfig {
        HammerConfig {
            file: file.to_owned(),
            impact_m: self.impact_m,
            time_column: self.time_column.clone(),
            force_column: self.force_column.clone(),
            force_unit: self.force_unit.clone(),
            force_n_per_unit: self.force_n_per_unit,
            responses: self.responses.clone(),
            time_tolerance: self.time_tolerance,
        }
    }
}

/// Checks the `[[hammer_point]]` entries: names unique, files and
/// responses given, places on the beam.
pub fn validate_points(points: &[HammerPoint], length_m: f64) -> Result<()> {
    for (i, p) in points.iter().enumerate() {
        let key = |f: &str| format!("hammer_point[{i}].{f}");
        if p.files.is_empty() {
            return Err(Error::invalid(
                &key("files"),
                "[]",
                "at least one record file",
            ));
        }
        if p.responses.is_empty() {
            return Err(Error::invalid(
                &key("responses"),
                "[]",
                "at least one response channel",
            ));
        }
        if let Some(j) = points[..i].iter().position(|q| q.name == p.name) {
            return Err(Error::invalid(
                &key("name"),
                format!("{:?}", p.name),
                format!("a name no other point has (hammer_point[{j}] has it)"),
            ));
        }
        validate_entry(&p.hit(""), &format!("hammer_point[{i}]"), length_m)?;
    }
    Ok(())
}

/// A response column of a hammer record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResponseColumn {
    pub column: String,
    pub unit: String,
    /// What the column measures, so the Duhamel stage compares it with the
    /// right simulated signal and the FRF stage knows its motion.
    #[serde(default)]
    pub measures: Measures,
    /// Where a point sensor (`displacement`, `velocity`, `acceleration`)
    /// sits, m from the root; required for those, refused for the others.
    #[serde(default)]
    pub at_m: Option<f64>,
}

/// The simulated signal a recorded response corresponds to, up to the
/// instrument's scale factor (which the comparison estimates).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measures {
    /// The first PZT pair used as a sensor: its voltage follows the slope
    /// difference `ψ'(r2) − ψ'(r1)` across the pair.
    #[default]
    Sensor,
    /// The rate of that slope difference (a differentiated sensor).
    SensorRate,
    /// The tip's deflection (a displacement probe).
    TipDisplacement,
    /// The tip's velocity (a laser vibrometer).
    TipVelocity,
    /// The deflection at the column's `at_m` (a displacement probe there).
    Displacement,
    /// The velocity at `at_m` (a laser vibrometer's spot).
    Velocity,
    /// The acceleration at `at_m` (an accelerometer).
    Acceleration,
}

impl Measures {
    /// The power of `s` between a displacement-like signal and this one:
    /// 0 for a deflection or the sensor's slope, 1 for their rates, 2 for
    /// an acceleration.
    pub fn power(self) -> i32 {
        match self {
            Measures::Sensor | Measures::TipDisplacement | Measures::Displacement => 0,
            Measures::SensorRate | Measures::TipVelocity | Measures::Velocity => 1,
            Measures::Acceleration => 2,
        }
    }

    /// Whether this is a point sensor's motion (a displacement, a velocity
    /// or an acceleration somewhere along the beam), which must say where
    /// it is.
    pub fn is_point_motion(self) -> bool {
        matches!(
            self,
            Measures::Displacement | Measures::Velocity | Measures::Acceleration
        )
    }
}

fn default_time() -> String {
    "time_s".into()
}
fn default_force_unit() -> String {
    "N".into()
}
fn default_force() -> String {
    "force_N".into()
}
fn default_time_tolerance() -> f64 {
    0.01
}

/// A sampled signal with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Signal {
    pub name: String,
    pub unit: String,
    /// What it measures, from its config entry.
    #[serde(default)]
    pub measures: Measures,
    /// Where a point sensor sits, m from the root.
    #[serde(default)]
    pub at_m: Option<f64>,
    pub values: Vec<f64>,
}

/// A validated hammer record: uniformly sampled, no gaps, in SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HammerRecord {
    /// The file it came from, as the config names it.
    pub file: String,
    pub impact_m: f64,
    /// Time of the first sample, s.
    pub start_s: f64,
    /// Mean sampling interval, s.
    pub interval_s: f64,
    pub time_s: Vec<f64>,
    pub force_n: Vec<f64>,
    pub responses: Vec<Signal>,
}

/// What the `hammer` stage says of a validated record: its extent, not its
/// samples (those stay in the lab's file, which the simulation reads).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordSummary {
    pub file: String,
    pub impact_m: f64,
    pub samples: usize,
    pub interval_s: f64,
    pub duration_s: f64,
    pub peak_force_n: f64,
    /// The recorded responses beside the force: `name [unit]`.
    pub responses: Vec<String>,
}

impl HammerRecord {
    pub fn summary(&self) -> RecordSummary {
        RecordSummary {
            file: self.file.clone(),
            impact_m: self.impact_m,
            samples: self.time_s.len(),
            interval_s: self.interval_s,
            duration_s: self.time_s.last().copied().unwrap_or(self.start_s) - self.start_s,
            peak_force_n: self.force_n.iter().fold(0.0, |a: f64, f| a.max(f.abs())),
            responses: self
                .responses
                .iter()
                .map(|r| format!("{} [{}]", r.name, r.unit))
                .collect(),
        }
    }
}

/// The 1-based line of the file holding data row `row` (after the header).
fn line_of(row: usize) -> usize {
    row + 2
}

/// Locates the first cell of `column` that does not parse as a number, for
/// an error message; the slow path, taken only when polars refused a file.
fn first_bad_cell(text: &str, column: &str) -> Option<(usize, String)> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next()?.split(',').map(str::trim).collect();
    let c = header.iter().position(|h| *h == column)?;
    for (i, line) in lines.enumerate() {
        let cell = line.split(',').nth(c).unwrap_or("").trim();
        if cell.parse::<f64>().is_err() {
            return Some((i + 2, cell.to_owned()));
        }
    }
    None
}

/// Reads one hammer record from its CSV bytes.
pub fn read_csv(cfg: &HammerConfig, bytes: &[u8]) -> Result<HammerRecord> {
    let file = cfg.file.as_str();
    let text = crate::formats::csv::as_text(file, bytes)?;
    crate::formats::csv::check_fields(file, bytes)?;
    let header = crate::formats::csv::header(text);
    crate::formats::csv::check_unique(file, &header)?;
    let wanted: Vec<&str> = [cfg.time_column.as_str(), cfg.force_column.as_str()]
        .into_iter()
        .chain(cfg.responses.iter().map(|r| r.column.as_str()))
        .collect();
    for w in &wanted {
        crate::formats::csv::require_column(
            file,
            &header,
            w,
            format!("a column `{w}` (the columns {})", wanted.join(", ")),
        )?;
    }
    // A column the entry does not declare is refused rather than dropped:
    // it is a response the user forgot to list, or a misspelt one.
    crate::formats::csv::check_columns(file, &header, &wanted)?;
    let schema: Schema = wanted
        .iter()
        .map(|w| Field::new(PlSmallStr::from(*w), DataType::Float64))
        .collect();
    let df = crate::formats::csv::parse_guarded(file, || {
        CsvReadOptions::default()
            .with_has_header(true)
            .with_schema_overwrite(Some(Arc::new(schema)))
            .with_columns(Some(wanted.iter().map(|w| PlSmallStr::from(*w)).collect()))
            .into_reader_with_file_handle(Cursor::new(bytes))
            .finish()
    })?
    .map_err(|e| {
        let located = wanted
            .iter()
            .find_map(|w| first_bad_cell(text, w).map(|(l, c)| (l, c, *w)));
        match located {
            Some((line, cell, column)) => Error::data(
                file,
                format!("line {line}, column {column}"),
                format!("{cell:?}"),
                "a number",
            ),
            None => Error::data(
                file,
                "the CSV",
                format!("unparsable content ({e})"),
                "a CSV table",
            ),
        }
    })?;
    let column = |name: &str| -> Result<Vec<f64>> {
        let bad =
            |e: PolarsError| Error::data(file, format!("column {name}"), e.to_string(), "numbers");
        let ca = df
            .column(name)
            .and_then(|c| c.f64().cloned())
            .map_err(bad)?;
        let ca = ca.rechunk().into_owned();
        let at = |row: usize| format!("line {}, column {name}", line_of(row));
        if ca.null_count() > 0 {
            let row = ca.iter().position(|v| v.is_none()).unwrap_or(0);
            return Err(Error::data(file, at(row), "an empty cell", "a number"));
        }
        let values = ca.cont_slice().map_err(bad)?.to_vec();
        if let Some(row) = values.iter().position(|x| !x.is_finite()) {
            return Err(Error::data(
                file,
                at(row),
                values[row].to_string(),
                "a finite number",
            ));
        }
        Ok(values)
    };
    let time_s = column(&cfg.time_column)?;
    let force_n = column(&cfg.force_column)?;
    let responses = cfg
        .responses
        .iter()
        .map(|r| {
            Ok(Signal {
                name: r.column.clone(),
                unit: r.unit.clone(),
                measures: r.measures,
                at_m: r.at_m,
                values: column(&r.column)?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let at = |i: usize| format!("line {}, column {}", line_of(i), cfg.time_column);
    assemble(cfg, time_s, force_n, responses, &at)
}

/// Checks the sampling and builds the record; `at(i)` says where sample
/// `i` is in the file, for errors.
fn assemble(
    cfg: &HammerConfig,
    time_s: Vec<f64>,
    force_n: Vec<f64>,
    responses: Vec<Signal>,
    at: &dyn Fn(usize) -> String,
) -> Result<HammerRecord> {
    let file = cfg.file.as_str();
    if time_s.len() < 2 {
        return Err(Error::data(
            file,
            "data",
            format!("{} samples", time_s.len()),
            "at least two samples",
        ));
    }
    for i in 1..time_s.len() {
        if time_s[i] <= time_s[i - 1] {
            return Err(Error::data(
                file,
                at(i),
                format!("time {} s after {} s before it", time_s[i], time_s[i - 1]),
                "strictly increasing time",
            ));
        }
    }
    let n = time_s.len();
    let interval_s = (time_s[n - 1] - time_s[0]) / (n - 1) as f64;
    for i in 1..n {
        let step = time_s[i] - time_s[i - 1];
        if (step - interval_s).abs() > cfg.time_tolerance * interval_s {
            return Err(Error::data(
                file,
                at(i),
                format!("a time step of {step:e} s"),
                format!(
                    "uniform sampling at {interval_s:e} s within {} %",
                    cfg.time_tolerance * 100.0
                ),
            ));
        }
    }
    let (force_n, responses) = in_si_units(cfg, force_n, responses)?;
    Ok(HammerRecord {
        file: cfg.file.clone(),
        impact_m: cfg.impact_m,
        start_s: time_s[0],
        interval_s,
        time_s,
        force_n,
        responses,
    })
}

/// The force in N and every response in the SI unit of what it measures,
/// from the units the entry declares ([`units`]).
fn in_si_units(
    cfg: &HammerConfig,
    mut force: Vec<f64>,
    mut responses: Vec<Signal>,
) -> Result<(Vec<f64>, Vec<Signal>)> {
    let key = format!("the entry of {}", cfg.file);
    let to_n = units::force_factor(&cfg.force_unit, cfg.force_n_per_unit, &key)?;
    if to_n != 1.0 {
        force.iter_mut().for_each(|f| *f *= to_n);
    }
    // An empty unit is a column read as recorded (`pipeline inspect`);
    // a config entry always declares one (`validate_entry`).
    for s in responses.iter_mut().filter(|s| !s.unit.is_empty()) {
        let (factor, si) =
            units::response_factor(&s.unit, s.measures, &format!("{key}: {}", s.name))?;
        if factor != 1.0 {
            s.values.iter_mut().for_each(|v| *v *= factor);
        }
        s.unit = si.to_owned();
    }
    Ok((force, responses))
}

/// One topic of an MCAP recording: its samples as (log time ns, value).
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    /// The channel's `time_offset_s` metadata (0 when absent).
    pub offset_s: f64,
    /// The channel's `unit` metadata, if any.
    pub unit: Option<String>,
    pub samples: Vec<(u64, f64)>,
}

/// Every topic of an MCAP recording of JSON `{"value": v}` messages, as the
/// pipeline writes them; `file` names it in errors.
pub fn mcap_topics(file: &str, bytes: &[u8]) -> Result<std::collections::BTreeMap<String, Topic>> {
    mcap_topics_within(file, bytes, &Budget::for_file(file))
}

/// [`mcap_topics`] within `budget`: the chunks' uncompressed bytes and 16
/// bytes per sample (its time and value) count against it.
pub fn mcap_topics_within(
    file: &str,
    bytes: &[u8],
    budget: &Budget,
) -> Result<std::collections::BTreeMap<String, Topic>> {
    if !bytes.starts_with(b"\x89MCAP0\r\n") {
        let found: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
        return Err(Error::data(
            file,
            "the recording",
            format!("magic bytes [{}]", found.join(" ")),
            "an MCAP file (89 4d 43 41 50 30 0d 0a)",
        ));
    }
    super::mcap_layout::check_lengths(bytes, budget).map_err(|(at, found)| {
        Error::data(
            file,
            format!("byte {at}"),
            found,
            "lengths within their records and the input budget (an MCAP file of \
             uncompressed, lz4 or zstd chunks)",
        )
    })?;
    // The walk above checks every length the crate trusts; a panic inside
    // the crate on something it missed still becomes an error naming the
    // file, never a crash.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        messages(file, bytes, budget)
    }))
    .map_err(|_| {
        Error::data(
            file,
            "the recording",
            "content the MCAP reader could not handle",
            "an MCAP file",
        )
    })?
}

/// Every message of a checked recording, by topic.
fn messages(
    file: &str,
    bytes: &[u8],
    budget: &Budget,
) -> Result<std::collections::BTreeMap<String, Topic>> {
    let mut topics: std::collections::BTreeMap<String, Topic> = Default::default();
    let stream = mcap::MessageStream::new(bytes)
        .map_err(|e| Error::data(file, "the recording", e.to_string(), "an MCAP file"))?;
    for (index, message) in stream.enumerate() {
        let m = message.map_err(|e| {
            Error::data(
                file,
                format!("message {index}"),
                e.to_string(),
                "a readable MCAP message",
            )
        })?;
        let bad = |found: String| {
            Error::data(
                file,
                format!("message {index} on {}", m.channel.topic),
                found,
                "a JSON object of finite numbers ({\"value\": v}, or one per signal)",
            )
        };
        let fields = serde_json::from_slice::<serde_json::Map<String, serde_json::Value>>(&m.data)
            .map_err(|_| bad(String::from_utf8_lossy(&m.data).chars().take(60).collect()))?;
        let offset = m
            .channel
            .metadata
            .get("time_offset_s")
            .and_then(|o| o.parse().ok())
            .unwrap_or(0.0);
        let units: serde_json::Map<String, serde_json::Value> = m
            .channel
            .metadata
            .get("units")
            .and_then(|u| serde_json::from_str(u).ok())
            .unwrap_or_default();
        // One signal a channel (`{"value": v}` on `/force_N`), or every
        // signal in one message (`{"force_N": …, "sensor_V": …}`), as
        // `encode_mcap` writes them now.
        let single = fields.len() == 1 && fields.contains_key("value");
        // A time and a value per sample, in vectors grown by pushing.
        budget.pushed(2 * fields.len(), || format!("message {index}'s samples"))?;
        for (key, value) in &fields {
            let value = value
                .as_f64()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{key}: {value}")))?;
            let (topic, unit) = if single {
                (
                    m.channel.topic.clone(),
                    m.channel.metadata.get("unit").cloned(),
                )
            } else {
                let unit = units.get(key).and_then(|u| u.as_str()).map(str::to_owned);
                (format!("/{key}"), unit)
            };
            topics
                .entry(topic)
                .or_insert_with(|| Topic {
                    offset_s: offset,
                    unit,
                    samples: Vec::new(),
                })
                .samples
                .push((m.log_time, value));
        }
    }
    Ok(topics)
}

/// Reads one hammer record from an MCAP recording, in either of two JSON
/// layouts: one message per time step with every signal by name
/// (`{"force_N": …, "sensor_V": …}`, units in the channel's `units`
/// metadata), as [`crate::output::table::encode_mcap`] writes them; or one channel
/// per signal, topic `/<column>`, messages `{"value": v}`. Chunks may be
/// uncompressed, LZ4 or Zstandard. A channel's `time_offset_s` metadata, if present,
/// shifts its times.
pub fn read_mcap(cfg: &HammerConfig, bytes: &[u8]) -> Result<HammerRecord> {
    let file = cfg.file.as_str();
    let mut topics = mcap_topics(file, bytes)?;
    let known: Vec<String> = topics.keys().cloned().collect();
    let mut take = |column: &str| -> Result<(f64, Vec<(u64, f64)>)> {
        let topic = format!("/{column}");
        topics
            .remove(&topic)
            .map(|t| (t.offset_s, t.samples))
            .ok_or_else(|| {
                Error::data(
                    file,
                    "the recording",
                    format!("topics {}", known.join(", ")),
                    format!("a topic `{topic}`"),
                )
            })
    };
    let (offset, force) = take(&cfg.force_column)?;
    let time_s: Vec<f64> = force
        .iter()
        .map(|&(ns, _)| ns as f64 * 1e-9 + offset)
        .collect();
    let force_n: Vec<f64> = force.iter().map(|&(_, v)| v).collect();
    let mut responses = Vec::new();
    for r in &cfg.responses {
        let (_, samples) = take(&r.column)?;
        if let Some(k) = (0..samples.len().max(force.len()))
            .find(|&k| samples.get(k).map(|s| s.0) != force.get(k).map(|f| f.0))
        {
            return Err(Error::data(
                file,
                format!("message {k} on /{}", r.column),
                "a sample at another time than the force's (or a missing one)",
                "one sample per force sample, at the same time",
            ));
        }
        responses.push(Signal {
            name: r.column.clone(),
            unit: r.unit.clone(),
            measures: r.measures,
            at_m: r.at_m,
            values: samples.iter().map(|&(_, v)| v).collect(),
        });
    }
    let at = |i: usize| format!("message {i} on /{}", cfg.force_column);
    assemble(cfg, time_s, force_n, responses, &at)
}

/// Reads a record in the format its file name says: `.mcap`, CSV, or a
/// file that may hold several hits (`.lvm`, `.tdms`) holding one.
pub fn read(cfg: &HammerConfig, bytes: &[u8]) -> Result<HammerRecord> {
    let name = cfg.file.to_ascii_lowercase();
    if name.ends_with(".mcap") {
        return read_mcap(cfg, bytes);
    }
    if ![".lvm", ".tdms", ".mat"].iter().any(|e| name.ends_with(e)) {
        return read_csv(cfg, bytes);
    }
    let mut hits = read_hits(cfg, bytes)?;
    match hits.len() {
        1 => Ok(hits.remove(0)),
        n => Err(Error::data(
            &cfg.file,
            "the file",
            format!("{n} hits (segments, groups or columns)"),
            "one hit per [[hammer]] record (a file of several hits belongs to a \
             [[hammer_point]])",
        )),
    }
}

/// The names an entry may give a record's columns by: a CSV's header, an
/// MCAP recording's topics (without their `/`), the channels of a
/// LabVIEW file's first segment and of a TDMS file's first group that
/// holds `cfg.force_column` (of its first group if none does), a
/// MAT-file's variables. What `pipeline add` offers as the record's
/// responses, beside its time and force.
pub fn channels(cfg: &HammerConfig, bytes: &[u8]) -> Result<Vec<String>> {
    let file = cfg.file.as_str();
    let name = file.to_ascii_lowercase();
    Ok(if name.ends_with(".mcap") {
        let topics = mcap_topics(file, bytes)?;
        let bare = |t: &String| t.strip_prefix('/').unwrap_or(t).to_owned();
        topics.keys().map(bare).collect()
    } else if name.ends_with(".lvm") {
        let parsed = crate::formats::lvm::read(file, bytes)?;
        let first = parsed.segments.first();
        first.map_or_else(Vec::new, |s| {
            s.channels.iter().map(|c| c.name.clone()).collect()
        })
    } else if name.ends_with(".tdms") {
        let parsed = crate::formats::tdms::read(file, bytes)?;
        let holds_force = |g: &&crate::formats::tdms::TdmsGroup| {
            g.channels.iter().any(|c| c.name == cfg.force_column)
        };
        let group = parsed
            .groups
            .iter()
            .find(holds_force)
            .or(parsed.groups.first());
        group.map_or_else(Vec::new, |g| {
            g.channels.iter().map(|c| c.name.clone()).collect()
        })
    } else if name.ends_with(".mat") {
        crate::formats::mat::read(file, bytes)?.names()
    } else {
        crate::formats::csv::header(crate::formats::csv::as_text(file, bytes)?)
    })
}

/// Every hit in a record file: one for CSV and MCAP, one per segment of a
/// LabVIEW measurement file (a triggered acquisition writes a segment a
/// hit), one per group of a TDMS file that holds the force channel, one
/// per column of a MAT-file's force array.
pub fn read_hits(cfg: &HammerConfig, bytes: &[u8]) -> Result<Vec<HammerRecord>> {
    let name = cfg.file.to_ascii_lowercase();
    if name.ends_with(".lvm") {
        read_lvm(cfg, bytes)
    } else if name.ends_with(".tdms") {
        read_tdms(cfg, bytes)
    } else if name.ends_with(".mat") {
        read_mat(cfg, bytes)
    } else {
        read(cfg, bytes).map(|r| vec![r])
    }
}

/// The hits of a TDMS file: every group with a channel named
/// `force_column` is one (LabVIEW logs a triggered acquisition as a group
/// per trigger), except the decimated copies SignalExpress adds for its
/// viewer (`DecimationLevel` above 0). Time is the group's `time_column`
/// channel if it has one, else the force channel's waveform timing
/// (`wf_increment`, `wf_start_offset`).
fn read_tdms(cfg: &HammerConfig, bytes: &[u8]) -> Result<Vec<HammerRecord>> {
    use crate::formats::tdms::{self, ChannelValues, PropertyValue};
    let parsed = tdms::read(&cfg.file, bytes)?;
    let decimated = |g: &tdms::TdmsGroup| matches!(g.property("DecimationLevel"), Some(PropertyValue::Number(l)) if *l > 0.0);
    let groups: Vec<&tdms::TdmsGroup> = parsed
        .groups
        .iter()
        .filter(|g| !decimated(g) && g.channels.iter().any(|c| c.name == cfg.force_column))
        .collect();
    if groups.is_empty() {
        let names: Vec<String> = parsed
            .groups
            .iter()
            .flat_map(|g| {
                g.channels
                    .iter()
                    .map(move |c| format!("{}/{}", g.name, c.name))
            })
            .collect();
        return Err(Error::data(
            &cfg.file,
            "the file",
            format!("channels {}", crate::formats::csv::names(&names)),
            format!("a group with a channel `{}`", cfg.force_column),
        ));
    }
    let several = groups.len() > 1;
    let hit = |g: &tdms::TdmsGroup| {
        let place = format!("group {:?}", g.name);
        let find = |column: &str| -> Result<(&tdms::TdmsChannel, Vec<f64>)> {
            let ch = g
                .channels
                .iter()
                .find(|c| c.name == column)
                .ok_or_else(|| {
                    let names: Vec<&str> = g.channels.iter().map(|c| c.name.as_str()).collect();
                    Error::data(
                        &cfg.file,
                        place.clone(),
                        format!("channels {}", crate::formats::csv::names(&names)),
                        format!("a channel `{column}`"),
                    )
                })?;
            match &ch.values {
                ChannelValues::Real(v) => Ok((ch, v.clone())),
                _ => Err(Error::data(
                    &cfg.file,
                    format!("{place}, channel {column:?}"),
                    format!("{} values", ch.data_type),
                    "numeric samples",
                )),
            }
        };
        let (force, force_n) = find(&cfg.force_column)?;
        let time_s = if g.channels.iter().any(|c| c.name == cfg.time_column) {
            find(&cfg.time_column)?.1
        } else {
            match force.number("wf_increment") {
                Some(dt) if dt.is_finite() && dt > 0.0 => {
                    let t0 = force.number("wf_start_offset").unwrap_or(0.0);
                    (0..force_n.len()).map(|i| t0 + i as f64 * dt).collect()
                }
                found => {
                    return Err(Error::data(
                        &cfg.file,
                        format!("{place}, channel {:?}", cfg.force_column),
                        format!(
                            "wf_increment {found:?} and no channel `{}`",
                            cfg.time_column
                        ),
                        "a positive wf_increment (s) or a time channel",
                    ));
                }
            }
        };
        let responses = cfg
            .responses
            .iter()
            .map(|r| {
                find(&r.column).map(|(_, values)| Signal {
                    name: r.column.clone(),
                    unit: r.unit.clone(),
                    measures: r.measures,
                    at_m: r.at_m,
                    values,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let file = if several {
            format!("{} ({place})", cfg.file)
        } else {
            cfg.file.clone()
        };
        let one = HammerConfig {
            file,
            ..cfg.clone()
        };
        let at = |i: usize| format!("{place}, sample {i}");
        assemble(&one, time_s, force_n, responses, &at)
    };
    groups.into_iter().map(hit).collect()
}

/// The segments of an `.lvm` file as records: the force and response
/// channels by name, time from the X column or from `X0` and `Delta_X`
/// (`time_column` does not apply).
fn read_lvm(cfg: &HammerConfig, bytes: &[u8]) -> Result<Vec<HammerRecord>> {
    let parsed = crate::formats::lvm::read(&cfg.file, bytes)?;
    let several = parsed.segments.len() > 1;
    let hit = |(k, seg): (usize, &crate::formats::lvm::LvmSegment)| {
        let place = format!("the segment at line {}", seg.line);
        let names: Vec<&str> = seg.channels.iter().map(|c| c.name.as_str()).collect();
        let find = |column: &str| {
            let missing = || match seg.skipped.iter().find(|s| s.name == column) {
                Some(s) => Error::data(
                    &cfg.file,
                    format!("line {}, channel {column:?}", s.line),
                    "an empty field (the channel is skipped)",
                    "a value in every row of the channels the entry reads",
                ),
                None => Error::data(
                    &cfg.file,
                    place.clone(),
                    format!("channels {}", crate::formats::csv::names(&names)),
                    format!("a channel `{column}`"),
                ),
            };
            seg.channels
                .iter()
                .find(|c| c.name == column)
                .ok_or_else(missing)
        };
        let force = find(&cfg.force_column)?;
        let time_s = match &force.x {
            Some(x) => x.clone(),
            None if force.delta_x.is_finite() && force.delta_x > 0.0 => (0..force.values.len())
                .map(|i| force.x0 + i as f64 * force.delta_x)
                .collect(),
            None => {
                return Err(Error::data(
                    &cfg.file,
                    place,
                    format!("Delta_X {}", force.delta_x),
                    "a positive sampling interval (or X columns)",
                ));
            }
        };
        let responses = cfg
            .responses
            .iter()
            .map(|r| {
                find(&r.column).map(|c| Signal {
                    name: r.column.clone(),
                    unit: r.unit.clone(),
                    measures: r.measures,
                    at_m: r.at_m,
                    values: c.values.clone(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let file = if several {
            format!("{} (segment {})", cfg.file, k + 1)
        } else {
            cfg.file.clone()
        };
        let one = HammerConfig {
            file,
            ..cfg.clone()
        };
        let at = |i: usize| format!("line {}", seg.line + i);
        assemble(&one, time_s, force.values.clone(), responses, &at)
    };
    parsed.segments.iter().enumerate().map(hit).collect()
}

/// Encodes a record as the CSV [`read_csv`] reads with `cfg`'s column names:
/// time in the shortest form that reads back exactly, force to 0.1 mN and
/// responses to six significant digits, as a data-acquisition export would
/// print them.
pub fn write_csv(cfg: &HammerConfig, r: &HammerRecord) -> Result<Vec<u8>> {
    let n = r.time_s.len();
    let lengths_agree = r.force_n.len() == n && r.responses.iter().all(|s| s.values.len() == n);
    if !lengths_agree || r.responses.len() != cfg.responses.len() {
        return Err(Error::data(
            &cfg.file,
            "the record",
            "signals of different lengths, or responses the config does not name",
            "one value of each configured signal per sample",
        ));
    }
    let mut out = format!("{},{}", cfg.time_column, cfg.force_column);
    for c in &cfg.responses {
        out.push(',');
        out.push_str(&c.column);
    }
    out.push('\n');
    for k in 0..n {
        out.push_str(&format!("{},{:.4}", r.time_s[k], r.force_n[k]));
        for s in &r.responses {
            out.push_str(&format!(",{:.5E}", s.values[k]));
        }
        out.push('\n');
    }
    Ok(out.into_bytes())
}

/// The hits of a MAT-file: the variables `force_column` and each
/// response's `column` are arrays of samples × hits (a vector is one hit),
/// all of one shape; `time_column` is a vector of one time per sample, or
/// a scalar, the sampling interval in seconds.
fn read_mat(cfg: &HammerConfig, bytes: &[u8]) -> Result<Vec<HammerRecord>> {
    use crate::formats::mat::{self, MatValues};
    let parsed = mat::read(&cfg.file, bytes)?;
    let array = |name: &str| -> Result<(Vec<f64>, usize, usize)> {
        let missing = || {
            Error::data(
                &cfg.file,
                "the file",
                format!("variables {}", parsed.names().join(", ")),
                format!("a variable `{name}`"),
            )
        };
        let v = parsed.variable(name).ok_or_else(missing)?;
        let (rows, cols) = match (v.rows_cols(), &v.values) {
            (Some((1, n)), MatValues::Numeric { im: None, .. }) => (n, 1),
            (Some(rc), MatValues::Numeric { im: None, .. }) => rc,
            _ => {
                return Err(Error::data(
                    &cfg.file,
                    format!("variable {name:?}"),
                    format!("a {} array of dimensions {:?}", v.class, v.dims),
                    "a real vector, or a matrix of samples × hits",
                ));
            }
        };
        let MatValues::Numeric { re, .. } = &v.values else {
            return Err(missing());
        };
        Ok((re.clone(), rows, cols))
    };
    let (force, samples, hits) = array(&cfg.force_column)?;
    let (time, t_rows, _) = array(&cfg.time_column)?;
    let time_s: Vec<f64> = match time.as_slice() {
        [dt] if dt.is_finite() && *dt > 0.0 => (0..samples).map(|i| i as f64 * dt).collect(),
        _ if t_rows == samples && time.len() == samples => time,
        _ => {
            return Err(Error::data(
                &cfg.file,
                format!("variable {:?}", cfg.time_column),
                format!("{} values for {samples} samples", time.len()),
                "one time per sample, or the sampling interval (a positive scalar, s)",
            ));
        }
    };
    let mut responses = Vec::new();
    for r in &cfg.responses {
        let (values, rows, cols) = array(&r.column)?;
        if (rows, cols) != (samples, hits) {
            return Err(Error::data(
                &cfg.file,
                format!("variable {:?}", r.column),
                format!("{rows} × {cols}"),
                format!("the shape of `{}`, {samples} × {hits}", cfg.force_column),
            ));
        }
        responses.push((r, values));
    }
    (0..hits)
        .map(|k| {
            let column = |v: &[f64]| v[k * samples..(k + 1) * samples].to_vec();
            let signals = responses
                .iter()
                .map(|(r, values)| Signal {
                    name: r.column.clone(),
                    unit: r.unit.clone(),
                    measures: r.measures,
                    at_m: r.at_m,
                    values: column(values),
                })
                .collect();
            let one = HammerConfig {
                file: if hits > 1 {
                    format!("{} (column {})", cfg.file, k + 1)
                } else {
                    cfg.file.clone()
                },
                ..cfg.clone()
            };
            let at = |i: usize| format!("column {}, row {}", k + 1, i + 1);
            assemble(&one, time_s.clone(), column(&force), signals, &at)
        })
        .collect()
}

/// Encodes hits of one length and interval as a MAT-file [`read_hits`]
/// reads with `cfg`'s names: `time_column` a vector, the force and each
/// response a matrix of samples × hits, as a MATLAB script saves them
/// (`save -v7`, compressed).
pub fn write_mat(cfg: &HammerConfig, hits: &[HammerRecord]) -> Result<Vec<u8>> {
    use crate::formats::mat::{self, MatValues, MatVariable};
    let Some(first) = hits.first() else {
        return Err(Error::data(
            &cfg.file,
            "the record",
            "no hits",
            "at least one hit",
        ));
    };
    let n = first.time_s.len();
    if hits.iter().any(|h| h.time_s != first.time_s) {
        return Err(Error::data(
            &cfg.file,
            "the record",
            "hits of different times",
            "hits sampled at the same times",
        ));
    }
    let matrix = |name: &str, columns: Vec<&[f64]>| MatVariable {
        name: name.to_owned(),
        class: "double".into(),
        dims: vec![n, columns.len()],
        values: MatValues::Numeric {
            re: columns.concat(),
            im: None,
        },
    };
    let mut vars = vec![
        matrix(&cfg.time_column, vec![&first.time_s]),
        matrix(
            &cfg.force_column,
            hits.iter().map(|h| &h.force_n[..]).collect(),
        ),
    ];
    for (i, r) in first.responses.iter().enumerate() {
        let columns = hits
            .iter()
            .map(|h| h.responses.get(i).map_or(&[][..], |s| &s.values[..]));
        vars.push(matrix(&r.name, columns.collect()));
    }
    if vars.iter().any(|v| match &v.values {
        MatValues::Numeric { re, .. } => re.len() != v.dims[0] * v.dims[1],
        MatValues::Text(_) => true,
    }) {
        return Err(Error::data(
            &cfg.file,
            "the record",
            "signals of different lengths",
            "one value of each signal per sample",
        ));
    }
    mat::write("written by the beam pipeline", &vars, true)
}

/// Encodes hits as a TDMS file [`read_hits`] reads with `cfg`'s force
/// column: a group a hit (`hit 1`, …), each channel a waveform of doubles
/// with its unit (`unit_string`) and timing (`wf_increment`,
/// `wf_start_offset`), as LabVIEW's triggered logging saves them.
pub fn write_tdms(cfg: &HammerConfig, hits: &[HammerRecord]) -> Result<Vec<u8>> {
    use crate::formats::tdms::{self, ChannelValues, PropertyValue as P, TdmsChannel, TdmsGroup};
    let channel = |r: &HammerRecord, name: &str, unit: &str, values: &[f64]| TdmsChannel {
        name: name.to_owned(),
        data_type: "DoubleFloat".into(),
        properties: vec![
            ("unit_string".into(), P::Text(unit.to_owned())),
            ("wf_increment".into(), P::Number(r.interval_s)),
            ("wf_start_offset".into(), P::Number(r.start_s)),
            ("wf_samples".into(), P::Number(values.len() as f64)),
        ],
        values: ChannelValues::Real(values.to_vec()),
    };
    let groups: Vec<TdmsGroup> = hits
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let mut channels = vec![channel(r, &cfg.force_column, "N", &r.force_n)];
            channels.extend(
                r.responses
                    .iter()
                    .map(|s| channel(r, &s.name, &s.unit, &s.values)),
            );
            TdmsGroup {
                name: format!("hit {}", k + 1),
                properties: Vec::new(),
                channels,
            }
        })
        .collect();
    tdms::write(&[("name".into(), P::Text(cfg.file.clone()))], &groups)
}

/// The record as a table (`time_s`, `force_N`, responses), for Parquet.
pub fn record_table(name: &str, r: &HammerRecord) -> Table {
    let mut t = Table::new(name)
        .with("time_s", Some("s"), Values::F64(r.time_s.clone()))
        .with("force_N", Some("N"), Values::F64(r.force_n.clone()));
    for s in &r.responses {
        t = t.with(&s.name, Some(&s.unit), Values::F64(s.values.clone()));
    }
    t
}

/// Checks the config entries of the records against the beam length.
pub fn validate(entries: &[HammerConfig], length_m: f64) -> Result<()> {
    for (i, h) in entries.iter().enumerate() {
        validate_entry(h, &format!("hammer[{i}]"), length_m)?;
    }
    Ok(())
}

/// Checks one record entry; `key` names it (`hammer[2]`).
fn validate_entry(h: &HammerConfig, key: &str, length_m: f64) -> Result<()> {
    if !(0.0..=length_m).contains(&h.impact_m) {
        return Err(Error::invalid(
            &format!("{key}.impact_m"),
            h.impact_m,
            format!("a point on the beam, 0 to {length_m} m"),
        ));
    }
    if !(h.time_tolerance > 0.0 && h.time_tolerance < 0.5) {
        return Err(Error::invalid(
            &format!("{key}.time_tolerance"),
            h.time_tolerance,
            "a fraction between 0 and 0.5",
        ));
    }
    units::force_factor(&h.force_unit, h.force_n_per_unit, key)?;
    for (j, c) in h.responses.iter().enumerate() {
        units::response_factor(&c.unit, c.measures, &format!("{key}.responses[{j}]"))?;
    }
    validate_columns(&h.responses, key, length_m)
}

/// Checks that every point sensor says where it is, on the beam, and no
/// other column does; `key` names the entry.
pub fn validate_columns(columns: &[ResponseColumn], key: &str, length_m: f64) -> Result<()> {
    for (j, c) in columns.iter().enumerate() {
        let key = format!("{key}.responses[{j}].at_m");
        match (c.measures.is_point_motion(), c.at_m) {
            (true, None) => {
                return Err(Error::invalid(
                    &key,
                    "absent",
                    format!("where the {:?} sensor sits, 0 to {length_m} m", c.measures),
                ));
            }
            (true, Some(x)) if !(0.0..=length_m).contains(&x) => {
                return Err(Error::invalid(
                    &key,
                    x,
                    format!("a point on the beam, 0 to {length_m} m"),
                ));
            }
            (false, Some(x)) => {
                return Err(Error::invalid(
                    &key,
                    x,
                    "no position: only displacement, velocity and acceleration sensors take one",
                ));
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The record as `pipeline convert` writes it to MCAP.
    fn recording_of(name: &str, r: &HammerRecord) -> crate::output::table::Recording {
        crate::output::table::Recording::of_time_table(&record_table(name, r)).unwrap()
    }
    use proptest::prelude::*;

    fn cfg() -> HammerConfig {
        HammerConfig {
            responses: vec![ResponseColumn {
                column: "sensor_V".into(),
                unit: "V".into(),
                measures: Measures::Sensor,
                at_m: None,
            }],
            ..HammerConfig::new("hammer/h1.csv", 0.33)
        }
    }

    fn csv(rows: &[(f64, f64, f64)]) -> String {
        let mut s = String::from("time_s,force_N,sensor_V\n");
        for (t, f, v) in rows {
            s.push_str(&format!("{t},{f},{v}\n"));
        }
        s
    }

    #[test]
    fn declared_units_are_converted_to_si_and_unknown_ones_refused() {
        // A force in lbf and an accelerometer in g, as an acquisition
        // set up in US units records them.
        let text = csv(&good());
        let plain = read_csv(&cfg(), text.as_bytes()).unwrap();
        let us = HammerConfig {
            force_unit: "lbf".into(),
            responses: vec![ResponseColumn {
                column: "sensor_V".into(),
                unit: "g".into(),
                measures: Measures::Acceleration,
                at_m: Some(0.3),
            }],
            ..cfg()
        };
        let r = read_csv(&us, text.as_bytes()).unwrap();
        for (a, b) in r.force_n.iter().zip(&plain.force_n) {
            assert_eq!(*a, b * 4.448_221_615_260_5);
        }
        let accel = &r.responses[0];
        assert_eq!(accel.unit, "m/s^2");
        for (a, b) in accel.values.iter().zip(&plain.responses[0].values) {
            assert_eq!(*a, b * 9.80665);
        }
        // A hammer channel in g needs its sensitivity; a unit no one
        // knows is refused at the config, naming the key.
        let in_g = HammerConfig {
            force_unit: "g".into(),
            force_n_per_unit: Some(9.7),
            ..cfg()
        };
        let r = read_csv(&in_g, text.as_bytes()).unwrap();
        assert_eq!(r.force_n[3], plain.force_n[3] * 9.7);
        let e = validate(
            &[HammerConfig {
                force_n_per_unit: None,
                ..in_g
            }],
            0.33,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("hammer[0].force_n_per_unit") && e.contains("N per g"),
            "{e}"
        );
        let mut volts = cfg();
        volts.responses[0].unit = "Volt".into();
        let e = validate(&[volts], 0.33).unwrap_err().to_string();
        assert!(
            e.contains("hammer[0].responses[0].unit") && e.contains("mV"),
            "{e}"
        );
    }

    fn good() -> Vec<(f64, f64, f64)> {
        (0..50)
            .map(|i| {
                (
                    i as f64 * 1e-4,
                    (i as f64 * 0.3).sin() * 100.0,
                    i as f64 * 0.01,
                )
            })
            .collect()
    }

    #[test]
    fn a_real_lvm_impact_test_reads_as_a_record_with_its_time_base() {
        let bytes = include_bytes!("../../../tests/data/external/short.lvm");
        let cfg = HammerConfig {
            force_column: "Excitation (Trigger)".into(),
            responses: vec![ResponseColumn {
                column: "Response (Trigger)".into(),
                unit: "m/s^2".into(),
                measures: Measures::Acceleration,
                at_m: Some(0.4),
            }],
            ..HammerConfig::new("short.lvm", 0.1)
        };
        let r = read(&cfg, bytes).unwrap();
        assert_eq!(r.force_n.len(), 10);
        crate::assert_close!(
            r.interval_s,
            1.0 / 25_600.0,
            eps_n = 16,
            scale = r.interval_s
        );
        assert_eq!(r.responses[0].values[0], 1.204792);
        assert_eq!(r.responses[0].at_m, Some(0.4));
        let missing = HammerConfig {
            force_column: "force".into(),
            ..cfg
        };
        let e = read(&missing, bytes).unwrap_err().to_string();
        assert!(
            e.contains("Excitation (Trigger)") && e.contains("`force`"),
            "{e}"
        );
    }

    #[test]
    fn tdms_hits_are_the_groups_with_the_force_channel_timed_by_their_waveform() {
        let rows = good();
        let r = read_csv(&cfg(), csv(&rows).as_bytes()).unwrap();
        let tdms_cfg = HammerConfig {
            file: "hits.tdms".into(),
            ..cfg()
        };
        let mut bytes = write_tdms(&tdms_cfg, &[r.clone(), r.clone()]).unwrap();
        let hits = read_hits(&tdms_cfg, &bytes).unwrap();
        assert_eq!(hits.len(), 2);
        assert_eq!(hits[1].file, "hits.tdms (group \"hit 2\")");
        assert_eq!(hits[0].force_n, r.force_n);
        assert_eq!(hits[0].responses[0].values, r.responses[0].values);
        crate::assert_close!(
            hits[0].interval_s,
            r.interval_s,
            eps_n = 4,
            scale = r.interval_s
        );
        let e = read(&tdms_cfg, &bytes).unwrap_err().to_string();
        assert!(
            e.contains("2 hits") && e.contains("[[hammer_point]]"),
            "{e}"
        );
        // A group named for a decimation level is a viewer's copy, not a hit.
        bytes = {
            use crate::formats::tdms::{self, PropertyValue};
            let mut f = tdms::read("hits.tdms", &bytes).unwrap();
            f.groups[1].properties = vec![("DecimationLevel".into(), PropertyValue::Number(1.0))];
            tdms::write(&f.properties, &f.groups).unwrap()
        };
        assert_eq!(read_hits(&tdms_cfg, &bytes).unwrap().len(), 1);
        let missing = HammerConfig {
            force_column: "force".into(),
            ..tdms_cfg
        };
        let e = read(&missing, &bytes).unwrap_err().to_string();
        assert!(e.contains("hit 1/force_N") && e.contains("`force`"), "{e}");
    }

    #[test]
    fn mat_hits_are_the_columns_of_the_force_array() {
        let rows = good();
        let r = read_csv(&cfg(), csv(&rows).as_bytes()).unwrap();
        let mat_cfg = HammerConfig {
            file: "hits.mat".into(),
            ..cfg()
        };
        let mut second = r.clone();
        second.force_n.iter_mut().for_each(|f| *f *= 2.0);
        let bytes = write_mat(&mat_cfg, &[r.clone(), second.clone()]).unwrap();
        let hits = read_hits(&mat_cfg, &bytes).unwrap();
        assert_eq!(hits.len(), 2);
        assert_eq!(hits[1].file, "hits.mat (column 2)");
        assert_eq!(hits[1].force_n, second.force_n);
        assert_eq!(hits[0].time_s, r.time_s);
        assert_eq!(hits[0].responses[0].values, r.responses[0].values);
        let missing = HammerConfig {
            force_column: "force".into(),
            ..mat_cfg.clone()
        };
        let e = read(&missing, &bytes).unwrap_err().to_string();
        assert!(
            e.contains("variables time_s, force_N") && e.contains("`force`"),
            "{e}"
        );
        // A scalar time is the sampling interval.
        use crate::formats::mat::{self, MatValues};
        let mut f = mat::read("hits.mat", &bytes).unwrap();
        f.variables[0].dims = vec![1, 1];
        f.variables[0].values = MatValues::Numeric {
            re: vec![r.interval_s],
            im: None,
        };
        let scalar = mat::write("a scalar interval", &f.variables, false).unwrap();
        let hits = read_hits(&mat_cfg, &scalar).unwrap();
        assert_eq!(hits[1].time_s[3], 3.0 * r.interval_s);
    }

    #[test]
    fn a_scipy_saved_record_reads_with_a_scalar_sampling_interval_or_a_time_vector() {
        let bytes = include_bytes!("../../../tests/data/mat/scipy_v7_compressed.mat");
        let response = ResponseColumn {
            column: "accel_m_s2".into(),
            unit: "m/s^2".into(),
            measures: Measures::Acceleration,
            at_m: Some(0.3),
        };
        let cfg = HammerConfig {
            responses: vec![response],
            time_tolerance: 1e-9,
            ..HammerConfig::new("scipy.mat", 0.1)
        };
        let hits = read_hits(&cfg, bytes).unwrap();
        assert_eq!(hits.len(), 3);
        assert_eq!(hits[2].force_n[1], -10.5);
        assert_eq!(hits[1].responses[0].values[0], 2.0);
        assert_eq!(hits[0].interval_s, 1.0 / 2048.0);
        let wrong = HammerConfig {
            time_column: "freq_hz".into(),
            ..cfg
        };
        let e = read_hits(&wrong, bytes).unwrap_err().to_string();
        assert!(e.contains("3 values for 6 samples"), "{e}");
    }

    #[test]
    fn written_csv_reads_back_to_its_printed_precision() {
        let rows = good();
        let r = read_csv(&cfg(), csv(&rows).as_bytes()).unwrap();
        let bytes = write_csv(&cfg(), &r).unwrap();
        let back = read_csv(&cfg(), &bytes).unwrap();
        assert_eq!(back.time_s, r.time_s, "time exactly");
        for k in 0..rows.len() {
            crate::assert_close!(back.force_n[k], r.force_n[k], abs = 5e-5);
            let v = r.responses[0].values[k];
            crate::assert_close!(back.responses[0].values[k], v, abs = 5e-6 * v.abs());
        }
        let mut short = r.clone();
        short.force_n.pop();
        assert!(
            write_csv(&cfg(), &short)
                .unwrap_err()
                .to_string()
                .contains("hammer/h1.csv")
        );
    }

    #[test]
    fn reads_a_record() {
        let r = read_csv(&cfg(), csv(&good()).as_bytes()).unwrap();
        assert_eq!(r.time_s.len(), 50);
        crate::assert_close!(r.interval_s, 1e-4, abs = 1e-15);
        assert_eq!(r.responses[0].values[3], 0.03);
        let t = record_table("h1", &r);
        assert_eq!(t.columns.len(), 3);
    }

    fn err(text: &str) -> String {
        read_csv(&cfg(), text.as_bytes()).unwrap_err().to_string()
    }

    #[test]
    fn problems_name_the_line_and_column() {
        let mut rows = good();
        rows[7].0 = rows[6].0;
        let e = err(&csv(&rows));
        assert!(
            e.contains("hammer/h1.csv, line 9, column time_s") && e.contains("strictly increasing"),
            "{e}"
        );
        let mut rows = good();
        rows[10].0 += 5e-5;
        let e = err(&csv(&rows));
        assert!(
            e.contains("line 12") && e.contains("uniform sampling"),
            "{e}"
        );
        let text = csv(&good()).replace("0.05\n", "\n");
        let e = err(&text);
        assert!(
            e.contains("column sensor_V") && e.contains("an empty cell"),
            "{e}"
        );
        let text = csv(&good()).replacen("0.03\n", "NaN\n", 1);
        let e = err(&text);
        assert!(
            e.contains("line 5, column sensor_V") && e.contains("NaN"),
            "{e}"
        );
        let text = csv(&good()).replacen("0.03\n", "volts\n", 1);
        let e = err(&text);
        assert!(
            e.contains("line 5, column sensor_V") && e.contains("\"volts\""),
            "{e}"
        );
        let e = err("time_s,sensor_V\n0,1\n");
        assert!(
            e.contains("header (line 1)") && e.contains("a column `force_N`"),
            "{e}"
        );
        let e = err("time_s,force_N,sensor_V\n0,1,2\n");
        assert!(e.contains("at least two samples"), "{e}");
        let e = err("");
        assert!(e.contains("header"), "{e}");
    }

    /// A small recording made with the mcap crate: the given topics, each
    /// sample `(ns, json)`.
    fn mcap_file(topics: &[(&str, Vec<(u64, &str)>)]) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        for (topic, samples) in topics {
            let id = w
                .add_channel(0, topic, "json", &Default::default())
                .unwrap();
            for (seq, (ns, data)) in samples.iter().enumerate() {
                let h = mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: seq as u32,
                    log_time: *ns,
                    publish_time: *ns,
                };
                w.write_to_known_channel(&h, data.as_bytes()).unwrap();
            }
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    #[test]
    fn reads_mcap_recordings_and_names_their_problems() {
        let mut c = cfg();
        c.file = "hammer/h1.mcap".into();
        let samples =
            |v: &'static str| (0..5u64).map(move |k| (k * 100_000, v)).collect::<Vec<_>>();
        let good = mcap_file(&[
            ("/force_N", samples(r#"{"value":2.5}"#)),
            ("/sensor_V", samples(r#"{"value":-1}"#)),
        ]);
        let r = read(&c, &good).unwrap();
        assert_eq!(r.time_s.len(), 5);
        crate::assert_close!(r.interval_s, 1e-4, abs = 1e-15);
        assert_eq!((r.force_n[4], r.responses[0].values[0]), (2.5, -1.0));

        let e = read(&c, &mcap_file(&[("/force_N", samples(r#"{"value":2.5}"#))]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("topics /force_N") && e.contains("a topic `/sensor_V`"),
            "{e}"
        );
        let bad = mcap_file(&[
            ("/force_N", samples(r#"{"value":"high"}"#)),
            ("/sensor_V", samples(r#"{"value":1}"#)),
        ]);
        let e = read(&c, &bad).unwrap_err().to_string();
        assert!(
            e.contains("message 0 on /force_N") && e.contains("value: \"high\""),
            "{e}"
        );
        // The layout the pipeline writes: every signal in one message.
        let rec = recording_of("h", &r);
        let one = read(
            &c,
            &crate::output::table::encode_mcap(&rec, mcap::Compression::Lz4).unwrap(),
        )
        .unwrap();
        assert_eq!(one.force_n, r.force_n);
        assert_eq!(one.responses[0].values, r.responses[0].values);
        let mut late = samples(r#"{"value":1}"#);
        late[3].0 += 1;
        let e = read(
            &c,
            &mcap_file(&[
                ("/force_N", samples(r#"{"value":2.5}"#)),
                ("/sensor_V", late),
            ]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("message 3 on /sensor_V"), "{e}");
        let e = read(&c, b"not an mcap").unwrap_err().to_string();
        assert!(e.contains("hammer/h1.mcap, the recording"), "{e}");
    }

    #[test]
    fn fuzz_finding_an_open_quote_at_the_end() {
        // cargo-fuzz `hammer_csv` crash: polars panicked on this input.
        let e = read_csv(&cfg(), b"time_s,fotime_s,force_N,sensor_V\n0,0,\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("never closed"), "{e}");
    }

    #[test]
    fn mcap_lengths_past_their_record_are_refused_before_parsing() {
        // Found by fuzzing: a chunk whose uncompressed size says 2.3 GB made
        // the mcap crate allocate it before reading anything.
        let bytes = include_bytes!("../../../tests/data/fuzz/mcap-oversized-chunk.mcap");
        let cfg = HammerConfig::new("h.mcap", 0.1);
        let e = read_mcap(&cfg, bytes).unwrap_err().to_string();
        assert!(
            e.contains("h.mcap, byte ") && e.contains("lengths within their records"),
            "{e}"
        );
        // A string length past its record, in a channel's topic.
        let good = mcap_file(&[("/force_N", vec![(0, "{\"value\":1}")])]);
        let at = good
            .windows(9)
            .position(|w| w == b"/force_N\0")
            .or_else(|| good.windows(8).position(|w| w == b"/force_N"))
            .unwrap();
        let mut bad = good.clone();
        bad[at - 4..at].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
        let e = read_mcap(&cfg, &bad).unwrap_err().to_string();
        assert!(e.contains("a string longer than its record"), "{e}");
    }

    /// A recording of `n` samples of silence, compressed by Zstandard: a
    /// few bytes a sample in the file, many once decompressed and read.
    fn silent_mcap(n: usize) -> Vec<u8> {
        let rows: Vec<(f64, f64, f64)> = (0..n).map(|i| (i as f64 * 1e-4, 0.0, 0.0)).collect();
        let r = read_csv(&cfg(), csv(&rows).as_bytes()).unwrap();
        crate::output::table::encode_mcap(&recording_of("h", &r), mcap::Compression::Zstd).unwrap()
    }

    #[test]
    fn an_mcap_whose_chunks_decompress_past_the_budget_is_refused() {
        let bytes = silent_mcap(20_000);
        let small = Budget::with_limit("z.mcap", 1 << 18);
        let e = mcap_topics_within("z.mcap", &bytes, &small)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("input budget") && e.contains("zstd chunk"),
            "{e}"
        );
        let ample = Budget::with_limit("z.mcap", 1 << 26);
        assert_eq!(
            mcap_topics_within("z.mcap", &bytes, &ample).unwrap().len(),
            2
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(12))]
        /// However far its chunks decompress, a recording of `b` bytes
        /// never makes the reader hold more than its budget (a slack of 32
        /// bytes per byte read and 1 MiB for the reader's bookkeeping).
        #[test]
        fn an_mcap_never_holds_more_than_its_budget(
            n in 1usize..40_000,
            limit in (1u64 << 18)..(8 << 20),
        ) {
            let bytes = silent_mcap(n);
            let budget = Budget::with_limit("z.mcap", limit);
            let (_, held) = crate::testing::allocation::read_within_budget(bytes.len(), limit, || {
                mcap_topics_within("z.mcap", &bytes, &budget)
            });
            prop_assert!(held.is_ok(), "{:?}", held);
        }
    }

    #[test]
    fn chunks_claiming_more_than_their_codec_can_expand_to_are_refused() {
        for (compression, codec) in [
            (mcap::Compression::Lz4, "lz4"),
            (mcap::Compression::Zstd, "zstd"),
        ] {
            chunk_claiming_too_much_is_refused(compression, codec);
        }
    }

    fn chunk_claiming_too_much_is_refused(compression: mcap::Compression, codec: &str) {
        let r = read_csv(&cfg(), csv(&good()).as_bytes()).unwrap();
        let good = crate::output::table::encode_mcap(&recording_of("h", &r), compression).unwrap();
        // The first chunk follows the magic and the header record.
        let header_len = u64::from_le_bytes(good[9..17].try_into().unwrap()) as usize;
        let chunk = 8 + 9 + header_len;
        assert_eq!(good[chunk], 0x06);
        let size_at = chunk + 9 + 16;
        let mut bad = good.clone();
        bad[size_at..size_at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = read_mcap(&HammerConfig::new("z.mcap", 0.1), &bad)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("a {codec} chunk: ")) && e.contains("claiming 1099511627776"),
            "{e}"
        );
        let mut short = good.clone();
        short[size_at..size_at + 8].copy_from_slice(&1u64.to_le_bytes());
        let e = read_mcap(&HammerConfig::new("z.mcap", 0.1), &short)
            .unwrap_err()
            .to_string();
        assert!(e.contains("claiming 1"), "{e}");
    }

    #[test]
    fn fuzz_finding_an_attachment_cut_short() {
        let bytes = include_bytes!("../../../tests/data/fuzz/mcap-attachment-crash.mcap");
        let e = read_mcap(&HammerConfig::new("a.mcap", 0.1), bytes)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.mcap"), "{e}");
    }

    #[test]
    fn nested_chunks_are_refused_without_recursing_into_them() {
        // 10 000 chunks each inside the one before (490 kB): the walk used
        // to recurse once per level and overflowed the stack.
        let bytes = include_bytes!("../../../tests/data/fuzz/mcap-nested-chunks.mcap");
        let e = read_mcap(&HammerConfig::new("deep.mcap", 0.1), bytes)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("deep.mcap, byte ") && e.contains("a chunk inside a chunk"),
            "{e}"
        );
    }

    proptest! {
        #[test]
        fn recordings_read_back_exactly_from_the_mcap_the_pipeline_writes(
            values in prop::collection::vec((any::<f64>(), any::<f64>()), 2..40),
            start in -1.0f64..1.0,
            zstd in any::<bool>(),
        ) {
            let compression = if zstd { mcap::Compression::Zstd } else { mcap::Compression::Lz4 };
            // Every finite f64, its shortest `{:e}` text, read back bit for bit.
            let values: Vec<(f64, f64)> = values
                .into_iter()
                .map(|(a, b)| (if a.is_finite() { a } else { 0.5 }, if b.is_finite() { b } else { -2.0 }))
                .collect();
            let r = HammerRecord {
                file: "p.mcap".into(),
                impact_m: 0.1,
                start_s: start,
                interval_s: 1e-4,
                time_s: (0..values.len()).map(|k| start + k as f64 * 1e-4).collect(),
                force_n: values.iter().map(|v| v.0).collect(),
                responses: vec![Signal {
                    name: "sensor_V".into(),
                    unit: "V".into(),
                    measures: Measures::Sensor,
                    at_m: None,
                    values: values.iter().map(|v| v.1).collect(),
                }],
            };
            let bytes = crate::output::table::encode_mcap(&recording_of("p", &r), compression).unwrap();
            let topics = mcap_topics("p.mcap", &bytes).unwrap();
            let force: Vec<f64> = topics["/force_N"].samples.iter().map(|s| s.1).collect();
            let sensor: Vec<f64> = topics["/sensor_V"].samples.iter().map(|s| s.1).collect();
            prop_assert_eq!(force, r.force_n);
            prop_assert_eq!(sensor, r.responses[0].values.clone());
            prop_assert_eq!(topics["/sensor_V"].unit.as_deref(), Some("V"));
        }

        #[test]
        fn arbitrary_mcap_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
            let mut c = cfg();
            c.file = "x.mcap".into();
            let _ = read(&c, &bytes);
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
            let _ = read_csv(&cfg(), &bytes);
        }

        #[test]
        fn arbitrary_text_never_panics(text in "[0-9a-z_,.\\-\n eE]{0,300}") {
            let with_header = format!("time_s,force_N,sensor_V\n{text}");
            let _ = read_csv(&cfg(), with_header.as_bytes());
        }
    }
}
