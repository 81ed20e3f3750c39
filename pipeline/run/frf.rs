//! FRFs and coherence from impact-hammer records.

use super::prelude::*;

pub(crate) struct Frf;

params! {
    struct Params {
        points: Vec<hammer::HammerPoint> = "hammer_point",
        cfg: impact_test::FrfConfig = "frf",
        impact: ImpactConfig = "duhamel.impact",
        length_m: f64 = "beam.length_m",
    }
}

/// Every `[[hammer_point]]`'s FRFs, from all of its hits.
impl StageDef for Frf {
    const VERSION: u32 = 5;
    const ABOUT: &'static str =
        "FRFs (H1, H2 or Hv) and coherence from impact-hammer records, every hit screened";
    type Value = Vec<PointFrfs>;
    type Params = Params;
    type Inputs = ();

    fn raw_inputs(config: &Config) -> Vec<RawInput> {
        config.hammer_point_files()
    }

    fn run(ctx: &Context, p: Params, (): ()) -> Result<Produced> {
        ctx.check(hammer::validate_points(&p.points, p.length_m))?;
        let mut recorded = Vec::with_capacity(p.points.len());
        for point in &p.points {
            let mut hits = Vec::new();
            for file in &point.files {
                let entry = point.hit(file);
                hits.extend(ctx.check(hammer::read_hits(&entry, ctx.raw(file)))?);
            }
            recorded.push((point.name.clone(), hits));
        }
        let (estimates, auto_tau) =
            ctx.check(impact_test::estimate_points(&recorded, &p.cfg, &p.impact))?;
        let summary: Vec<_> = estimates.iter().map(PointFrfs::summary).collect();
        let tables: Vec<_> = estimates.iter().map(impact_test::output::table).collect();
        let mut produced = ctx
            .produce(&estimates)
            .json("summary", &summary)
            .tables(&tables)?;
        if let Some(tau) = auto_tau {
            produced = produced.warnings(vec![impact_test::output::auto_window_warning(tau)]);
        }
        let mut figures = Vec::new();
        for e in &estimates {
            let functions = impact_test::output::uff_functions(e);
            let uff = ctx.check(stages::formats::uff::write(&functions))?;
            produced = produced.file(&format!("{}.uff", names::frf(&e.point)), uff);
            produced = produced.warnings(e.warnings());
            figures.push((names::frf(&e.point), impact_test::output::charts(e)));
        }
        Ok(produced.figures(ctx.figures_of(figures)?))
    }
}
