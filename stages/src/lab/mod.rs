//! The virtual lab that writes the shipped synthetic raw data.

pub mod virtual_lab;
