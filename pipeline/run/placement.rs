//! The pair's placement: the controllability Gramian along the beam (paper §4.2).

use super::prelude::*;
use super::{Damping, Fem, Modal};

pub(crate) struct Placement;

params! {
    struct Params {
        cfg: placement::PlacementConfig = "placement",
        piezo: piezo::PiezoConfig = "piezo",
        model: design::ModelConfig = "model",
    }
}

impl StageDef for Placement {
    const VERSION: u32 = 4;
    const ABOUT: &'static str =
        "controllability Gramian trace against the pair's centre, Figure 4-1 (paper §4.2)";
    type Value = placement::Placement;
    type Params = Params;
    type Inputs = (Fem, Modal, Damping);

    fn run(
        ctx: &Context,
        p: Params,
        (model, modes, fit): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        // The design's damping on the bare beam: the fit's Rayleigh
        // coefficients (not its updated frequencies), or the assumed one.
        let damping = match (p.model.damping, fit) {
            (ModalDamping::Fitted, Some(fit)) => ModalDamping::Rayleigh(fit.params.rayleigh()),
            (assumed, _) => assumed,
        };
        let sweep = placement::sweep(&model, &modes, &p.piezo, &damping, &p.cfg);
        let sweep = ctx.check(sweep)?;
        let figures = vec![
            (names::GRAMIAN_TRACE.to_owned(), vec![sweep.chart()]),
            (names::PLACEMENT_MEASURES.to_owned(), vec![sweep.measures_chart()]),
        ];
        let produced = ctx.produce(&sweep).table(&sweep.table())?;
        Ok(produced
            .json("placement", &sweep.summary())
            .figures(ctx.figures_of(figures)?))
    }
}
