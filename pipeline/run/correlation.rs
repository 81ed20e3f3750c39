//! The identified modes against the model's.

use super::prelude::*;
use super::{Bonded, Damping, Fem, Modal, ModalId};

pub(crate) struct Correlation;

params! {
    struct Params {
        piezo: piezo::PiezoConfig = "piezo",
    }
}

/// The identified modes against the model's: pairs, MAC and the fit's
/// frequencies and ratios beside them.
impl StageDef for Correlation {
    const VERSION: u32 = 4;
    const ABOUT: &'static str = "identified modes against the model's: pairs by frequency and \
        MAC over the points, with the fit's frequencies and ratios";
    type Value = Option<correlation::Correlation>;
    type Params = Params;
    type Inputs = (ModalId, Fem, Modal, Bonded, Damping);

    fn run(
        ctx: &Context,
        p: Params,
        (id, model, modes, bonded, fit): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let Some(id) = id else {
            let none = serde_json::json!({ "points": [], "pairs": [] });
            return Ok(ctx
                .produce(&None::<correlation::Correlation>)
                .json("summary", &none));
        };
        let beam = piezo::Beam::new(&model, &modes, &p.piezo, bonded.as_ref());
        let c = ctx.check(correlation::correlate(&id, &beam, fit.as_ref().map(|f| &f.params)))?;
        let mut produced = ctx.produce(&Some(&c)).json("summary", &c);
        produced = produced.warnings(c.warnings());
        produced = produced.tables(&[c.pairs_table(), c.mac_table()])?;
        if let Some(chart) = c.mac_chart()
            && ctx.forms() != stages::output::figure::Forms::Nothing
        {
            let figure = ctx.check(stages::output::figure::render_matrix(
                names::MAC,
                &chart,
                ctx.forms(),
            ))?;
            produced = produced.figure(figure);
        }
        Ok(produced)
    }
}
