//! The stages of the pipeline: one file each, and this table of them.
//!
//! A stage's file declares it whole ([`StageDef`]: its version, its config
//! slices, its upstream stages, its raw files and its `run`, which calls
//! into the `stages` crate and packages the result); its row here names
//! the file and the stage's type, and gives the stage its file's name.
//! Adding a stage is its file and one row (`docs/architecture.md`).

use crate::stage::{Named, Stage};

mod prelude;

/// Each row `file::Type` declares the module, re-exports its stage type
/// (which a downstream stage names among its inputs) and names it after
/// the file, in declaration order.
macro_rules! table {
    ($($file:ident::$stage:ident,)*) => {
        $(
            pub(crate) mod $file;
            pub(crate) use $file::$stage;
            impl Named for $stage {
                const NAME: &'static str = stringify!($file);
            }
        )*

        /// Every stage, in declaration order.
        pub static STAGES: &[Stage] = &[$(Stage::of::<$stage>(),)*];
    };
}

table! {
    fem::Fem,
    modal::Modal,
    bonded::Bonded,
    hammer::Hammer,
    response::Response,
    frf::Frf,
    modal_id::ModalId,
    damping::Damping,
    correlation::Correlation,
    duhamel::Duhamel,
    model::Model,
    gains::Gains,
    closed_loop::ClosedLoop,
    chain_safe::ChainSafe,
    dynamic::Dynamic,
    dynamic_uncertainty::DynamicUncertainty,
    uncertainty::Uncertainty,
    export::Export,
    placement::Placement,
    validate::Validate,
    report::Report,
}

/// The longest stage name: the column every stage's line in `run`,
/// `status` and `list` is padded to.
pub(crate) fn name_width() -> usize {
    STAGES.iter().map(|s| s.name.len()).max().unwrap_or(0)
}
