//! The MCAP container's record layout, as far as a reader must trust it:
//! every length in a file checked against what holds it, before the mcap
//! crate sees the bytes.
//!
//! The crate sizes its buffers from length fields before it reads them, so
//! a corrupt length (fuzzing found one) asks for gigabytes; this walk
//! refuses such a file instead, naming the byte. Chunks may be
//! uncompressed, LZ4 or Zstandard; they are decompressed here, bounded,
//! and walked record by record too. Layout: the MCAP specification,
//! "Records" (each record an opcode byte, a u64 length, then its body;
//! strings and byte arrays u32-prefixed, maps and arrays u32-byte-length
//! prefixed).

use crate::formats::budget::Budget;

/// Where a check failed (a byte offset in the file) and what was found.
pub type Failure = (usize, String);
type Checked<T = ()> = std::result::Result<T, Failure>;

/// The file's opening and closing magic, `\x89MCAP0\r\n`.
const MAGIC: usize = 8;
/// A record's opcode and u64 length.
const RECORD_HEADER: usize = 9;

/// The record opcodes whose bodies hold lengths (the specification's
/// others, Footer, Message, Summary Offset and Data End, have only fixed
/// fields or trailing data).
mod op {
    pub const HEADER: u8 = 0x01;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
}

/// Checks every length in the MCAP file `bytes` (see the module notes),
/// charging every chunk's uncompressed size to `budget` before it is
/// decompressed.
pub fn check_lengths(bytes: &[u8], budget: &Budget) -> Checked {
    walk(&bytes[MAGIC.min(bytes.len())..], 0, false, budget).map_err(|(at, m)| (at + MAGIC, m))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// A record's body with a cursor; `base` is its offset in the file, for
/// errors.
struct Body<'a> {
    b: &'a [u8],
    pos: usize,
    base: usize,
}

impl Body<'_> {
    fn bad(&self, what: &str) -> Failure {
        (
            self.base + self.pos,
            format!("a {what} longer than its record"),
        )
    }

    fn left(&self) -> usize {
        self.b.len() - self.pos
    }

    /// Skips `n` bytes of fixed fields.
    fn skip(&mut self, n: usize) -> Checked {
        if self.left() < n {
            return Err(self.bad("field"));
        }
        self.pos += n;
        Ok(())
    }

    fn u64(&mut self, what: &str) -> Checked<u64> {
        let v = u64_at(self.b, self.pos).ok_or_else(|| self.bad(what))?;
        self.pos += 8;
        Ok(v)
    }

    /// A u32 length prefix, checked against what is left; the cursor then
    /// stands at the prefixed bytes.
    fn prefixed(&mut self, what: &str) -> Checked<usize> {
        let n = u32_at(self.b, self.pos).ok_or_else(|| self.bad(what))? as usize;
        self.pos += 4;
        if self.left() < n {
            return Err(self.bad(what));
        }
        Ok(n)
    }

    /// A u32-prefixed field (string, bytes, array), skipped.
    fn skip_prefixed(&mut self, what: &str) -> Checked {
        let n = self.prefixed(what)?;
        self.pos += n;
        Ok(())
    }

    fn string(&mut self) -> Checked {
        self.skip_prefixed("string")
    }

    /// A map of string pairs: each string checked within the map's length.
    fn string_map(&mut self) -> Checked {
        let n = self.prefixed("map")?;
        let end = self.pos + n;
        let whole = self.b;
        self.b = &whole[..end];
        while self.pos < end {
            self.string()?;
            self.string()?;
        }
        self.b = whole;
        Ok(())
    }
}

/// The records of `region` (the file after its magic, or a chunk's
/// records when `in_chunk`), `base` its offset in the file. The
/// specification allows every record but a chunk (and the file's own
/// header and footer) inside a chunk, so a chunk's records are walked
/// once, never recursively: nesting depth is not the file's to choose.
fn walk(region: &[u8], base: usize, in_chunk: bool, budget: &Budget) -> Checked {
    let mut at = 0;
    while at < region.len() {
        if region.len() - at == MAGIC && base == 0 {
            return Ok(()); // the closing magic
        }
        let op = region[at];
        let len =
            u64_at(region, at + 1).ok_or((base + at, "a record header cut short".to_owned()))?;
        let start = at + RECORD_HEADER;
        let fits = usize::try_from(len)
            .ok()
            .filter(|&l| l <= region.len() - start.min(region.len()));
        let Some(len) = fits else {
            return Err((
                base + at,
                format!(
                    "a record of {len} bytes with {} left",
                    region.len().saturating_sub(start)
                ),
            ));
        };
        let mut body = Body {
            b: &region[start..start + len],
            pos: 0,
            base: base + start,
        };
        if op == op::CHUNK && in_chunk {
            return Err((
                base + at,
                "a chunk inside a chunk (the MCAP specification allows none)".to_owned(),
            ));
        }
        record(op, &mut body, budget)?;
        at = start + len;
    }
    Ok(())
}

/// The length fields of one record's body, by its opcode.
fn record(opcode: u8, body: &mut Body<'_>, budget: &Budget) -> Checked {
    match opcode {
        // profile, library
        op::HEADER => {
            body.string()?;
            body.string()
        }
        // id u16, name, encoding, data
        op::SCHEMA => {
            body.skip(2)?;
            body.string()?;
            body.string()?;
            body.skip_prefixed("schema")
        }
        // id u16, schema id u16, topic, message encoding, metadata
        op::CHANNEL => {
            body.skip(4)?;
            body.string()?;
            body.string()?;
            body.string_map()
        }
        op::CHUNK => chunk(body, budget),
        // channel id u16, then an array of fixed-size entries
        op::MESSAGE_INDEX => {
            body.skip(2)?;
            body.skip_prefixed("index")
        }
        // four u64 fields, the offsets map, the chunk length, compression
        op::CHUNK_INDEX => {
            body.skip(8 * 4)?;
            body.skip_prefixed("index map")?;
            body.skip(8)?;
            body.string()
        }
        op::ATTACHMENT => attachment(body),
        // offset, length, log time, create time, data size; name, media type
        op::ATTACHMENT_INDEX => {
            body.skip(40)?;
            body.string()?;
            body.string()
        }
        // fixed counts and times, then a u16→u64 map of fixed-size entries
        op::STATISTICS => {
            body.skip(8 + 2 + 4 * 4 + 8 + 8)?;
            body.skip_prefixed("index")
        }
        // name, metadata
        op::METADATA => {
            body.string()?;
            body.string_map()
        }
        // offset, length, name
        op::METADATA_INDEX => {
            body.skip(16)?;
            body.string()
        }
        _ => Ok(()),
    }
}

/// A chunk: start and end times, its records' uncompressed size and CRC,
/// the compression, and the stored records, which are decompressed
/// (bounded) and walked.
fn chunk(body: &mut Body<'_>, budget: &Budget) -> Checked {
    body.skip(16)?;
    let uncompressed = body.u64("chunk size")?;
    body.skip(4)?;
    let n = body.prefixed("compression")?;
    let codec = &body.b[body.pos..body.pos + n];
    body.pos += n;
    let records = body.u64("chunk")?;
    let at = body.base + body.pos;
    if records > body.left() as u64 {
        return Err(body.bad("chunk"));
    }
    let stored = &body.b[body.pos..body.pos + records as usize];
    match codec {
        b"" if records == uncompressed => walk(stored, at, true, budget),
        b"" => Err((
            at,
            format!("an uncompressed chunk of {records} bytes claiming {uncompressed}"),
        )),
        b"lz4" => walk(
            &decompressed("lz4", stored, uncompressed, at, budget)?,
            at,
            true,
            budget,
        ),
        b"zstd" => walk(
            &decompressed("zstd", stored, uncompressed, at, budget)?,
            at,
            true,
            budget,
        ),
        other => Err((
            at,
            format!(
                "a chunk compressed by {:?} (this build reads uncompressed, lz4 and zstd chunks)",
                String::from_utf8_lossy(other)
            ),
        )),
    }
}

/// An attachment: log and create times, name, media type, then its data
/// and the data's u32 CRC (the mcap crate slices for the CRC without
/// checking it is there: a fuzzing find).
fn attachment(body: &mut Body<'_>) -> Checked {
    body.skip(16)?;
    body.string()?;
    body.string()?;
    let n = body.u64("attachment")?;
    if n.saturating_add(4) > body.left() as u64 {
        return Err(body.bad("attachment"));
    }
    Ok(())
}

/// A compressed chunk's records, decompressed: exactly the size it
/// claims, read as a stream that stops one byte past it, and never more
/// than the codec can expand `stored` to, whatever the chunk claims: 255
/// bytes a byte for LZ4, 32768 for Zstandard (a 128 KiB block from a
/// 4-byte RLE block).
fn decompressed(
    codec: &str,
    stored: &[u8],
    claimed: u64,
    at: usize,
    budget: &Budget,
) -> Checked<Vec<u8>> {
    use std::io::Read as _;
    let most = match codec {
        "lz4" => 255 * stored.len() as u64 + 64,
        _ => 32_768 * stored.len() as u64,
    };
    if claimed > most {
        return Err((
            at,
            format!(
                "a {codec} chunk: {} bytes claiming {claimed} uncompressed (at most {most})",
                stored.len()
            ),
        ));
    }
    // Charged before anything is decompressed, all chunks together (the
    // crate holds each chunk's records again, one chunk at a time), and
    // held in exactly the size charged.
    budget.try_charge(claimed).map_err(|why| {
        (
            at,
            format!("a {codec} chunk of {claimed} bytes uncompressed, {why}"),
        )
    })?;
    let mut out = Vec::with_capacity(claimed as usize);
    let read = match codec {
        "lz4" => lz4::Decoder::new(stored).and_then(|d| d.take(claimed + 1).read_to_end(&mut out)),
        _ => zstd::Decoder::new(stored).and_then(|d| d.take(claimed + 1).read_to_end(&mut out)),
    };
    match read {
        Ok(_) if out.len() as u64 == claimed => Ok(out),
        Ok(_) => Err((
            at,
            format!(
                "a {codec} chunk: {} bytes uncompressed, claiming {claimed}",
                out.len()
            ),
        )),
        Err(e) => Err((
            at,
            format!("a {codec} chunk that does not decompress ({e})"),
        )),
    }
}
