//! What a stage hands back to the engine, and how tables become files.
//!
//! A stage returns its typed result (cached as JSON, read back by
//! downstream stages) and its human-facing files: tables as CSV and Parquet
//! (polars), figures as PNG and SVG, small values as JSON.

use crate::error::{Error, Result};
use polars::prelude::*;
use serde::Serialize;
use stages::figure::Figure;
use stages::table::{Recording, Table, Values};
use std::io::Cursor;

/// A stage's output: its typed value and its files.
#[derive(Debug, Clone, Default)]
pub struct Produced {
    pub(crate) value: Vec<u8>,
    pub(crate) files: Vec<(String, Vec<u8>)>,
    /// What the user must hear about a result that is usable but doubtful
    /// (a fit that did not converge, a design unstable through the real
    /// chain); `run --strict` makes them errors.
    pub(crate) warnings: Vec<String>,
}

fn json_bytes<T: Serialize>(v: &T) -> Vec<u8> {
    let mut bytes = serde_json::to_vec_pretty(v).expect("stage values serialise to JSON");
    bytes.push(b'\n');
    bytes
}

impl Produced {
    /// Starts from the stage's typed value.
    pub fn new<T: Serialize>(value: &T) -> Self {
        Produced {
            value: serde_json::to_vec(value).expect("stage values serialise to JSON"),
            files: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Adds a warning (shown on every run while the result stands).
    pub fn warn(mut self, warning: impl Into<String>) -> Self {
        self.warnings.push(warning.into());
        self
    }

    /// Adds `<name>.csv` and `<name>.parquet`.
    pub fn table(mut self, table: &Table) -> Result<Self> {
        let (csv, parquet) = encode_table(table).map_err(|e| Error::Artifact {
            stage: "output",
            message: format!("table {}: {e}", table.name),
        })?;
        self.files.push((format!("{}.csv", table.name), csv));
        self.files
            .push((format!("{}.parquet", table.name), parquet));
        Ok(self)
    }

    /// Adds `<name>.png` and `<name>.svg`.
    pub fn figure(mut self, figure: Figure) -> Self {
        self.files
            .push((format!("{}.png", figure.name), figure.png));
        self.files
            .push((format!("{}.svg", figure.name), figure.svg.into_bytes()));
        self
    }

    /// Adds `<name>.mcap`.
    pub fn recording(mut self, recording: &Recording) -> Result<Self> {
        let bytes = stages::table::encode_mcap(recording).map_err(|e| Error::Artifact {
            stage: "output",
            message: format!("recording {}: {e}", recording.name),
        })?;
        self.files.push((format!("{}.mcap", recording.name), bytes));
        Ok(self)
    }

    /// Adds a file of bytes a stage encoded itself (`.npy`, `.mat`).
    pub fn file(mut self, name: &str, bytes: Vec<u8>) -> Self {
        self.files.push((name.to_owned(), bytes));
        self
    }

    /// Adds `<name>.json`, pretty-printed.
    pub fn json<T: Serialize>(mut self, name: &str, v: &T) -> Self {
        self.files.push((format!("{name}.json"), json_bytes(v)));
        self
    }
}

fn to_frame(table: &Table) -> PolarsResult<DataFrame> {
    let columns = table
        .columns
        .iter()
        .map(|c| {
            let name = PlSmallStr::from(c.name.as_str());
            match &c.values {
                Values::F64(v) => Column::new(name, v),
                Values::OptF64(v) => Column::new(name, v),
                Values::I64(v) => Column::new(name, v),
                Values::Str(v) => Column::new(name, v),
            }
        })
        .collect();
    DataFrame::new(table.height(), columns)
}

/// CSV and Parquet bytes of a table. The Parquet file carries the units as
/// file metadata `units` (a JSON object column → unit), so they travel with
/// the numbers.
pub fn encode_table(table: &Table) -> PolarsResult<(Vec<u8>, Vec<u8>)> {
    let mut df = to_frame(table)?;
    let mut csv = Vec::new();
    CsvWriter::new(&mut csv)
        .include_header(true)
        .finish(&mut df)?;
    let units: serde_json::Map<String, serde_json::Value> = table
        .columns
        .iter()
        .filter_map(|c| Some((c.name.clone(), c.unit.clone()?.into())))
        .collect();
    let mut parquet = Cursor::new(Vec::new());
    ParquetWriter::new(&mut parquet)
        .with_key_value_metadata(Some(KeyValueMetadata::from_static(vec![(
            "units".to_owned(),
            serde_json::Value::Object(units).to_string(),
        )])))
        .finish(&mut df)?;
    Ok((csv, parquet.into_inner()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_encode_with_units_and_empty_cells() {
        let t = Table::new("t")
            .with("mode", None, Values::I64(vec![1, 2]))
            .with("omega_rad_s", Some("rad/s"), Values::F64(vec![72.5, 454.6]))
            .with(
                "analytic_rad_s",
                Some("rad/s"),
                Values::OptF64(vec![Some(72.5), None]),
            );
        let (csv, parquet) = encode_table(&t).unwrap();
        assert_eq!(
            String::from_utf8(csv).unwrap(),
            "mode,omega_rad_s,analytic_rad_s\n1,72.5,72.5\n2,454.6,\n"
        );
        let back = ParquetReader::new(Cursor::new(parquet.clone()))
            .finish()
            .unwrap();
        assert_eq!(back.shape(), (2, 3));
        let text = String::from_utf8_lossy(&parquet);
        assert!(text.contains(r#"{"analytic_rad_s":"rad/s","omega_rad_s":"rad/s"}"#));
        // Deterministic: the cache relies on equal bytes for equal tables.
        assert_eq!(encode_table(&t).unwrap().1, parquet);
    }
}
