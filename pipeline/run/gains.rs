//! The `gains` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_gains(ctx: &Context) -> Result<Produced> {
    let (l, scale) = ctx.get(MODEL)?;
    let gains = ctx.check(design::design(l, scale, &ctx.param("gains")?))?;
    let produced = ctx.produce(&gains).table(&gains.table())?;
    Ok(produced
        .json("gains", &gains.detail())
        .json("summary", &gains.rows()))
}
