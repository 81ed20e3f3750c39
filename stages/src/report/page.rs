//! The report's two renderings of one list of blocks: the HTML page and
//! its Markdown twin.
//!
//! The page is one file that needs no network: its style and script are
//! inlined ([`STYLE`], [`SCRIPT`]), every figure's SVG is inlined (a line
//! chart's as a gzip member the script inflates, the matrix's as a
//! `data:` URL), and each figure with curves carries them as JSON beside
//! it. With scripts on, the script draws those curves as an interactive
//! chart (zoom, pan, hover readout, traces toggled from the legend, reset)
//! in place of the picture, which stays for printing; with scripts off
//! the page shows `figures/<file>.svg` beside it, as the Markdown twin
//! does. A table of contents stays in view on a wide screen;
//! every section and figure has an anchor (`#closed-loop-gamma-1`).

use super::glance::Glance;
use super::{Block, Builder, ReportFigure};
use crate::output::base64::encode as base64;
use crate::output::figure::gzip_at;
use crate::output::html::escape;

/// The page's style sheet.
const STYLE: &str = include_str!("page.css");
/// The page's script: the figures check and the interactive charts.
const SCRIPT: &str = include_str!("page.js");
const TITLE: &str = "Static H∞ control of a cantilevered beam: report";

/// An SVG as the body of a `data:` URL inside a double-quoted attribute:
/// the characters that would end the attribute, start a character
/// reference, or mean something to the URL (`%`, `#`) percent-encoded, and
/// the rest as it is. A fifth smaller than Base64, and the markup stays
/// readable in the page's source.
fn svg_data_uri(svg: &str) -> String {
    let mut out = String::with_capacity(svg.len() + svg.len() / 8 + 32);
    out.push_str("data:image/svg+xml,");
    for c in svg.chars() {
        match c {
            '%' => out.push_str("%25"),
            '#' => out.push_str("%23"),
            '"' => out.push_str("%22"),
            '&' => out.push_str("%26"),
            '\n' => out.push_str("%0A"),
            c => out.push(c),
        }
    }
    out
}

/// The sections in order, each with its figures: the table of contents.
fn contents(b: &Builder) -> String {
    let mut out = String::from(
        "<nav id=\"contents\" aria-label=\"Contents\">\n<p class=\"toc-title\">Contents</p>\n<ol>\n<li><a href=\"#summary\">At a glance</a></li>\n",
    );
    let mut open = false;
    for block in &b.blocks {
        match block {
            Block::Heading(id, title) => {
                if open {
                    out.push_str("</ol></li>\n");
                }
                out.push_str(&format!("<li><a href=\"#{id}\">{}</a><ol>", escape(title)));
                open = true;
            }
            Block::Figure(i) => {
                let f = &b.figures[*i];
                out.push_str(&format!(
                    "<li><a href=\"#{}\" title=\"{}\">{}</a></li>",
                    f.anchor,
                    escape(&f.caption),
                    escape(&f.number)
                ));
            }
            _ => {}
        }
    }
    if open {
        out.push_str("</ol></li>\n");
    }
    out.push_str("</ol>\n</nav>\n");
    out
}

fn table_html(out: &mut String, head: &[String], rows: &[Vec<String>]) {
    out.push_str("<div class=\"scroll\"><table>\n<tr>");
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
    out.push_str("</table></div>\n");
}

fn glance_html(out: &mut String, g: &Glance) {
    out.push_str("<section id=\"summary\">\n<h2>At a glance</h2>\n<dl class=\"facts\">\n");
    for f in &g.facts {
        out.push_str(&format!(
            "<dt><a href=\"{}\">{}</a></dt><dd>{}</dd>\n",
            f.href,
            escape(f.label),
            escape(&f.value)
        ));
    }
    out.push_str("</dl>\n<div class=\"scroll\"><table class=\"designs\">\n<tr>");
    for h in &g.head {
        out.push_str(&format!("<th>{}</th>", escape(h)));
    }
    out.push_str("</tr>\n");
    for (cells, href) in &g.designs {
        out.push_str("<tr>");
        for (k, c) in cells.iter().enumerate() {
            if k == 0 {
                out.push_str(&format!("<td><a href=\"{href}\">{}</a></td>", escape(c)));
            } else {
                out.push_str(&format!("<td>{}</td>", escape(c)));
            }
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table></div>\n");
    if g.warnings.is_empty() {
        out.push_str("<p class=\"ok\">No warnings.</p>\n");
    } else {
        out.push_str("<ul class=\"warnings\">\n");
        for (w, href) in &g.warnings {
            out.push_str(&format!("<li><a href=\"{href}\">{}</a></li>\n", escape(w)));
        }
        out.push_str("</ul>\n");
    }
    out.push_str("</section>\n");
}

/// Deflate level of the pictures inlined as gzip: level 9 takes twice
/// the time for 2 % less on the shipped study's SVGs.
const PICTURE_LEVEL: u32 = 6;

/// The inlined form of each figure's picture, in the page's order: a
/// figure with curves (every line chart) carries its SVG as Base64 of a
/// gzip member, which the script inflates into the `<img>` (the SVG is a
/// fifth of that size deflated, and it is the same file as
/// `figures/<file>.svg`: inlined as text it was two thirds of the page);
/// a matrix keeps its SVG as a `data:` URL. Deflated in parallel.
fn pictures(b: &Builder) -> Vec<Picture> {
    use rayon::prelude::*;
    b.figures
        .par_iter()
        .map(|f| match f.forms.chart {
            Some(_) => Picture::Deflated(base64(&gzip_at(f.forms.svg.as_bytes(), PICTURE_LEVEL))),
            None => Picture::DataUri(svg_data_uri(&f.forms.svg)),
        })
        .collect()
}

enum Picture {
    DataUri(String),
    Deflated(String),
}

fn figure_html(out: &mut String, f: &ReportFigure, picture: &Picture) {
    let label = escape(&format!("{}: {}", f.number, f.caption));
    out.push_str(&format!("<figure id=\"{}\">", f.anchor));
    match picture {
        Picture::DataUri(uri) => out.push_str(&format!("<img alt=\"{label}\" src=\"{uri}\">")),
        // The script makes the image from the member; without scripts
        // the file beside the page stands in.
        Picture::Deflated(member) => out.push_str(&format!(
            "<script type=\"application/gzip+base64\" class=\"picture\" data-alt=\"{label}\" \
             data-file=\"figures/{file}.svg\">{member}</script>\
             <noscript><img alt=\"{label}\" src=\"figures/{file}.svg\"></noscript>",
            file = f.file
        )),
    }
    if let Some(chart) = &f.forms.chart {
        out.push_str(&format!(
            "<script type=\"application/gzip+base64\" class=\"chart-data\">{}</script>",
            base64(chart)
        ));
    }
    let print = match f.forms.print {
        Some(_) => format!(
            "<a href=\"figures/{file}.pdf\">PDF</a> · <a href=\"figures/{file}.print.png\">PNG, 300 dpi</a> · ",
            file = f.file
        ),
        None => String::new(),
    };
    out.push_str(&format!(
        "<figcaption><a class=\"number\" href=\"#{}\">{}</a>: {} <span class=\"files\">{print}<a href=\"figures/{file}.svg\">SVG</a></span></figcaption></figure>\n",
        f.anchor,
        escape(&f.number),
        escape(&f.caption),
        file = f.file
    ));
}

pub(crate) fn html(b: &Builder) -> String {
    let mut out = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{TITLE}</title>\n<style>\n{STYLE}</style>\n</head>\n<body data-figures=\"unchecked\">\n<header class=\"top\"><h1>{TITLE}</h1></header>\n<div class=\"page\">\n"
    );
    out.push_str(&contents(b));
    out.push_str("<main>\n");
    let pictures = pictures(b);
    let mut open = false;
    for block in &b.blocks {
        match block {
            Block::Glance(g) => glance_html(&mut out, g),
            Block::Heading(id, s) => {
                if open {
                    out.push_str("</section>\n");
                }
                out.push_str(&format!(
                    "<section id=\"{id}\">\n<h2><a href=\"#{id}\">{}</a></h2>\n",
                    escape(s)
                ));
                open = true;
            }
            Block::Text(s) => out.push_str(&format!("<p>{}</p>\n", escape(s))),
            Block::Table(head, rows) => table_html(&mut out, head, rows),
            Block::Figure(i) => figure_html(&mut out, &b.figures[*i], &pictures[*i]),
        }
    }
    if open {
        out.push_str("</section>\n");
    }
    out.push_str(&format!(
        "</main>\n</div>\n<script>\n{SCRIPT}</script>\n</body>\n</html>\n"
    ));
    out
}

/// `s` in Markdown with nothing in it that a renderer would turn into
/// markup that acts: raw HTML and entities (`<`, `>`, `&`), links and
/// images (`[`, `]`, `!`), table cells (`|`) and headings (`#`) escaped
/// with a backslash, as CommonMark allows for any ASCII punctuation (spec
/// §2.4), and line breaks folded. So a lab file's name or a quantity's text,
/// which the report did not write, stays text. Code spans and emphasis,
/// which the report's own text uses and which cannot carry HTML or a link
/// once those are escaped, are left as written.
fn md(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\\' | '[' | ']' | '<' | '>' | '|' | '!' | '&' | '#' => {
                out.push('\\');
                out.push(c);
            }
            '\n' | '\r' => out.push(' '),
            _ => out.push(c),
        }
    }
    out
}

fn cell(s: &str) -> String {
    md(s)
}

fn table_markdown(out: &mut String, head: &[&str], rows: impl Iterator<Item = Vec<String>>) {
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

pub(crate) fn markdown(b: &Builder) -> String {
    let mut out = format!("# {TITLE}\n\n");
    for block in &b.blocks {
        match block {
            Block::Glance(g) => {
                out.push_str("## At a glance\n\n");
                for f in &g.facts {
                    out.push_str(&format!("- **{}**: {}\n", md(f.label), md(&f.value)));
                }
                out.push('\n');
                table_markdown(&mut out, &g.head, g.designs.iter().map(|(c, _)| c.clone()));
                for (w, _) in &g.warnings {
                    out.push_str(&format!("- **Warning**: {}\n", md(w)));
                }
                if !g.warnings.is_empty() {
                    out.push('\n');
                }
            }
            Block::Heading(_, s) => out.push_str(&format!("## {}\n\n", md(s))),
            Block::Text(s) => out.push_str(&format!("{}\n\n", md(s))),
            Block::Table(head, rows) => {
                let head: Vec<&str> = head.iter().map(String::as_str).collect();
                table_markdown(&mut out, &head, rows.iter().cloned());
            }
            Block::Figure(i) => {
                let f = &b.figures[*i];
                let print = match f.forms.print {
                    Some(_) => format!(
                        " ([PDF](figures/{file}.pdf), [PNG, 300 dpi](figures/{file}.print.png))",
                        file = f.file
                    ),
                    None => String::new(),
                };
                out.push_str(&format!(
                    "![{}: {}](figures/{}.svg)\n\n*{}: {}*{print}\n\n",
                    md(&f.number),
                    md(&f.caption),
                    f.file,
                    md(&f.number),
                    md(&f.caption),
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
    fn svg_data_uris_keep_the_attribute_and_the_url_intact() {
        let svg = "<svg a=\"1\">\n<text>50 % &amp; #2 γ</text></svg>";
        let uri = svg_data_uri(svg);
        assert_eq!(
            uri,
            "data:image/svg+xml,<svg a=%221%22>%0A<text>50 %25 %26amp; %232 γ</text></svg>"
        );
        assert!(!uri.contains('"') && !uri.contains('&') && !uri.contains('#'));
    }

    #[test]
    fn markdown_keeps_what_the_report_did_not_write_as_text() {
        let hostile = "<img src=x onerror=alert(1)> ![i](j) [b](c) &amp; |e|\n# f \\<g";
        let text = md(hostile);
        assert_eq!(
            text,
            "\\<img src=x onerror=alert(1)\\> \\!\\[i\\](j) \\[b\\](c) \\&amp; \\|e\\| \\# f \\\\\\<g"
        );
        // The report's own code spans and emphasis stay.
        assert_eq!(
            md("`pipeline bench` **stable**"),
            "`pipeline bench` **stable**"
        );
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(
            escape("a < b & \"c\" > d"),
            "a &lt; b &amp; &quot;c&quot; &gt; d"
        );
    }
}
