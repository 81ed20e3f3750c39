//! A plotters backend that records what a chart draws as vector shapes,
//! written out as SVG (for screens) and PDF (for LaTeX), with every glyph
//! of the text as an outline of the embedded DejaVu Sans.
//!
//! Why not plotters' own SVG backend: it writes `<text>` elements, which a
//! viewer sets in whatever "sans-serif" it has, so the SVG differed from
//! the PNG from one browser to the next, and labels could overrun their
//! space. Here each glyph is placed exactly where plotters' bitmap backend
//! rasterises it (the same layout box, anchor, kerning and pixel
//! rounding), so the SVG, the PDF and the PNG show the same picture.
//!
//! Each distinct glyph is written once per file (`<defs>` in SVG, a form
//! XObject in PDF) in units of 1/256 em, and every use of it is a
//! reference; consecutive strokes of one style are one path. Both keep the
//! files small enough to inline in the report.

use crate::output::number::Number;
use ab_glyph::{Font, FontRef, GlyphId, OutlineCurve, ScaleFont};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
    FontTransform,
};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Glyph outlines are stored in this fraction of an em.
const GLYPH_UNITS_PER_EM: f32 = 256.0;

/// An sRGB colour with its opacity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Paint {
    rgb: (u8, u8, u8),
    alpha: f64,
}

impl From<BackendColor> for Paint {
    fn from(c: BackendColor) -> Self {
        Paint {
            rgb: c.rgb,
            alpha: c.alpha,
        }
    }
}

/// One placed glyph: its outline and the affine map `[a b c d e f]`
/// (x' = a·x + c·y + e, y' = b·x + d·y + f) from glyph units to the canvas.
#[derive(Debug, Clone, PartialEq)]
struct PlacedGlyph {
    glyph: u16,
    map: [f64; 6],
}

#[derive(Debug, Clone, PartialEq)]
enum Shape {
    /// A polyline (closed when `closed`) stroked `width` pixels wide.
    Stroke {
        points: Vec<(f64, f64)>,
        paint: Paint,
        width: f64,
        closed: bool,
    },
    /// A filled polygon.
    Fill {
        points: Vec<(f64, f64)>,
        paint: Paint,
    },
    Circle {
        centre: (f64, f64),
        radius: f64,
        paint: Paint,
        fill: bool,
    },
    Text {
        glyphs: Vec<PlacedGlyph>,
        paint: Paint,
    },
}

/// Everything a chart drew, in drawing order, on a canvas of `size`
/// pixels.
#[derive(Debug)]
pub struct Vector {
    size: (u32, u32),
    shapes: Vec<Shape>,
    font: FontRef<'static>,
    /// Glyph id → its outline as path commands in glyph units, y up.
    outlines: BTreeMap<u16, Vec<PathOp>>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum PathOp {
    Move(f32, f32),
    Line(f32, f32),
    Quad(f32, f32, f32, f32),
    Cubic(f32, f32, f32, f32, f32, f32),
}

impl PathOp {
    /// Where the pen is after this step.
    fn end(self) -> (f32, f32) {
        match self {
            PathOp::Move(x, y) | PathOp::Line(x, y) | PathOp::Quad(_, _, x, y) => (x, y),
            PathOp::Cubic(_, _, _, _, x, y) => (x, y),
        }
    }
}

/// The centre of a pixel: plotters' bitmap backend draws a one-pixel line
/// through pixel (x, y), which is the area [x, x+1] × [y, y+1].
fn centre(p: BackendCoord) -> (f64, f64) {
    (f64::from(p.0) + 0.5, f64::from(p.1) + 0.5)
}

impl Vector {
    /// An empty canvas, drawing text with `font` (the embedded DejaVu Sans).
    pub fn new(size: (u32, u32), font: &'static [u8]) -> Result<Self, ab_glyph::InvalidFont> {
        Ok(Vector {
            size,
            shapes: Vec::new(),
            font: FontRef::try_from_slice(font)?,
            outlines: BTreeMap::new(),
        })
    }

    /// The glyph's outline in glyph units, kept for the file's definitions.
    fn outline(&mut self, id: GlyphId) {
        let units = self.font.units_per_em().unwrap_or(2048.0) / GLYPH_UNITS_PER_EM;
        let font = &self.font;
        self.outlines.entry(id.0).or_insert_with(|| {
            let q = |p: ab_glyph::Point| ((p.x / units).round(), (p.y / units).round());
            let mut ops = Vec::new();
            let mut end = None;
            for curve in font.outline(id).map(|o| o.curves).unwrap_or_default() {
                let (start, op) = match curve {
                    OutlineCurve::Line(a, b) => (q(a), PathOp::Line(q(b).0, q(b).1)),
                    OutlineCurve::Quad(a, b, c) => {
                        (q(a), PathOp::Quad(q(b).0, q(b).1, q(c).0, q(c).1))
                    }
                    OutlineCurve::Cubic(a, b, c, d) => (
                        q(a),
                        PathOp::Cubic(q(b).0, q(b).1, q(c).0, q(c).1, q(d).0, q(d).1),
                    ),
                };
                if end != Some(start) {
                    ops.push(PathOp::Move(start.0, start.1));
                }
                end = Some(op.end());
                ops.push(op);
            }
            ops
        });
    }

    /// Lays `text` out as plotters' bitmap backend does (its default
    /// `draw_text` over the ab_glyph font), glyph by glyph.
    fn layout<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Option<Vec<PlacedGlyph>> {
        let size = style.size();
        let ((min_x, min_y), (max_x, max_y)) = style.layout_box(text).ok()?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let units = f64::from(self.font.units_per_em().unwrap_or(2048.0) / GLYPH_UNITS_PER_EM);
        let mut placed = Vec::new();
        let mut pen = 0f32;
        let mut prev = None;
        let mut ids = Vec::new();
        {
            let font = self.font.as_scaled(size as f32);
            let scale = f64::from(font.h_scale_factor()) * units;
            for c in text.chars() {
                if let Some(pc) = prev {
                    pen += font.kern(font.glyph_id(pc), font.glyph_id(c));
                }
                prev = Some(c);
                let glyph = font.scaled_glyph(c);
                let id = glyph.id;
                if let Some(q) = font.outline_glyph(glyph) {
                    let b = q.px_bounds();
                    // The bitmap backend puts the glyph's pixel box at the
                    // truncated pen and at half the size below the top.
                    let y_shift = ((size as f32) / 2.0 + b.min.y) as i32;
                    let u = f64::from(pen as i32) - f64::from(b.min.x) + f64::from(dx - min_x);
                    let v = f64::from(y_shift) - f64::from(b.min.y) + f64::from(dy - min_y);
                    placed.push(PlacedGlyph {
                        glyph: id.0,
                        map: rotate(style.transform(), pos, [scale, 0.0, 0.0, -scale, u, v]),
                    });
                    ids.push(id);
                }
                pen += font.h_advance(id);
            }
        }
        for id in ids {
            self.outline(id);
        }
        Some(placed)
    }
}

/// `map` (glyph units to the text's own frame) followed by the text's
/// rotation and its position. The bitmap backend rotates pixel indices,
/// so a pixel's area lands one pixel over from the rotated area: the
/// offsets of 1 keep the two the same.
fn rotate(t: FontTransform, pos: BackendCoord, m: [f64; 6]) -> [f64; 6] {
    let [a, b, c, d, e, f] = m;
    let (px, py) = (f64::from(pos.0), f64::from(pos.1));
    match t {
        FontTransform::None => [a, b, c, d, e + px, f + py],
        FontTransform::Rotate90 => [-b, a, -d, c, 1.0 - f + px, e + py],
        FontTransform::Rotate180 => [-a, -b, -c, -d, 1.0 - e + px, 1.0 - f + py],
        FontTransform::Rotate270 => [b, -a, d, -c, f + px, 1.0 - e + py],
    }
}

/// The backend's error: there is none to report but a font that would not
/// lay out.
#[derive(Debug)]
pub struct VectorError(String);

impl std::fmt::Display for VectorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for VectorError {}

type Drawn = Result<(), DrawingErrorKind<VectorError>>;

impl DrawingBackend for &mut Vector {
    type ErrorType = VectorError;

    fn get_size(&self) -> (u32, u32) {
        self.size
    }

    fn ensure_prepared(&mut self) -> Drawn {
        Ok(())
    }

    fn present(&mut self) -> Drawn {
        Ok(())
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Drawn {
        let (x, y) = (f64::from(point.0), f64::from(point.1));
        self.shapes.push(Shape::Fill {
            points: vec![(x, y), (x + 1.0, y), (x + 1.0, y + 1.0), (x, y + 1.0)],
            paint: color.into(),
        });
        Ok(())
    }

    fn draw_line<S: BackendStyle>(&mut self, from: BackendCoord, to: BackendCoord, s: &S) -> Drawn {
        self.draw_path([from, to], s)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        ul: BackendCoord,
        br: BackendCoord,
        s: &S,
        fill: bool,
    ) -> Drawn {
        let paint = Paint::from(s.color());
        if fill {
            // Inclusive corners: the bitmap fills both edge rows.
            let (x0, y0, x1, y1) = (
                f64::from(ul.0),
                f64::from(ul.1),
                f64::from(br.0) + 1.0,
                f64::from(br.1) + 1.0,
            );
            self.shapes.push(Shape::Fill {
                points: vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
                paint,
            });
        } else {
            let corners = [ul, (br.0, ul.1), br, (ul.0, br.1)];
            self.shapes.push(Shape::Stroke {
                points: corners.into_iter().map(centre).collect(),
                paint,
                width: f64::from(s.stroke_width()),
                closed: true,
            });
        }
        Ok(())
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        s: &S,
    ) -> Drawn {
        let points = without_inner_points(path.into_iter().map(centre));
        if points.len() > 1 {
            self.shapes.push(Shape::Stroke {
                points,
                paint: s.color().into(),
                width: f64::from(s.stroke_width()),
                closed: false,
            });
        }
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        c: BackendCoord,
        radius: u32,
        s: &S,
        fill: bool,
    ) -> Drawn {
        self.shapes.push(Shape::Circle {
            centre: centre(c),
            radius: f64::from(radius),
            paint: s.color().into(),
            fill,
        });
        Ok(())
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        s: &S,
    ) -> Drawn {
        let points: Vec<_> = vert.into_iter().map(centre).collect();
        if points.len() > 2 {
            self.shapes.push(Shape::Fill {
                points,
                paint: s.color().into(),
            });
        }
        Ok(())
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Drawn {
        if style.color().alpha == 0.0 {
            return Ok(());
        }
        let glyphs = self.layout(text, style, pos).ok_or_else(|| {
            DrawingErrorKind::DrawingError(VectorError(format!("text {text:?} did not lay out")))
        })?;
        self.shapes.push(Shape::Text {
            glyphs,
            paint: style.color().into(),
        });
        Ok(())
    }
}

/// The polyline through `points` with every point dropped that repeats
/// the one before or lies on the straight segment between its
/// neighbours, heading the same way: the same picture, and a curve of
/// thousands of samples on a few hundred pixels loses most of them.
fn without_inner_points(points: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for p in points {
        if out.last() == Some(&p) {
            continue;
        }
        if let [.., a, b] = out[..] {
            let (u, v) = ((b.0 - a.0, b.1 - a.1), (p.0 - b.0, p.1 - b.1));
            let straight = u.0 * v.1 - u.1 * v.0 == 0.0 && u.0 * v.0 + u.1 * v.1 > 0.0;
            if straight {
                out.pop();
            }
        }
        out.push(p);
    }
    out
}

/// A number for a file: at most `digits` decimals, no trailing zeros.
fn num(out: &mut String, v: f64, digits: usize) {
    out.push_str(&Number::decimals(digits).format(v));
}

fn hex(rgb: (u8, u8, u8)) -> String {
    format!("#{:02X}{:02X}{:02X}", rgb.0, rgb.1, rgb.2)
}

impl Vector {
    /// The drawing as one SVG document.
    pub fn svg(&self) -> String {
        let (w, h) = self.size;
        let mut out = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n"
        );
        if !self.outlines.is_empty() {
            out.push_str("<defs>\n");
            for (id, ops) in &self.outlines {
                out.push_str(&format!("<path id=\"g{id}\" d=\""));
                svg_path(&mut out, ops);
                out.push_str("\"/>\n");
            }
            out.push_str("</defs>\n");
        }
        let mut i = 0;
        while i < self.shapes.len() {
            i += self.svg_shape(&mut out, i);
        }
        out.push_str("</svg>\n");
        out
    }

    /// Writes shape `i` (and the strokes of the same style right after it,
    /// as one path); returns how many shapes it wrote.
    fn svg_shape(&self, out: &mut String, i: usize) -> usize {
        let opacity = |a: f64| {
            if a < 1.0 {
                format!(" opacity=\"{a:.3}\"")
            } else {
                String::new()
            }
        };
        match &self.shapes[i] {
            Shape::Stroke { paint, width, .. } => {
                let run = self.shapes[i..]
                    .iter()
                    .take_while(|s| matches!(s, Shape::Stroke { paint: p, width: w, .. } if p == paint && w == width))
                    .count();
                out.push_str(
                    "<path fill=\"none\" stroke-linejoin=\"round\" stroke-linecap=\"round\" d=\"",
                );
                for s in &self.shapes[i..i + run] {
                    if let Shape::Stroke { points, closed, .. } = s {
                        polyline(out, points, *closed);
                    }
                }
                let _ = writeln!(
                    out,
                    "\" stroke=\"{}\" stroke-width=\"{width}\"{}/>",
                    hex(paint.rgb),
                    opacity(paint.alpha)
                );
                run
            }
            Shape::Fill { points, paint } => {
                out.push_str("<path d=\"");
                polyline(out, points, true);
                let _ = writeln!(
                    out,
                    "\" fill=\"{}\"{}/>",
                    hex(paint.rgb),
                    opacity(paint.alpha)
                );
                1
            }
            Shape::Circle {
                centre,
                radius,
                paint,
                fill,
            } => {
                let ink = if *fill {
                    format!("fill=\"{}\"", hex(paint.rgb))
                } else {
                    format!("fill=\"none\" stroke=\"{}\"", hex(paint.rgb))
                };
                let _ = writeln!(
                    out,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{radius}\" {ink}{}/>",
                    centre.0,
                    centre.1,
                    opacity(paint.alpha)
                );
                1
            }
            Shape::Text { glyphs, paint } => {
                // One transform for the run (scale and rotation are the
                // same for all its glyphs), each glyph at its offset in
                // glyph units from the first.
                let Some(first) = glyphs.first() else {
                    return 1;
                };
                let [a, b, c, d, e, f] = first.map;
                let det = a * d - b * c;
                let _ = write!(
                    out,
                    "<g fill=\"{}\"{} transform=\"matrix(",
                    hex(paint.rgb),
                    opacity(paint.alpha)
                );
                for (k, v) in first.map.iter().enumerate() {
                    if k > 0 {
                        out.push(' ');
                    }
                    num(out, *v, if k < 4 { 6 } else { 2 });
                }
                out.push_str(")\">");
                for g in glyphs {
                    let (de, df) = (g.map[4] - e, g.map[5] - f);
                    let (u, v) = ((d * de - c * df) / det, (a * df - b * de) / det);
                    let _ = write!(out, "<use href=\"#g{}\"", g.glyph);
                    if u.abs() >= 0.05 {
                        out.push_str(" x=\"");
                        num(out, u, 1);
                        out.push('"');
                    }
                    if v.abs() >= 0.05 {
                        out.push_str(" y=\"");
                        num(out, v, 1);
                        out.push('"');
                    }
                    out.push_str("/>");
                }
                out.push_str("</g>\n");
                1
            }
        }
    }
}

/// `M x y` then relative steps (SVG 1.1, §8.3): `h dx` along a row, `v dy`
/// along a column, `l dx dy` otherwise, a command letter only where it
/// changes and a space only between two numbers where no minus sign
/// parts them. A curve drawn to the pixel is mostly unit steps along a
/// row or a column: `v-1h2` where `l0 -1 2 0` was written, the same path.
fn polyline(out: &mut String, points: &[(f64, f64)], closed: bool) {
    let Some(&(x0, y0)) = points.first() else {
        return;
    };
    out.push('M');
    num(out, x0, 2);
    out.push(' ');
    num(out, y0, 2);
    let mut command = 'M';
    let mut last = (x0, y0);
    let mut text = String::new();
    for &(x, y) in &points[1..] {
        let (dx, dy) = (x - last.0, y - last.1);
        let (next, args): (char, &[f64]) = match (dx == 0.0, dy == 0.0) {
            (false, true) => ('h', &[dx]),
            (true, false) => ('v', &[dy]),
            _ => ('l', &[dx, dy]),
        };
        let mut after_command = next != command;
        if after_command {
            out.push(next);
            command = next;
        }
        for &a in args {
            text.clear();
            num(&mut text, a, 2);
            if !after_command && !text.starts_with('-') {
                out.push(' ');
            }
            out.push_str(&text);
            after_command = false;
        }
        last = (x, y);
    }
    if closed {
        out.push('z');
    }
}

fn svg_path(out: &mut String, ops: &[PathOp]) {
    let n = |out: &mut String, v: f32| {
        if !out.ends_with(|c: char| c.is_ascii_alphabetic()) && v >= 0.0 {
            out.push(' ');
        }
        num(out, f64::from(v), 0);
    };
    for op in ops {
        match *op {
            PathOp::Move(x, y) => {
                out.push('M');
                n(out, x);
                n(out, y);
            }
            PathOp::Line(x, y) => {
                out.push('L');
                n(out, x);
                n(out, y);
            }
            PathOp::Quad(a, b, x, y) => {
                out.push('Q');
                for v in [a, b, x, y] {
                    n(out, v);
                }
            }
            PathOp::Cubic(a, b, c, d, x, y) => {
                out.push('C');
                for v in [a, b, c, d, x, y] {
                    n(out, v);
                }
            }
        }
    }
}

impl Vector {
    /// The drawing as a one-page PDF (ISO 32000-1) `width_pt` points wide,
    /// the height in proportion: vector paths, the text as the same glyph
    /// outlines (form XObjects), opacity by ExtGState, the page's content
    /// stream deflated.
    pub fn pdf(&self, width_pt: f64) -> Vec<u8> {
        let (w, h) = (f64::from(self.size.0), f64::from(self.size.1));
        let k = width_pt / w;
        let (pw, ph) = (width_pt, h * k);
        let alphas = self.alphas();
        let mut content = String::new();
        let _ = writeln!(content, "{k:.6} 0 0 {:.6} 0 {ph:.4} cm", -k);
        for s in &self.shapes {
            pdf_shape(&mut content, s, &alphas);
        }
        let mut objects: Vec<Vec<u8>> = Vec::new();
        // 1 catalog, 2 pages, 3 page, 4 content, then glyphs and states.
        objects.push(b"<< /Type /Catalog /Pages 2 0 R >>".to_vec());
        objects.push(b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>".to_vec());
        let first_glyph = 5;
        let glyph_refs: String = self
            .outlines
            .keys()
            .enumerate()
            .map(|(n, id)| format!("/G{id} {} 0 R ", first_glyph + n))
            .collect();
        let first_state = first_glyph + self.outlines.len();
        let state_refs: String = (0..alphas.len())
            .map(|n| format!("/A{n} {} 0 R ", first_state + n))
            .collect();
        objects.push(
            format!(
                "<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {pw:.3} {ph:.3}] /Contents 4 0 R /Resources << /XObject << {glyph_refs}>> /ExtGState << {state_refs}>> >> >>"
            )
            .into_bytes(),
        );
        objects.push(deflated_stream("", content.as_bytes()));
        let em = GLYPH_UNITS_PER_EM;
        for ops in self.outlines.values() {
            let mut path = String::new();
            pdf_path(&mut path, ops);
            path.push_str("f\n");
            objects.push(deflated_stream(
                &format!(
                    "/Type /XObject /Subtype /Form /BBox [{} {} {} {}] ",
                    -em,
                    -em,
                    2.0 * em,
                    2.0 * em
                ),
                path.as_bytes(),
            ));
        }
        for a in &alphas {
            objects.push(format!("<< /Type /ExtGState /ca {a:.3} /CA {a:.3} >>").into_bytes());
        }
        assemble_pdf(&objects)
    }

    /// The distinct opacities below 1, each an ExtGState.
    fn alphas(&self) -> Vec<f64> {
        let mut out: Vec<f64> = Vec::new();
        for s in &self.shapes {
            let a = match s {
                Shape::Stroke { paint, .. }
                | Shape::Fill { paint, .. }
                | Shape::Circle { paint, .. }
                | Shape::Text { paint, .. } => paint.alpha,
            };
            if a < 1.0 && !out.contains(&a) {
                out.push(a);
            }
        }
        out
    }
}

fn pdf_colour(out: &mut String, p: Paint, alphas: &[f64], stroke: bool) {
    let (r, g, b) = p.rgb;
    let f = |c: u8| f64::from(c) / 255.0;
    let op = if stroke { "RG" } else { "rg" };
    let _ = writeln!(out, "{:.4} {:.4} {:.4} {op}", f(r), f(g), f(b));
    if let Some(n) = alphas.iter().position(|&a| a == p.alpha) {
        let _ = writeln!(out, "/A{n} gs");
    }
}

fn pdf_shape(out: &mut String, s: &Shape, alphas: &[f64]) {
    out.push_str("q\n");
    match s {
        Shape::Stroke {
            points,
            paint,
            width,
            closed,
        } => {
            pdf_colour(out, *paint, alphas, true);
            let _ = writeln!(out, "{width} w 1 J 1 j");
            pdf_polyline(out, points);
            out.push_str(if *closed { "s\n" } else { "S\n" });
        }
        Shape::Fill { points, paint } => {
            pdf_colour(out, *paint, alphas, false);
            pdf_polyline(out, points);
            out.push_str("f\n");
        }
        Shape::Circle {
            centre,
            radius,
            paint,
            fill,
        } => {
            pdf_colour(out, *paint, alphas, !fill);
            // Four cubic arcs; κ = 4(√2 − 1)/3 puts each on the circle
            // within 0.03 % of the radius.
            let (x, y, r) = (centre.0, centre.1, *radius);
            let c = 0.552_284_749_8 * r;
            let _ = write!(
                out,
                "{} {y} m {} {} {} {} {x} {} c {} {} {} {} {} {y} c {} {} {} {} {x} {} c {} {} {} {} {} {y} c ",
                x + r,
                x + r,
                y + c,
                x + c,
                y + r,
                y + r,
                x - c,
                y + r,
                x - r,
                y + c,
                x - r,
                x - r,
                y - c,
                x - c,
                y - r,
                y - r,
                x + c,
                y - r,
                x + r,
                y - c,
                x + r
            );
            out.push_str(if *fill { "f\n" } else { "S\n" });
        }
        Shape::Text { glyphs, paint } => {
            pdf_colour(out, *paint, alphas, false);
            for g in glyphs {
                let m = g.map;
                let _ = writeln!(
                    out,
                    "q {:.6} {:.6} {:.6} {:.6} {:.3} {:.3} cm /G{} Do Q",
                    m[0], m[1], m[2], m[3], m[4], m[5], g.glyph
                );
            }
        }
    }
    out.push_str("Q\n");
}

fn pdf_polyline(out: &mut String, points: &[(f64, f64)]) {
    for (k, (x, y)) in points.iter().enumerate() {
        num(out, *x, 2);
        out.push(' ');
        num(out, *y, 2);
        out.push_str(if k == 0 { " m\n" } else { " l\n" });
    }
}

fn pdf_path(out: &mut String, ops: &[PathOp]) {
    let mut at = (0f32, 0f32);
    for op in ops {
        let _ = match *op {
            PathOp::Move(x, y) => writeln!(out, "{x} {y} m"),
            PathOp::Line(x, y) => writeln!(out, "{x} {y} l"),
            // A quadratic as the cubic with the same curve: controls two
            // thirds of the way from each end to the quadratic's control.
            PathOp::Quad(cx, cy, x, y) => writeln!(
                out,
                "{} {} {} {} {x} {y} c",
                at.0 + 2.0 / 3.0 * (cx - at.0),
                at.1 + 2.0 / 3.0 * (cy - at.1),
                x + 2.0 / 3.0 * (cx - x),
                y + 2.0 / 3.0 * (cy - y)
            ),
            PathOp::Cubic(a, b, c, d, x, y) => writeln!(out, "{a} {b} {c} {d} {x} {y} c"),
        };
        at = op.end();
    }
}

fn deflated_stream(dict: &str, data: &[u8]) -> Vec<u8> {
    use std::io::Write as _;
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(6));
    // Writing to a Vec cannot fail.
    let _ = z.write_all(data);
    let body = z.finish().unwrap_or_default();
    let mut out = format!(
        "<< {dict}/Length {} /Filter /FlateDecode >>\nstream\n",
        body.len()
    )
    .into_bytes();
    out.extend(body);
    out.extend(b"\nendstream");
    out
}

/// The file: header, numbered objects, the cross-reference table with
/// each object's byte offset, and the trailer.
fn assemble_pdf(objects: &[Vec<u8>]) -> Vec<u8> {
    let mut pdf = b"%PDF-1.4\n%\xE2\xE3\xCF\xD3\n".to_vec();
    let mut offsets = Vec::with_capacity(objects.len());
    for (n, body) in objects.iter().enumerate() {
        offsets.push(pdf.len());
        pdf.extend(format!("{} 0 obj\n", n + 1).as_bytes());
        pdf.extend(body);
        pdf.extend(b"\nendobj\n");
    }
    let xref = pdf.len();
    pdf.extend(format!("xref\n0 {}\n0000000000 65535 f \n", objects.len() + 1).as_bytes());
    for o in offsets {
        pdf.extend(format!("{o:010} 00000 n \n").as_bytes());
    }
    pdf.extend(
        format!(
            "trailer\n<< /Size {} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n",
            objects.len() + 1
        )
        .as_bytes(),
    );
    pdf
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::figure::{DEJAVU_SANS, FAMILY, register_font};
    use plotters::prelude::*;
    use plotters::style::text_anchor::{HPos as H, Pos, VPos as V};

    /// The box of every glyph outline's points as placed on the canvas.
    fn outline_box(v: &Vector) -> (f64, f64, f64, f64) {
        let mut b = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for s in &v.shapes {
            let Shape::Text { glyphs, .. } = s else {
                continue;
            };
            for g in glyphs {
                let m = g.map;
                for op in &v.outlines[&g.glyph] {
                    let (x, y) = op.end();
                    let (x, y) = (f64::from(x), f64::from(y));
                    let (px, py) = (m[0] * x + m[2] * y + m[4], m[1] * x + m[3] * y + m[5]);
                    b = (b.0.min(px), b.1.min(py), b.2.max(px), b.3.max(py));
                }
            }
        }
        b
    }

    /// The box of the pixels the bitmap backend inked.
    fn ink_box(rgb: &[u8], w: u32) -> (f64, f64, f64, f64) {
        let mut b = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (i, px) in rgb.chunks(3).enumerate() {
            if px.iter().any(|&c| c < 160) {
                let (x, y) = ((i as u32 % w) as f64, (i as u32 / w) as f64);
                b = (b.0.min(x), b.1.min(y), b.2.max(x + 1.0), b.3.max(y + 1.0));
            }
        }
        b
    }

    #[test]
    fn glyph_outlines_sit_where_the_bitmap_draws_the_text() {
        register_font().unwrap();
        let size = (400u32, 400u32);
        let cases = [
            (FontTransform::None, Pos::new(H::Left, V::Top)),
            (FontTransform::None, Pos::new(H::Center, V::Center)),
            (FontTransform::None, Pos::new(H::Right, V::Bottom)),
            (FontTransform::Rotate270, Pos::new(H::Center, V::Center)),
            (FontTransform::Rotate90, Pos::new(H::Left, V::Top)),
        ];
        for (case, (transform, pos)) in cases.into_iter().enumerate() {
            let style = TextStyle::from((FAMILY, 31.0).into_font())
                .transform(transform)
                .pos(pos);
            let text = "Hg 0.5 γ (dB)";
            let mut v = Vector::new(size, DEJAVU_SANS).unwrap();
            (&mut v)
                .into_drawing_area()
                .draw_text(text, &style, (200, 200))
                .unwrap();
            let mut rgb = vec![255u8; (size.0 * size.1 * 3) as usize];
            BitMapBackend::with_buffer(&mut rgb, size)
                .into_drawing_area()
                .draw_text(text, &style, (200, 200))
                .unwrap();
            let (o, ink) = (outline_box(&v), ink_box(&rgb, size.0));
            // Anti-aliased edges light the pixel an outline only grazes.
            let off = [o.0 - ink.0, o.1 - ink.1, o.2 - ink.2, o.3 - ink.3];
            assert!(
                off.iter().all(|d| d.abs() <= 1.5),
                "case {case}: outline {o:?} against ink {ink:?}"
            );
        }
    }

    /// The absolute points of a path `polyline` wrote, read back by the
    /// SVG grammar it uses: `M x y`, then `h`, `v` and `l` relative steps,
    /// a number ending at a space, a minus sign or a command letter.
    fn read_polyline(d: &str) -> Vec<(f64, f64)> {
        let mut items: Vec<(char, Vec<f64>)> = Vec::new();
        let mut number = String::new();
        let end_number = |number: &mut String, items: &mut Vec<(char, Vec<f64>)>| {
            if !number.is_empty() {
                let v = number
                    .parse()
                    .unwrap_or_else(|_| panic!("{number:?} in {d}"));
                items.last_mut().expect("a command first").1.push(v);
                number.clear();
            }
        };
        for c in d.chars() {
            match c {
                'M' | 'h' | 'v' | 'l' => {
                    end_number(&mut number, &mut items);
                    items.push((c, Vec::new()));
                }
                ' ' => end_number(&mut number, &mut items),
                '-' => {
                    end_number(&mut number, &mut items);
                    number.push(c);
                }
                c => number.push(c),
            }
        }
        end_number(&mut number, &mut items);
        let mut at = (0.0, 0.0);
        let mut points = Vec::new();
        for (command, numbers) in items {
            let step = if matches!(command, 'M' | 'l') { 2 } else { 1 };
            for chunk in numbers.chunks(step) {
                at = match (command, chunk) {
                    ('M', [x, y]) => (*x, *y),
                    ('l', [x, y]) => (at.0 + x, at.1 + y),
                    ('h', [x]) => (at.0 + x, at.1),
                    ('v', [y]) => (at.0, at.1 + y),
                    other => panic!("unreadable {other:?} in {d}"),
                };
                points.push(at);
            }
        }
        points
    }

    #[test]
    fn polylines_read_back_to_their_points_with_the_shortest_commands() {
        let p = [
            (88.5, 492.5),
            (88.5, 491.5),
            (90.5, 491.5),
            (90.5, 490.5),
            (92.5, 490.5),
            (93.5, 489.5),
            (94.5, 491.25),
            (94.5, 495.0),
            (90.0, 495.0),
        ];
        let mut d = String::new();
        polyline(&mut d, &p, false);
        assert_eq!(d, "M88.5 492.5v-1h2v-1h2l1-1 1 1.75v3.75h-4.5");
        assert_eq!(read_polyline(&d), p);
    }

    #[test]
    fn straight_runs_and_repeats_are_one_segment() {
        let p = [
            (0.0, 0.0),
            (1.0, 1.0),
            (1.0, 1.0),
            (2.0, 2.0),
            (3.0, 2.0),
            (2.0, 2.0),
            (2.0, 5.0),
        ];
        // The turn back at (3, 2) is kept: it is drawn.
        assert_eq!(
            without_inner_points(p.into_iter()),
            [(0.0, 0.0), (2.0, 2.0), (3.0, 2.0), (2.0, 2.0), (2.0, 5.0)]
        );
    }

    #[test]
    fn the_pdf_is_well_formed() {
        register_font().unwrap();
        let mut v = Vector::new((300, 200), DEJAVU_SANS).unwrap();
        {
            let root = (&mut v).into_drawing_area();
            root.fill(&WHITE).unwrap();
            root.draw(&Circle::new((50, 50), 10, RED.filled())).unwrap();
            root.draw(&Rectangle::new(
                [(10, 10), (100, 60)],
                BLUE.mix(0.5).filled(),
            ))
            .unwrap();
            root.draw_text(
                "Hz",
                &TextStyle::from((FAMILY, 15.0).into_font()),
                (120, 100),
            )
            .unwrap();
        }
        let pdf = v.pdf(150.0);
        let find = |needle: &[u8], from: usize| {
            pdf[from..]
                .windows(needle.len())
                .position(|w| w == needle)
                .map(|i| i + from)
        };
        let starts = |at: usize, s: &str| pdf[at..].starts_with(s.as_bytes());
        let number = |at: usize| -> usize {
            let digits: Vec<u8> = pdf[at..]
                .iter()
                .copied()
                .take_while(u8::is_ascii_digit)
                .collect();
            String::from_utf8(digits).unwrap().parse().unwrap()
        };
        // Every cross-reference entry points at its object's header.
        let tail = pdf.windows(10).rposition(|w| w == b"startxref\n").unwrap();
        let xref = number(tail + 10);
        assert!(
            starts(xref, "xref\n0 8\n"),
            "catalog, pages, page, content, two glyphs, one opacity"
        );
        for n in 1..=7 {
            let entry = xref + "xref\n0 8\n".len() + 20 * n;
            assert!(starts(entry + 10, " 00000 n \n"), "entry {n}");
            assert!(starts(number(entry), &format!("{n} 0 obj")), "object {n}");
        }
        assert!(find(b"/MediaBox [0 0 150.000 100.000]", 0).is_some());
        // Each stream's /Length is its bytes: 4 streams, content and glyphs.
        let mut at = 0;
        let mut streams = 0;
        while let Some(i) = find(b"/Length ", at) {
            let len = number(i + 8);
            let start = find(b"stream\n", i).unwrap() + 7;
            assert!(starts(start + len, "\nendstream"));
            streams += 1;
            at = start + len;
        }
        assert_eq!(streams, 3, "the page and two glyphs");
        let svg = v.svg();
        assert!(svg.contains("opacity=\"0.500\"") && svg.contains("<use href=\"#g"));
        assert!(!svg.contains("<text"));
    }
}
