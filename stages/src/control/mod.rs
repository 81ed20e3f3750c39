//! Control: the H∞ bound, static gains and certified norms, the dynamic
//! comparison controller and its Riccati equations, the pair's placement,
//! and the closed loops validated against the measured ones (which closes
//! the model's loop through the chain, so it sits above both the fit and
//! the design).

pub mod cases;
pub mod chain;
pub mod designs;
pub mod dynamic;
pub mod hinf;
pub mod norm;
pub mod placement;
pub mod riccati;
pub mod target;
pub mod uncertainty;
pub mod validate;
