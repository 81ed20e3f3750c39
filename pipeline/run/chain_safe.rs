//! Every static design rescaled for the real sensor chain.

use super::closed_loop::Params;
use super::prelude::*;
use super::{ClosedLoop, Gains};

pub(crate) struct ChainSafe;

/// The rescaling of the designs `closed_loop` checked: the same config
/// slices (`closed_loop`'s [`Params`]), so that the margins it keeps and
/// the chain it searches through are those the checks used.
impl StageDef for ChainSafe {
    const VERSION: u32 = 1;
    const ABOUT: &'static str = "every static design rescaled to keep the required margins \
        through the sensor chain at the least true norm there, and its trade-off curve";
    type Value = chain_safe::ChainSafeDesigns;
    type Params = Params;
    type Inputs = (Gains, ClosedLoop);

    fn run(
        ctx: &Context,
        p: Params,
        (gains, loops): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let safe = ctx.check(chain_safe::chain_safe_designs(
            &gains, &loops, &p.chain, &p.cfg,
        ))?;
        let figures = ctx.figures_of(safe.trade_off_charts())?;
        let produced = ctx.produce(&safe).warnings(safe.warnings(&loops));
        Ok(produced.figures(figures).json("summary", &safe))
    }
}
