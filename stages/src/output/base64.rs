//! Base64 with padding (RFC 4648 §4): bytes inside text, for the report
//! page's inlined chart data and the cached matrices ([`super::serde_mat`]).
//!
//! Encoding writes into any [`std::fmt::Write`], so a matrix of hundreds of
//! megabytes goes straight into the JSON being written, never through a
//! `String` of its own; decoding yields the bytes one at a time, so a
//! reader fills its own buffer with no copy in between.

use std::fmt::{self, Write};

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// `data` in base64, written to `out`.
pub fn encode_to(data: &[u8], out: &mut impl Write) -> fmt::Result {
    let mut quad = [0u8; 4];
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = u32::from(b[0]) << 16 | u32::from(b[1]) << 8 | u32::from(b[2]);
        for (k, q) in quad.iter_mut().enumerate() {
            *q = if k <= chunk.len() {
                ALPHABET[(n >> (18 - 6 * k) & 63) as usize]
            } else {
                b'='
            };
        }
        // The alphabet is ASCII.
        out.write_str(std::str::from_utf8(&quad).map_err(|_| fmt::Error)?)?;
    }
    Ok(())
}

/// `data` in base64.
pub fn encode(data: &[u8]) -> String {
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    // Writing to a String cannot fail.
    let _ = encode_to(data, &mut out);
    out
}

/// How many bytes `text` decodes to; an error naming what is wrong when
/// it is not base64 with padding.
pub fn decoded_len(text: &[u8]) -> Result<usize, String> {
    if !text.len().is_multiple_of(4) {
        return Err(format!(
            "{} characters of base64, not a multiple of 4",
            text.len()
        ));
    }
    let padding = text.iter().rev().take_while(|&&c| c == b'=').count();
    if padding > 2 {
        return Err(format!("{padding} padding characters, at most 2"));
    }
    Ok(text.len() / 4 * 3 - padding)
}

fn value(c: u8, at: usize) -> Result<u32, String> {
    let v = match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => return Err(format!("{:?} at character {at}, not base64", c as char)),
    };
    Ok(u32::from(v))
}

/// Decodes `text` into `sink`, one byte at a time, in order.
pub fn decode_into(text: &[u8], mut sink: impl FnMut(u8)) -> Result<(), String> {
    let len = decoded_len(text)?;
    // Only the trailing padding decodes to nothing; an `=` anywhere else
    // is refused by `value`.
    let padding = text.len() / 4 * 3 - len;
    let mut emitted = 0;
    for (q, quad) in text.chunks(4).enumerate() {
        let mut n = 0u32;
        let last = q + 1 == text.len() / 4;
        for (k, &c) in quad.iter().enumerate() {
            let v = if last && k >= 4 - padding {
                0
            } else {
                value(c, 4 * q + k)?
            };
            n = n << 6 | v;
        }
        for k in 0..3 {
            if emitted < len {
                sink((n >> (16 - 8 * k) & 0xff) as u8);
                emitted += 1;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn encoding_is_rfc_4648() {
        // The RFC's own test vectors (§10).
        let cases = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (plain, coded) in cases {
            assert_eq!(encode(plain.as_bytes()), coded, "{plain}");
            let mut back = Vec::new();
            decode_into(coded.as_bytes(), |b| back.push(b)).unwrap();
            assert_eq!(back, plain.as_bytes(), "{coded}");
        }
    }

    #[test]
    fn bad_text_is_refused_with_its_reason() {
        let err = |t: &str| decode_into(t.as_bytes(), |_| ()).unwrap_err();
        assert!(err("Zm9").contains("not a multiple of 4"));
        assert!(err("Z===").contains("3 padding characters"));
        assert!(err("Zm,v").contains("',' at character 2"));
        // Padding only at the very end.
        assert!(err("Zg==Zm9v").contains("'=' at character 2"));
        assert!(err("Zg=A").contains("'=' at character 2"));
    }

    proptest! {
        #[test]
        fn decoding_inverts_encoding(data in proptest::collection::vec(any::<u8>(), 0..200)) {
            let text = encode(&data);
            prop_assert_eq!(decoded_len(text.as_bytes()).unwrap(), data.len());
            let mut back = Vec::new();
            decode_into(text.as_bytes(), |b| back.push(b)).unwrap();
            prop_assert_eq!(back, data);
        }
    }
}
