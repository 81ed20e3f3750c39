//! FRFs and coherence from impact-hammer records.

use super::prelude::*;

pub(crate) struct Frf;

params! {
    struct Params {
        points: Vec<hammer::HammerPoint> = "hammer_point",
        analyzer: Vec<impact_test::analyzer::AnalyzerPoint> = "analyzer_point",
        cfg: impact_test::FrfConfig = "frf",
        impact: ImpactConfig = "duhamel.impact",
        length_m: f64 = "beam.length_m",
    }
}

/// Every `[[hammer_point]]`'s FRFs, from all of its hits, then every
/// `[[analyzer_point]]`'s, read from the analyzer's files.
impl StageDef for Frf {
    const VERSION: u32 = 6;
    const ABOUT: &'static str =
        "FRFs of the modal test: from hammer records (H1, H2 or Hv, every hit screened) or an analyzer";
    type Value = Vec<PointFrfs>;
    type Params = Params;
    type Inputs = ();

    fn raw_inputs(config: &Config) -> Vec<RawInput> {
        let mut files = config.hammer_point_files();
        files.extend(config.analyzer_point_files());
        files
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
        let (mut estimates, auto_tau) = if recorded.is_empty() {
            (Vec::new(), None)
        } else {
            ctx.check(impact_test::estimate_points(&recorded, &p.cfg, &p.impact))?
        };
        let raw = |f: &str| ctx.raw(f).to_vec();
        estimates.extend(ctx.check(impact_test::analyzer::points(&p.analyzer, &raw))?);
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
