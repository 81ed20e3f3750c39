//! The validation report: one self-contained page and its Markdown twin.

use super::prelude::*;
use super::{
    ChainSafe, ClosedLoop, Correlation, Damping, Duhamel, Dynamic, Export, Fem, Frf, Gains, Modal, ModalId,
    Placement, Uncertainty, Validate,
};

pub(crate) struct Report;

params! {
    struct Params {
        model: design::ModelConfig = "model",
    }
}

impl StageDef for Report {
    const VERSION: u32 = 20;
    const ABOUT: &'static str =
        "the validation report: one self-contained HTML page and its Markdown twin";
    /// How many figures it shows.
    type Value = usize;
    type Params = Params;
    type Inputs = (
        Fem,
        Modal,
        Placement,
        Duhamel,
        Frf,
        ModalId,
        Correlation,
        Damping,
        Gains,
        ClosedLoop,
        ChainSafe,
        Dynamic,
        Validate,
        Uncertainty,
        Export,
    );
    /// Every figure the report shows, as the stages rendered it.
    const READS_FILES: &'static [&'static str] = <(
        Modal,
        Placement,
        Duhamel,
        Frf,
        ModalId,
        Correlation,
        Damping,
        ClosedLoop,
        ChainSafe,
        Dynamic,
        Validate,
        Uncertainty,
    ) as Inputs>::NAMES;
    const PRINTS_RUN: bool = true;

    fn run(ctx: &Context, p: Params, inputs: <Self::Inputs as Inputs>::Values) -> Result<Produced> {
        let (model, modes, placement, simulations, hammer_frfs, identified, correlation) = (
            inputs.0, inputs.1, inputs.2, inputs.3, inputs.4, inputs.5, inputs.6,
        );
        let (fit, gains, loops, safe, dynamic, validations, uncertainty, export) = (
            inputs.7, inputs.8, inputs.9, inputs.10, inputs.11, inputs.12, inputs.13, inputs.14,
        );
        let r = ctx.check(report::build(&report::ReportInput {
            config_hash: &ctx.config_hash,
            model: &model,
            modes: &modes,
            placement: &placement,
            simulations: &simulations,
            figures: &ctx.figures()?,
            fit: fit.as_ref(),
            damping: &p.model.damping,
            model_gain: p.model.gain.unwrap_or(1.0),
            gains: &gains,
            loops: &loops,
            safe: &safe,
            validations: &validations,
            uncertainty: uncertainty.as_ref(),
            export: &export,
            dynamic: dynamic.as_ref(),
            hammer_frfs: &hammer_frfs,
            identified: identified.as_ref(),
            correlation: correlation.as_ref(),
            provenance: ctx.provenance().to_vec(),
        }))?;
        let count = r.figures.len();
        Ok(ctx.produce(&count).files(r.files()))
    }
}
