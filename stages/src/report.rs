//! The `report` stage: one self-contained HTML page (figures inlined as SVG
//! data, no network needed to view it) and its Markdown twin, from the
//! typed results of every stage before it.
//!
//! The figures are drawn again from those results with the same chart
//! functions the stages use, so the report never reads a file. The page
//! checks its own figures when it loads and records the outcome on its
//! `<body>` (`data-figures="ok 17"` or `"broken 2 of 17"`), which is what
//! the browser test reads.

use crate::damping::{self, DampingFit};
use crate::duhamel::SimulationSummary;
use crate::error::Result;
use crate::fem::FemModel;
use crate::figure::{self, Figure, LineChart};
use crate::hinf::chain::ChainCheck;
use crate::hinf::closed_loop::ClosedLoops;
use crate::hinf::design::{Gains, Request};
use crate::hinf::dynamic::ControllerComparison;
use crate::modal::{self, ModalAnalysis, PAPER_TABLE_I};
use crate::placement::Placement;
use crate::validate::Validations;
use serde::{Deserialize, Serialize};

/// Where one stage's result came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub stage: String,
    pub version: u32,
    /// The stage's cache key (a hash of its params, upstream and raw files).
    pub key: String,
    /// Raw file → BLAKE3 hash of its bytes.
    pub raw: Vec<(String, String)>,
}

/// Everything the report shows.
pub struct ReportInput<'a> {
    pub config_hash: &'a str,
    pub model: &'a FemModel,
    pub modes: &'a ModalAnalysis,
    pub figure_modes: usize,
    pub placement: &'a Placement,
    pub simulations: &'a [SimulationSummary],
    /// The `duhamel` stage's own figures of each record, as it rendered
    /// them: (name, caption, SVG), embedded rather than drawn again.
    pub simulation_figures: Vec<(String, String, String)>,
    pub fit: &'a DampingFit,
    pub gains: &'a Gains,
    pub loops: &'a ClosedLoops,
    pub validations: &'a Validations,
    /// The dynamic comparison controller, unless `dynamic.enabled` is off.
    pub dynamic: Option<&'a ControllerComparison>,
    pub provenance: Vec<Provenance>,
}

enum Block {
    Heading(String),
    Text(String),
    Table(Vec<String>, Vec<Vec<String>>),
    Figure(usize, String),
}

/// The rendered report.
pub struct Report {
    pub html: String,
    pub markdown: String,
    pub figures: Vec<Figure>,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                out.push(ABC[((n >> shift) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A design through the real sensor chain, for the tables.
fn chain_text(check: Option<&ChainCheck>) -> String {
    check.map_or("—".to_owned(), |c| {
        let margin = c.gain_margin.map_or("> 1000".to_owned(), g);
        match &c.true_norm {
            Some(n) => format!("stable, norm {}, gain margin {margin}", g(n.value)),
            None => format!("UNSTABLE (gain margin {margin})"),
        }
    })
}

fn g(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&v.abs()) {
        format!("{v:.6}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_owned()
    } else {
        format!("{v:.6e}")
    }
}

struct Builder {
    blocks: Vec<Block>,
    figures: Vec<Figure>,
}

impl Builder {
    fn heading(&mut self, s: &str) {
        self.blocks.push(Block::Heading(s.to_owned()));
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
    /// A figure another stage rendered, as its SVG.
    fn embed(&mut self, name: &str, caption: &str, svg: &str) {
        self.figures.push(Figure {
            name: name.to_owned(),
            svg: svg.to_owned(),
            png: Vec::new(),
        });
        self.blocks
            .push(Block::Figure(self.figures.len() - 1, caption.to_owned()));
    }

    fn figure(&mut self, name: &str, caption: &str, charts: &[LineChart]) -> Result<()> {
        self.figures.push(figure::render_panels(name, charts)?);
        self.blocks
            .push(Block::Figure(self.figures.len() - 1, caption.to_owned()));
        Ok(())
    }
}

/// Builds the report.
pub fn build(r: &ReportInput) -> Result<Report> {
    let mut b = Builder {
        blocks: Vec::new(),
        figures: Vec::new(),
    };
    let beam = &r.model.beam.config;
    b.heading("The model (§2–3)");
    b.text(format!(
        "A {} m × {} m × {} m beam, E = {} Pa, ρ = {} kg/m³, {} cubic B-spline elements, {} degrees of freedom.",
        beam.length_m, beam.width_m, beam.thickness_m, beam.youngs_modulus_pa, beam.density_kg_m3,
        r.model.basis.elements(), r.model.dofs()
    ));
    let exact = crate::analytic::natural_frequencies(&r.model.beam, r.modes.len());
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
    let shapes = modal::mode_shape_table(r.model, r.modes, r.figure_modes);
    b.figure(
        "mode_shapes",
        "Figure 2-4: mode shapes",
        &[modal::mode_shape_chart(r.modes, &shapes)],
    )?;

    b.heading("Placement (§4.2)");
    b.text(format!(
        "Trace of the controllability Gramian of the lowest {} modes against the centre of a {:.0} mm pair. Best centres: {}.",
        r.placement.frequencies_hz.len(),
        1e3 * r.placement.patch_length_m,
        r.placement
            .peaks
            .iter()
            .take(5)
            .map(|p| format!("{:.4} m", p.0))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    b.figure("gramian_trace", "Figure 4-1", &[r.placement.chart()])?;

    b.heading("Hammer tests (§5–6)");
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
    for (name, caption, svg) in &r.simulation_figures {
        b.embed(name, caption, svg);
    }

    let f = r.fit;
    b.heading("Damping fit (§7)");
    b.text(format!(
        "α1 = {} ± {} 1/s, α2 = {} ± {} s, instrument gain {} ± {}, stiffness scale {} ± {}; RMS error {:.3} dB on the {} fitted bins ({:.3} dB over the band; the paper: 5.03 dB), {} iterations{}.",
        g(f.params.alpha1_per_s), g(f.sigma.alpha1_per_s), g(f.params.alpha2_s), g(f.sigma.alpha2_s),
        g(f.params.gain), g(f.sigma.gain), g(f.params.stiffness_scale), g(f.sigma.stiffness_scale),
        f.rms_db, f.bins, f.rms_db_band, f.iterations, if f.converged { "" } else { " (not converged)" }
    ));
    if f.params.residual != 0.0 {
        let (r, sigma) = f.relative_residual();
        b.text(format!(
            "Upper residual (damping.upper_residual, as in LSFD): R = {} ± {} of the model's static compliance, standing in for what the modes above the band get wrong; the design model keeps the modes only.",
            g(r), g(sigma),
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
    b.figure("fit_magnitude", "Figure 7-1", &damping::magnitude_charts(f))?;
    b.figure(
        "damping_ratios",
        "Damping ratio per mode",
        &[damping::ratio_chart(f)],
    )?;

    let gs = r.gains;
    b.heading("Static H∞ gains (§8)");
    b.text(format!(
        "Loop units: sensor volts through the differentiator per drive volt (model × {}). Open loop: bound γ0 = {}, true norm {} at {} rad/s.",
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
                let gains: Vec<String> = (0..d.gain.nrows())
                    .flat_map(|i| (0..d.gain.ncols()).map(move |j| (i, j)))
                    .map(|(i, j)| g(d.gain[(i, j)]))
                    .collect();
                vec![
                    g(d.gamma),
                    match d.request {
                        Request::Gamma(_) => "γ".into(),
                        Request::Reduction(x) => format!("{:.0} % reduction", 100.0 * x),
                    },
                    if d.feedback_needed {
                        gains.join(" ")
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
    b.figure(
        "closed_loops",
        "Open and closed loops",
        &[r.loops.overview()],
    )?;
    for i in 0..r.loops.designs.len() {
        b.figure(
            &format!("closed_loop_{i}"),
            "Figures 8-1..8-3",
            &[r.loops.chart(i)],
        )?;
    }

    b.heading("Static against dynamic H∞ control (§8.3)");
    match r.dynamic {
        None => b.text("Not designed: the config sets dynamic.enabled = false.".into()),
        Some(c) => {
            let t = &c.truncation;
            b.text(format!(
                "The observer-based (DGKF) controller for the generalized plant with the disturbance at the actuator, z = [ẏ; ρu], y = ẏ + εw₂, ρ = {} and ε = {} (loop units; {} and {} of the open loop's norm). Design model: the lowest {} of {} modes; the dropped modes' norm ‖G − G_r‖∞ is {} ({} of the open loop's). Every true norm is of the full model's closed loop.",
                g(c.rho),
                g(c.epsilon),
                g(c.rho / c.open_norm),
                g(c.epsilon / c.open_norm),
                t.kept,
                t.of,
                g(t.dropped_norm),
                g(t.dropped_norm / c.open_norm)
            ));
            let spill = |s: f64| {
                if s < 1.0 {
                    format!("{s:.3} (no spillover possible)")
                } else {
                    format!("{s:.3} (not excluded; stable by direct check)")
                }
            };
            b.table(
                &[
                    "controller",
                    "γ",
                    "order",
                    "true norm",
                    "peak (rad/s)",
                    "small-gain product",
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
                        chain_text(c.static_through_chain.as_ref()),
                    ],
                    vec![
                        "dynamic, central".into(),
                        g(c.gamma),
                        c.suboptimal.controller.a.nrows().to_string(),
                        g(c.suboptimal.true_norm.value),
                        g(c.suboptimal.true_norm.peak_rad_s),
                        spill(c.suboptimal.spillover),
                        chain_text(c.suboptimal.through_chain.as_ref()),
                    ],
                    vec![
                        "dynamic, optimal γ*".into(),
                        g(c.optimal.controller.gamma),
                        c.optimal.controller.a.nrows().to_string(),
                        g(c.optimal.true_norm.value),
                        g(c.optimal.true_norm.peak_rad_s),
                        spill(c.optimal.spillover),
                        chain_text(c.optimal.through_chain.as_ref()),
                    ],
                ],
            );
            b.figure("dynamic_comparison", "Figure 8-4", &[c.chart()])?;
        }
    }

    b.heading("Validation (§9)");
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
    for (i, m) in r.validations.measurements.iter().enumerate() {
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
            &format!("validation_{i}"),
            "Figures 9-7 and 9-8",
            &[m.chart()],
        )?;
    }

    b.heading("Timing (Tables II and III)");
    b.text(
        "The report holds no timings, so that the same study always gives the same report: \
         `pipeline bench` times Tables II and III on the paper's 120-element case on the \
         machine at hand, and docs/benchmarks.md records the project's measurements."
            .into(),
    );

    b.heading("Provenance");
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
    Ok(Report {
        html: html(&b),
        markdown: markdown(&b),
        figures: b.figures,
    })
}

/// The figures check: every image decoded with a size, else the count.
const CHECK: &str = "window.addEventListener('load', function () {\n  var imgs = document.images, broken = [];\n  for (var i = 0; i < imgs.length; i++) { if (!imgs[i].complete || imgs[i].naturalWidth === 0) broken.push(imgs[i].alt); }\n  document.body.setAttribute('data-figures', broken.length ? 'broken ' + broken.length + ' of ' + imgs.length + ': ' + broken.join('; ') : 'ok ' + imgs.length);\n});";

fn html(b: &Builder) -> String {
    let mut out = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>Static H∞ control of a cantilevered beam: report</title>\n<style>\nbody { font-family: sans-serif; max-width: 72rem; margin: 2rem auto; padding: 0 1rem; }\ntable { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }\nth, td { border: 1px solid #bbb; padding: 0.2rem 0.5rem; text-align: right; }\nth { background: #eee; }\nfigure { margin: 1rem 0; }\nimg { max-width: 100%; }\n</style>\n</head>\n<body data-figures=\"unchecked\">\n<h1>Static H∞ control of a cantilevered beam: report</h1>\n",
    );
    for block in &b.blocks {
        match block {
            Block::Heading(s) => out.push_str(&format!("<h2>{}</h2>\n", escape(s))),
            Block::Text(s) => out.push_str(&format!("<p>{}</p>\n", escape(s))),
            Block::Table(head, rows) => {
                out.push_str("<table>\n<tr>");
                for h in head {
                    out.push_str(&format!("<th>{}</th>", escape(h)));
                }
                out.push_str("</tr>\n");
                for r in rows {
                    out.push_str("<tr>");
                    for c in r {
                        out.push_str(&format!("<td>{}</td>", escape(c)));
                    }
                    out.push_str("</tr>\n");
                }
                out.push_str("</table>\n");
            }
            Block::Figure(i, caption) => {
                let f = &b.figures[*i];
                out.push_str(&format!(
                    "<figure><img alt=\"{}\" src=\"data:image/svg+xml;base64,{}\"><figcaption>{}</figcaption></figure>\n",
                    escape(caption),
                    base64(f.svg.as_bytes()),
                    escape(caption)
                ));
            }
        }
    }
    out.push_str(&format!("<script>\n{CHECK}\n</script>\n</body>\n</html>\n"));
    out
}

fn markdown(b: &Builder) -> String {
    let mut out = String::from("# Static H∞ control of a cantilevered beam: report\n\n");
    let cell = |s: &str| s.replace('|', "\\|");
    for block in &b.blocks {
        match block {
            Block::Heading(s) => out.push_str(&format!("## {s}\n\n")),
            Block::Text(s) => out.push_str(&format!("{s}\n\n")),
            Block::Table(head, rows) => {
                out.push_str(&format!(
                    "| {} |\n",
                    head.iter().map(|h| cell(h)).collect::<Vec<_>>().join(" | ")
                ));
                out.push_str(&format!("|{}\n", "---|".repeat(head.len())));
                for r in rows {
                    out.push_str(&format!(
                        "| {} |\n",
                        r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
                    ));
                }
                out.push('\n');
            }
            Block::Figure(i, caption) => {
                out.push_str(&format!(
                    "![{caption}](figures/{}.svg)\n\n",
                    b.figures[*i].name
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(
            escape("a < b & \"c\" > d"),
            "a &lt; b &amp; &quot;c&quot; &gt; d"
        );
    }
}
