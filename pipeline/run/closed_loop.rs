//! The closed-loop responses of every design (paper §8-9).

use super::Gains;
use super::prelude::*;

pub(crate) struct ClosedLoop;

params! {
    struct Params {
        cfg: closed_loop::ClosedLoopConfig = "closed_loop",
        chain: SensorChain = "sensor_chain",
    }
}

impl StageDef for ClosedLoop {
    const VERSION: u32 = 10;
    const ABOUT: &'static str = "closed-loop responses of every design, ideal and through the \
        sensor chain, Figures 8-1..8-3 (paper §8-9)";
    type Value = closed_loop::ClosedLoops;
    type Params = Params;
    type Inputs = (Gains,);

    fn run(ctx: &Context, p: Params, (gains,): (design::Gains,)) -> Result<Produced> {
        let loops = ctx.check(closed_loop::closed_loops(&gains, &p.chain, &p.cfg))?;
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
}
