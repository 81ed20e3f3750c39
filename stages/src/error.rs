//! The one error type of the `stages` layer.
//!
//! Every variant names what was wrong in the user's terms: the config key and
//! the value found for bad parameters, the stage and the quantity for numerical
//! failures. The engine adds the file name when it reports them.

use std::fmt;

/// What went wrong inside a stage computation.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A parameter is outside its admissible range.
    InvalidParameter {
        /// Dotted config key, e.g. `beam.length_m`.
        key: String,
        /// The value as found, rendered for the message.
        found: String,
        /// What would have been accepted.
        expected: String,
    },
    /// Lab data that cannot be used as it is.
    Data {
        /// The file, as the config names it.
        file: String,
        /// Where in it: `line 12, column force_N`, `header`, `message 3`…
        location: String,
        /// What was found there.
        found: String,
        /// What was expected instead.
        expected: String,
    },
    /// A numerical procedure could not produce a trustworthy result.
    Numerical {
        /// Which computation failed, e.g. `banded Cholesky of K - σM`.
        what: String,
        /// Why, with the figures that show it.
        detail: String,
    },
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn invalid(key: &str, found: impl fmt::Display, expected: impl Into<String>) -> Self {
        Error::InvalidParameter {
            key: key.to_owned(),
            found: readable_number(found.to_string()),
            expected: expected.into(),
        }
    }

    /// Shorthand for [`Error::Data`].
    pub fn data(
        file: &str,
        location: impl Into<String>,
        found: impl Into<String>,
        expected: impl Into<String>,
    ) -> Self {
        Error::Data {
            file: file.to_owned(),
            location: location.into(),
            found: found.into(),
            expected: expected.into(),
        }
    }

    /// Shorthand for [`Error::Numerical`].
    pub fn numerical(what: impl Into<String>, detail: impl Into<String>) -> Self {
        Error::Numerical {
            what: what.into(),
            detail: detail.into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter {
                key,
                found,
                expected,
            } => write!(f, "`{key}` = {found}: expected {expected}"),
            Error::Data {
                file,
                location,
                found,
                expected,
            } => write!(f, "{file}, {location}: found {found}, expected {expected}"),
            Error::Numerical { what, detail } => write!(f, "{what} failed: {detail}"),
        }
    }
}

impl std::error::Error for Error {}

/// Checks that the config value `v` of `key` is finite and within the
/// physically plausible range `[lo, hi]` (in `unit`), naming the range when
/// it is not: a value far outside what any lab beam or patch could have is a
/// typo (a missing exponent, a unit slip), not a model to compute.
pub fn plausible(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        // A slipped exponent prints as 300 digits in plain notation.
        let found = if v != 0.0 && !(1e-3..1e6).contains(&v.abs()) {
            format!("{v:e}")
        } else {
            v.to_string()
        };
        Err(Error::invalid(
            key,
            found,
            format!("a finite value from {lo:e} to {hi:e} {unit} (the physically plausible range)"),
        ))
    }
}

/// Checks that the count `v` of `key` is within `range`, naming the range
/// when it is not: counts that size allocations or loops are bounded.
pub fn count_in<T>(key: &str, v: T, range: std::ops::RangeInclusive<T>) -> Result<()>
where
    T: PartialOrd + fmt::Display,
{
    if range.contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(
            key,
            &v,
            format!("from {} to {}", range.start(), range.end()),
        ))
    }
}

/// Result alias for stage computations.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A config value that is either a number or one of a few words (`"auto"`,
/// `"off"`): the number becomes `number(n)`, a word its entry of `words`,
/// anything else an error naming what was found and `expected`.
pub(crate) fn number_or_word<'de, D, N, T>(
    d: D,
    number: impl FnOnce(N) -> T,
    words: &[(&str, T)],
    expected: &str,
) -> std::result::Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    N: serde::Deserialize<'de>,
    T: Copy,
{
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Raw<N> {
        Number(N),
        Word(String),
    }
    match <Raw<N> as serde::Deserialize>::deserialize(d)? {
        Raw::Number(n) => Ok(number(n)),
        Raw::Word(w) => words
            .iter()
            .find(|(word, _)| *word == w)
            .map(|&(_, value)| value)
            .ok_or_else(|| serde::de::Error::custom(format!("{w:?}: expected {expected}"))),
    }
}

/// A number as a reader can take it in: `f64`'s `Display` writes `1e308`
/// as its 309 digits, so a long plain number is written in scientific
/// notation; anything else is kept as it is.
fn readable_number(text: String) -> String {
    if text.len() <= 21
        || !text
            .bytes()
            .all(|b| b.is_ascii_digit() || b"-.".contains(&b))
    {
        return text;
    }
    text.parse::<f64>().map_or(text, |x| format!("{x:e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by a careless config: `export.sample_rate_hz = 1e308` was
    /// refused with its 309 digits.
    #[test]
    fn a_huge_number_in_an_error_is_written_as_scientific_not_309_digits() {
        let e = Error::invalid("export.sample_rate_hz", 1e308, "at most 1e7 Hz").to_string();
        assert!(e.contains("= 1e308"), "{e}");
        let e = Error::invalid("beam.elements", 20, "a count").to_string();
        assert!(e.contains("= 20"), "{e}");
        let e = Error::invalid("modal.modes", "many", "a count").to_string();
        assert!(e.contains("many"), "{e}");
    }
}
