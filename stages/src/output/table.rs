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
    /// Single-precision floats, for computed histories whose seven
    /// significant digits are far beyond what the model or any sensor
    /// resolves: half the bytes of a long record's outputs.
    F32(Vec<f32>),
    /// Floats that may be absent (an empty CSV cell, a Parquet null).
    OptF64(Vec<Option<f64>>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl Values {
    /// `values` in single precision ([`Values::F32`]), or as they are if
    /// one would not survive the rounding (beyond f32's range or not
    /// finite): a column is never turned into infinities. Magnitudes below
    /// 1.2e-38 (far below anything a beam model resolves in SI units)
    /// lose their relative precision.
    pub fn single(values: &[f64]) -> Values {
        let fits = |v: f64| v.is_finite() && v.abs() <= f64::from(f32::MAX);
        if values.iter().all(|&v| fits(v)) {
            Values::F32(values.iter().map(|&v| v as f32).collect())
        } else {
            Values::F64(values.to_vec())
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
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
    /// The values as doubles (a single-precision column's exactly
    /// widened), each written in full double precision: a reader gets the
    /// same `f64` from the MCAP as from the Parquet beside it.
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

impl Recording {
    /// The recording of a time table: one channel per float column after
    /// its first, `time_s`. `None` for any other table (a frequency
    /// response, a table of labels): those have no timeline.
    pub fn of_time_table(table: &Table) -> Option<Recording> {
        let (first, rest) = table.columns.split_first()?;
        let Values::F64(time_s) = &first.values else {
            return None;
        };
        if first.name != "time_s" {
            return None;
        }
        let channels = rest
            .iter()
            .map(|c| {
                let values = match &c.values {
                    Values::F64(v) => v.clone(),
                    Values::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
                    _ => return None,
                };
                Some(Channel {
                    name: c.name.clone(),
                    unit: c.unit.clone().unwrap_or_default(),
                    values,
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some(Recording {
            name: table.name.clone(),
            time_s: time_s.clone(),
            channels,
        })
    }
}

/// The topic of a recording's one channel.
pub const MCAP_TOPIC: &str = "/samples";

/// A JSON number in the shortest form that reads back to the same `f64`
/// (`120.0`, `-0.325`, `1.5e-7`), as JSON allows it (ryu's shortest round
/// trip; the value is finite). Never the shortest `f32` form: that reads
/// back as a different double, 1e-8 off the Parquet's value.
fn json_number(out: &mut String, v: f64) {
    let mut buffer = ryu::Buffer::new();
    out.push_str(buffer.format_finite(v));
}

/// An MCAP file of one channel, topic [`MCAP_TOPIC`], with one JSON message
/// per time step holding every signal by name (`{"force_N":1.2e2,
/// "sensor_V":1e-3}`) against a JSON schema that names them, the units in
/// the channel's `units` metadata (a JSON object), in chunks compressed by
/// `compression`: the layout Foxglove plots as `/samples.force_N`. MCAP
/// times are unsigned nanoseconds, so a recording that starts before zero
/// is shifted to start at zero and the shift is kept in the channel's
/// `time_offset_s`. Non-finite values have no JSON form and are refused.
///
/// Zstandard chunks are about two thirds the size of LZ4 ones on these
/// numbers (the decimal digits are what is left to compress) and cost
/// nothing to build: Parquet support compiles the codec already.
pub fn encode_mcap(rec: &Recording, compression: mcap::Compression) -> mcap::McapResult<Vec<u8>> {
    let mut out = std::io::Cursor::new(Vec::new());
    write_mcap(rec, compression, &mut out)?;
    Ok(out.into_inner())
}

/// [`encode_mcap`] into `out` (a file, so a long recording is never held
/// in memory whole).
pub fn write_mcap<W: std::io::Write + std::io::Seek>(
    rec: &Recording,
    compression: mcap::Compression,
    out: W,
) -> mcap::McapResult<()> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(compression))
        // Zstandard's fastest level, on this thread: level 1 made the
        // shipped study's recordings 3 % smaller than the default (3) and
        // was faster, and the crate's default of a worker per core only
        // competes with the stages running beside this one.
        .compression_level(1)
        .compression_threads(0)
        .profile("")
        .library("beam-hinf pipeline")
        .create(out)?;
    let properties: serde_json::Map<String, serde_json::Value> = rec
        .channels
        .iter()
        .map(|c| (c.name.clone(), serde_json::json!({ "type": "number" })))
        .collect();
    let names: Vec<&str> = rec.channels.iter().map(|c| c.name.as_str()).collect();
    let schema_json = serde_json::json!({
        "type": "object",
        "properties": properties,
        "required": names,
    });
    let schema = w.add_schema(&rec.name, "jsonschema", schema_json.to_string().as_bytes())?;
    let offset = rec.time_s.first().copied().unwrap_or(0.0).min(0.0);
    let units: serde_json::Map<String, serde_json::Value> = rec
        .channels
        .iter()
        .map(|c| (c.name.clone(), c.unit.clone().into()))
        .collect();
    let meta = std::collections::BTreeMap::from([
        (
            "units".to_owned(),
            serde_json::Value::Object(units).to_string(),
        ),
        ("time_offset_s".to_owned(), offset.to_string()),
    ]);
    let id = w.add_channel(schema, MCAP_TOPIC, "json", &meta)?;
    // The keys as JSON strings, quoted and escaped once.
    let keys: Vec<String> = names
        .iter()
        .map(|n| serde_json::Value::from(*n).to_string())
        .collect();
    let mut data = String::new();
    for (i, &t) in rec.time_s.iter().enumerate() {
        data.clear();
        data.push('{');
        for (k, (c, key)) in rec.channels.iter().zip(&keys).enumerate() {
            let v = c.values[i];
            if !v.is_finite() {
                return Err(mcap::McapError::Io(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("{} = {v} at sample {i} has no JSON form", c.name),
                )));
            }
            if k > 0 {
                data.push(',');
            }
            data.push_str(key);
            data.push(':');
            json_number(&mut data, v);
        }
        data.push('}');
        let ns = ((t - offset) * 1e9).round() as u64;
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: i as u32,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&header, data.as_bytes())?;
    }
    w.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_precision_never_turns_a_value_into_an_infinity() {
        let Values::F32(v) = Values::single(&[1.5e-5, -2.0, 0.0]) else {
            panic!("finite values in range are rounded");
        };
        assert_eq!(v, [1.5e-5f32, -2.0, 0.0]);
        assert_eq!(Values::single(&[1.0, 1e300]), Values::F64(vec![1.0, 1e300]));
        assert!(matches!(Values::single(&[f64::NAN]), Values::F64(_)));
    }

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
                    values: vec![0.0, 1e-3, f64::from(2e-3f32)],
                },
            ],
        };
        let bytes = encode_mcap(&rec, mcap::Compression::Zstd).unwrap();
        assert_eq!(
            encode_mcap(&rec, mcap::Compression::Zstd).unwrap(),
            bytes,
            "deterministic"
        );
        let mut seen: Vec<(u64, serde_json::Value)> = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.channel.topic, MCAP_TOPIC);
            assert_eq!(m.channel.metadata["time_offset_s"], "-0.001");
            assert_eq!(
                m.channel.metadata["units"],
                r#"{"force_N":"N","sensor_V":"V"}"#
            );
            seen.push((m.log_time, serde_json::from_slice(&m.data).unwrap()));
        }
        assert_eq!(seen.len(), 3, "one message per time step");
        assert_eq!(
            seen[0],
            (0, serde_json::json!({"force_N": 0.5, "sensor_V": 0.0}))
        );
        assert_eq!(
            seen[2],
            (
                2_000_000,
                serde_json::json!({"force_N": -3.25, "sensor_V": f64::from(2e-3f32)})
            )
        );
        // Chunks are compressed.
        assert!(bytes.windows(4).any(|w| w == b"zstd"));
        let mut bad = rec.clone();
        bad.channels[0].values[1] = f64::NAN;
        assert!(
            encode_mcap(&bad, mcap::Compression::Zstd).is_err(),
            "NaN has no JSON form"
        );
    }
}
