//! Matrices for other tools: NumPy `.npy` and MATLAB level-5 `.mat` bytes, and rows for JSON.
//!
//! `.npy` follows NumPy's format description (version 1.0): the magic
//! `\x93NUMPY`, the version, a little-endian `u16` header length, a Python
//! dict literal `{'descr': '<f8', 'fortran_order': False, 'shape': (r, c), }`
//! padded with spaces and a newline so the data starts on a 64-byte
//! boundary, then the values row by row.
//!
//! `.mat` follows MathWorks' *MAT-File Format* (level 5): a 128-byte header
//! (116 bytes of text, 8 bytes of subsystem offset, version `0x0100`, the
//! endian mark `IM`), then one `miMATRIX` element per variable holding its
//! array flags (`mxDOUBLE_CLASS`), dimensions, name and real part, each
//! sub-element padded to 8 bytes; values column by column. Uncompressed, so
//! MATLAB, Octave and SciPy all read it.

use crate::error::{Error, Result};
use faer::Mat;

/// A matrix as rows, `[[g11, g12], [g21, g22]]`, for JSON summaries.
pub fn rows(m: &Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// The `.npy` bytes of `m`.
pub fn npy(m: &Mat<f64>) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, {}), }}",
        m.nrows(),
        m.ncols()
    );
    // magic (6) + version (2) + length (2) + header + '\n' ≡ 0 mod 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + 8 * m.nrows() * m.ncols());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out.extend_from_slice(&m[(i, j)].to_le_bytes());
        }
    }
    out
}

const MI_INT8: u32 = 1;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_DOUBLE: u32 = 9;
const MI_MATRIX: u32 = 14;
const MX_DOUBLE_CLASS: u32 = 6;

fn element(out: &mut Vec<u8>, kind: u32, data: &[u8]) {
    out.extend_from_slice(&kind.to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len().next_multiple_of(8), 0);
}

/// The `.mat` bytes of the named matrices; `description` goes in the
/// header's text. Names must be MATLAB identifiers.
pub fn mat(description: &str, variables: &[(&str, &Mat<f64>)]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut text = format!("MATLAB 5.0 MAT-file, {description}");
    text.truncate(116);
    let mut head = text.into_bytes();
    head.resize(116, b' ');
    out.extend_from_slice(&head);
    out.extend_from_slice(&[0; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for (name, m) in variables {
        let valid = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && name.len() <= 63;
        if !valid {
            return Err(Error::numerical(
                "MAT-file export",
                format!("{name:?} is not a MATLAB variable name"),
            ));
        }
        let mut body = Vec::new();
        let mut flags = MX_DOUBLE_CLASS.to_le_bytes().to_vec();
        flags.extend_from_slice(&[0; 4]);
        element(&mut body, MI_UINT32, &flags);
        let mut dims = (m.nrows() as i32).to_le_bytes().to_vec();
        dims.extend_from_slice(&(m.ncols() as i32).to_le_bytes());
        element(&mut body, MI_INT32, &dims);
        element(&mut body, MI_INT8, name.as_bytes());
        let mut values = Vec::with_capacity(8 * m.nrows() * m.ncols());
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                values.extend_from_slice(&m[(i, j)].to_le_bytes());
            }
        }
        element(&mut body, MI_DOUBLE, &values);
        element(&mut out, MI_MATRIX, &body);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Mat<f64> {
        Mat::from_fn(2, 3, |i, j| (10 * i + j) as f64 + 0.5)
    }

    fn u32_at(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
    }

    fn f64_at(b: &[u8], at: usize) -> f64 {
        f64::from_le_bytes(b[at..at + 8].try_into().unwrap())
    }

    #[test]
    fn npy_header_and_row_major_values() {
        let b = npy(&sample());
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + len) % 64, 0, "data starts on a 64-byte boundary");
        let header = std::str::from_utf8(&b[10..10 + len]).unwrap();
        assert!(header.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }"));
        assert!(header.ends_with('\n'));
        let data = &b[10 + len..];
        assert_eq!(data.len(), 6 * 8);
        // Row-major: (0,0) (0,1) (0,2) (1,0) …
        let values: Vec<f64> = (0..6).map(|k| f64_at(data, 8 * k)).collect();
        assert_eq!(values, [0.5, 1.5, 2.5, 10.5, 11.5, 12.5]);
    }

    #[test]
    fn mat_layout_follows_the_level_5_format() {
        let m = sample();
        let b = mat("test", &[("B0", &m)]).unwrap();
        assert!(b.starts_with(b"MATLAB 5.0 MAT-file, test"));
        assert_eq!(&b[124..128], &[0x00, 0x01, b'I', b'M']);
        assert_eq!(u32_at(&b, 128), MI_MATRIX);
        let size = u32_at(&b, 132) as usize;
        assert_eq!(b.len(), 136 + size);
        let e = 136;
        // Flags, dimensions, name, values: each tag, then data padded to 8.
        assert_eq!(
            (u32_at(&b, e), u32_at(&b, e + 4), u32_at(&b, e + 8)),
            (MI_UINT32, 8, MX_DOUBLE_CLASS)
        );
        assert_eq!((u32_at(&b, e + 16), u32_at(&b, e + 20)), (MI_INT32, 8));
        assert_eq!((u32_at(&b, e + 24), u32_at(&b, e + 28)), (2, 3));
        assert_eq!((u32_at(&b, e + 32), u32_at(&b, e + 36)), (MI_INT8, 2));
        assert_eq!(&b[e + 40..e + 42], b"B0");
        assert_eq!((u32_at(&b, e + 48), u32_at(&b, e + 52)), (MI_DOUBLE, 48));
        // Column-major: (0,0) (1,0) (0,1) …
        let values: Vec<f64> = (0..6).map(|k| f64_at(&b, e + 56 + 8 * k)).collect();
        assert_eq!(values, [0.5, 10.5, 1.5, 11.5, 2.5, 12.5]);
        assert_eq!(size, 56 + 48);
        assert!(mat("x", &[("1bad", &m)]).is_err());
    }
}
