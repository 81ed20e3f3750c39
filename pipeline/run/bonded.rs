//! The modes of the beam with its bonded pairs.

use super::Fem;
use super::prelude::*;

pub(crate) struct Bonded;

params! {
    struct Params {
        piezo: piezo::PiezoConfig = "piezo",
        patches_in_model: bool = "damping.patches_in_model",
        modes: Option<usize> = "modal.modes",
    }
}

/// The bonded beam's modes when the loops are built on them
/// (`damping.patches_in_model`), once for every stage that does.
impl StageDef for Bonded {
    const VERSION: u32 = 1;
    const ABOUT: &'static str = "modes of the beam with its bonded pairs' mass and stiffness, \
        which the fit, the simulations and the loops use (damping.patches_in_model)";
    type Value = Option<piezo::BondedModes>;
    type Params = Params;
    type Inputs = (Fem,);

    fn run(ctx: &Context, p: Params, (model,): (fem::FemModel,)) -> Result<Produced> {
        let count = modal::kept(p.modes, &model);
        let bonded = piezo::BondedModes::when(p.patches_in_model, &model, count, &p.piezo);
        let bonded = ctx.check(bonded)?;
        let summary = piezo::BondedSummary::of(bonded.as_ref());
        Ok(ctx.produce(&bonded).json("summary", &summary))
    }
}
