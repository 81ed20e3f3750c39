//! The `report` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_report(ctx: &Context) -> Result<Produced> {
    let model_cfg: design::ModelConfig = ctx.param("model")?;
    let r = ctx.check(report::build(&report::ReportInput {
        config_hash: &ctx.config_hash,
        model: &ctx.get(FEM)?,
        modes: &ctx.get(MODAL)?,
        placement: &ctx.get(PLACEMENT)?,
        simulations: &ctx.get(DUHAMEL)?,
        figures: &ctx.figures()?,
        fit: ctx.get(DAMPING)?.as_ref(),
        damping: &model_cfg.damping,
        model_gain: model_cfg.gain.unwrap_or(1.0),
        gains: &ctx.get(GAINS)?,
        loops: &ctx.get(CLOSED_LOOP)?,
        validations: &ctx.get(VALIDATE)?,
        uncertainty: ctx.get(UNCERTAINTY)?.as_ref(),
        export: &ctx.get(EXPORT)?,
        dynamic: ctx.get(DYNAMIC)?.as_ref(),
        hammer_frfs: &ctx.get(FRF)?,
        identified: ctx.get(MODAL_ID)?.as_ref(),
        correlation: ctx.get(CORRELATION)?.as_ref(),
        provenance: ctx.provenance().to_vec(),
    }))?;
    let count = r.figures.len();
    Ok(ctx.produce(&count).files(r.files()))
}
