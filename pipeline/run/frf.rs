//! The `frf` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// Every `[[hammer_point]]`'s FRFs, from all of its hits.
pub(crate) fn run_frf(ctx: &Context) -> Result<Produced> {
    let points: Vec<hammer::HammerPoint> = ctx.param("hammer_point")?;
    let (cfg, impact) = (ctx.param("frf")?, ctx.param("duhamel.impact")?);
    let mut recorded = Vec::with_capacity(points.len());
    for p in &points {
        let mut hits = Vec::new();
        for file in &p.files {
            let entry = p.hit(file);
            hits.extend(ctx.check(hammer::read_hits(&entry, ctx.raw(file)))?);
        }
        recorded.push((p.name.clone(), hits));
    }
    let (estimates, auto_tau) =
        ctx.check(impact_test::estimate_points(&recorded, &cfg, &impact))?;
    let summary: Vec<_> = estimates.iter().map(PointFrfs::summary).collect();
    let tables: Vec<_> = estimates.iter().map(impact_test::output::table).collect();
    let mut produced = ctx
        .produce(&estimates)
        .json("summary", &summary)
        .tables(&tables)?;
    if let Some(tau) = auto_tau {
        produced = produced.warnings(vec![impact_test::output::auto_window_warning(tau)]);
    }
    let mut figures = Vec::new();
    for e in &estimates {
        let functions = impact_test::output::uff_functions(e);
        let uff = ctx.check(stages::formats::uff::write(&functions))?;
        produced = produced.file(&format!("{}.uff", names::frf(&e.point)), uff);
        produced = produced.warnings(e.warnings());
        figures.push((names::frf(&e.point), impact_test::output::charts(e)));
    }
    Ok(produced.figures(ctx.figures_of(figures)?))
}
