//! The `placement` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_placement(ctx: &Context) -> Result<Produced> {
    let (model, modes, fit) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(DAMPING)?);
    // The design's damping on the bare beam: the fit's Rayleigh
    // coefficients (not its updated frequencies), or the assumed one.
    let damping = match (ctx.param::<design::ModelConfig>("model")?.damping, fit) {
        (ModalDamping::Fitted, Some(fit)) => ModalDamping::Rayleigh(fit.params.rayleigh()),
        (assumed, _) => assumed,
    };
    let (piezo, cfg) = (ctx.param("piezo")?, ctx.param("placement")?);
    let p = ctx.check(placement::sweep(&model, &modes, &piezo, &damping, &cfg))?;
    let figures = vec![
        (names::GRAMIAN_TRACE.to_owned(), vec![p.chart()]),
        (
            names::PLACEMENT_MEASURES.to_owned(),
            vec![p.measures_chart()],
        ),
    ];
    let produced = ctx.produce(&p).table(&p.table())?;
    Ok(produced
        .json("placement", &p.summary())
        .figures(ctx.figures_of(figures)?))
}
