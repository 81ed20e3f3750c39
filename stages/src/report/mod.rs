//! The `report` stage: one self-contained HTML page (figures inlined as SVG
//! data, no network needed to view it) and its Markdown twin, from the
//! typed results of every stage before it.
//!
//! The figures are the stages' own, embedded as they published them (the
//! engine hands their SVG over as [`StageFigures`]), so the report draws
//! nothing and never reads a file. The page
//! checks its own figures when it loads and records the outcome on its
//! `<body>` (`data-figures="ok 17"` or `"broken 2 of 17"`), which is what
//! the browser test reads.

use crate::beam::fem::FemModel;
use crate::beam::modal::{ModalAnalysis, PAPER_TABLE_I};
use crate::control::chain::ChainCheck;
use crate::control::dynamic::{
    self, ControllerComparison, DesignOrder, DynamicDesign, DynamicStudy, PaperCase,
};
use crate::control::hinf::closed_loop::ClosedLoops;
use crate::control::hinf::design::{Design, Gains, Request};
use crate::control::hinf::summary::margins;
use crate::control::placement::Placement;
use crate::control::target::TargetCheck;
use crate::control::validate::Validations;
use crate::dynamics::duhamel::SimulationSummary;
use crate::error::{Error, Result};
use crate::fitting::damping::DampingFit;
use crate::output::names;
use crate::output::number::Number;
use serde::{Deserialize, Serialize};

mod glance;
mod page;
pub mod sweep;

use glance::Glance;
use std::collections::BTreeMap;

/// Where one stage's result came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub stage: String,
    pub version: u32,
    /// The stage's cache key (a hash of its params, upstream and raw files).
    pub key: String,
    /// Raw file → BLAKE3 hash of its bytes.
    pub raw: Vec<(String, String)>,
    /// What the stage warned of when it computed this result.
    pub warnings: Vec<String>,
}

/// Everything the report shows.
pub struct ReportInput<'a> {
    pub config_hash: &'a str,
    pub model: &'a FemModel,
    pub modes: &'a ModalAnalysis,
    pub placement: &'a Placement,
    pub simulations: &'a [SimulationSummary],
    /// The stages' figures, embedded as they rendered them.
    pub figures: &'a StageFigures,
    /// The damping stage's fit, when the lab's data offered one.
    pub fit: Option<&'a DampingFit>,
    /// Where the design loop's damping came from (`model.damping`).
    pub damping: &'a crate::dynamics::ModalDamping,
    /// The instrument gain an assumed design takes (`model.gain`, or 1).
    pub model_gain: f64,
    pub gains: &'a Gains,
    pub loops: &'a ClosedLoops,
    /// The designs rescaled for the chain.
    pub safe: &'a crate::control::hinf::chain_safe::ChainSafeDesigns,
    pub validations: &'a Validations,
    /// Every design for a real-time target.
    pub export: &'a crate::control::target::discrete::ExportSummary,
    /// Every design on loops sampled from the fit's uncertainties.
    pub uncertainty: Option<&'a crate::control::uncertainty::Uncertainty>,
    /// The dynamic comparison controller, unless `dynamic.enabled` is off.
    pub dynamic: Option<&'a DynamicStudy>,
    /// Every `[[hammer_point]]`'s FRFs.
    pub hammer_frfs: &'a [crate::hammer::PointFrfs],
    /// Their identified modes, when there are points.
    pub identified: Option<&'a crate::fitting::identification::measured::IdentificationSummary>,
    /// The identified modes against the model's, when both ran.
    pub correlation: Option<&'a crate::fitting::correlation::Correlation>,
    pub provenance: Vec<Provenance>,
}

enum Block {
    /// A section: its anchor and its title.
    Heading(&'static str, String),
    Text(String),
    Table(Vec<String>, Vec<Vec<String>>),
    Figure(usize),
    Glance(Glance),
}

/// One figure as a stage published it: the screen SVG, the curves when
/// it has any, and the print forms when they were drawn (`[figures]`).
#[derive(Debug, Clone, Default)]
pub struct StageFigure {
    pub svg: String,
    /// The curves as a gzip member of their JSON
    /// ([`crate::output::figure::gzip`]).
    pub chart: Option<Vec<u8>>,
    pub print: Option<crate::output::figure::PrintForms>,
}

/// The figures the stages published, by stage and name (without the
/// extension).
#[derive(Debug, Default)]
pub struct StageFigures(BTreeMap<(String, String), StageFigure>);

impl StageFigures {
    pub fn insert(&mut self, stage: &str, name: &str, figure: StageFigure) {
        self.0.insert((stage.to_owned(), name.to_owned()), figure);
    }

    fn has(&self, stage: &str, name: &str) -> bool {
        self.0.contains_key(&(stage.to_owned(), name.to_owned()))
    }

    fn get(&self, stage: &str, name: &str) -> Result<&StageFigure> {
        self.0
            .get(&(stage.to_owned(), name.to_owned()))
            .ok_or_else(|| {
                Error::data(
                    &format!("{stage}/{name}.svg"),
                    "the stage's figures",
                    "no such figure",
                    "a figure the stage publishes",
                )
            })
    }
}

/// A figure as the report shows it: its number, caption and anchor, and
/// its files under `figures/` (`<file>.svg`, and `.print.png` and `.pdf`
/// when the stages drew them).
pub struct ReportFigure {
    pub file: String,
    /// "Figure 8-1" where the paper has the figure, a letter after it
    /// when several figures are the paper's one, "Figure R-3" otherwise.
    pub number: String,
    pub caption: String,
    /// The `id` in the page: the file's name with hyphens.
    pub anchor: String,
    /// The paper's number, before numbering.
    paper: Option<String>,
    pub forms: StageFigure,
}

/// The rendered report.
pub struct Report {
    pub html: String,
    pub markdown: String,
    pub figures: Vec<ReportFigure>,
}

impl Report {
    /// The published files: `index.html`, `report.md` and every figure
    /// under `figures/`.
    pub fn files(self) -> Vec<(String, Vec<u8>)> {
        let mut files = vec![
            ("index.html".to_owned(), self.html.into_bytes()),
            ("report.md".to_owned(), self.markdown.into_bytes()),
        ];
        for f in self.figures {
            let stem = format!("figures/{}", f.file);
            files.push((format!("{stem}.svg"), f.forms.svg.into_bytes()));
            if let Some(print) = f.forms.print {
                files.push((format!("{stem}.print.png"), print.png));
                files.push((format!("{stem}.pdf"), print.pdf));
            }
        }
        files
    }
}

/// A design through the real sensor chain, for the tables.
fn chain_text(check: Option<&ChainCheck>) -> String {
    check.map_or("—".to_owned(), |c| match &c.true_norm {
        Some(n) => format!(
            "stable, norm {}, {}",
            g(n.value),
            margins(c.gain_margin, c.phase_margin_deg)
        ),
        None => format!("UNSTABLE ({})", c.stable_below()),
    })
}

/// A number in the report's text: six decimals trimmed, scientific
/// outside `[1e-3, 1e5)`.
fn g(v: f64) -> String {
    const REPORT: Number = Number::decimals(6).plain_in(1e-3, 1e5, 6);
    REPORT.format(v)
}

struct Builder<'a> {
    blocks: Vec<Block>,
    figures: Vec<ReportFigure>,
    published: &'a StageFigures,
}

impl Builder<'_> {
    fn heading(&mut self, id: &'static str, s: &str) {
        self.blocks.push(Block::Heading(id, s.to_owned()));
    }
    fn text(&mut self, s: String) {
        self.blocks.push(Block::Text(s));
    }
    fn table(&mut self, head: &[&str], rows: Vec<Vec<String>>) {
        self.blocks.push(Block::Table(
            head.iter().map(|s| s.to_string()).collect(),
            rows,
        ));
    }
    /// The figure `stage` published as `name`, under `caption`; `paper`
    /// is the paper's figure number when the figure is one of the paper's.
    fn figure(
        &mut self,
        stage: &str,
        name: &str,
        paper: Option<&str>,
        caption: &str,
    ) -> Result<()> {
        let forms = self.published.get(stage, name)?.clone();
        self.figures.push(ReportFigure {
            file: name.to_owned(),
            number: String::new(),
            caption: caption.to_owned(),
            anchor: anchor(name),
            paper: paper.map(str::to_owned),
            forms,
        });
        self.blocks.push(Block::Figure(self.figures.len() - 1));
        Ok(())
    }

    /// Numbers every figure: the paper's number where it has one (with a
    /// letter when several figures share it: three hammer records are
    /// three Figures 5-2), "R-1", "R-2", … in order for the rest.
    fn number_figures(&mut self) {
        let mut shared: BTreeMap<String, usize> = BTreeMap::new();
        for f in &self.figures {
            if let Some(p) = &f.paper {
                *shared.entry(p.clone()).or_default() += 1;
            }
        }
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        let mut own = 0;
        for f in &mut self.figures {
            f.number = match &f.paper {
                Some(p) if shared[p] > 1 => {
                    let k = seen.entry(p.clone()).or_default();
                    *k += 1;
                    format!("Figure {p}{}", letter(*k))
                }
                Some(p) => format!("Figure {p}"),
                None => {
                    own += 1;
                    format!("Figure R-{own}")
                }
            };
        }
    }
}

/// a, b, …, z, aa, ab, …: the k-th (from 1) figure of a shared number.
fn letter(k: usize) -> String {
    let mut k = k;
    let mut out = Vec::new();
    while k > 0 {
        k -= 1;
        out.push(b'a' + (k % 26) as u8);
        k /= 26;
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

/// A page anchor for a file stem: `closed_loop_gamma_1` is
/// `#closed-loop-gamma-1`.
fn anchor(stem: &str) -> String {
    stem.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// Builds the report: the answer first (the glance), then its sections
/// in the paper's order.
pub fn build(r: &ReportInput) -> Result<Report> {
    let mut b = Builder {
        blocks: Vec::new(),
        figures: Vec::new(),
        published: r.figures,
    };
    model(&mut b, r)?;
    placement(&mut b, r)?;
    hammer_tests(&mut b, r)?;
    hammer_frfs(&mut b, r)?;
    damping_fit(&mut b, r)?;
    static_gains(&mut b, r)?;
    dynamic_comparison(&mut b, r)?;
    uncertainty(&mut b, r)?;
    real_time(&mut b, r);
    validation(&mut b, r)?;
    timing(&mut b);
    provenance(&mut b, r);
    b.number_figures();
    let glance = glance::glance(r, &b);
    b.blocks.insert(0, Block::Glance(glance));
    Ok(Report {
        html: page::html(&b),
        markdown: page::markdown(&b),
        figures: b.figures,
    })
}

/// §2–3: the beam, its discretisation and Table I against Euler–Bernoulli.
fn model(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    let beam = &r.model.beam.config;
    b.heading("model", "The model (§2–3)");
    b.text(format!(
        "A {} m × {} m × {} m beam, E = {} Pa, ρ = {} kg/m³, {} cubic B-spline elements, {} degrees of freedom.",
        beam.length_m, beam.width_m, beam.thickness_m, beam.youngs_modulus_pa, beam.density_kg_m3,
        r.model.basis.elements(), r.model.dofs()
    ));
    let exact = crate::beam::analytic::natural_frequencies(&r.model.beam, r.modes.len());
    let paper_applies = r.model.basis.elements() == 20;
    b.table(
        &[
            "mode",
            "ω (rad/s)",
            "Euler–Bernoulli (rad/s)",
            "error",
            "paper Table I (rad/s)",
        ],
        r.modes
            .omega
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                vec![
                    (i + 1).to_string(),
                    g(w),
                    g(exact[i]),
                    format!("{:+.2e}", w / exact[i] - 1.0),
                    if paper_applies {
                        PAPER_TABLE_I.get(i).map_or(String::new(), |&p| g(p))
                    } else {
                        String::new()
                    },
                ]
            })
            .collect(),
    );
    b.figure("modal", names::MODE_SHAPES, Some("2-4"), "Mode shapes")?;
    Ok(())
}

/// §4.2: the Gramian trace along the beam.
fn placement(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    let p = r.placement;
    b.heading("placement", "Placement (§4.2)");
    let second = p.second_pair.map_or(String::new(), |(c, _)| {
        format!(
            " By this additive trace a second pair adds most right beside the first (centred at {:.4} m), at {c:.4} m; the paper chose the next local maximum instead.",
            p.first_centre_m
        )
    });
    b.text(format!(
        "Trace of the controllability Gramian ({} states, `placement.measure`) of the lowest {} modes against the centre of a {:.0} mm pair. Best centres: {}.{second}",
        p.measure.name(),
        p.frequencies_hz.len(),
        1e3 * p.patch_length_m,
        p.peaks
            .iter()
            .take(5)
            .map(|q| format!("{:.4} m", q.0))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    b.figure(
        "placement",
        names::GRAMIAN_TRACE,
        Some("4-1"),
        "Trace of the Gramian against the centre of the pair",
    )?;
    b.figure(
        "placement",
        names::PLACEMENT_MEASURES,
        None,
        "Every measure, each over its largest value: displacement (Figure 4-1), velocity, the full (q, q̇) trace and the energy-weighted one (twice the velocity trace)",
    )?;
    Ok(())
}

/// §5–6: each hammer record, simulated and compared.
fn hammer_tests(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    if r.simulations.is_empty() {
        return Ok(());
    }
    b.heading("hammer-tests", "Hammer tests (§5–6)");
    b.table(
        &[
            "record",
            "onset (s)",
            "peak (N)",
            "second hits",
            "overloaded",
            "tip peak, raw / windowed (mm)",
            "before the impact, RMS (mm)",
            "sensitivity (V/rad)",
            "error, raw / windowed",
        ],
        r.simulations
            .iter()
            .map(|m| {
                let c = m.comparisons.first();
                vec![
                    m.file.clone(),
                    g(m.onset_s),
                    g(m.peak_force_n),
                    m.second_hits.len().to_string(),
                    m.overloaded.to_string(),
                    format!(
                        "{} / {}",
                        g(1e3 * m.tip_peak_m),
                        g(1e3 * m.tip_peak_windowed_m)
                    ),
                    g(1e3 * m.pre_impact_rms_m),
                    c.map_or(String::new(), |c| g(c.windowed.scale)),
                    c.map_or(String::new(), |c| {
                        format!(
                            "{:.2} % / {:.2} %",
                            100.0 * c.raw.relative_error,
                            100.0 * c.windowed.relative_error
                        )
                    }),
                ]
            })
            .collect(),
    );
    for s in r.simulations {
        b.figure(
            "duhamel",
            &names::force(&s.file),
            Some("5-2"),
            &format!("Force from the hammer: {}", s.file),
        )?;
        b.figure(
            "duhamel",
            &names::tip(&s.file),
            Some("5-3"),
            &format!("Simulated tip response: {}", s.file),
        )?;
        for c in &s.comparisons {
            b.figure(
                "duhamel",
                &names::recorded_response(&c.column, &s.file),
                None,
                &format!("{}: {} measured and simulated", s.file, c.column),
            )?;
        }
    }
    Ok(())
}

/// Hammer FRFs point by point, with each hit's screening, and the modes
/// identified from them without the model.
fn hammer_frfs(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    if r.hammer_frfs.is_empty() {
        return Ok(());
    }
    b.heading("hammer-frfs", "Hammer FRFs and modal identification");
    b.table(
        &[
            "point",
            "force at (m)",
            "hits",
            "averaged",
            "left out",
            "lowest / median γ²",
        ],
        r.hammer_frfs
            .iter()
            .map(|p| {
                let s = p.summary();
                let out: Vec<String> = p
                    .hits
                    .iter()
                    .filter(|h| !h.accepted)
                    .map(|h| {
                        let why: Vec<String> = h.rejections.iter().map(|r| r.to_string()).collect();
                        format!("{}: {}", h.record, why.join("; "))
                    })
                    .collect();
                let gamma: Vec<String> = s
                    .coherence
                    .iter()
                    .map(|(_, lo, med)| format!("{lo:.3} / {med:.4}"))
                    .collect();
                vec![
                    s.point.clone(),
                    g(s.impact_m),
                    s.hits.to_string(),
                    s.accepted.to_string(),
                    if out.is_empty() {
                        "—".into()
                    } else {
                        out.join("; ")
                    },
                    gamma.join(", "),
                ]
            })
            .collect(),
    );
    for p in r.hammer_frfs {
        b.figure(
            "frf",
            &names::frf(&p.point),
            None,
            &format!("{}: magnitude, phase and coherence", p.point),
        )?;
    }
    if let Some(id) = r.identified {
        b.text(format!(
            "pLSCF over orders 1–{} on {}–{} Hz, with the exponential window's {} 1/s taken out of every damping ratio; no beam model is used.",
            id.max_order, g(id.band_hz[0]), g(id.band_hz[1]), g(id.window_decay_per_s)
        ));
        identified_beside_model(b, id, r.correlation)?;
        b.figure(
            "modal_id",
            names::STABILISATION,
            None,
            "Stabilisation diagram over the FRFs' sum",
        )?;
        b.figure(
            "modal_id",
            names::SYNTHESIS,
            None,
            "Synthesised (LSFD) over measured FRFs",
        )?;
    }
    Ok(())
}

/// Each identified mode beside the model mode it pairs with (stage
/// `correlation`): their shapes' MAC, the Galerkin model's frequency and
/// the damping fit's; or why there is no model to compare with.
fn identified_beside_model(
    b: &mut Builder<'_>,
    id: &crate::fitting::identification::measured::IdentificationSummary,
    correlation: Option<&crate::fitting::correlation::Correlation>,
) -> Result<()> {
    let Some(c) = correlation else {
        b.table(
            &["mode", "identified (Hz)", "identified ζ"],
            id.modes
                .iter()
                .map(|m| {
                    vec![
                        m.mode.to_string(),
                        g(m.found.frequency_hz),
                        g(m.found.damping_ratio),
                    ]
                })
                .collect(),
        );
        return Ok(());
    };
    let opt = |v: Option<f64>| v.map_or("—".to_owned(), g);
    b.table(
        &[
            "mode",
            "identified (Hz)",
            "identified ζ",
            "model mode",
            "MAC",
            "model (Hz)",
            "fit (Hz)",
            "fit's Rayleigh ζ",
        ],
        c.pairs
            .iter()
            .map(|p| {
                vec![
                    p.identified.to_string(),
                    g(p.frequency_hz),
                    g(p.damping_ratio),
                    p.model_mode
                        .map_or("none within 25 %".to_owned(), |m| m.to_string()),
                    opt(p.mac),
                    opt(p.model_hz),
                    opt(p.fitted_hz),
                    opt(p.fitted_zeta),
                ]
            })
            .collect(),
    );
    if !c.mac.is_empty() {
        b.figure(
            "correlation",
            names::MAC,
            None,
            &format!(
                "MAC of the identified shapes against the model's over the {} points",
                c.points.len()
            ),
        )?;
    }
    Ok(())
}

/// §7: the fitted Rayleigh damping, its peaks and figures, and the
/// damping the design assumes instead, when it does.
fn damping_fit(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    b.heading("damping-fit", "Damping fit (§7)");
    if let Some(assumed) = assumed_damping(r.damping) {
        b.text(format!(
            "The loop is designed on assumed damping (`model.damping`, as the paper's §8.3 does): {assumed}, on the model's own frequencies, with an instrument gain of {} (`model.gain`).{}",
            g(r.model_gain),
            if r.fit.is_some() { " The fit below is shown for comparison; the design does not use it." } else { " No measurement was fitted: the inventory has none yet." }
        ));
    }
    let Some(f) = r.fit else {
        return Ok(());
    };
    b.text(format!(
        "α1 = {} ± {} 1/s, α2 = {} ± {} s, instrument gain {} ± {}, stiffness scale {} ± {}; RMS error {:.3} dB on the {} fitted bins ({:.3} dB over the band; the paper: 5.03 dB), {} iterations{}.",
        g(f.params.rayleigh.alpha1_per_s), g(f.sigma.rayleigh.alpha1_per_s), g(f.params.rayleigh.alpha2_s), g(f.sigma.rayleigh.alpha2_s),
        g(f.params.gain), g(f.sigma.gain), g(f.params.stiffness_scale), g(f.sigma.stiffness_scale),
        f.rms_db, f.bins, f.rms_db_band, f.iterations, if f.converged { "" } else { " (not converged)" }
    ));
    if let (Some(gh), Some(sigma)) = (f.params.point_gain, f.sigma.point_gain) {
        b.text(format!(
            "Hammer FRFs are fitted with the loop's coefficients: their gain over the model's point FRFs is {} ± {} (1 on a calibrated rig whose model has the right mass).",
            g(gh), g(sigma),
        ));
    }
    if let Some(modes_only) = f.rms_db_band_modes_only {
        let (r, sigma) = f.relative_residual();
        b.text(format!(
            "Upper residual (damping.upper_residual, as in LSFD): R = {} ± {} of the model's static compliance. It absorbs what the model's modes above the band get wrong (a collocated loop's modal sum converges slowly, and a coarse mesh's high modes move the in-band anti-resonances): with it set to zero at the fitted parameters the band's RMS error would be {:.3} dB instead of {:.3} dB. The design keeps the modes only; the validation below closes the loop with the residual.",
            g(r), g(sigma), modes_only, f.rms_db_band,
        ));
    }
    if let Some(mc) = &f.mesh_check {
        b.text(format!(
            "The mesh's share: the same fit on {} elements has an RMS error of {:.3} dB on its fitted bins ({:.3} dB over the band) against {:.3} dB ({:.3} dB) here, with α1 = {} 1/s and α2 = {} s; what remains there is the damping model's and the data's.",
            mc.elements, mc.rms_db, mc.rms_db_band, f.rms_db, f.rms_db_band,
            g(mc.alpha1_per_s), g(mc.alpha2_s),
        ));
    }
    let m = &f.matching;
    b.text(format!(
        "Peaks matched to modes {} (modes {}): measured frequencies {} × the model's, matched peaks within {:.2} % RMS of that scale.",
        if m.pinned { "as pinned by damping.peak_modes" } else { "as a whole, by the pattern of their frequencies" },
        m.modes.iter().map(|v| v.map_or("—".into(), |i| i.to_string())).collect::<Vec<_>>().join(", "),
        g(m.frequency_scale),
        100.0 * m.spread,
    ));
    b.table(
        &["file", "peak (Hz)", "mode", "ζ half-power", "ζ Rayleigh"],
        f.peaks
            .iter()
            .map(|p| {
                vec![
                    p.file.clone(),
                    g(p.freq_hz),
                    p.mode.map_or("none within 25 %".into(), |m| m.to_string()),
                    p.zeta_half_power.map_or("—".into(), g),
                    p.zeta_rayleigh.map_or("—".into(), g),
                ]
            })
            .collect(),
    );
    b.figure(
        "damping",
        names::FIT_MAGNITUDE,
        Some("7-1"),
        "Measured and computed frequency response",
    )?;
    b.figure(
        "damping",
        names::DAMPING_RATIOS,
        None,
        "Damping ratio per mode",
    )?;
    Ok(())
}

/// What an assumed `model.damping` says, for the report; None when the
/// damping is the fit's.
fn assumed_damping(d: &crate::dynamics::ModalDamping) -> Option<String> {
    use crate::dynamics::ModalDamping;
    match d {
        ModalDamping::Fitted => None,
        ModalDamping::Undamped => Some("none".to_owned()),
        ModalDamping::Rayleigh(r) => Some(format!(
            "Rayleigh, α1 = {} 1/s, α2 = {} s",
            g(r.alpha1_per_s),
            g(r.alpha2_s)
        )),
        ModalDamping::Ratios(z) => Some(format!(
            "modal damping ratios {}",
            z.iter().map(|&v| g(v)).collect::<Vec<_>>().join(", ")
        )),
    }
}

/// §8: the bound, the static gains and their true norms.
fn static_gains(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    let gs = r.gains;
    b.heading("static-gains", "Static H∞ gains (§8)");
    b.text(format!(
        "Loop units: {} (model × {}). Open loop: bound γ0 = {}, true norm {} at {} rad/s.",
        if assumed_damping(r.damping).is_some() {
            "the model's sensor output through the differentiator per drive volt, times `model.gain`"
        } else {
            "sensor volts through the differentiator per drive volt"
        },
        g(gs.loop_scale), g(gs.open_loop_bound), g(gs.open_loop_norm.value), g(gs.open_loop_norm.peak_rad_s)
    ));
    b.table(
        &[
            "γ",
            "asked as",
            "G",
            "bound",
            "true norm",
            "true/bound",
            "peak (rad/s)",
            "through the chain",
        ],
        gs.designs
            .iter()
            .zip(&r.loops.designs)
            .map(|(d, l)| {
                let chain = chain_text(l.chain.as_ref());
                vec![
                    g(d.gamma),
                    match d.request {
                        Request::Gamma(_) => "γ".into(),
                        Request::Reduction(x) => format!("{:.0} % reduction", 100.0 * x),
                    },
                    if d.feedback_needed {
                        gain_entries(d, 1.0)
                    } else {
                        "0 (none needed)".into()
                    },
                    g(d.bound),
                    g(d.true_norm.value),
                    format!("{:.4}", d.true_norm.value / d.bound),
                    g(d.true_norm.peak_rad_s),
                    chain,
                ]
            })
            .collect(),
    );
    chain_safe_table(b, r);
    // One trade-off figure per gain direction, numbered from the first.
    let mut i = 0;
    while b.published.has("chain_safe", &names::trade_off(i)) {
        b.figure(
            "chain_safe",
            &names::trade_off(i),
            None,
            "The static gain through the sensor chain: true norm against the gain applied, with the margin limits and the chain-safe choice",
        )?;
        i += 1;
    }
    b.figure(
        "closed_loop",
        names::CLOSED_LOOPS,
        None,
        "Open and closed loops",
    )?;
    for d in &r.loops.designs {
        b.figure(
            "closed_loop",
            &names::closed_loop(d.gamma),
            paper_closed_loop(d.gamma),
            &format!("Closed-loop frequency response, γ = {}", g(d.gamma)),
        )?;
    }
    Ok(())
}

/// The paper's number for a closed loop at `gamma`: its Figures 8-1 to
/// 8-3 are γ = 10, 1 and 0.1 (§8.3's text; the caption of 8-3 says 0.01,
/// a slip: Table II's bound for that design is 0.1).
fn paper_closed_loop(gamma: f64) -> Option<&'static str> {
    [(10.0, "8-1"), (1.0, "8-2"), (0.1, "8-3")]
        .into_iter()
        .find(|&(p, _)| (gamma - p).abs() <= 1e-9 * p)
        .map(|(_, n)| n)
}

/// A design's gain times `scale`, its entries row by row.
fn gain_entries(d: &Design, scale: f64) -> String {
    let entries: Vec<String> = (0..d.gain.nrows())
        .flat_map(|i| (0..d.gain.ncols()).map(move |j| (i, j)))
        .map(|(i, j)| g(scale * d.gain[(i, j)]))
        .collect();
    entries.join(" ")
}

/// What each design's direction achieves through the real chain: the
/// rescaled gain of least true norm there that keeps the required margins.
fn chain_safe_table(b: &mut Builder<'_>, r: &ReportInput) {
    let searched = r.safe.designs.iter().any(|d| d.chain_safe.is_some());
    let Some(open_norm) = r.safe.open_through_chain_norm.filter(|_| searched) else {
        return;
    };
    let req = r.safe.required;
    b.text(format!(
        "Through the sensor chain (open loop's true norm there {}), each design's gain rescaled to the least true norm that keeps a gain margin of {} and a phase margin of {}°: what a lab can apply.",
        g(open_norm),
        g(req.gain),
        g(req.phase_deg)
    ));
    let row = |(d, l): (&Design, &crate::control::hinf::chain_safe::SafeDesign)| {
        let asked = match d.request {
            Request::Gamma(_) => format!("γ = {}", g(d.gamma)),
            Request::Reduction(x) => format!("{:.0} % reduction (γ = {})", 100.0 * x, g(d.gamma)),
        };
        match &l.chain_safe {
            _ if !d.feedback_needed => {
                let mut none = vec![asked, "—".into(), "0 (none needed)".into()];
                none.extend(["—", "—", "—"].map(String::from));
                none
            }
            Some(s) => vec![
                asked,
                g(s.scale),
                gain_entries(d, s.scale),
                g(s.true_norm.value),
                format!("{:.1} %", 100.0 * s.reduction),
                margins(s.gain_margin, s.phase_margin_deg),
            ],
            None => vec![
                asked,
                "—".into(),
                "—".into(),
                "—".into(),
                "—".into(),
                "no scale keeps the margins".into(),
            ],
        }
    };
    b.table(
        &[
            "design",
            "scale on G",
            "G applied",
            "true norm through the chain",
            "reduction",
            "margins",
        ],
        r.gains
            .designs
            .iter()
            .zip(&r.safe.designs)
            .map(row)
            .collect(),
    );
}

/// §8.3: the static gain beside the dynamic controllers.
fn dynamic_comparison(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    b.heading(
        "dynamic-comparison",
        "Static against dynamic H∞ control (§8.3)",
    );
    let Some(study) = r.dynamic else {
        b.text("Not designed: the config sets dynamic.enabled = false.".into());
        return Ok(());
    };
    comparison(b, &study.comparison);
    b.figure(
        "dynamic",
        names::DYNAMIC_COMPARISON,
        Some("8-4"),
        "Magnitude with the dynamic and the static controllers",
    )?;
    if b.published.has("dynamic", names::DYNAMIC_TRADE_OFF) {
        b.figure(
            "dynamic",
            names::DYNAMIC_TRADE_OFF,
            None,
            "The dynamic controllers through the sensor chain: true norm against a scale on their output, with the margin limits",
        )?;
    }
    match &study.paper {
        None => {}
        Some(PaperCase::Designed(c)) => {
            b.text(format!(
                "The paper's own comparison (Table III, Figure 8-4), at its γ = {} with ρ = ε = {} of the open loop's norm (the weights at which this loop admits that γ), beside the configured one above:",
                g(dynamic::PAPER_GAMMA), g(dynamic::PAPER_WEIGHT)
            ));
            comparison(b, c);
        }
        Some(PaperCase::Refused(why)) => b.text(format!(
            "The paper's own comparison (γ = {}, ρ = ε = {} of the open loop's norm) is refused on this loop: {why}",
            g(dynamic::PAPER_GAMMA), g(dynamic::PAPER_WEIGHT)
        )),
    }
    Ok(())
}

/// One comparison's settings and its table of controllers.
fn comparison(b: &mut Builder<'_>, c: &ControllerComparison) {
    let t = &c.truncation;
    b.text(format!(
        "The observer-based (DGKF) controller for the generalized plant with the disturbance at the actuator, z = [ẏ; ρu], y = ẏ + εw₂, ρ = {} and ε = {} (loop units; {} and {} of the open loop's norm). Design model: the lowest {} of {} modes{}; the dropped modes' norm ‖G − G_r‖∞ is {} ({} of the open loop's). The γ-iteration's optimum is γ* = {}; {} Every true norm is of the full model's closed loop.",
        g(c.rho),
        g(c.epsilon),
        g(c.rho / c.open_norm),
        g(c.epsilon / c.open_norm),
        t.kept,
        t.of,
        match c.order {
            DesignOrder::Auto => " (the fewest whose small-gain products are below 1)",
            DesignOrder::Modes(_) => "",
        },
        g(t.dropped_norm),
        g(t.dropped_norm / c.open_norm),
        g(c.gamma_star),
        if c.optimal_margin > 0.0 {
            format!(
                "the optimal controller is designed {} % above it, where I − YX/γ² is better conditioned than at γ* (conditioning: the condition number of that matrix).",
                g(100.0 * c.optimal_margin)
            )
        } else {
            "the optimal controller is the iteration's own, at γ*, where I − YX/γ² is nearly singular (conditioning: its condition number).".to_owned()
        },
    ));
    let spill = |s: f64| {
        if s < 1.0 {
            format!("{s:.3} (no spillover possible)")
        } else {
            format!("{s:.3} (not excluded; stable by direct check)")
        }
    };
    let dynamic_row = |name: String, d: &DynamicDesign| {
        vec![
            name,
            g(d.controller.gamma),
            d.controller.a.nrows().to_string(),
            g(d.true_norm.value),
            g(d.true_norm.peak_rad_s),
            spill(d.spillover),
            match d.controller.conditioning {
                k if k < 1e4 => format!("{k:.1}"),
                k => format!("{k:.2e}"),
            },
            chain_text(d.through_chain.as_ref()),
        ]
    };
    b.table(
        &[
            "controller",
            "γ",
            "order",
            "true norm",
            "peak (rad/s)",
            "small-gain product",
            "conditioning",
            "through the chain",
        ],
        vec![
            vec![
                "static gain (8.11)".into(),
                g(c.gamma),
                "0".into(),
                g(c.static_norm.value),
                g(c.static_norm.peak_rad_s),
                "—".into(),
                "—".into(),
                chain_text(c.static_through_chain.as_ref()),
            ],
            dynamic_row("dynamic, central".into(), &c.suboptimal),
            dynamic_row(
                format!("dynamic, optimal ({})", c.optimum_label()),
                &c.optimal,
            ),
        ]
        .into_iter()
        .chain(c.chain_aware.as_ref().map(|a| {
            vec![
                format!(
                    "dynamic, designed through the chain{} ({} % above its γ* = {})",
                    a.held_for.map_or(String::new(), |h| format!(
                        " and the target's hold and {} sample(s) of delay at {} Hz (Padé order {})",
                        h.delay_samples,
                        g(h.sample_rate_hz),
                        h.pade_order
                    )),
                    g(100.0 * c.optimal_margin),
                    g(a.gamma_star)
                ),
                g(a.controller.gamma),
                a.controller.a.nrows().to_string(),
                "—".into(),
                "—".into(),
                "—".into(),
                format!("{:.1}", a.controller.conditioning),
                chain_text(Some(&a.through_chain)),
            ]
        }))
        .collect(),
    );
}

/// Every design on loops sampled from the fit's uncertainties.
fn uncertainty(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    let Some(u) = r.uncertainty else {
        return Ok(());
    };
    b.heading("uncertainty", "Under the fit's uncertainty");
    b.text(format!(
        "Each design applied unchanged to {} loops drawn from the damping fit's estimate (α1, α2, the instrument gain and the frequency factors, jointly lognormal with the fit's covariance s²(JᵀJ)⁻¹, which the damping summary publishes; seed {}), through the sensor chain; each sampled loop's norm is certified to {:e} relative (the nominal ones to {:e}). A design stable on the nominal loop but in fewer than {} % of the samples is stable on the nominal model only.",
        u.samples,
        u.seed,
        u.resolution,
        crate::control::norm::TOLERANCE,
        g(100.0 * u.min_probability)
    ));
    let opt = |v: Option<f64>| v.map_or("—".to_owned(), g);
    b.table(
        &[
            "design",
            "nominal norm",
            "P(stable)",
            "median norm",
            "95th percentile",
            "",
        ],
        u.designs
            .iter()
            .map(|d| {
                vec![
                    d.design.clone(),
                    d.nominal_norm.map_or("unstable".to_owned(), g),
                    format!("{:.1} %", 100.0 * d.probability_stable),
                    opt(d.median_norm),
                    opt(d.p95_norm),
                    if d.nominal_only {
                        "**stable on the nominal model only**".to_owned()
                    } else {
                        String::new()
                    },
                ]
            })
            .collect(),
    );
    b.figure(
        "uncertainty",
        names::UNCERTAINTY,
        None,
        "The true norm through the chain over the sampled loops: the share of the samples stable at or below each norm",
    )
}

/// The designs at the real-time target's sample rate, each checked there.
fn real_time(b: &mut Builder<'_>, r: &ReportInput) {
    let e = r.export;
    b.heading("real-time", "On a real-time target");
    b.text(format!(
        "`export/controllers.h` (C arrays, no code) and `export/controllers.json` hold every design at {} Hz (`export.sample_rate_hz`): the {} static gains (each chain-safe gain followed by its target-safe rescaling: the scale on it of least norm on the target among those that keep the required margins there), and each dynamic controller discretised by Tustin's rule as parallel second-order sections, each prewarped at its own pole's frequency or at the loop's gain crossover, whichever departs less. Each is checked on the target: the whole modal plant and the sensor chain sampled by the zero-order hold, the drive {} sample(s) after the measurement it is computed from (`export.delay_samples`), closed by exactly the exported coefficients. Between samples nothing is checked.",
        g(e.sample_rate_hz), e.gains.len(), e.delay_samples
    ));
    let opt =
        |v: Option<f64>, unit: &str| v.map_or("—".to_owned(), |x| format!("{}{unit}", g(x)));
    let on_target = |t: &TargetCheck| {
        if t.stable {
            [
                opt(t.gain_margin, ""),
                opt(t.phase_margin_deg, "°"),
                opt(t.norm, ""),
            ]
        } else {
            [
                format!("UNSTABLE ({} poles)", t.unstable_poles),
                "—".into(),
                "—".into(),
            ]
        }
    };
    let mut rows: Vec<Vec<String>> = e
        .gains
        .iter()
        .map(|s| {
            let mut row = vec![
                s.design.clone(),
                "—".into(),
                "—".into(),
                "—".into(),
                "—".into(),
            ];
            row.extend(on_target(&s.target));
            row
        })
        .collect();
    rows.extend(e.dynamic.iter().map(|d| {
        let mut row = vec![
            d.design.clone(),
            g(d.prewarp_hz),
            format!("{:.2} %", 100.0 * d.low_frequency_error),
            format!("{:.1}°", d.delay_phase_deg),
            format!(
                "{}, {}",
                opt(d.continuous_gain_margin, ""),
                opt(d.continuous_phase_margin_deg, "°")
            ),
        ];
        row.extend(on_target(&d.target));
        row
    }));
    b.table(
        &[
            "design",
            "crossover (Hz)",
            "departure below a tenth of it",
            "hold and delay's phase there",
            "margins, continuous through the chain (gain, phase)",
            "gain margin on the target",
            "phase margin on the target",
            "norm on the target",
        ],
        rows,
    );
}

/// §9: the measured closed loops against the model.
fn validation(b: &mut Builder<'_>, r: &ReportInput) -> Result<()> {
    b.heading("validation", "Validation (§9)");
    if r.validations.measurements.is_empty() {
        b.text("No analyzer response in the inventory: nothing measured to validate the model against yet.".to_owned());
        return Ok(());
    }
    b.table(
        &[
            "measurement",
            "G applied",
            "RMS dB (band)",
            "RMS dB (peaks)",
            "H∞ reduction measured",
            "predicted",
            "asked",
        ],
        r.validations
            .measurements
            .iter()
            .map(|m| {
                let pct =
                    |v: Option<f64>| v.map_or("—".into(), |x| format!("{:.1} %", 100.0 * x));
                vec![
                    m.file.clone(),
                    m.gain.map_or("open loop".into(), g),
                    format!("{:.3}", m.rms_db),
                    format!("{:.3}", m.rms_db_peaks),
                    pct(m.hinf_reduction_measured),
                    pct(m.hinf_reduction_predicted),
                    if m.gain.is_some() {
                        pct(r.validations.reduction_asked)
                    } else {
                        "—".into()
                    },
                ]
            })
            .collect(),
    );
    for m in &r.validations.measurements {
        if !m.peaks.is_empty() {
            b.table(
                &["peak (Hz)", "reduction measured (dB)", "predicted (dB)"],
                m.peaks
                    .iter()
                    .map(|p| {
                        vec![
                            g(p.freq_hz),
                            format!("{:.2}", p.measured_db),
                            format!("{:.2}", p.predicted_db),
                        ]
                    })
                    .collect(),
            );
        }
        b.figure(
            "validate",
            &names::validation(&m.file),
            // The paper's 9-7 (measured) and 9-8 (computed) in one; its
            // text calls the measured one 9-6, a slip (9-6 is a photograph).
            m.gain.map(|_| "9-7"),
            &if m.gain.is_some() {
                format!("{}: open and closed loop, measured and computed (the paper's Figures 9-7 and 9-8 in one)", m.file)
            } else {
                format!("{}: open loop, measured and computed", m.file)
            },
        )?;
    }
    Ok(())
}

/// Why the report holds no timings.
fn timing(b: &mut Builder<'_>) {
    b.heading("timing", "Timing (Tables II and III)");
    b.text(
        "The report holds no timings, so that the same study always gives the same report: \
         `pipeline bench` times Tables II and III on the paper's 120-element case on the \
         machine at hand, and docs/benchmarks.md records the project's measurements."
            .into(),
    );
}

/// The config, stage keys and raw files the report was made from.
fn provenance(b: &mut Builder<'_>, r: &ReportInput) {
    b.heading("provenance", "Provenance");
    b.text(format!("Config (canonical) BLAKE3 {}.", r.config_hash));
    b.table(
        &["stage", "version", "cache key"],
        r.provenance
            .iter()
            .map(|p| {
                vec![
                    p.stage.clone(),
                    p.version.to_string(),
                    p.key[..16].to_owned(),
                ]
            })
            .collect(),
    );
    let mut raw: Vec<(String, String)> = r.provenance.iter().flat_map(|p| p.raw.clone()).collect();
    raw.sort();
    raw.dedup();
    b.table(
        &["raw file", "BLAKE3"],
        raw.into_iter().map(|(f, h)| vec![f, h]).collect(),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_take_the_papers_numbers_and_are_unique() {
        let mut published = StageFigures::default();
        for name in ["force_a", "force_b", "closed_loop_gamma_1", "mac", "extra"] {
            published.insert("s", name, StageFigure::default());
        }
        let mut b = Builder {
            blocks: Vec::new(),
            figures: Vec::new(),
            published: &published,
        };
        b.figure("s", "force_a", Some("5-2"), "a").unwrap();
        b.figure("s", "mac", None, "mac").unwrap();
        b.figure("s", "force_b", Some("5-2"), "b").unwrap();
        b.figure("s", "closed_loop_gamma_1", paper_closed_loop(1.0), "γ = 1")
            .unwrap();
        b.figure("s", "extra", None, "extra").unwrap();
        assert!(b.figure("s", "absent", None, "x").is_err());
        b.number_figures();
        let numbers: Vec<&str> = b.figures.iter().map(|f| f.number.as_str()).collect();
        assert_eq!(
            numbers,
            [
                "Figure 5-2a",
                "Figure R-1",
                "Figure 5-2b",
                "Figure 8-2",
                "Figure R-2"
            ]
        );
        assert_eq!(b.figures[3].anchor, "closed-loop-gamma-1");
        assert_eq!(paper_closed_loop(0.1), Some("8-3"));
        assert_eq!(paper_closed_loop(1.5), None);
        assert_eq!([letter(1), letter(26), letter(27)], ["a", "z", "aa"]);
    }
}
