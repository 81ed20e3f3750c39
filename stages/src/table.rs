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
