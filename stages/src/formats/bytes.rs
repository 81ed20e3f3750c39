//! A bounds-checked reader of binary files, for the formats whose byte
//! order is the file's own (TDMS, MATLAB `.mat`): every read names the byte
//! offset it failed at, and nothing is allocated from a declared size
//! before the bytes it declares are known to be there.

use crate::error::{Error, Result};

/// A position in a file's bytes and the byte order of what follows it.
#[derive(Debug, Clone)]
pub struct ByteCursor<'a> {
    file: &'a str,
    bytes: &'a [u8],
    /// Offset of `bytes[0]` in the file, for messages (a decompressed
    /// element's bytes are not the file's).
    origin: String,
    pos: usize,
    pub big_endian: bool,
}

impl<'a> ByteCursor<'a> {
    /// A cursor at the start of `bytes`, little-endian, naming `file`.
    pub fn new(file: &'a str, bytes: &'a [u8]) -> Self {
        ByteCursor {
            file,
            bytes,
            origin: String::new(),
            pos: 0,
            big_endian: false,
        }
    }

    /// A cursor over `bytes` that are not the file's own (inflated data):
    /// `origin` says where they came from in messages.
    pub fn within(file: &'a str, bytes: &'a [u8], origin: String, big_endian: bool) -> Self {
        ByteCursor {
            file,
            bytes,
            origin,
            pos: 0,
            big_endian,
        }
    }

    pub fn file(&self) -> &'a str {
        self.file
    }

    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    pub fn pos(&self) -> usize {
        self.pos
    }

    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// Moves to `pos`, which must be within the bytes.
    pub fn seek(&mut self, pos: usize) -> Result<()> {
        if pos > self.bytes.len() {
            return Err(self.short(pos - self.pos.min(pos), pos));
        }
        self.pos = pos;
        Ok(())
    }

    /// "byte 1234" (or "byte 12 of <origin>"), for errors at `pos`.
    pub fn place(&self, pos: usize) -> String {
        if self.origin.is_empty() {
            format!("byte {pos}")
        } else {
            format!("byte {pos} of {}", self.origin)
        }
    }

    /// An error at the current position.
    pub fn error(&self, found: impl Into<String>, expected: impl Into<String>) -> Error {
        Error::data(self.file, self.place(self.pos), found, expected)
    }

    fn short(&self, wanted: usize, at: usize) -> Error {
        Error::data(
            self.file,
            self.place(at),
            format!(
                "the end of the data ({} bytes left)",
                self.bytes.len().saturating_sub(at)
            ),
            format!("{wanted} more bytes (a truncated file?)"),
        )
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.short(n, self.pos));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    pub fn u16(&mut self) -> Result<u16> {
        self.array().map(u16::from_le_bytes)
    }
    pub fn u32(&mut self) -> Result<u32> {
        self.array().map(u32::from_le_bytes)
    }
    pub fn u64(&mut self) -> Result<u64> {
        self.array().map(u64::from_le_bytes)
    }
    pub fn i8(&mut self) -> Result<i8> {
        Ok(self.take(1)?[0] as i8)
    }
    pub fn i16(&mut self) -> Result<i16> {
        self.array().map(i16::from_le_bytes)
    }
    pub fn i32(&mut self) -> Result<i32> {
        self.array().map(i32::from_le_bytes)
    }
    pub fn i64(&mut self) -> Result<i64> {
        self.array().map(i64::from_le_bytes)
    }
    pub fn f32(&mut self) -> Result<f32> {
        self.array().map(f32::from_le_bytes)
    }
    pub fn f64(&mut self) -> Result<f64> {
        self.array().map(f64::from_le_bytes)
    }

    /// A length read from the file, as a count of bytes that must follow.
    pub fn length(&mut self, declared: u64, what: &str) -> Result<usize> {
        match usize::try_from(declared) {
            Ok(n) if n <= self.remaining() => Ok(n),
            _ => Err(self.error(
                format!("{what} of {declared} bytes, {} left", self.remaining()),
                format!("a {what} within the file (a truncated or damaged file?)"),
            )),
        }
    }
}

/// Text as UTF-8 when it is, else as Latin-1 (each byte its own code
/// point): instruments write their system's code page.
pub fn text(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_owned(),
        Err(_) => bytes.iter().map(|&b| char::from(b)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_in_either_byte_order_and_names_the_offset_it_ran_out_at() {
        let bytes = [1u8, 0, 0, 0, 0, 0, 0, 2];
        let mut le = ByteCursor::new("f", &bytes);
        assert_eq!(le.u32().unwrap(), 1);
        let mut be = ByteCursor::new("f", &bytes);
        be.big_endian = true;
        be.take(4).unwrap();
        assert_eq!(be.u32().unwrap(), 2);
        let e = be.u8().unwrap_err().to_string();
        assert!(e.contains("byte 8") && e.contains("1 more bytes"), "{e}");
    }

    #[test]
    fn a_declared_length_beyond_the_data_is_refused_before_any_allocation() {
        let mut c = ByteCursor::new("f", &[0u8; 16]);
        let e = c.length(u64::MAX, "string").unwrap_err().to_string();
        assert!(e.contains("string of 18446744073709551615 bytes"), "{e}");
        assert_eq!(c.length(16, "string").unwrap(), 16);
    }

    #[test]
    fn text_falls_back_to_latin1() {
        assert_eq!(text(b"m/s\xb2"), "m/s²");
        assert_eq!(text("m/s²".as_bytes()), "m/s²");
    }
}
