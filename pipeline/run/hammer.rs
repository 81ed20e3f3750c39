//! The impact-hammer force records (paper §5.3).

use super::prelude::*;

pub(crate) struct Hammer;

params! {
    struct Params {
        entries: Vec<hammer::HammerConfig> = "hammer",
        length_m: f64 = "beam.length_m",
    }
}

/// The records of the inventory, read from the lab's files and validated.
pub(super) fn hammer_records(
    ctx: &Context,
    entries: &[hammer::HammerConfig],
    length_m: f64,
) -> Result<Vec<hammer::HammerRecord>> {
    ctx.check(hammer::validate(entries, length_m))?;
    let read = |h: &hammer::HammerConfig| ctx.check(hammer::read(h, ctx.raw(&h.file)));
    entries.iter().map(read).collect()
}

/// The value is each record's summary, not its samples: those are raw
/// data already, which `duhamel` reads as this stage does (a million-sample
/// record is not cached or published again).
impl StageDef for Hammer {
    const VERSION: u32 = 2;
    const ABOUT: &'static str = "impact-hammer force records from the lab's CSV files (paper §5.3)";
    type Value = Vec<hammer::RecordSummary>;
    type Params = Params;
    type Inputs = ();

    fn raw_inputs(config: &Config) -> Vec<RawInput> {
        config.hammer_files()
    }

    fn run(ctx: &Context, p: Params, (): ()) -> Result<Produced> {
        let records = hammer_records(ctx, &p.entries, p.length_m)?;
        let summary: Vec<_> = records.iter().map(|r| r.summary()).collect();
        Ok(ctx.produce(&summary).json("records", &summary))
    }
}
