//! Tables as data: named columns with units, for the engine to write as CSV
//! and Parquet.
//!
//! Stages describe their tabular results with [`Table`]; they never touch a
//! file format. Units live with the column (and the engine writes them into
//! the Parquet schema's metadata), so `omega_rad_s` is never a bare number.

/// The values of one column.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    F64(Vec<f64>),
    /// Floats that may be absent (an empty CSV cell, a Parquet null).
    OptF64(Vec<Option<f64>>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::OptF64(v) => v.len(),
            Values::I64(v) => v.len(),
            Values::Str(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One named column and its unit (`None` for dimensionless or labels).
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub name: String,
    pub unit: Option<String>,
    pub values: Values,
}

/// A table: equal-length columns under a file stem.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub name: String,
    pub columns: Vec<Column>,
}

impl Table {
    /// An empty table to add columns to.
    pub fn new(name: &str) -> Self {
        Table {
            name: name.to_owned(),
            columns: Vec::new(),
        }
    }

    /// Adds a column.
    ///
    /// # Panics
    /// If its length differs from the columns already there: a stage bug.
    pub fn with(mut self, name: &str, unit: Option<&str>, values: Values) -> Self {
        if let Some(first) = self.columns.first() {
            assert_eq!(
                first.values.len(),
                values.len(),
                "column {name} of table {}",
                self.name
            );
        }
        self.columns.push(Column {
            name: name.to_owned(),
            unit: unit.map(str::to_owned),
            values,
        });
        self
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.len())
    }
}

/// One sampled signal of a [`Recording`].
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub name: String,
    pub unit: String,
    pub values: Vec<f64>,
}

/// Time series sampled together, for the engine to write as an MCAP
/// recording (one channel per signal, so it opens in Foxglove).
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub name: String,
    /// Sample times, s (may start before zero: a pre-trigger).
    pub time_s: Vec<f64>,
    pub channels: Vec<Channel>,
}

/// JSON schema of every MCAP message: one sample of one signal.
const SAMPLE_SCHEMA: &str =
    r#"{"type":"object","properties":{"value":{"type":"number"}},"required":["value"]}"#;

/// An MCAP file with one channel per signal (topic `/<signal>`, JSON
/// messages `{"value": v}` against a JSON schema, the unit in the channel's
/// metadata), uncompressed. MCAP times are unsigned nanoseconds, so a
/// recording that starts before zero is shifted to start at zero and the
/// shift is kept in each channel's `time_offset_s`.
pub fn encode_mcap(rec: &Recording) -> mcap::McapResult<Vec<u8>> {
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library("beam-hinf pipeline")
        .create(std::io::Cursor::new(Vec::new()))?;
    let schema = w.add_schema("Sample", "jsonschema", SAMPLE_SCHEMA.as_bytes())?;
    let offset = rec.time_s.first().copied().unwrap_or(0.0).min(0.0);
    let mut ids = Vec::new();
    for c in &rec.channels {
        let meta = std::collections::BTreeMap::from([
            ("unit".to_owned(), c.unit.clone()),
            ("time_offset_s".to_owned(), offset.to_string()),
        ]);
        ids.push(w.add_channel(schema, &format!("/{}", c.name), "json", &meta)?);
    }
    for (i, &t) in rec.time_s.iter().enumerate() {
        let ns = ((t - offset) * 1e9).round() as u64;
        for (c, &id) in rec.channels.iter().zip(&ids) {
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: i as u32,
                log_time: ns,
                publish_time: ns,
            };
            let data = format!("{{\"value\":{}}}", c.values[i]);
            w.write_to_known_channel(&header, data.as_bytes())?;
        }
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recordings_round_trip_through_mcap() {
        let rec = Recording {
            name: "r".into(),
            time_s: vec![-0.001, 0.0, 0.001],
            channels: vec![
                Channel {
                    name: "force_N".into(),
                    unit: "N".into(),
                    values: vec![0.5, 120.0, -3.25],
                },
                Channel {
                    name: "sensor_V".into(),
                    unit: "V".into(),
                    values: vec![0.0, 1e-3, 2e-3],
                },
            ],
        };
        let bytes = encode_mcap(&rec).unwrap();
        assert_eq!(encode_mcap(&rec).unwrap(), bytes, "deterministic");
        let mut seen: Vec<(String, u64, f64)> = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(m.channel.metadata["time_offset_s"], "-0.001");
            seen.push((
                m.channel.topic.clone(),
                m.log_time,
                v["value"].as_f64().unwrap(),
            ));
        }
        assert_eq!(seen.len(), 6);
        assert_eq!(seen[0], ("/force_N".into(), 0, 0.5));
        assert_eq!(seen[3], ("/sensor_V".into(), 1_000_000, 1e-3));
        assert_eq!(seen[5], ("/sensor_V".into(), 2_000_000, 2e-3));
    }
}
