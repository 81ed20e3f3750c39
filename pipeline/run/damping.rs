//! The Rayleigh damping fit (paper §7).

use super::prelude::*;
use super::{Bonded, Fem, Frf, Modal, Response};

pub(crate) struct Damping;

params! {
    struct Params {
        cfg: damping::DampingConfig = "damping",
        piezo: piezo::PiezoConfig = "piezo",
        chain: SensorChain = "sensor_chain",
    }
}

impl StageDef for Damping {
    const VERSION: u32 = 13;
    const ABOUT: &'static str =
        "Rayleigh damping fitted to the measured open loop and hammer FRFs, Figure 7-1 (paper §7)";
    type Value = Option<DampingFit>;
    type Params = Params;
    type Inputs = (Fem, Modal, Bonded, Response, Frf);

    fn run(
        ctx: &Context,
        p: Params,
        (model, modes, bonded, responses, points): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let hammer: Vec<_> = points.into_iter().flat_map(|p| p.frfs).collect();
        let rig = study::Rig {
            chain: &p.chain,
            cfg: &p.cfg,
        };
        let beam = piezo::Beam::new(&model, &modes, &p.piezo, bonded.as_ref());
        let Some(fit) = ctx.check(study::fit(&beam, &rig, &responses, &hammer))? else {
            let none = serde_json::json!({ "fitted": false });
            return Ok(ctx.produce(&None::<DampingFit>).json("summary", &none));
        };
        let figures = ctx.figures_of(fit.figures())?;
        let produced = ctx.produce(&Some(&fit)).json("summary", &fit.summary());
        let produced = produced.warnings(fit.warnings());
        let produced = produced.tables(&damping::fit_tables(&fit, names::fit))?;
        Ok(produced.figures(figures))
    }
}
