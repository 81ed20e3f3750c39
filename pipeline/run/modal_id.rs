//! The modes of the modal test's FRFs (hammer or analyzer), without a beam model.

use super::Frf;
use super::prelude::*;

pub(crate) struct ModalId;

params! {
    struct Params {
        cfg: IdentificationConfig = "modal_id",
        responses: Vec<response::ResponseConfig> = "response",
    }
}

impl StageDef for ModalId {
    const VERSION: u32 = 7;
    const ABOUT: &'static str =
        "modes of the modal test's FRFs without a beam model: pLSCF stabilisation diagram, LSFD";
    type Value = Option<IdentificationSummary>;
    type Params = Params;
    type Inputs = (Frf,);

    fn run(
        ctx: &Context,
        Params { cfg, responses }: Params,
        (points,): (Vec<PointFrfs>,),
    ) -> Result<Produced> {
        if points.is_empty() {
            let none = serde_json::json!({ "points": [], "modes": [] });
            let produced = ctx.produce(&None::<IdentificationSummary>);
            return Ok(produced
                .warnings(no_modal_test(responses.len()))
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

/// Why nothing was identified, when the study has analyzer measurements
/// that a user may have meant as a modal test's points.
fn no_modal_test(responses: usize) -> Vec<String> {
    if responses == 0 {
        return Vec::new();
    }
    vec![format!(
        "no modal test to identify: no [[hammer_point]] or [[analyzer_point]] entry; the \
         {responses} [[response]] entries are the loop's measurements (damping fit, \
         validation), not a modal test's points: give those as [[analyzer_point]] entries \
         with their excitation_m, response_m and measures (docs/config.md)"
    )]
}
