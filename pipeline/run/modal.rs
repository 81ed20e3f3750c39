//! The `modal` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_modal(ctx: &Context) -> Result<Produced> {
    let (model, cfg) = (ctx.get(FEM)?, ctx.param::<modal::ModalConfig>("modal")?);
    let modes = ctx.check(modal::run(&model, &cfg))?;
    let shapes = modal::mode_shape_table(&model, &modes, cfg.figure_modes);
    let chart = modal::mode_shape_chart(&modes, &shapes);
    let fig = ctx.figure(names::MODE_SHAPES, &[chart])?;
    let tables = [modal::frequency_table(&model, &modes), shapes];
    let produced = ctx.produce(&modes).json("summary", &modes.summary());
    Ok(produced.tables(&tables)?.figure(fig))
}
