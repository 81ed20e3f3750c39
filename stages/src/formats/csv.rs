//! Shared guards for the text readers (hammer records, frequency responses).
//!
//! polars 0.55 panics on some malformed quoting (found by the `hammer_csv`
//! fuzz target: a quoted field left open at the end of a file, `0,0,"`, and
//! a lone quote after text in a field), so every field's quoting is checked
//! here first against RFC 4180, on one line: lab tables of numbers have no
//! use for fields that span lines or for control characters. The parse
//! itself still runs under `catch_unwind`, so that any other parser panic
//! becomes an error naming the file, never a crash.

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

/// Checks every field's quoting: a field is either free of `"` or wholly
/// quoted (`"…"`, with `""` for a quote inside) and ends on its line; and
/// no control character other than tab and carriage return appears.
/// Errors name the line.
pub fn check_fields(file: &str, bytes: &[u8]) -> Result<()> {
    let bad = |line: usize, found: &str, expected: &str| {
        Error::data(file, format!("line {line}"), found, expected)
    };
    // What the parser will hold: a value per field (a comma or a line end
    // each), charged to the file's budget before it parses.
    let fields = bytes.iter().filter(|&&b| b == b',' || b == b'\n').count() + 1;
    crate::formats::budget::Budget::for_file(file)
        .values(2 * fields, || format!("{fields} fields"))?;
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = i + 1;
        let text = raw.strip_suffix(b"\r").unwrap_or(raw);
        if let Some(&c) = text.iter().find(|&&c| c < 0x20 && c != b'\t') {
            return Err(bad(
                line,
                &format!("a control character (byte {c:#04x})"),
                "text: numbers, names, commas",
            ));
        }
        let mut k = 0;
        while k <= text.len() {
            if text.get(k) == Some(&b'"') {
                // A quoted field: up to the closing quote, which must end it.
                k += 1;
                loop {
                    match (text.get(k), text.get(k + 1)) {
                        (None, _) => {
                            return Err(bad(
                                line,
                                "a quoted field that is never closed on its line",
                                "balanced quotes within each field",
                            ));
                        }
                        (Some(b'"'), Some(b'"')) => k += 2,
                        (Some(b'"'), None | Some(b',')) => {
                            k += 1;
                            break;
                        }
                        (Some(b'"'), Some(_)) => {
                            return Err(bad(
                                line,
                                "text after a quoted field's closing quote",
                                "a comma or the line's end after a closing quote",
                            ));
                        }
                        _ => k += 1,
                    }
                }
            } else {
                let end = text[k..]
                    .iter()
                    .position(|&c| c == b',')
                    .map_or(text.len(), |p| k + p);
                if text[k..end].contains(&b'"') {
                    return Err(bad(
                        line,
                        "a quote inside an unquoted field",
                        "quotes only around a whole field",
                    ));
                }
                k = end;
            }
            // At a comma (next field) or the end.
            k += 1;
        }
    }
    Ok(())
}

/// The header's column names (the first line, split at commas, each
/// trimmed and unquoted); an empty list for an empty file.
pub fn header(text: &str) -> Vec<String> {
    let Some(line) = text.lines().next().filter(|l| !l.trim().is_empty()) else {
        return Vec::new();
    };
    line.split(',')
        .map(|c| {
            let c = c.trim();
            c.strip_prefix('"')
                .and_then(|c| c.strip_suffix('"'))
                .map_or_else(|| c.to_owned(), |c| c.replace("\"\"", "\""))
        })
        .collect()
}

/// A header as error messages show it.
pub fn listed(header: &[String]) -> String {
    if header.is_empty() {
        "no header (an empty file)".to_owned()
    } else {
        format!("columns {}", names(header))
    }
}

/// At most [`NAMED`] of `names`, comma-separated, and how many more: a
/// message about a file of 2000 channels names a few, not all.
pub fn names<S: AsRef<str>>(names: &[S]) -> String {
    let shown: Vec<&str> = names.iter().take(NAMED).map(AsRef::as_ref).collect();
    match names.len().saturating_sub(NAMED) {
        0 => shown.join(", "),
        more => format!("{} and {more} more", shown.join(", ")),
    }
}

/// How many names a message lists.
pub const NAMED: usize = 12;

/// Refuses a header without `column`; `expected` says what the reader
/// wants, for the message.
pub fn require_column(file: &str, header: &[String], column: &str, expected: String) -> Result<()> {
    if header.iter().any(|c| c == column) {
        return Ok(());
    }
    Err(Error::data(
        file,
        "header (line 1)",
        listed(header),
        expected,
    ))
}

/// Refuses a header that names a column twice.
pub fn check_unique(file: &str, header: &[String]) -> Result<()> {
    match (1..header.len()).find(|&i| header[..i].contains(&header[i])) {
        Some(i) => Err(Error::data(
            file,
            "header (line 1)",
            format!("{} with `{}` twice", listed(header), header[i]),
            "each column named once",
        )),
        None => Ok(()),
    }
}

/// Refuses a header that names a column twice or a column the reader does
/// not understand: a misspelt `phase_dge` must not leave a trace without
/// its phase. `understood` lists what the reader takes, for the message.
pub fn check_columns(file: &str, header: &[String], understood: &[&str]) -> Result<()> {
    check_unique(file, header)?;
    match header.iter().find(|c| !understood.contains(&c.as_str())) {
        Some(name) => Err(Error::data(
            file,
            "header (line 1)",
            format!(
                "{} with `{name}`, which is not one it reads",
                listed(header)
            ),
            format!("only the columns {}", understood.join(", ")),
        )),
        None => Ok(()),
    }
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
    fn malformed_quoting_is_refused_with_its_line() {
        let e = check_fields("x.csv", b"time_s,force_N\n0,0,\"")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "x.csv, line 2: found a quoted field that is never closed on its line, expected balanced quotes within each field"
        );
        assert!(check_fields("x.csv", b"\"time_s\",\"force \"\"N\"\"\"\r\n0,\"a,b\"\n").is_ok());
        assert!(check_fields("x.csv", b"a,b\n\n1,2\n").is_ok());
        // The second fuzzing find: text, then quotes, in one field.
        let e = check_fields("x.csv", b"t,f\n0,_\"\"0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2") && e.contains("quote inside an unquoted field"),
            "{e}"
        );
        let e = check_fields("x.csv", b"t,f\n\"0\"1,2\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("after a quoted field"), "{e}");
        let e = check_fields("x.csv", b"t,f\n0,\x00\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2") && e.contains("control character (byte 0x00)"),
            "{e}"
        );
        // A field may not continue on the next line.
        assert!(check_fields("x.csv", b"t\n\"a\nb\"\n").is_err());
    }

    #[test]
    fn headers_with_repeated_or_unknown_columns_are_refused() {
        let h = header("\"freq_hz\", mag_db,phase_dge\r\n1,2,3\n");
        assert_eq!(h, ["freq_hz", "mag_db", "phase_dge"]);
        let e = check_columns("r.csv", &h, &["freq_hz", "mag_db", "phase_deg"])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "r.csv, header (line 1): found columns freq_hz, mag_db, phase_dge with \
             `phase_dge`, which is not one it reads, expected only the columns freq_hz, \
             mag_db, phase_deg"
        );
        let twice = header("t,f,t\n");
        let e = check_columns("h.csv", &twice, &["t", "f"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("with `t` twice"), "{e}");
        assert!(header("").is_empty() && header("\n1,2\n").is_empty());
        let e = check_unique("e.csv", &[]).and_then(|()| check_columns("e.csv", &[], &["t"]));
        assert!(e.is_ok(), "an empty header has nothing to refuse here");
    }

    proptest::proptest! {
        #[test]
        fn a_header_is_refused_exactly_when_it_repeats_or_strays(
            names in proptest::collection::vec("[a-c_]{1,3}", 0..6),
        ) {
            let text = names.join(",") + "\n1\n";
            let header = header(&text);
            proptest::prop_assert_eq!(&header, &names);
            let repeated = (1..names.len()).any(|i| names[..i].contains(&names[i]));
            let understood = ["a", "b", "c_"];
            let stray = names.iter().any(|n| !understood.contains(&n.as_str()));
            proptest::prop_assert_eq!(
                check_columns("p.csv", &header, &understood).is_err(),
                repeated || stray
            );
        }
    }

    #[test]
    fn the_fuzzing_finds_are_refused_before_polars_sees_them() {
        let crash = include_bytes!("../../../tests/data/fuzz/hammer-csv-quote-in-field.csv");
        assert!(check_fields("crash.csv", crash).is_err());
    }
}
