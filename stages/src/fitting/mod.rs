//! The model against the measurements: the Rayleigh damping fit with its
//! peak-to-mode assignment, modal identification without the model and
//! its correlation with the model.

pub mod assignment;
pub mod correlation;
pub mod damping;
pub mod identification;
pub mod study;
