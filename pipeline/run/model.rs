//! The `model` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_model(ctx: &Context) -> Result<Produced> {
    let (fit, chain) = (ctx.get(DAMPING)?, ctx.param("sensor_chain")?);
    let cfg: design::ModelConfig = ctx.param("model")?;
    // The fit's loop when the design takes its damping; otherwise the same
    // loop built afresh, so a design needs no measurement at all.
    let undamped = match (&cfg.damping, &fit) {
        (ModalDamping::Fitted, Some(fit)) => fit.plant.clone(),
        _ => {
            let (model, modes, bonded) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(BONDED)?);
            let piezo = ctx.param("piezo")?;
            ctx.check(ModalLoop::collocated(&piezo::Beam::new(
                &model,
                &modes,
                &piezo,
                bonded.as_ref(),
            )))?
        }
    };
    let params = fit.as_ref().map(|f| &f.params);
    let (l, scale) = ctx.check(design::design_loop(&undamped, &cfg, params, &chain))?;
    // M = I, K and D diagonal: their diagonals are the whole content, and
    // dense n×n copies would be 216 MB at 3000 elements with every mode.
    let (k, d) = l.diagonals();
    let about = "the damped beam loop in modal coordinates and loop units (beam-hinf pipeline)";
    let matrices = [("K_diag", &k), ("D_diag", &d), ("B0", &l.input)];
    let mat = ctx.check(export::mat(about, &matrices))?;
    let npy = matrices.map(|(name, m)| (format!("{name}.npy"), export::npy(m)));
    let summary = ctx.check(LoopExport::of(&l, scale))?;
    let produced = ctx.produce(&(&l, scale)).files(npy);
    Ok(produced.file("model.mat", mat).json("summary", &summary))
}
