//! The `modal_id` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// The modes of the hammer FRFs, without a beam model.
pub(crate) fn run_modal_id(ctx: &Context) -> Result<Produced> {
    let points = ctx.get(FRF)?;
    let cfg: IdentificationConfig = ctx.param("modal_id")?;
    if points.is_empty() {
        let none = serde_json::json!({ "points": [], "modes": [] });
        return Ok(ctx
            .produce(&None::<IdentificationSummary>)
            .json("summary", &none));
    }
    let (found, frfs) = ctx.check(ident::measured::identify_points(&points, &cfg))?;
    let summary = found.summary(&points, &cfg);
    let tables = [found.modes_table(&points), found.diagram_table()];
    let figures = vec![
        (
            names::STABILISATION.to_owned(),
            found.stabilisation_charts(&frfs),
        ),
        (
            names::SYNTHESIS.to_owned(),
            found.synthesis_charts(&frfs, &points),
        ),
    ];
    let produced = ctx.produce(&Some(&summary)).json("summary", &summary);
    let produced = produced.warnings(summary.warnings());
    Ok(produced.tables(&tables)?.figures(ctx.figures_of(figures)?))
}
