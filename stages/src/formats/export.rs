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
//! MATLAB, Octave and SciPy all read it; written by the one MAT-file
//! writer, [`crate::formats::mat::write`].

use crate::error::{Error, Result};
use crate::formats::mat::{MatValues, MatVariable};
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

/// The `.mat` bytes (level 5, uncompressed) of the named matrices;
/// `description` goes in the header's text. Names must be MATLAB
/// identifiers. One writer for every MAT-file: [`crate::formats::mat`]'s.
pub fn mat(description: &str, variables: &[(&str, &Mat<f64>)]) -> Result<Vec<u8>> {
    let mut vars = Vec::with_capacity(variables.len());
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
        let re = (0..m.ncols())
            .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)]))
            .collect();
        vars.push(MatVariable {
            name: (*name).to_owned(),
            class: "double".to_owned(),
            dims: vec![m.nrows(), m.ncols()],
            values: MatValues::Numeric { re, im: None },
        });
    }
    crate::formats::mat::write(description, &vars, false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::mat::{MI_DOUBLE, MI_INT8, MI_INT32, MI_MATRIX, MI_UINT32};

    /// `mxDOUBLE_CLASS` in the array flags.
    const MX_DOUBLE_CLASS: u32 = 6;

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
        // And the reader takes it back.
        let back = crate::formats::mat::read("B0.mat", &b).unwrap();
        assert_eq!(back.variables[0].dims, [2, 3]);
    }
}
