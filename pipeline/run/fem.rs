//! The beam's finite-element model (paper §2).

use super::prelude::*;

pub(crate) struct Fem;

params! {
    struct Params {
        section: fem::BeamSection = "beam",
    }
}

impl StageDef for Fem {
    const VERSION: u32 = 1;
    const ABOUT: &'static str =
        "cubic B-spline Galerkin model: mass and stiffness matrices (paper §2)";
    type Value = fem::FemModel;
    type Params = Params;
    type Inputs = ();

    fn run(ctx: &Context, p: Params, (): ()) -> Result<Produced> {
        let model = ctx.check(p.section.model().and_then(|beam| fem::run(&beam)))?;
        Ok(ctx.produce(&model).json("summary", &model.summary()))
    }
}
