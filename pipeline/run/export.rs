//! Every design for a real-time target.

use super::prelude::*;
use super::{ChainSafe, Dynamic, Gains, Model};

pub(crate) struct Export;

params! {
    struct Params {
        cfg: ExportConfig = "export",
        chain: SensorChain = "sensor_chain",
        loops: closed_loop::ClosedLoopConfig = "closed_loop",
    }
}

/// Every design for a real-time target (`discrete::export`).
impl StageDef for Export {
    const VERSION: u32 = 6;
    const ABOUT: &'static str = "every design for a real-time target, each checked on the \
        sampled loop it runs in: gains (with the chain-safe one rescaled to keep its margins \
        there), and the dynamic controllers by Tustin's rule as second-order sections, in a C \
        header and JSON";
    type Value = discrete::ExportSummary;
    type Params = Params;
    type Inputs = (Model, Gains, ChainSafe, Dynamic);

    fn run(
        ctx: &Context,
        p: Params,
        (l, gains, safe, dynamic): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let exported = ctx.check(discrete::export(&discrete::ExportInputs {
            l: &l.plant,
            gains: &gains,
            safe: &safe,
            dynamic: dynamic.as_ref(),
            chain: &p.chain,
            cfg: &p.cfg,
            required: p.loops.required(),
        }))?;
        let header =
            exported.header("Every design of the beam-hinf pipeline for a real-time target");
        let produced = ctx.produce(&exported.summary);
        Ok(produced
            .warnings(exported.warnings.clone())
            .file("controllers.h", header.into_bytes())
            .json("controllers", &exported.detail())
            .json("sampled_plant", &exported.plant_detail())
            .json("summary", &exported.summary))
    }
}
