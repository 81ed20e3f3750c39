//! The modes of the modal test's FRFs (hammer or analyzer), without a beam model.

use super::Frf;
use super::prelude::*;

pub(crate) struct ModalId;

params! {
    struct Params {
        cfg: IdentificationConfig = "modal_id",
    }
}

impl StageDef for ModalId {
    const VERSION: u32 = 6;
    const ABOUT: &'static str =
        "modes of the modal test's FRFs without a beam model: pLSCF stabilisation diagram, LSFD";
    type Value = Option<IdentificationSummary>;
    type Params = Params;
    type Inputs = (Frf,);

    fn run(ctx: &Context, Params { cfg }: Params, (points,): (Vec<PointFrfs>,)) -> Result<Produced> {
        if points.is_empty() {
            let none = serde_json::json!({ "points": [], "modes": [] });
            return Ok(ctx
                .produce(&None::<IdentificationSummary>)
                .json("summary", &none));
        }
        let (found, frfs) = ctx.check(ident::measured::identify_points(&points, &cfg))?;
        let summary = ctx.check(found.summary(&points))?;
        let tables = [found.modes_table(&points), found.diagram_table()];
        let figures = vec![
            (names::STABILISATION.to_owned(), found.stabilisation_charts(&frfs)),
            (names::SYNTHESIS.to_owned(), found.synthesis_charts(&frfs, &points)),
        ];
        let produced = ctx.produce(&Some(&summary)).json("summary", &summary);
        let produced = produced.warnings(summary.warnings());
        Ok(produced.tables(&tables)?.figures(ctx.figures_of(figures)?))
    }
}
