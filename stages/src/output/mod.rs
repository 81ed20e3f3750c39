//! What the stages publish: tables, figures, the names the files go under.

pub mod base64;
pub mod figure;
pub(crate) mod html;
pub mod names;
pub mod number;
pub(crate) mod serde_mat;
pub mod table;
pub mod vector;
