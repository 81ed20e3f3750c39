//! The damped design loop in modal coordinates (paper §8).

use super::prelude::*;
use super::{Bonded, Damping, Fem, Modal};

pub(crate) struct Model;

params! {
    struct Params {
        cfg: design::ModelConfig = "model",
        chain: SensorChain = "sensor_chain",
        piezo: piezo::PiezoConfig = "piezo",
    }
}

impl StageDef for Model {
    const VERSION: u32 = 5;
    const ABOUT: &'static str = "the damped loop, fitted or on assumed damping, in modal \
        coordinates, exported as .npy and .mat (paper §8)";
    type Value = design::DesignLoop;
    type Params = Params;
    type Inputs = (Fem, Modal, Bonded, Damping);

    fn run(
        ctx: &Context,
        p: Params,
        (model, modes, bonded, fit): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        // The fit's loop when the design takes its damping; otherwise the
        // same loop built afresh, so a design needs no measurement at all.
        let undamped = match (&p.cfg.damping, &fit) {
            (ModalDamping::Fitted, Some(fit)) => fit.plant.clone(),
            _ => {
                let beam = piezo::Beam::new(&model, &modes, &p.piezo, bonded.as_ref());
                ctx.check(ModalLoop::collocated(&beam))?
            }
        };
        let params = fit.as_ref().map(|f| &f.params);
        let designed = ctx.check(design::design_loop(&undamped, &p.cfg, params, &p.chain))?;
        let l = &designed.plant;
        // M = I, K and D diagonal: their diagonals are the whole content, and
        // dense n×n copies would be 216 MB at 3000 elements with every mode.
        let (k, d) = l.diagonals();
        let about = "the damped beam loop in modal coordinates and loop units (beam-hinf pipeline)";
        let matrices = [("K_diag", &k), ("D_diag", &d), ("B0", &l.input)];
        let mat = ctx.check(export::mat(about, &matrices))?;
        let npy = matrices.map(|(name, m)| (format!("{name}.npy"), export::npy(m)));
        let summary = ctx.check(LoopExport::of(l, designed.scale))?;
        let produced = ctx.produce(&designed).files(npy);
        Ok(produced.file("model.mat", mat).json("summary", &summary))
    }
}
