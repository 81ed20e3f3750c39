//! The `damping` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_damping(ctx: &Context) -> Result<Produced> {
    let (model, modes, responses) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(RESPONSE)?);
    let (piezo, chain) = (ctx.param("piezo")?, ctx.param("sensor_chain")?);
    let (cfg, bonded) = (ctx.param("damping")?, ctx.get(BONDED)?);
    let hammer: Vec<_> = ctx.get(FRF)?.into_iter().flat_map(|p| p.frfs).collect();
    let rig = study::Rig {
        chain: &chain,
        cfg: &cfg,
    };
    let beam = piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref());
    let Some(fit) = ctx.check(study::fit(&beam, &rig, &responses, &hammer))? else {
        let none = serde_json::json!({ "fitted": false });
        return Ok(ctx.produce(&None::<DampingFit>).json("summary", &none));
    };
    let figures = ctx.figures_of(fit.figures())?;
    let produced = ctx.produce(&Some(&fit)).json("summary", &fit.summary());
    let produced = produced.warnings(fit.warnings());
    let produced = produced.tables(&damping::fit_tables(&fit, names::fit))?;
    Ok(produced.figures(figures))
}
