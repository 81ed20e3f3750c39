//! How the project writes a number as text: one formatter, set per use.
//!
//! Every place a number becomes text (a file name's γ, a report's table,
//! an axis tick, an SVG coordinate, a C header's constant, a sweep page)
//! says how many digits it keeps, whether trailing zeros go and where
//! plain notation gives way to scientific; this module does the writing,
//! so the rules (zero, the sign of a rounded zero, trimming) are one.

/// How many digits a number keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Digits {
    /// After the decimal point.
    Decimals(usize),
    /// Significant figures in all.
    Significant(usize),
}

/// How to write a number: plain with `plain` digits where `|x|` lies in
/// `plain_range` (and zero, unless `zero_plain` is off), scientific with
/// `scientific_decimals` decimals on the mantissa elsewhere; trailing
/// zeros trimmed where `trim` says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Number {
    pub plain: Digits,
    /// `[lo, hi)` of `|x|` written plain; everything plain by default.
    pub plain_range: (f64, f64),
    pub zero_plain: bool,
    pub scientific_decimals: usize,
    pub trim: Trim,
}

/// Which trailing zeros go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trim {
    /// None: a column of numbers keeps its width.
    Keep,
    /// The plain form's (`2.500` → `2.5`, `1.000` → `1`).
    Plain,
    /// The plain form's and the mantissa's (`1.500000e-6` → `1.5e-6`).
    Both,
}

impl Number {
    /// Plain with `decimals` decimals, trailing zeros trimmed.
    pub const fn decimals(decimals: usize) -> Number {
        Number {
            plain: Digits::Decimals(decimals),
            plain_range: (0.0, f64::INFINITY),
            zero_plain: true,
            scientific_decimals: decimals,
            trim: Trim::Plain,
        }
    }

    /// Scientific always, `decimals` on the mantissa, nothing trimmed:
    /// with 16, a double read back is the same double.
    pub const fn scientific(decimals: usize) -> Number {
        Number {
            plain: Digits::Decimals(decimals),
            plain_range: (0.0, 0.0),
            zero_plain: false,
            scientific_decimals: decimals,
            trim: Trim::Keep,
        }
    }

    /// Plain in `[lo, hi)`, scientific with `decimals` decimals outside.
    pub const fn plain_in(self, lo: f64, hi: f64, decimals: usize) -> Number {
        Number {
            plain_range: (lo, hi),
            scientific_decimals: decimals,
            ..self
        }
    }

    pub const fn trim(self, trim: Trim) -> Number {
        Number { trim, ..self }
    }

    pub const fn digits(self, plain: Digits) -> Number {
        Number { plain, ..self }
    }

    /// `x` as text. A non-finite `x` is written as Rust writes it (`NaN`,
    /// `inf`); a value that rounds to zero is `0`, never `-0`.
    pub fn format(&self, x: f64) -> String {
        let (lo, hi) = self.plain_range;
        let zero = x == 0.0 && self.zero_plain;
        if zero || !x.is_finite() || (lo..hi).contains(&x.abs()) {
            let decimals = match self.plain {
                Digits::Decimals(d) => d,
                Digits::Significant(s) => significant_decimals(x, s),
            };
            let mut text = format!("{x:.decimals$}");
            if self.trim != Trim::Keep {
                text.truncate(trim_zeros(&text).len());
            }
            return unsigned_zero(text);
        }
        let text = format!("{x:.*e}", self.scientific_decimals);
        match (self.trim, text.split_once('e')) {
            (Trim::Both, Some((mantissa, exponent))) => {
                format!("{}e{exponent}", trim_zeros(mantissa))
            }
            _ => text,
        }
    }
}

/// Decimals that give `x` `figures` significant figures (none for a
/// number of as many integer digits or more).
fn significant_decimals(x: f64, figures: usize) -> usize {
    if x == 0.0 || !x.is_finite() {
        return figures.saturating_sub(1);
    }
    let magnitude = x.abs().log10().floor() as i64;
    (figures as i64 - 1 - magnitude).max(0) as usize
}

/// A decimal's trailing zeros, and its point if nothing follows it:
/// `2.500` → `2.5`, `1.000` → `1`; an integer is left alone.
pub fn trim_zeros(text: &str) -> &str {
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text
    }
}

/// A negative number that rounds to zero is written as zero, unsigned.
fn unsigned_zero(mut text: String) -> String {
    let zero = (text.strip_prefix('-')).is_some_and(|t| t.bytes().all(|b| b == b'0' || b == b'.'));
    if zero {
        text.remove(0);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_numbers_trim_their_zeros_and_never_print_minus_zero() {
        let n = Number::decimals(3);
        assert_eq!(n.format(2.5), "2.5");
        assert_eq!(n.format(1.0), "1");
        assert_eq!(n.format(-0.0001), "0");
        assert_eq!(n.format(0.0), "0");
        assert_eq!(n.format(-12.3456), "-12.346");
        assert_eq!(n.format(1200.0), "1200");
        assert_eq!(n.trim(Trim::Keep).format(2.5), "2.500");
        assert_eq!(n.trim(Trim::Keep).format(-0.0001), "0.000");
    }

    #[test]
    fn scientific_numbers_round_trip_with_sixteen_decimals() {
        let n = Number::scientific(16);
        for x in [0.1, -1.0 / 3.0, 6.02e23, 0.0, f64::MIN_POSITIVE] {
            let text = n.format(x);
            assert!(text.contains('e'), "{text}");
            assert_eq!(text.parse::<f64>().unwrap(), x, "{text}");
        }
    }

    #[test]
    fn outside_the_plain_range_numbers_are_scientific() {
        let n = Number::decimals(6).plain_in(1e-3, 1e5, 6).trim(Trim::Plain);
        assert_eq!(n.format(2e-6), "2.000000e-6");
        assert_eq!(n.trim(Trim::Both).format(2e-6), "2e-6");
        assert_eq!(n.trim(Trim::Both).format(1.4239e-6), "1.4239e-6");
        assert_eq!(n.format(123456.0), "1.234560e5");
        assert_eq!(n.format(0.0), "0");
        assert_eq!(n.format(0.5), "0.5");
    }

    #[test]
    fn significant_figures_count_from_the_first_digit() {
        let n = Number::decimals(0)
            .digits(Digits::Significant(3))
            .trim(Trim::Keep);
        assert_eq!(n.format(0.012345), "0.0123");
        assert_eq!(n.format(12.345), "12.3");
        assert_eq!(n.format(12345.0), "12345");
        assert_eq!(n.format(0.0), "0.00");
    }

    #[test]
    fn non_finite_numbers_are_written_not_dropped() {
        let n = Number::decimals(2).plain_in(1e-3, 1e5, 2);
        assert_eq!(n.format(f64::NAN), "NaN");
        assert_eq!(n.format(f64::INFINITY), "inf");
        assert_eq!(n.format(f64::NEG_INFINITY), "-inf");
    }
}
