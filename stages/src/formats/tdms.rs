//! NI TDMS files, read after NI's *TDMS File Format Internal Structure*.
//!
//! A file is a run of segments. Each has a 28-byte lead-in (`TDSm`, a
//! table-of-contents mask, always little-endian, then the version and the
//! offsets of the next segment and of the raw data in the byte order the
//! mask's `kTocBigEndian` says, as npTDMS reads them), then meta data and
//! raw data in that same order. Meta data are incremental: a segment
//! without `kTocNewObjList` keeps the previous segment's object list and
//! only adds objects or changes some of their properties or raw-data
//! indices; an index of `0` means "as in the previous segment" and
//! `0xFFFFFFFF` "no data here". Raw data are whole chunks of every listed
//! channel's values in turn (or interleaved sample by sample), repeated
//! until the segment ends. A segment whose next-segment offset is all ones
//! was still being written when the writer stopped: its data run to the
//! end of the file.
//!
//! Why a reader of our own: the `tdms` crate (0.3) runs out of memory on
//! LabVIEW SignalExpress's `Digital_Input.tdms` and reads paths only;
//! `tdms-rs` (2.0) reads paths only and gets NI's own incremental
//! meta-data examples wrong (6 values of a channel that has 9 after step
//! 3; an int32 channel added in step 6 read as an empty double). Both were
//! checked against the files in `tests/data/external/`.
//!
//! DAQmx raw data (format-changing scalers) are refused with a message:
//! they need the scaling information of the DAQmx task, and the
//! acquisition can save scaled values instead. Nothing is allocated from a
//! declared count: values are decoded only from bytes that are present,
//! and charged to the file's [`Budget`] with every visit of a channel in
//! a segment's raw data (an object list carried into many small segments
//! is work without bytes). Objects, their properties, the segment's
//! list and the groups are found by index, so the time is linear in the
//! file however many there are.

use crate::error::{Error, Result};
use crate::formats::budget::Budget;
use crate::formats::bytes::{ByteCursor, text};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// A property value, as the file types it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PropertyValue {
    Text(String),
    /// Every numeric type (integers exactly up to 2⁵³).
    Number(f64),
    Bool(bool),
    /// A timestamp, s since 1904-01-01 00:00 UTC (LabVIEW's epoch).
    Time(f64),
}

impl std::fmt::Display for PropertyValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PropertyValue::Text(s) => write!(f, "{s:?}"),
            PropertyValue::Number(x) => write!(f, "{x}"),
            PropertyValue::Bool(b) => write!(f, "{b}"),
            PropertyValue::Time(t) => f.write_str(&utc(*t)),
        }
    }
}

/// A LabVIEW time (s since 1904-01-01 UTC) as ISO 8601, to the
/// microsecond; days to a civil date by Hinnant's `civil_from_days`.
pub fn utc(labview_s: f64) -> String {
    const UNIX_FROM_1904_S: f64 = 2_082_844_800.0;
    let micros = ((labview_s - UNIX_FROM_1904_S) * 1e6).round();
    if !micros.is_finite() || micros.abs() > 1e17 {
        return format!("{labview_s} s after 1904-01-01 UTC");
    }
    let micros = micros as i64;
    let (days, of_day) = (
        micros.div_euclid(86_400_000_000),
        micros.rem_euclid(86_400_000_000),
    );
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let s = of_day / 1_000_000;
    let frac = of_day % 1_000_000;
    let time = format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60);
    let frac = if frac == 0 {
        String::new()
    } else {
        format!(".{frac:06}")
    };
    format!("{year:04}-{month:02}-{day:02}T{time}{frac}Z")
}

/// A channel's values: every numeric and boolean type as `f64`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ChannelValues {
    Real(Vec<f64>),
    Complex {
        re: Vec<f64>,
        im: Vec<f64>,
    },
    Text(Vec<String>),
    /// s since 1904-01-01 00:00 UTC.
    Time(Vec<f64>),
}

impl ChannelValues {
    pub fn len(&self) -> usize {
        match self {
            ChannelValues::Real(v) | ChannelValues::Time(v) => v.len(),
            ChannelValues::Complex { re, .. } => re.len(),
            ChannelValues::Text(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TdmsChannel {
    pub name: String,
    /// The TDMS data type's name (`I32`, `DoubleFloat`, …).
    pub data_type: String,
    pub properties: Vec<(String, PropertyValue)>,
    pub values: ChannelValues,
}

impl TdmsChannel {
    pub fn property(&self, name: &str) -> Option<&PropertyValue> {
        find(&self.properties, name)
    }

    /// A numeric property.
    pub fn number(&self, name: &str) -> Option<f64> {
        match self.property(name) {
            Some(PropertyValue::Number(x)) => Some(*x),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TdmsGroup {
    pub name: String,
    pub properties: Vec<(String, PropertyValue)>,
    pub channels: Vec<TdmsChannel>,
}

impl TdmsGroup {
    pub fn property(&self, name: &str) -> Option<&PropertyValue> {
        find(&self.properties, name)
    }
}

/// A parsed `.tdms` file: the file's properties, its groups in the order
/// they first appear, each with its channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TdmsFile {
    pub properties: Vec<(String, PropertyValue)>,
    pub groups: Vec<TdmsGroup>,
    pub segments: usize,
}

fn find<'a>(props: &'a [(String, PropertyValue)], name: &str) -> Option<&'a PropertyValue> {
    props.iter().find(|(n, _)| n == name).map(|(_, v)| v)
}

const LEAD_IN: usize = 28;
const TOC_META_DATA: u32 = 1 << 1;
const TOC_NEW_OBJ_LIST: u32 = 1 << 2;
const TOC_RAW_DATA: u32 = 1 << 3;
const TOC_INTERLEAVED: u32 = 1 << 5;
const TOC_BIG_ENDIAN: u32 = 1 << 6;
const TOC_DAQMX_RAW: u32 = 1 << 7;
const NO_RAW_DATA: u32 = 0xFFFF_FFFF;
const SAME_AS_BEFORE: u32 = 0;
/// The raw-data index lengths NI reserves for DAQmx data: the
/// format-changing scaler and the digital-line scaler.
const DAQMX_INDICES: [u32; 2] = [0x6912_0000, 0x6913_0000];

/// The TDMS data types (NI's `tdsDataType`).
#[derive(Debug, Clone, Copy, PartialEq)]
enum DataType {
    Void,
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    SingleFloat,
    DoubleFloat,
    ExtendedFloat,
    String,
    Boolean,
    TimeStamp,
    ComplexSingle,
    ComplexDouble,
}

impl DataType {
    fn from_code(code: u32) -> Option<DataType> {
        use DataType::*;
        Some(match code {
            0x00 => Void,
            0x01 => I8,
            0x02 => I16,
            0x03 => I32,
            0x04 => I64,
            0x05 => U8,
            0x06 => U16,
            0x07 => U32,
            0x08 => U64,
            0x09 | 0x19 => SingleFloat,
            0x0A | 0x1A => DoubleFloat,
            0x0B | 0x1B => ExtendedFloat,
            0x20 => String,
            0x21 => Boolean,
            0x44 => TimeStamp,
            0x0008_000C => ComplexSingle,
            0x0010_000D => ComplexDouble,
            _ => return None,
        })
    }

    /// Bytes per value; `None` for strings (variable) and void.
    fn size(self) -> Option<usize> {
        use DataType::*;
        match self {
            I8 | U8 | Boolean => Some(1),
            I16 | U16 => Some(2),
            I32 | U32 | SingleFloat => Some(4),
            I64 | U64 | DoubleFloat | ComplexSingle => Some(8),
            ExtendedFloat | TimeStamp | ComplexDouble => Some(16),
            String | Void => None,
        }
    }

    fn name(self) -> String {
        format!("{self:?}")
    }
}

/// A channel's raw-data index in one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RawIndex {
    data_type: DataType,
    values: u64,
    /// Total bytes of a string channel's values (offsets and text).
    string_bytes: u64,
}

impl RawIndex {
    fn bytes(&self) -> Option<u64> {
        match self.data_type.size() {
            Some(s) => self.values.checked_mul(s as u64),
            None => Some(self.string_bytes),
        }
    }
}

/// What the reader knows of one object (the file, a group or a channel)
/// across segments.
#[derive(Debug, Default)]
struct Object {
    path: String,
    properties: Vec<(String, PropertyValue)>,
    /// Each property's place in `properties`, by name.
    property_at: HashMap<String, usize>,
    data_type: Option<DataType>,
    last_index: Option<RawIndex>,
    values: Option<ChannelValues>,
}

impl Object {
    /// Appends `v`, of the object's type.
    fn push(&mut self, v: Value) {
        let values = self.values.get_or_insert_with(|| match &v {
            Value::Real(_) => ChannelValues::Real(Vec::new()),
            Value::Complex(..) => ChannelValues::Complex {
                re: Vec::new(),
                im: Vec::new(),
            },
            Value::Text(_) => ChannelValues::Text(Vec::new()),
            Value::Time(_) => ChannelValues::Time(Vec::new()),
        });
        match (values, v) {
            (ChannelValues::Real(r), Value::Real(x)) | (ChannelValues::Time(r), Value::Time(x)) => {
                r.push(x);
            }
            (ChannelValues::Complex { re, im }, Value::Complex(a, b)) => {
                re.push(a);
                im.push(b);
            }
            (ChannelValues::Text(t), Value::Text(x)) => t.push(x),
            // The type is checked to be the same in every segment.
            _ => {}
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Value {
    Real(f64),
    Complex(f64, f64),
    Text(String),
    Time(f64),
}

/// The reader's state between segments.
#[derive(Default)]
struct State {
    objects: Vec<Object>,
    by_path: HashMap<String, usize>,
    /// The segment's objects in raw-data order, with their index in it
    /// (`None`: no data in this segment).
    list: Vec<(usize, Option<RawIndex>)>,
    /// Each listed object's place in `list`.
    list_at: HashMap<usize, usize>,
}

impl State {
    fn clear_list(&mut self) {
        self.list.clear();
        self.list_at.clear();
    }
}

/// Parses `bytes`, naming `file` in errors, within the process's budget.
pub fn read(file: &str, bytes: &[u8]) -> Result<TdmsFile> {
    read_within(file, bytes, &Budget::for_file(file))
}

/// Parses `bytes` within `budget`.
pub fn read_within(file: &str, bytes: &[u8], budget: &Budget) -> Result<TdmsFile> {
    let mut state = State::default();
    let mut c = ByteCursor::new(file, bytes);
    let mut segments = 0;
    if bytes.starts_with(b"TDSh") {
        return Err(c.error(
            "\"TDSh\", a TDMS index file",
            "the .tdms file itself (its .tdms_index only repeats its meta data)",
        ));
    }
    while c.remaining() > 0 {
        segment(&mut c, &mut state, budget)?;
        segments += 1;
    }
    if segments == 0 {
        return Err(c.error("an empty file", "a TDMS segment (\"TDSm\")"));
    }
    Ok(assemble(state, segments))
}

/// Reads the segment at the cursor and leaves the cursor after it.
fn segment(c: &mut ByteCursor, state: &mut State, budget: &Budget) -> Result<()> {
    let start = c.pos();
    c.big_endian = false;
    if c.remaining() < LEAD_IN {
        return Err(c.error(
            format!("{} bytes after the last segment", c.remaining()),
            "a segment lead-in of 28 bytes (a truncated file?)",
        ));
    }
    let tag = c.take(4)?;
    if tag != b"TDSm" {
        return Err(Error::data(
            c.file(),
            c.place(start),
            format!("{:?}", text(tag)),
            "\"TDSm\", the tag of a TDMS segment",
        ));
    }
    // The mask is little-endian in every segment; the rest of the
    // segment, the lead-in's version and offsets included, is in the byte
    // order it names (a big-endian writer's 4713 reads as 1762787328
    // otherwise).
    let toc = c.u32()?;
    c.big_endian = toc & TOC_BIG_ENDIAN != 0;
    let version = c.u32()?;
    if version != 4712 && version != 4713 {
        return Err(Error::data(
            c.file(),
            c.place(start + 8),
            format!("version {version}"),
            "TDMS version 4712 or 4713",
        ));
    }
    let next = c.u64()?;
    let raw = c.u64()?;
    let body = start + LEAD_IN;
    let end = if next == u64::MAX {
        // The writer stopped in this segment: its data run to the end.
        c.len()
    } else {
        body.checked_add(c.length(next, "segment")?)
            .ok_or_else(|| c.error("a segment length that overflows", "a segment in the file"))?
    };
    if raw > (end - body) as u64 {
        return Err(Error::data(
            c.file(),
            c.place(start + 20),
            format!("raw data at {raw} bytes into a segment of {}", end - body),
            "raw data within their segment",
        ));
    }
    let raw_start = body + raw as usize;
    if toc & TOC_DAQMX_RAW != 0 {
        return Err(daqmx(c, start));
    }
    if toc & TOC_META_DATA != 0 {
        let mut meta = ByteCursor::within(
            c.file(),
            &c.bytes()[..raw_start],
            String::new(),
            c.big_endian,
        );
        meta.seek(body)?;
        meta_data(&mut meta, state, toc & TOC_NEW_OBJ_LIST != 0)?;
    } else if toc & TOC_NEW_OBJ_LIST != 0 {
        state.clear_list();
    }
    if toc & TOC_RAW_DATA != 0 {
        let mut data = ByteCursor::within(c.file(), &c.bytes()[..end], String::new(), c.big_endian);
        data.seek(raw_start)?;
        raw_data(&mut data, state, toc & TOC_INTERLEAVED != 0, budget)?;
    }
    c.seek(end)
}

fn daqmx(c: &ByteCursor, at: usize) -> Error {
    Error::data(
        c.file(),
        c.place(at),
        "DAQmx raw data (unscaled samples with format-changing scalers)",
        "scaled data: log the task's scaled values (DAQmx logging mode \"Log and Read\" \
         with scaled data, or convert the file in NI's tools)",
    )
}

/// A TDMS string: a u32 length and that many bytes.
fn string(c: &mut ByteCursor) -> Result<String> {
    let n = c.u32()?;
    let n = c.length(n.into(), "string")?;
    Ok(text(c.take(n)?))
}

fn meta_data(c: &mut ByteCursor, state: &mut State, new_list: bool) -> Result<()> {
    if new_list {
        state.clear_list();
    }
    let count = c.u32()?;
    for _ in 0..count {
        let path = string(c)?;
        let id = state.object(&path);
        let at = c.pos();
        let index = raw_index(c, &state.objects[id])?;
        let props = properties(c)?;
        let obj = &mut state.objects[id];
        for (name, value) in props {
            match obj.property_at.get(&name) {
                Some(&i) => obj.properties[i].1 = value,
                None => {
                    obj.property_at.insert(name.clone(), obj.properties.len());
                    obj.properties.push((name, value));
                }
            }
        }
        if let Some(ix) = index {
            if obj.data_type.is_some_and(|t| t != ix.data_type) {
                return Err(Error::data(
                    c.file(),
                    c.place(at),
                    format!("{path} as {}", ix.data_type.name()),
                    format!(
                        "the type it had before ({})",
                        obj.data_type.map_or(String::new(), DataType::name)
                    ),
                ));
            }
            obj.data_type = Some(ix.data_type);
            obj.last_index = Some(ix);
        }
        match state.list_at.get(&id) {
            Some(&i) => state.list[i].1 = index,
            None if index.is_some() => {
                state.list_at.insert(id, state.list.len());
                state.list.push((id, index));
            }
            None => {}
        }
    }
    Ok(())
}

/// The raw-data index of `obj` in this segment: `None` for no data.
fn raw_index(c: &mut ByteCursor, obj: &Object) -> Result<Option<RawIndex>> {
    let at = c.pos();
    let length = c.u32()?;
    if length == NO_RAW_DATA {
        return Ok(None);
    }
    if length == SAME_AS_BEFORE {
        return obj.last_index.map(Some).ok_or_else(|| {
            Error::data(
                c.file(),
                c.place(at),
                format!("{}: a raw-data index \"as before\"", obj.path),
                "a full raw-data index the first time an object has data",
            )
        });
    }
    if DAQMX_INDICES.contains(&length) || DAQMX_INDICES.contains(&length.swap_bytes()) {
        return Err(daqmx(c, at));
    }
    let code = c.u32()?;
    let data_type = DataType::from_code(code).ok_or_else(|| {
        Error::data(
            c.file(),
            c.place(at + 4),
            format!("{}: data type {code:#x}", obj.path),
            "a TDMS data type (tdsTypeI8 … tdsTypeComplexDoubleFloat)",
        )
    })?;
    let dimension = c.u32()?;
    if dimension != 1 {
        return Err(Error::data(
            c.file(),
            c.place(at + 8),
            format!("array dimension {dimension}"),
            "1 (the only dimension TDMS defines)",
        ));
    }
    let values = c.u64()?;
    let string_bytes = if data_type == DataType::String {
        c.u64()?
    } else {
        0
    };
    let read = c.pos() - at;
    let rest = (length as usize).checked_sub(read).ok_or_else(|| {
        Error::data(
            c.file(),
            c.place(at),
            format!("a raw-data index of length {length}"),
            format!("at least {read} bytes"),
        )
    })?;
    c.take(rest)?;
    if data_type == DataType::Void && values > 0 {
        return Err(Error::data(
            c.file(),
            c.place(at),
            format!("{}: {values} values of type void", obj.path),
            "no values of type void",
        ));
    }
    Ok(Some(RawIndex {
        data_type,
        values,
        string_bytes,
    }))
}

fn properties(c: &mut ByteCursor) -> Result<Vec<(String, PropertyValue)>> {
    let count = c.u32()?;
    let mut out = Vec::new();
    for _ in 0..count {
        let name = string(c)?;
        let at = c.pos();
        let code = c.u32()?;
        let Some(t) = DataType::from_code(code) else {
            return Err(Error::data(
                c.file(),
                c.place(at),
                format!("property {name:?} of type {code:#x}"),
                "a TDMS data type",
            ));
        };
        let value = match t {
            DataType::String => PropertyValue::Text(string(c)?),
            _ => match scalar(c, t)? {
                Value::Real(x) if t == DataType::Boolean => PropertyValue::Bool(x != 0.0),
                Value::Real(x) | Value::Complex(x, _) => PropertyValue::Number(x),
                Value::Time(s) => PropertyValue::Time(s),
                Value::Text(s) => PropertyValue::Text(s),
            },
        };
        out.push((name, value));
    }
    Ok(out)
}

/// One value of a fixed-size type.
fn scalar(c: &mut ByteCursor, t: DataType) -> Result<Value> {
    use DataType::*;
    Ok(match t {
        I8 => Value::Real(c.i8()?.into()),
        I16 => Value::Real(c.i16()?.into()),
        I32 => Value::Real(c.i32()?.into()),
        I64 => Value::Real(c.i64()? as f64),
        U8 | Boolean => Value::Real(c.u8()?.into()),
        U16 => Value::Real(c.u16()?.into()),
        U32 => Value::Real(c.u32()?.into()),
        U64 => Value::Real(c.u64()? as f64),
        SingleFloat => Value::Real(c.f32()?.into()),
        DoubleFloat => Value::Real(c.f64()?),
        ComplexSingle => Value::Complex(c.f32()?.into(), c.f32()?.into()),
        ComplexDouble => Value::Complex(c.f64()?, c.f64()?),
        TimeStamp => {
            // Little-endian: fractions (2⁻⁶⁴ s) then seconds; big: the reverse.
            let (seconds, fraction) = if c.big_endian {
                let s = c.i64()?;
                (s, c.u64()?)
            } else {
                let f = c.u64()?;
                (c.i64()?, f)
            };
            Value::Time(seconds as f64 + fraction as f64 * 2f64.powi(-64))
        }
        ExtendedFloat => {
            let at = c.pos();
            return Err(Error::data(
                c.file(),
                c.place(at),
                "an extended-precision float (tdsTypeExtendedFloat)",
                "a single or double float (no writer on a PC saves extended floats)",
            ));
        }
        String | Void => {
            return Err(c.error(
                format!("a value of type {}", t.name()),
                "a fixed-size value",
            ));
        }
    })
}

fn raw_data(
    c: &mut ByteCursor,
    state: &mut State,
    interleaved: bool,
    budget: &Budget,
) -> Result<()> {
    let at = c.pos();
    budget.steps(state.list.len(), || {
        format!(
            "the {} objects listed for the raw data at byte {at}",
            state.list.len()
        )
    })?;
    let active: Vec<(usize, RawIndex)> = state
        .list
        .iter()
        .filter_map(|&(o, ix)| ix.map(|ix| (o, ix)))
        .filter(|(_, ix)| ix.values > 0)
        .collect();
    let mut chunk = 0u64;
    for (o, ix) in &active {
        let b = ix.bytes().ok_or_else(|| {
            c.error(
                format!(
                    "{}: {} values, a size that overflows",
                    state.objects[*o].path, ix.values
                ),
                "a raw-data size within the file",
            )
        })?;
        chunk = chunk.saturating_add(b);
    }
    if chunk == 0 {
        return Ok(());
    }
    if interleaved {
        return interleaved_data(c, state, &active, budget);
    }
    while c.remaining() > 0 {
        let before = c.pos();
        budget.steps(active.len(), || {
            format!("a chunk of raw data at byte {before}")
        })?;
        for &(o, ix) in &active {
            let values = channel_chunk(c, ix, &state.objects[o].path)?;
            budget.pushed(values.len(), || {
                format!("{} values of {}", values.len(), state.objects[o].path)
            })?;
            for v in values {
                state.objects[o].push(v);
            }
        }
        if c.pos() == before {
            // Less than one value left: a writer stopped mid-sample.
            break;
        }
    }
    Ok(())
}

/// One chunk of one channel; a last chunk cut short by the end of the
/// segment (a writer that stopped) gives the values that are whole.
fn channel_chunk(c: &mut ByteCursor, ix: RawIndex, path: &str) -> Result<Vec<Value>> {
    if ix.data_type == DataType::String {
        return string_chunk(c, ix, path);
    }
    let size = ix.data_type.size().unwrap_or(1) as u64;
    let whole = ix.values.min(c.remaining() as u64 / size);
    (0..whole).map(|_| scalar(c, ix.data_type)).collect()
}

/// Strings: the end offset of each, then their bytes.
fn string_chunk(c: &mut ByteCursor, ix: RawIndex, path: &str) -> Result<Vec<Value>> {
    let total = c.length(ix.string_bytes, "string data")?;
    let block = c.take(total)?;
    let mut offsets = ByteCursor::within(
        c.file(),
        block,
        format!("the strings of {path}"),
        c.big_endian,
    );
    let n = ix.values.min(total as u64 / 4);
    let ends: Vec<u32> = (0..n).map(|_| offsets.u32()).collect::<Result<_>>()?;
    let texts = &block[offsets.pos()..];
    let mut start = 0usize;
    let mut out = Vec::with_capacity(ends.len());
    for end in ends {
        let end = end as usize;
        if end < start || end > texts.len() {
            return Err(offsets.error(
                format!("a string ending at {end} of {} bytes", texts.len()),
                "string end offsets that increase within the data",
            ));
        }
        out.push(Value::Text(text(&texts[start..end])));
        start = end;
    }
    Ok(out)
}

fn interleaved_data(
    c: &mut ByteCursor,
    state: &mut State,
    active: &[(usize, RawIndex)],
    budget: &Budget,
) -> Result<()> {
    let mut row = 0usize;
    for (o, ix) in active {
        match ix.data_type.size() {
            Some(s) => row += s,
            None => {
                return Err(c.error(
                    format!("{}: interleaved strings", state.objects[*o].path),
                    "interleaved data of fixed-size types only",
                ));
            }
        }
    }
    if let Some(rows) = c.remaining().checked_div(row) {
        budget.pushed(rows * active.len(), || {
            format!("{rows} interleaved rows of {} channels", active.len())
        })?;
    }
    while c.remaining() >= row {
        for &(o, ix) in active {
            let v = scalar(c, ix.data_type)?;
            state.objects[o].push(v);
        }
    }
    c.take(c.remaining())?;
    Ok(())
}

impl State {
    fn object(&mut self, path: &str) -> usize {
        if let Some(&i) = self.by_path.get(path) {
            return i;
        }
        self.objects.push(Object {
            path: path.to_owned(),
            ..Object::default()
        });
        self.by_path.insert(path.to_owned(), self.objects.len() - 1);
        self.objects.len() - 1
    }
}

/// The names in an object path: `/`, `/'group'`, `/'group'/'channel'`,
/// with `''` for a quote inside a name. `None` if it is not one.
fn path_names(path: &str) -> Option<Vec<String>> {
    let mut names = Vec::new();
    let mut chars = path.chars().peekable();
    if path == "/" {
        return Some(names);
    }
    while let Some(ch) = chars.next() {
        if ch != '/' || chars.next() != Some('\'') {
            return None;
        }
        let mut name = String::new();
        loop {
            match chars.next()? {
                '\'' if chars.peek() == Some(&'\'') => {
                    chars.next();
                    name.push('\'');
                }
                '\'' => break,
                c => name.push(c),
            }
        }
        names.push(name);
    }
    (names.len() <= 2).then_some(names)
}

/// The objects as the file's groups and channels.
fn assemble(state: State, segments: usize) -> TdmsFile {
    let mut out = TdmsFile {
        properties: Vec::new(),
        groups: Vec::new(),
        segments,
    };
    let mut group_at = HashMap::new();
    for obj in state.objects {
        let Some(names) = path_names(&obj.path) else {
            continue;
        };
        match names.as_slice() {
            [] => out.properties = obj.properties,
            [g] => group_mut(&mut out.groups, &mut group_at, g).properties = obj.properties,
            [g, ch] => {
                let values = obj
                    .values
                    .unwrap_or_else(|| ChannelValues::Real(Vec::new()));
                group_mut(&mut out.groups, &mut group_at, g)
                    .channels
                    .push(TdmsChannel {
                        name: ch.clone(),
                        data_type: obj.data_type.map_or("Void".into(), DataType::name),
                        properties: obj.properties,
                        values,
                    });
            }
            _ => {}
        }
    }
    out
}

/// The group `name`, added in the order groups first appear; `at` finds
/// each group's place.
fn group_mut<'a>(
    groups: &'a mut Vec<TdmsGroup>,
    at: &mut HashMap<String, usize>,
    name: &str,
) -> &'a mut TdmsGroup {
    let i = *at.entry(name.to_owned()).or_insert_with(|| {
        groups.push(TdmsGroup {
            name: name.to_owned(),
            properties: Vec::new(),
            channels: Vec::new(),
        });
        groups.len() - 1
    });
    &mut groups[i]
}

/// A file of one segment, little-endian, holding `groups` with their
/// properties: what LabVIEW's "Write to TDMS File" saves for a
/// non-streamed write. Channels must hold real values (saved as doubles);
/// properties are text, doubles or booleans.
pub fn write(file_properties: &[(String, PropertyValue)], groups: &[TdmsGroup]) -> Result<Vec<u8>> {
    let mut meta = Vec::new();
    let mut raw = Vec::new();
    let mut objects = 0u32;
    let mut object = |path: String, index: Option<u64>, props: &[(String, PropertyValue)]| {
        objects += 1;
        put_string(&mut meta, &path);
        match index {
            Some(n) => {
                meta.extend(20u32.to_le_bytes());
                meta.extend(0x0Au32.to_le_bytes());
                meta.extend(1u32.to_le_bytes());
                meta.extend(n.to_le_bytes());
            }
            None => meta.extend(NO_RAW_DATA.to_le_bytes()),
        }
        meta.extend((props.len() as u32).to_le_bytes());
        for (name, value) in props {
            put_string(&mut meta, name);
            match value {
                PropertyValue::Text(t) => {
                    meta.extend(0x20u32.to_le_bytes());
                    put_string(&mut meta, t);
                }
                PropertyValue::Number(x) => {
                    meta.extend(0x0Au32.to_le_bytes());
                    meta.extend(x.to_le_bytes());
                }
                PropertyValue::Bool(b) => {
                    meta.extend(0x21u32.to_le_bytes());
                    meta.push(u8::from(*b));
                }
                PropertyValue::Time(t) => {
                    let seconds = t.floor();
                    let fraction = ((t - seconds) * 2f64.powi(64)) as u64;
                    meta.extend(0x44u32.to_le_bytes());
                    meta.extend(fraction.to_le_bytes());
                    meta.extend((seconds as i64).to_le_bytes());
                }
            }
        }
    };
    object("/".into(), None, file_properties);
    for g in groups {
        object(format!("/{}", quoted(&g.name)), None, &g.properties);
        for ch in &g.channels {
            let ChannelValues::Real(values) = &ch.values else {
                return Err(Error::data(
                    "(written TDMS)",
                    format!("{}/{}", g.name, ch.name),
                    format!("{} values", ch.data_type),
                    "real values (the writer saves doubles)",
                ));
            };
            let path = format!("/{}/{}", quoted(&g.name), quoted(&ch.name));
            object(path, Some(values.len() as u64), &ch.properties);
            raw.extend(values.iter().flat_map(|x| x.to_le_bytes()));
        }
    }
    let mut body = objects.to_le_bytes().to_vec();
    body.extend(meta);
    let mut out = b"TDSm".to_vec();
    out.extend((TOC_META_DATA | TOC_NEW_OBJ_LIST | TOC_RAW_DATA).to_le_bytes());
    out.extend(4713u32.to_le_bytes());
    out.extend(((body.len() + raw.len()) as u64).to_le_bytes());
    out.extend((body.len() as u64).to_le_bytes());
    out.extend(body);
    out.extend(raw);
    Ok(out)
}

fn put_string(out: &mut Vec<u8>, s: &str) {
    out.extend((s.len() as u32).to_le_bytes());
    out.extend(s.as_bytes());
}

/// A name as an object path writes it: in quotes, a quote doubled.
fn quoted(name: &str) -> String {
    format!("'{}'", name.replace('\'', "''"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const DIGITAL: &[u8] = include_bytes!("../../../tests/data/external/Digital_Input.tdms");
    const STEP1: &[u8] =
        include_bytes!("../../../tests/data/external/IncrementalMetaInformationExample_step1.tdms");
    const STEP3: &[u8] =
        include_bytes!("../../../tests/data/external/IncrementalMetaInformationExample_step3.tdms");
    const STEP6: &[u8] =
        include_bytes!("../../../tests/data/external/IncrementalMetaInformationExample_step6.tdms");

    fn real(ch: &TdmsChannel) -> &[f64] {
        match &ch.values {
            ChannelValues::Real(v) => v,
            other => panic!("{} holds {other:?}", ch.name),
        }
    }

    fn repeat(pattern: &[f64], times: usize) -> Vec<f64> {
        pattern
            .iter()
            .copied()
            .cycle()
            .take(pattern.len() * times)
            .collect()
    }

    #[test]
    fn labview_signalexpress_file_reads_as_npdtms_reads_it() {
        let f = read("Digital_Input.tdms", DIGITAL).unwrap();
        assert_eq!(f.groups.len(), 3);
        let counts: Vec<usize> = f
            .groups
            .iter()
            .map(|g| g.channels[0].values.len())
            .collect();
        assert_eq!(counts, [20000, 400, 8]);
        let level1 = &f.groups[1];
        assert_eq!(
            level1.name,
            "07/09/2012 06:58:23 PM - Digital Input - Decimated Data_Level1"
        );
        let ch = &level1.channels[0];
        assert_eq!(ch.name, "Dev1_port3_line7 - line 0");
        assert_eq!(ch.data_type, "U8");
        assert_eq!(real(ch)[..10], repeat(&[0.0, 1.0], 5)[..]);
        assert_eq!(ch.number("wf_increment"), Some(0.025));
        assert_eq!(f.groups[0].channels[0].number("wf_increment"), Some(0.0005));
        assert_eq!(
            level1.property("DecimationLevel"),
            Some(&PropertyValue::Number(1.0))
        );
        let writer = find(&f.properties, "WriterName");
        assert_eq!(
            writer,
            Some(&PropertyValue::Text("LabVIEW SignalExpress 2011".into()))
        );
    }

    #[test]
    fn incremental_meta_data_examples_read_as_npdtms_reads_them() {
        let step1 = read("step1.tdms", STEP1).unwrap();
        let g = &step1.groups[0];
        assert_eq!(real(&g.channels[0]), [1.0, 2.0, 3.0]);
        assert_eq!(real(&g.channels[1]), [4.0, 5.0, 6.0]);
        assert_eq!(
            g.channels[0].property("prop"),
            Some(&PropertyValue::Text("valid".into()))
        );

        // Step 3 reuses the object list and changes one property.
        let g = &read("step3.tdms", STEP3).unwrap().groups[0];
        assert_eq!(real(&g.channels[0]), repeat(&[1.0, 2.0, 3.0], 3));
        assert_eq!(real(&g.channels[1]), repeat(&[4.0, 5.0, 6.0], 3));
        assert_eq!(
            g.channels[0].property("prop"),
            Some(&PropertyValue::Text("error".into()))
        );

        // Step 6 adds a channel and changes a raw-data index.
        let g = &read("step6.tdms", STEP6).unwrap().groups[0];
        let names: Vec<&str> = g.channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["channel1", "channel2", "voltage"]);
        assert_eq!(real(&g.channels[0]), repeat(&[1.0, 2.0, 3.0], 6));
        let mut channel2 = repeat(&[4.0, 5.0, 6.0], 4);
        channel2.extend((1..=27).map(f64::from));
        assert_eq!(real(&g.channels[1]), channel2);
        assert_eq!(g.channels[2].data_type, "I32");
        assert_eq!(
            real(&g.channels[2]),
            repeat(&[7.0, 8.0, 9.0, 10.0, 11.0], 3)
        );
    }

    /// A segment as NI's document lays it out, for the cases the real
    /// files do not have.
    struct Segment {
        toc: u32,
        meta: Vec<u8>,
        raw: Vec<u8>,
        big: bool,
    }

    impl Segment {
        fn new(toc: u32) -> Self {
            Segment {
                toc,
                meta: Vec::new(),
                raw: Vec::new(),
                big: toc & TOC_BIG_ENDIAN != 0,
            }
        }
        fn u32(&self, v: u32) -> [u8; 4] {
            if self.big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        }
        fn u64(&self, v: u64) -> [u8; 8] {
            if self.big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        }
        fn string(&mut self, s: &str) {
            let n = self.u32(s.len() as u32);
            self.meta.extend(n);
            self.meta.extend(s.as_bytes());
        }
        /// An object with a full raw-data index (or `index` a special
        /// value) and one numeric property.
        fn object(&mut self, path: &str, index: Option<(u32, u64)>, special: u32) {
            self.string(path);
            match index {
                Some((code, n)) => {
                    let words = [self.u32(20), self.u32(code), self.u32(1)];
                    self.meta.extend(words.concat());
                    let n = self.u64(n);
                    self.meta.extend(n);
                }
                None => {
                    let w = self.u32(special);
                    self.meta.extend(w);
                }
            }
            let none = self.u32(0);
            self.meta.extend(none);
        }
        fn bytes(&self, objects: u32, truncate_raw: usize, unfinished: bool) -> Vec<u8> {
            let mut meta = self.u32(objects).to_vec();
            meta.extend(&self.meta);
            let raw = &self.raw[..self.raw.len() - truncate_raw];
            let mut out = b"TDSm".to_vec();
            out.extend(self.toc.to_le_bytes());
            out.extend(self.u32(4713));
            let next = if unfinished {
                u64::MAX
            } else {
                (meta.len() + raw.len()) as u64
            };
            out.extend(self.u64(next));
            out.extend(self.u64(meta.len() as u64));
            out.extend(meta);
            out.extend(raw);
            out
        }
    }

    const META_RAW_NEW: u32 = TOC_META_DATA | TOC_RAW_DATA | TOC_NEW_OBJ_LIST;

    /// Hex bytes with whitespace and `#` comments to the line's end.
    fn hex(text: &str) -> Vec<u8> {
        let digits: String = text
            .lines()
            .flat_map(|l| l.split('#').next().unwrap_or("").split_whitespace())
            .collect();
        (0..digits.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&digits[i..i + 2], 16).unwrap())
            .collect()
    }

    #[test]
    fn a_big_endian_segment_written_by_hand_from_the_specification_reads() {
        // One segment laid out byte by byte from NI's document, not by
        // the test writer above: the mask little-endian, every other
        // number (the lead-in's version and offsets too) big-endian.
        let bytes = hex("
            54 44 53 6D                 # TDSm
            4E 00 00 00                 # mask: meta, new list, raw, big-endian
            00 00 12 69                 # version 4713
            00 00 00 00 00 00 00 68     # next segment: 80 + 24 bytes on
            00 00 00 00 00 00 00 50     # raw data: 80 bytes on
            00 00 00 02                 # two objects
            00 00 00 04 2F 27 67 27     # /'g'
            FF FF FF FF 00 00 00 00     # no raw data, no properties
            00 00 00 08 2F 27 67 27 2F 27 76 27     # /'g'/'v'
            00 00 00 14 00 00 00 0A 00 00 00 01     # index of 20 bytes: f64, 1-D
            00 00 00 00 00 00 00 03     # three values
            00 00 00 01                 # one property
            00 00 00 0B 75 6E 69 74 5F 73 74 72 69 6E 67     # unit_string
            00 00 00 20 00 00 00 01 4E  # a string: N
            3F F8 00 00 00 00 00 00     # 1.5
            C0 00 00 00 00 00 00 00     # -2
            3F D0 00 00 00 00 00 00     # 0.25
        ");
        let f = read("big.tdms", &bytes).unwrap();
        let ch = &f.groups[0].channels[0];
        assert_eq!((f.groups[0].name.as_str(), ch.name.as_str()), ("g", "v"));
        assert_eq!(real(ch), [1.5, -2.0, 0.25]);
        assert_eq!(
            ch.property("unit_string"),
            Some(&PropertyValue::Text("N".into()))
        );
    }

    #[test]
    fn big_endian_and_interleaved_doubles_read_in_sample_order() {
        for (toc, big) in [(TOC_BIG_ENDIAN, true), (0, false)] {
            let mut s = Segment::new(META_RAW_NEW | TOC_INTERLEAVED | toc);
            s.object("/'g'/'a'", Some((0x0A, 2)), 0);
            s.object("/'g'/'b'", Some((0x0A, 2)), 0);
            for x in [1.0f64, 10.0, 2.0, 20.0] {
                s.raw.extend(if big {
                    x.to_be_bytes()
                } else {
                    x.to_le_bytes()
                });
            }
            let f = read("x.tdms", &s.bytes(2, 0, false)).unwrap();
            assert_eq!(real(&f.groups[0].channels[0]), [1.0, 2.0], "big {big}");
            assert_eq!(real(&f.groups[0].channels[1]), [10.0, 20.0], "big {big}");
        }
    }

    #[test]
    fn a_segment_the_writer_did_not_finish_gives_its_whole_values() {
        let mut s = Segment::new(META_RAW_NEW);
        s.object("/'g'/'a'", Some((0x03, 4)), 0);
        for v in [5i32, 6, 7, 8, 9, 10, 11, 12] {
            s.raw.extend(v.to_le_bytes());
        }
        // Seven and a half values of the second chunk survived.
        let f = read("x.tdms", &s.bytes(1, 2, true)).unwrap();
        assert_eq!(
            real(&f.groups[0].channels[0]),
            [5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]
        );
    }

    #[test]
    fn a_truncated_file_is_refused_with_the_segment_it_lacks() {
        let cut = &STEP3[..STEP3.len() - 5];
        let e = read("step3.tdms", cut).unwrap_err().to_string();
        assert!(e.contains("step3.tdms") && e.contains("segment of"), "{e}");
        let e = read("step3.tdms", &STEP3[..10]).unwrap_err().to_string();
        assert!(e.contains("lead-in of 28 bytes"), "{e}");
    }

    #[test]
    fn hostile_headers_are_refused_without_allocating_what_they_declare() {
        let mut s = Segment::new(META_RAW_NEW);
        s.object("/'g'/'a'", Some((0x0A, 1 << 40)), 0);
        s.raw.extend(1.0f64.to_le_bytes());
        // A count far beyond the data reads the values that are there.
        let f = read("x.tdms", &s.bytes(1, 0, false)).unwrap();
        assert_eq!(real(&f.groups[0].channels[0]), [1.0]);
        let mut bad = s.bytes(1, 0, false);
        bad[28..32].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = read("x.tdms", &bad).unwrap_err().to_string();
        assert!(e.contains("more bytes") || e.contains("bytes, "), "{e}");
    }

    /// Files that once took minutes for their size (a lookup per object,
    /// property or group that scanned all before it) read in one pass.
    #[test]
    fn many_groups_properties_and_channels_read_in_linear_time() {
        let n = 40_000;
        let props: Vec<(String, PropertyValue)> = (0..n)
            .map(|i| (format!("p{i}"), PropertyValue::Number(i as f64)))
            .collect();
        let groups: Vec<TdmsGroup> = (0..n)
            .map(|i| TdmsGroup {
                name: format!("g{i}"),
                properties: Vec::new(),
                channels: Vec::new(),
            })
            .collect();
        let f = read("many.tdms", &write(&props, &groups).unwrap()).unwrap();
        assert_eq!((f.properties.len(), f.groups.len()), (n, n));
        assert_eq!(f.properties[n - 1].1, PropertyValue::Number((n - 1) as f64));
        let mut s = Segment::new(META_RAW_NEW);
        for i in 0..n {
            s.object(&format!("/'g'/'c{i}'"), Some((0x0A, 1)), 0);
        }
        s.raw.extend((0..n).flat_map(|i| (i as f64).to_le_bytes()));
        let f = read("wide.tdms", &s.bytes(n as u32, 0, false)).unwrap();
        assert_eq!(f.groups[0].channels.len(), n);
        assert_eq!(real(&f.groups[0].channels[n - 1]), [(n - 1) as f64]);
    }

    /// An object list carried into segment after segment of almost no
    /// data is work without bytes: charged as steps, refused at the budget.
    #[test]
    fn a_long_object_list_carried_into_tiny_segments_is_refused_at_the_budget() {
        // No meta data after the first segment: its list holds; one byte
        // of raw data each, less than one value.
        let bytes = carried(2_000, 2_000);
        let budget = Budget::with_limit("carried.tdms", 1 << 20);
        let e = read_within("carried.tdms", &bytes, &budget)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("of raw data at byte") && e.contains("input budget"),
            "{e}"
        );
        // Within an ample budget the same file reads (a byte is no value).
        let ample = Budget::with_limit("carried.tdms", 1 << 30);
        let f = read_within("carried.tdms", &bytes, &ample).unwrap();
        assert_eq!(f.segments, 2_001);
    }

    /// `n` channels of one double each, then `tiny` segments of one byte
    /// of raw data under the same list.
    fn carried(n: usize, tiny: usize) -> Vec<u8> {
        let mut first = Segment::new(META_RAW_NEW);
        for i in 0..n {
            first.object(&format!("/'g'/'c{i}'"), Some((0x0A, 1)), 0);
        }
        first.raw.extend((0..n).flat_map(|_| 0f64.to_le_bytes()));
        let mut bytes = first.bytes(n as u32, 0, false);
        let mut one = Segment::new(TOC_RAW_DATA);
        one.raw.push(0);
        let one = one.bytes(0, 0, false);
        for _ in 0..tiny {
            bytes.extend(&one);
        }
        bytes
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]
        /// Whatever its list and segments, a file never makes the reader
        /// hold more than its budget (see `read_within_budget`'s slack).
        #[test]
        fn a_file_never_holds_more_than_its_budget(
            n in 1usize..3_000,
            tiny in 0usize..3_000,
            limit in (1u64 << 16)..(4 << 20),
        ) {
            let bytes = carried(n, tiny);
            let budget = Budget::with_limit("c.tdms", limit);
            let (_, held) = crate::testing::allocation::read_within_budget(bytes.len(), limit, || {
                read_within("c.tdms", &bytes, &budget)
            });
            prop_assert!(held.is_ok(), "{:?}", held);
        }
    }

    #[test]
    fn daqmx_raw_data_and_as_before_without_a_before_are_named() {
        let mut s = Segment::new(META_RAW_NEW);
        s.object("/'g'/'a'", None, 0x6912_0000);
        let e = read("x.tdms", &s.bytes(1, 0, false))
            .unwrap_err()
            .to_string();
        assert!(e.contains("DAQmx raw data"), "{e}");
        let mut s = Segment::new(META_RAW_NEW);
        s.object("/'g'/'a'", None, SAME_AS_BEFORE);
        let e = read("x.tdms", &s.bytes(1, 0, false))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"as before\""), "{e}");
    }

    #[test]
    fn labview_times_print_as_utc_dates() {
        // npTDMS reads Digital_Input.tdms's DateTime as 2012-07-09T23:58:24.
        assert_eq!(utc(3_424_723_104.0), "2012-07-09T23:58:24Z");
        assert_eq!(utc(0.0), "1904-01-01T00:00:00Z");
        assert_eq!(utc(2_082_844_800.5), "1970-01-01T00:00:00.500000Z");
        assert_eq!(utc(-86_400.0), "1903-12-31T00:00:00Z");
    }

    #[test]
    fn object_paths_unquote_doubled_quotes() {
        assert_eq!(path_names("/"), Some(vec![]));
        assert_eq!(
            path_names("/'it''s'/'ch/1'"),
            Some(vec!["it's".to_string(), "ch/1".to_string()])
        );
        assert_eq!(path_names("/'open"), None);
        assert_eq!(path_names("g/c"), None);
    }

    #[test]
    fn written_files_read_back_as_written() {
        let group = TdmsGroup {
            name: "hit 1 'a'".into(),
            properties: vec![("note".into(), PropertyValue::Text("température".into()))],
            channels: vec![TdmsChannel {
                name: "force_N".into(),
                data_type: "DoubleFloat".into(),
                properties: vec![
                    ("wf_increment".into(), PropertyValue::Number(1.0 / 2048.0)),
                    ("unit_string".into(), PropertyValue::Text("N".into())),
                    ("flag".into(), PropertyValue::Bool(true)),
                    ("t0".into(), PropertyValue::Time(3.5e9 + 0.25)),
                ],
                values: ChannelValues::Real(vec![0.0, -1.5, 1e-300, f64::MAX]),
            }],
        };
        let props = vec![("name".to_string(), PropertyValue::Text("test".into()))];
        let bytes = write(&props, std::slice::from_ref(&group)).unwrap();
        let f = read("w.tdms", &bytes).unwrap();
        assert_eq!(f.groups, vec![group]);
        assert_eq!(f.properties, props);
    }

    proptest! {
        #[test]
        fn written_doubles_read_back_bit_for_bit(values in prop::collection::vec(any::<f64>(), 0..50)) {
            let g = TdmsGroup {
                name: "g".into(),
                properties: vec![],
                channels: vec![TdmsChannel {
                    name: "c".into(),
                    data_type: "DoubleFloat".into(),
                    properties: vec![],
                    values: ChannelValues::Real(values.clone()),
                }],
            };
            let f = read("w.tdms", &write(&[], &[g]).unwrap()).unwrap();
            let ChannelValues::Real(back) = &f.groups[0].channels[0].values else { panic!() };
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(back), bits(&values));
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
            let _ = read("fuzz.tdms", &bytes);
        }

        #[test]
        fn corrupted_real_files_never_panic(at in 0usize..769, value in any::<u8>(), cut in 0usize..769) {
            let mut b = STEP6.to_vec();
            b[at] = value;
            b.truncate(cut.max(at + 1));
            let _ = read("step6.tdms", &b);
        }
    }
}
