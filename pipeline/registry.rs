//! The stages of the pipeline, declared in one place.
//!
//! A declaration ([`Stage`]) names the stage, its version (bump it when the
//! stage's results change for the same inputs), its upstream stages, the
//! config slices and raw files it reads, and a `run` function, which lives
//! in the stage's own file under `pipeline/run/`. A `run` function reads what it declared through its [`Context`], calls into the
//! `stages` crate and packages the typed result, its summary (a type beside
//! the stage's computation) and its files; the engine does everything else.

use crate::config::Config;
use crate::run;
use crate::stage::{Stage, Upstream};
use stages::beam::fem::FemModel;
use stages::beam::modal::ModalAnalysis;
use stages::beam::piezo;
use stages::control::hinf::closed_loop::ClosedLoops;
use stages::control::hinf::design::Gains;
use stages::control::hinf::discrete::ExportSummary;
use stages::control::hinf::dynamic::DynamicStudy;
use stages::control::hinf::uncertainty::Uncertainty;
use stages::control::placement::Placement;
use stages::control::validate::Validations;
use stages::dynamics::ModalLoop;
use stages::dynamics::duhamel::SimulationSummary;
use stages::fitting::correlation::Correlation;
use stages::fitting::damping::DampingFit;
use stages::fitting::identification::measured::IdentificationSummary;
use stages::formats::{hammer, response};
use stages::hammer::PointFrfs;

pub(crate) const FEM: Upstream<FemModel> = Upstream::new("fem");
pub(crate) const MODAL: Upstream<ModalAnalysis> = Upstream::new("modal");
pub(crate) const BONDED: Upstream<Option<piezo::BondedModes>> = Upstream::new("bonded");
pub(crate) const HAMMER: Upstream<Vec<hammer::RecordSummary>> = Upstream::new("hammer");
pub(crate) const RESPONSE: Upstream<Vec<response::FrequencyResponse>> = Upstream::new("response");
pub(crate) const FRF: Upstream<Vec<PointFrfs>> = Upstream::new("frf");
pub(crate) const MODAL_ID: Upstream<Option<IdentificationSummary>> = Upstream::new("modal_id");
pub(crate) const DAMPING: Upstream<Option<DampingFit>> = Upstream::new("damping");
pub(crate) const CORRELATION: Upstream<Option<Correlation>> = Upstream::new("correlation");
pub(crate) const DUHAMEL: Upstream<Vec<SimulationSummary>> = Upstream::new("duhamel");
pub(crate) const MODEL: Upstream<(ModalLoop, f64)> = Upstream::new("model");
pub(crate) const GAINS: Upstream<Gains> = Upstream::new("gains");
pub(crate) const CLOSED_LOOP: Upstream<ClosedLoops> = Upstream::new("closed_loop");
pub(crate) const DYNAMIC: Upstream<Option<DynamicStudy>> = Upstream::new("dynamic");
pub(crate) const PLACEMENT: Upstream<Placement> = Upstream::new("placement");
pub(crate) const VALIDATE: Upstream<Validations> = Upstream::new("validate");
pub(crate) const UNCERTAINTY: Upstream<Option<Uncertainty>> = Upstream::new("uncertainty");
pub(crate) const EXPORT: Upstream<ExportSummary> = Upstream::new("export");

/// Every stage, in declaration order.
pub static STAGES: &[Stage] = &[
    Stage::new(FEM.name, 1, run::fem::run_fem)
        .about("cubic B-spline Galerkin model: mass and stiffness matrices (paper §2)")
        .params(&["beam"]),
    Stage::new(MODAL.name, 4, run::modal::run_modal)
        .about("natural frequencies and mode shapes, Table I and Figure 2-4 (paper §3)")
        .upstream(&[FEM.name])
        .params(&["modal"]),
    Stage::new(BONDED.name, 1, run::bonded::run_bonded)
        .about("modes of the beam with its bonded pairs' mass and stiffness, which the fit, the simulations and the loops use (damping.patches_in_model)")
        .upstream(&[FEM.name])
        .params(&["piezo", "damping.patches_in_model", "modal.modes"]),
    Stage::new(HAMMER.name, 2, run::hammer::run_hammer)
        .about("impact-hammer force records from the lab's CSV files (paper §5.3)")
        .params(&["hammer", "beam.length_m"])
        .raw_inputs(Config::hammer_files),
    Stage::new(RESPONSE.name, 1, run::response::run_response)
        .about("analyzer frequency responses: HP SDF, HP ASCII, UFF 58/58b, CSV (paper §7, §9)")
        .params(&["response"])
        .raw_inputs(Config::response_files),
    Stage::new(FRF.name, 5, run::frf::run_frf)
        .about("FRFs (H1, H2 or Hv) and coherence from impact-hammer records, every hit screened")
        .params(&["hammer_point", "frf", "duhamel.impact", "beam.length_m"])
        .raw_inputs(Config::hammer_point_files),
    Stage::new(MODAL_ID.name, 5, run::modal_id::run_modal_id)
        .about("modes of the hammer FRFs without a beam model: pLSCF stabilisation diagram, LSFD")
        .upstream(&[FRF.name])
        .params(&["modal_id"]),
    Stage::new(DAMPING.name, 11, run::damping::run_damping)
        .about("Rayleigh damping fitted to the measured open loop and hammer FRFs, Figure 7-1 (paper §7)")
        .upstream(&[FEM.name, MODAL.name, BONDED.name, RESPONSE.name, FRF.name])
        .params(&["damping", "piezo", "sensor_chain"]),
    Stage::new(CORRELATION.name, 3, run::correlation::run_correlation)
        .about("identified modes against the model's: pairs by frequency and MAC over the points, with the fit's frequencies and ratios")
        .upstream(&[MODAL_ID.name, FEM.name, MODAL.name, BONDED.name, DAMPING.name])
        .params(&["piezo"]),
    Stage::new(DUHAMEL.name, 7, run::duhamel::run_duhamel)
        .about("hammer tests simulated by exact Duhamel superposition, Figures 5-2 and 5-3 (paper §5-6)")
        .upstream(&[FEM.name, MODAL.name, BONDED.name, HAMMER.name, DAMPING.name])
        .params(&["duhamel", "hammer", "beam.length_m", "piezo"])
        .raw_inputs(Config::hammer_files),
    Stage::new(MODEL.name, 4, run::model::run_model)
        .about("the damped loop, fitted or on assumed damping, in modal coordinates, exported as .npy and .mat (paper §8)")
        .upstream(&[FEM.name, MODAL.name, BONDED.name, DAMPING.name])
        .params(&["model", "sensor_chain", "piezo"]),
    Stage::new(GAINS.name, 2, run::gains::run_gains)
        .about("the H∞ bound, static gains for each γ and the certified true norms (paper §8)")
        .upstream(&[MODEL.name])
        .params(&["gains"]),
    Stage::new(CLOSED_LOOP.name, 10, run::closed_loop::run_closed_loop)
        .about("closed-loop responses of every design, ideal and through the sensor chain, Figures 8-1..8-3 (paper §8-9)")
        .upstream(&[GAINS.name])
        .params(&["closed_loop", "sensor_chain"]),
    Stage::new(DYNAMIC.name, 13, run::dynamic::run_dynamic)
        .about("the observer-based H∞ controller (DGKF) against the static gain, Figure 8-4 (paper §8.3)")
        .upstream(&[MODEL.name])
        .params(&["dynamic", "closed_loop", "sensor_chain", "export"]),
    Stage::new(UNCERTAINTY.name, 4, run::uncertainty::run_uncertainty)
        .about("every design on loops sampled from the fit's uncertainties: P(stable) and the norm's spread through the chain")
        .upstream(&[DAMPING.name, GAINS.name, CLOSED_LOOP.name, DYNAMIC.name])
        .params(&["uncertainty", "model", "sensor_chain"]),
    Stage::new(EXPORT.name, 5, run::export::run_export)
        .about("every design for a real-time target, each checked on the sampled loop it runs in: gains (with the chain-safe one rescaled to keep its margins there), and the dynamic controllers by Tustin's rule as second-order sections, in a C header and JSON")
        .upstream(&[MODEL.name, GAINS.name, CLOSED_LOOP.name, DYNAMIC.name])
        .params(&["export", "sensor_chain", "closed_loop"]),
    Stage::new(PLACEMENT.name, 4, run::placement::run_placement)
        .about("controllability Gramian trace against the pair's centre, Figure 4-1 (paper §4.2)")
        .upstream(&[FEM.name, MODAL.name, DAMPING.name])
        .params(&["placement", "piezo", "model"]),
    Stage::new(VALIDATE.name, 3, run::validate::run_validate)
        .about("the model closed by the applied gain against every measured response, Figures 9-7 and 9-8 (paper §9)")
        .upstream(&[MODEL.name, RESPONSE.name])
        .params(&["sensor_chain", "gains.reductions"]),
    Stage::new("report", 19, run::report::run_report)
        .about("the validation report: one self-contained HTML page and its Markdown twin")
        .upstream(&[
            FEM.name, MODAL.name, PLACEMENT.name, DUHAMEL.name, FRF.name, MODAL_ID.name,
            CORRELATION.name, DAMPING.name, GAINS.name, CLOSED_LOOP.name, DYNAMIC.name,
            VALIDATE.name, UNCERTAINTY.name, EXPORT.name,
        ])
        .params(&["model"])
        .prints_run()
        // Every figure the report shows, as the stages rendered it.
        .reads_files(&[
            MODAL.name, PLACEMENT.name, DUHAMEL.name, FRF.name, MODAL_ID.name,
            CORRELATION.name, DAMPING.name, CLOSED_LOOP.name, DYNAMIC.name, VALIDATE.name,
            UNCERTAINTY.name,
        ]),
];
