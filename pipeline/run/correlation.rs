//! The `correlation` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// The identified modes against the model's: pairs, MAC and the fit's
/// frequencies and ratios beside them.
pub(crate) fn run_correlation(ctx: &Context) -> Result<Produced> {
    let Some(id) = ctx.get(MODAL_ID)? else {
        let none = serde_json::json!({ "points": [], "pairs": [] });
        return Ok(ctx.produce(&None::<Correlation>).json("summary", &none));
    };
    let (model, modes, bonded) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(BONDED)?);
    let Some(fit) = ctx.get(DAMPING)? else {
        return Err(ctx.error(
            "the hammer FRFs were identified, but the damping stage fitted nothing to \
             compare them with: the points need a point sensor (`measures` and `at_m`)"
                .to_owned(),
        ));
    };
    let piezo = ctx.param("piezo")?;
    let beam = piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref());
    let c = ctx.check(correlation::correlate(&id, &beam, &fit.params))?;
    let mut produced = ctx.produce(&Some(&c)).json("summary", &c);
    produced = produced.warnings(c.warnings());
    produced = produced.tables(&[c.pairs_table(), c.mac_table()])?;
    if let Some(chart) = c.mac_chart() {
        let figure = ctx.check(stages::output::figure::render_matrix(names::MAC, &chart))?;
        produced = produced.figure(figure);
    }
    Ok(produced)
}
