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
use crate::formats::hammer::Measures;
use serde::{Deserialize, Serialize};

/// One axis of a function: lines 8–11 of the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisInfo {
    /// Specific data type: 17 time, 18 frequency, 8 displacement, 11
    /// velocity, 12 acceleration, 13 excitation force, …
    pub data_type: i32,
    /// Exponents of length, force and temperature in the axis's unit.
    #[serde(default)]
    pub exponents: [i32; 3],
    pub label: String,
    pub units: String,
}

impl AxisInfo {
    /// The axis of a measured `quantity`: its specific data type (8
    /// displacement, 11 velocity, 12 acceleration, 1 general for a
    /// sensor's voltage) and length exponent, as the I-DEAS description
    /// codes them.
    pub fn measured(quantity: Measures, label: &str, units: &str) -> AxisInfo {
        let data_type = match quantity {
            Measures::TipDisplacement | Measures::Displacement => 8,
            Measures::TipVelocity | Measures::Velocity => 11,
            Measures::Acceleration => 12,
            Measures::Sensor | Measures::SensorRate => 1,
        };
        let length = i32::from(data_type != 1);
        AxisInfo {
            data_type,
            exponents: [length, 0, 0],
            label: label.into(),
            units: units.into(),
        }
    }

    /// An excitation force (specific data type 13) in newtons.
    pub fn force() -> AxisInfo {
        AxisInfo {
            data_type: 13,
            exponents: [0, 1, 0],
            label: "Force".into(),
            units: "N".into(),
        }
    }

    /// A plain axis: `data_type` 17 time, 18 frequency, 1 general.
    pub fn plain(data_type: i32, label: &str, units: &str) -> AxisInfo {
        AxisInfo {
            data_type,
            exponents: [0; 3],
            label: label.into(),
            units: units.into(),
        }
    }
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
    /// The dataset 164 factors (length, force, temperature) the values
    /// were divided by to make them SI, where the file has such a dataset
    /// before this one.
    #[serde(default)]
    pub si_factors: Option<[f64; 3]>,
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
        // 3I5 after the I10 type; absent or blank fields are 0.
        let exponents = [10, 15, 20].map(|a| field(a, a + 5).parse().unwrap_or(0));
        Ok(AxisInfo {
            data_type: data_type as i32,
            exponents,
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
    let budget = crate::formats::budget::Budget::for_file(file);
    let mut lines = Lines {
        data,
        pos: 0,
        line: 0,
    };
    let mut out = Vec::new();
    let mut saw_dataset = false;
    // The latest dataset 164's factors apply to the functions after it.
    let mut si_factors = None;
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
            "58" | "58b" => {
                let mut f = function(&ctx, &mut lines, start, number == "58b", tokens.collect())?;
                // The values and their abscissa, as held from here on.
                let held = f.x.len() * if f.im.is_some() { 3 } else { 2 };
                budget.values(held, || {
                    format!("the {} points of the dataset at line {start}", f.x.len())
                })?;
                if let Some(factors) = si_factors {
                    to_si(&mut f, factors);
                }
                out.push(f);
            }
            "164" => si_factors = Some(units(&ctx, &mut lines, start)?),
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

/// Dataset 164: a units code line, then the length, force and temperature
/// factors (`3D25.17`), then the temperature offset; returns the factors.
fn units(ctx: &Ctx, lines: &mut Lines, start: usize) -> Result<[f64; 3]> {
    header_line(ctx, lines, start, "units code and description")?;
    let (n, l) = header_line(ctx, lines, start, "unit factors")?;
    let text = header_text(l);
    let mut factors = [0.0; 3];
    let mut tokens = text.split_whitespace();
    for (i, what) in ["length", "force", "temperature"].iter().enumerate() {
        let t = tokens.next().ok_or_else(|| {
            ctx.err(
                n,
                format!("{i} factors"),
                "length, force and temperature factors",
            )
        })?;
        let v = ctx.number(n, t)?;
        if v <= 0.0 {
            return Err(ctx.err(n, format!("{what} factor {v}"), "a positive unit factor"));
        }
        factors[i] = v;
    }
    loop {
        match lines.next_line() {
            Some((_, l)) if is_delimiter(l) => return Ok(factors),
            Some(_) => {}
            None => return Err(ctx.err(start, "dataset 164 without its closing `-1`", "`-1`")),
        }
    }
}

/// Divides a function's values by the factors of their units
/// (`length^a·force^b·temperature^c` for an axis with exponents a, b, c):
/// file units to SI, as dataset 164 defines its factors.
fn to_si(f: &mut Function, factors: [f64; 3]) {
    let scale = |a: &AxisInfo| -> f64 {
        a.exponents
            .iter()
            .zip(factors)
            .map(|(&e, u)| u.powi(e))
            .product()
    };
    let x = scale(&f.abscissa);
    let y = scale(&f.numerator) / scale(&f.denominator);
    f.x.iter_mut().for_each(|v| *v /= x);
    f.re.iter_mut().for_each(|v| *v /= y);
    if let Some(im) = f.im.as_mut() {
        im.iter_mut().for_each(|v| *v /= y);
    }
    f.si_factors = Some(factors);
}

/// A dataset 58's header, records 1–11: what its values are and how they
/// are laid out.
struct Header {
    ids: Vec<String>,
    function_type: i64,
    response: (String, i32, i32),
    reference: (String, i32, i32),
    ordinate_type: i64,
    /// Complex ordinates (types 5, 6), else real (2, 4).
    complex: bool,
    /// Double precision (types 4, 6).
    double: bool,
    /// Even abscissa spacing: `x_min + k dx`; else each point carries its x.
    even: bool,
    x_min: f64,
    dx: f64,
    points: usize,
    /// Abscissa, ordinate numerator, ordinate denominator, z axis.
    axes: [AxisInfo; 4],
}

impl Header {
    /// Values a point takes in the data block.
    fn per_point(&self) -> usize {
        usize::from(self.complex) + 1 + usize::from(!self.even)
    }
}

/// One dataset 58 or 58b from its first header record on (`start` the
/// line of its `58` marker, `kind` the marker's further fields).
fn function(
    ctx: &Ctx,
    lines: &mut Lines,
    start: usize,
    binary: bool,
    kind: Vec<&str>,
) -> Result<Function> {
    let h = function_header(ctx, lines, start)?;
    let count = h.points * h.per_point();
    let values = if binary {
        binary_values(ctx, lines, start, &kind, count, &h)?
    } else {
        ascii_values(ctx, lines, start, count, h.points)?
    };
    // The values are read by now: size by them, not by the header.
    let read = values.len() / h.per_point();
    let (mut x, mut re) = (Vec::with_capacity(read), Vec::with_capacity(read));
    let mut im = h.complex.then(|| Vec::with_capacity(read));
    for (k, p) in values.chunks_exact(h.per_point()).enumerate() {
        let (xv, rest) = if h.even {
            (h.x_min + k as f64 * h.dx, p)
        } else {
            (p[0], &p[1..])
        };
        x.push(xv);
        re.push(rest[0]);
        if let Some(im) = im.as_mut() {
            im.push(rest[1]);
        }
    }
    let [abscissa, numerator, denominator, _z] = h.axes;
    Ok(Function {
        ids: h.ids,
        function_type: h.function_type as i32,
        response: h.response,
        reference: h.reference,
        ordinate_type: h.ordinate_type as i32,
        even: h.even,
        abscissa,
        numerator,
        denominator,
        x,
        re,
        im,
        binary,
        line: start,
        si_factors: None,
    })
}

/// Records 1–11: five ID lines, the function identification, the data
/// characteristics, and the four axes.
fn function_header(ctx: &Ctx, lines: &mut Lines, start: usize) -> Result<Header> {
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
    Ok(Header {
        ids,
        function_type,
        response,
        reference,
        ordinate_type,
        complex,
        double: matches!(ordinate_type, 4 | 6),
        even,
        x_min,
        dx,
        points,
        axes: <[AxisInfo; 4]>::try_from(axes).expect("four axes"),
    })
}

/// A 58b dataset's binary block, as its marker line describes it
/// (`58b byteorder fpformat nlines nbytes 0 0 0 0`), and the closing `-1`
/// after it: exactly `count` finite values.
fn binary_values(
    ctx: &Ctx,
    lines: &mut Lines,
    start: usize,
    kind: &[&str],
    count: usize,
    h: &Header,
) -> Result<Vec<f64>> {
    let field = |i: usize| kind.get(i).and_then(|t| t.parse::<i64>().ok());
    let (order, format, nbytes) = (field(0), field(1), field(3));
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
    let width = if h.double { 8 } else { 4 };
    let nbytes = nbytes.and_then(|b| usize::try_from(b).ok()).unwrap_or(0);
    if nbytes != count * width {
        return Err(ctx.err(
            start,
            format!("{nbytes} data bytes"),
            format!("{} for {} points", count * width, h.points),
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
    let values = raw
        .chunks_exact(width)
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
        .collect::<Result<_>>()?;
    match lines.next_line() {
        Some((_, l)) if is_delimiter(l) => Ok(values),
        Some((n, l)) => Err(ctx.err(
            n,
            format!("{:?}", header_text(l).trim()),
            "`-1` after the binary data",
        )),
        None => Err(ctx.err(start, "the end of the file", "`-1` after the binary data")),
    }
}

/// A 58 dataset's ASCII values up to its closing `-1`: exactly `count`.
fn ascii_values(
    ctx: &Ctx,
    lines: &mut Lines,
    start: usize,
    count: usize,
    points: usize,
) -> Result<Vec<f64>> {
    // An ASCII value takes at least two bytes (a digit and a space or
    // line end): reserve no more than the rest of the file can hold,
    // whatever the header claims.
    let mut values = Vec::with_capacity(count.min((lines.data.len() - lines.pos) / 2));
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
    Ok(values)
}

/// `v` in a Fortran `Ew.d` field of `width` characters
/// (`  -1.23456789012E+03`), with as many digits as the field holds
/// behind one leading blank: `width − 7` decimals, one fewer for a
/// negative value or a three-digit exponent. Readers of fixed-width
/// fields (pyuff, Fortran's `E13.5` read, which honours the written
/// point) and readers that split on blanks both read it.
fn fortran_e(v: f64, width: usize) -> String {
    let mut digits = width - 7 - usize::from(v.is_sign_negative());
    loop {
        let s = format!("{v:.digits$E}");
        let (mantissa, exponent) = s.split_once('E').expect("scientific format");
        let e: i32 = exponent.parse().expect("an integer exponent");
        let sign = if e < 0 { '-' } else { '+' };
        let field = format!("{mantissa}E{sign}{:02}", e.abs());
        if field.len() < width || digits == 0 {
            return format!("{field:>width$}");
        }
        digits -= 1;
    }
}

/// The dataset's data block in its fields (I-DEAS dataset 58, record 12):
/// single precision `E13.5`, six to a line; double precision even
/// `E20.12`, four to a line; double uneven, the abscissa `E13.5` before
/// its ordinate `E20.12` (real: two points a line; complex: one).
fn ascii_data(out: &mut String, f: &Function, double: bool) {
    let n = f.x.len();
    let point = |k: usize| -> Vec<(f64, usize)> {
        let wide = if double { 20 } else { 13 };
        let mut p = Vec::with_capacity(3);
        if !f.even {
            p.push((f.x[k], 13));
        }
        p.push((f.re[k], wide));
        if let Some(im) = &f.im {
            p.push((im[k], wide));
        }
        p
    };
    let fields: Vec<(f64, usize)> = (0..n).flat_map(point).collect();
    let per_line = match (double, f.even, f.im.is_some()) {
        (false, _, _) => 6,
        (true, true, _) => 4,
        (true, false, false) => 4,
        (true, false, true) => 3,
    };
    for line in fields.chunks(per_line) {
        for (v, w) in line {
            out.push_str(&fortran_e(*v, *w));
        }
        out.push('\n');
    }
}

/// Why `f` cannot be written, if it cannot.
fn check_writable(f: &Function) -> std::result::Result<(), (String, &'static str)> {
    let complex = match f.ordinate_type {
        2 | 4 => false,
        5 | 6 => true,
        t => return Err((format!("ordinate type {t}"), "2, 4, 5 or 6")),
    };
    let n = f.x.len();
    if n == 0 || f.re.len() != n || f.im.as_ref().map(Vec::len) != complex.then_some(n) {
        return Err((
            format!("{n} abscissas, {} values", f.re.len()),
            "as many values (and imaginary parts, for complex types) as abscissas",
        ));
    }
    if f.even {
        let (x_min, dx) = even_step(&f.x);
        let scale = f.x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if let Some(k) = (0..n).find(|&k| {
            let d = (x_min + k as f64 * dx - f.x[k]).abs();
            d.is_nan() || d > 1e-9 * scale
        }) {
            return Err((
                format!("x[{k}] = {} off the even grid", f.x[k]),
                "evenly spaced abscissas, or `even: false`",
            ));
        }
    }
    let values = f.x.iter().chain(&f.re).chain(f.im.iter().flatten());
    if let Some(v) = values.into_iter().find(|v| !v.is_finite()) {
        return Err((v.to_string(), "finite values"));
    }
    Ok(())
}

/// The first abscissa and the step of an even grid.
fn even_step(x: &[f64]) -> (f64, f64) {
    let n = x.len();
    let dx = if n > 1 {
        (x[n - 1] - x[0]) / (n - 1) as f64
    } else {
        0.0
    };
    (x[0], dx)
}

/// Records 1–11 of function `i`: the ID lines, the function's
/// identification (`2(I5,I10),2(1X,10A1,I10,I4)`), its data
/// characteristics (`3I10,3E13.5`) and the four axes
/// (`I10,3I5,2(1X,20A1)`).
fn header_records(out: &mut String, f: &Function, i: usize) {
    for k in 0..5 {
        let id = f.ids.get(k).map(String::as_str).filter(|s| !s.is_empty());
        out.push_str(id.unwrap_or("NONE"));
        out.push('\n');
    }
    let (r, q) = (&f.response, &f.reference);
    out.push_str(&format!(
        "{:5}{:10}{:5}{:10} {:<10.10}{:10}{:4} {:<10.10}{:10}{:4}\n",
        f.function_type,
        i + 1,
        0,
        0,
        r.0,
        r.1,
        r.2,
        q.0,
        q.1,
        q.2
    ));
    let (x_min, dx) = if f.even { even_step(&f.x) } else { (0.0, 0.0) };
    out.push_str(&format!(
        "{:10}{:10}{:10}{}{}{}\n",
        f.ordinate_type,
        f.x.len(),
        i32::from(f.even),
        fortran_e(x_min, 13),
        fortran_e(dx, 13),
        fortran_e(0.0, 13)
    ));
    let none = AxisInfo {
        data_type: 0,
        exponents: [0; 3],
        label: "NONE".into(),
        units: "NONE".into(),
    };
    for a in [&f.abscissa, &f.numerator, &f.denominator, &none] {
        out.push_str(&format!(
            "{:10}{:5}{:5}{:5} {:<20.20} {:<20.20}\n",
            a.data_type, a.exponents[0], a.exponents[1], a.exponents[2], a.label, a.units
        ));
    }
}

/// Encodes functions as UFF dataset 58 (ASCII) or, where
/// [`Function::binary`] says so, 58b (little-endian IEEE), one dataset
/// each, every record in the fields of the I-DEAS description, so that
/// readers of fixed-width fields (pyuff, the field's Fortran readers)
/// read them. Every field holds as many digits as its width allows
/// ([`fortran_e`]): ASCII single-precision values and abscissas (record 7
/// and an uneven grid's `x`, `E13.5`) keep 6 to 7 significant digits,
/// double-precision values (`E20.12`) 13 to 14; binary values are exact
/// at their width. Reading the bytes back with [`read`] gives the
/// functions again to that precision.
pub fn write(functions: &[Function]) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    for (i, f) in functions.iter().enumerate() {
        check_writable(f).map_err(|(found, expected)| {
            Error::data("UFF output", format!("function {i}"), found, expected)
        })?;
        let double = matches!(f.ordinate_type, 4 | 6);
        let mut out = String::from("    -1\n");
        if f.binary {
            let values: Vec<f64> = (0..f.x.len())
                .flat_map(|k| {
                    let x = (!f.even).then_some(f.x[k]);
                    let im = f.im.as_ref().map(|im| im[k]);
                    x.into_iter().chain([f.re[k]]).chain(im)
                })
                .collect();
            let width = if double { 8 } else { 4 };
            // I6,1A1,I6,I6,I12,I12,I6,I6,I12,I12: byte order 1 (little
            // endian), IEEE floats, 11 ASCII header lines, the bytes.
            out.push_str(&format!(
                "{:6}b{:6}{:6}{:12}{:12}{:6}{:6}{:12}{:12}\n",
                58,
                1,
                2,
                11,
                values.len() * width,
                0,
                0,
                0,
                0
            ));
            header_records(&mut out, f, i);
            bytes.extend(out.into_bytes());
            for v in &values {
                if double {
                    bytes.extend(v.to_le_bytes());
                } else {
                    bytes.extend((*v as f32).to_le_bytes());
                }
            }
            bytes.extend(b"    -1\n");
        } else {
            out.push_str("    58\n");
            header_records(&mut out, f, i);
            ascii_data(&mut out, f, double);
            out.push_str("    -1\n");
            bytes.extend(out.into_bytes());
        }
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    static BINARY: &[u8] = include_bytes!("../../../tests/data/external/binary8byte.uff");
    static SHORT: &[u8] =
        include_bytes!("../../../tests/data/external/time-history-not-all-columns-filled.uff");
    static PSD: &[u8] = include_bytes!("../../../tests/data/external/sample_dataset58_psd.uff");

    #[test]
    fn binary_double_time_response() {
        let f = read("binary8byte.uff", BINARY).unwrap();
        assert_eq!(f.len(), 1);
        let f = &f[0];
        assert!(f.binary && f.even && f.im.is_none());
        assert_eq!((f.function_type, f.ordinate_type, f.x.len()), (1, 4, 250));
        crate::assert_close!(f.x[1], 0.01, abs = 1e-15);
        crate::assert_close!(f.x[249], 2.49, abs = 1e-12);
        assert_eq!(f.abscissa.data_type, 17);
        assert_eq!(
            (f.numerator.label.as_str(), f.numerator.units.as_str()),
            ("acc (g)", "g")
        );
        // A 5 Hz unit sine, sin(2π·5·t) at t = 0.01 k, to the writer's own
        // rounding (the samples hold single-precision values: 7.4e-6 at most).
        for (t, y) in f.x.iter().zip(&f.re) {
            crate::assert_close!(
                y,
                (2.0 * std::f64::consts::PI * 5.0 * t).sin(),
                abs = 1e-5,
                "{t}: {y}"
            );
        }
    }

    #[test]
    fn ascii_record_with_a_short_last_line() {
        let f = &read("short.uff", SHORT).unwrap()[0];
        assert!(!f.binary && f.even);
        assert_eq!((f.ordinate_type, f.x.len()), (2, 13));
        crate::assert_close!(f.x[12], 12.0 * 5e-5, abs = 1e-15);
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
    fn a_header_claiming_more_points_than_the_file_holds_is_refused_without_reserving_them() {
        // 2^24 points declared in 20 kB: the values reserved are bounded by
        // the bytes left, so this neither allocates gigabytes nor panics.
        let bytes = include_bytes!("../../../tests/data/fuzz/uff-huge-point-count.uff");
        let e = read("huge.uff", bytes).unwrap_err().to_string();
        assert!(
            e.contains("huge.uff") && e.contains("the end of the file after"),
            "{e}"
        );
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

    #[test]
    fn dataset_164_factors_turn_file_units_into_si() {
        // A displacement-per-force FRF (length 1, force −1) in mm/N over Hz,
        // after a dataset 164 declaring millimetres (1000 per metre).
        let mut f = read("short.uff", SHORT).unwrap().remove(0);
        f.numerator.exponents = [1, 0, 0];
        f.denominator.exponents = [0, 1, 0];
        f.ordinate_type = 4; // double, so the text keeps every digit
        let mut bytes = b"    -1\n   164\n         2mm (milli newton)        2\n\
              1.00000000000000000D+03  1.00000000000000000D+00  1.00000000000000000D+00\n\
              2.73150000000000000D+02\n    -1\n"
            .to_vec();
        bytes.extend(write(std::slice::from_ref(&f)).unwrap());
        let g = read("mm.uff", &bytes).unwrap().remove(0);
        assert_eq!(g.si_factors, Some([1000.0, 1.0, 1.0]));
        assert_eq!(g.numerator.exponents, [1, 0, 0]);
        for (a, b) in g.re.iter().zip(&f.re) {
            crate::assert_close!(a * 1000.0, b, abs = 1e-12 * b.abs().max(1e-30), "{a} {b}");
        }
        assert_eq!(g.x, f.x, "a time or frequency axis has no length exponent");
        // A factor that is not positive is refused on its line.
        let bad = String::from_utf8(bytes)
            .unwrap()
            .replacen("1.00000000000000000D+03", "0.0", 1);
        let e = read("mm.uff", bad.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("length factor 0"), "{e}");
    }

    #[test]
    fn written_functions_read_back_as_written() {
        let real: Vec<Function> = [BINARY, SHORT, PSD]
            .iter()
            .flat_map(|b| read("real.uff", b).unwrap())
            .collect();
        let mut all = real.clone();
        // Every layout: each real one in ASCII and binary, single and double.
        for f in &real {
            for binary in [false, true] {
                for double in [false, true] {
                    let complex = f.im.is_some();
                    all.push(Function {
                        binary,
                        ordinate_type: match (complex, double) {
                            (false, false) => 2,
                            (false, true) => 4,
                            (true, false) => 5,
                            (true, true) => 6,
                        },
                        ..f.clone()
                    });
                }
            }
        }
        let bytes = write(&all).unwrap();
        let back = read("written.uff", &bytes).unwrap();
        assert_eq!(back.len(), all.len());
        for (a, b) in back.iter().zip(&all) {
            assert_eq!(
                (a.function_type, a.ordinate_type, a.even, a.binary),
                (b.function_type, b.ordinate_type, b.even, b.binary)
            );
            assert_eq!(
                (&a.ids, &a.response, &a.reference),
                (&b.ids, &b.response, &b.reference)
            );
            assert_eq!(
                (&a.abscissa, &a.numerator, &a.denominator),
                (&b.abscissa, &b.numerator, &b.denominator)
            );
            // Binary is exact at the stated width; ASCII to its fields'
            // digits: 13 significant in `E20.12`, 6 in `E13.5` (one more
            // when positive). The abscissa is `E13.5` in ASCII and in
            // record 7: an even grid's start and step to 7 digits put
            // every line within 1e-6 of the largest abscissa.
            let tol = match (b.binary, matches!(b.ordinate_type, 4 | 6)) {
                (true, true) => 0.0,
                (true, false) => 6e-8,
                (false, true) => 5e-13,
                (false, false) => 5e-6,
            };
            let within = |p: &[f64], q: &[f64], rel: f64, abs: f64| {
                p.len() == q.len()
                    && p.iter()
                        .zip(q)
                        .all(|(u, v)| (u - v).abs() <= rel * v.abs() + abs)
            };
            let top = b.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let x_ok = match (b.even, b.binary) {
                (true, _) => within(&a.x, &b.x, 0.0, 1e-6 * top),
                (false, true) => within(&a.x, &b.x, tol, 0.0),
                (false, false) => within(&a.x, &b.x, 5e-6, 0.0),
            };
            let close = |p: &[f64], q: &[f64]| within(p, q, tol, 1e-300);
            assert!(x_ok, "x, type {} binary {}", b.ordinate_type, b.binary);
            assert!(
                close(&a.re, &b.re),
                "re, type {} binary {}",
                b.ordinate_type,
                b.binary
            );
            assert_eq!(a.im.is_some(), b.im.is_some());
            if let (Some(p), Some(q)) = (&a.im, &b.im) {
                assert!(close(p, q));
            }
        }
        let mut bad = real[0].clone();
        bad.re.pop();
        assert!(
            write(&[bad])
                .unwrap_err()
                .to_string()
                .contains("function 0")
        );
        assert_eq!(fortran_e(-1234.56, 20), " -1.234560000000E+03");
        assert_eq!(fortran_e(0.390625, 13), " 3.906250E-01");
        assert_eq!(fortran_e(-1e-300, 13), " -1.0000E-300");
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
