//! The science of the beam pipeline: one module per stage, pure functions
//! from typed inputs and a config slice to typed outputs.
//!
//! Nothing here opens a file, reads the clock or prints: the engine (the
//! `pipeline` crate) owns all I/O, caching and scheduling, which is what lets
//! it cache, parallelise and test every stage the same way.
//!
//! ```
//! use stages::fem::{self, BeamConfig, Support};
//! use stages::modal::{self, ModalConfig};
//!
//! let beam = BeamConfig { elements: 20, root: Support::Clamped, ..BeamConfig::paper(20) };
//! let model = fem::run(&beam)?;
//! let modes = modal::run(&model, &ModalConfig::default())?;
//! assert!((modes.omega[0] - 72.55).abs() < 0.01); // rad/s, Euler–Bernoulli
//! # Ok::<(), stages::Error>(())
//! ```

// Index loops mirror the formulas they implement (Σᵢ aᵢⱼ xⱼ); iterator
// chains would hide the indices the comments and papers refer to.
#![allow(clippy::needless_range_loop)]

pub mod analytic;
pub mod assignment;
pub mod banded;
pub mod bspline;
pub mod csv;
pub mod damping;
pub mod duhamel;
pub mod dynamics;
mod error;
pub mod export;
pub mod fem;
pub mod figure;
pub mod hammer;
pub mod hinf;
pub mod modal;
pub mod piezo;
pub mod placement;
pub mod random;
pub mod report;
pub mod response;
pub mod riccati;
pub mod sdf;
mod serde_mat;
pub mod subspace;
pub mod table;
#[cfg(test)]
mod testing;
pub mod uff;
pub mod validate;
pub mod virtual_lab;

pub use error::{Error, Result};
