//! The layout of `results/summary.json`, as a type: each stage's summary
//! type under the stage's name, so that the file's JSON Schema
//! (`pipeline schema`) is derived from the same types the stages
//! serialise, and cannot drift from them.

use schemars::JsonSchema;
use stages::beam::fem::ModelSummary;
use stages::beam::modal::ModalSummary;
use stages::beam::piezo::BondedSummary;
use stages::control::dynamic::summary::StudySummary;
use stages::control::hinf::chain_safe::ChainSafeDesigns;
use stages::control::hinf::design::GainRow;
use stages::control::hinf::summary::{ClosedLoopCheck, LoopExport};
use stages::control::target::discrete::ExportSummary;
use stages::control::uncertainty::Uncertainty;
use stages::control::validate::ValidationSummary;
use stages::fitting::correlation::{Correlation, ModePair};
use stages::fitting::identification::measured::{IdentificationSummary, ModeRow};
use stages::fitting::study::FitSummary;
use stages::hammer::output::PointSummary;

/// The version of `results/summary.json`'s layout (README, "Summary").
/// Raise it when a key is renamed or removed; adding keys keeps it.
/// 2: `closed_loop[].chain_safe` moved to the `chain_safe` stage
/// (`chain_safe.designs[].chain_safe`).
pub const SUMMARY_SCHEMA: u32 = 2;

/// `results/summary.json`: the layout's version, then the summary of each
/// stage that writes one, under the stage's name; a stage that has not
/// run is absent.
#[derive(JsonSchema)]
#[schemars(title = "results/summary.json")]
#[allow(dead_code)] // a layout to derive the schema from, never built
struct SummaryFile {
    /// The layout's version (raised when a key is renamed or removed).
    schema: u32,
    #[serde(default)]
    fem: Option<ModelSummary>,
    #[serde(default)]
    modal: Option<ModalSummary>,
    #[serde(default)]
    bonded: Option<BondedSummary>,
    /// One entry per `[[hammer_point]]`.
    #[serde(default)]
    frf: Option<Vec<PointSummary>>,
    #[serde(default)]
    modal_id: Option<ModalIdEntry>,
    #[serde(default)]
    damping: Option<DampingEntry>,
    #[serde(default)]
    correlation: Option<CorrelationEntry>,
    #[serde(default)]
    model: Option<LoopExport>,
    /// One row per design.
    #[serde(default)]
    gains: Option<Vec<GainRow>>,
    /// One entry per design: its loop through the sensor chain.
    #[serde(default)]
    closed_loop: Option<Vec<ClosedLoopCheck<'static>>>,
    /// Each design's rescaling for the chain.
    #[serde(default)]
    chain_safe: Option<ChainSafeDesigns>,
    #[serde(default)]
    dynamic: Option<DynamicEntry>,
    /// One entry per measurement.
    #[serde(default)]
    validate: Option<Vec<ValidationSummary<'static>>>,
    #[serde(default)]
    uncertainty: Option<UncertaintyEntry>,
    #[serde(default)]
    export: Option<ExportSummary>,
}

/// The `dynamic` stage's summary, or `{"enabled": false}` when the config
/// switches the comparison off.
#[derive(JsonSchema)]
#[serde(untagged)]
#[allow(dead_code)]
enum DynamicEntry {
    Designed(Box<StudySummary<'static>>),
    Disabled { enabled: bool },
}

/// The `damping` stage's summary, or `{"fitted": false}` when the lab's
/// data offer nothing to fit (a design on assumed damping, `model.damping`).
#[derive(JsonSchema)]
#[serde(untagged)]
#[allow(dead_code)]
enum DampingEntry {
    Fitted(Box<FitSummary<'static>>),
    NothingToFit { fitted: bool },
}

/// The `uncertainty` stage's summary, or `{"sampled": false}` without a
/// fit the design uses, or with `uncertainty.samples = 0`.
#[derive(JsonSchema)]
#[serde(untagged)]
#[allow(dead_code)]
enum UncertaintyEntry {
    Sampled(Box<Uncertainty>),
    NotSampled { sampled: bool },
}

/// The `modal_id` stage's summary, or no points and no modes when the
/// config has no `[[hammer_point]]`.
#[derive(JsonSchema)]
#[serde(untagged)]
#[allow(dead_code)]
enum ModalIdEntry {
    Identified(Box<IdentificationSummary>),
    NoPoints {
        points: Vec<String>,
        modes: Vec<ModeRow>,
    },
}

/// The `correlation` stage's summary, or no points and no pairs when the
/// config has no `[[hammer_point]]`.
#[derive(JsonSchema)]
#[serde(untagged)]
#[allow(dead_code)]
enum CorrelationEntry {
    Correlated(Box<Correlation>),
    NoPoints {
        points: Vec<String>,
        pairs: Vec<ModePair>,
    },
}

/// The JSON Schema (draft 2020-12) of `results/summary.json` at
/// [`SUMMARY_SCHEMA`], pretty-printed.
pub fn schema() -> String {
    let mut s = schemars::schema_for!(SummaryFile).to_value();
    s["$comment"] = format!("results/summary.json, layout version {SUMMARY_SCHEMA}").into();
    let mut text = serde_json::to_string_pretty(&s).expect("schemas serialise");
    text.push('\n');
    text
}
