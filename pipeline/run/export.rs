//! The `export` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// Every design for a real-time target (`discrete::export`).
pub(crate) fn run_export(ctx: &Context) -> Result<Produced> {
    let cfg: ExportConfig = ctx.param("export")?;
    let ((l, _), gains, loops) = (ctx.get(MODEL)?, ctx.get(GAINS)?, ctx.get(CLOSED_LOOP)?);
    let (dynamic, chain) = (ctx.get(DYNAMIC)?, ctx.param("sensor_chain")?);
    let loops_cfg: closed_loop::ClosedLoopConfig = ctx.param("closed_loop")?;
    let exported = ctx.check(discrete::export(&discrete::ExportInputs {
        l: &l,
        gains: &gains,
        loops: &loops,
        dynamic: dynamic.as_ref(),
        chain: &chain,
        cfg: &cfg,
        required: loops_cfg.required(),
    }))?;
    let header = exported.header("Every design of the beam-hinf pipeline for a real-time target");
    let produced = ctx.produce(&exported.summary);
    Ok(produced
        .warnings(exported.warnings.clone())
        .file("controllers.h", header.into_bytes())
        .json("controllers", &exported.detail())
        .json("sampled_plant", &exported.plant_detail())
        .json("summary", &exported.summary))
}
