//! The engine of the beam pipeline: configuration, the artifact store, the
//! stage DAG and its scheduler, and the `pipeline` command line.
//!
//! The science lives in the `stages` crate as pure functions; this crate
//! owns every file the pipeline reads or writes. See `docs/architecture.md`
//! for the picture.

pub mod add;
pub mod artifact;
pub mod bench;
pub mod cli;
pub mod config;
pub mod engine;
mod error;
pub mod fence;
pub mod inspect;
mod lab_files;
mod progress;
mod run;
pub use run::STAGES;
pub mod serve;
pub mod sources;
pub mod stage;
pub mod store;
pub mod summary;
pub mod sweep;
pub mod synth;
pub mod verify;
pub mod watch;

pub use error::{Error, Result};
