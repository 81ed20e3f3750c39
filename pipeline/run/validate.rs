//! The `validate` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_validate(ctx: &Context) -> Result<Produced> {
    let ((l, _scale), responses) = (ctx.get(MODEL)?, ctx.get(RESPONSE)?);
    let chain = ctx.param("sensor_chain")?;
    let reductions: Vec<f64> = ctx.param("gains.reductions")?;
    let v = validate::validate(&l, &chain, &responses, reductions.first().copied());
    let v = ctx.check(v)?;
    let each = v
        .measurements
        .iter()
        .map(|m| (names::validation(&m.file), m));
    let (tables, figures): (Vec<_>, Vec<_>) = each
        .map(|(name, m)| (m.table(&name), (name, vec![m.chart()])))
        .unzip();
    let produced = ctx
        .produce(&v)
        .json("summary", &v.summary())
        .tables(&tables)?;
    Ok(produced.figures(ctx.figures_of(figures)?))
}
