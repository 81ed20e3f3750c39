//! What every stage file shares: the engine's types and the science the
//! stages call. Part of every stage's code hash (`pipeline/sources.rs`).

pub(crate) use crate::artifact::Produced;
pub(crate) use crate::config::Config;
pub(crate) use crate::error::Result;
pub(crate) use crate::stage::{Context, Inputs, RawInput, StageDef, params};
pub(crate) use stages::beam::fem;
pub(crate) use stages::beam::modal;
pub(crate) use stages::beam::piezo;
pub(crate) use stages::control::chain::hold::Hold;
pub(crate) use stages::control::designs;
pub(crate) use stages::control::dynamic::{self, DynamicStudy, PaperCase};
pub(crate) use stages::control::hinf::chain_safe;
pub(crate) use stages::control::hinf::closed_loop;
pub(crate) use stages::control::hinf::design;
pub(crate) use stages::control::hinf::summary::LoopExport;
pub(crate) use stages::control::placement;
pub(crate) use stages::control::target::discrete::{self, ExportConfig};
pub(crate) use stages::control::uncertainty::{self, UncertaintyConfig};
pub(crate) use stages::control::validate;
pub(crate) use stages::dynamics::SensorChain;
pub(crate) use stages::dynamics::duhamel;
pub(crate) use stages::dynamics::duhamel::ImpactConfig;
pub(crate) use stages::dynamics::{FittedModes, ModalDamping, ModalLoop};
pub(crate) use stages::fitting::correlation;
pub(crate) use stages::fitting::damping::{self, DampingFit};
pub(crate) use stages::fitting::identification::measured::IdentificationSummary;
pub(crate) use stages::fitting::identification::{self as ident, IdentificationConfig};
pub(crate) use stages::fitting::study;
pub(crate) use stages::formats::export;
pub(crate) use stages::formats::{hammer, response};
pub(crate) use stages::hammer::{self as impact_test, PointFrfs};
pub(crate) use stages::output::names;
pub(crate) use stages::report;
