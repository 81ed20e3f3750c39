//! `pipeline add`: the config entry that reads a lab file, appended to the
//! config with its comments and layout kept.
//!
//! Each file is placed by its format and contents: an analyzer response
//! (HP SDF, UFF 58, the HP ASCII export, a response CSV, a MAT-file with
//! `--role`) becomes a `[[response]]`, a hammer record (CSV, MCAP,
//! LabVIEW, TDMS, MAT) a `[[hammer]]`, and the records of one struck point
//! (`--point`) one `[[hammer_point]]`. What a file cannot say is asked by
//! flag (the role and gain of a response, where the hammer struck, what a
//! response column measures); a file that could be read more than one way
//! (several frequency responses in it, several response channels beside
//! the force) is refused with the choices named.
//!
//! Every entry is read by the stages' own reader before it is written, and
//! the edited config is loaded and validated as a run would: what `add`
//! writes, `run` reads. The config is edited with `toml_edit`, so its
//! comments and every line it does not add stay byte for byte; the new
//! entry follows the last one of its kind. The file is replaced at once
//! (written beside it, then renamed), never half-written; the raw data are
//! only read.

use crate::config::LoadedConfig;
use crate::error::{Error, Result};
use crate::inspect::LabFormat;
use stages::formats::hammer::{self, HammerConfig, HammerPoint, Measures, ResponseColumn};
use stages::formats::response::{self, MatVariables, RealTrace, ResponseConfig, Role};
use stages::formats::{sdf, uff};
use std::path::{Path, PathBuf};
use toml_edit::{Array, ArrayOfTables, DocumentMut, InlineTable, Item, Table, value};

/// What the command line says of the files: what they cannot say
/// themselves.
#[derive(Debug, Clone, Default)]
pub struct Told {
    /// Open or closed loop, for a response.
    pub role: Option<Role>,
    /// The gain applied during a closed-loop response.
    pub gain: Option<f64>,
    /// The struck point the files are records of, by name.
    pub point: Option<String>,
    /// Where the hammer struck, m from the root.
    pub impact_m: Option<f64>,
    /// The record's response columns (all but time and force by default).
    pub columns: Vec<String>,
    /// Their unit (the SI unit of what they measure by default).
    pub unit: Option<String>,
    /// What they measure (the PZT sensor by default).
    pub measures: Option<Measures>,
    /// Where a point sensor sits, m from the root.
    pub at_m: Option<f64>,
    /// The trace (SDF) or dataset (UFF) of a response, from 0.
    pub trace: Option<usize>,
    /// What a real-valued response trace holds.
    pub holds: Option<RealTrace>,
    /// The response's measured quantity, as text.
    pub quantity: Option<String>,
    /// A MAT-file response's variables: frequencies, response.
    pub variables: Option<(String, String)>,
    /// The record's time and force columns, when not `time_s`, `force_N`.
    pub time_column: Option<String>,
    pub force_column: Option<String>,
}

/// The flags `add` needs for the lab file at `path`, by its extension (and
/// a CSV's header): what `pipeline status` suggests beside an unread file.
/// Classified as `add` classifies it ([`crate::inspect::format_of`]) from
/// its first 64 KiB, which hold a CSV's header.
pub fn needs(path: &Path) -> &'static str {
    use std::io::Read as _;
    let mut head = Vec::new();
    let _ = std::fs::File::open(path).and_then(|f| f.take(1 << 16).read_to_end(&mut head));
    match crate::inspect::format_of("add", path, &head, None) {
        Ok(LabFormat::Sdf | LabFormat::Uff | LabFormat::HpAscii | LabFormat::ResponseCsv) => {
            "--role open_loop  (or --role closed_loop --gain <g>)"
        }
        Ok(LabFormat::Mat) => {
            "--impact <m>  (a hammer record; a response: --role <…> --variables <f,h>)"
        }
        _ => "--impact <m>  (or --point <name> --impact <m> for a roving point's hits)",
    }
}

/// An entry `add` appends.
#[derive(Debug)]
enum Entry {
    Response(ResponseConfig),
    Hammer(HammerConfig),
    Point(HammerPoint),
}

/// The config with the entries for `files` appended: its new text, and
/// the entries alone as TOML (what `--dry-run` prints).
pub struct Added {
    pub config: String,
    pub entries: String,
}

/// The entries that read `files` (paths as given, or relative to `raw`),
/// appended to the config at `config_path`, checked as a run would check
/// them. Nothing is written.
pub fn add(config_path: &Path, raw: &Path, files: &[PathBuf], told: &Told) -> Result<Added> {
    let text = std::fs::read_to_string(config_path).map_err(|e| Error::Config {
        file: config_path.to_owned(),
        message: format!("cannot read it: {e}"),
    })?;
    let loaded = LoadedConfig::parse(config_path, &text)?;
    let lab = files
        .iter()
        .map(|f| LabFile::locate(raw, f))
        .collect::<Result<Vec<_>>>()?;
    let read = crate::lab_files::read_by(crate::STAGES, &loaded.config, raw);
    if let Some(f) = lab.iter().find(|f| read.contains(&f.canonical)) {
        return Err(f.refused("a config entry reads it already"));
    }
    let entries = match &told.point {
        Some(name) => vec![point_entry(name, &lab, told)?],
        None => lab
            .iter()
            .map(|f| entry_of(f, told))
            .collect::<Result<_>>()?,
    };
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| Error::Config {
            file: config_path.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
    let mut alone = DocumentMut::new();
    for entry in &entries {
        append(&mut doc, entry, config_path)?;
        append(&mut alone, entry, config_path)?;
    }
    let config = doc.to_string();
    LoadedConfig::parse(config_path, &config)?;
    Ok(Added {
        config,
        entries: alone.to_string().trim_start().to_owned(),
    })
}

/// Writes `text` as the config at `path`: beside it first, then renamed
/// over it, so that an interrupted `add` leaves the old config whole.
pub fn replace_config(path: &Path, text: &str) -> Result<()> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".add-tmp");
    let temporary = path.with_file_name(name);
    std::fs::write(&temporary, text).map_err(|e| Error::io(&temporary, "write", e))?;
    std::fs::rename(&temporary, path).map_err(|e| {
        let _ = std::fs::remove_file(&temporary);
        Error::io(path, "replace", e)
    })
}

/// A lab file named on the command line.
struct LabFile {
    /// As the user named it, for messages.
    given: PathBuf,
    canonical: PathBuf,
    /// Relative to the raw-data directory, `/` between components: what
    /// the entry names.
    relative: String,
    bytes: Vec<u8>,
    format: LabFormat,
}

impl LabFile {
    /// `file` as given if it exists, else under `raw`; refused unless it
    /// lies under the raw-data directory (entries name files there).
    fn locate(raw: &Path, file: &Path) -> Result<LabFile> {
        let path = if file.exists() || file.is_absolute() {
            file.to_owned()
        } else {
            raw.join(file)
        };
        let refuse = |message: String| Error::Input {
            path: file.to_owned(),
            message,
        };
        let canonical = path.canonicalize().map_err(|e| {
            refuse(format!(
                "cannot find it ({e}), as given nor under {}",
                raw.display()
            ))
        })?;
        let root = raw
            .canonicalize()
            .map_err(|e| Error::io(raw, "find the raw-data directory", e))?;
        let inside = canonical.strip_prefix(&root).map_err(|_| {
            refuse(format!(
                "is not under the raw-data directory {}: entries name files there, so copy it \
                 there first (the pipeline never writes raw data)",
                raw.display()
            ))
        })?;
        let relative = inside
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join("/");
        let bytes = crate::inspect::read_bytes(&canonical)?;
        let format = crate::inspect::format_of("add", file, &bytes, None)?;
        Ok(LabFile {
            given: file.to_owned(),
            canonical,
            relative,
            bytes,
            format,
        })
    }

    fn refused(&self, why: impl Into<String>) -> Error {
        Error::Input {
            path: self.given.clone(),
            message: why.into(),
        }
    }

    /// A stage reader's refusal of this file.
    fn unreadable(&self, e: stages::Error) -> Error {
        Error::Command {
            command: "add",
            source: e,
        }
    }
}

/// The entry one file needs on its own: a response or a hammer record.
fn entry_of(file: &LabFile, told: &Told) -> Result<Entry> {
    let response = match file.format {
        LabFormat::Sdf | LabFormat::Uff | LabFormat::HpAscii | LabFormat::ResponseCsv => true,
        LabFormat::Mat => told.role.is_some(),
        _ => false,
    };
    if response {
        response_entry(file, told).map(Entry::Response)
    } else {
        hammer_entry(file, told).map(Entry::Hammer)
    }
}

/// A `[[response]]`: the role and gain as told, the one frequency
/// response of the file (or the trace told), read back by the `response`
/// stage's reader.
fn response_entry(file: &LabFile, told: &Told) -> Result<ResponseConfig> {
    let role = told.role.ok_or_else(|| {
        file.refused(
            "an analyzer response, but open or closed loop it does not say: add it with \
             --role open_loop, or --role closed_loop --gain G (the gain applied)",
        )
    })?;
    match (role, told.gain) {
        (Role::ClosedLoop, None) => {
            return Err(file.refused(
                "a closed-loop response needs the gain applied while it was measured: --gain G",
            ));
        }
        (Role::OpenLoop, Some(_)) => {
            return Err(
                file.refused("--gain is the gain of a closed-loop response (--role closed_loop)")
            );
        }
        _ => {}
    }
    let (name, bytes) = match file.format {
        // The entry names the values' file; its abscissas come beside it.
        LabFormat::HpAscii => {
            let (txt, x) = crate::inspect::hp_ascii_pair(&file.canonical)?;
            let txt_name = txt.file_name().unwrap_or_default().to_string_lossy();
            let relative = match file.relative.rsplit_once('/') {
                Some((dir, _)) => format!("{dir}/{txt_name}"),
                None => txt_name.into_owned(),
            };
            let x_bytes = crate::inspect::read_bytes(&x)?;
            (relative, vec![(crate::inspect::read_bytes(&txt)?, x_bytes)])
        }
        _ => (
            file.relative.clone(),
            vec![(file.bytes.clone(), Vec::new())],
        ),
    };
    let mut cfg = ResponseConfig::new(&name, role);
    cfg.gain = told.gain;
    cfg.holds = told.holds;
    cfg.quantity = told.quantity.clone();
    cfg.trace = match told.trace {
        Some(t) => t,
        None => only_response(file)?,
    };
    if file.format == LabFormat::Mat {
        let (frequency, response) = told.variables.clone().ok_or_else(|| {
            file.refused(
                "a MAT-file response needs its variables: --variables FREQUENCIES,RESPONSE \
                 (the names of the frequency vector, Hz, and of the response)",
            )
        })?;
        cfg.variables = Some(MatVariables {
            frequency,
            response,
        });
    }
    if file.format == LabFormat::HpAscii && cfg.holds.is_none() {
        return Err(file.refused(format!(
            "an HP ASCII export holds real values; say which with --holds: {}",
            RealTrace::NAMES.join(", ")
        )));
    }
    let (values, abscissas) = &bytes[0];
    let x_name = response::x_file(&name);
    let raw = |f: &str| {
        if f == x_name {
            abscissas.clone()
        } else {
            values.clone()
        }
    };
    response::read(&cfg, &raw).map_err(|e| file.unreadable(e))?;
    Ok(cfg)
}

/// The index of the one frequency response in an SDF or UFF file (the
/// first of one elsewhere); refused with the choices when there are
/// several or none.
fn only_response(file: &LabFile) -> Result<usize> {
    let found: Vec<(usize, String)> = match file.format {
        LabFormat::Sdf => {
            let f = sdf::read(&file.relative, &file.bytes).map_err(|e| file.unreadable(e))?;
            let frequency = f.traces.iter().enumerate().filter(|(_, t)| t.domain == 0);
            frequency
                .map(|(i, t)| (i, format!("{:?}", t.title)))
                .collect()
        }
        LabFormat::Uff => {
            let fs = uff::read(&file.relative, &file.bytes).map_err(|e| file.unreadable(e))?;
            let frfs = fs.iter().enumerate().filter(|(_, f)| f.function_type == 4);
            frfs.map(|(i, f)| (i, format!("line {}", f.line))).collect()
        }
        _ => return Ok(0),
    };
    match found.as_slice() {
        [(i, _)] => Ok(*i),
        [] => Err(file.refused(
            "holds no frequency response (no frequency-domain trace, no UFF function of type 4)",
        )),
        several => {
            let choices: Vec<String> = several.iter().map(|(i, d)| format!("{i} ({d})")).collect();
            Err(file.refused(format!(
                "holds {} frequency responses; say which with --trace: {}",
                several.len(),
                choices.join(", ")
            )))
        }
    }
}

/// The record entry's columns as told or by default, for `file`.
fn record_config(file: &str, told: &Told, impact_m: f64) -> HammerConfig {
    let mut cfg = HammerConfig::new(file, impact_m);
    if let Some(t) = &told.time_column {
        cfg.time_column = t.clone();
    }
    if let Some(f) = &told.force_column {
        cfg.force_column = f.clone();
    }
    cfg
}

fn impact(file: &LabFile, told: &Told) -> Result<f64> {
    told.impact_m.ok_or_else(|| {
        file.refused("a hammer record, but where the hammer struck it does not say: --impact M (m from the root)")
    })
}

/// The response columns of a record: those told, or every channel beside
/// the time and the force when that is one (several are refused, named:
/// what each measures only the user knows).
fn response_columns(
    file: &LabFile,
    cfg: &HammerConfig,
    told: &Told,
) -> Result<Vec<ResponseColumn>> {
    let names = if told.columns.is_empty() {
        let channels = hammer::channels(cfg, &file.bytes).map_err(|e| file.unreadable(e))?;
        if !channels.contains(&cfg.force_column) {
            return Err(file.refused(format!(
                "records {} and no `{}`: name its force channel with --force-column (and its \
                 time with --time-column, when not `{}`)",
                channels.join(", "),
                cfg.force_column,
                cfg.time_column
            )));
        }
        let others: Vec<String> = channels
            .into_iter()
            .filter(|c| *c != cfg.time_column && *c != cfg.force_column)
            .collect();
        if others.len() > 1 {
            return Err(file.refused(format!(
                "records {} beside the time and the force; say which are responses with \
                 --column (once for each), and what they measure with --measures",
                others.join(", ")
            )));
        }
        others
    } else {
        told.columns.clone()
    };
    let measures = told.measures.unwrap_or_default();
    let unit = told
        .unit
        .clone()
        .unwrap_or_else(|| stages::formats::units::si_unit(measures).to_owned());
    Ok(names
        .into_iter()
        .map(|column| ResponseColumn {
            column,
            unit: unit.clone(),
            measures,
            at_m: told.at_m,
        })
        .collect())
}

/// A `[[hammer]]`: one hit, read back by the `hammer` stage's reader.
fn hammer_entry(file: &LabFile, told: &Told) -> Result<HammerConfig> {
    let mut cfg = record_config(&file.relative, told, impact(file, told)?);
    cfg.responses = response_columns(file, &cfg, told)?;
    let hits = hammer::read_hits(&cfg, &file.bytes).map_err(|e| file.unreadable(e))?;
    if hits.len() > 1 {
        return Err(file.refused(format!(
            "holds {} hits (segments, groups or columns): the records of one struck point; add \
             it with --point NAME (a [[hammer_point]])",
            hits.len()
        )));
    }
    hammer::read(&cfg, &file.bytes).map_err(|e| file.unreadable(e))?;
    Ok(cfg)
}

/// A `[[hammer_point]]` of every file, each read back hit by hit.
fn point_entry(name: &str, files: &[LabFile], told: &Told) -> Result<Entry> {
    let first = &files[0];
    if let Some(f) = files.iter().find(|f| {
        matches!(
            f.format,
            LabFormat::Sdf | LabFormat::Uff | LabFormat::HpAscii | LabFormat::ResponseCsv
        )
    }) {
        return Err(
            f.refused("an analyzer response, not a hammer record: a point's files are its hits")
        );
    }
    let impact_m = impact(first, told)?;
    let record = record_config(&first.relative, told, impact_m);
    let point = HammerPoint {
        name: name.to_owned(),
        impact_m,
        files: files.iter().map(|f| f.relative.clone()).collect(),
        time_column: record.time_column.clone(),
        force_column: record.force_column.clone(),
        force_unit: record.force_unit.clone(),
        force_n_per_unit: None,
        responses: response_columns(first, &record, told)?,
        time_tolerance: record.time_tolerance,
    };
    for f in files {
        hammer::read_hits(&point.hit(&f.relative), &f.bytes).map_err(|e| f.unreadable(e))?;
    }
    Ok(Entry::Point(point))
}

/// `entry` after the last entry of its kind in `doc` (at the end when it
/// is the first).
fn append(doc: &mut DocumentMut, entry: &Entry, config: &Path) -> Result<()> {
    let (key, table) = match entry {
        Entry::Response(r) => ("response", response_table(r)),
        Entry::Hammer(h) => ("hammer", hammer_table(h)),
        Entry::Point(p) => ("hammer_point", point_table(p)),
    };
    let item = doc
        .entry(key)
        .or_insert(Item::ArrayOfTables(ArrayOfTables::new()));
    let entries = item.as_array_of_tables_mut().ok_or_else(|| Error::Config {
        file: config.to_owned(),
        message: format!("`{key}` is not an array of tables ([[{key}]]); cannot append to it"),
    })?;
    entries.push(table);
    Ok(())
}

/// A table led by a blank line, as the config's entries are.
fn spaced() -> Table {
    let mut t = Table::new();
    t.decor_mut().set_prefix("\n");
    t
}

fn response_table(r: &ResponseConfig) -> Table {
    let mut t = spaced();
    t["file"] = value(&r.file);
    t["role"] = value(match r.role {
        Role::OpenLoop => "open_loop",
        Role::ClosedLoop => "closed_loop",
    });
    if let Some(g) = r.gain {
        t["gain"] = value(g);
    }
    if let Some(h) = r.holds {
        t["holds"] = value(snake_name(&h));
    }
    if r.trace > 0 {
        t["trace"] = value(r.trace as i64);
    }
    if let Some(v) = &r.variables {
        let mut vars = InlineTable::new();
        vars.insert("frequency", v.frequency.as_str().into());
        vars.insert("response", v.response.as_str().into());
        t["variables"] = value(vars);
    }
    if let Some(q) = &r.quantity {
        t["quantity"] = value(q);
    }
    t
}

/// The record's keys shared by `[[hammer]]` and `[[hammer_point]]`: the
/// time and force columns where not the defaults, and the responses.
fn record_keys(t: &mut Table, time: &str, force: &str, responses: &[ResponseColumn]) {
    let defaults = HammerConfig::new("", 0.0);
    if time != defaults.time_column {
        t["time_column"] = value(time);
    }
    if force != defaults.force_column {
        t["force_column"] = value(force);
    }
    let mut list = Array::new();
    for r in responses {
        let mut c = InlineTable::new();
        c.insert("column", r.column.as_str().into());
        c.insert("unit", r.unit.as_str().into());
        if r.measures != Measures::default() {
            c.insert("measures", snake_name(&r.measures).into());
        }
        if let Some(at) = r.at_m {
            c.insert("at_m", at.into());
        }
        list.push(c);
    }
    t["responses"] = value(list);
}

fn hammer_table(h: &HammerConfig) -> Table {
    let mut t = spaced();
    t["file"] = value(&h.file);
    t["impact_m"] = value(h.impact_m);
    record_keys(&mut t, &h.time_column, &h.force_column, &h.responses);
    t
}

fn point_table(p: &HammerPoint) -> Table {
    let mut t = spaced();
    t["name"] = value(&p.name);
    t["impact_m"] = value(p.impact_m);
    t["files"] = value(p.files.iter().map(String::as_str).collect::<Array>());
    record_keys(&mut t, &p.time_column, &p.force_column, &p.responses);
    t
}

/// The name a config gives `v` (its serde name: `db_magnitude`,
/// `acceleration`).
fn snake_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        other => format!("{other:?}"),
    }
}
