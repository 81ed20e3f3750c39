//! The beam's modes (paper §3).

use super::Fem;
use super::prelude::*;

pub(crate) struct Modal;

params! {
    struct Params {
        cfg: modal::ModalConfig = "modal",
    }
}

impl StageDef for Modal {
    const VERSION: u32 = 4;
    const ABOUT: &'static str =
        "natural frequencies and mode shapes, Table I and Figure 2-4 (paper §3)";
    type Value = modal::ModalAnalysis;
    type Params = Params;
    type Inputs = (Fem,);

    fn run(ctx: &Context, Params { cfg }: Params, (model,): (fem::FemModel,)) -> Result<Produced> {
        let modes = ctx.check(modal::run(&model, &cfg))?;
        let shapes = modal::mode_shape_table(&model, &modes, cfg.figure_modes);
        let chart = modal::mode_shape_chart(&modes, &shapes);
        let figures = ctx.figures_of(vec![(names::MODE_SHAPES.to_owned(), vec![chart])])?;
        let tables = [modal::frequency_table(&model, &modes), shapes];
        let produced = ctx.produce(&modes).json("summary", &modes.summary());
        Ok(produced.tables(&tables)?.figures(figures))
    }
}
