//! MATLAB `.mat` files, level 5 (what `save` writes with `-v6` or `-v7`,
//! the default up to R2006b and `scipy.io.savemat`'s format), read after
//! MathWorks' *MAT-File Format* document.
//!
//! A 128-byte header (text, subsystem offset, version `0x0100`, and `IM`
//! or `MI` saying the byte order) is followed by data elements: an 8-byte
//! tag (type, byte count; or the 4-byte "small element" form with the
//! data in the tag's second half) and data padded to 8 bytes. A variable
//! is an `miMATRIX` element (array flags, dimensions, name, real and
//! imaginary parts); `-v7` compresses each into an `miCOMPRESSED` element,
//! a zlib stream. MATLAB stores values in the smallest type that holds
//! them exactly (a double array of small integers as `miUINT8`); every
//! type is read as `f64`.
//!
//! Numeric, logical and character arrays are read; cell, struct, sparse
//! and object arrays are listed by name and class and not read (a hammer
//! record or an FRF is a numeric array). Version 7.3 files are HDF5 and are
//! refused with the fix (`save -v7`). Why a reader of our own: `matfile`
//! (0.5) describes itself as alpha and `matrw`'s structs and sparse arrays
//! bring more than is needed; the format is small and fully specified.
//!
//! Nothing is allocated from a declared size before its bytes are there,
//! and the inflated bytes and decoded values of all variables together
//! are charged to the file's [`Budget`]: a compression bomb (or a file of
//! many small ones) is an error, not an exhausted machine.

use crate::error::{Error, Result};
use crate::formats::budget::Budget;
use crate::formats::bytes::{ByteCursor, text};
use serde::{Deserialize, Serialize};
use std::io::Read;

/// A variable's values, column-major as MATLAB stores them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MatValues {
    Numeric { re: Vec<f64>, im: Option<Vec<f64>> },
    Text(String),
}

/// One variable of a numeric, logical or character class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatVariable {
    pub name: String,
    /// MATLAB's class name (`double`, `int16`, `logical`, `char`, …).
    pub class: String,
    pub dims: Vec<usize>,
    pub values: MatValues,
}

impl MatVariable {
    /// Rows and columns of a two-dimensional array.
    pub fn rows_cols(&self) -> Option<(usize, usize)> {
        match self.dims.as_slice() {
            [r, c] => Some((*r, *c)),
            _ => None,
        }
    }
}

/// A parsed `.mat` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatFile {
    /// The header's descriptive text (platform, date).
    pub description: String,
    pub variables: Vec<MatVariable>,
    /// Variables of classes that are not read: name and class.
    pub skipped: Vec<(String, String)>,
}

impl MatFile {
    pub fn variable(&self, name: &str) -> Option<&MatVariable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The names of every variable, read or not, for messages.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = self.variables.iter().map(|v| v.name.clone()).collect();
        names.extend(self.skipped.iter().map(|(n, c)| format!("{n} ({c})")));
        names
    }
}

const HEADER: usize = 128;
pub(crate) const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
pub(crate) const MI_INT32: u32 = 5;
pub(crate) const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
pub(crate) const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
pub(crate) const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;
const MI_UTF16: u32 = 17;
const MI_UTF32: u32 = 18;

const CLASSES: [&str; 19] = [
    "", "cell", "struct", "object", "char", "sparse", "double", "single", "int8", "uint8", "int16",
    "uint16", "int32", "uint32", "int64", "uint64", "function", "opaque", "object",
];
const CHAR_CLASS: u32 = 4;
const FLAG_COMPLEX: u32 = 0x0800;
const FLAG_LOGICAL: u32 = 0x0200;

/// Parses `bytes`, naming `file` in errors, within the process's budget.
pub fn read(file: &str, bytes: &[u8]) -> Result<MatFile> {
    read_within(file, bytes, &Budget::for_file(file))
}

/// Parses `bytes` within `budget`.
pub fn read_within(file: &str, bytes: &[u8], budget: &Budget) -> Result<MatFile> {
    let mut c = ByteCursor::new(file, bytes);
    let description = header(&mut c)?;
    let mut out = MatFile {
        description,
        variables: Vec::new(),
        skipped: Vec::new(),
    };
    while c.remaining() > 0 {
        let at = c.pos();
        let (kind, data) = element(&mut c)?;
        match kind {
            MI_MATRIX => variable(
                &mut ByteCursor::within(
                    file,
                    data,
                    format!("the variable at byte {at}"),
                    c.big_endian,
                ),
                budget,
                &mut out,
            )?,
            MI_COMPRESSED => {
                let inflated = inflate(&c, data, at, budget)?;
                let mut z = ByteCursor::within(
                    file,
                    &inflated,
                    format!("the compressed variable at byte {at}"),
                    c.big_endian,
                );
                let (kind, inner) = element(&mut z)?;
                if kind != MI_MATRIX {
                    return Err(z.error(
                        format!("an element of type {kind} inside a compressed one"),
                        "a variable (miMATRIX)",
                    ));
                }
                let origin = format!("the compressed variable at byte {at}");
                variable(
                    &mut ByteCursor::within(file, inner, origin, c.big_endian),
                    budget,
                    &mut out,
                )?;
            }
            other => {
                return Err(Error::data(
                    file,
                    c.place(at),
                    format!("a top-level element of type {other}"),
                    "a variable (miMATRIX, or miCOMPRESSED holding one)",
                ));
            }
        }
    }
    Ok(out)
}

/// The 128-byte header: its text, and the byte order it sets.
fn header(c: &mut ByteCursor) -> Result<String> {
    let head = c.bytes();
    if head.len() >= 19 && head.starts_with(b"MATLAB 7.3 MAT-file") {
        return Err(c.error(
            "a version 7.3 MAT-file (HDF5)",
            "a level 5 MAT-file: save with `save(file, ..., '-v7')` (or -v6)",
        ));
    }
    if head.len() < HEADER {
        return Err(c.error(
            format!("{} bytes", head.len()),
            "a MAT-file header of 128 bytes (a truncated file, or not a MAT-file)",
        ));
    }
    let description = text(&head[..116]).trim_end_matches(['\0', ' ']).to_owned();
    let order = &head[126..128];
    c.big_endian = match order {
        b"IM" => false,
        b"MI" => true,
        _ => {
            let hint = if head.starts_with(b"MATLAB") {
                ""
            } else {
                " (a version 4 MAT-file has no header: save with -v6 or -v7)"
            };
            return Err(Error::data(
                c.file(),
                "byte 126",
                format!("byte-order mark {:?}", text(order)),
                format!("\"IM\" or \"MI\", the mark of a level 5 MAT-file{hint}"),
            ));
        }
    };
    c.seek(124)?;
    let version = c.u16()?;
    if version != 0x0100 {
        return Err(Error::data(
            c.file(),
            "byte 124",
            format!("version {version:#06x}"),
            "0x0100, a level 5 MAT-file",
        ));
    }
    c.seek(HEADER)?;
    Ok(description)
}

/// The next data element: its type and its data (without padding).
fn element<'a>(c: &mut ByteCursor<'a>) -> Result<(u32, &'a [u8])> {
    let first = c.u32()?;
    if first >> 16 != 0 {
        // Small element: type and size in one word, data in the next four bytes.
        let (kind, n) = (first & 0xFFFF, (first >> 16) as usize);
        let word = c.take(4)?;
        if n > 4 {
            return Err(c.error(
                format!("a small data element of {n} bytes"),
                "at most 4 bytes in a small data element",
            ));
        }
        return Ok((kind, &word[..n]));
    }
    let n = c.u32()?;
    let n = c.length(n.into(), "data element")?;
    let data = c.take(n)?;
    if first != MI_COMPRESSED {
        // Every element but a compressed one is padded to 8 bytes.
        let pad = (8 - n % 8) % 8;
        c.take(pad.min(c.remaining()))?;
    }
    Ok((first, data))
}

/// A zlib stream's inflated bytes, charged to `budget`. Inflated twice:
/// once into nothing, to learn the size (stopping one byte past what the
/// budget has left), then into a buffer of exactly that size, so that
/// what is held never exceeds what was charged (a growing buffer would
/// ask for up to twice as much).
fn inflate(c: &ByteCursor, data: &[u8], at: usize, budget: &Budget) -> Result<Vec<u8>> {
    let damaged = |e: std::io::Error| {
        Error::data(
            c.file(),
            c.place(at),
            format!("a compressed variable that does not inflate ({e})"),
            "a zlib stream (a truncated or damaged file?)",
        )
    };
    let size = std::io::copy(
        &mut flate2::read::ZlibDecoder::new(data).take(budget.remaining().saturating_add(1)),
        &mut std::io::sink(),
    )
    .map_err(damaged)?;
    budget.charge(size, || {
        format!("the compressed variable at byte {at}, inflating to {size} bytes or more,")
    })?;
    let mut out = Vec::with_capacity(size as usize);
    flate2::read::ZlibDecoder::new(data)
        .take(size)
        .read_to_end(&mut out)
        .map_err(damaged)?;
    Ok(out)
}

/// An `miMATRIX` element's content, into `out`.
fn variable(c: &mut ByteCursor, budget: &Budget, out: &mut MatFile) -> Result<()> {
    let (kind, flags) = element(c)?;
    if kind != MI_UINT32 || flags.len() != 8 {
        return Err(c.error(
            format!("array flags of type {kind}, {} bytes", flags.len()),
            "array flags: two miUINT32 words",
        ));
    }
    let mut f = ByteCursor::within(c.file(), flags, String::new(), c.big_endian);
    let word = f.u32()?;
    let class_code = word & 0xFF;
    let class = CLASSES.get(class_code as usize).copied().unwrap_or("");
    let (kind, dim_bytes) = element(c)?;
    let dims: Vec<usize> = numbers(c, kind, dim_bytes, budget)?
        .into_iter()
        .map(|d| if d >= 0.0 { d as usize } else { usize::MAX })
        .collect();
    if dims.len() < 2 || dims.contains(&usize::MAX) {
        return Err(c.error(
            format!("dimensions {dims:?}"),
            "two or more dimensions, none negative",
        ));
    }
    let (_, name) = element(c)?;
    let name = text(name);
    let numeric = (6..=15).contains(&class_code);
    if !numeric && class_code != CHAR_CLASS {
        let what = if class.is_empty() {
            format!("class {class_code}")
        } else {
            class.into()
        };
        out.skipped.push((name, what));
        return Ok(());
    }
    let count = dims.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
    let (kind, real) = element(c)?;
    let re = numbers(c, kind, real, budget)?;
    if count != Some(re.len()) && !(class_code == CHAR_CLASS && kind == MI_UTF8) {
        return Err(c.error(
            format!("{} values for dimensions {dims:?}", re.len()),
            "one value per element of the array",
        ));
    }
    let values = if class_code == CHAR_CLASS {
        // Its UTF-16 units and its text, besides the codes.
        budget.values(re.len(), || format!("a character array of {}", re.len()))?;
        MatValues::Text(chars(kind, real, &re))
    } else {
        let im = if word & FLAG_COMPLEX != 0 {
            let (kind, imag) = element(c)?;
            let im = numbers(c, kind, imag, budget)?;
            if im.len() != re.len() {
                return Err(c.error(
                    format!("{} imaginary values for {} real", im.len(), re.len()),
                    "as many imaginary values as real",
                ));
            }
            Some(im)
        } else {
            None
        };
        MatValues::Numeric { re, im }
    };
    let class = if word & FLAG_LOGICAL != 0 {
        "logical"
    } else {
        class
    };
    out.variables.push(MatVariable {
        name,
        class: class.into(),
        dims,
        values,
    });
    Ok(())
}

/// A numeric element's values as `f64`, charged to `budget` before they
/// are decoded.
fn numbers(c: &ByteCursor, kind: u32, data: &[u8], budget: &Budget) -> Result<Vec<f64>> {
    let size = match kind {
        MI_INT8 | MI_UINT8 | MI_UTF8 => 1,
        MI_INT16 | MI_UINT16 | MI_UTF16 => 2,
        MI_INT32 | MI_UINT32 | MI_SINGLE | MI_UTF32 => 4,
        MI_DOUBLE | MI_INT64 | MI_UINT64 => 8,
        _ => {
            return Err(c.error(
                format!("a data element of type {kind}"),
                "a numeric element (miINT8 … miUINT64, miSINGLE, miDOUBLE)",
            ));
        }
    };
    if !data.len().is_multiple_of(size) {
        return Err(c.error(
            format!("{} bytes of a {size}-byte type", data.len()),
            "a whole number of values",
        ));
    }
    let count = data.len() / size;
    budget.values(count, || format!("{count} values {}", c.place(c.pos())))?;
    let mut v = ByteCursor::within(c.file(), data, String::new(), c.big_endian);
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(match kind {
            MI_INT8 => v.i8()?.into(),
            MI_UINT8 | MI_UTF8 => v.u8()?.into(),
            MI_INT16 => v.i16()?.into(),
            MI_UINT16 | MI_UTF16 => v.u16()?.into(),
            MI_INT32 => v.i32()?.into(),
            MI_UINT32 | MI_UTF32 => v.u32()?.into(),
            MI_SINGLE => v.f32()?.into(),
            MI_INT64 => v.i64()? as f64,
            MI_UINT64 => v.u64()? as f64,
            _ => v.f64()?,
        });
    }
    Ok(out)
}

/// A character array's text (column-major, so a single row reads in order).
fn chars(kind: u32, raw: &[u8], codes: &[f64]) -> String {
    if kind == MI_UTF8 {
        return text(raw);
    }
    let units: Vec<u16> = codes.iter().map(|&c| c as u16).collect();
    String::from_utf16_lossy(&units)
}

/// A file of double (or complex double) arrays, as `save -v7` writes them
/// (`compress`) or `-v6` (not), little-endian; `description` goes in the
/// header's text (116 bytes at most).
pub fn write(description: &str, variables: &[MatVariable], compress: bool) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(HEADER);
    let mut text = format!("MATLAB 5.0 MAT-file, {description}").into_bytes();
    text.truncate(116);
    text.resize(116, b' ');
    out.extend(text);
    out.extend([0u8; 8]);
    out.extend(0x0100u16.to_le_bytes());
    out.extend(b"IM");
    for var in variables {
        let MatValues::Numeric { re, im } = &var.values else {
            return Err(Error::data(
                "(written MAT-file)",
                format!("variable {:?}", var.name),
                "text",
                "numeric values (the writer saves doubles)",
            ));
        };
        let mut m = Vec::new();
        let flags = 6 | if im.is_some() { FLAG_COMPLEX } else { 0 };
        put(
            &mut m,
            MI_UINT32,
            &[flags.to_le_bytes(), 0u32.to_le_bytes()].concat(),
        );
        let dims: Vec<u8> = var
            .dims
            .iter()
            .flat_map(|&d| (d as i32).to_le_bytes())
            .collect();
        put(&mut m, MI_INT32, &dims);
        put(&mut m, MI_INT8, var.name.as_bytes());
        put(&mut m, MI_DOUBLE, &doubles(re));
        if let Some(im) = im {
            put(&mut m, MI_DOUBLE, &doubles(im));
        }
        let mut matrix = Vec::new();
        put(&mut matrix, MI_MATRIX, &m);
        if compress {
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            std::io::Write::write_all(&mut z, &matrix)
                .and_then(|()| z.finish())
                .map(|zipped| {
                    out.extend(MI_COMPRESSED.to_le_bytes());
                    out.extend((zipped.len() as u32).to_le_bytes());
                    out.extend(zipped);
                })
                .map_err(|e| Error::numerical("compressing a MAT-file variable", e.to_string()))?;
        } else {
            out.extend(matrix);
        }
    }
    Ok(out)
}

fn doubles(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A data element: tag, data, padding to 8 bytes.
fn put(out: &mut Vec<u8>, kind: u32, data: &[u8]) {
    out.extend(kind.to_le_bytes());
    out.extend((data.len() as u32).to_le_bytes());
    out.extend(data);
    out.resize(out.len().next_multiple_of(8), 0);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const V5: &[u8] = include_bytes!("../../../tests/data/mat/scipy_v5.mat");
    const V7: &[u8] = include_bytes!("../../../tests/data/mat/scipy_v7_compressed.mat");

    fn numeric<'a>(f: &'a MatFile, name: &str) -> (&'a [f64], Option<&'a [f64]>, &'a [usize]) {
        let v = f.variable(name).unwrap_or_else(|| panic!("no {name}"));
        match &v.values {
            MatValues::Numeric { re, im } => (re, im.as_deref(), &v.dims),
            other => panic!("{name} holds {other:?}"),
        }
    }

    #[test]
    fn scipy_files_read_as_scipy_wrote_them_compressed_or_not() {
        for (bytes, name) in [(V5, "v5"), (V7, "v7")] {
            let f = read(name, bytes).unwrap();
            assert!(f.description.starts_with("MATLAB 5.0 MAT-file"), "{name}");
            let (t, _, dims) = numeric(&f, "time_s");
            assert_eq!(dims, [6, 1]);
            assert_eq!(t[5], 5.0 / 2048.0);
            // Column-major: the second hit's column is twice the first.
            let (force, _, dims) = numeric(&f, "force_N");
            assert_eq!(dims, [6, 3]);
            assert_eq!(force[..6], [0.0, 10.5, 3.25, -0.5, 0.0, 0.125]);
            assert_eq!(force[7], 21.0);
            assert_eq!(force[13], -10.5);
            let (re, im, _) = numeric(&f, "frf");
            assert_eq!(re, [1.0, -0.5, 3e-3]);
            assert_eq!(im.unwrap(), [2.0, 0.25, -1e-4]);
            let (counts, _, _) = numeric(&f, "counts");
            assert_eq!(counts, [-3.0, 300.0, 7.0, -32768.0]);
            assert_eq!(f.variable("counts").unwrap().class, "int16");
            assert_eq!(f.variable("clipped").unwrap().class, "logical");
            assert_eq!(
                f.variable("point").unwrap().values,
                MatValues::Text("p3 °".into())
            );
            assert_eq!(
                f.skipped,
                [
                    ("settings".into(), "struct".into()),
                    ("notes".into(), "cell".into())
                ]
            );
        }
    }

    /// A big-endian file, with a double array MATLAB's way: stored in the
    /// smallest type holding it (miUINT8) and its name in a small element.
    fn big_endian_file() -> Vec<u8> {
        let mut out = b"MATLAB 5.0 MAT-file, Platform: SOL2".to_vec();
        out.resize(124, b' ');
        out.extend(0x0100u16.to_be_bytes());
        out.extend(b"MI");
        let mut m = Vec::new();
        let be = |v: u32| v.to_be_bytes();
        m.extend([be(MI_UINT32), be(8), be(6), be(0)].concat());
        m.extend([be(MI_INT32), be(8), be(1), be(3)].concat());
        m.extend(((1u32 << 16) | MI_INT8).to_be_bytes()); // small: 1 byte
        m.extend([b'x', 0, 0, 0]);
        m.extend([be(MI_UINT8), be(3)].concat());
        m.extend([7, 255, 0, 0, 0, 0, 0, 0]);
        out.extend([be(MI_MATRIX), be(m.len() as u32)].concat());
        out.extend(m);
        out
    }

    #[test]
    fn big_endian_files_and_matlabs_compact_storage_read_as_doubles() {
        let f = read("be.mat", &big_endian_file()).unwrap();
        let (x, _, dims) = numeric(&f, "x");
        assert_eq!((x, dims), (&[7.0, 255.0, 0.0][..], &[1usize, 3][..]));
    }

    #[test]
    fn written_files_read_back_bit_for_bit_compressed_or_not() {
        let vars = vec![
            MatVariable {
                name: "force_N".into(),
                class: "double".into(),
                dims: vec![2, 2],
                values: MatValues::Numeric {
                    re: vec![1.0, -0.0, f64::MIN_POSITIVE, 1e300],
                    im: None,
                },
            },
            MatVariable {
                name: "frf".into(),
                class: "double".into(),
                dims: vec![1, 1],
                values: MatValues::Numeric {
                    re: vec![0.5],
                    im: Some(vec![-2.0]),
                },
            },
        ];
        for compress in [false, true] {
            let f = read(
                "w.mat",
                &write("written by a test", &vars, compress).unwrap(),
            )
            .unwrap();
            assert_eq!(f.variables, vars, "compressed {compress}");
        }
    }

    #[test]
    fn files_of_other_versions_are_refused_with_the_fix() {
        let mut v73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00".to_vec();
        v73.resize(512, 0);
        let e = read("v73.mat", &v73).unwrap_err().to_string();
        assert!(e.contains("HDF5") && e.contains("-v7"), "{e}");
        let v4 = [0u8; 200];
        let e = read("v4.mat", &v4).unwrap_err().to_string();
        assert!(e.contains("version 4"), "{e}");
        let e = read("cut.mat", &V5[..100]).unwrap_err().to_string();
        assert!(e.contains("128 bytes"), "{e}");
    }

    #[test]
    fn a_truncated_variable_is_refused_with_its_offset() {
        let e = read("cut.mat", &V5[..V5.len() - 20])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cut.mat, byte") && e.contains("truncated"),
            "{e}"
        );
        let e = read("cut.mat", &V7[..V7.len() - 20])
            .unwrap_err()
            .to_string();
        assert!(e.contains("cut.mat, byte"), "{e}");
    }

    #[test]
    fn a_compression_bomb_stops_at_the_budget() {
        // A megabyte of zeros from about a kilobyte: refused under a
        // smaller budget, while inflating (never held whole).
        let zeros = vec![0u8; 1 << 20];
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        std::io::Write::write_all(&mut z, &zeros).unwrap();
        let zipped = z.finish().unwrap();
        assert!(zipped.len() < 2000);
        let c = ByteCursor::new("bomb.mat", &[]);
        let small = Budget::with_limit("bomb.mat", 1 << 16);
        let e = inflate(&c, &zipped, 128, &small).unwrap_err().to_string();
        assert!(
            e.contains("bomb.mat, the file") && e.contains("compressed variable at byte 128"),
            "{e}"
        );
        let enough = Budget::with_limit("bomb.mat", 1 << 20);
        assert_eq!(
            inflate(&c, &zipped, 128, &enough).map(|v| v.len()),
            Ok(1 << 20)
        );
        assert_eq!(enough.remaining(), 0);
    }

    /// `k` compressed variables of `n` zeros each, as `save -v7` writes them.
    fn many_bombs(k: usize, n: usize) -> Vec<u8> {
        let vars: Vec<MatVariable> = (0..k)
            .map(|i| MatVariable {
                name: format!("x{i}"),
                class: "double".into(),
                dims: vec![n, 1],
                values: MatValues::Numeric {
                    re: vec![0.0; n],
                    im: None,
                },
            })
            .collect();
        write("bombs", &vars, true).unwrap()
    }

    #[test]
    fn variables_each_under_the_budget_are_refused_together() {
        // Each variable alone fits; the file does not (the 261 KB file of
        // the issue inflated to 2.4 GB this way).
        let bytes = many_bombs(8, 1 << 15);
        let budget = Budget::with_limit("bombs.mat", 1 << 20);
        let e = read_within("bombs.mat", &bytes, &budget)
            .unwrap_err()
            .to_string();
        assert!(e.contains("input budget per file"), "{e}");
        let one = Budget::with_limit("bombs.mat", 1 << 20);
        assert!(read_within("bombs.mat", &many_bombs(1, 1 << 15), &one).is_ok());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// A file of `n` bytes never makes the reader hold more than its
        /// budget, whatever it inflates to (a slack of 32 bytes per byte
        /// read and 1 MiB for the reader's own bookkeeping).
        #[test]
        fn a_file_never_holds_more_than_its_budget(
            k in 1usize..12,
            n in 1usize..200_000,
            limit in (1u64 << 18)..(4 << 20),
        ) {
            let bytes = many_bombs(k, n);
            let budget = Budget::with_limit("b.mat", limit);
            let (read, held) = crate::testing::allocation::read_within_budget(bytes.len(), limit, || {
                read_within("b.mat", &bytes, &budget)
            });
            prop_assert!(held.is_ok(), "{:?}", held);
            // Each variable inflates to 8n bytes and its headers (under
            // 100), and decodes to 8n more.
            let (least, most) = ((k * 16 * n) as u64, (k * (16 * n + 200)) as u64);
            if least > limit {
                prop_assert!(read.is_err());
            }
            if most <= limit {
                prop_assert!(read.is_ok(), "{:?}", read.err());
            }
        }
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_after_a_header_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
            let mut b = V5[..128].to_vec();
            b.extend(bytes);
            let _ = read("fuzz.mat", &b);
        }

        #[test]
        fn corrupted_real_files_never_panic(at in 0usize..849, value in any::<u8>(), cut in 0usize..1376) {
            for file in [V5, V7] {
                let mut b = file.to_vec();
                let at = at % b.len();
                b[at] = value;
                b.truncate(cut.max(at + 1));
                let _ = read("x.mat", &b);
            }
        }
    }
}
