//! The `closed_loop` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_closed_loop(ctx: &Context) -> Result<Produced> {
    let (gains, chain) = (ctx.get(GAINS)?, ctx.param("sensor_chain")?);
    let cfg = ctx.param("closed_loop")?;
    let loops = ctx.check(closed_loop::closed_loops(&gains, &chain, &cfg))?;
    let mut figures = vec![(names::CLOSED_LOOPS.to_owned(), vec![loops.overview()])];
    let each = loops.designs.iter().enumerate();
    figures.extend(each.map(|(i, d)| (names::closed_loop(d.gamma), vec![loops.chart(i)])));
    figures.extend(loops.trade_off_charts());
    let produced = ctx.produce(&loops).warnings(loops.warnings());
    let produced = produced
        .table(&loops.table())?
        .figures(ctx.figures_of(figures)?);
    Ok(produced.json("summary", &loops.checks()))
}
