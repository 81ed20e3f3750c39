//! The lab's file formats: analyzer frequency responses (HP SDF, HP ASCII
//! export, UFF 58/58b, CSV) and hammer records (CSV, MCAP, LabVIEW LVM), each read into
//! typed values with every problem named by file, line and field.

pub mod budget;
pub mod bytes;
pub mod c_header;
pub mod csv;
pub mod export;
pub mod hammer;
pub mod lvm;
pub mod mat;
pub mod mcap_layout;
pub mod response;
pub mod sdf;
pub mod tdms;
pub mod uff;
pub mod units;
