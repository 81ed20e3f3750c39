//! `pipeline inspect` and `pipeline convert`: look at a lab file the way the
//! pipeline will see it, and turn it into CSV or Parquet.
//!
//! The reading is the stages' own readers; this module only picks one by
//! the file's extension, describes what it returned and writes tables.

use crate::artifact::encode_table;
use crate::error::{Error, Result};
use stages::table::{Table, Values};
use stages::{sdf, uff};
use std::fmt::Write as _;
use std::path::Path;

/// A lab file, read.
enum Contents {
    Sdf(sdf::SdfFile),
    Uff(Vec<uff::Function>),
    /// A CSV table as polars parses it (hammer records, responses).
    Csv(Table),
    /// An MCAP recording's topics (hammer records).
    Mcap(std::collections::BTreeMap<String, stages::hammer::Topic>),
}

fn name_of(path: &Path) -> String {
    path.display().to_string()
}

fn read(path: &Path) -> Result<Contents> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, "read", e))?;
    let name = name_of(path);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let stage = |source| Error::Stage {
        stage: "inspect",
        source,
    };
    match ext.as_str() {
        "dat" | "sdf" => sdf::read(&name, &bytes).map(Contents::Sdf).map_err(stage),
        "uff" | "unv" => uff::read(&name, &bytes).map(Contents::Uff).map_err(stage),
        "csv" => csv_table(&name, &bytes).map(Contents::Csv),
        "mcap" => stages::hammer::mcap_topics(&name, &bytes)
            .map(Contents::Mcap)
            .map_err(stage),
        _ => Err(Error::Input {
            path: path.to_owned(),
            message: format!(
                "cannot tell the format from the extension {ext:?}: expected .dat or .sdf (HP SDF), \
                 .uff or .unv (UFF 58/58b), .csv or .mcap (a recording)"
            ),
        }),
    }
}

fn csv_table(name: &str, bytes: &[u8]) -> Result<Table> {
    use polars::prelude::*;
    let stage = |source| Error::Stage {
        stage: "inspect",
        source,
    };
    stages::csv::check_fields(name, bytes).map_err(stage)?;
    let df = stages::csv::parse_guarded(name, || {
        CsvReadOptions::default()
            .with_has_header(true)
            .into_reader_with_file_handle(std::io::Cursor::new(bytes))
            .finish()
    })
    .map_err(stage)?
    .map_err(|e| Error::Input {
        path: name.into(),
        message: format!("not a CSV table polars can read: {e}"),
    })?;
    let mut t = Table::new("csv");
    for c in df.columns() {
        let values = match c.cast(&DataType::Float64) {
            Ok(f) => Values::OptF64(f.f64().expect("cast to f64").iter().collect()),
            Err(_) => Values::Str(
                c.cast(&DataType::String)
                    .ok()
                    .and_then(|s| {
                        s.str()
                            .ok()
                            .map(|s| s.iter().map(|v| v.unwrap_or("").to_owned()).collect())
                    })
                    .unwrap_or_default(),
            ),
        };
        t = t.with(c.name(), None, values);
    }
    Ok(t)
}

fn range(x: &[f64]) -> String {
    match (x.first(), x.last()) {
        (Some(a), Some(b)) => format!("{a} to {b}"),
        _ => "empty".into(),
    }
}

/// The header fields and a summary of each trace, as text.
pub fn inspect(path: &Path) -> Result<String> {
    let mut s = String::new();
    match read(path)? {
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
        Contents::Csv(t) => {
            let names: Vec<&str> = t.columns.iter().map(|c| c.name.as_str()).collect();
            let _ = writeln!(s, "CSV: {} rows, columns {}", t.height(), names.join(", "));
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

/// The table `convert` writes: trace (or dataset) `index` of the file.
fn table_of(path: &Path, index: usize) -> Result<Table> {
    let pick = |n: usize| Error::Input {
        path: path.to_owned(),
        message: format!("--trace {index}: the file has {n}"),
    };
    let xy = |x: &[f64], re: &[f64], im: Option<&Vec<f64>>| {
        let mut t = Table::new("converted")
            .with("x", None, Values::F64(x.to_vec()))
            .with("re", None, Values::F64(re.to_vec()));
        if let Some(im) = im {
            t = t.with("im", None, Values::F64(im.clone()));
        }
        t
    };
    Ok(match read(path)? {
        Contents::Sdf(f) => {
            let n = f.traces.len();
            let tr = f.traces.get(index).ok_or_else(|| pick(n))?;
            xy(&tr.x, &tr.re, tr.im.as_ref())
        }
        Contents::Uff(fs) => {
            let n = fs.len();
            let f = fs.get(index).ok_or_else(|| pick(n))?;
            xy(&f.x, &f.re, f.im.as_ref())
        }
        Contents::Csv(t) => t,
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

/// Converts `input` to `output` (`.csv` or `.parquet`), refusing to write
/// inside the raw-data directory.
pub fn convert(input: &Path, output: &Path, index: usize, raw_dir: &Path) -> Result<String> {
    if let (Ok(raw), Ok(out)) = (raw_dir.canonicalize(), std::path::absolute(output))
        && out.starts_with(&raw)
    {
        return Err(Error::Input {
            path: output.to_owned(),
            message: format!(
                "is inside the raw-data directory {}, which the pipeline never writes to",
                raw_dir.display()
            ),
        });
    }
    let table = table_of(input, index)?;
    let (csv, parquet) = encode_table(&table).map_err(|e| Error::Artifact {
        stage: "convert",
        message: e.to_string(),
    })?;
    let bytes = match output.extension().and_then(|e| e.to_str()) {
        Some("csv") => csv,
        Some("parquet") => parquet,
        _ => {
            return Err(Error::Input {
                path: output.to_owned(),
                message: "the output must end .csv or .parquet".into(),
            });
        }
    };
    crate::store::write_atomic(output, &bytes)?;
    Ok(format!(
        "wrote {} rows to {}\n",
        table.height(),
        output.display()
    ))
}
