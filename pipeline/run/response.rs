//! The `response` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_response(ctx: &Context) -> Result<Produced> {
    let entries: Vec<response::ResponseConfig> = ctx.param("response")?;
    let raw = |f: &str| ctx.raw(f).to_vec();
    let read = |r: &response::ResponseConfig| ctx.check(response::read(r, &raw));
    let responses = entries.iter().map(read).collect::<Result<Vec<_>>>()?;
    let summary: Vec<_> = responses.iter().map(|r| r.summary()).collect();
    let table = |(s, r): (&response::ResponseSummary, _)| response::response_table(&s.table, r);
    let tables: Vec<_> = summary.iter().zip(&responses).map(table).collect();
    let produced = ctx.produce(&responses).json("responses", &summary);
    produced.tables(&tables)
}
