//! Every design on loops sampled from the fit's uncertainties.

use super::prelude::*;
use super::{ChainSafe, Damping, DynamicUncertainty, Gains};

pub(crate) struct Uncertainty;

params! {
    /// Also `dynamic_uncertainty`'s: the two halves of one Monte Carlo
    /// read the same slices.
    struct Params {
        cfg: UncertaintyConfig = "uncertainty",
        model: design::ModelConfig = "model",
        chain: SensorChain = "sensor_chain",
    }
}

/// Every design applied to loops sampled from the fit's uncertainties:
/// the static gains and their chain-safe rescalings (one per distinct
/// gain) sampled here, the dynamic controllers by `dynamic_uncertainty`
/// on the same draws, published together. Nothing to sample without a
/// fit the design uses, or with `uncertainty.samples = 0`.
impl StageDef for Uncertainty {
    const VERSION: u32 = 7;
    const ABOUT: &'static str = "every design on loops sampled from the fit's uncertainties: \
        P(stable) and the norm's spread through the chain";
    type Value = Option<uncertainty::Uncertainty>;
    type Params = Params;
    type Inputs = (Damping, Gains, ChainSafe, DynamicUncertainty);

    fn run(
        ctx: &Context,
        p: Params,
        (fit, gains, safe, controllers): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let none = serde_json::json!({ "sampled": false });
        let nothing = || ctx.produce(&None::<uncertainty::Uncertainty>).json("summary", &none);
        let Some(fit) = sampled_fit(&p, fit.as_ref()) else {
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
        let chain_safe = safe.chain_safe_gains(&gains);
        let candidates = designs::applicable_gains(&gains, &chain_safe);
        let fitted = (&fit.params, &fit.estimate);
        let u = uncertainty::propagate(&fit.plant, fitted, &p.chain, &candidates, &p.cfg);
        let u = match controllers {
            Some(more) => ctx.check(u.and_then(|u| u.followed_by(more)))?,
            None => ctx.check(u)?,
        };
        let figures = ctx.figures_of(vec![(names::UNCERTAINTY.to_owned(), vec![u.chart()])])?;
        let produced = ctx.produce(&Some(&u)).warnings(u.warnings());
        let produced = produced.table(&u.table())?.json("summary", &u);
        Ok(produced.figures(figures))
    }
}

/// The fit the Monte Carlo draws from: the one the design uses, when
/// `uncertainty.samples` asks for any (whether it converged is the
/// caller's to check).
pub(super) fn sampled_fit<'f>(p: &Params, fit: Option<&'f DampingFit>) -> Option<&'f DampingFit> {
    let fitted = p.model.damping == ModalDamping::Fitted && p.cfg.samples > 0;
    fit.filter(|_| fitted)
}
