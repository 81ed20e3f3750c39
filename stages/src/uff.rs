//! Reader for Universal File Format datasets 58 (ASCII) and 58b (binary):
//! function records such as frequency responses and time histories.
//!
//! Layout from the I-DEAS Universal File Format dataset descriptions, as
//! summarised in the project's formats reference. A file is a sequence of
//! datasets, each between two lines reading `-1`; datasets other than 58
//! are skipped. Headers are read as UTF-8 where valid and Latin-1 otherwise
//! (some instruments write `²` and `µ` as single bytes), data as whitespace-separated numbers (tolerating short
//! last lines) or, for 58b, as raw IEEE values of the stated byte order.
//! Every problem is an error naming the file, the line and what was expected.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// One axis of a function: lines 8–11 of the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisInfo {
    /// Specific data type: 17 time, 18 frequency, 8 displacement, 11
    /// velocity, 12 acceleration, 13 excitation force, …
    pub data_type: i32,
    pub label: String,
    pub units: String,
}

/// A dataset 58 function.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Function {
    /// The five ID lines.
    pub ids: Vec<String>,
    /// 0 general, 1 time response, 2 auto spectrum, 3 cross spectrum,
    /// 4 frequency response function, 5 transmissibility, 6 coherence, 9 PSD, …
    pub function_type: i32,
    /// Response entity, node and direction; reference likewise.
    pub response: (String, i32, i32),
    pub reference: (String, i32, i32),
    /// 2 real single, 4 real double, 5 complex single, 6 complex double.
    pub ordinate_type: i32,
    /// Whether the abscissa is evenly spaced (else stored with the data).
    pub even: bool,
    pub abscissa: AxisInfo,
    pub numerator: AxisInfo,
    pub denominator: AxisInfo,
    pub x: Vec<f64>,
    pub re: Vec<f64>,
    pub im: Option<Vec<f64>>,
    /// Whether it came from a binary (58b) dataset.
    pub binary: bool,
    /// 1-based line of the file where the dataset starts.
    pub line: usize,
}

/// Splits `data` into lines, keeping each line's byte range (without the
/// line break and a trailing carriage return).
struct Lines<'a> {
    data: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    fn next_line(&mut self) -> Option<(usize, &'a [u8])> {
        if self.pos >= self.data.len() {
            return None;
        }
        let rest = &self.data[self.pos..];
        let end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        let mut line = &rest[..end];
        if line.last() == Some(&b'\r') {
            line = &line[..line.len() - 1];
        }
        self.pos += (end + 1).min(rest.len());
        self.line += 1;
        Some((self.line, line))
    }
}

/// Header text: UTF-8 where it is valid (catman writes `m/s²` so), else
/// Latin-1, one character a byte (other writers put `²` in one byte).
fn header_text(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_owned(),
        Err(_) => bytes.iter().map(|&b| b as char).collect(),
    }
}

fn is_delimiter(line: &[u8]) -> bool {
    header_text(line).trim() == "-1"
}

/// Largest point count accepted from a header (a corrupt count must not
/// allocate gigabytes).
const MAX_POINTS: usize = 1 << 24;

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, line: usize, found: impl Into<String>, expected: impl Into<String>) -> Error {
        Error::data(self.file, format!("line {line}"), found, expected)
    }

    fn ints<const N: usize>(&self, line: usize, text: &str, what: &str) -> Result<[i64; N]> {
        let mut out = [0i64; N];
        let mut tokens = text.split_whitespace();
        for (i, o) in out.iter_mut().enumerate() {
            let t = tokens.next().ok_or_else(|| {
                self.err(line, format!("{i} fields"), format!("{N} {what} fields"))
            })?;
            *o = t
                .parse()
                .map_err(|_| self.err(line, format!("{t:?}"), format!("an integer ({what})")))?;
        }
        Ok(out)
    }

    fn number(&self, line: usize, t: &str) -> Result<f64> {
        // Some writers use Fortran's D exponent.
        let v: f64 = t
            .replace(['D', 'd'], "E")
            .parse()
            .map_err(|_| self.err(line, format!("{t:?}"), "a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(line, t.to_owned(), "a finite number"))
        }
    }

    fn axis(&self, line: usize, raw: &[u8]) -> Result<AxisInfo> {
        let text = header_text(raw);
        let [data_type] = self.ints::<1>(line, &text, "specific data type")?;
        let field = |a: usize, b: usize| {
            text.get(a..b.min(text.len()))
                .unwrap_or("")
                .trim()
                .to_owned()
        };
        Ok(AxisInfo {
            data_type: data_type as i32,
            label: field(26, 46),
            units: field(47, 67),
        })
    }
}

fn header_line<'a>(
    ctx: &Ctx,
    lines: &mut Lines<'a>,
    start: usize,
    what: &str,
) -> Result<(usize, &'a [u8])> {
    match lines.next_line() {
        Some((n, l)) if is_delimiter(l) => {
            Err(ctx.err(n, "the end of the dataset", format!("header line: {what}")))
        }
        Some(x) => Ok(x),
        None => Err(ctx.err(
            start,
            "the end of the file",
            format!("the dataset's header line: {what}"),
        )),
    }
}

/// Reads every dataset 58/58b function in a UFF file.
pub fn read(file: &str, data: &[u8]) -> Result<Vec<Function>> {
    let ctx = Ctx { file };
    let mut lines = Lines {
        data,
        pos: 0,
        line: 0,
    };
    let mut out = Vec::new();
    let mut saw_dataset = false;
    while let Some((n, l)) = lines.next_line() {
        if !is_delimiter(l) {
            if header_text(l).trim().is_empty() {
                continue;
            }
            return Err(ctx.err(
                n,
                format!("{:?}", header_text(l).trim()),
                "`-1`, the start of a dataset",
            ));
        }
        let Some((start, kind_line)) = lines.next_line() else {
            break;
        };
        saw_dataset = true;
        let kind = header_text(kind_line);
        let mut tokens = kind.split_whitespace();
        let number = tokens.next().unwrap_or("");
        match number {
            "58" | "58b" => out.push(function(
                &ctx,
                &mut lines,
                start,
                number == "58b",
                tokens.collect(),
            )?),
            _ => loop {
                match lines.next_line() {
                    Some((_, l)) if is_delimiter(l) => break,
                    Some(_) => {}
                    None => {
                        return Err(ctx.err(
                            start,
                            format!("dataset {number} without its closing `-1`"),
                            "`-1`",
                        ));
                    }
                }
            },
        }
    }
    if !saw_dataset {
        return Err(Error::data(
            file,
            "line 1",
            "no dataset",
            "a UFF file: datasets between lines `-1`",
        ));
    }
    Ok(out)
}

fn function(
    ctx: &Ctx,
    lines: &mut Lines,
    start: usize,
    binary: bool,
    kind: Vec<&str>,
) -> Result<Function> {
    let mut ids = Vec::new();
    for i in 0..5 {
        let (_, l) = header_line(ctx, lines, start, &format!("ID line {}", i + 1))?;
        ids.push(header_text(l).trim().to_owned());
    }
    let (n6, l6) = header_line(ctx, lines, start, "function identification")?;
    let t6 = header_text(l6);
    let [function_type] = ctx.ints::<1>(n6, &t6, "function type")?;
    // I5,I10,I5,I10,1X,A10,I10,I4,1X,A10,I10,I4
    let field = |a: usize, b: usize| t6.get(a..b.min(t6.len())).unwrap_or("").trim().to_owned();
    let int = |a: usize, b: usize| field(a, b).parse::<i32>().unwrap_or(0);
    let response = (field(31, 41), int(41, 51), int(51, 55));
    let reference = (field(56, 66), int(66, 76), int(76, 80));
    let (n7, l7) = header_line(ctx, lines, start, "data characteristics")?;
    let t7 = header_text(l7);
    let [ordinate_type, points, spacing] =
        ctx.ints::<3>(n7, &t7, "ordinate type, points, spacing")?;
    let floats: Vec<&str> = t7.split_whitespace().skip(3).collect();
    if floats.len() < 2 {
        return Err(ctx.err(
            n7,
            t7.trim().to_owned(),
            "abscissa minimum and increment after the three integers",
        ));
    }
    let (x_min, dx) = (ctx.number(n7, floats[0])?, ctx.number(n7, floats[1])?);
    let complex = match ordinate_type {
        2 | 4 => false,
        5 | 6 => true,
        t => {
            return Err(ctx.err(
                n7,
                format!("ordinate data type {t}"),
                "2, 4 (real) or 5, 6 (complex)",
            ));
        }
    };
    let double = matches!(ordinate_type, 4 | 6);
    let even = match spacing {
        1 => true,
        0 => false,
        s => {
            return Err(ctx.err(
                n7,
                format!("abscissa spacing {s}"),
                "1 (even) or 0 (uneven)",
            ));
        }
    };
    let points = usize::try_from(points)
        .ok()
        .filter(|&p| (1..=MAX_POINTS).contains(&p))
        .ok_or_else(|| {
            ctx.err(
                n7,
                format!("{points} points"),
                format!("1 to {MAX_POINTS} points"),
            )
        })?;
    let mut axes = Vec::new();
    for what in [
        "abscissa",
        "ordinate numerator",
        "ordinate denominator",
        "z axis",
    ] {
        let (n, l) = header_line(ctx, lines, start, &format!("{what} characteristics"))?;
        axes.push(ctx.axis(n, l)?);
    }
    let per_point = usize::from(complex) + 1 + usize::from(!even);
    let count = points * per_point;
    let values: Vec<f64> = if binary {
        // `58b byteorder fpformat nlines nbytes 0 0 0 0`
        let header = |i: usize| kind.get(i).and_then(|t| t.parse::<i64>().ok());
        let (order, format, nbytes) = (header(0), header(1), header(3));
        let little = match order {
            Some(1) => true,
            Some(2) => false,
            o => {
                return Err(ctx.err(
                    start,
                    format!("byte order {o:?}"),
                    "1 (little-endian) or 2 (big-endian)",
                ));
            }
        };
        if format != Some(2) {
            return Err(ctx.err(
                start,
                format!("floating-point format {format:?}"),
                "2 (IEEE 754)",
            ));
        }
        let width = if double { 8 } else { 4 };
        let nbytes = nbytes.and_then(|b| usize::try_from(b).ok()).unwrap_or(0);
        if nbytes != count * width {
            return Err(ctx.err(
                start,
                format!("{nbytes} data bytes"),
                format!("{} for {points} points", count * width),
            ));
        }
        let end = lines
            .pos
            .checked_add(nbytes)
            .filter(|&e| e <= lines.data.len());
        let Some(end) = end else {
            return Err(ctx.err(
                start,
                format!("{} bytes left in the file", lines.data.len() - lines.pos),
                format!("{nbytes} bytes of binary data"),
            ));
        };
        let raw = &lines.data[lines.pos..end];
        lines.pos = end;
        raw.chunks_exact(width)
            .map(|c| {
                let v = match (width, little) {
                    (8, true) => f64::from_le_bytes(c.try_into().expect("8 bytes")),
                    (8, false) => f64::from_be_bytes(c.try_into().expect("8 bytes")),
                    (_, true) => f64::from(f32::from_le_bytes(c.try_into().expect("4 bytes"))),
                    (_, false) => f64::from(f32::from_be_bytes(c.try_into().expect("4 bytes"))),
                };
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(ctx.err(start, v.to_string(), "finite binary data"))
                }
            })
            .collect::<Result<_>>()?
    } else {
        let mut values = Vec::with_capacity(count);
        loop {
            let Some((n, l)) = lines.next_line() else {
                return Err(ctx.err(
                    start,
                    format!(
                        "the end of the file after {} of {count} values",
                        values.len()
                    ),
                    "the dataset's closing `-1`",
                ));
            };
            if is_delimiter(l) {
                break;
            }
            for t in header_text(l).split_whitespace() {
                values.push(ctx.number(n, t)?);
            }
            if values.len() > count {
                return Err(ctx.err(
                    n,
                    format!("more than {count} values"),
                    format!("{points} points"),
                ));
            }
        }
        if values.len() != count {
            return Err(ctx.err(
                lines.line,
                format!("{} values", values.len()),
                format!("{count} for {points} points"),
            ));
        }
        values
    };
    if binary {
        // The binary block is followed by the closing `-1`.
        match lines.next_line() {
            Some((_, l)) if is_delimiter(l) => {}
            Some((n, l)) => {
                return Err(ctx.err(
                    n,
                    format!("{:?}", header_text(l).trim()),
                    "`-1` after the binary data",
                ));
            }
            None => {
                return Err(ctx.err(start, "the end of the file", "`-1` after the binary data"));
            }
        }
    }
    let (mut x, mut re) = (Vec::with_capacity(points), Vec::with_capacity(points));
    let mut im = complex.then(|| Vec::with_capacity(points));
    for (k, p) in values.chunks_exact(per_point).enumerate() {
        let (xv, rest) = if even {
            (x_min + k as f64 * dx, p)
        } else {
            (p[0], &p[1..])
        };
        x.push(xv);
        re.push(rest[0]);
        if let Some(im) = im.as_mut() {
            im.push(rest[1]);
        }
    }
    let [abscissa, numerator, denominator, _z] =
        <[AxisInfo; 4]>::try_from(axes).expect("four axes");
    Ok(Function {
        ids,
        function_type: function_type as i32,
        response,
        reference,
        ordinate_type: ordinate_type as i32,
        even,
        abscissa,
        numerator,
        denominator,
        x,
        re,
        im,
        binary,
        line: start,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    static BINARY: &[u8] = include_bytes!("../../tests/data/external/binary8byte.uff");
    static SHORT: &[u8] =
        include_bytes!("../../tests/data/external/time-history-not-all-columns-filled.uff");
    static PSD: &[u8] = include_bytes!("../../tests/data/external/sample_dataset58_psd.uff");

    #[test]
    fn binary_double_time_response() {
        let f = read("binary8byte.uff", BINARY).unwrap();
        assert_eq!(f.len(), 1);
        let f = &f[0];
        assert!(f.binary && f.even && f.im.is_none());
        assert_eq!((f.function_type, f.ordinate_type, f.x.len()), (1, 4, 250));
        assert!((f.x[1] - 0.01).abs() < 1e-15 && (f.x[249] - 2.49).abs() < 1e-12);
        assert_eq!(f.abscissa.data_type, 17);
        assert_eq!(
            (f.numerator.label.as_str(), f.numerator.units.as_str()),
            ("acc (g)", "g")
        );
        // A 5 Hz unit sine, sin(2π·5·t) at t = 0.01 k, to the writer's own
        // rounding (the samples hold single-precision values: 7.4e-6 at most).
        for (t, y) in f.x.iter().zip(&f.re) {
            assert!(
                (y - (2.0 * std::f64::consts::PI * 5.0 * t).sin()).abs() < 1e-5,
                "{t}: {y}"
            );
        }
    }

    #[test]
    fn ascii_record_with_a_short_last_line() {
        let f = &read("short.uff", SHORT).unwrap()[0];
        assert!(!f.binary && f.even);
        assert_eq!((f.ordinate_type, f.x.len()), (2, 13));
        assert!((f.x[12] - 12.0 * 5e-5).abs() < 1e-15);
        assert_eq!((f.re[0], f.re[12]), (-3.81956, -5.84096));
        assert_eq!(f.numerator.units, "m/s²", "UTF-8 in the file's own header");
    }

    #[test]
    fn uneven_complex_psd() {
        let f = &read("psd.uff", PSD).unwrap()[0];
        assert_eq!((f.function_type, f.ordinate_type, f.x.len()), (9, 5, 3201));
        assert!(!f.even);
        assert_eq!((f.x[1], f.re[1]), (1.0, 1.255863e-06));
        assert_eq!(f.x[3200], 3200.0);
        assert_eq!(f.im.as_ref().unwrap()[3200], 0.0);
        assert_eq!(f.numerator.units, "g\u{b2}/Hz", "a Latin-1 ² read as ²");
        assert_eq!(f.ids[0], "Power Spectral Density (PSD)");
    }

    fn err(bytes: &[u8]) -> String {
        read("x.uff", bytes).unwrap_err().to_string()
    }

    #[test]
    fn malformed_files_are_refused_with_the_line() {
        assert!(err(b"").contains("no dataset"));
        assert!(err(b"hello\n").contains("line 1: found \"hello\""));
        let text = String::from_utf8_lossy(SHORT).into_owned();
        let e = err(text.replacen("-3.56616E+00", "-3.5x616E+00", 1).as_bytes());
        assert!(
            e.contains("line 14") && e.contains("\"-3.5x616E+00\""),
            "{e}"
        );
        let e = err(text.replacen(" -5.84096E+00", "", 1).as_bytes());
        assert!(
            e.contains("12 values") && e.contains("13 for 13 points"),
            "{e}"
        );
        let e = err(&SHORT[..SHORT.len() - 90]);
        assert!(e.contains("the end of the file after"), "{e}");
        let e = err(text
            .replacen("         2        13", "         7        13", 1)
            .as_bytes());
        assert!(
            e.contains("line 9") && e.contains("ordinate data type 7"),
            "{e}"
        );
        // Binary: size past the end, and a wrong byte count.
        let e = err(&BINARY[..1500]);
        assert!(e.contains("bytes of binary data"), "{e}");
        let b = String::from_utf8_lossy(&BINARY[..100]).replacen("2000", "1999", 1);
        let mut bad = b.into_bytes();
        bad.extend_from_slice(&BINARY[100..]);
        assert!(err(&bad).contains("1999 data bytes"), "{}", err(&bad));
    }

    #[test]
    fn other_datasets_are_skipped_and_many_are_read() {
        let mut two = b"    -1\n   151\nmodel\nNONE\n    -1\n".to_vec();
        two.extend_from_slice(SHORT);
        two.extend_from_slice(BINARY);
        let f = read("two.uff", &two).unwrap();
        assert_eq!(f.len(), 2);
        assert_eq!((f[0].x.len(), f[1].x.len()), (13, 250));
        assert_eq!(f[0].line, 7);
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
            let _ = read("x.uff", &bytes);
        }

        #[test]
        fn corrupted_real_files_never_panic(at in 0usize..1373, value in any::<u8>(), cut in 0usize..1373) {
            let mut b = SHORT.to_vec();
            b[at] = value;
            b.truncate(cut.max(at + 1));
            let _ = read("x.uff", &b);
            let mut b = BINARY.to_vec();
            b[at] = value;
            let _ = read("x.uff", &b);
        }
    }
}
