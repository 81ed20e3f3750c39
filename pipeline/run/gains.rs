//! The H∞ bound and the static gains (paper §8).

use super::Model;
use super::prelude::*;

pub(crate) struct Gains;

params! {
    struct Params {
        cfg: design::GainsConfig = "gains",
    }
}

impl StageDef for Gains {
    const VERSION: u32 = 2;
    const ABOUT: &'static str =
        "the H∞ bound, static gains for each γ and the certified true norms (paper §8)";
    type Value = design::Gains;
    type Params = Params;
    type Inputs = (Model,);

    fn run(ctx: &Context, p: Params, (l,): (design::DesignLoop,)) -> Result<Produced> {
        let gains = ctx.check(design::design(l.plant, l.scale, &p.cfg))?;
        let produced = ctx.produce(&gains).table(&gains.table())?;
        Ok(produced
            .json("gains", &gains.detail())
            .json("summary", &gains.rows()))
    }
}
