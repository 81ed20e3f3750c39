//! The science of the beam pipeline: pure functions from typed inputs and
//! a config slice to typed outputs, grouped by concern so the tree reads as
//! the design: [`formats`] (the lab's files), [`beam`] (model, modes,
//! piezo forcing), [`dynamics`] (damping, sensor chain, hammer simulation),
//! [`hammer`] (FRFs from hammer records), [`fitting`] (damping fit,
//! validation, modal identification), [`control`] (H∞ bound, gains,
//! norms, dynamic controller, placement), [`output`] (tables, figures,
//! report) and [`lab`] (the virtual lab).
//!
//! Nothing here opens a file, reads the clock or prints: the engine (the
//! `pipeline` crate) owns all I/O, caching and scheduling, which is what lets
//! it cache, parallelise and test every stage the same way.
//!
//! ```
//! use stages::beam::fem::{self, BeamConfig, Support};
//! use stages::beam::modal::{self, ModalConfig};
//!
//! let beam = BeamConfig { elements: 20, root: Support::Clamped, ..BeamConfig::paper(20) };
//! let model = fem::run(&beam)?;
//! let modes = modal::run(&model, &ModalConfig::default())?;
//! stages::assert_close!(modes.omega[0], 72.55, abs = 0.01); // rad/s, Euler–Bernoulli
//! # Ok::<(), stages::Error>(())
//! ```

// Index loops mirror the formulas they implement (Σᵢ aᵢⱼ xⱼ); iterator
// chains would hide the indices the comments and papers refer to.
#![allow(clippy::needless_range_loop)]

pub mod beam;
pub mod control;
pub mod dynamics;
mod error;
pub mod fitting;
pub mod formats;
pub mod hammer;
pub mod lab;
pub mod output;
pub mod random;
pub mod report;
pub mod search;
#[cfg(test)]
mod testing;

#[cfg(test)]
#[global_allocator]
static ALLOCATOR: testing::allocation::Counting = testing::allocation::Counting;
pub mod tolerance;

pub use error::{Error, Result};
