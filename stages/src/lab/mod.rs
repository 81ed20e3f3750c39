//! The virtual lab that writes the shipped synthetic raw data, and its
//! random numbers.

pub mod random;
pub mod virtual_lab;
