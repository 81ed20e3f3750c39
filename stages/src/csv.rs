//! Shared guards for the text readers (hammer records, frequency responses).
//!
//! polars 0.55 panics on a quoted field left open at the end of a file
//! (found by the `hammer_csv` fuzz target: `0,0,"`), so quotes are checked
//! here first, and the parse itself runs under `catch_unwind` so that any
//! other parser panic becomes an error naming the file, never a crash.

use crate::error::{Error, Result};
use polars::prelude::{DataFrame, PolarsResult};

/// The file's bytes as text, or an error naming the first byte that is not
/// UTF-8.
pub fn as_text<'a>(file: &str, bytes: &'a [u8]) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| {
        Error::data(
            file,
            format!("byte {}", e.valid_up_to()),
            "bytes that are not UTF-8 text",
            "a text file",
        )
    })
}

/// Refuses a line with an odd number of `"`: an unterminated quoted field.
pub fn check_quotes(file: &str, bytes: &[u8]) -> Result<()> {
    let mut line = 1;
    let mut open = false;
    for &b in bytes {
        match b {
            b'"' => open = !open,
            b'\n' if !open => line += 1,
            b'\n' => {}
            _ => {}
        }
    }
    if open {
        return Err(Error::data(
            file,
            format!("line {line}"),
            "a quoted field that is never closed",
            "balanced quotes",
        ));
    }
    Ok(())
}

/// Runs a polars parse, turning a panic inside it into an error.
pub fn parse_guarded(
    file: &str,
    parse: impl FnOnce() -> PolarsResult<DataFrame>,
) -> Result<PolarsResult<DataFrame>> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(parse)).map_err(|_| {
        Error::data(
            file,
            "the CSV",
            "content the CSV parser could not handle",
            "a plain CSV table",
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_quotes_are_refused_with_their_line() {
        let e = check_quotes("x.csv", b"time_s,force_N\n0,0,\"")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "x.csv, line 2: found a quoted field that is never closed, expected balanced quotes"
        );
        assert!(check_quotes("x.csv", b"\"time_s\",\"force_N\"\n0,\"a,\nb\"\n").is_ok());
    }
}
