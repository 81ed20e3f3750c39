//! The `hammer` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

/// The records of the inventory, read from the lab's files and validated.
pub(super) fn hammer_records(ctx: &Context) -> Result<Vec<hammer::HammerRecord>> {
    let entries: Vec<hammer::HammerConfig> = ctx.param("hammer")?;
    ctx.check(hammer::validate(&entries, ctx.param("beam.length_m")?))?;
    let read = |h: &hammer::HammerConfig| ctx.check(hammer::read(h, ctx.raw(&h.file)));
    entries.iter().map(read).collect()
}

/// The value is each record's summary, not its samples: those are raw
/// data already, which `duhamel` reads as this stage does (a million-sample
/// record is not cached or published again).
pub(crate) fn run_hammer(ctx: &Context) -> Result<Produced> {
    let summary: Vec<_> = hammer_records(ctx)?.iter().map(|r| r.summary()).collect();
    Ok(ctx.produce(&summary).json("records", &summary))
}
