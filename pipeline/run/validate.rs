//! The model closed by the applied gain against the measured responses (paper §9).

use super::prelude::*;
use super::{Model, Response};

pub(crate) struct Validate;

params! {
    struct Params {
        chain: SensorChain = "sensor_chain",
        reductions: Vec<f64> = "gains.reductions",
    }
}

impl StageDef for Validate {
    const VERSION: u32 = 4;
    const ABOUT: &'static str = "the model closed by the applied gain against every measured \
        response, Figures 9-7 and 9-8 (paper §9)";
    type Value = validate::Validations;
    type Params = Params;
    type Inputs = (Model, Response);

    fn run(
        ctx: &Context,
        p: Params,
        (l, responses): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let applied = p.reductions.first().copied();
        let v = ctx.check(validate::validate(&l, &p.chain, &responses, applied))?;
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
}
