//! The stages of the pipeline, declared in one place.
//!
//! A declaration ([`Stage`]) names the stage, its version (bump it when the
//! stage's results change for the same inputs), its upstream stages, the
//! config slices and raw files it reads, and a `run` function. A `run`
//! function reads what it declared through its [`Context`], calls into the
//! `stages` crate and packages the typed result, its summary (a type beside
//! the stage's computation) and its files; the engine does everything else.

use crate::artifact::Produced;
use crate::config::Config;
use crate::error::Result;
use crate::stage::{Context, Stage, Upstream};
use stages::beam::fem::{self, FemModel};
use stages::beam::modal::{self, ModalAnalysis};
use stages::beam::piezo;
use stages::control::hinf::closed_loop::{self, ClosedLoops};
use stages::control::hinf::design::{self, Gains};
use stages::control::hinf::discrete::{self, ExportConfig, ExportSummary};
use stages::control::hinf::dynamic::{self, DynamicStudy, PaperCase};
use stages::control::hinf::hold::Hold;
use stages::control::hinf::summary::LoopExport;
use stages::control::hinf::uncertainty::{self, Uncertainty, UncertaintyConfig};
use stages::control::placement::{self, Placement};
use stages::dynamics::duhamel::{self, SimulationSummary};
use stages::dynamics::{ModalDamping, ModalLoop, RayleighDamping};
use stages::fitting::correlation::{self, Correlation};
use stages::fitting::damping::{self, DampingFit};
use stages::fitting::identification::measured::IdentificationSummary;
use stages::fitting::identification::{self as ident, IdentificationConfig};
use stages::fitting::study;
use stages::fitting::validate::{self, Validations};
use stages::formats::{hammer, response};
use stages::hammer::{self as impact_test, PointFrfs};
use stages::output::{export, names, report};

const FEM: Upstream<FemModel> = Upstream::new("fem");
const MODAL: Upstream<ModalAnalysis> = Upstream::new("modal");
const BONDED: Upstream<Option<piezo::BondedModes>> = Upstream::new("bonded");
const HAMMER: Upstream<Vec<hammer::RecordSummary>> = Upstream::new("hammer");
const RESPONSE: Upstream<Vec<response::FrequencyResponse>> = Upstream::new("response");
const FRF: Upstream<Vec<PointFrfs>> = Upstream::new("frf");
const MODAL_ID: Upstream<Option<IdentificationSummary>> = Upstream::new("modal_id");
const DAMPING: Upstream<Option<DampingFit>> = Upstream::new("damping");
const CORRELATION: Upstream<Option<Correlation>> = Upstream::new("correlation");
const DUHAMEL: Upstream<Vec<SimulationSummary>> = Upstream::new("duhamel");
const MODEL: Upstream<(ModalLoop, f64)> = Upstream::new("model");
const GAINS: Upstream<Gains> = Upstream::new("gains");
const CLOSED_LOOP: Upstream<ClosedLoops> = Upstream::new("closed_loop");
const DYNAMIC: Upstream<Option<DynamicStudy>> = Upstream::new("dynamic");
const PLACEMENT: Upstream<Placement> = Upstream::new("placement");
const VALIDATE: Upstream<Validations> = Upstream::new("validate");
const UNCERTAINTY: Upstream<Option<Uncertainty>> = Upstream::new("uncertainty");
const EXPORT: Upstream<ExportSummary> = Upstream::new("export");

fn run_fem(ctx: &Context) -> Result<Produced> {
    let section: fem::BeamSection = ctx.param("beam")?;
    let model = ctx.check(section.model().and_then(|beam| fem::run(&beam)))?;
    Ok(ctx.produce(&model).json("summary", &model.summary()))
}

fn run_modal(ctx: &Context) -> Result<Produced> {
    let (model, cfg) = (ctx.get(FEM)?, ctx.param::<modal::ModalConfig>("modal")?);
    let modes = ctx.check(modal::run(&model, &cfg))?;
    let shapes = modal::mode_shape_table(&model, &modes, cfg.figure_modes);
    let chart = modal::mode_shape_chart(&modes, &shapes);
    let fig = ctx.figure(names::MODE_SHAPES, &[chart])?;
    let tables = [modal::frequency_table(&model, &modes), shapes];
    let produced = ctx.produce(&modes).json("summary", &modes.summary());
    Ok(produced.tables(&tables)?.figure(fig))
}

/// The bonded beam's modes when the loops are built on them
/// (`damping.patches_in_model`), once for every stage that does.
fn run_bonded(ctx: &Context) -> Result<Produced> {
    let (model, piezo) = (ctx.get(FEM)?, ctx.param("piezo")?);
    let (patches, kept) = (
        ctx.param("damping.patches_in_model")?,
        ctx.param("modal.modes")?,
    );
    let count = modal::kept(kept, &model);
    let bonded = ctx.check(piezo::BondedModes::when(patches, &model, count, &piezo))?;
    let summary = piezo::BondedSummary::of(bonded.as_ref());
    Ok(ctx.produce(&bonded).json("summary", &summary))
}

/// The records of the inventory, read from the lab's files and validated.
fn hammer_records(ctx: &Context) -> Result<Vec<hammer::HammerRecord>> {
    let entries: Vec<hammer::HammerConfig> = ctx.param("hammer")?;
    ctx.check(hammer::validate(&entries, ctx.param("beam.length_m")?))?;
    let read = |h: &hammer::HammerConfig| ctx.check(hammer::read(h, ctx.raw(&h.file)));
    entries.iter().map(read).collect()
}

/// The value is each record's summary, not its samples: those are raw
/// data already, which `duhamel` reads as this stage does (a million-sample
/// record is not cached or published again).
fn run_hammer(ctx: &Context) -> Result<Produced> {
    let summary: Vec<_> = hammer_records(ctx)?.iter().map(|r| r.summary()).collect();
    Ok(ctx.produce(&summary).json("records", &summary))
}

fn run_response(ctx: &Context) -> Result<Produced> {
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

/// Every `[[hammer_point]]`'s FRFs, from all of its hits.
fn run_frf(ctx: &Context) -> Result<Produced> {
    let points: Vec<hammer::HammerPoint> = ctx.param("hammer_point")?;
    let (cfg, impact) = (ctx.param("frf")?, ctx.param("duhamel.impact")?);
    let mut recorded = Vec::with_capacity(points.len());
    for p in &points {
        let mut hits = Vec::new();
        for file in &p.files {
            let entry = p.hit(file);
            hits.extend(ctx.check(hammer::read_hits(&entry, ctx.raw(file)))?);
        }
        recorded.push((p.name.clone(), hits));
    }
    let (estimates, auto_tau) =
        ctx.check(impact_test::estimate_points(&recorded, &cfg, &impact))?;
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

/// The modes of the hammer FRFs, without a beam model.
fn run_modal_id(ctx: &Context) -> Result<Produced> {
    let points = ctx.get(FRF)?;
    let cfg: IdentificationConfig = ctx.param("modal_id")?;
    if points.is_empty() {
        let none = serde_json::json!({ "points": [], "modes": [] });
        return Ok(ctx
            .produce(&None::<IdentificationSummary>)
            .json("summary", &none));
    }
    let (found, frfs) = ctx.check(ident::measured::identify_points(&points, &cfg))?;
    let summary = found.summary(&points, &cfg);
    let tables = [found.modes_table(&points), found.diagram_table()];
    let figures = vec![
        (
            names::STABILISATION.to_owned(),
            found.stabilisation_charts(&frfs),
        ),
        (
            names::SYNTHESIS.to_owned(),
            found.synthesis_charts(&frfs, &points),
        ),
    ];
    let produced = ctx.produce(&Some(&summary)).json("summary", &summary);
    let produced = produced.warnings(summary.warnings());
    Ok(produced.tables(&tables)?.figures(ctx.figures_of(figures)?))
}

fn run_damping(ctx: &Context) -> Result<Produced> {
    let (model, modes, responses) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(RESPONSE)?);
    let (piezo, chain) = (ctx.param("piezo")?, ctx.param("sensor_chain")?);
    let (cfg, bonded) = (ctx.param("damping")?, ctx.get(BONDED)?);
    let hammer: Vec<_> = ctx.get(FRF)?.into_iter().flat_map(|p| p.frfs).collect();
    let rig = study::Rig {
        chain: &chain,
        cfg: &cfg,
    };
    let beam = piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref());
    let Some(fit) = ctx.check(study::fit(&beam, &rig, &responses, &hammer))? else {
        let none = serde_json::json!({ "fitted": false });
        return Ok(ctx.produce(&None::<DampingFit>).json("summary", &none));
    };
    let figures = ctx.figures_of(fit.figures())?;
    let produced = ctx.produce(&Some(&fit)).json("summary", &fit.summary());
    let produced = produced.warnings(fit.warnings());
    let produced = produced.tables(&damping::fit_tables(&fit, names::fit))?;
    Ok(produced.figures(figures))
}

/// The identified modes against the model's: pairs, MAC and the fit's
/// frequencies and ratios beside them.
fn run_correlation(ctx: &Context) -> Result<Produced> {
    let Some(id) = ctx.get(MODAL_ID)? else {
        let none = serde_json::json!({ "points": [], "pairs": [] });
        return Ok(ctx.produce(&None::<Correlation>).json("summary", &none));
    };
    let (model, modes, bonded) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(BONDED)?);
    let Some(fit) = ctx.get(DAMPING)? else {
        return Err(ctx.error(
            "the hammer FRFs were identified, but the damping stage fitted nothing to \
             compare them with: the points need a point sensor (`measures` and `at_m`)"
                .to_owned(),
        ));
    };
    let piezo = ctx.param("piezo")?;
    let beam = piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref());
    let c = ctx.check(correlation::correlate(&id, &beam, &fit.params))?;
    let mut produced = ctx.produce(&Some(&c)).json("summary", &c);
    produced = produced.warnings(c.warnings());
    produced = produced.tables(&[c.pairs_table(), c.mac_table()])?;
    if let Some(chart) = c.mac_chart() {
        let figure = ctx.check(stages::output::figure::render_matrix(names::MAC, &chart))?;
        produced = produced.figure(figure);
    }
    Ok(produced)
}

fn run_duhamel(ctx: &Context) -> Result<Produced> {
    let (model, modes, records) = (ctx.get(FEM)?, ctx.get(MODAL)?, hammer_records(ctx)?);
    let cfg: duhamel::DuhamelConfig = ctx.param("duhamel")?;
    let (fit, bonded, piezo) = (ctx.get(DAMPING)?, ctx.get(BONDED)?, ctx.param("piezo")?);
    // The fit's frequencies belong to the modes it was fitted on, so the
    // simulation takes the same ones (with or without the bonded pairs).
    let beam = piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref());
    let params = fit.as_ref().map(|f| &f.params);
    let sims = duhamel::simulate_records(&beam, &cfg, params, &records);
    let sims = ctx.check(sims)?;
    // The value is the summaries: the histories are in the tables and the
    // figures, which the report embeds as they are (`reads_files`).
    let summary: Vec<_> = sims.iter().map(|s| s.published_summary(&cfg)).collect();
    let mut produced = ctx.produce(&summary).json("simulations", &summary);
    let mut figures = Vec::new();
    for s in &sims {
        let out = ctx.check(s.outputs(&cfg))?;
        produced = produced.tables(&out.tables)?.parquets(&out.parquet)?;
        if let Some(recording) = &out.recording {
            produced = produced.recording(recording)?;
        }
        figures.extend(out.figures);
    }
    Ok(produced.figures(ctx.figures_of(figures)?))
}

fn run_model(ctx: &Context) -> Result<Produced> {
    let (fit, chain) = (ctx.get(DAMPING)?, ctx.param("sensor_chain")?);
    let cfg: design::ModelConfig = ctx.param("model")?;
    // The fit's loop when the design takes its damping; otherwise the same
    // loop built afresh, so a design needs no measurement at all.
    let undamped = match (&cfg.damping, &fit) {
        (ModalDamping::Fitted, Some(fit)) => fit.plant.clone(),
        _ => {
            let (model, modes, bonded) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(BONDED)?);
            let piezo = ctx.param("piezo")?;
            ctx.check(piezo::Beam::new(&model, &modes, &piezo, bonded.as_ref()).collocated_loop())?
        }
    };
    let params = fit.as_ref().map(|f| &f.params);
    let (l, scale) = ctx.check(design::design_loop(&undamped, &cfg, params, &chain))?;
    // M = I, K and D diagonal: their diagonals are the whole content, and
    // dense n×n copies would be 216 MB at 3000 elements with every mode.
    let (k, d) = l.diagonals();
    let about = "the damped beam loop in modal coordinates and loop units (beam-hinf pipeline)";
    let matrices = [("K_diag", &k), ("D_diag", &d), ("B0", &l.input)];
    let mat = ctx.check(export::mat(about, &matrices))?;
    let npy = matrices.map(|(name, m)| (format!("{name}.npy"), export::npy(m)));
    let summary = ctx.check(LoopExport::of(&l, scale))?;
    let produced = ctx.produce(&(&l, scale)).files(npy);
    Ok(produced.file("model.mat", mat).json("summary", &summary))
}

fn run_gains(ctx: &Context) -> Result<Produced> {
    let (l, scale) = ctx.get(MODEL)?;
    let gains = ctx.check(design::design(l, scale, &ctx.param("gains")?))?;
    let produced = ctx.produce(&gains).table(&gains.table())?;
    Ok(produced
        .json("gains", &gains.detail())
        .json("summary", &gains.rows()))
}

fn run_closed_loop(ctx: &Context) -> Result<Produced> {
    let (gains, chain) = (ctx.get(GAINS)?, ctx.param("sensor_chain")?);
    let cfg = ctx.param("closed_loop")?;
    let loops = ctx.check(closed_loop::closed_loops(&gains, &chain, &cfg))?;
    let mut figures = vec![(names::CLOSED_LOOPS.to_owned(), vec![loops.overview()])];
    let each = loops.designs.iter().enumerate();
    figures.extend(each.map(|(i, d)| (names::closed_loop(d.gamma), vec![loops.chart(i)])));
    figures.extend(loops.trade_off_charts());
    let produced = ctx.produce(&loops).warnings(loops.warnings());
    let produced = produced
        .table(&loops.table())?
        .figures(ctx.figures_of(figures)?);
    Ok(produced.json("summary", &loops.checks()))
}

fn run_dynamic(ctx: &Context) -> Result<Produced> {
    let cfg: dynamic::DynamicConfig = ctx.param("dynamic")?;
    if !cfg.enabled {
        let disabled = serde_json::json!({ "enabled": false });
        return Ok(ctx
            .produce(&None::<DynamicStudy>)
            .json("summary", &disabled));
    }
    let ((l, _scale), loops) = (ctx.get(MODEL)?, ctx.param("closed_loop")?);
    let (chain, target): (_, ExportConfig) = (ctx.param("sensor_chain")?, ctx.param("export")?);
    // The design through the chain takes the target's hold and delay too.
    let hold = ctx.check(Hold::new(target.sample_rate_hz, target.delay_samples))?;
    let study = ctx.check(dynamic::study(&l, &cfg, &loops, (&chain, Some(&hold))))?;
    let cmp = &study.comparison;
    let about = "the dynamic H-infinity controllers: x' = AK x + BK y, u = CK x, loop units \
                 (beam-hinf pipeline)";
    let mat = ctx.check(export::mat(about, &cmp.matrices()))?;
    let mut figures = vec![(names::DYNAMIC_COMPARISON.to_owned(), vec![cmp.chart()])];
    let trade_offs = cmp.trade_off_charts();
    if !trade_offs.is_empty() {
        figures.push((names::DYNAMIC_TRADE_OFF.to_owned(), trade_offs));
    }
    // The paper's case is handed out too (its controllers, on the target
    // by the export stage): its warnings are the study's.
    let mut warnings = cmp.warnings();
    if let Some(PaperCase::Designed(paper)) = &study.paper {
        let case = format!(
            "the paper's case (γ = {}, ρ = ε = {} of the open loop's norm)",
            dynamic::PAPER_GAMMA,
            dynamic::PAPER_WEIGHT
        );
        warnings.extend(paper.warnings().into_iter().map(|w| format!("{case}: {w}")));
    }
    let produced = ctx.produce(&Some(&study)).warnings(warnings);
    let produced = produced
        .table(&cmp.table())?
        .json("summary", &study.summary());
    Ok(produced
        .file("controller.mat", mat)
        .figures(ctx.figures_of(figures)?))
}

/// Every design applied to loops sampled from the fit's uncertainties:
/// the static gains, their chain-safe rescalings (one per distinct gain)
/// and the dynamic controllers. Nothing to sample without a fit the
/// design uses, or with `uncertainty.samples = 0`.
fn run_uncertainty(ctx: &Context) -> Result<Produced> {
    let cfg: UncertaintyConfig = ctx.param("uncertainty")?;
    let model: design::ModelConfig = ctx.param("model")?;
    let fit = ctx.get(DAMPING)?;
    let fit = fit.filter(|_| model.damping == ModalDamping::Fitted && cfg.samples > 0);
    let none = serde_json::json!({ "sampled": false });
    let Some(fit) = fit else {
        return Ok(ctx.produce(&None::<Uncertainty>).json("summary", &none));
    };
    if !fit.converged {
        // Its Jacobian is not taken at an optimum: σ's from it describe
        // nothing the loop could be drawn from.
        return Ok(ctx
            .produce(&None::<Uncertainty>)
            .json("summary", &none)
            .warn(
                "the damping fit did not converge, so its uncertainties describe no optimum: \
                 no loops sampled (see the damping stage's warning)",
            ));
    }
    let (gains, loops, dynamic) = (ctx.get(GAINS)?, ctx.get(CLOSED_LOOP)?, ctx.get(DYNAMIC)?);
    let chain_safe = loops.chain_safe_gains(&gains);
    let comparison = dynamic.as_ref().map(|d| &d.comparison);
    let candidates = uncertainty::applicable(&gains, &chain_safe, comparison);
    let chain = ctx.param("sensor_chain")?;
    let fitted = (&fit.params, &fit.sigma);
    let u = ctx.check(uncertainty::propagate(
        &fit.plant,
        fitted,
        &chain,
        &candidates,
        &cfg,
    ))?;
    let figure = ctx.figure(names::UNCERTAINTY, &[u.chart()])?;
    let produced = ctx.produce(&Some(&u)).warnings(u.warnings());
    let produced = produced.table(&u.table())?.json("summary", &u);
    Ok(produced.figure(figure))
}

/// Every design for a real-time target (`discrete::export`).
fn run_export(ctx: &Context) -> Result<Produced> {
    let cfg: ExportConfig = ctx.param("export")?;
    let ((l, _), gains, loops) = (ctx.get(MODEL)?, ctx.get(GAINS)?, ctx.get(CLOSED_LOOP)?);
    let (dynamic, chain) = (ctx.get(DYNAMIC)?, ctx.param("sensor_chain")?);
    let loops_cfg: closed_loop::ClosedLoopConfig = ctx.param("closed_loop")?;
    let exported = ctx.check(discrete::export(&discrete::ExportInputs {
        l: &l,
        gains: &gains,
        loops: &loops,
        dynamic: dynamic.as_ref(),
        chain: &chain,
        cfg: &cfg,
        required: loops_cfg.required(),
    }))?;
    let header = exported.header("Every design of the beam-hinf pipeline for a real-time target");
    let produced = ctx.produce(&exported.summary);
    Ok(produced
        .warnings(exported.warnings.clone())
        .file("controllers.h", header.into_bytes())
        .json("controllers", &exported.detail())
        .json("sampled_plant", &exported.plant_detail())
        .json("summary", &exported.summary))
}

fn run_placement(ctx: &Context) -> Result<Produced> {
    let (model, modes, fit) = (ctx.get(FEM)?, ctx.get(MODAL)?, ctx.get(DAMPING)?);
    // The design's damping on the bare beam: the fit's Rayleigh
    // coefficients (not its updated frequencies), or the assumed one.
    let damping = match (ctx.param::<design::ModelConfig>("model")?.damping, fit) {
        (ModalDamping::Fitted, Some(fit)) => {
            ModalDamping::Rayleigh(RayleighDamping::of(&fit.params))
        }
        (assumed, _) => assumed,
    };
    let (piezo, cfg) = (ctx.param("piezo")?, ctx.param("placement")?);
    let p = ctx.check(placement::sweep(&model, &modes, &piezo, &damping, &cfg))?;
    let figures = vec![
        (names::GRAMIAN_TRACE.to_owned(), vec![p.chart()]),
        (
            names::PLACEMENT_MEASURES.to_owned(),
            vec![p.measures_chart()],
        ),
    ];
    let produced = ctx.produce(&p).table(&p.table())?;
    Ok(produced
        .json("placement", &p.summary())
        .figures(ctx.figures_of(figures)?))
}

fn run_validate(ctx: &Context) -> Result<Produced> {
    let ((l, _scale), responses) = (ctx.get(MODEL)?, ctx.get(RESPONSE)?);
    let chain = ctx.param("sensor_chain")?;
    let reductions: Vec<f64> = ctx.param("gains.reductions")?;
    let v = validate::validate(&l, &chain, &responses, reductions.first().copied());
    let v = ctx.check(v)?;
    let each = v
        .measurements
        .iter()
        .map(|m| (names::validation(&m.file), m));
    let (tables, figures): (Vec<_>, Vec<_>) = each
        .map(|(name, m)| (m.table(&name), (name, vec![m.chart()])))
        .unzip();
    let produced = ctx
        .produce(&v)
        .json("summary", &v.summary())
        .tables(&tables)?;
    Ok(produced.figures(ctx.figures_of(figures)?))
}

fn run_report(ctx: &Context) -> Result<Produced> {
    let model_cfg: design::ModelConfig = ctx.param("model")?;
    let r = ctx.check(report::build(&report::ReportInput {
        config_hash: &ctx.config_hash,
        model: &ctx.get(FEM)?,
        modes: &ctx.get(MODAL)?,
        placement: &ctx.get(PLACEMENT)?,
        simulations: &ctx.get(DUHAMEL)?,
        figures: &ctx.figures()?,
        fit: ctx.get(DAMPING)?.as_ref(),
        damping: &model_cfg.damping,
        model_gain: model_cfg.gain.unwrap_or(1.0),
        gains: &ctx.get(GAINS)?,
        loops: &ctx.get(CLOSED_LOOP)?,
        validations: &ctx.get(VALIDATE)?,
        uncertainty: ctx.get(UNCERTAINTY)?.as_ref(),
        export: &ctx.get(EXPORT)?,
        dynamic: ctx.get(DYNAMIC)?.as_ref(),
        hammer_frfs: &ctx.get(FRF)?,
        identified: ctx.get(MODAL_ID)?.as_ref(),
        correlation: ctx.get(CORRELATION)?.as_ref(),
        provenance: ctx.provenance().to_vec(),
    }))?;
    let count = r.figures.len();
    Ok(ctx.produce(&count).files(r.files()))
}

/// Every stage, in declaration order.
pub static STAGES: &[Stage] = &[
    Stage::new(FEM.name, 1, run_fem)
        .about("cubic B-spline Galerkin model: mass and stiffness matrices (paper §2)")
        .params(&["beam"]),
    Stage::new(MODAL.name, 4, run_modal)
        .about("natural frequencies and mode shapes, Table I and Figure 2-4 (paper §3)")
        .upstream(&[FEM.name])
        .params(&["modal"]),
    Stage::new(BONDED.name, 1, run_bonded)
        .about("modes of the beam with its bonded pairs' mass and stiffness, which the fit, the simulations and the loops use (damping.patches_in_model)")
        .upstream(&[FEM.name])
        .params(&["piezo", "damping.patches_in_model", "modal.modes"]),
    Stage::new(HAMMER.name, 2, run_hammer)
        .about("impact-hammer force records from the lab's CSV files (paper §5.3)")
        .params(&["hammer", "beam.length_m"])
        .raw_inputs(Config::hammer_files),
    Stage::new(RESPONSE.name, 1, run_response)
        .about("analyzer frequency responses: HP SDF, HP ASCII, UFF 58/58b, CSV (paper §7, §9)")
        .params(&["response"])
        .raw_inputs(Config::response_files),
    Stage::new(FRF.name, 5, run_frf)
        .about("FRFs (H1, H2 or Hv) and coherence from impact-hammer records, every hit screened")
        .params(&["hammer_point", "frf", "duhamel.impact", "beam.length_m"])
        .raw_inputs(Config::hammer_point_files),
    Stage::new(MODAL_ID.name, 5, run_modal_id)
        .about("modes of the hammer FRFs without a beam model: pLSCF stabilisation diagram, LSFD")
        .upstream(&[FRF.name])
        .params(&["modal_id"]),
    Stage::new(DAMPING.name, 11, run_damping)
        .about("Rayleigh damping fitted to the measured open loop and hammer FRFs, Figure 7-1 (paper §7)")
        .upstream(&[FEM.name, MODAL.name, BONDED.name, RESPONSE.name, FRF.name])
        .params(&["damping", "piezo", "sensor_chain"]),
    Stage::new(CORRELATION.name, 3, run_correlation)
        .about("identified modes against the model's: pairs by frequency and MAC over the points, with the fit's frequencies and ratios")
        .upstream(&[MODAL_ID.name, FEM.name, MODAL.name, BONDED.name, DAMPING.name])
        .params(&["piezo"]),
    Stage::new(DUHAMEL.name, 7, run_duhamel)
        .about("hammer tests simulated by exact Duhamel superposition, Figures 5-2 and 5-3 (paper §5-6)")
        .upstream(&[FEM.name, MODAL.name, BONDED.name, HAMMER.name, DAMPING.name])
        .params(&["duhamel", "hammer", "beam.length_m", "piezo"])
        .raw_inputs(Config::hammer_files),
    Stage::new(MODEL.name, 4, run_model)
        .about("the damped loop, fitted or on assumed damping, in modal coordinates, exported as .npy and .mat (paper §8)")
        .upstream(&[FEM.name, MODAL.name, BONDED.name, DAMPING.name])
        .params(&["model", "sensor_chain", "piezo"]),
    Stage::new(GAINS.name, 2, run_gains)
        .about("the H∞ bound, static gains for each γ and the certified true norms (paper §8)")
        .upstream(&[MODEL.name])
        .params(&["gains"]),
    Stage::new(CLOSED_LOOP.name, 10, run_closed_loop)
        .about("closed-loop responses of every design, ideal and through the sensor chain, Figures 8-1..8-3 (paper §8-9)")
        .upstream(&[GAINS.name])
        .params(&["closed_loop", "sensor_chain"]),
    Stage::new(DYNAMIC.name, 13, run_dynamic)
        .about("the observer-based H∞ controller (DGKF) against the static gain, Figure 8-4 (paper §8.3)")
        .upstream(&[MODEL.name])
        .params(&["dynamic", "closed_loop", "sensor_chain", "export"]),
    Stage::new(UNCERTAINTY.name, 4, run_uncertainty)
        .about("every design on loops sampled from the fit's uncertainties: P(stable) and the norm's spread through the chain")
        .upstream(&[DAMPING.name, GAINS.name, CLOSED_LOOP.name, DYNAMIC.name])
        .params(&["uncertainty", "model", "sensor_chain"]),
    Stage::new(EXPORT.name, 5, run_export)
        .about("every design for a real-time target, each checked on the sampled loop it runs in: gains (with the chain-safe one rescaled to keep its margins there), and the dynamic controllers by Tustin's rule as second-order sections, in a C header and JSON")
        .upstream(&[MODEL.name, GAINS.name, CLOSED_LOOP.name, DYNAMIC.name])
        .params(&["export", "sensor_chain", "closed_loop"]),
    Stage::new(PLACEMENT.name, 4, run_placement)
        .about("controllability Gramian trace against the pair's centre, Figure 4-1 (paper §4.2)")
        .upstream(&[FEM.name, MODAL.name, DAMPING.name])
        .params(&["placement", "piezo", "model"]),
    Stage::new(VALIDATE.name, 3, run_validate)
        .about("the model closed by the applied gain against every measured response, Figures 9-7 and 9-8 (paper §9)")
        .upstream(&[MODEL.name, RESPONSE.name])
        .params(&["sensor_chain", "gains.reductions"]),
    Stage::new("report", 19, run_report)
        .about("the validation report: one self-contained HTML page and its Markdown twin")
        .upstream(&[
            FEM.name, MODAL.name, PLACEMENT.name, DUHAMEL.name, FRF.name, MODAL_ID.name,
            CORRELATION.name, DAMPING.name, GAINS.name, CLOSED_LOOP.name, DYNAMIC.name,
            VALIDATE.name, UNCERTAINTY.name, EXPORT.name,
        ])
        .params(&["model"])
        // Every figure the report shows, as the stages rendered it.
        .reads_files(&[
            MODAL.name, PLACEMENT.name, DUHAMEL.name, FRF.name, MODAL_ID.name,
            CORRELATION.name, DAMPING.name, CLOSED_LOOP.name, DYNAMIC.name, VALIDATE.name,
            UNCERTAINTY.name,
        ]),
];
