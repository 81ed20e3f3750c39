//! Control: the H∞ bound, static gains and certified norms, the dynamic
//! comparison controller and its Riccati equations, and the pair's placement.

pub mod hinf;
pub mod placement;
pub mod riccati;
