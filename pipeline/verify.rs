//! `pipeline verify`: reproduce the study from raw data and compare it with
//! the committed reference (`results/reference/reference.json`).
//!
//! It runs every stage twice into scratch results directories. The two
//! runs' figures (every `.png`, `.svg`, `.pdf` and `.chart.json.gz`) must be byte-identical: the
//! rendering is deterministic, the font embedded, no time in the bytes.
//! The first run's `summary.json` and the data behind every figure (each
//! numeric column of every published CSV table, as its row count, minimum,
//! maximum, mean and RMS: small enough to review, sensitive to any change)
//! are compared with the reference within the tolerances it states; each
//! difference is printed as quantity, reference, new value and tolerance.
//! `--update` writes the reference instead, for a reviewed change.

use crate::config::LoadedConfig;
use crate::engine::{Engine, RunOptions};
use crate::error::{Error, Result};
use crate::run::STAGES;
use polars::prelude::*;
use serde_json::{Map, Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Relative tolerance of every quantity unless the reference says otherwise:
/// far above the rounding that differs between processors (SIMD paths in
/// the linear algebra), far below any change a user would care about.
const DEFAULT_RELATIVE: f64 = 1e-6;
/// Absolute floor, for quantities that are zero.
const DEFAULT_ABSOLUTE: f64 = 1e-12;

fn io(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> Error {
    let path = path.to_owned();
    move |source| Error::Io {
        path,
        action,
        source,
    }
}

/// Every file under `dir`, relative, sorted; the cache and the report
/// (whose text carries timings and provenance) are left out.
fn files(dir: &Path) -> Result<Vec<String>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<()> {
        for e in std::fs::read_dir(dir).map_err(io(dir, "read directory"))? {
            let e = e.map_err(io(dir, "read directory"))?;
            let p = e.path();
            let rel = p
                .strip_prefix(root)
                .expect("under the root")
                .to_string_lossy()
                .replace('\\', "/");
            if rel == ".cache" || rel == "report" || rel == "reference" {
                continue;
            }
            if p.is_dir() {
                walk(root, &p, out)?;
            } else {
                out.push(rel);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out)?;
    out.sort();
    Ok(out)
}

/// Row count and statistics of each numeric column of a table, from its
/// Parquet file: every table has one (a CSV beside it is optional).
fn table_fingerprint(path: &Path) -> Result<Value> {
    let bad = |message: String| Error::Artifact {
        stage: "verify",
        message: format!("{}: {message}", path.display()),
    };
    let file = std::fs::File::open(path).map_err(io(path, "read"))?;
    let df = ParquetReader::new(file)
        .finish()
        .map_err(|e| bad(e.to_string()))?;
    let mut columns = Map::new();
    for c in df.columns() {
        let Ok(cast) = c.cast(&DataType::Float64) else {
            continue;
        };
        if !c.dtype().is_primitive_numeric() {
            continue;
        }
        let values: Vec<f64> = cast
            .f64()
            .map_err(|e| bad(e.to_string()))?
            .downcast_iter()
            .flat_map(|chunk| chunk.iter().flatten().copied())
            .collect();
        if values.is_empty() {
            continue;
        }
        let n = values.len() as f64;
        columns.insert(
            c.name().to_string(),
            json!({
                "rows": values.len(),
                "min": values.iter().copied().fold(f64::INFINITY, f64::min),
                "max": values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                "mean": values.iter().sum::<f64>() / n,
                "rms": (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
            }),
        );
    }
    Ok(Value::Object(columns))
}

/// What a run is compared by.
fn fingerprint(results: &Path) -> Result<Value> {
    let summary_path = results.join("summary.json");
    let text = std::fs::read_to_string(&summary_path).map_err(io(&summary_path, "read"))?;
    let summary: Value = serde_json::from_str(&text).map_err(|e| Error::Artifact {
        stage: "verify",
        message: format!("{}: {e}", summary_path.display()),
    })?;
    let mut tables = Map::new();
    for f in files(results)? {
        if f.ends_with(".parquet") {
            tables.insert(f.clone(), table_fingerprint(&results.join(&f))?);
        }
    }
    Ok(json!({ "summary": summary, "tables": tables }))
}

fn run_all(config: &LoadedConfig, raw: &Path, results: &Path) -> Result<()> {
    let engine = Engine::new(STAGES, config, raw, results)?;
    let opts = RunOptions {
        targets: Vec::new(),
        ..RunOptions::default()
    };
    engine.run(&opts, &|_| {})?;
    Ok(())
}

/// One quantity that moved.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    pub quantity: String,
    pub reference: String,
    pub now: String,
    pub tolerance: String,
}

/// Compares `now` with `reference` leaf by leaf; `tolerances` maps a
/// quantity's path (or a prefix of it) to its relative tolerance.
pub fn compare(
    path: &str,
    reference: &Value,
    now: &Value,
    tolerances: &BTreeMap<String, f64>,
    out: &mut Vec<Difference>,
) {
    let tolerance = |p: &str| {
        tolerances
            .iter()
            .filter(|(k, _)| p.starts_with(k.as_str()))
            .max_by_key(|(k, _)| k.len())
            .map_or(DEFAULT_RELATIVE, |(_, v)| *v)
    };
    match (reference, now) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => compare(&p, x, y, tolerances, out),
                    (x, y) => out.push(Difference {
                        quantity: p,
                        reference: x.map_or("(absent)".into(), |v| v.to_string()),
                        now: y.map_or("(absent)".into(), |v| v.to_string()),
                        tolerance: "present in both".into(),
                    }),
                }
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                compare(&format!("{path}[{i}]"), x, y, tolerances, out);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (
                x.as_f64().unwrap_or(f64::NAN),
                y.as_f64().unwrap_or(f64::NAN),
            );
            let rel = tolerance(path);
            let within = (x - y).abs() <= rel * x.abs().max(y.abs()) + DEFAULT_ABSOLUTE;
            // NaN on either side is never within.
            if !within {
                out.push(Difference {
                    quantity: path.to_owned(),
                    reference: format!("{x}"),
                    now: format!("{y}"),
                    tolerance: format!("{rel:e} relative"),
                });
            }
        }
        (x, y) if x != y => out.push(Difference {
            quantity: path.to_owned(),
            reference: x.to_string(),
            now: y.to_string(),
            tolerance: "equal".into(),
        }),
        _ => {}
    }
}

/// Runs `pipeline verify`; `Ok(false)` when something differs.
pub fn run(
    config_path: &Path,
    raw: &Path,
    reference: &Path,
    update: bool,
    out: &mut dyn Write,
) -> Result<bool> {
    let w = |e| Error::Io {
        path: "stdout".into(),
        action: "write",
        source: e,
    };
    let config = LoadedConfig::load(config_path)?;
    let scratch: PathBuf =
        std::env::temp_dir().join(format!("pipeline-verify-{}", std::process::id()));
    let (a, b) = (scratch.join("a"), scratch.join("b"));
    let result = (|| -> Result<bool> {
        run_all(&config, raw, &a)?;
        run_all(&config, raw, &b)?;
        let mut ok = true;
        let figures: Vec<String> = files(&a)?
            .into_iter()
            .filter(|f| {
                [".png", ".svg", ".pdf", ".chart.json.gz"]
                    .iter()
                    .any(|e| f.ends_with(e))
            })
            .collect();
        let mut identical = 0;
        for f in &figures {
            let (x, y) = (std::fs::read(a.join(f)), std::fs::read(b.join(f)));
            match (x, y) {
                (Ok(x), Ok(y)) if x == y => identical += 1,
                _ => {
                    ok = false;
                    writeln!(out, "figure {f}: differs between two runs on this machine")
                        .map_err(w)?;
                }
            }
        }
        writeln!(
            out,
            "{identical} of {} figures byte-identical across two runs",
            figures.len()
        )
        .map_err(w)?;
        let now = fingerprint(&a)?;
        let file = reference.join("reference.json");
        if update {
            std::fs::create_dir_all(reference).map_err(io(reference, "create directory"))?;
            let doc = json!({
                "about": "pipeline verify's reference: summary.json and each published table's column statistics; review changes before committing",
                "tolerances": {
                    "default_relative": DEFAULT_RELATIVE,
                    // An optimiser's iteration count may move by one where
                    // another processor rounds differently.
                    "per_quantity": { "summary.damping.iterations": 0.5 },
                },
                "data": now,
            });
            let mut bytes = serde_json::to_vec_pretty(&doc).expect("JSON values serialise");
            bytes.push(b'\n');
            crate::store::write_atomic(&crate::fence::Fence::all_but(raw)?, &file, &bytes)?;
            writeln!(out, "reference written to {}", file.display()).map_err(w)?;
            return Ok(ok);
        }
        let text = std::fs::read_to_string(&file).map_err(io(&file, "read the reference"))?;
        let doc: Value = serde_json::from_str(&text).map_err(|e| Error::Artifact {
            stage: "verify",
            message: format!("{}: {e}", file.display()),
        })?;
        let tolerances: BTreeMap<String, f64> = doc["tolerances"]["per_quantity"]
            .as_object()
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
                    .collect()
            })
            .unwrap_or_default();
        let mut diffs = Vec::new();
        compare("", &doc["data"], &now, &tolerances, &mut diffs);
        for d in &diffs {
            writeln!(
                out,
                "{}: reference {}, now {}, tolerance {}",
                d.quantity, d.reference, d.now, d.tolerance
            )
            .map_err(w)?;
        }
        writeln!(
            out,
            "{} quantities differ from {}",
            diffs.len(),
            file.display()
        )
        .map_err(w)?;
        Ok(ok && diffs.is_empty())
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_the_quantity_and_respect_tolerances() {
        let reference =
            json!({"gains": [{"gamma": 10.0, "true_norm": 6.7093}], "fem": {"elements": 20}});
        let now = json!({"gains": [{"gamma": 10.0, "true_norm": 6.7094}], "fem": {"elements": 20}});
        let mut d = Vec::new();
        compare("", &reference, &now, &BTreeMap::new(), &mut d);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].quantity, "gains[0].true_norm");
        assert_eq!(d[0].tolerance, "1e-6 relative");
        let loose = BTreeMap::from([("gains".to_owned(), 1e-3)]);
        let mut d = Vec::new();
        compare("", &reference, &now, &loose, &mut d);
        assert!(d.is_empty());
        let mut d = Vec::new();
        compare(
            "",
            &json!({"a": 1}),
            &json!({"b": 1}),
            &BTreeMap::new(),
            &mut d,
        );
        assert_eq!(d.len(), 2);
    }
}
