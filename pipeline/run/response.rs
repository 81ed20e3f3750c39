//! The analyzer's frequency responses (paper §7, §9).

use super::prelude::*;

pub(crate) struct Response;

params! {
    struct Params {
        entries: Vec<response::ResponseConfig> = "response",
    }
}

impl StageDef for Response {
    const VERSION: u32 = 1;
    const ABOUT: &'static str =
        "analyzer frequency responses: HP SDF, HP ASCII, UFF 58/58b, CSV (paper §7, §9)";
    type Value = Vec<response::FrequencyResponse>;
    type Params = Params;
    type Inputs = ();

    fn raw_inputs(config: &Config) -> Vec<RawInput> {
        config.response_files()
    }

    fn run(ctx: &Context, p: Params, (): ()) -> Result<Produced> {
        let raw = |f: &str| ctx.raw(f).to_vec();
        let read = |r: &response::ResponseConfig| ctx.check(response::read(r, &raw));
        let responses = p.entries.iter().map(read).collect::<Result<Vec<_>>>()?;
        let summary: Vec<_> = responses.iter().map(|r| r.summary()).collect();
        let table =
            |(s, r): (&response::ResponseSummary, _)| response::response_table(&s.table, r);
        let tables: Vec<_> = summary.iter().zip(&responses).map(table).collect();
        let produced = ctx.produce(&responses).json("responses", &summary);
        produced.tables(&tables)
    }
}
