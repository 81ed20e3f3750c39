//! The pipeline's Parquet tables as the field reads them: pyarrow, the
//! reader pandas and most Python tools use (installed by `scripts/test`
//! from the Python registry into a scratch virtual environment), reads
//! every Parquet file a run publishes. Each column's unit must be in its
//! Arrow field's metadata, as the file's `units` map says, and every value
//! of every numeric column must be what polars reads from the same bytes,
//! bit for bit.

mod common;

use common::Project;
use polars::prelude::*;
use serde_json::Value;
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Every `.parquet` under `dir`, the cache left out.
fn parquet_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() && !path.ends_with(".cache") {
            parquet_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "parquet") {
            out.push(path);
        }
    }
}

/// pyarrow's reading of `files`: file → its columns.
fn read_with_pyarrow(files: &[PathBuf]) -> serde_json::Map<String, Value> {
    common::run_field_reader("pyarrow/read.py", files)
}

/// polars' values of a numeric column as doubles (a float32 column's
/// exactly widened), None for other types.
fn ours(df: &DataFrame, name: &str) -> Option<Vec<Option<f64>>> {
    let s = df.column(name).unwrap().as_materialized_series();
    match s.dtype() {
        DataType::Float64 => Some(s.f64().unwrap().iter().collect()),
        DataType::Float32 => Some(s.f32().unwrap().iter().map(|v| v.map(f64::from)).collect()),
        DataType::Int64 => Some(
            s.i64()
                .unwrap()
                .iter()
                .map(|v| v.map(|i| i as f64))
                .collect(),
        ),
        _ => None,
    }
}

#[test]
fn pyarrow_reads_every_parquet_table_with_its_units_in_its_fields() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let mut files = Vec::new();
    parquet_files(&p.path("results"), &mut files);
    assert!(files.len() >= 30, "{} Parquet files", files.len());
    let theirs = read_with_pyarrow(&files);
    let (mut with_units, mut single) = (0, 0);
    for file in &files {
        let what = file.display().to_string();
        let t = &theirs[&what];
        let bytes = std::fs::read(file).unwrap();
        let df = ParquetReader::new(Cursor::new(&bytes)).finish().unwrap();
        let units: serde_json::Map<String, Value> =
            serde_json::from_str(t["units"].as_str().expect("a units map")).unwrap();
        let fields = t["fields"].as_object().unwrap();
        assert_eq!(fields.len(), df.width(), "{what}: columns");
        for (name, field) in fields {
            // The field's unit is the file map's, and absent where it is.
            assert_eq!(
                field["unit"],
                *units.get(name).unwrap_or(&Value::Null),
                "{what}: {name}"
            );
            with_units += usize::from(!field["unit"].is_null());
            single += usize::from(field["type"] == "float");
            let Some(ours) = ours(&df, name) else {
                continue;
            };
            let values = field["values"].as_array().expect("numeric values");
            assert_eq!(values.len(), ours.len(), "{what}: {name}: rows");
            for (k, (a, b)) in ours.iter().zip(values).enumerate() {
                let b = match b {
                    Value::String(s) => Some(s.parse::<f64>().unwrap()),
                    Value::Number(n) => n.as_f64(),
                    _ => None,
                };
                assert_eq!(
                    a.map(f64::to_bits),
                    b.map(f64::to_bits),
                    "{what}: {name}[{k}]"
                );
            }
        }
    }
    assert!(
        with_units > 100 && single > 0,
        "{with_units} units, {single} float32 columns"
    );
}
