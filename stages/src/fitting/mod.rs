//! The model against the measurements: the Rayleigh damping fit with its
//! peak-to-mode assignment, and the validation of the closed loops.

pub mod assignment;
pub mod damping;
pub mod identification;
pub mod study;
pub mod validate;
