//! One file per stage: each `run` function reads what its declaration in
//! [`crate::registry`] names, calls into the `stages` crate and packages
//! the result; the registry itself is only the table.

pub(crate) mod bonded;
pub(crate) mod closed_loop;
pub(crate) mod correlation;
pub(crate) mod damping;
pub(crate) mod duhamel;
pub(crate) mod dynamic;
pub(crate) mod export;
pub(crate) mod fem;
pub(crate) mod frf;
pub(crate) mod gains;
pub(crate) mod hammer;
pub(crate) mod modal;
pub(crate) mod modal_id;
pub(crate) mod model;
pub(crate) mod placement;
pub(crate) mod report;
pub(crate) mod response;
pub(crate) mod uncertainty;
pub(crate) mod validate;

/// What the stage files share: the engine's types, the upstream keys and
/// the science they call.
mod prelude {
    pub(crate) use crate::artifact::Produced;
    pub(crate) use crate::error::Result;
    pub(crate) use crate::registry::*;
    pub(crate) use crate::stage::Context;
    pub(crate) use stages::beam::fem;
    pub(crate) use stages::beam::modal;
    pub(crate) use stages::beam::piezo;
    pub(crate) use stages::control::hinf::closed_loop;
    pub(crate) use stages::control::hinf::design;
    pub(crate) use stages::control::hinf::discrete::{self, ExportConfig};
    pub(crate) use stages::control::hinf::dynamic::{self, DynamicStudy, PaperCase};
    pub(crate) use stages::control::hinf::hold::Hold;
    pub(crate) use stages::control::hinf::summary::LoopExport;
    pub(crate) use stages::control::hinf::uncertainty::{self, Uncertainty, UncertaintyConfig};
    pub(crate) use stages::control::placement;
    pub(crate) use stages::control::validate;
    pub(crate) use stages::dynamics::duhamel;
    pub(crate) use stages::dynamics::{FittedModes, ModalDamping, ModalLoop};
    pub(crate) use stages::fitting::correlation::{self, Correlation};
    pub(crate) use stages::fitting::damping::{self, DampingFit};
    pub(crate) use stages::fitting::identification::measured::IdentificationSummary;
    pub(crate) use stages::fitting::identification::{self as ident, IdentificationConfig};
    pub(crate) use stages::fitting::study;
    pub(crate) use stages::formats::export;
    pub(crate) use stages::formats::{hammer, response};
    pub(crate) use stages::hammer::{self as impact_test, PointFrfs};
    pub(crate) use stages::output::names;
    pub(crate) use stages::report;
}
