//! What a stage hands back to the engine, and how tables become files.
//!
//! A stage returns its typed result (cached as JSON, read back by
//! downstream stages) and its human-facing files: tables as CSV and Parquet
//! (polars), figures as PNG and SVG, small values as JSON.

use crate::error::{Error, Result};
use crate::store::{OutputRecord, Store};
use polars::prelude::*;
use serde::Serialize;
use stages::output::figure::Figure;
use stages::output::table::{Recording, Table, Values};
use std::collections::BTreeSet;
use std::io::{Cursor, Seek, Write};

/// A stage's output: its typed value and its files.
///
/// Made by [`crate::stage::Context::produce`], each file goes into the
/// artifact store as soon as it is added and only its record stays, so a
/// stage with large tables holds one encoded file at a time, not all of
/// them. [`Produced::new`] keeps the files in memory instead (for tests);
/// the engine stores them when the stage returns.
#[derive(Default)]
pub struct Produced {
    pub(crate) value: Vec<u8>,
    /// Files not yet stored (no store given).
    pub(crate) files: Vec<(String, Vec<u8>)>,
    /// Files stored already.
    pub(crate) stored: Vec<OutputRecord>,
    names: BTreeSet<String>,
    store: Option<Store>,
    /// The first failure to encode or store a file, reported by the engine.
    pub(crate) failure: Option<Error>,
    /// What the user must hear about a result that is usable but doubtful
    /// (a fit that did not converge, a design unstable through the real
    /// chain); `run --strict` makes them errors.
    pub(crate) warnings: Vec<String>,
    /// Keep only `summary.json` of the files ([`Produced::summary_only`]).
    summary_only: bool,
}

/// Each stage's summary, the file `results/summary.json` and a sweep
/// point's record gather.
pub const SUMMARY_FILE: &str = "summary.json";

/// Where an encoder writes: a file or memory, either of which it may seek in.
trait WriteSeek: Write + Seek {}
impl<T: Write + Seek> WriteSeek for T {}

fn duplicate(name: &str) -> Error {
    Error::Artifact {
        stage: "output",
        message: format!(
            "two outputs are named `{name}`; rename the inventory entries or columns \
             they come from"
        ),
    }
}

fn encoding(name: &str, e: PolarsError) -> Error {
    Error::Artifact {
        stage: "output",
        message: format!("table {name}: {e}"),
    }
}

fn json_bytes<T: Serialize>(v: &T) -> Vec<u8> {
    let mut bytes = serde_json::to_vec_pretty(v).expect("stage values serialise to JSON");
    bytes.push(b'\n');
    bytes
}

impl Produced {
    /// Starts from the stage's typed value; files are kept in memory.
    pub fn new<T: Serialize>(value: &T) -> Self {
        Produced {
            value: serde_json::to_vec(value).expect("stage values serialise to JSON"),
            ..Produced::default()
        }
    }

    /// Starts from the stage's typed value; files go to `store` as added.
    pub(crate) fn streaming<T: Serialize>(value: &T, store: Store) -> Self {
        Produced {
            store: Some(store),
            ..Produced::new(value)
        }
    }

    /// Keeps the value and `summary.json` and drops every other file
    /// unencoded: a sweep point that draws no figures, whose record reads
    /// only the summaries and whose stages read no upstream file. Its keys
    /// are not a run's (they name the forms drawn, none), so no run ever
    /// publishes from what it stored.
    pub(crate) fn summary_only(mut self) -> Self {
        self.summary_only = true;
        self
    }

    /// Whether `name` is a file this result keeps.
    fn keeps(&self, name: &str) -> bool {
        !self.summary_only || name == SUMMARY_FILE
    }

    fn fail(&mut self, e: Error) {
        self.failure.get_or_insert(e);
    }

    /// Adds one file, refusing a name already used: one would silently
    /// replace the other.
    fn push(&mut self, name: String, bytes: Vec<u8>) {
        if !self.names.insert(name.clone()) {
            self.fail(duplicate(&name));
            return;
        }
        if !self.keeps(&name) {
            return;
        }
        match &self.store {
            None => self.files.push((name, bytes)),
            Some(store) => match store.put(&bytes) {
                Ok(hash) => self.stored.push(OutputRecord {
                    name,
                    hash,
                    bytes: bytes.len() as u64,
                }),
                Err(e) => self.fail(e),
            },
        }
    }

    /// Adds a file that `write` encodes: into the store's temporary file
    /// when there is a store, so its bytes are never held whole; into memory
    /// otherwise.
    fn push_written(
        &mut self,
        name: String,
        write: impl FnOnce(&mut dyn WriteSeek) -> Result<()>,
    ) -> Result<()> {
        if !self.names.insert(name.clone()) {
            self.fail(duplicate(&name));
            return Ok(());
        }
        if !self.keeps(&name) {
            return Ok(());
        }
        match self.store.clone() {
            None => {
                let mut bytes = Cursor::new(Vec::new());
                write(&mut bytes)?;
                self.files.push((name, bytes.into_inner()));
            }
            Some(store) => {
                let (hash, bytes) = store.put_written(|out| write(out))?;
                self.stored.push(OutputRecord { name, hash, bytes });
            }
        }
        Ok(())
    }

    /// Adds `<name>.csv` and `<name>.parquet`, encoded one after the other,
    /// each straight into the store.
    pub fn table(mut self, table: &Table) -> Result<Self> {
        if self.summary_only {
            return Ok(self);
        }
        let failed = |e| encoding(&table.name, e);
        let mut df = to_frame(table).map_err(failed)?;
        self.push_written(format!("{}.csv", table.name), |w| {
            write_csv(&mut df, w).map_err(failed)
        })?;
        self.parquet(table)
    }

    /// Adds `<name>.parquet` alone: a table too long to be useful as CSV.
    pub fn parquet(mut self, table: &Table) -> Result<Self> {
        if self.summary_only {
            return Ok(self);
        }
        let failed = |e| encoding(&table.name, e);
        let mut df = to_frame(table).map_err(failed)?;
        self.push_written(format!("{}.parquet", table.name), |w| {
            write_parquet(table, &mut df, w).map_err(failed)
        })?;
        Ok(self)
    }

    /// Adds `<name>.png` and `<name>.svg` (screen), `<name>.print.png` and
    /// `<name>.pdf` (print) when they were drawn, and `<name>.chart.json.gz`
    /// (the curves, for the report's interactive figures) when the figure
    /// has curves.
    pub fn figure(mut self, figure: Figure) -> Self {
        self.push(format!("{}.png", figure.name), figure.png);
        self.push(format!("{}.svg", figure.name), figure.svg.into_bytes());
        if let Some(print) = figure.print {
            self.push(format!("{}.print.png", figure.name), print.png);
            self.push(format!("{}.pdf", figure.name), print.pdf);
        }
        if let Some(chart) = figure.chart {
            self.push(format!("{}.chart.json.gz", figure.name), chart);
        }
        self
    }

    /// Adds `<name>.mcap`, written straight into the store when there is one.
    pub fn recording(mut self, recording: &Recording) -> Result<Self> {
        self.push_written(format!("{}.mcap", recording.name), |out| {
            stages::output::table::write_mcap(recording, mcap::Compression::Zstd, out).map_err(
                |e| Error::Artifact {
                    stage: "output",
                    message: format!("recording {}: {e}", recording.name),
                },
            )
        })?;
        Ok(self)
    }

    /// Adds a file of bytes a stage encoded itself (`.npy`, `.mat`).
    pub fn file(mut self, name: &str, bytes: Vec<u8>) -> Self {
        self.push(name.to_owned(), bytes);
        self
    }

    /// Adds `<name>.json`, pretty-printed.
    pub fn json<T: Serialize>(mut self, name: &str, v: &T) -> Self {
        self.push(format!("{name}.json"), json_bytes(v));
        self
    }

    /// Adds each of `warnings`, as [`Produced::warn`] does one.
    pub fn warnings(self, warnings: impl IntoIterator<Item = String>) -> Self {
        warnings.into_iter().fold(self, |p, w| p.warn(w))
    }

    /// Every figure of `figures`, as [`Produced::figure`] adds one.
    pub fn figures(self, figures: Vec<Figure>) -> Self {
        figures.into_iter().fold(self, |p, f| p.figure(f))
    }

    /// Every table of `tables`, as [`Produced::table`] writes one.
    pub fn tables(self, tables: &[Table]) -> Result<Self> {
        tables.iter().try_fold(self, |p, t| p.table(t))
    }

    /// Every table of `tables` as Parquet alone, as [`Produced::parquet`].
    pub fn parquets(self, tables: &[Table]) -> Result<Self> {
        tables.iter().try_fold(self, |p, t| p.parquet(t))
    }

    /// Every `(name, bytes)` of `files`, as [`Produced::file`] adds one.
    pub fn files(self, files: impl IntoIterator<Item = (String, Vec<u8>)>) -> Self {
        files
            .into_iter()
            .fold(self, |p, (name, bytes)| p.file(&name, bytes))
    }

    /// Adds a warning (shown on every run while the result stands).
    pub fn warn(mut self, warning: impl Into<String>) -> Self {
        self.warnings.push(warning.into());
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
                Values::F32(v) => Column::new(name, v),
                Values::OptF64(v) => Column::new(name, v),
                Values::I64(v) => Column::new(name, v),
                Values::Str(v) => Column::new(name, v),
            }
        })
        .collect();
    DataFrame::new(table.height(), columns)
}

fn write_csv(df: &mut DataFrame, w: &mut dyn Write) -> PolarsResult<()> {
    CsvWriter::new(w).include_header(true).finish(df)
}

/// Parquet with each column's unit in its Arrow field's metadata (`unit`,
/// where pyarrow and polars' readers show it) and all of them as the file
/// metadata `units` (a JSON object column → unit), so they travel with the
/// numbers. Written by polars' Parquet writer with `ParquetWriter`'s
/// defaults (Zstandard, statistics), in one row group, from an Arrow
/// schema that carries the units.
fn write_parquet(table: &Table, df: &mut DataFrame, w: &mut dyn Write) -> PolarsResult<()> {
    use polars_parquet::write::{
        CompressionOptions, FileWriter, KeyValue, RowGroupIterator, StatisticsOptions, Version,
        WriteOptions, schema_to_metadata_key,
    };
    df.rechunk_mut();
    let unit_of = |name: &str| {
        table
            .columns
            .iter()
            .find(|c| c.name == name)
            .and_then(|c| c.unit.clone())
    };
    let mut schema = df.schema().to_arrow(CompatLevel::newest());
    for field in schema.iter_values_mut() {
        if let Some(unit) = unit_of(field.name.as_str()) {
            let metadata = [(PlSmallStr::from("unit"), PlSmallStr::from(unit))];
            field.metadata = Some(Arc::new(metadata.into_iter().collect()));
        }
    }
    let units: serde_json::Map<String, serde_json::Value> = table
        .columns
        .iter()
        .filter_map(|c| Some((c.name.clone(), c.unit.clone()?.into())))
        .collect();
    let options = WriteOptions {
        statistics: StatisticsOptions::default(),
        compression: CompressionOptions::Zstd(None),
        version: Version::V1,
        data_page_size: None,
    };
    let encodings = polars::io::parquet::write::get_encodings(&schema);
    let batches = df.iter_chunks(CompatLevel::newest(), false).map(Ok);
    let groups = RowGroupIterator::try_new(batches, &schema, options, encodings)?;
    let mut writer = FileWriter::try_new(w, schema.clone(), options)?;
    for group in groups {
        writer.write(u64::MAX, group?)?;
    }
    let metadata = vec![
        schema_to_metadata_key(&schema),
        KeyValue {
            key: "units".to_owned(),
            value: Some(serde_json::Value::Object(units).to_string()),
        },
    ];
    writer.end(Some(metadata))?;
    Ok(())
}

/// CSV and Parquet bytes of a table.
pub fn encode_table(table: &Table) -> PolarsResult<(Vec<u8>, Vec<u8>)> {
    let mut df = to_frame(table)?;
    let (mut csv, mut parquet) = (Vec::new(), Vec::new());
    write_csv(&mut df, &mut csv)?;
    write_parquet(table, &mut df, &mut parquet)?;
    Ok((csv, parquet))
}

/// A published Parquet table as the CSV the stages would have written
/// beside it (`pipeline convert`, for histories published in Parquet only).
pub fn parquet_to_csv(parquet: &[u8]) -> PolarsResult<Vec<u8>> {
    let mut df = ParquetReader::new(Cursor::new(parquet)).finish()?;
    let mut csv = Vec::new();
    write_csv(&mut df, &mut csv)?;
    Ok(csv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parquet_columns_carry_their_units_in_their_fields() {
        let table = Table::new("t")
            .with("freq_hz", Some("Hz"), Values::F64(vec![1.0, 2.0, 1e-300]))
            .with("gain", None, Values::F64(vec![0.5, -0.25, f64::MAX]))
            .with("tip_m", Some("m"), Values::F32(vec![1.5e-5, -2.0, 0.0]));
        let (_, parquet) = encode_table(&table).unwrap();
        let meta = polars_parquet::read::read_metadata(&mut Cursor::new(&parquet)).unwrap();
        let schema = polars_parquet::read::infer_schema(&meta).unwrap();
        let unit = |name: &str| {
            let field = schema.get(name).unwrap();
            field
                .metadata
                .as_ref()
                .and_then(|m| m.get("unit"))
                .map(|u| u.to_string())
        };
        assert_eq!(unit("freq_hz").as_deref(), Some("Hz"));
        assert_eq!(unit("gain"), None);
        assert_eq!(unit("tip_m").as_deref(), Some("m"));
        let units = meta.key_value_metadata().as_ref().unwrap();
        let units = units.iter().find(|kv| kv.key == "units").unwrap();
        assert_eq!(
            units.value.as_deref(),
            Some(r#"{"freq_hz":"Hz","tip_m":"m"}"#)
        );
        // And the values as written, bit for bit, through polars' reader.
        let df = ParquetReader::new(Cursor::new(&parquet)).finish().unwrap();
        let column = |name: &str| df.column(name).unwrap().as_materialized_series().clone();
        let freq: Vec<f64> = column("freq_hz")
            .f64()
            .unwrap()
            .into_no_null_iter()
            .collect();
        assert_eq!(freq, [1.0, 2.0, 1e-300]);
        let tip: Vec<f32> = column("tip_m").f32().unwrap().into_no_null_iter().collect();
        assert_eq!(tip, [1.5e-5, -2.0, 0.0]);
    }

    #[test]
    fn two_outputs_of_one_name_are_refused_not_overwritten() {
        let p = Produced::new(&0)
            .file("tip.svg", b"one".to_vec())
            .file("tip.svg", b"two".to_vec());
        let e = p.failure.expect("refused").to_string();
        assert!(e.contains("two outputs are named `tip.svg`"), "{e}");
        assert_eq!(p.files, [("tip.svg".to_owned(), b"one".to_vec())]);
    }

    #[test]
    fn streamed_outputs_are_in_the_store_when_added() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let p = Produced::streaming(&0, store.clone()).file("a.txt", b"alpha".to_vec());
        assert!(p.files.is_empty());
        assert_eq!(p.stored.len(), 1);
        assert_eq!(store.get(&p.stored[0].hash).unwrap(), b"alpha");
    }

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
        let csv_of = |t: &Table| encode_table(t).unwrap().0;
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
        assert_eq!(parquet_to_csv(&parquet).unwrap(), csv_of(&t));
    }
}
