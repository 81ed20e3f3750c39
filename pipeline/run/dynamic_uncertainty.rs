//! The dynamic controllers on loops sampled from the fit's uncertainties.

use super::prelude::*;
use super::uncertainty::{Params, sampled_fit};
use super::{Damping, Dynamic};

pub(crate) struct DynamicUncertainty;

/// The Monte Carlo of the dynamic controllers, a stage apart from the
/// static gains' (`uncertainty`, which publishes both in one table): the
/// controllers depend on the design model, not on `gains`, so a sweep of
/// `gains.gammas` samples them once instead of once a point (they were
/// half the Monte Carlo's time). The same draws as `uncertainty`'s: the
/// `i`-th loop of both comes from the seed's `i`-th stream, and both read
/// the same config slices (`uncertainty`'s [`Params`]).
impl StageDef for DynamicUncertainty {
    const VERSION: u32 = 1;
    const ABOUT: &'static str = "the dynamic controllers on loops sampled from the fit's \
        uncertainties (the `uncertainty` stage publishes them beside the static gains)";
    type Value = Option<uncertainty::Uncertainty>;
    type Params = Params;
    type Inputs = (Damping, Dynamic);

    fn run(
        ctx: &Context,
        p: Params,
        (fit, dynamic): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let candidates = designs::applicable_controllers(dynamic.as_ref().map(|d| &d.comparison));
        // A fit that did not converge is sampled by neither stage
        // (`uncertainty` says why).
        let fit = sampled_fit(&p, fit.as_ref()).filter(|f| f.converged);
        let (Some(fit), false) = (fit, candidates.is_empty()) else {
            return Ok(ctx.produce(&None::<uncertainty::Uncertainty>));
        };
        let fitted = (&fit.params, &fit.estimate);
        let u = uncertainty::propagate(&fit.plant, fitted, &p.chain, &candidates, &p.cfg);
        Ok(ctx.produce(&Some(ctx.check(u)?)))
    }
}
