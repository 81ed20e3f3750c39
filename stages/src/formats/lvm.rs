//! LabVIEW Measurement Files (`.lvm`): the text files LabVIEW's "Write to
//! Measurement File" saves, read after NI's *Specification for the
//! LabVIEW Measurement File* (writer version 2). No Rust crate reads them.
//!
//! A file header (`LabVIEW Measurement` … `***End_of_Header***`) sets the
//! field separator (`Separator`: Tab or Comma), the decimal separator
//! (`Decimal_Separator`: `.` or `,`, as a European LabVIEW writes), whether
//! every segment has its own header (`Multi_Headings`) and the X columns
//! (`X_Columns`: `No`, the time follows from `X0` and `Delta_X`; `One`, a
//! shared column; `Multi`, one per channel). Segments follow, each with a
//! header (`Channels`, `Samples`, `Y_Unit_Label`, `X0`, `Delta_X`, …), a
//! row of column names and the data, with an optional trailing comment
//! field per row. A hammer test saved with several triggers holds one
//! segment per hit.
//!
//! Labels are decoded as UTF-8 when they are, and as Latin-1 otherwise
//! (LabVIEW writes the system code page). A segment whose header declares
//! more samples than it holds is a truncated file and is refused; nothing
//! is allocated from a declared count, what is built (lines, channels,
//! values) is charged to the file's [`Budget`], and every line is split
//! once per use, so the time is linear in the file.

use crate::error::{Error, Result};
use crate::formats::budget::Budget;
use serde::{Deserialize, Serialize};

/// One channel of a segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LvmChannel {
    pub name: String,
    pub unit: String,
    /// Time of the first sample and the interval, s, from the header.
    pub x0: f64,
    pub delta_x: f64,
    /// The X column's values, where the file has X columns.
    pub x: Option<Vec<f64>>,
    pub values: Vec<f64>,
}

/// One segment: every channel of one acquisition (a hit of a hammer test).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LvmSegment {
    /// The line of the file its data start on, from 1.
    pub line: usize,
    pub channels: Vec<LvmChannel>,
    /// Channels with an empty field in some row (LabVIEW leaves a channel's
    /// cells empty where it logged nothing): left out of `channels`, never
    /// filled with NaN, and named here so that a reader that needs one can
    /// say why it is missing.
    #[serde(default)]
    pub skipped: Vec<SkippedChannel>,
}

/// A channel left out of its segment for an empty field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedChannel {
    pub name: String,
    /// The first line, from 1, where its field is empty.
    pub line: usize,
}

/// A parsed `.lvm` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LvmFile {
    pub segments: Vec<LvmSegment>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum XColumns {
    No,
    One,
    Multi,
}

/// The file header's settings.
struct Layout {
    separator: char,
    decimal_comma: bool,
    multi_headings: bool,
    x_columns: XColumns,
}

/// The per-channel fields of a segment header.
#[derive(Clone, Default)]
struct SegmentHeader {
    samples: Vec<Option<usize>>,
    units: Vec<String>,
    x0: Vec<f64>,
    delta_x: Vec<f64>,
    names: Vec<String>,
}

const END: &str = "***End_of_Header***";

/// Parses `bytes`, naming `file` in errors, within the process's budget.
pub fn read(file: &str, bytes: &[u8]) -> Result<LvmFile> {
    read_within(file, bytes, &Budget::for_file(file))
}

/// What a channel costs besides its values (its struct, and its vectors'
/// least allocation), charged per channel and segment.
const CHANNEL_BYTES: u64 = std::mem::size_of::<LvmChannel>() as u64 + 64;

/// Parses `bytes` within `budget`.
pub fn read_within(file: &str, bytes: &[u8], budget: &Budget) -> Result<LvmFile> {
    let text = crate::formats::bytes::text(bytes);
    budget.charge(text.len() as u64, || "its text".into())?;
    let lines: Vec<&str> = text.lines().collect();
    // The lines' slices, in a vector grown as they were found.
    budget.charge(32 * lines.len() as u64, || format!("{} lines", lines.len()))?;
    let first = lines.first().copied().unwrap_or("");
    if !first.starts_with("LabVIEW Measurement") {
        return Err(Error::data(
            file,
            "line 1",
            format!("{:?}", truncate(first)),
            "\"LabVIEW Measurement\", the first line of a LabVIEW measurement file",
        ));
    }
    let (layout, mut at) = file_header(file, &lines)?;
    let mut segments = Vec::new();
    let mut header = SegmentHeader::default();
    loop {
        while at < lines.len() && lines[at].trim().is_empty() {
            at += 1;
        }
        if at >= lines.len() {
            break;
        }
        let starts_header = !looks_numeric(&fields(lines[at], &layout)[..], &layout);
        if starts_header {
            let (h, next) = segment_header(file, &lines, at, &layout)?;
            header = h;
            at = next;
        } else if segments.is_empty() {
            return Err(Error::data(
                file,
                format!("line {}", at + 1),
                "data before any segment header",
                "a segment header (Channels, Samples, …, ***End_of_Header***)",
            ));
        }
        let (segment, next) =
            segment_data(file, &lines, at, &layout, &header, starts_header, budget)?;
        segments.push(segment);
        at = next;
    }
    if segments.is_empty() {
        return Err(Error::data(
            file,
            "the file",
            "a header and no segment",
            "at least one segment of data",
        ));
    }
    Ok(LvmFile { segments })
}

fn truncate(s: &str) -> String {
    s.chars().take(60).collect()
}

fn fields<'a>(line: &'a str, layout: &Layout) -> Vec<&'a str> {
    line.split(layout.separator).collect()
}

fn file_header(file: &str, lines: &[&str]) -> Result<(Layout, usize)> {
    // The first line's separator is the file's: "LabVIEW Measurement\t".
    let separator = if lines[0].contains(',') && !lines[0].contains('\t') {
        ','
    } else {
        '\t'
    };
    let mut layout = Layout {
        separator,
        decimal_comma: false,
        multi_headings: false,
        x_columns: XColumns::One,
    };
    for (i, line) in lines.iter().enumerate().skip(1) {
        let f = fields(line, &layout);
        let (key, value) = (f[0].trim(), f.get(1).map_or("", |v| v.trim()));
        let bad = |expected: &str| {
            Error::data(
                file,
                format!("line {}", i + 1),
                format!("{key} {value:?}"),
                expected.to_owned(),
            )
        };
        match key {
            END => return Ok((layout, i + 1)),
            "Separator" => {
                layout.separator = match value {
                    "Tab" => '\t',
                    "Comma" => ',',
                    _ => return Err(bad("Separator Tab or Comma")),
                }
            }
            "Decimal_Separator" => {
                layout.decimal_comma = match value {
                    "." => false,
                    "," => true,
                    _ => return Err(bad("Decimal_Separator . or ,")),
                }
            }
            "Multi_Headings" => layout.multi_headings = value == "Yes",
            "X_Columns" => {
                layout.x_columns = match value {
                    "No" => XColumns::No,
                    "One" => XColumns::One,
                    "Multi" => XColumns::Multi,
                    _ => return Err(bad("X_Columns No, One or Multi")),
                }
            }
            _ => {}
        }
    }
    Err(Error::data(
        file,
        "the file header",
        format!("no {END} in {} lines", lines.len()),
        "a header ending in ***End_of_Header***",
    ))
}

/// Whether a row is data rather than a header line: header lines start
/// with a key, data rows with their X value (or, without X columns, with
/// an empty field). A data row's values are checked when they are read.
fn looks_numeric(f: &[&str], layout: &Layout) -> bool {
    match layout.x_columns {
        XColumns::No => f.first().is_some_and(|v| v.trim().is_empty()) && f.len() > 1,
        _ => f.first().is_some_and(|v| number(v, layout).is_some()),
    }
}

fn number(field: &str, layout: &Layout) -> Option<f64> {
    let t = field.trim();
    let v = if layout.decimal_comma {
        t.replace(',', ".").parse::<f64>()
    } else {
        t.parse::<f64>()
    };
    v.ok().filter(|v| v.is_finite())
}

/// The column of channel `c`'s values (and of its X, with `Multi`).
fn value_column(c: usize, layout: &Layout) -> usize {
    match layout.x_columns {
        XColumns::No | XColumns::One => 1 + c,
        XColumns::Multi => 2 * c + 1,
    }
}

fn segment_header(
    file: &str,
    lines: &[&str],
    start: usize,
    layout: &Layout,
) -> Result<(SegmentHeader, usize)> {
    let mut h = SegmentHeader::default();
    let mut channels = None;
    for (i, line) in lines.iter().enumerate().skip(start) {
        let f = fields(line, layout);
        let key = f[0].trim();
        // The fields the line has, up to `n`: a short line costs its own
        // length, not the channel count (a line per channel of a
        // 100 000-channel header would be quadratic).
        let per_channel = |n: usize| -> Vec<&str> {
            (0..n)
                .map_while(|c| f.get(value_column(c, layout)).map(|v| v.trim()))
                .collect()
        };
        let where_ = || format!("line {}", i + 1);
        if key == END {
            let Some(count) = channels else {
                return Err(Error::data(
                    file,
                    format!("the segment header at line {}", start + 1),
                    "no Channels line",
                    "a segment header that says how many channels follow",
                ));
            };
            // The row of column names follows the header.
            let names_line = lines
                .get(i + 1)
                .map(|l| fields(l, layout))
                .unwrap_or_default();
            let blank = lines.get(i + 1).is_none_or(|l| l.trim().is_empty());
            let named = !blank && !looks_numeric(&names_line, layout);
            h.names = (0..count)
                .map(|c| {
                    let name = if named {
                        names_line
                            .get(value_column(c, layout))
                            .map_or("", |v| v.trim())
                    } else {
                        ""
                    };
                    if name.is_empty() {
                        format!("channel {}", c + 1)
                    } else {
                        name.to_owned()
                    }
                })
                .collect();
            return Ok((h, if named { i + 2 } else { i + 1 }));
        }
        match key {
            "Channels" => {
                let n = f
                    .get(1)
                    .and_then(|v| v.trim().parse::<usize>().ok())
                    .filter(|&n| n > 0);
                // At most one channel per field the line could hold.
                let Some(n) = n.filter(|&n| n <= line.len()) else {
                    return Err(Error::data(
                        file,
                        where_(),
                        format!("Channels {:?}", f.get(1).unwrap_or(&"")),
                        "a positive channel count",
                    ));
                };
                channels = Some(n);
            }
            "Samples" | "Y_Unit_Label" | "X0" | "Delta_X" => {
                let Some(n) = channels else {
                    return Err(Error::data(
                        file,
                        where_(),
                        format!("{key} before Channels"),
                        "Channels first in a segment header",
                    ));
                };
                let v = per_channel(n);
                match key {
                    "Samples" => h.samples = v.iter().map(|s| s.parse().ok()).collect(),
                    "Y_Unit_Label" => h.units = v.iter().map(|s| (*s).to_owned()).collect(),
                    _ => {
                        let parsed: Option<Vec<f64>> =
                            v.iter().map(|s| number(s, layout)).collect();
                        let parsed = parsed.filter(|p| p.len() == n);
                        let Some(parsed) = parsed else {
                            return Err(Error::data(
                                file,
                                where_(),
                                format!("{key} {v:?}"),
                                "a number per channel",
                            ));
                        };
                        if key == "X0" {
                            h.x0 = parsed;
                        } else {
                            h.delta_x = parsed;
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Err(Error::data(
        file,
        format!("the segment header at line {}", start + 1),
        "no ***End_of_Header***",
        "a segment header ending in ***End_of_Header***",
    ))
}

/// The rows of one segment, from `start` to the first blank line, header
/// line or the end of the file.
fn segment_data(
    file: &str,
    lines: &[&str],
    start: usize,
    layout: &Layout,
    h: &SegmentHeader,
    with_header: bool,
    budget: &Budget,
) -> Result<(LvmSegment, usize)> {
    let n = h.names.len();
    let named: u64 = h.names.iter().map(|s| s.len() as u64).sum();
    budget.charge(n as u64 * CHANNEL_BYTES + named, || {
        format!("the {n} channels of the segment at line {}", start + 1)
    })?;
    let per_row = n * if layout.x_columns == XColumns::No {
        1
    } else {
        2
    };
    let mut values = vec![Vec::new(); n];
    let mut xs = vec![Vec::new(); n];
    // The first line each channel has an empty field on, if any.
    let mut empty_at: Vec<Option<usize>> = vec![None; n];
    let mut rows = 0;
    let mut at = start;
    while at < lines.len() && !lines[at].trim().is_empty() {
        let f = fields(lines[at], layout);
        if !looks_numeric(&f, layout) {
            break;
        }
        budget.pushed(per_row, || format!("line {}", at + 1))?;
        for c in 0..n {
            if empty_at[c].is_some() {
                continue;
            }
            let col = value_column(c, layout);
            let x_col = match layout.x_columns {
                XColumns::No => None,
                XColumns::One => Some(0),
                XColumns::Multi => Some(col - 1),
            };
            let empty = |col: usize| f.get(col).is_none_or(|v| v.trim().is_empty());
            if empty(col) || x_col.is_some_and(empty) {
                empty_at[c] = Some(at + 1);
                continue;
            }
            let parse = |col: usize| {
                number(f[col], layout).ok_or_else(|| {
                    Error::data(
                        file,
                        format!("line {}, column {}", at + 1, col + 1),
                        format!("{:?}", truncate(f[col])),
                        format!("a number for channel {:?}", h.names[c]),
                    )
                })
            };
            values[c].push(parse(col)?);
            if let Some(x) = x_col {
                xs[c].push(parse(x)?);
            }
        }
        rows += 1;
        at += 1;
    }
    // Without a header per segment, later segments append rows under the
    // first header, whose count is then only the first write's.
    let declared = h.samples.iter().flatten().find(|&&s| s != rows);
    if let (true, Some(declared)) = (with_header && layout.multi_headings, declared) {
        return Err(Error::data(
            file,
            format!("the segment at line {}", start + 1),
            format!("{rows} rows where its header declares {declared} samples (a truncated file?)"),
            "as many rows as the header's Samples",
        ));
    }
    let channels = (0..n)
        .filter(|&c| empty_at[c].is_none())
        .map(|c| LvmChannel {
            name: h.names[c].clone(),
            unit: h.units.get(c).cloned().unwrap_or_default(),
            x0: h.x0.get(c).copied().unwrap_or(0.0),
            delta_x: h.delta_x.get(c).copied().unwrap_or(f64::NAN),
            x: (layout.x_columns != XColumns::No).then(|| std::mem::take(&mut xs[c])),
            values: std::mem::take(&mut values[c]),
        })
        .collect();
    let skipped = (0..n)
        .filter_map(|c| {
            empty_at[c].map(|line| SkippedChannel {
                name: h.names[c].clone(),
                line,
            })
        })
        .collect();
    Ok((
        LvmSegment {
            line: start + 1,
            channels,
            skipped,
        },
        at,
    ))
}

/// Encodes segments as a LabVIEW measurement file the way LabVIEW's
/// "Write to Measurement File" does with one header per segment and no X
/// columns (time from `X0` and `Delta_X`): tab-separated, with the decimal
/// separator given, values to `digits` significant digits (17 read back
/// exactly; an acquisition writes 6 or 7). Every segment must hold
/// channels of one length; [`read`] gives them back.
pub fn write(segments: &[LvmSegment], decimal_comma: bool, digits: usize) -> Result<Vec<u8>> {
    let decimals = digits.clamp(1, 17) - 1;
    let number = |v: f64| localised(format!("{v:.decimals$E}"), decimal_comma);
    let mut out = String::from(
        "LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\n",
    );
    out.push_str(&format!(
        "Decimal_Separator\t{}\nMulti_Headings\tYes\nX_Columns\tNo\n***End_of_Header***\t\n\t\n",
        if decimal_comma { ',' } else { '.' }
    ));
    for (k, seg) in segments.iter().enumerate() {
        let n = seg.channels.first().map_or(0, |c| c.values.len());
        if seg.channels.is_empty() || seg.channels.iter().any(|c| c.values.len() != n) {
            return Err(Error::data(
                "LVM output",
                format!("segment {}", k + 1),
                "no channels, or channels of different lengths",
                "channels of one length",
            ));
        }
        let row = |key: &str, f: &dyn Fn(&LvmChannel) -> String| {
            let cells: Vec<String> = seg.channels.iter().map(f).collect();
            format!("{key}\t{}\t\n", cells.join("\t"))
        };
        out.push_str(&format!("Channels\t{}\t\n", seg.channels.len()));
        out.push_str(&row("Samples", &|_| n.to_string()));
        out.push_str(&row("Y_Unit_Label", &|c| c.unit.clone()));
        out.push_str(&row("X_Dimension", &|_| "Time".into()));
        // The time base in full: a Delta_X of 4.8828125e-4 (2048 Hz) cut
        // to seven digits would move every line of a long record.
        let exact = |v: f64| localised(format!("{v:e}"), decimal_comma);
        out.push_str(&row("X0", &|c| exact(c.x0)));
        out.push_str(&row("Delta_X", &|c| exact(c.delta_x)));
        out.push_str("***End_of_Header***\t\n");
        let names: Vec<&str> = seg.channels.iter().map(|c| c.name.as_str()).collect();
        out.push_str(&format!("X_Value\t{}\tComment\n", names.join("\t")));
        for i in 0..n {
            let cells: Vec<String> = seg.channels.iter().map(|c| number(c.values[i])).collect();
            out.push_str(&format!("\t{}\n", cells.join("\t")));
        }
        out.push('\n');
    }
    Ok(out.into_bytes())
}

/// A printed number with the file's decimal separator.
fn localised(printed: String, decimal_comma: bool) -> String {
    if decimal_comma {
        printed.replace('.', ",")
    } else {
        printed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    static SHORT: &[u8] = include_bytes!("../../../tests/data/external/short.lvm");
    static COMMENTS: &[u8] = include_bytes!("../../../tests/data/external/with_comments.lvm");
    static CUT: &[u8] = include_bytes!("../../../tests/data/external/multi_time_column.lvm");

    #[test]
    fn a_real_impact_test_with_comma_decimals_reads_with_its_time_base() {
        let f = read("short.lvm", SHORT).unwrap();
        assert_eq!(f.segments.len(), 1);
        let ch = &f.segments[0].channels;
        assert_eq!(ch.len(), 2);
        assert_eq!(
            (ch[0].name.as_str(), ch[0].unit.as_str()),
            ("Excitation (Trigger)", "Newtons")
        );
        assert_eq!(
            (ch[1].name.as_str(), ch[1].unit.as_str()),
            ("Response (Trigger)", "m/s^2")
        );
        assert_eq!(ch[0].delta_x, 3.90625e-5);
        assert_eq!(ch[0].x0, 0.0);
        assert!(ch[0].x.is_none());
        assert_eq!(ch[0].values.len(), 10);
        assert_eq!(ch[0].values[0], 0.914018);
        assert_eq!(ch[1].values[9], 1.212775);
    }

    #[test]
    fn latin1_labels_comments_and_an_x_column_read() {
        let f = read("with_comments.lvm", COMMENTS).unwrap();
        let ch = &f.segments[0].channels;
        assert_eq!(ch.len(), 3);
        assert_eq!(ch[1].unit, "°C");
        assert_eq!(ch[0].name, "Pressão ABS. (MPa)");
        assert_eq!(ch[2].values[1], 89.8214);
        let x = ch[0].x.as_ref().unwrap();
        assert_eq!((x[0], x[1]), (0.0, 0.328878));
        assert_eq!(x.len(), ch[0].values.len());
    }

    #[test]
    fn a_truncated_file_is_refused_with_its_declared_and_found_counts() {
        let e = read("multi_time_column.lvm", CUT).unwrap_err().to_string();
        assert!(
            e.contains("multi_time_column.lvm") && e.contains("3 rows") && e.contains("51200"),
            "{e}"
        );
    }

    #[test]
    fn several_segments_are_several_hits() {
        let one = "Channels\t1\t\nSamples\t2\t\nY_Unit_Label\tN\t\nX0\t0\t\nDelta_X\t0.5\t\n***End_of_Header***\t\t\nX_Value\tforce\tComment\n\t1.5\n\t2.5\n";
        let text = format!(
            "LabVIEW Measurement\t\nMulti_Headings\tYes\nX_Columns\tNo\n***End_of_Header***\t\n\t\n{one}\n{one}"
        );
        let f = read("two.lvm", text.as_bytes()).unwrap();
        assert_eq!(f.segments.len(), 2);
        assert_eq!(f.segments[1].channels[0].values, [1.5, 2.5]);
        assert_eq!(f.segments[1].channels[0].name, "force");
    }

    /// `segments` one-row segments of `channels` channels under one header
    /// (no header per segment, no X column): a few bytes a channel in the
    /// file, a channel struct each once read.
    fn one_row_segments(segments: usize, channels: usize) -> Vec<u8> {
        let mut text = String::from(
            "LabVIEW Measurement\t\nMulti_Headings\tNo\nX_Columns\tNo\n***End_of_Header***\t\n\n",
        );
        // A field per channel on the Channels line, as LabVIEW writes it.
        let fields = "\t".repeat(channels);
        text.push_str(&format!(
            "Channels\t{channels}{fields}\n***End_of_Header***\t\n"
        ));
        let row: String = "\t0".repeat(channels) + "\n";
        for _ in 0..segments {
            text.push_str(&row);
            text.push('\n');
        }
        text.into_bytes()
    }

    #[test]
    fn many_channels_in_many_segments_are_refused_at_the_budget() {
        let bytes = one_row_segments(300, 200);
        let small = Budget::with_limit("wide.lvm", 1 << 20);
        let e = read_within("wide.lvm", &bytes, &small)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("input budget") && e.contains("channels of the segment"),
            "{e}"
        );
        let f = read("wide.lvm", &bytes).unwrap();
        assert_eq!((f.segments.len(), f.segments[0].channels.len()), (300, 200));
    }

    /// A header line per channel count used to rebuild a vector of every
    /// channel: a 100 000-channel header with many short lines was
    /// quadratic.
    #[test]
    fn short_header_lines_under_a_wide_channel_count_read_in_linear_time() {
        let channels = 50_000;
        let mut text =
            String::from("LabVIEW Measurement\t\nX_Columns\tNo\n***End_of_Header***\t\n");
        text.push_str(&format!("Channels\t{channels}{}\n", "\t".repeat(channels)));
        for _ in 0..50_000 {
            text.push_str("Samples\t1\n");
        }
        text.push_str("***End_of_Header***\t\n");
        let f = read("tall.lvm", text.as_bytes()).unwrap();
        let read_channels = &f.segments[0].channels;
        assert_eq!(read_channels.len(), channels);
        assert!(read_channels.iter().all(|c| c.values.is_empty()));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(16))]
        /// Whatever its shape, a file of `b` bytes never makes the reader
        /// hold more than its budget (a slack of 32 bytes per byte read and
        /// 1 MiB for the reader's bookkeeping).
        #[test]
        fn a_file_never_holds_more_than_its_budget(
            segments in 1usize..400,
            channels in 1usize..400,
            limit in (1u64 << 16)..(4 << 20),
        ) {
            let bytes = one_row_segments(segments, channels);
            let budget = Budget::with_limit("w.lvm", limit);
            let (_, held) = crate::testing::allocation::read_within_budget(bytes.len(), limit, || {
                read_within("w.lvm", &bytes, &budget)
            });
            proptest::prop_assert!(held.is_ok(), "{:?}", held);
        }
    }

    #[test]
    fn careless_files_are_refused_by_line() {
        let e = read("x.lvm", b"time,force\n0,1\n").unwrap_err().to_string();
        assert!(e.contains("x.lvm") && e.contains("line 1"), "{e}");
        let e = read("x.lvm", b"LabVIEW Measurement\t\nSeparator\tTab\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("End_of_Header"), "{e}");
        let bad = String::from_utf8_lossy(SHORT).replace("0,616905", "0,61x905");
        let e = read("short.lvm", bad.as_bytes()).unwrap_err().to_string();
        assert!(
            e.contains("line 26, column 2") && e.contains("Excitation"),
            "{e}"
        );
        let huge = String::from_utf8_lossy(SHORT).replace("Channels\t2", "Channels\t99999999999");
        assert!(read("short.lvm", huge.as_bytes()).is_err());
        let headless = String::from_utf8_lossy(SHORT).replace("Channels\t2", "Comment\t2");
        let e = read("short.lvm", headless.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("Channels"), "{e}");
    }

    #[test]
    fn a_channel_with_empty_fields_is_skipped_and_named() {
        // The real impact test with the response's field emptied on its
        // third data row, as LabVIEW leaves a channel it logged nothing on.
        let text = String::from_utf8_lossy(SHORT).into_owned();
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        let first_data = lines
            .iter()
            .enumerate()
            .skip_while(|(_, l)| !l.contains(END))
            .skip(1)
            .find(|(_, l)| {
                let f: Vec<&str> = l.split('\t').collect();
                f.len() > 2 && f[0].trim().is_empty() && !f[1].trim().is_empty()
            })
            .map(|(i, _)| i)
            .unwrap();
        let row = first_data + 2;
        let mut f: Vec<String> = lines[row].split('\t').map(str::to_owned).collect();
        f[2].clear();
        lines[row] = f.join("\t");
        let edited = lines.join("\r\n");
        let seg = &read("s.lvm", edited.as_bytes()).unwrap().segments[0];
        let whole = &read("short.lvm", SHORT).unwrap().segments[0];
        assert_eq!(seg.channels, whole.channels[..1]);
        assert_eq!(
            seg.skipped,
            [SkippedChannel {
                name: whole.channels[1].name.clone(),
                line: row + 1
            }]
        );
    }

    #[test]
    fn written_segments_read_back_exactly_with_either_decimal_separator() {
        let segment = |k: usize| LvmSegment {
            line: 0,
            channels: vec![
                LvmChannel {
                    name: "force".into(),
                    unit: "N".into(),
                    x0: 0.0,
                    delta_x: 1.0 / 2048.0,
                    x: None,
                    values: (0..50)
                        .map(|i| (i as f64 * 0.37 + k as f64).sin() * 1e3 / 7.0)
                        .collect(),
                },
                LvmChannel {
                    name: "accel".into(),
                    unit: "m/s^2".into(),
                    x0: 0.0,
                    delta_x: 1.0 / 2048.0,
                    x: None,
                    values: (0..50).map(|i| -(i as f64).powi(3) * 1e-7).collect(),
                },
            ],
            skipped: Vec::new(),
        };
        let segments = vec![segment(0), segment(1), segment(2)];
        for comma in [false, true] {
            let bytes = write(&segments, comma, 17).unwrap();
            let back = read("w.lvm", &bytes).unwrap();
            assert_eq!(back.segments.len(), 3);
            for (a, b) in back.segments.iter().zip(&segments) {
                assert_eq!(a.channels.len(), 2);
                for (x, y) in a.channels.iter().zip(&b.channels) {
                    assert_eq!(
                        (&x.name, &x.unit, x.delta_x, &x.values),
                        (&y.name, &y.unit, y.delta_x, &y.values)
                    );
                }
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn no_input_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..600)) {
            let mut text = b"LabVIEW Measurement\t\n".to_vec();
            text.extend(bytes);
            let _ = read("fuzz.lvm", &text);
        }

        #[test]
        fn any_cut_of_a_real_file_reads_or_is_refused(cut in 0usize..SHORT.len()) {
            let _ = read("short.lvm", &SHORT[..cut]);
        }
    }
}
