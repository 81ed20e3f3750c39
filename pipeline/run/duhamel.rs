//! The `duhamel` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::hammer::hammer_records;
use super::prelude::*;

pub(crate) fn run_duhamel(ctx: &Context) -> Result<Produced> {
    let (model, modes, records) = (ctx.get(FEM)?, ctx.get(MODAL)?, hammer_records(ctx)?);
    let cfg: duhamel::DuhamelConfig = ctx.param("duhamel")?;
    let (fit, bonded, piezo) = (ctx.get(DAMPING)?, ctx.get(BONDED)?, ctx.param("piezo")?);
    // The fit's frequencies belong to the modes it was fitted on, so the
    // simulation takes the same ones (with or without the bonded pairs).
    let beam = piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref());
    let params = fit.as_ref().map(|f| &f.params as &dyn FittedModes);
    let sims = duhamel::simulate_records(&beam, &cfg, params, &records);
    let sims = ctx.check(sims)?;
    // The value is the summaries: the histories are in the tables and the
    // figures, which the report embeds as they are (`reads_files`).
    let summary: Vec<_> = sims.iter().map(|s| s.published_summary(&cfg)).collect();
    let mut produced = ctx.produce(&summary).json("simulations", &summary);
    let mut figures = Vec::new();
    for s in &sims {
        let out = ctx.check(s.outputs(&cfg))?;
        produced = produced.tables(&out.tables)?.parquets(&out.parquet)?;
        if let Some(recording) = &out.recording {
            produced = produced.recording(recording)?;
        }
        figures.extend(out.figures);
    }
    Ok(produced.figures(ctx.figures_of(figures)?))
}
