//! The report's first section: the answer to the question a lab has
//! ("which gain do I apply, and what will it do?") before the paper's
//! order of things. How well the model fits, the bound, each design with
//! its certified norm and what it does through the real sensor chain, the
//! validation error, and every warning the stages gave (one source of
//! warnings: a fit that did not converge, a design unstable through the
//! chain, a hit left out, a failed check), each linking to the section or
//! figure that has the detail.

use super::{Builder, ReportInput, anchor, chain_text, g, gain_entries};
use crate::control::chain::Required;
use crate::control::hinf::design::Request;
use crate::control::target::TargetCheck;
use crate::output::names;
use crate::output::names::{CHAIN_SAFE, TARGET_SAFE, safe_gain_name};

/// One headline number and where its detail is.
pub(crate) struct Fact {
    pub label: &'static str,
    pub value: String,
    pub href: String,
}

/// The glance: facts, one row per design, and the warnings.
pub(crate) struct Glance {
    pub facts: Vec<Fact>,
    pub head: Vec<&'static str>,
    /// A design's cells and the anchor of its figure or section.
    pub designs: Vec<(Vec<String>, String)>,
    /// What to look at, and where.
    pub warnings: Vec<(String, String)>,
}

/// The section a stage's results are reported in, when the report has it
/// (a study without hammer records has no hammer section), else the
/// provenance, which lists every stage.
fn section_of(stage: &str, b: &Builder<'_>) -> &'static str {
    let id = match stage {
        "fem" | "modal" => "model",
        "placement" => "placement",
        "hammer" | "duhamel" => "hammer-tests",
        "frf" | "modal_id" | "correlation" => "hammer-frfs",
        "response" | "damping" => "damping-fit",
        "model" | "gains" | "closed_loop" => "static-gains",
        "dynamic" => "dynamic-comparison",
        "uncertainty" => "uncertainty",
        "export" => "real-time",
        "validate" => "validation",
        _ => "provenance",
    };
    let present = b
        .blocks
        .iter()
        .any(|block| matches!(block, super::Block::Heading(h, _) if *h == id));
    if present { id } else { "provenance" }
}

pub(crate) fn glance(r: &ReportInput, b: &Builder<'_>) -> Glance {
    let mut facts = Vec::new();
    fit_fact(r, &mut facts);
    let gs = r.gains;
    facts.push(Fact {
        label: "Open loop",
        value: format!(
            "bound γ0 = {}, true norm {} at {} Hz",
            g(gs.open_loop_bound),
            g(gs.open_loop_norm.value),
            g(gs.open_loop_norm.peak_rad_s / std::f64::consts::TAU)
        ),
        href: "#static-gains".into(),
    });
    validation_fact(r, &mut facts);
    let designs = designs(r, b);
    let warnings = r
        .provenance
        .iter()
        .flat_map(|p| {
            p.warnings.iter().map(|w| {
                (
                    format!("{}: {w}", p.stage),
                    format!("#{}", section_of(&p.stage, b)),
                )
            })
        })
        .collect();
    Glance {
        facts,
        head: vec![
            "design",
            "G",
            "certified norm",
            "reduction",
            "through the sensor chain",
            "on the target",
        ],
        designs,
        warnings,
    }
}

fn fit_fact(r: &ReportInput, facts: &mut Vec<Fact>) {
    let value = match r.fit {
        Some(f) => format!(
            "RMS error {:.3} dB on the {} fitted bins ({:.3} dB over the band){}",
            f.rms_db,
            f.bins,
            f.rms_db_band,
            if f.converged { "" } else { ", NOT converged" }
        ),
        None => "no measurement fitted; the design assumes its damping".into(),
    };
    facts.push(Fact {
        label: "Model against the measurements",
        value,
        href: "#damping-fit".into(),
    });
}

fn validation_fact(r: &ReportInput, facts: &mut Vec<Fact>) {
    let m = &r.validations.measurements;
    let value = if m.is_empty() {
        "no measured response yet".to_owned()
    } else {
        let worst = m
            .iter()
            .max_by(|a, b| a.rms_db.total_cmp(&b.rms_db))
            .map(|w| format!("{:.3} dB ({})", w.rms_db, w.file))
            .unwrap_or_default();
        format!(
            "RMS error over the band, worst of {} measurements: {worst}",
            m.len()
        )
    };
    facts.push(Fact {
        label: "Validation",
        value,
        href: "#validation".into(),
    });
}

/// A row per static design, then the chain-safe gains (once each: on one
/// pair every design's direction rescales to the same gain), then the
/// dynamic controller.
fn designs(r: &ReportInput, b: &Builder<'_>) -> Vec<(Vec<String>, String)> {
    let open = r.gains.open_loop_norm.value;
    let reduction = |norm: f64| format!("{:.1} %", 100.0 * (1.0 - norm / open));
    let target = |design: &str| target_text(r.export.on_target(design), &r.safe.required);
    let mut rows = Vec::new();
    let mut safe: Vec<(String, Vec<(String, String)>, _, _)> = Vec::new();
    let each = r
        .gains
        .designs
        .iter()
        .zip(&r.loops.designs)
        .zip(&r.safe.designs);
    for ((d, l), rescaled) in each {
        let name = match d.request {
            Request::Gamma(_) => format!("static, γ = {}", g(d.gamma)),
            Request::Reduction(x) => {
                format!("static, {:.0} % reduction (γ = {})", 100.0 * x, g(d.gamma))
            }
        };
        let href = figure_href(b, &names::closed_loop(d.gamma));
        let gain = if d.feedback_needed {
            gain_entries(d, 1.0)
        } else {
            "0 (none needed)".into()
        };
        let target = if d.feedback_needed {
            target(&format!("static, {}", d.label()))
        } else {
            "—".into()
        };
        rows.push((
            vec![
                name.clone(),
                gain,
                g(d.true_norm.value),
                reduction(d.true_norm.value),
                chain_text(l.chain.as_ref()),
                target,
            ],
            href,
        ));
        if let Some(s) = rescaled.chain_safe.as_ref().filter(|_| d.feedback_needed) {
            let gain = gain_entries(d, s.scale);
            match safe.iter_mut().find(|(g, _, _, _)| *g == gain) {
                Some((_, from, _, _)) => from.push((g(d.gamma), d.label())),
                None => safe.push((gain, vec![(g(d.gamma), d.label())], s, d)),
            }
        }
    }
    for (gain, from, s, d) in safe {
        let (gammas, labels): (Vec<_>, Vec<_>) = from.into_iter().unzip();
        // The export's names for it and its rescaling on the target
        // (`ChainSafeDesigns::chain_safe_gains`, `discrete::gains_on_target`).
        let exported = safe_gain_name(CHAIN_SAFE, &labels);
        let on_target = safe_gain_name(TARGET_SAFE, &labels);
        let rescaled = r.export.gains.iter().find(|t| t.design == on_target);
        let rescaled = rescaled.and_then(|t| t.rescales.as_ref().map(|by| (by.scale, &t.target)));
        rows.push((
            vec![
                format!("chain-safe: the gain of γ = {} rescaled", gammas.join(", ")),
                gain,
                "—".into(),
                format!("{:.1} % through the chain", 100.0 * s.reduction),
                format!(
                    "stable, norm {}, {}",
                    g(s.true_norm.value),
                    crate::control::hinf::summary::margins(s.gain_margin, s.phase_margin_deg)
                ),
                target(&exported),
            ],
            "#static-gains".into(),
        ));
        if let Some((scale, check)) = rescaled {
            rows.push((
                vec![
                    format!("target-safe: the chain-safe gain × {}", g(scale)),
                    gain_entries(d, s.scale * scale),
                    "—".into(),
                    "—".into(),
                    "—".into(),
                    target_text(Some(check), &r.safe.required),
                ],
                "#real-time".into(),
            ));
        }
    }
    if let Some(study) = r.dynamic {
        let c = &study.comparison;
        rows.push((
            vec![
                format!(
                    "dynamic (DGKF), optimal, order {}",
                    c.optimal.controller.a.nrows()
                ),
                "—".into(),
                g(c.optimal.true_norm.value),
                reduction(c.optimal.true_norm.value),
                chain_text(c.optimal.through_chain.as_ref()),
                target("dynamic, optimal"),
            ],
            figure_href(b, names::DYNAMIC_COMPARISON),
        ));
    }
    rows
}

/// A design on the real-time target: its margins there, and whether they
/// fall short of the required ones (then it is not to be applied).
fn target_text(check: Option<&TargetCheck>, required: &Required) -> String {
    let Some(t) = check else {
        return "—".into();
    };
    if !t.stable {
        return format!(
            "UNSTABLE ({} poles outside the unit circle)",
            t.unstable_poles
        );
    }
    let margins = crate::control::hinf::summary::margins(t.gain_margin, t.phase_margin_deg);
    if t.holds(required) {
        format!("stable, {margins}")
    } else {
        format!("SHORT of the required margins: {margins}")
    }
}

/// The anchor of figure `stem` when the report shows it, else of its
/// section.
fn figure_href(b: &Builder<'_>, stem: &str) -> String {
    let a = anchor(stem);
    if b.figures.iter().any(|f| f.anchor == a) {
        format!("#{a}")
    } else {
        "#static-gains".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{Block, StageFigures};

    #[test]
    fn a_warning_links_to_its_section_only_when_the_report_has_it() {
        let published = StageFigures::default();
        let mut b = Builder {
            blocks: vec![Block::Heading("model", "The model".into())],
            figures: Vec::new(),
            published: &published,
        };
        // No hammer records: no hammer section to link a duhamel warning to.
        assert_eq!(section_of("duhamel", &b), "provenance");
        assert_eq!(section_of("modal", &b), "model");
        b.blocks
            .push(Block::Heading("hammer-tests", "Hammer tests".into()));
        assert_eq!(section_of("duhamel", &b), "hammer-tests");
        assert_eq!(section_of("no such stage", &b), "provenance");
    }
}
