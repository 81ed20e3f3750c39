//! The observer-based H∞ controller against the static gain (paper §8.3).

use super::Model;
use super::prelude::*;

pub(crate) struct Dynamic;

params! {
    struct Params {
        cfg: dynamic::DynamicConfig = "dynamic",
        loops: closed_loop::ClosedLoopConfig = "closed_loop",
        chain: SensorChain = "sensor_chain",
        /// The target's hold and delay, which the design through the chain takes.
        target: ExportConfig = "export",
    }
}

impl StageDef for Dynamic {
    const VERSION: u32 = 13;
    const ABOUT: &'static str = "the observer-based H∞ controller (DGKF) against the static \
        gain, Figure 8-4 (paper §8.3)";
    type Value = Option<DynamicStudy>;
    type Params = Params;
    type Inputs = (Model,);

    fn run(ctx: &Context, p: Params, (l,): (design::DesignLoop,)) -> Result<Produced> {
        if !p.cfg.enabled {
            let disabled = serde_json::json!({ "enabled": false });
            return Ok(ctx
                .produce(&None::<DynamicStudy>)
                .json("summary", &disabled));
        }
        let hold = ctx.check(Hold::new(p.target.sample_rate_hz, p.target.delay_samples))?;
        let chain = (&p.chain, Some(&hold));
        let study = ctx.check(dynamic::study(&l.plant, &p.cfg, &p.loops, chain))?;
        let cmp = &study.comparison;
        let about = "the dynamic H-infinity controllers: x' = AK x + BK y, u = CK x, loop \
                     units (beam-hinf pipeline)";
        let mat = ctx.check(export::mat(about, &cmp.matrices()))?;
        let mut figures = vec![(names::DYNAMIC_COMPARISON.to_owned(), vec![cmp.chart()])];
        let trade_offs = cmp.trade_off_charts();
        if !trade_offs.is_empty() {
            figures.push((names::DYNAMIC_TRADE_OFF.to_owned(), trade_offs));
        }
        let produced = ctx.produce(&Some(&study)).warnings(warnings(&study));
        let produced = produced
            .table(&cmp.table())?
            .json("summary", &study.summary());
        Ok(produced
            .file("controller.mat", mat)
            .figures(ctx.figures_of(figures)?))
    }
}

/// The comparison's warnings and the paper's case's (its controllers go
/// to the target too, by the export stage).
fn warnings(study: &DynamicStudy) -> Vec<String> {
    let mut warnings = study.comparison.warnings();
    if let Some(PaperCase::Designed(paper)) = &study.paper {
        let case = format!(
            "the paper's case (γ = {}, ρ = ε = {} of the open loop's norm)",
            dynamic::PAPER_GAMMA,
            dynamic::PAPER_WEIGHT
        );
        warnings.extend(paper.warnings().into_iter().map(|w| format!("{case}: {w}")));
    }
    warnings
}
