//! The `uncertainty` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// Every design applied to loops sampled from the fit's uncertainties:
/// the static gains, their chain-safe rescalings (one per distinct gain)
/// and the dynamic controllers. Nothing to sample without a fit the
/// design uses, or with `uncertainty.samples = 0`.
pub(crate) fn run_uncertainty(ctx: &Context) -> Result<Produced> {
    let cfg: UncertaintyConfig = ctx.param("uncertainty")?;
    let model: design::ModelConfig = ctx.param("model")?;
    let fit = ctx.get(DAMPING)?;
    let fit = fit.filter(|_| model.damping == ModalDamping::Fitted && cfg.samples > 0);
    let none = serde_json::json!({ "sampled": false });
    let Some(fit) = fit else {
        return Ok(ctx.produce(&None::<Uncertainty>).json("summary", &none));
    };
    if !fit.converged {
        // Its Jacobian is not taken at an optimum: σ's from it describe
        // nothing the loop could be drawn from.
        return Ok(ctx
            .produce(&None::<Uncertainty>)
            .json("summary", &none)
            .warn(
                "the damping fit did not converge, so its uncertainties describe no optimum: \
                 no loops sampled (see the damping stage's warning)",
            ));
    }
    let (gains, loops, dynamic) = (ctx.get(GAINS)?, ctx.get(CLOSED_LOOP)?, ctx.get(DYNAMIC)?);
    let chain_safe = loops.chain_safe_gains(&gains);
    let comparison = dynamic.as_ref().map(|d| &d.comparison);
    let candidates = uncertainty::applicable(&gains, &chain_safe, comparison);
    let chain = ctx.param("sensor_chain")?;
    let fitted = (&fit.params, &fit.sigma);
    let u = ctx.check(uncertainty::propagate(
        &fit.plant,
        fitted,
        &chain,
        &candidates,
        &cfg,
    ))?;
    let figure = ctx.figure(names::UNCERTAINTY, &[u.chart()])?;
    let produced = ctx.produce(&Some(&u)).warnings(u.warnings());
    let produced = produced.table(&u.table())?.json("summary", &u);
    Ok(produced.figure(figure))
}
