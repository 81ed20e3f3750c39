//! The `dynamic` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_dynamic(ctx: &Context) -> Result<Produced> {
    let cfg: dynamic::DynamicConfig = ctx.param("dynamic")?;
    if !cfg.enabled {
        let disabled = serde_json::json!({ "enabled": false });
        return Ok(ctx
            .produce(&None::<DynamicStudy>)
            .json("summary", &disabled));
    }
    let ((l, _scale), loops) = (ctx.get(MODEL)?, ctx.param("closed_loop")?);
    let (chain, target): (_, ExportConfig) = (ctx.param("sensor_chain")?, ctx.param("export")?);
    // The design through the chain takes the target's hold and delay too.
    let hold = ctx.check(Hold::new(target.sample_rate_hz, target.delay_samples))?;
    let study = ctx.check(dynamic::study(&l, &cfg, &loops, (&chain, Some(&hold))))?;
    let cmp = &study.comparison;
    let about = "the dynamic H-infinity controllers: x' = AK x + BK y, u = CK x, loop units \
                 (beam-hinf pipeline)";
    let mat = ctx.check(export::mat(about, &cmp.matrices()))?;
    let mut figures = vec![(names::DYNAMIC_COMPARISON.to_owned(), vec![cmp.chart()])];
    let trade_offs = cmp.trade_off_charts();
    if !trade_offs.is_empty() {
        figures.push((names::DYNAMIC_TRADE_OFF.to_owned(), trade_offs));
    }
    // The paper's case is handed out too (its controllers, on the target
    // by the export stage): its warnings are the study's.
    let mut warnings = cmp.warnings();
    if let Some(PaperCase::Designed(paper)) = &study.paper {
        let case = format!(
            "the paper's case (γ = {}, ρ = ε = {} of the open loop's norm)",
            dynamic::PAPER_GAMMA,
            dynamic::PAPER_WEIGHT
        );
        warnings.extend(paper.warnings().into_iter().map(|w| format!("{case}: {w}")));
    }
    let produced = ctx.produce(&Some(&study)).warnings(warnings);
    let produced = produced
        .table(&cmp.table())?
        .json("summary", &study.summary());
    Ok(produced
        .file("controller.mat", mat)
        .figures(ctx.figures_of(figures)?))
}
