//! The stages of the pipeline, declared in one place.
//!
//! A declaration names the stage, its version (bump it when the stage's
//! results change for the same inputs), its upstream stages, the config
//! sections and raw files it reads, and a `run` function from a [`Context`]
//! to [`Produced`]. `run` only calls into the `stages` crate and packages the
//! results; the engine does everything else.

use crate::artifact::Produced;
use crate::config::Config;
use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use stages::beam::fem::{self, FemModel};
use stages::beam::modal::{self, ModalAnalysis};
use stages::control::hinf::{closed_loop, design, dynamic};
use stages::dynamics::ModalLoop;
use stages::dynamics::duhamel::{self, HammerModel, ModalDamping};
use stages::fitting::damping::{self, DampingFit};
use stages::formats::hammer;
use stages::formats::response;
use stages::output::figure;
use stages::output::names::{self, output_stem};
use stages::output::table::Recording;
use std::collections::BTreeMap;

/// A raw file a stage reads: its path under the raw-data directory and the
/// config key that names it (for error messages).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawInput {
    pub key: String,
    pub path: String,
}

/// One stage of the DAG.
pub struct Stage {
    pub name: &'static str,
    pub version: u32,
    pub about: &'static str,
    pub upstream: &'static [&'static str],
    /// Upstream stages whose published files (not only their values) the
    /// stage reads through [`Context::file`]: their files' hashes join its
    /// cache key, so a changed figure upstream reaches it.
    pub reads_files: &'static [&'static str],
    /// Config sections (`beam`) or single keys (`beam.length_m`) the stage
    /// reads: its params, hashed into its cache key.
    pub params: &'static [&'static str],
    pub raw_inputs: fn(&Config) -> Vec<RawInput>,
    pub run: fn(&Context) -> Result<Produced>,
}

/// What a running stage can see: the config, its upstream results and the
/// bytes of its raw files (read by the engine).
pub struct Context<'a> {
    pub stage: &'static str,
    pub config: &'a Config,
    /// BLAKE3 of the canonical config.
    pub config_hash: String,
    pub(crate) upstream: BTreeMap<&'static str, Vec<u8>>,
    /// The files of the `reads_files` stages: (stage, name) → object hash.
    pub(crate) files: BTreeMap<(String, String), crate::store::Hash>,
    pub(crate) store: &'a crate::store::Store,
    pub(crate) raw: BTreeMap<String, Vec<u8>>,
    /// Every stage's last computation as its manifest records it, in
    /// declaration order (for the report's provenance).
    pub(crate) provenance: Vec<stages::output::report::Provenance>,
}

impl Context<'_> {
    /// The typed result of upstream stage `name`.
    pub fn upstream<T: DeserializeOwned>(&self, name: &str) -> Result<T> {
        let bytes = self.upstream.get(name).ok_or_else(|| {
            Error::Declaration(format!(
                "stage `{}` reads `{name}`, which it does not declare upstream",
                self.stage
            ))
        })?;
        serde_json::from_slice(bytes).map_err(|e| Error::Artifact {
            stage: self.stage,
            message: format!("cannot read the result of `{name}`: {e}"),
        })
    }

    /// The bytes of a declared raw file.
    ///
    /// # Panics
    /// If the stage's `raw_inputs` did not declare `path`: a declaration bug.
    pub fn raw(&self, path: &str) -> &[u8] {
        self.raw.get(path).unwrap_or_else(|| {
            panic!(
                "stage `{}` reads raw file {path:?}, which its raw_inputs do not declare",
                self.stage
            )
        })
    }

    /// The bytes of file `name` of upstream stage `stage`, checked against
    /// its hash; the stage must declare `stage` in `reads_files`.
    pub fn file(&self, stage: &str, name: &str) -> Result<Vec<u8>> {
        let hash = self
            .files
            .get(&(stage.to_owned(), name.to_owned()))
            .ok_or_else(|| Error::Artifact {
                stage: self.stage,
                message: format!(
                    "reads `{stage}/{name}`, which `{stage}` did not write or which the \
                     stage does not declare in reads_files"
                ),
            })?;
        self.store.get(hash).map_err(|p| Error::Artifact {
            stage: self.stage,
            message: format!("the file `{stage}/{name}` is {p:?} in the cache"),
        })
    }

    /// The stage's output, starting from its typed value: files added to it
    /// go to the artifact store as they are added.
    pub fn produce<T: serde::Serialize>(&self, value: &T) -> Produced {
        Produced::streaming(value, self.store.clone())
    }

    /// Where every stage's current result came from.
    pub fn provenance(&self) -> &[stages::output::report::Provenance] {
        &self.provenance
    }

    /// Attaches this stage's name to a computation error.
    pub fn check<T>(&self, r: stages::Result<T>) -> Result<T> {
        r.map_err(|source| Error::Stage {
            stage: self.stage,
            source,
        })
    }
}

fn no_raw(_: &Config) -> Vec<RawInput> {
    Vec::new()
}

/// Summary of the assembled model, for users and the report.
#[derive(serde::Serialize)]
struct FemSummary {
    elements: usize,
    splines: usize,
    dofs: usize,
    half_bandwidth: usize,
    rigid_body_modes: usize,
    bending_stiffness_n_m2: f64,
    mass_per_length_kg_m: f64,
    mass_kg: f64,
}

fn run_fem(ctx: &Context) -> Result<Produced> {
    let model = ctx.check(fem::run(&ctx.config.beam))?;
    let summary = FemSummary {
        elements: model.basis.elements(),
        splines: model.transform.splines(),
        dofs: model.dofs(),
        half_bandwidth: model.stiffness.used_half_bandwidth(),
        rigid_body_modes: model.rigid_body_modes(),
        bending_stiffness_n_m2: model.beam.bending_stiffness,
        mass_per_length_kg_m: model.beam.mass_per_length,
        mass_kg: model.beam.mass_per_length * model.beam.config.length_m,
    };
    Ok(ctx.produce(&model).json("summary", &summary))
}

fn run_modal(ctx: &Context) -> Result<Produced> {
    let model: FemModel = ctx.upstream("fem")?;
    let cfg = &ctx.config.modal;
    let modes: ModalAnalysis = ctx.check(modal::run(&model, cfg))?;
    let shapes = modal::mode_shape_table(&model, &modes, cfg.figure_modes);
    let chart = modal::mode_shape_chart(&modes, &shapes);
    let fig = ctx.check(figure::render(names::MODE_SHAPES, &chart))?;
    let summary = serde_json::json!({
        "modes": modes.len(),
        "solver": modes.solver,
        "polished_by_banded": modes.polished,
        "omega_rad_s": modes.omega,
        "freq_hz": modes.frequencies_hz(),
    });
    ctx.produce(&modes)
        .json("summary", &summary)
        .table(&modal::frequency_table(&model, &modes))?
        .table(&shapes)
        .map(|p| p.figure(fig))
}

fn hammer_files(config: &Config) -> Vec<RawInput> {
    config
        .hammer
        .iter()
        .enumerate()
        .map(|(i, h)| RawInput {
            key: format!("hammer[{i}].file"),
            path: h.file.clone(),
        })
        .collect()
}

/// The records of the inventory, read from the lab's files and validated.
fn hammer_records(ctx: &Context) -> Result<Vec<hammer::HammerRecord>> {
    let entries = &ctx.config.hammer;
    ctx.check(hammer::validate(entries, ctx.config.beam.length_m))?;
    entries
        .iter()
        .map(|h| ctx.check(hammer::read(h, ctx.raw(&h.file))))
        .collect()
}

/// The value is each record's summary, not its samples: those are raw
/// data already, which `duhamel` reads as this stage does (a million-sample
/// record is not cached or published again).
fn run_hammer(ctx: &Context) -> Result<Produced> {
    let summary: Vec<hammer::RecordSummary> =
        hammer_records(ctx)?.iter().map(|r| r.summary()).collect();
    Ok(ctx.produce(&summary).json("records", &summary))
}

fn response_files(config: &Config) -> Vec<RawInput> {
    config
        .response
        .iter()
        .enumerate()
        .flat_map(|(i, r)| {
            r.files().into_iter().map(move |path| RawInput {
                key: format!("response[{i}].file"),
                path,
            })
        })
        .collect()
}

/// Summary of one ingested frequency response.
#[derive(serde::Serialize)]
struct ResponseSummary<'a> {
    file: &'a str,
    table: String,
    role: response::Role,
    gain: Option<f64>,
    points: usize,
    first_hz: f64,
    last_hz: f64,
    complex: bool,
    exponential_window_s: Option<f64>,
}

fn run_response(ctx: &Context) -> Result<Produced> {
    let responses = ctx
        .config
        .response
        .iter()
        .map(|r| ctx.check(response::read(r, &|f: &str| ctx.raw(f).to_vec())))
        .collect::<Result<Vec<_>>>()?;
    let mut produced = ctx.produce(&responses);
    let mut summary = Vec::new();
    for r in &responses {
        let name = output_stem(&r.file);
        produced = produced.table(&response::response_table(&name, r))?;
        summary.push(ResponseSummary {
            file: &r.file,
            table: name,
            role: r.role,
            gain: r.gain,
            points: r.freq_hz.len(),
            first_hz: r.freq_hz[0],
            last_hz: *r.freq_hz.last().expect("responses have points"),
            complex: matches!(r.values, response::ResponseValues::Complex { .. }),
            exponential_window_s: r.exponential_window_s,
        });
    }
    Ok(produced.json("responses", &summary))
}

/// Headline numbers of the damping fit, for users and the report.
#[derive(serde::Serialize)]
struct DampingSummary<'a> {
    alpha1_per_s: f64,
    alpha1_sigma: f64,
    alpha2_s: f64,
    alpha2_sigma: f64,
    gain: f64,
    gain_sigma: f64,
    stiffness_scale: f64,
    stiffness_scale_sigma: f64,
    /// The upper residual, relative to the model's static compliance (0
    /// when `damping.upper_residual` is off).
    upper_residual: f64,
    upper_residual_sigma: f64,
    rms_db: f64,
    rms_db_band: f64,
    bins: usize,
    iterations: u64,
    converged: bool,
    files: &'a [String],
    peaks: &'a [damping::Peak],
    matching: &'a damping::Matching,
    mesh_check: Option<&'a damping::MeshCheck>,
}

/// The most modes the mesh check solves for: beyond, it would cost more
/// than the study.
const MESH_CHECK_MODES: usize = 500;

/// The same fit on a mesh four times as fine (at most the finest accepted),
/// keeping all modes if the study does (else as many): the cubic splines'
/// h⁴ convergence leaves it 1/256 of the study's discretisation error, so
/// what differs is the mesh's share. None when the study's mesh is the
/// finest already or the check would keep more than [`MESH_CHECK_MODES`].
fn finer_mesh_fit(
    ctx: &Context,
    model: &FemModel,
    modes: &ModalAnalysis,
    responses: &[response::FrequencyResponse],
) -> Result<Option<damping::MeshCheck>> {
    let c = ctx.config;
    let elements = (4 * model.beam.config.elements).min(fem::MAX_ELEMENTS);
    let beam = fem::BeamConfig {
        elements,
        ..model.beam.config.clone()
    };
    let fine = ctx.check(fem::run(&beam))?;
    // As the study: all modes if it kept all, else as many.
    let kept = if modes.len() == model.dofs() {
        fine.dofs()
    } else {
        modes.len()
    };
    if elements == model.beam.config.elements || kept > MESH_CHECK_MODES {
        return Ok(None);
    }
    let keep = modal::ModalConfig {
        modes: Some(kept),
        ..modal::ModalConfig::default()
    };
    let fine_modes = ctx.check(modal::run(&fine, &keep))?;
    let plant = ctx.check(stages::beam::piezo::collocated_loop(
        &fine,
        &fine_modes,
        &c.piezo,
        c.damping.patches_in_model,
    ))?;
    let fit = ctx.check(damping::fit(&plant, &c.sensor_chain, responses, &c.damping))?;
    Ok(Some(damping::MeshCheck::of(&fit, elements)))
}

fn run_damping(ctx: &Context) -> Result<Produced> {
    let model: FemModel = ctx.upstream("fem")?;
    let modes: ModalAnalysis = ctx.upstream("modal")?;
    let responses: Vec<response::FrequencyResponse> = ctx.upstream("response")?;
    let c = ctx.config;
    let plant = ctx.check(stages::beam::piezo::collocated_loop(
        &model,
        &modes,
        &c.piezo,
        c.damping.patches_in_model,
    ))?;
    let mut fit: DampingFit = ctx.check(damping::fit(
        &plant,
        &c.sensor_chain,
        &responses,
        &c.damping,
    ))?;
    fit.mesh_check = finer_mesh_fit(ctx, &model, &modes, &responses)?;
    let tables = damping::fit_tables(&fit, names::fit);
    let magnitude = ctx.check(figure::render_panels(
        names::FIT_MAGNITUDE,
        &damping::magnitude_charts(&fit),
    ))?;
    let ratios = ctx.check(figure::render(
        names::DAMPING_RATIOS,
        &damping::ratio_chart(&fit),
    ))?;
    let summary = DampingSummary {
        alpha1_per_s: fit.params.alpha1_per_s,
        alpha1_sigma: fit.sigma.alpha1_per_s,
        alpha2_s: fit.params.alpha2_s,
        alpha2_sigma: fit.sigma.alpha2_s,
        gain: fit.params.gain,
        gain_sigma: fit.sigma.gain,
        stiffness_scale: fit.params.stiffness_scale,
        stiffness_scale_sigma: fit.sigma.stiffness_scale,
        upper_residual: fit.relative_residual().0,
        upper_residual_sigma: fit.relative_residual().1,
        rms_db: fit.rms_db,
        rms_db_band: fit.rms_db_band,
        bins: fit.bins,
        iterations: fit.iterations,
        converged: fit.converged,
        files: &fit.files,
        peaks: &fit.peaks,
        matching: &fit.matching,
        mesh_check: fit.mesh_check.as_ref(),
    };
    let mut produced = ctx.produce(&fit).json("summary", &summary);
    if !fit.converged {
        let undetermined = fit.undetermined();
        let why = if undetermined.is_empty() {
            "every parameter is determined by the data, so the cap stopped it: \
             raise damping.max_iterations"
                .to_owned()
        } else {
            let named: Vec<String> = undetermined
                .iter()
                .map(|(name, r)| format!("{name} (±{:.0} %)", 100.0 * r))
                .collect();
            format!(
                "the peaks do not determine {}: widen damping.band_hz, fit another \
                 measurement, or fix the frequencies (damping.frequencies)",
                named.join(", ")
            )
        };
        produced = produced.warn(format!(
            "the damping fit did not converge in {} iteration{} (damping.max_iterations; \
             RMS {:.2} dB on {} bins; α1 = {:.4e} ± {:.1e} 1/s, α2 = {:.4e} ± {:.1e} s): \
             its damping is the last iterate's, not an optimum; {why}",
            fit.iterations,
            if fit.iterations == 1 { "" } else { "s" },
            fit.rms_db,
            fit.bins,
            fit.params.alpha1_per_s,
            fit.sigma.alpha1_per_s,
            fit.params.alpha2_s,
            fit.sigma.alpha2_s,
        ));
    }
    for p in fit.peaks.iter().filter(|p| p.mode.is_none()) {
        produced = produced.warn(format!(
            "the peak at {:.4} Hz in {} has no model mode within 25 % of it \
             (the highest of the {} modes kept is at {:.4} Hz; modal.modes, damping.band_hz): \
             it is not fitted to a mode",
            p.freq_hz,
            p.file,
            plant.modes.len(),
            plant.modes.last().map_or(0.0, |m| m.omega) * fit.params.stiffness_scale.sqrt()
                / (2.0 * std::f64::consts::PI),
        ));
    }
    for t in &tables {
        produced = produced.table(t)?;
    }
    Ok(produced.figure(magnitude).figure(ratios))
}

fn run_duhamel(ctx: &Context) -> Result<Produced> {
    let model: FemModel = ctx.upstream("fem")?;
    let modes: ModalAnalysis = ctx.upstream("modal")?;
    let records = hammer_records(ctx)?;
    let c = ctx.config;
    let cfg = &c.duhamel;
    // The fit's frequencies belong to the modes it was fitted on, so the
    // simulation takes the same ones: with or without the bonded pairs as
    // the damping fit does.
    let (omega, shapes) = ctx.check(stages::beam::piezo::flexible_modes(
        &model,
        &modes,
        &c.piezo,
        c.damping.patches_in_model,
    ))?;
    let fit = match cfg.damping {
        ModalDamping::Fitted => Some(ctx.upstream::<DampingFit>("damping")?.params),
        _ => None,
    };
    let damped = ctx.check(duhamel::damped_modes(&omega, cfg, fit.as_ref()))?;
    let hm = ctx.check(HammerModel::new(&model, &shapes, damped, &c.piezo))?;
    let sims = records
        .iter()
        .map(|r| ctx.check(duhamel::simulate(&hm, r, cfg)))
        .collect::<Result<Vec<_>>>()?;
    // MCAP (and, with `duhamel.history_csv`, CSV) copies up to
    // `duhamel.csv_mcap_max_samples`: a CSV of a million samples is several
    // times the record and past what spreadsheets open; Parquet holds every
    // history whole.
    let formats = |s: &duhamel::Simulation| HistoryFormats {
        mcap: s.time_s.len() <= cfg.csv_mcap_max_samples,
        csv: cfg.history_csv && s.time_s.len() <= cfg.csv_mcap_max_samples,
    };
    let summary: Vec<duhamel::SimulationSummary> = sims
        .iter()
        .map(|s| duhamel::SimulationSummary {
            history_files: formats(s).files(&s.file),
            ..s.summary()
        })
        .collect();
    // The value is the summaries: the histories are in the tables and the
    // figures, which the report embeds as they are (`reads_files`).
    let mut produced = ctx.produce(&summary).json("simulations", &summary);
    for s in &sims {
        let table = s.table(&names::simulation(&s.file));
        let modes = s.contribution_table(&names::modal_contributions(&s.file));
        let formats = formats(s);
        produced = if formats.csv {
            produced.table(&table)?.table(&modes)?
        } else {
            produced.parquet(&table)?.parquet(&modes)?
        };
        if formats.mcap {
            let recording = Recording::of_time_table(&table).ok_or_else(|| Error::Artifact {
                stage: ctx.stage,
                message: format!("{} is not a time table", table.name),
            })?;
            produced = produced.recording(&recording)?;
        }
        let mut figures = vec![
            (names::force(&s.file), s.force_charts()),
            (names::tip(&s.file), s.tip_charts(cfg.figure_s)),
            (
                names::modal_contributions(&s.file),
                vec![s.contribution_chart(cfg.figure_s)],
            ),
        ];
        for (column, chart) in s.comparison_charts(cfg.figure_s) {
            figures.push((names::recorded_response(&column, &s.file), vec![chart]));
        }
        for (fig, panels) in &figures {
            produced = produced.figure(ctx.check(figure::render_panels(fig, panels))?);
        }
    }
    Ok(produced)
}

/// Which copies beside Parquet [`run_duhamel`] writes of a simulation's
/// histories.
struct HistoryFormats {
    mcap: bool,
    csv: bool,
}

impl HistoryFormats {
    /// The files the histories of the record `file` are written to.
    fn files(&self, file: &str) -> Vec<String> {
        let (sim, modes) = (names::simulation(file), names::modal_contributions(file));
        let mut files = vec![format!("{sim}.parquet"), format!("{modes}.parquet")];
        if self.csv {
            files.extend([format!("{sim}.csv"), format!("{modes}.csv")]);
        }
        if self.mcap {
            files.push(format!("{sim}.mcap"));
        }
        files
    }
}

/// What `results/model/` says about the exported matrices.
#[derive(serde::Serialize)]
struct ModelSummary {
    coordinates: &'static str,
    units: &'static str,
    modes: usize,
    pairs: usize,
    loop_scale: f64,
    /// γ0 = λmax(B0ᵀD⁻¹B0), loop units.
    open_loop_bound: f64,
    frequencies_hz: Vec<f64>,
    damping_ratios: Vec<f64>,
}

fn run_model(ctx: &Context) -> Result<Produced> {
    let fit: DampingFit = ctx.upstream("damping")?;
    let (l, scale) = ctx.check(design::fitted_loop(
        &fit.plant,
        &fit.params,
        &ctx.config.sensor_chain,
    ))?;
    // M = I, K and D diagonal: their diagonals are the whole content, and
    // dense n×n copies would be 216 MB at 3000 elements with every mode.
    let (k, d) = l.diagonals();
    let mat = ctx.check(stages::output::export::mat(
        "the damped beam loop in modal coordinates and loop units (beam-hinf pipeline)",
        &[("K_diag", &k), ("D_diag", &d), ("B0", &l.input)],
    ))?;
    let summary = ModelSummary {
        coordinates: "modal (mass-normalised): M = I, K = diag(K_diag) = diag(ω²), D = diag(D_diag) = diag(2ζω)",
        units: "B0 in √(loop units): T(s) = B0ᵀ s (M s² + D s + K)⁻¹ B0 is sensor volts (through the differentiator) per drive volt",
        modes: l.modes.len(),
        pairs: l.pairs(),
        loop_scale: scale,
        open_loop_bound: ctx.check(
            l.bound_matrix()
                .and_then(|s| stages::control::hinf::hinf_bound(s.as_ref())),
        )?,
        frequencies_hz: l
            .modes
            .iter()
            .map(|m| m.omega / (2.0 * std::f64::consts::PI))
            .collect(),
        damping_ratios: l.modes.iter().map(|m| m.zeta).collect(),
    };
    Ok(ctx
        .produce(&(l.clone(), scale))
        .file("K_diag.npy", stages::output::export::npy(&k))
        .file("D_diag.npy", stages::output::export::npy(&d))
        .file("B0.npy", stages::output::export::npy(&l.input))
        .file("model.mat", mat)
        .json("summary", &summary))
}

fn run_gains(ctx: &Context) -> Result<Produced> {
    let (l, scale): (ModalLoop, f64) = ctx.upstream("model")?;
    let gains = ctx.check(design::design(l, scale, &ctx.config.gains))?;
    let matrices: Vec<_> = gains
        .designs
        .iter()
        .map(|d| {
            serde_json::json!({
                "gamma": d.gamma,
                "request": d.request,
                "feedback_needed": d.feedback_needed,
                "gain": stages::output::export::rows(&d.gain),
                "bound": d.bound,
                "true_norm": d.true_norm.value,
                "true_norm_upper": d.true_norm.upper,
                "reference_norm": d.reference_norm,
                "peak_rad_s": d.true_norm.peak_rad_s,
                "tightness": d.true_norm.value / d.bound,
            })
        })
        .collect();
    let detail = serde_json::json!({
        "open_loop": {
            "bound": gains.open_loop_bound,
            "true_norm": gains.open_loop_norm.value,
            "reference_norm": gains.open_loop_reference,
            "peak_rad_s": gains.open_loop_norm.peak_rad_s,
        },
        "loop_scale": gains.loop_scale,
        "designs": matrices,
    });
    Ok(ctx
        .produce(&gains)
        .table(&gains.table())?
        .json("gains", &detail)
        .json("summary", &gains.rows()))
}

fn run_closed_loop(ctx: &Context) -> Result<Produced> {
    let gains: design::Gains = ctx.upstream("gains")?;
    let c = ctx.config;
    let loops = ctx.check(closed_loop::closed_loops(
        &gains,
        &c.sensor_chain,
        &c.closed_loop,
    ))?;
    let checks: Vec<_> = loops
        .designs
        .iter()
        .map(|d| {
            serde_json::json!({
                "gamma": d.gamma,
                "bound": d.bound,
                "true_norm": d.true_norm,
                "through_chain": d.chain,
            })
        })
        .collect();
    let mut produced = ctx.produce(&loops);
    for d in &loops.designs {
        if let Some(chain) = d.chain.as_ref().filter(|c| !c.stable) {
            produced = produced.warn(unstable_through_chain(
                &format!("the static gain for γ = {}", d.gamma),
                chain,
            ));
        }
    }
    let mut produced = produced
        .table(&loops.table())?
        .json("closed_loop", &checks)
        .figure(ctx.check(figure::render(names::CLOSED_LOOPS, &loops.overview()))?);
    for (i, d) in loops.designs.iter().enumerate() {
        let name = names::closed_loop(d.gamma);
        produced = produced.figure(ctx.check(figure::render(&name, &loops.chart(i)))?);
    }
    Ok(produced)
}

fn run_dynamic(ctx: &Context) -> Result<Produced> {
    let c = ctx.config;
    if !c.dynamic.enabled {
        return Ok(ctx
            .produce(&None::<dynamic::ControllerComparison>)
            .json("summary", &serde_json::json!({ "enabled": false })));
    }
    let gains: design::Gains = ctx.upstream("gains")?;
    let cmp = ctx.check(dynamic::compare(
        &gains,
        &c.dynamic,
        &c.closed_loop,
        &c.sensor_chain,
    ))?;
    let (k, opt) = (&cmp.suboptimal.controller, &cmp.optimal.controller);
    let mat = ctx.check(stages::output::export::mat(
        "the dynamic H-infinity controllers: x' = AK x + BK y, u = CK x, loop units (beam-hinf pipeline)",
        &[
            ("AK", &k.a),
            ("BK", &k.b),
            ("CK", &k.c),
            ("AK_optimal", &opt.a),
            ("BK_optimal", &opt.b),
            ("CK_optimal", &opt.c),
        ],
    ))?;
    let design = |d: &dynamic::DynamicDesign| {
        serde_json::json!({
            "gamma": d.controller.gamma,
            "order": d.controller.a.nrows(),
            "true_norm": d.true_norm.value,
            "true_norm_upper": d.true_norm.upper,
            "peak_rad_s": d.true_norm.peak_rad_s,
            "spillover": d.spillover,
            "spillover_excluded": d.spillover < 1.0,
            "through_chain": d.through_chain,
        })
    };
    let summary = serde_json::json!({
        "enabled": true,
        "gamma": cmp.gamma,
        "request": cmp.request,
        "rho": cmp.rho,
        "epsilon": cmp.epsilon,
        "design_modes": cmp.truncation.kept,
        "model_modes": cmp.truncation.of,
        "dropped_norm": cmp.truncation.dropped_norm,
        "static": {
            "gain": stages::output::export::rows(&cmp.static_gain),
            "true_norm": cmp.static_norm.value,
            "peak_rad_s": cmp.static_norm.peak_rad_s,
            "through_chain": cmp.static_through_chain,
        },
        "dynamic": design(&cmp.suboptimal),
        "optimal": design(&cmp.optimal),
    });
    let fig = ctx.check(figure::render(names::DYNAMIC_COMPARISON, &cmp.chart()))?;
    let mut produced = ctx.produce(&Some(&cmp));
    let checks = [
        ("the static gain", cmp.static_through_chain.as_ref()),
        (
            "the central dynamic controller",
            cmp.suboptimal.through_chain.as_ref(),
        ),
        (
            "the optimal dynamic controller",
            cmp.optimal.through_chain.as_ref(),
        ),
    ];
    for (what, chain) in checks {
        if let Some(chain) = chain.filter(|c| !c.stable) {
            let what = format!("{what} for γ = {:.4}", cmp.gamma);
            produced = produced.warn(unstable_through_chain(&what, chain));
        }
    }
    for (what, d) in [("central", &cmp.suboptimal), ("optimal", &cmp.optimal)] {
        if d.spillover >= 1.0 {
            produced = produced.warn(format!(
                "the {what} dynamic controller's spillover product is {:.3} ≥ 1: the \
                 small-gain test cannot rule out destabilising the {} modes left out of \
                 its design (raise dynamic.modes)",
                d.spillover,
                cmp.truncation.of - cmp.truncation.kept
            ));
        }
    }
    Ok(produced
        .table(&cmp.table())?
        .json("summary", &summary)
        .file("controller.mat", mat)
        .figure(fig))
}

/// The warning for a design whose loop through the sensor chain is unstable.
fn unstable_through_chain(what: &str, chain: &stages::control::hinf::chain::ChainCheck) -> String {
    format!(
        "{what} is unstable through the sensor chain ({} closed-loop poles in the right \
         half plane, gain margin {}): the lab must not apply it",
        chain.unstable_poles,
        chain
            .gain_margin
            .map_or_else(|| "none".to_owned(), |m| format!("{m:.3}"))
    )
}

fn run_placement(ctx: &Context) -> Result<Produced> {
    let model: FemModel = ctx.upstream("fem")?;
    let modes: ModalAnalysis = ctx.upstream("modal")?;
    let fit: DampingFit = ctx.upstream("damping")?;
    let damping = stages::dynamics::RayleighDamping {
        alpha1_per_s: fit.params.alpha1_per_s,
        alpha2_s: fit.params.alpha2_s,
    };
    let c = ctx.config;
    let p = ctx.check(stages::control::placement::sweep(
        &model,
        &modes,
        &c.piezo,
        &damping,
        &c.placement,
    ))?;
    let summary = serde_json::json!({
        "best_centre_m": p.peaks.first().map(|q| q.0),
        "peaks": p.peaks.iter().take(5).map(|q| serde_json::json!({"centre_m": q.0, "trace": q.1})).collect::<Vec<_>>(),
        "modes": p.frequencies_hz.len(),
        "patch_length_m": p.patch_length_m,
    });
    let fig = ctx.check(figure::render(names::GRAMIAN_TRACE, &p.chart()))?;
    Ok(ctx
        .produce(&p)
        .table(&p.table())?
        .json("placement", &summary)
        .figure(fig))
}

fn run_validate(ctx: &Context) -> Result<Produced> {
    let (l, _scale): (ModalLoop, f64) = ctx.upstream("model")?;
    let responses: Vec<response::FrequencyResponse> = ctx.upstream("response")?;
    let c = ctx.config;
    let v = ctx.check(stages::fitting::validate::validate(
        &l,
        &c.sensor_chain,
        &responses,
        c.gains.reductions.first().copied(),
    ))?;
    let summary: Vec<_> = v
        .measurements
        .iter()
        .map(|m| {
            serde_json::json!({
                "file": m.file,
                "role": m.role,
                "gain": m.gain,
                "rms_db": m.rms_db,
                "rms_db_peaks": m.rms_db_peaks,
                "open_loop_file": m.open_loop_file,
                "peaks": m.peaks,
                "hinf_reduction_measured": m.hinf_reduction_measured,
                "hinf_reduction_predicted": m.hinf_reduction_predicted,
                "hinf_reduction_asked": (m.role == response::Role::ClosedLoop).then_some(v.reduction_asked).flatten(),
            })
        })
        .collect();
    let mut produced = ctx.produce(&v).json("summary", &summary);
    for m in &v.measurements {
        let name = names::validation(&m.file);
        produced = produced
            .table(&m.table(&name))?
            .figure(ctx.check(figure::render(&name, &m.chart()))?);
    }
    Ok(produced)
}

/// The SVG figures of the stages the report reads files of, as they
/// published them.
fn stage_figures(ctx: &Context) -> Result<stages::output::report::StageFigures> {
    let mut figures = stages::output::report::StageFigures::default();
    for (stage, file) in ctx.files.keys() {
        let Some(name) = file.strip_suffix(".svg") else {
            continue;
        };
        let svg = String::from_utf8(ctx.file(stage, file)?).map_err(|e| Error::Artifact {
            stage: ctx.stage,
            message: format!("{stage}/{file} is not UTF-8: {e}"),
        })?;
        figures.insert(stage, name, svg);
    }
    Ok(figures)
}

fn run_report(ctx: &Context) -> Result<Produced> {
    use stages::output::report::{self, ReportInput};
    let model: FemModel = ctx.upstream("fem")?;
    let modes: ModalAnalysis = ctx.upstream("modal")?;
    let placement: stages::control::placement::Placement = ctx.upstream("placement")?;
    let sims: Vec<duhamel::SimulationSummary> = ctx.upstream("duhamel")?;
    let figures = stage_figures(ctx)?;
    let fit: DampingFit = ctx.upstream("damping")?;
    let gains: design::Gains = ctx.upstream("gains")?;
    let loops: closed_loop::ClosedLoops = ctx.upstream("closed_loop")?;
    let validations: stages::fitting::validate::Validations = ctx.upstream("validate")?;
    let comparison: Option<dynamic::ControllerComparison> = ctx.upstream("dynamic")?;
    let r = ctx.check(report::build(&ReportInput {
        config_hash: &ctx.config_hash,
        model: &model,
        modes: &modes,
        placement: &placement,
        simulations: &sims,
        figures: &figures,
        fit: &fit,
        gains: &gains,
        loops: &loops,
        validations: &validations,
        dynamic: comparison.as_ref(),
        provenance: ctx.provenance().to_vec(),
    }))?;
    let mut produced = ctx
        .produce(&r.figures.len())
        .file("index.html", r.html.into_bytes())
        .file("report.md", r.markdown.into_bytes());
    for f in r.figures {
        produced = produced.file(&format!("figures/{}.svg", f.file), f.svg.into_bytes());
    }
    Ok(produced)
}

/// Every stage, in declaration order.
pub static STAGES: &[Stage] = &[
    Stage {
        name: "fem",
        version: 1,
        about: "cubic B-spline Galerkin model: mass and stiffness matrices (paper §2)",
        upstream: &[],
        reads_files: &[],
        params: &["beam"],
        raw_inputs: no_raw,
        run: run_fem,
    },
    Stage {
        name: "modal",
        version: 2,
        about: "natural frequencies and mode shapes, Table I and Figure 2-4 (paper §3)",
        upstream: &["fem"],
        reads_files: &[],
        params: &["modal"],
        raw_inputs: no_raw,
        run: run_modal,
    },
    Stage {
        name: "hammer",
        version: 2,
        about: "impact-hammer force records from the lab's CSV files (paper §5.3)",
        upstream: &[],
        reads_files: &[],
        params: &["hammer", "beam.length_m"],
        raw_inputs: hammer_files,
        run: run_hammer,
    },
    Stage {
        name: "response",
        version: 1,
        about: "analyzer frequency responses: HP SDF, HP ASCII, UFF 58/58b, CSV (paper §7, §9)",
        upstream: &[],
        reads_files: &[],
        params: &["response"],
        raw_inputs: response_files,
        run: run_response,
    },
    Stage {
        name: "damping",
        version: 7,
        about: "Rayleigh damping fitted to the measured open loop, Figure 7-1 (paper §7)",
        upstream: &["fem", "modal", "response"],
        reads_files: &[],
        params: &["damping", "piezo", "sensor_chain"],
        raw_inputs: no_raw,
        run: run_damping,
    },
    Stage {
        name: "duhamel",
        version: 4,
        about: "hammer tests simulated by exact Duhamel superposition, Figures 5-2 and 5-3 (paper §5-6)",
        upstream: &["fem", "modal", "hammer", "damping"],
        reads_files: &[],
        params: &[
            "duhamel",
            "hammer",
            "beam.length_m",
            "piezo",
            "damping.patches_in_model",
        ],
        raw_inputs: hammer_files,
        run: run_duhamel,
    },
    Stage {
        name: "model",
        version: 2,
        about: "the damped loop of the fit in modal coordinates, exported as .npy and .mat (paper §8)",
        upstream: &["damping"],
        reads_files: &[],
        params: &["sensor_chain"],
        raw_inputs: no_raw,
        run: run_model,
    },
    Stage {
        name: "gains",
        version: 2,
        about: "the H∞ bound, static gains for each γ and the certified true norms (paper §8)",
        upstream: &["model"],
        reads_files: &[],
        params: &["gains"],
        raw_inputs: no_raw,
        run: run_gains,
    },
    Stage {
        name: "closed_loop",
        version: 4,
        about: "closed-loop responses of every design, ideal and through the sensor chain, Figures 8-1..8-3 (paper §8-9)",
        upstream: &["gains"],
        reads_files: &[],
        params: &["closed_loop", "sensor_chain"],
        raw_inputs: no_raw,
        run: run_closed_loop,
    },
    Stage {
        name: "dynamic",
        version: 5,
        about: "the observer-based H∞ controller (DGKF) against the static gain, Figure 8-4 (paper §8.3)",
        upstream: &["gains"],
        reads_files: &[],
        params: &["dynamic", "closed_loop", "sensor_chain"],
        raw_inputs: no_raw,
        run: run_dynamic,
    },
    Stage {
        name: "placement",
        version: 2,
        about: "controllability Gramian trace against the pair's centre, Figure 4-1 (paper §4.2)",
        upstream: &["fem", "modal", "damping"],
        reads_files: &[],
        params: &["placement", "piezo"],
        raw_inputs: no_raw,
        run: run_placement,
    },
    Stage {
        name: "validate",
        version: 2,
        about: "the model closed by the applied gain against every measured response, Figures 9-7 and 9-8 (paper §9)",
        upstream: &["model", "response"],
        reads_files: &[],
        params: &["sensor_chain", "gains.reductions"],
        raw_inputs: no_raw,
        run: run_validate,
    },
    Stage {
        name: "report",
        version: 6,
        about: "the validation report: one self-contained HTML page and its Markdown twin",
        upstream: &[
            "fem",
            "modal",
            "placement",
            "duhamel",
            "damping",
            "gains",
            "closed_loop",
            "dynamic",
            "validate",
        ],
        // Every figure the report shows, as the stages rendered it.
        reads_files: &[
            "modal",
            "placement",
            "duhamel",
            "damping",
            "closed_loop",
            "dynamic",
            "validate",
        ],
        params: &[],
        raw_inputs: no_raw,
        run: run_report,
    },
];
