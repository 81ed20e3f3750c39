//! One input budget per file: how many bytes a reader may inflate and
//! decode from one lab file, counted across all its variables, chunks,
//! segments and channels, and refused the moment it is passed.
//!
//! A cap per element does not bound a file: a 261 KB MAT file of many
//! compressed variables, each under a per-variable cap, inflated to
//! 2.4 GB, and MATLAB's habit of storing doubles as `uint8` makes the
//! decoded values eight times the inflated bytes. So every reader charges
//! one [`Budget`] for what it holds in memory on the file's behalf:
//! inflated or decompressed bytes, 8 bytes per decoded value, and a fixed
//! overhead per channel or segment it builds (a file of many empty
//! channels costs memory without values). The default is
//! [`DEFAULT_LIMIT`], 1 GiB; `pipeline --max-decoded-mib N` sets another
//! for the whole process ([`set_limit`]), since what a machine can spare
//! is the user's to say, not the file's.
//!
//! The budget also bounds work where a format lets a few bytes stand for
//! many steps (a TDMS object list carried into segment after segment):
//! each step is charged as [`STEP`] bytes.

use crate::error::{Error, Result};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The default budget per file: 1 GiB of decoded values (134 million
/// doubles, over an hour of four channels at 25.6 kHz).
pub const DEFAULT_LIMIT: u64 = 1 << 30;

/// What one step of work costs against the budget (a step that holds
/// nothing, such as visiting a channel with no data in a segment).
pub const STEP: u64 = 8;

/// The bytes one decoded value costs: an `f64`.
pub const VALUE: u64 = 8;

static LIMIT: AtomicU64 = AtomicU64::new(DEFAULT_LIMIT);

/// Sets the budget of every file read from now on in this process.
pub fn set_limit(bytes: u64) {
    LIMIT.store(bytes, Ordering::Relaxed);
}

/// The budget every file gets.
pub fn limit() -> u64 {
    LIMIT.load(Ordering::Relaxed)
}

/// What one file may still cost.
#[derive(Debug)]
pub struct Budget {
    file: String,
    limit: u64,
    used: Cell<u64>,
}

impl Budget {
    /// The process's budget ([`limit`]) for `file`.
    pub fn for_file(file: &str) -> Budget {
        Budget::with_limit(file, limit())
    }

    pub fn with_limit(file: &str, limit: u64) -> Budget {
        Budget {
            file: file.to_owned(),
            limit,
            used: Cell::new(0),
        }
    }

    /// What has been charged so far.
    pub fn used(&self) -> u64 {
        self.used.get()
    }

    /// What may still be charged.
    pub fn remaining(&self) -> u64 {
        self.limit.saturating_sub(self.used.get())
    }

    /// Charges `bytes` for `what` (a message fragment: "a compressed
    /// variable of 300 MB"), refusing once the total passes the limit.
    pub fn charge(&self, bytes: u64, what: impl FnOnce() -> String) -> Result<()> {
        let used = self.used.get().saturating_add(bytes);
        if used > self.limit {
            return Err(Error::data(
                &self.file,
                "the file",
                format!("{} taking the decoded size to {used} bytes", what()),
                format!(
                    "at most {} bytes (the input budget per file; a larger file is read with \
                     `pipeline --max-decoded-mib N`)",
                    self.limit
                ),
            ));
        }
        self.used.set(used);
        Ok(())
    }

    /// Charges `bytes` for a reader whose errors are its own: on refusal,
    /// the phrase to put in its message ("beyond the input budget: …").
    pub fn try_charge(&self, bytes: u64) -> std::result::Result<(), String> {
        let used = self.used.get().saturating_add(bytes);
        if used > self.limit {
            return Err(format!(
                "taking the file's decoded size to {used} bytes, beyond its input budget of {} \
                 bytes (`pipeline --max-decoded-mib N` reads a larger file)",
                self.limit
            ));
        }
        self.used.set(used);
        Ok(())
    }

    /// Charges `n` decoded values.
    pub fn values(&self, n: usize, what: impl FnOnce() -> String) -> Result<()> {
        self.charge((n as u64).saturating_mul(VALUE), what)
    }

    /// Charges `n` values kept in vectors grown by pushing: twice their
    /// size, what doubling may have reserved when the last one arrives.
    pub fn pushed(&self, n: usize, what: impl FnOnce() -> String) -> Result<()> {
        self.charge((n as u64).saturating_mul(2 * VALUE), what)
    }

    /// Charges `n` steps of work.
    pub fn steps(&self, n: usize, what: impl FnOnce() -> String) -> Result<()> {
        self.charge((n as u64).saturating_mul(STEP), what)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_adds_up_across_charges_and_refuses_the_one_that_passes_it() {
        let b = Budget::with_limit("bomb.mat", 100);
        b.charge(60, || "a".into()).unwrap();
        b.values(5, || "b".into()).unwrap();
        assert_eq!((b.used(), b.remaining()), (100, 0));
        let e = b.charge(1, || "variable x".into()).unwrap_err().to_string();
        assert!(
            e.contains("bomb.mat") && e.contains("variable x taking the decoded size to 101"),
            "{e}"
        );
        assert!(e.contains("--max-decoded-mib"), "{e}");
        // A refused charge is not counted.
        assert_eq!(b.used(), 100);
        assert!(b.values(usize::MAX, String::new).is_err());
    }
}
