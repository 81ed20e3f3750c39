//! The `fem` stage's orchestration: what it reads through its
//! [`Context`], the `stages` call and what it publishes.

use super::prelude::*;

pub(crate) fn run_fem(ctx: &Context) -> Result<Produced> {
    let section: fem::BeamSection = ctx.param("beam")?;
    let model = ctx.check(section.model().and_then(|beam| fem::run(&beam)))?;
    Ok(ctx.produce(&model).json("summary", &model.summary()))
}
