//! Serde support for the matrices in stage results, so the engine can cache
//! them: `Mat<f64>` as `{rows, cols, data}` (column-major), checked on the way in.

use faer::Mat;
use serde::{Deserialize, Deserializer, Serialize, Serializer, de::Error as _};

#[derive(Serialize, Deserialize)]
struct Dense {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

pub fn serialize<S: Serializer>(m: &Mat<f64>, s: S) -> Result<S::Ok, S::Error> {
    let mut data = Vec::with_capacity(m.nrows() * m.ncols());
    for j in 0..m.ncols() {
        data.extend_from_slice(m.col_as_slice(j));
    }
    Dense {
        rows: m.nrows(),
        cols: m.ncols(),
        data,
    }
    .serialize(s)
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat<f64>, D::Error> {
    let Dense { rows, cols, data } = Dense::deserialize(d)?;
    if rows.checked_mul(cols) != Some(data.len()) {
        return Err(D::Error::custom(format!(
            "a {rows}×{cols} matrix needs {} values, found {}",
            rows.saturating_mul(cols),
            data.len()
        )));
    }
    Ok(Mat::from_fn(rows, cols, |i, j| data[j * rows + i]))
}
