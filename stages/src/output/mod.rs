//! What the stages publish: tables, figures, matrices for other tools, the
//! report, and the names the files go under.

pub mod base64;
pub mod export;
pub mod figure;
pub mod names;
pub mod report;
pub(crate) mod serde_mat;
pub mod sweep;
pub mod table;
pub mod vector;
