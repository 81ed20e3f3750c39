//! Reader for HP/Agilent SDF (Standard Data Format) files, revisions 1–3, as
//! saved by the 35670A and 35665A dynamic signal analyzers.
//!
//! Layout facts from Keysight's *Standard Data Format Utilities User's
//! Guide* (P/N 5963-1715), as summarised in the project's formats reference:
//! the file is big-endian, starts with `B\0`, and is a sequence of records
//! each opening with `i16 type, i32 size`. Records are always read by their
//! stated size, never by a fixed struct length (revisions differ), and every
//! offset and size is checked against the file before it is used: a
//! malformed file is an error naming the record and byte, never a panic.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Engineering unit of an axis or channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Unit {
    pub label: String,
    pub factor: f32,
    /// Exponents of mass, length, time, current, temperature, luminous
    /// intensity, mole and plane angle.
    pub exponents: [i8; 8],
}

/// FILE_HDR.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileHeader {
    pub revision: i16,
    /// Instrument code: 2 = HP 35665A, 10 = HP 35670A, …
    pub application: i16,
    pub year: i16,
    /// Month·100 + day.
    pub month_day: i16,
    /// Hour·100 + minute.
    pub hour_minute: i16,
    pub application_version: String,
    pub counts: RecordCounts,
}

/// How many records of each kind FILE_HDR announces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecordCounts {
    pub data: i16,
    pub vector: i16,
    pub channel: i16,
    pub unique: i16,
    pub scan: i16,
    pub xdata: i16,
}

/// MEAS_HDR.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasurementHeader {
    pub block_size: i32,
    pub zoom: bool,
    pub start_index: i16,
    pub stop_index: i16,
    pub average_type: i16,
    pub average_count: i32,
    pub title: String,
    pub center_hz: f64,
    pub span_hz: f64,
    pub sweep_hz: f64,
    /// The kind of measurement. The real 35665A swept-sine file and its
    /// reference decoding say 2 = swept; the project's formats reference
    /// lists "0 FFT, 1 swept", which that file contradicts, so no other
    /// code is interpreted here.
    pub measurement_type: i16,
}

/// The window of a channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// 0 none, 1 Hann, 2 flat top, 3 uniform, 4 force, 5 exponential.
    pub kind: i16,
    pub correction_mode: i16,
    pub bandwidth: f32,
    /// Time constant of an exponential window, s.
    pub time_constant_s: f32,
    pub truncation: f32,
    pub wide_band_correction: f32,
    pub narrow_band_correction: f32,
}

/// CHANNEL_HDR.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelHeader {
    pub label: String,
    pub module_id: String,
    pub serial: String,
    pub window: Window,
    pub range: f32,
    pub overloaded: bool,
    pub engineering_unit: Unit,
    pub volts_per_unit: f32,
    pub scale: f64,
    pub offset: f64,
}

/// VECTOR_HDR: which channels a trace is made of, and their powers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VectorHeader {
    /// Indices into the channel headers; -1 for none.
    pub channels: [i16; 2],
    /// Powers in 48ths: 48 = ^1, -48 = ^-1.
    pub powers: [i16; 2],
}

/// One decoded trace (a vector of a DATA_HDR).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    pub title: String,
    /// 0 frequency, 1 time.
    pub domain: i16,
    /// 0 time, 2 auto-power, 3 cross-power, 4 frequency response, …
    pub data_type: i16,
    pub x_unit: Unit,
    pub y_unit: Unit,
    /// Abscissa of each valid point (Hz or s).
    pub x: Vec<f64>,
    /// Real parts (or the values of a real trace), in engineering units.
    pub re: Vec<f64>,
    /// Imaginary parts, for complex traces.
    pub im: Option<Vec<f64>>,
    pub vector: VectorHeader,
    /// Time constant of an exponential window on any channel of the trace,
    /// s: it adds 1/τ to every mode's decay rate.
    pub exponential_window_s: Option<f64>,
}

/// A whole SDF file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SdfFile {
    pub file: FileHeader,
    pub measurement: MeasurementHeader,
    pub channels: Vec<ChannelHeader>,
    pub traces: Vec<Trace>,
}

/// Bounds-checked big-endian access to one record.
struct Record<'a> {
    file: &'a str,
    kind: &'static str,
    start: usize,
    bytes: &'a [u8],
}

impl<'a> Record<'a> {
    fn at(
        file: &'a str,
        data: &'a [u8],
        start: usize,
        kind: &'static str,
        expected_type: i16,
    ) -> Result<Self> {
        let bad = |found: String, expected: String| {
            Error::data(
                file,
                format!("{kind} record at byte {start}"),
                found,
                expected,
            )
        };
        if start.checked_add(6).is_none_or(|end| end > data.len()) {
            return Err(bad(
                format!("the file ends at byte {}", data.len()),
                "a 6-byte record header".into(),
            ));
        }
        let t = i16::from_be_bytes([data[start], data[start + 1]]);
        let size = i32::from_be_bytes(data[start + 2..start + 6].try_into().expect("4 bytes"));
        if t != expected_type {
            return Err(bad(
                format!("record type {t}"),
                format!("type {expected_type}"),
            ));
        }
        let size = usize::try_from(size).ok().filter(|&s| s >= 6);
        let Some(size) = size.filter(|&s| start + s <= data.len()) else {
            return Err(bad(
                format!(
                    "a record size that runs past the end of the {}-byte file",
                    data.len()
                ),
                "a size within the file".into(),
            ));
        };
        Ok(Record {
            file,
            kind,
            start,
            bytes: &data[start..start + size],
        })
    }

    fn need(&self, off: usize, len: usize) -> Result<&'a [u8]> {
        self.bytes.get(off..off + len).ok_or_else(|| {
            Error::data(
                self.file,
                format!("{} record at byte {}", self.kind, self.start),
                format!("{} bytes", self.bytes.len()),
                format!("a field at offset {off} of {len} bytes"),
            )
        })
    }

    fn array<const N: usize>(&self, off: usize) -> Result<[u8; N]> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.need(off, N)?);
        Ok(out)
    }
    fn i8(&self, off: usize) -> Result<i8> {
        Ok(i8::from_be_bytes(self.array(off)?))
    }
    fn i16(&self, off: usize) -> Result<i16> {
        Ok(i16::from_be_bytes(self.array(off)?))
    }
    fn i32(&self, off: usize) -> Result<i32> {
        Ok(i32::from_be_bytes(self.array(off)?))
    }
    fn f32(&self, off: usize) -> Result<f32> {
        Ok(f32::from_be_bytes(self.array(off)?))
    }
    fn f64(&self, off: usize) -> Result<f64> {
        Ok(f64::from_be_bytes(self.array(off)?))
    }
    /// A fixed-size text field, up to its first NUL, trailing blanks trimmed.
    fn text(&self, off: usize, len: usize) -> Result<String> {
        let raw = self.need(off, len)?;
        let end = raw.iter().position(|&b| b == 0).unwrap_or(len);
        Ok(String::from_utf8_lossy(&raw[..end]).trim_end().to_owned())
    }
    fn unit(&self, off: usize) -> Result<Unit> {
        let mut exponents = [0i8; 8];
        for (i, e) in exponents.iter_mut().enumerate() {
            *e = self.i8(off + 14 + i)?;
        }
        Ok(Unit {
            label: self.text(off, 10)?,
            factor: self.f32(off + 10)?,
            exponents,
        })
    }
}

/// Record types.
const FILE_HDR: i16 = 10;
const MEAS_HDR: i16 = 11;
const DATA_HDR: i16 = 12;
const VECTOR_HDR: i16 = 13;
const CHANNEL_HDR: i16 = 14;
const XDATA: i16 = 16;
const YDATA: i16 = 17;

/// Largest number of points or traces accepted from a header: far above
/// any analyzer's, and small enough that a corrupt count cannot allocate
/// gigabytes before the size checks catch it.
const MAX_POINTS: usize = 1 << 22;

/// Offsets of the `index`-th record of a kind that starts at `first`
/// (records of one kind are contiguous).
fn nth_record<'a>(
    file: &'a str,
    data: &'a [u8],
    first: i32,
    index: usize,
    kind: &'static str,
    t: i16,
) -> Result<Record<'a>> {
    let mut start = usize::try_from(first).map_err(|_| {
        Error::data(
            file,
            "FILE_HDR",
            format!("no {kind} record (offset {first})"),
            format!("a {kind} record"),
        )
    })?;
    for _ in 0..index {
        start += Record::at(file, data, start, kind, t)?.bytes.len();
    }
    Record::at(file, data, start, kind, t)
}

/// Decodes an SDF file from its bytes; `file` names it in errors.
pub fn read(file: &str, data: &[u8]) -> Result<SdfFile> {
    if data.len() < 2 || &data[..2] != b"B\0" {
        let found = data
            .iter()
            .take(2)
            .map(|b| format!("{b:02x}"))
            .collect::<Vec<_>>()
            .join(" ");
        return Err(Error::data(
            file,
            "byte 0",
            format!("magic bytes [{found}]"),
            "an SDF file, which starts with `B\\0`",
        ));
    }
    // Values decode only from bytes present, and count against the
    // file's budget as every reader's do.
    let budget = crate::formats::budget::Budget::for_file(file);
    let fh = Record::at(file, data, 2, "FILE_HDR", FILE_HDR)?;
    let counts = RecordCounts {
        data: fh.i16(24)?,
        vector: fh.i16(26)?,
        channel: fh.i16(28)?,
        unique: fh.i16(30)?,
        scan: fh.i16(32)?,
        xdata: fh.i16(34)?,
    };
    let offset = |i: usize| fh.i32(36 + 4 * i);
    let (data_at, vector_at, channel_at, xdata_at, ydata_at) =
        (offset(0)?, offset(1)?, offset(2)?, offset(5)?, offset(6)?);
    let header = FileHeader {
        revision: fh.i16(6)?,
        application: fh.i16(8)?,
        year: fh.i16(10)?,
        month_day: fh.i16(12)?,
        hour_minute: fh.i16(14)?,
        application_version: fh.text(16, 8)?,
        counts,
    };
    if !(1..=3).contains(&header.revision) {
        return Err(Error::data(
            file,
            "FILE_HDR",
            format!("revision {}", header.revision),
            "SDF revision 1, 2 or 3",
        ));
    }
    let mh = Record::at(file, data, 2 + fh.bytes.len(), "MEAS_HDR", MEAS_HDR)?;
    let measurement = MeasurementHeader {
        block_size: mh.i32(18)?,
        zoom: mh.i16(22)? != 0,
        start_index: mh.i16(24)?,
        stop_index: mh.i16(26)?,
        average_type: mh.i16(28)?,
        average_count: mh.i32(30)?,
        title: mh.text(38, 60)?,
        center_hz: mh.f64(102)?,
        span_hz: mh.f64(110)?,
        sweep_hz: mh.f64(118)?,
        measurement_type: mh.i16(126)?,
    };
    let count = |n: i16, kind: &str| {
        usize::try_from(n)
            .ok()
            .filter(|&n| n <= 4096)
            .ok_or_else(|| {
                Error::data(
                    file,
                    "FILE_HDR",
                    format!("{n} {kind} records"),
                    "a count from 0 to 4096",
                )
            })
    };
    let mut channels = Vec::new();
    for i in 0..count(counts.channel, "CHANNEL_HDR")? {
        let c = nth_record(file, data, channel_at, i, "CHANNEL_HDR", CHANNEL_HDR)?;
        channels.push(ChannelHeader {
            label: c.text(10, 30)?,
            module_id: c.text(40, 12)?,
            serial: c.text(52, 12)?,
            window: Window {
                kind: c.i16(64)?,
                correction_mode: c.i16(66)?,
                bandwidth: c.f32(68)?,
                time_constant_s: c.f32(72)?,
                truncation: c.f32(76)?,
                wide_band_correction: c.f32(80)?,
                narrow_band_correction: c.f32(84)?,
            },
            range: c.f32(94)?,
            overloaded: c.i16(104)? != 0,
            engineering_unit: c.unit(116)?,
            volts_per_unit: c.f32(138)?,
            scale: c.f64(152)?,
            offset: c.f64(160)?,
        });
    }
    let vectors = (0..count(counts.vector, "VECTOR_HDR")?)
        .map(|i| {
            let v = nth_record(file, data, vector_at, i, "VECTOR_HDR", VECTOR_HDR)?;
            Ok(VectorHeader {
                channels: [v.i16(10)?, v.i16(12)?],
                powers: [v.i16(14)?, v.i16(16)?],
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let ydata = nth_record(file, data, ydata_at, 0, "YDATA", YDATA)?;
    let mut y_cursor = 6usize;
    let mut traces = Vec::new();
    let mut xdata_index = 0;
    for d in 0..count(counts.data, "DATA_HDR")? {
        let h = nth_record(file, data, data_at, d, "DATA_HDR", DATA_HDR)?;
        let location = format!("DATA_HDR {d} at byte {}", h.start);
        let bad =
            |found: String, expected: &str| Error::data(file, location.clone(), found, expected);
        let points = usize::try_from(h.i16(30)?)
            .ok()
            .filter(|&p| p > 0 && p <= MAX_POINTS);
        let points = points.ok_or_else(|| {
            bad(
                "a point count that is not positive".into(),
                "at least one point",
            )
        })?;
        let resolution = h.i16(42)?;
        let (x_type, y_type) = (h.i16(44)?, h.i16(48)?);
        let y_per_point = usize::try_from(h.i16(50)?)
            .ok()
            .filter(|&n| (1..=8).contains(&n));
        let y_per_point = y_per_point.ok_or_else(|| {
            bad(
                format!("{} values per point", h.i16(50).unwrap_or(0)),
                "1 to 8",
            )
        })?;
        let complex = h.i16(52)? != 0;
        let first_vector = h.i32(60)?;
        let (rows, cols) = (h.i16(64)?, h.i16(66)?);
        let vector_count = usize::try_from(rows)
            .ok()
            .zip(usize::try_from(cols).ok())
            .map(|(r, c)| r * c)
            .filter(|&n| n > 0 && n <= vectors.len())
            .ok_or_else(|| {
                bad(
                    format!("{rows}×{cols} traces"),
                    "as many traces as there are VECTOR_HDR records",
                )
            })?;
        let (first_x, delta_x) = (h.f64(114)?, h.f64(122)?);
        let x: Vec<f64> = match resolution {
            0 => (0..points).map(|k| first_x + k as f64 * delta_x).collect(),
            1 => (0..points)
                .map(|k| first_x * delta_x.powi(k as i32))
                .collect(),
            2 => {
                let xr = nth_record(file, data, xdata_at, xdata_index, "XDATA", XDATA)?;
                xdata_index += 1;
                let width = match x_type {
                    3 => 4,
                    4 => 8,
                    t => {
                        return Err(bad(
                            format!("x data type {t}"),
                            "3 (f32) or 4 (f64) for stored abscissas",
                        ));
                    }
                };
                (0..points)
                    .map(|k| {
                        if width == 4 {
                            xr.f32(6 + 4 * k).map(f64::from)
                        } else {
                            xr.f64(6 + 8 * k)
                        }
                    })
                    .collect::<Result<_>>()?
            }
            r => {
                return Err(bad(
                    format!("x resolution type {r}"),
                    "0 (linear), 1 (logarithmic) or 2 (stored)",
                ));
            }
        };
        let width = match y_type {
            1 => 2,
            2 => 4,
            3 => 4,
            4 => 8,
            t => {
                return Err(bad(
                    format!("y data type {t}"),
                    "1 (i16), 2 (i32), 3 (f32) or 4 (f64)",
                ));
            }
        };
        let per_point = y_per_point * if complex { 2 } else { 1 };
        for v in 0..vector_count {
            let vector_index = usize::try_from(first_vector)
                .ok()
                .map(|f| f + v)
                .filter(|&i| i < vectors.len());
            let vector = vectors[vector_index.ok_or_else(|| {
                bad(format!("first vector {first_vector}"), "a VECTOR_HDR index")
            })?];
            let channel = |k: usize| {
                usize::try_from(vector.channels[k])
                    .ok()
                    .and_then(|c| channels.get(c))
            };
            // Integers are ADC counts: volts = offset + scale·count.
            let (scale, offset) = match (y_type, channel(0)) {
                (1 | 2, Some(c)) => (c.scale, c.offset),
                _ => (1.0, 0.0),
            };
            // Then to engineering units, channel by channel, to its power.
            let mut eng = 1.0f64;
            for k in 0..2 {
                if let Some(c) = channel(k) {
                    let per =
                        f64::from(c.window.narrow_band_correction) / f64::from(c.volts_per_unit);
                    eng *= per.powf(f64::from(vector.powers[k]) / 48.0);
                }
            }
            if !eng.is_finite() {
                return Err(bad(
                    format!("an engineering-unit factor {eng}"),
                    "channels with finite, non-zero volts per unit",
                ));
            }
            let value = |i: usize| -> Result<f64> {
                let off = y_cursor + i * width;
                let raw = match y_type {
                    1 => f64::from(ydata.i16(off)?),
                    2 => f64::from(ydata.i32(off)?),
                    3 => f64::from(ydata.f32(off)?),
                    _ => ydata.f64(off)?,
                };
                Ok((offset + scale * raw) * eng)
            };
            budget.values(points * (1 + usize::from(complex)), || {
                format!("{points} points of a trace")
            })?;
            let mut re = Vec::with_capacity(points);
            let mut im = complex.then(|| Vec::with_capacity(points));
            for p in 0..points {
                let base = p * per_point;
                re.push(value(base)?);
                if let Some(im) = im.as_mut() {
                    im.push(value(base + 1)?);
                }
            }
            y_cursor += points * per_point * width;
            let time_constant = [0, 1]
                .iter()
                .filter_map(|&k| channel(k))
                .find(|c| c.window.kind == 5 && c.window.time_constant_s > 0.0)
                .map(|c| f64::from(c.window.time_constant_s));
            traces.push(Trace {
                title: h.text(10, 16)?,
                domain: h.i16(26)?,
                data_type: h.i16(28)?,
                x_unit: h.unit(68)?,
                y_unit: h.unit(92)?,
                x: x.clone(),
                re,
                im,
                vector,
                exponential_window_s: time_constant,
            });
        }
    }
    // Only the displayed lines of a frequency-domain measurement are valid
    // (e.g. 0..=1600 of 2049 stored points for a 1600-line FFT).
    let (lo, hi) = (measurement.start_index, measurement.stop_index);
    for t in traces.iter_mut().filter(|t| t.domain == 0) {
        if let (Ok(lo), Ok(hi)) = (usize::try_from(lo), usize::try_from(hi))
            && lo <= hi
            && hi < t.x.len()
        {
            t.x = t.x[lo..=hi].to_vec();
            t.re = t.re[lo..=hi].to_vec();
            if let Some(im) = t.im.as_mut() {
                *im = im[lo..=hi].to_vec();
            }
        }
    }
    Ok(SdfFile {
        file: header,
        measurement,
        channels,
        traces,
    })
}

/// How a writer encodes each trace's abscissa.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Abscissa {
    /// `x_k = x₀ + k·Δx` (an FFT measurement).
    Linear,
    /// `x_k = x₀·r^k` (a logarithmic swept sine).
    Logarithmic,
    /// Every `x` stored in an XDATA record.
    Stored,
}

/// Big-endian record builder for [`write`]: a zeroed record of a stated
/// size with its type and size already in place.
struct Out(Vec<u8>);

impl Out {
    fn record(kind: i16, size: usize) -> Self {
        let mut b = vec![0u8; size];
        b[..2].copy_from_slice(&kind.to_be_bytes());
        b[2..6].copy_from_slice(&(size as i32).to_be_bytes());
        Out(b)
    }
    fn put(&mut self, off: usize, bytes: &[u8]) {
        self.0[off..off + bytes.len()].copy_from_slice(bytes);
    }
    fn i16(&mut self, off: usize, v: i16) {
        self.put(off, &v.to_be_bytes());
    }
    fn i32(&mut self, off: usize, v: i32) {
        self.put(off, &v.to_be_bytes());
    }
    fn f32(&mut self, off: usize, v: f32) {
        self.put(off, &v.to_be_bytes());
    }
    fn f64(&mut self, off: usize, v: f64) {
        self.put(off, &v.to_be_bytes());
    }
    /// A fixed-size text field, NUL-padded; longer text is cut.
    fn text(&mut self, off: usize, len: usize, v: &str) {
        let b = v.as_bytes();
        let n = b.len().min(len);
        self.put(off, &b[..n]);
    }
    fn unit(&mut self, off: usize, u: &Unit) {
        self.text(off, 10, &u.label);
        self.f32(off + 10, u.factor);
        for (i, e) in u.exponents.iter().enumerate() {
            self.put(off + 14 + i, &e.to_be_bytes());
        }
    }
}

/// Encodes `sdf` as an SDF revision 3 file (the layout the 35670A writes),
/// values as f32 (as the analyzers store them) or f64, every trace with one
/// abscissa encoding. Reading the bytes
/// back with [`read`] gives `sdf` again (abscissas to rounding for the
/// linear and logarithmic encodings, which store only `x₀` and a step).
///
/// Only the fields [`read`] interprets are written; the others are zero.
/// Fails, naming the trace, when a trace's abscissa does not follow the
/// requested encoding or the traces do not fit the format (more than
/// 32767 points, traces of different lengths in one measurement).
pub fn write(sdf: &SdfFile, abscissa: Abscissa, single_precision: bool) -> Result<Vec<u8>> {
    let width = if single_precision { 4 } else { 8 };
    let bad = |t: usize, found: String, expected: &str| {
        Error::data("SDF output", format!("trace {t}"), found, expected)
    };
    let n_traces = sdf.traces.len();
    let points = sdf.traces.first().map_or(0, |t| t.x.len());
    if n_traces == 0 || points == 0 {
        return Err(bad(0, "no points".into(), "at least one trace with points"));
    }
    for (i, t) in sdf.traces.iter().enumerate() {
        let lengths_agree = t.re.len() == points
            && t.x.len() == points
            && t.im.as_ref().is_none_or(|im| im.len() == points);
        if !lengths_agree || points > i16::MAX as usize {
            return Err(bad(
                i,
                format!("{} points", t.x.len()),
                "the same number of points in every trace and its values, at most 32767",
            ));
        }
        if t.vector
            .channels
            .iter()
            .any(|&c| c >= 0 && c as usize >= sdf.channels.len())
        {
            return Err(bad(
                i,
                format!("channels {:?}", t.vector.channels),
                "indices of channels in the file",
            ));
        }
    }
    // Steps of the linear or logarithmic abscissa, checked against every x.
    let mut steps = Vec::with_capacity(n_traces);
    for (i, t) in sdf.traces.iter().enumerate() {
        let (x0, last, n1) = (t.x[0], t.x[points - 1], (points - 1).max(1) as f64);
        let (step, resolution) = match abscissa {
            Abscissa::Linear => ((last - x0) / n1, 0i16),
            Abscissa::Logarithmic => ((last / x0).powf(1.0 / n1), 1),
            Abscissa::Stored => (0.0, 2),
        };
        let at = |k: usize| match abscissa {
            Abscissa::Linear => x0 + k as f64 * step,
            Abscissa::Logarithmic => x0 * step.powi(k as i32),
            Abscissa::Stored => t.x[k],
        };
        let scale = t.x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if let Some(k) = (0..points).find(|&k| {
            let d = (at(k) - t.x[k]).abs();
            d.is_nan() || d > 1e-9 * scale
        }) {
            return Err(bad(
                i,
                format!("x[{k}] = {} off the grid ({})", t.x[k], at(k)),
                "an abscissa that follows the requested encoding",
            ));
        }
        steps.push((step, resolution));
    }
    const FILE: usize = 80;
    const MEAS: usize = 156;
    const DATA: usize = 148;
    const VECTOR: usize = 18;
    const CHANNEL: usize = 212;
    let stored = abscissa == Abscissa::Stored;
    let data_at = 2 + FILE + MEAS;
    let vector_at = data_at + n_traces * DATA;
    let channel_at = vector_at + n_traces * VECTOR;
    let xdata_at = channel_at + sdf.channels.len() * CHANNEL;
    let ydata_at = xdata_at
        + if stored {
            n_traces * (6 + 8 * points)
        } else {
            0
        };

    let mut out = b"B\0".to_vec();
    let f = &sdf.file;
    let mut r = Out::record(FILE_HDR, FILE);
    r.i16(6, 3);
    r.i16(8, f.application);
    r.i16(10, f.year);
    r.i16(12, f.month_day);
    r.i16(14, f.hour_minute);
    r.text(16, 8, &f.application_version);
    let counts = [
        n_traces,
        n_traces,
        sdf.channels.len(),
        0,
        0,
        if stored { n_traces } else { 0 },
    ];
    for (i, c) in counts.iter().enumerate() {
        r.i16(24 + 2 * i, *c as i16);
    }
    let offsets = [
        data_at as i32,
        vector_at as i32,
        if sdf.channels.is_empty() {
            -1
        } else {
            channel_at as i32
        },
        -1,
        -1,
        if stored { xdata_at as i32 } else { -1 },
        ydata_at as i32,
    ];
    for (i, o) in offsets.iter().enumerate() {
        r.i32(36 + 4 * i, *o);
    }
    r.i16(64, 0);
    r.i32(66, -1);
    r.i16(70, 0);
    r.i32(72, -1);
    out.extend(r.0);

    let m = &sdf.measurement;
    let mut r = Out::record(MEAS_HDR, MEAS);
    r.i32(18, m.block_size);
    r.i16(22, i16::from(m.zoom));
    r.i16(24, 0);
    r.i16(26, (points - 1) as i16);
    r.i16(28, m.average_type);
    r.i32(30, m.average_count);
    r.text(38, 60, &m.title);
    r.f64(102, m.center_hz);
    r.f64(110, m.span_hz);
    r.f64(118, m.sweep_hz);
    r.i16(126, m.measurement_type);
    out.extend(r.0);

    for (i, t) in sdf.traces.iter().enumerate() {
        let mut r = Out::record(DATA_HDR, DATA);
        r.text(10, 16, &t.title);
        r.i16(26, t.domain);
        r.i16(28, t.data_type);
        r.i16(30, points as i16);
        r.i16(32, (points - 1) as i16);
        r.i16(42, steps[i].1);
        r.i16(44, if stored { 4 } else { 0 });
        r.i16(46, 1);
        r.i16(48, if single_precision { 3 } else { 4 });
        r.i16(50, 1);
        r.i16(52, i16::from(t.im.is_some()));
        r.i32(60, i as i32);
        r.i16(64, 1);
        r.i16(66, 1);
        r.unit(68, &t.x_unit);
        r.unit(92, &t.y_unit);
        r.f64(114, t.x[0]);
        r.f64(122, steps[i].0);
        out.extend(r.0);
    }
    for t in &sdf.traces {
        let mut r = Out::record(VECTOR_HDR, VECTOR);
        r.i16(10, t.vector.channels[0]);
        r.i16(12, t.vector.channels[1]);
        r.i16(14, t.vector.powers[0]);
        r.i16(16, t.vector.powers[1]);
        out.extend(r.0);
    }
    for c in &sdf.channels {
        let mut r = Out::record(CHANNEL_HDR, CHANNEL);
        r.text(10, 30, &c.label);
        r.text(40, 12, &c.module_id);
        r.text(52, 12, &c.serial);
        let w = &c.window;
        r.i16(64, w.kind);
        r.i16(66, w.correction_mode);
        r.f32(68, w.bandwidth);
        r.f32(72, w.time_constant_s);
        r.f32(76, w.truncation);
        r.f32(80, w.wide_band_correction);
        r.f32(84, w.narrow_band_correction);
        r.f32(94, c.range);
        r.i16(104, i16::from(c.overloaded));
        r.unit(116, &c.engineering_unit);
        r.f32(138, c.volts_per_unit);
        r.f64(152, c.scale);
        r.f64(160, c.offset);
        out.extend(r.0);
    }
    if stored {
        for t in &sdf.traces {
            let mut r = Out::record(XDATA, 6 + 8 * points);
            for (k, x) in t.x.iter().enumerate() {
                r.f64(6 + 8 * k, *x);
            }
            out.extend(r.0);
        }
    }
    let per_trace = |t: &Trace| points * if t.im.is_some() { 2 } else { 1 };
    let values: usize = sdf.traces.iter().map(per_trace).sum();
    let mut r = Out::record(YDATA, 6 + width * values);
    let mut at = 6;
    for (i, t) in sdf.traces.iter().enumerate() {
        // The reader multiplies by each channel's (correction/volts-per-unit)
        // to its power; store the values divided by the same factor.
        let mut eng = 1.0f64;
        for k in 0..2 {
            if let Some(c) = usize::try_from(t.vector.channels[k])
                .ok()
                .and_then(|c| sdf.channels.get(c))
            {
                let per = f64::from(c.window.narrow_band_correction) / f64::from(c.volts_per_unit);
                eng *= per.powf(f64::from(t.vector.powers[k]) / 48.0);
            }
        }
        if !(eng.is_finite() && eng != 0.0) {
            return Err(bad(
                i,
                format!("an engineering-unit factor {eng}"),
                "channels with finite, non-zero corrections and volts per unit",
            ));
        }
        let mut put = |v: f64| {
            if single_precision {
                r.f32(at, v as f32);
            } else {
                r.f64(at, v);
            }
            at += width;
        };
        for k in 0..points {
            put(t.re[k] / eng);
            if let Some(im) = &t.im {
                put(im[k] / eng);
            }
        }
    }
    out.extend(r.0);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    static HP35665A: &[u8] = include_bytes!("../../../tests/data/external/HP35665A.DAT");
    static HP35665A_JSON: &str = include_str!("../../../tests/data/external/hp35665A.json");

    #[test]
    fn real_35665a_file_matches_its_reference_headers() {
        let f = read("HP35665A.DAT", HP35665A).unwrap();
        let j: serde_json::Value = serde_json::from_str(HP35665A_JSON).unwrap();
        let fh = &j["file_hdr"];
        assert_eq!(f.file.revision as i64, fh["sdf_revision"]);
        assert_eq!(f.file.application, 2, "HP 35665A");
        assert_eq!(f.file.application_version, fh["application_version"]);
        assert_eq!(
            (f.file.year, f.file.month_day, f.file.hour_minute),
            (2020, 111, 1602)
        );
        assert_eq!(f.file.counts.channel as i64, fh["num_channel_hdr_records"]);
        let mh = &j["meas_hdr"];
        assert_eq!(f.measurement.block_size as i64, mh["block_size"]);
        assert_eq!(f.measurement.zoom, mh["zoom_mode_on"].as_bool().unwrap());
        assert_eq!(f.measurement.center_hz, mh["center_freq"]);
        assert_eq!(f.measurement.span_hz, mh["span_freq"]);
        assert_eq!(
            f.measurement.measurement_type, 2,
            "swept, as the reference decoding says"
        );
        assert_eq!(
            (f.measurement.start_index, f.measurement.stop_index),
            (0, 400)
        );
        for (c, jc) in f.channels.iter().zip(j["channel_hdr"].as_array().unwrap()) {
            assert_eq!(c.label, jc["channel_label"]);
            assert_eq!(c.module_id, jc["module_id"]);
            assert_eq!(c.serial, jc["serial_number"]);
            assert_eq!(f64::from(c.range), jc["range"]);
            assert_eq!(c.engineering_unit.label, jc["eng_unit"]["label"]);
            assert_eq!(c.engineering_unit.exponents[..3], [2, 4, -6]);
            assert_eq!(
                f64::from(c.window.narrow_band_correction),
                jc["window"]["narrow_band_corr"]
            );
        }
        assert_eq!(f.traces.len(), 1);
        let t = &f.traces[0];
        let dh = &j["data_hdr"][0];
        assert_eq!(t.title, dh["data_title"]);
        assert_eq!((t.domain, t.data_type), (0, 4));
        assert_eq!(t.x_unit.label, "Hz");
        assert_eq!(f64::from(t.x_unit.factor), dh["xunit"]["factor"]);
        assert_eq!(t.vector.channels, [1, 0]);
        assert_eq!(t.vector.powers, [48, -48]);
        assert_eq!(t.x.len(), 401);
        let im = t.im.as_ref().unwrap();
        assert_eq!((t.re.len(), im.len()), (401, 401));
        assert_eq!(t.x[0], 20.0);
        crate::assert_close!(t.x[400], 20_000.0, rel = 1e-9, "{}", t.x[400]);
        // "A band-pass shaped response, peak about +7.4 dB near 1 kHz."
        let db: Vec<f64> =
            t.re.iter()
                .zip(im)
                .map(|(r, i)| 10.0 * (r * r + i * i).log10())
                .collect();
        let (k, peak) = db
            .iter()
            .enumerate()
            .fold((0, f64::MIN), |a, (k, &v)| if v > a.1 { (k, v) } else { a });
        crate::assert_close!(peak, 7.4, abs = 0.2, "peak {peak} dB");
        assert!((600.0..1600.0).contains(&t.x[k]), "peak at {} Hz", t.x[k]);
        assert!(db[0] < peak - 10.0 && db[400] < peak - 10.0, "band-pass");
        assert_eq!(t.exponential_window_s, None);
    }

    fn err(bytes: &[u8]) -> String {
        read("x.dat", bytes).unwrap_err().to_string()
    }

    #[test]
    fn malformed_files_are_refused_with_the_place() {
        assert!(err(b"").contains("magic bytes []"));
        assert!(err(b"PK\x03\x04").contains("magic bytes [50 4b]"));
        // Truncated in the middle of the data.
        let e = err(&HP35665A[..3000]);
        assert!(
            e.contains("YDATA record at byte 1304") && e.contains("runs past the end"),
            "{e}"
        );
        // A record size past the end of the file.
        let mut bad = HP35665A.to_vec();
        bad[206 + 2..206 + 6].copy_from_slice(&100_000i32.to_be_bytes());
        assert!(
            err(&bad).contains("DATA_HDR record at byte 206"),
            "{}",
            err(&bad)
        );
        // A wrong record type where a channel header should be.
        let mut bad = HP35665A.to_vec();
        bad[358..360].copy_from_slice(&99i16.to_be_bytes());
        assert!(err(&bad).contains("found record type 99"), "{}", err(&bad));
        // An unknown y data type.
        let mut bad = HP35665A.to_vec();
        bad[206 + 48..206 + 50].copy_from_slice(&9i16.to_be_bytes());
        assert!(err(&bad).contains("y data type 9"), "{}", err(&bad));
    }

    #[test]
    fn integer_data_are_scaled_to_volts_then_units() {
        // Rewrite the real file's float data as i16 counts with a channel
        // scale of 1e-3 V per count and offset 0.5 V.
        let mut f = HP35665A.to_vec();
        f[206 + 48..206 + 50].copy_from_slice(&1i16.to_be_bytes());
        f[206 + 52..206 + 54].copy_from_slice(&0i16.to_be_bytes()); // real
        let chan1 = 358 + 192; // the vector's first channel is channel 1
        f[chan1 + 152..chan1 + 160].copy_from_slice(&1e-3f64.to_be_bytes());
        f[chan1 + 160..chan1 + 168].copy_from_slice(&0.5f64.to_be_bytes());
        for k in 0..401 {
            let at = 1304 + 6 + 2 * k;
            f[at..at + 2].copy_from_slice(&(k as i16 - 200).to_be_bytes());
        }
        let t = &read("x.dat", &f).unwrap().traces[0];
        assert!(t.im.is_none());
        crate::assert_close!(t.re[0], 0.5 - 0.2, abs = 1e-12);
        crate::assert_close!(t.re[400], 0.7, abs = 1e-12);
    }

    #[test]
    fn written_files_read_back_as_written() {
        let real = read("HP35665A.DAT", HP35665A).unwrap();
        for abscissa in [Abscissa::Logarithmic, Abscissa::Stored] {
            let bytes = write(&real, abscissa, false).unwrap();
            let back = read("written.dat", &bytes).unwrap();
            assert_eq!(back.file.revision, 3);
            assert_eq!(back.channels, real.channels);
            assert_eq!(back.measurement.title, real.measurement.title);
            let (a, b) = (&back.traces[0], &real.traces[0]);
            assert_eq!(
                (a.title.as_str(), a.vector, a.im.is_some()),
                (b.title.as_str(), b.vector, true)
            );
            for k in 0..b.x.len() {
                let tol = if abscissa == Abscissa::Stored {
                    0.0
                } else {
                    1e-12 * b.x[k]
                };
                crate::assert_close!(a.x[k], b.x[k], abs = tol, "x[{k}]");
                crate::assert_close!(a.re[k], b.re[k], abs = 4.0 * f64::EPSILON * b.re[k].abs());
            }
        }
        // A linear grid, real values, several traces and channel scaling.
        let mut lin = real.clone();
        lin.channels[0].volts_per_unit = 0.25;
        let x: Vec<f64> = (0..801).map(|k| 2.5 * k as f64).collect();
        let t0 = Trace {
            x: x.clone(),
            re: x.iter().map(|v| v.sin()).collect(),
            im: None,
            ..real.traces[0].clone()
        };
        let t1 = Trace {
            x: x.clone(),
            re: x.iter().map(|v| v.cos()).collect(),
            im: Some(x.iter().map(|v| 1e-3 * v).collect()),
            vector: VectorHeader {
                channels: [0, -1],
                powers: [96, 0],
            },
            ..real.traces[0].clone()
        };
        lin.traces = vec![t0, t1];
        let back = read("lin.dat", &write(&lin, Abscissa::Linear, false).unwrap()).unwrap();
        assert_eq!(back.traces.len(), 2);
        for (a, b) in back.traces.iter().zip(&lin.traces) {
            assert_eq!(a.x.len(), 801);
            for (p, q) in a.x.iter().zip(&b.x) {
                crate::assert_close!(p, q, abs = 1e-12 * 2000.0);
            }
            for (p, q) in a.re.iter().zip(&b.re) {
                crate::assert_close!(p, q, eps_n = 4, scale = q.abs().max(1.0));
            }
            assert_eq!(a.im.is_some(), b.im.is_some());
        }
        // Single precision, as the instruments store data: to f32 rounding.
        let back = read("f32.dat", &write(&real, Abscissa::Stored, true).unwrap()).unwrap();
        let (a, b) = (&back.traces[0], &real.traces[0]);
        for (p, q) in a.re.iter().zip(&b.re) {
            crate::assert_close!(p, q, rel = 6e-8);
        }
        // An abscissa that is not linear is refused, not silently resampled.
        let e = write(&real, Abscissa::Linear, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("trace 0") && e.contains("off the grid"), "{e}");
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
            let _ = read("x.dat", &bytes);
        }

        #[test]
        fn corrupted_real_files_never_panic(at in 0usize..4518, value in any::<u8>(), cut in 0usize..4518) {
            let mut b = HP35665A.to_vec();
            b[at] = value;
            b.truncate(cut.max(at + 1));
            let _ = read("x.dat", &b);
        }
    }
}
