//! The closed-loop responses of every design (paper §8-9).

use super::Gains;
use super::prelude::*;

pub(crate) struct ClosedLoop;

params! {
    /// Also `chain_safe`'s: it rescales the designs this stage checks.
    struct Params {
        cfg: closed_loop::ClosedLoopConfig = "closed_loop",
        chain: SensorChain = "sensor_chain",
    }
}

impl StageDef for ClosedLoop {
    const VERSION: u32 = 11;
    const ABOUT: &'static str = "closed-loop responses of every design, ideal and through the \
        sensor chain, Figures 8-1..8-3 (paper §8-9)";
    type Value = closed_loop::ClosedLoops;
    type Params = Params;
    type Inputs = (Gains,);

    fn run(ctx: &Context, p: Params, (gains,): (design::Gains,)) -> Result<Produced> {
        // A sweep point publishes no curve: it computes none.
        let responses = match ctx.forms() {
            stages::output::figure::Forms::Nothing => closed_loop::Responses::ChecksOnly,
            _ => closed_loop::Responses::Computed,
        };
        let loops = ctx.check(closed_loop::closed_loops(
            &gains, &p.chain, &p.cfg, responses,
        ))?;
        let mut figures = Vec::new();
        if responses == closed_loop::Responses::Computed {
            figures.push((names::CLOSED_LOOPS.to_owned(), vec![loops.overview()]));
            let each = loops.designs.iter().enumerate();
            figures.extend(each.map(|(i, d)| (names::closed_loop(d.gamma), vec![loops.chart(i)])));
        }
        let produced = ctx.produce(&loops).warnings(loops.warnings());
        let produced = produced
            .table(&loops.table())?
            .figures(ctx.figures_of(figures)?);
        Ok(produced.json("summary", &loops.checks()))
    }
}
