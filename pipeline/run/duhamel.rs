//! The hammer tests simulated by Duhamel superposition (paper §5-6).

use super::hammer::hammer_records;
use super::prelude::*;
use super::{Bonded, Damping, Fem, Hammer, Modal};

pub(crate) struct Duhamel;

params! {
    struct Params {
        cfg: duhamel::DuhamelConfig = "duhamel",
        hammer: Vec<hammer::HammerConfig> = "hammer",
        length_m: f64 = "beam.length_m",
        piezo: piezo::PiezoConfig = "piezo",
    }
}

impl StageDef for Duhamel {
    const VERSION: u32 = 7;
    const ABOUT: &'static str =
        "hammer tests simulated by exact Duhamel superposition, Figures 5-2 and 5-3 (paper §5-6)";
    type Value = Vec<duhamel::SimulationSummary>;
    type Params = Params;
    /// `hammer` for its checks of the records, which this stage reads raw.
    type Inputs = (Fem, Modal, Bonded, Hammer, Damping);

    fn raw_inputs(config: &Config) -> Vec<RawInput> {
        config.hammer_files()
    }

    fn run(
        ctx: &Context,
        p: Params,
        (model, modes, bonded, _, fit): <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced> {
        let (cfg, records) = (&p.cfg, hammer_records(ctx, &p.hammer, p.length_m)?);
        // The fit's frequencies belong to the modes it was fitted on, so the
        // simulation takes the same ones (with or without the bonded pairs).
        let beam = piezo::Beam::new(&model, &modes, &p.piezo, bonded.as_ref());
        let params = fit.as_ref().map(|f| &f.params as &dyn FittedModes);
        let sims = ctx.check(duhamel::simulate_records(&beam, cfg, params, &records))?;
        // The value is the summaries: the histories are in the tables and the
        // figures, which the report embeds as they are (`reads_files`).
        let summary: Vec<_> = sims.iter().map(|s| s.published_summary(cfg)).collect();
        let mut produced = ctx.produce(&summary).json("simulations", &summary);
        let mut figures = Vec::new();
        for s in &sims {
            let out = ctx.check(s.outputs(cfg))?;
            produced = produced.tables(&out.tables)?.parquets(&out.parquet)?;
            if let Some(recording) = &out.recording {
                produced = produced.recording(recording)?;
            }
            figures.extend(out.figures);
        }
        Ok(produced.figures(ctx.figures_of(figures)?))
    }
}
