//! Serde support for the matrices in stage results, so the engine can cache
//! them: `Mat<f64>` as `{rows, cols, data}` (column-major), checked on the
//! way in.
//!
//! In a text format (the engine's JSON) `data` is the values' little-endian
//! IEEE-754 bytes in base64: exact, a third of the bytes of decimal text
//! and no number parsing, which matters for a fine mesh's mode shapes
//! (6000 × 3000 values, 0.8 GB of decimal JSON in earlier versions). The
//! text is written straight into the output and decoded straight into the
//! matrix. An array of numbers (what earlier versions wrote) is read too;
//! binary formats get the array.

use super::base64;
use faer::Mat;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeStruct, Serializer};
use std::fmt;

/// The values, column by column, as base64 text written on demand.
struct Bytes<'a>(&'a Mat<f64>);

impl fmt::Display for Bytes<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Three values (24 bytes) encode to 32 characters with no padding,
        // so encoding column pieces of whole triples joins up exactly.
        let mut pending: Vec<u8> = Vec::with_capacity(3 * 1024 * 8);
        for j in 0..self.0.ncols() {
            for &v in self.0.col_as_slice(j) {
                pending.extend_from_slice(&v.to_le_bytes());
                if pending.len() == pending.capacity() {
                    base64::encode_to(&pending, f)?;
                    pending.clear();
                }
            }
        }
        base64::encode_to(&pending, f)
    }
}

/// The values in order, column-major, for binary formats.
struct Values<'a>(&'a Mat<f64>);

impl serde::Serialize for Values<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let m = self.0;
        s.collect_seq((0..m.ncols()).flat_map(|j| m.col_as_slice(j).iter()))
    }
}

struct Text<'a>(&'a Mat<f64>);

impl serde::Serialize for Text<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&Bytes(self.0))
    }
}

pub fn serialize<S: Serializer>(m: &Mat<f64>, s: S) -> Result<S::Ok, S::Error> {
    let readable = s.is_human_readable();
    let mut out = s.serialize_struct("Dense", 3)?;
    out.serialize_field("rows", &m.nrows())?;
    out.serialize_field("cols", &m.ncols())?;
    if readable {
        out.serialize_field("data", &Text(m))?;
    } else {
        out.serialize_field("data", &Values(m))?;
    }
    out.end()
}

/// The `data` field, decoded into a matrix of the size `rows` and `cols`
/// gave (which come first, as [`serialize`] writes them).
struct Data {
    rows: usize,
    cols: usize,
}

impl Data {
    fn wrong_count<E: de::Error>(&self, found: usize) -> E {
        E::custom(format!(
            "a {}×{} matrix needs {} values, found {found}",
            self.rows,
            self.cols,
            self.rows.saturating_mul(self.cols)
        ))
    }

    fn decode<E: de::Error>(&self, text: &[u8]) -> Result<Mat<f64>, E> {
        let len = base64::decoded_len(text).map_err(E::custom)?;
        let count = self.rows.checked_mul(self.cols);
        if len % 8 != 0 || count.and_then(|c| c.checked_mul(8)) != Some(len) {
            return Err(self.wrong_count(len / 8));
        }
        let mut m = Mat::<f64>::zeros(self.rows, self.cols);
        let (mut word, mut filled, mut at) = ([0u8; 8], 0, 0usize);
        base64::decode_into(text, |b| {
            word[filled] = b;
            filled += 1;
            if filled == 8 {
                m[(at % self.rows, at / self.rows)] = f64::from_le_bytes(word);
                (filled, at) = (0, at + 1);
            }
        })
        .map_err(E::custom)?;
        Ok(m)
    }
}

impl<'de> de::DeserializeSeed<'de> for &Data {
    type Value = Mat<f64>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Mat<f64>, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for &Data {
    type Value = Mat<f64>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a matrix's values, as base64 text or an array of numbers")
    }

    fn visit_str<E: de::Error>(self, text: &str) -> Result<Mat<f64>, E> {
        self.decode(text.as_bytes())
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Mat<f64>, A::Error> {
        let count = self.rows.checked_mul(self.cols);
        // Sized by the values found, never by the declared size alone.
        let mut data: Vec<f64> = Vec::new();
        while let Some(v) = seq.next_element::<f64>()? {
            if Some(data.len()) == count {
                return Err(self.wrong_count(data.len() + 1));
            }
            data.push(v);
        }
        if Some(data.len()) != count {
            return Err(self.wrong_count(data.len()));
        }
        let rows = self.rows;
        Ok(Mat::from_fn(rows, self.cols, |i, j| data[j * rows + i]))
    }
}

struct Dense;

impl<'de> Visitor<'de> for Dense {
    type Value = Mat<f64>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a matrix {rows, cols, data}")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Mat<f64>, A::Error> {
        let (mut rows, mut cols, mut data) = (None, None, None);
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "rows" => rows = Some(map.next_value::<usize>()?),
                "cols" => cols = Some(map.next_value::<usize>()?),
                "data" => {
                    let (Some(rows), Some(cols)) = (rows, cols) else {
                        return Err(de::Error::custom(
                            "a matrix's data before its rows and cols",
                        ));
                    };
                    data = Some(map.next_value_seed(&Data { rows, cols })?);
                }
                other => return Err(de::Error::unknown_field(other, &["rows", "cols", "data"])),
            }
        }
        data.ok_or_else(|| de::Error::missing_field("data"))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Mat<f64>, A::Error> {
        let missing = |k| de::Error::invalid_length(k, &"rows, cols and data");
        let rows: usize = seq.next_element()?.ok_or_else(|| missing(0))?;
        let cols: usize = seq.next_element()?.ok_or_else(|| missing(1))?;
        seq.next_element_seed(&Data { rows, cols })?
            .ok_or_else(|| missing(2))
    }
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat<f64>, D::Error> {
    d.deserialize_struct("Dense", &["rows", "cols", "data"], Dense)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq)]
    struct Holder {
        #[serde(with = "super")]
        m: Mat<f64>,
    }

    fn matrix(rows: usize, cols: usize, seed: u64) -> Mat<f64> {
        let mut next = crate::testing::uniform(seed);
        Mat::from_fn(rows, cols, |_, _| (next() - 0.5) * 1e3)
    }

    #[test]
    fn matrices_round_trip_exactly_as_base64_text() {
        for (rows, cols) in [(0, 0), (1, 1), (3, 2), (2, 3), (1000, 5), (7, 1030)] {
            let mut m = matrix(rows, cols, 3);
            if rows * cols > 2 {
                m[(0, 0)] = -0.0;
                m[(1 % rows, 0)] = f64::MIN_POSITIVE / 8.0;
            }
            let text = serde_json::to_string(&Holder { m: m.clone() }).unwrap();
            assert!(text.contains(r#""data":""#), "{text}");
            let back: Holder = serde_json::from_str(&text).unwrap();
            let bits = |m: &Mat<f64>| {
                (0..m.ncols())
                    .flat_map(|j| {
                        m.col_as_slice(j)
                            .iter()
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    })
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&back.m), bits(&m), "{rows}×{cols}");
        }
    }

    #[test]
    fn the_array_form_of_earlier_versions_is_still_read() {
        let text = r#"{"m":{"rows":2,"cols":2,"data":[1.0,2.0,3.0,4.5]}}"#;
        let back: Holder = serde_json::from_str(text).unwrap();
        assert_eq!(back.m[(1, 1)], 4.5);
        assert_eq!(back.m[(0, 1)], 3.0);
    }

    #[test]
    fn bad_matrices_are_refused_with_what_was_found() {
        let err = |t: &str| serde_json::from_str::<Holder>(t).unwrap_err().to_string();
        let short = serde_json::to_string(&Holder { m: matrix(2, 2, 1) })
            .unwrap()
            .replace(r#""rows":2"#, r#""rows":3"#);
        assert!(
            err(&short).contains("a 3×2 matrix needs 6 values, found 4"),
            "{}",
            err(&short)
        );
        let huge = r#"{"m":{"rows":4294967296,"cols":4294967296,"data":"AAAAAAAAAAA="}}"#;
        assert!(err(huge).contains("found 1"), "{}", err(huge));
        let array = r#"{"m":{"rows":1,"cols":2,"data":[1.0,2.0,3.0]}}"#;
        assert!(
            err(array).contains("needs 2 values, found 3"),
            "{}",
            err(array)
        );
        assert!(err(r#"{"m":{"rows":1,"cols":1,"data":"AAA*AAAAAAA="}}"#).contains("not base64"));
        assert!(err(r#"{"m":{"data":"","rows":0,"cols":0}}"#).contains("before its rows"));
    }

    proptest! {
        #[test]
        fn any_matrix_round_trips(rows in 0usize..12, cols in 0usize..12, seed in any::<u64>()) {
            let m = matrix(rows, cols, seed);
            let back: Holder = serde_json::from_slice(&serde_json::to_vec(&Holder { m: m.clone() }).unwrap()).unwrap();
            prop_assert_eq!(back.m, m);
        }
    }
}
