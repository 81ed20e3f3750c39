//! Every design a lab may apply, in one list: the static gains that feed
//! back, their chain-safe rescalings and the dynamic controllers. The
//! Monte Carlo (`uncertainty`) and the real-time export (`target`) take
//! the same list, from here.

use crate::control::chain::feedback::{Controller, Feedback};
use crate::control::dynamic::ControllerComparison;
use crate::control::hinf::design::Gains;
use faer::Mat;

/// Every design a lab may apply, named: each static gain that feeds
/// back, the chain-safe rescalings (`ClosedLoops::chain_safe_gains`) and
/// the dynamic controllers ([`applicable_gains`] then
/// [`applicable_controllers`]). The `export` stage takes this list; the
/// Monte Carlo takes its two parts in two stages, in the same order.
pub fn applicable<'a>(
    gains: &'a Gains,
    chain_safe: &'a [(String, Mat<f64>)],
    dynamic: Option<&'a ControllerComparison>,
) -> Vec<Candidate<'a>> {
    let mut all = applicable_gains(gains, chain_safe);
    all.extend(applicable_controllers(dynamic));
    all
}

/// The static gains that feed back, then the chain-safe rescalings.
pub fn applicable_gains<'a>(
    gains: &'a Gains,
    chain_safe: &'a [(String, Mat<f64>)],
) -> Vec<Candidate<'a>> {
    let fed_back = gains.designs.iter().filter(|d| d.feedback_needed);
    let statics = fed_back.map(|d| Candidate::Gain(format!("static, {}", d.label()), &d.gain));
    let safe = chain_safe
        .iter()
        .map(|(n, g)| Candidate::Gain(n.clone(), g));
    statics.chain(safe).collect()
}

/// The dynamic controllers: what depends on the design model alone, not
/// on the static gains asked for (so a sweep of `gains.gammas` samples
/// them once).
pub fn applicable_controllers(dynamic: Option<&ControllerComparison>) -> Vec<Candidate<'_>> {
    let controllers = dynamic.into_iter().flat_map(|c| c.controllers());
    controllers
        .map(|(n, k)| Candidate::Controller(n.to_owned(), k))
        .collect()
}

/// One design a lab may apply: what it is called and its feedback.
pub enum Candidate<'a> {
    Gain(String, &'a Mat<f64>),
    Controller(String, &'a Controller),
}

impl Candidate<'_> {
    pub fn name(&self) -> &str {
        match self {
            Candidate::Gain(n, _) | Candidate::Controller(n, _) => n,
        }
    }

    pub fn feedback(&self) -> Feedback<'_> {
        match self {
            Candidate::Gain(_, g) => Feedback::Gain(g.as_ref()),
            Candidate::Controller(_, k) => Feedback::Controller(k),
        }
    }
}
