//! The `bonded` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// The bonded beam's modes when the loops are built on them
/// (`damping.patches_in_model`), once for every stage that does.
pub(crate) fn run_bonded(ctx: &Context) -> Result<Produced> {
    let (model, piezo) = (ctx.get(FEM)?, ctx.param("piezo")?);
    let (patches, kept) = (
        ctx.param("damping.patches_in_model")?,
        ctx.param("modal.modes")?,
    );
    let count = modal::kept(kept, &model);
    let bonded = ctx.check(piezo::BondedModes::when(patches, &model, count, &piezo))?;
    let summary = piezo::BondedSummary::of(bonded.as_ref());
    Ok(ctx.produce(&bonded).json("summary", &summary))
}
