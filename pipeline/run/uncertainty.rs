//! Every design on loops sampled from the fit's uncertainties.

use super::prelude::*;
use super::{ClosedLoop, Damping, Dynamic, Gains};

pub(crate) struct Uncertainty;

params! {
    struct Params {
        cfg: UncertaintyConfig = "uncertainty",
        model: design::ModelConfig = "model",
        chain: SensorChain = "sensor_chain",
    }
}

/// Every design applied to loops sampled from the fit's uncertainties:
/// the static gains, their chain-safe rescalings (one per distinct gain)
/// and the dynamic controllers. Nothing to sample without a fit the
/// design uses, or with `uncertainty.samples = 0`.
impl StageDef for Uncertainty {
    const VERSION: u32 = 5;
    const ABOUT: &'static str = "every design on loops sampled from the fit's uncertainties: \
        P(stable) and the norm's spread through the chain";
    type Value = Option<uncertainty::Uncertainty>;
    type Params = Params;
    type Inputs = (Damping, Gains, ClosedLoop, Dynamic);

    fn run(
        ctx: &Context,
        p: Params,
        (fit, gains, loops, dynamic): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let none = serde_json::json!({ "sampled": false });
        let nothing = || ctx.produce(&None::<uncertainty::Uncertainty>).json("summary", &none);
        let fitted = p.model.damping == ModalDamping::Fitted && p.cfg.samples > 0;
        let Some(fit) = fit.filter(|_| fitted) else {
            return Ok(nothing());
        };
        if !fit.converged {
            // Its Jacobian is not taken at an optimum: σ's from it describe
            // nothing the loop could be drawn from.
            return Ok(nothing().warn(
                "the damping fit did not converge, so its uncertainties describe no optimum: \
                 no loops sampled (see the damping stage's warning)",
            ));
        }
        let chain_safe = loops.chain_safe_gains(&gains);
        let comparison = dynamic.as_ref().map(|d| &d.comparison);
        let candidates = designs::applicable(&gains, &chain_safe, comparison);
        let fitted = (&fit.params, &fit.estimate);
        let u = uncertainty::propagate(&fit.plant, fitted, &p.chain, &candidates, &p.cfg);
        let u = ctx.check(u)?;
        let figures = ctx.figures_of(vec![(names::UNCERTAINTY.to_owned(), vec![u.chart()])])?;
        let produced = ctx.produce(&Some(&u)).warnings(u.warnings());
        let produced = produced.table(&u.table())?.json("summary", &u);
        Ok(produced.figures(figures))
    }
}
