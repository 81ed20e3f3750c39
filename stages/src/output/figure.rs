//! Figures as data: a line chart rendered to SVG text and PNG bytes in memory.
//!
//! Stages describe what to draw ([`LineChart`]); [`render`] turns it into
//! bytes and the engine writes them. Text is drawn with DejaVu Sans, embedded
//! in the binary (its licence is in `stages/assets/`), so a PNG comes out the
//! same on a machine with no fonts installed, and nothing in the bytes
//! depends on the time or the machine: two renders are byte-identical.

use crate::error::{Error, Result};
use crate::output::number::Number;
use crate::output::vector::Vector;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::sync::OnceLock;

pub(crate) static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

pub(crate) fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::numerical(
            "figure rendering",
            "the embedded font did not load",
        ))
    }
}

/// One curve of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Points joined by a line: a sampled curve.
    Line,
    /// Separate points: estimates, one per item.
    Markers,
}

impl Series {
    /// A curve through `points`.
    pub fn line(label: &str, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.to_owned(),
            points,
            style: Style::Line,
        }
    }

    /// Unconnected `points`.
    pub fn markers(label: &str, points: Vec<(f64, f64)>) -> Self {
        Series {
            style: Style::Markers,
            ..Series::line(label, points)
        }
    }

    /// The same series with every `y` multiplied by `factor` (a unit change).
    pub fn scaled_y(mut self, factor: f64) -> Self {
        for p in &mut self.points {
            p.1 *= factor;
        }
        self
    }
}

/// The points of a sampled curve that draw the same picture `columns`
/// pixels wide: in each pixel column of the x range (on the axis' own
/// scale), the lowest and the highest point, in their order. Peaks and
/// the envelope of a long record survive, and a figure of a million-sample
/// record stays a few hundred kilobytes. This is the min/max half of M4
/// aggregation (Jugel et al., *M4: a visualization-oriented time series
/// data aggregation*, PVLDB 7(10), 2014): at the figure's width the drawn
/// column spans are the same; only the joins between columns may move
/// within them. Curves of up to two points a column are kept whole.
pub fn decimate(points: &[(f64, f64)], axis: Axis, columns: usize) -> Vec<(f64, f64)> {
    if points.len() <= 2 * columns || columns == 0 {
        return points.to_vec();
    }
    let scale = |x: f64| match axis {
        Axis::Linear => x,
        Axis::Log => x.ln(),
    };
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(scale(p.0)), b.max(scale(p.0)))
        });
    let width = (hi - lo).max(f64::MIN_POSITIVE);
    let column = |x: f64| (((scale(x) - lo) / width * columns as f64) as usize).min(columns - 1);
    let mut out = Vec::with_capacity(2 * columns);
    let mut start = 0;
    while start < points.len() {
        let c = column(points[start].0);
        let end = start
            + points[start..]
                .iter()
                .position(|p| column(p.0) != c)
                .unwrap_or(points.len() - start);
        let run = &points[start..end];
        let (i, low) = min_by_y(run, |a, b| a.total_cmp(b));
        let (j, high) = min_by_y(run, |a, b| b.total_cmp(a));
        match i.cmp(&j) {
            std::cmp::Ordering::Less => out.extend([low, high]),
            std::cmp::Ordering::Greater => out.extend([high, low]),
            std::cmp::Ordering::Equal => out.push(low),
        }
        start = end;
    }
    out
}

/// The first point of `run` that is least by `order` on `y`, with its index.
fn min_by_y(
    run: &[(f64, f64)],
    order: impl Fn(&f64, &f64) -> std::cmp::Ordering,
) -> (usize, (f64, f64)) {
    let mut best = 0;
    for (k, p) in run.iter().enumerate() {
        if order(&p.1, &run[best].1) == std::cmp::Ordering::Less {
            best = k;
        }
    }
    (best, run[best])
}

/// Scale of the horizontal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    Linear,
    Log,
}

/// What to draw: curves on one pair of axes.
#[derive(Debug, Clone, PartialEq)]
pub struct LineChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_axis: Axis,
    pub series: Vec<Series>,
}

/// Which forms of a figure are drawn. The screen's (SVG, PNG and the
/// curves, what the report shows) by default; the print layout's (PNG at
/// 300 dpi and PDF) only when asked: they are two thirds of a figure's
/// drawing time and of its bytes. `Nothing`: no figure at all (a sweep's
/// point, whose figures no one reads).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Forms {
    Nothing,
    #[default]
    Screen,
    ScreenAndPrint,
}

/// A figure's print forms.
#[derive(Debug, Clone, PartialEq)]
pub struct PrintForms {
    /// The [`PRINT`] layout at 300 dpi.
    pub png: Vec<u8>,
    /// The print layout as a vector PDF a LaTeX document can include.
    pub pdf: Vec<u8>,
}

/// A rendered figure; `name` is the file stem the engine writes it under.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub name: String,
    /// For screens: the [`SIZE`] layout, text as glyph outlines.
    pub svg: String,
    /// The same picture as [`Figure::svg`], in pixels.
    pub png: Vec<u8>,
    /// For print, when [`Forms::ScreenAndPrint`] asked for it.
    pub print: Option<PrintForms>,
    /// The curves as drawn, for the report's interactive figures: their
    /// JSON ([`chart_json`]) as a gzip member ([`gzip`]), which is how it
    /// is published and inlined; none for a matrix.
    pub chart: Option<Vec<u8>>,
}

/// Pixel size of every figure on screen.
pub const SIZE: (u32, u32) = (960, 640);

/// The print layout: a single column (3.5 in) at 300 dpi. Text, lines and
/// margins are [`PRINT_SCALE`] times their screen sizes on a canvas
/// [`PRINT_SCALE`] times 540 × 360: a column is narrower than a screen, so
/// the print layout gives the curves less room and the text more, and
/// its labels come out at 7 pt.
pub const PRINT: (u32, u32) = (1050, 700);
const PRINT_SCALE: f64 = 1050.0 / 540.0;
/// The column width of the PDF, in points.
pub const PRINT_WIDTH_PT: f64 = 252.0;

/// Height of a figure of `panels` stacked panels, each two thirds of a
/// single chart.
fn stacked((w, h): (u32, u32), panels: usize) -> (u32, u32) {
    match panels {
        1 => (w, h),
        n => (w, h * 2 / 3 * n as u32),
    }
}

/// A colour-blind-safe palette (Okabe & Ito, 2008), cycled.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

fn draw_error<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> Error {
    Error::numerical("figure rendering", e.to_string())
}

fn bounds(chart: &LineChart) -> Result<((f64, f64), (f64, f64))> {
    let pts = chart.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        if !x.is_finite() || !y.is_finite() || (chart.x_axis == Axis::Log && x <= 0.0) {
            return Err(Error::numerical(
                format!("figure \"{}\"", chart.title),
                format!("point ({x}, {y}) cannot be drawn on this axis"),
            ));
        }
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return Err(Error::numerical(
            format!("figure \"{}\"", chart.title),
            "no points to draw",
        ));
    }
    if x0 == x1 {
        (x0, x1) = (x0 - 0.5 * x0.abs().max(1.0), x1 + 0.5 * x1.abs().max(1.0));
    }
    let pad = 0.05 * (y1 - y0).max(1e-300 + y1.abs() * 1e-6);
    Ok(((x0, x1), (y0 - pad, y1 + pad)))
}

/// Pixel sizes of one layout, `scale` times the screen's.
#[derive(Debug, Clone, Copy)]
struct Layout {
    scale: f64,
}

impl Layout {
    const SCREEN: Layout = Layout { scale: 1.0 };
    const PRINT: Layout = Layout { scale: PRINT_SCALE };

    fn px(self, v: f64) -> u32 {
        (v * self.scale).round() as u32
    }

    fn font(self, v: f64) -> f64 {
        v * self.scale
    }
}

/// The title's lines and font size: one line at 24 px when it fits the
/// width, else the largest size down to 15 px at which it wraps into two
/// lines, else three lines at 15 px (sizes at the screen's scale).
fn title_lines(title: &str, width: u32, l: Layout) -> (Vec<String>, f64) {
    let room = f64::from(width) - 2.0 * f64::from(l.px(16.0));
    let wide = |text: &str, size: f64| {
        (FAMILY, size)
            .into_font()
            .box_size(text)
            .map_or(0.0, |(w, _)| f64::from(w))
    };
    let wrap = |size: f64| {
        let mut lines: Vec<String> = Vec::new();
        for word in title.split(' ') {
            match lines.last_mut() {
                Some(line) if wide(&format!("{line} {word}"), size) <= room => {
                    line.push(' ');
                    line.push_str(word);
                }
                _ => lines.push(word.to_owned()),
            }
        }
        lines
    };
    let (full, least) = (l.font(24.0), l.font(15.0));
    if wide(title, full) <= room {
        return (vec![title.to_owned()], full);
    }
    let mut size = full;
    while size > least {
        let lines = wrap(size);
        if lines.len() <= 2 {
            return (lines, size);
        }
        size = (size - l.font(1.0)).max(least);
    }
    (wrap(least), least)
}

/// Draws the title centred at the top of `root`; returns the area below.
fn draw_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    l: Layout,
) -> std::result::Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = root.dim_in_pixel();
    let (lines, size) = title_lines(title, w, l);
    let style = TextStyle::from((FAMILY, size).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    let top = l.px(16.0) as i32;
    let step = (size * 1.2).round() as i32;
    for (i, line) in lines.iter().enumerate() {
        root.draw_text(line, &style, ((w / 2) as i32, top + i as i32 * step))?;
    }
    let used = top + lines.len() as i32 * step;
    Ok(root.split_vertically(used).1)
}

fn draw<DB, X>(
    root: &DrawingArea<DB, Shift>,
    chart: &LineChart,
    x: X,
    y: (f64, f64),
    l: Layout,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    root.fill(&WHITE)?;
    let area = draw_title(root, &chart.title, l)?;
    let legend = Legend::lay_out(chart, area.dim_in_pixel().0, l);
    let (plot, band) = area.split_vertically(area.dim_in_pixel().1 as i32 - legend.height);
    let mut c = ChartBuilder::on(&plot)
        .margin(l.px(16.0))
        .margin_top(l.px(8.0))
        .margin_bottom(l.px(4.0))
        .x_label_area_size(l.px(48.0))
        .y_label_area_size(l.px(72.0))
        .build_cartesian_2d(x, y.0..y.1)?;
    let x_span = x_span(chart);
    // Labels at least two text heights apart: a stacked panel
    // at print size has room for a few only.
    let (plot_w, plot_h) = c.plotting_area().dim_in_pixel();
    let room = |px: u32, per: f64| ((f64::from(px) / (per * l.font(15.0))) as usize).clamp(3, 10);
    c.configure_mesh()
        .y_labels(room(plot_h, 2.0))
        .x_labels(room(plot_w, 5.0))
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style((FAMILY, l.font(15.0)))
        .axis_desc_style((FAMILY, l.font(16.0)))
        .x_label_formatter(&|v| format_tick(*v, x_span))
        .y_label_formatter(&|v| format_tick(*v, y.1 - y.0))
        .light_line_style(RGBColor(235, 235, 235))
        // A light line at most every quarter of a label step: plotters'
        // default of ten made a third of every SVG's bytes and a grid too
        // fine to read.
        .max_light_lines(4)
        .draw()?;
    let stroke = l.px(2.0).max(1);
    for (i, s) in chart.series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        match s.style {
            Style::Line => c.draw_series(LineSeries::new(
                decimate(&s.points, chart.x_axis, SIZE.0 as usize),
                colour.stroke_width(stroke),
            ))?,
            Style::Markers => c.draw_series(
                s.points
                    .iter()
                    .map(|&p| Circle::new(p, l.px(5.0), colour.filled())),
            )?,
        };
    }
    legend.draw(&band, chart, l)
}

/// The legend, in a band under the plot rather than on it: on a chart
/// whose curves fill every corner (Figures 4-1 and 8-4) a legend inside
/// the axes covers traces or peaks wherever it goes. Entries flow left
/// to right in rows, each a key (the line or marker) and its label.
struct Legend {
    /// Each entry's (row, x offset).
    places: Vec<(i32, i32)>,
    height: i32,
}

impl Legend {
    fn font(l: Layout) -> FontDesc<'static> {
        (FAMILY, l.font(14.0)).into_font()
    }

    fn line(l: Layout) -> i32 {
        (l.font(14.0) * 1.5).round() as i32
    }

    fn lay_out(chart: &LineChart, width: u32, l: Layout) -> Legend {
        let font = Legend::font(l);
        let (left, key, gap) = (l.px(88.0) as i32, l.px(34.0) as i32, l.px(22.0) as i32);
        let right = width as i32 - l.px(16.0) as i32;
        let (mut row, mut at) = (0, left);
        let mut places = Vec::with_capacity(chart.series.len());
        for s in &chart.series {
            let w = key + font.box_size(&s.label).map_or(0, |(w, _)| w as i32);
            if at > left && at + w > right {
                row += 1;
                at = left;
            }
            places.push((row, at));
            at += w + gap;
        }
        // A single curve needs no key: the title says what it is.
        if chart.series.len() < 2 {
            places.clear();
        }
        let rows = if places.is_empty() { 0 } else { row + 1 };
        Legend {
            places,
            height: rows * Legend::line(l) + if rows > 0 { l.px(8.0) as i32 } else { 0 },
        }
    }

    fn draw<DB: DrawingBackend>(
        &self,
        band: &DrawingArea<DB, Shift>,
        chart: &LineChart,
        l: Layout,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let style = TextStyle::from(Legend::font(l)).pos(Pos::new(HPos::Left, VPos::Center));
        let (stroke, key) = (l.px(2.0).max(1), l.px(24.0) as i32);
        for (i, (s, &(row, x))) in chart.series.iter().zip(&self.places).enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let y = row * Legend::line(l) + Legend::line(l) / 2;
            match s.style {
                Style::Line => band.draw(&PathElement::new(
                    vec![(x, y), (x + key, y)],
                    colour.stroke_width(stroke),
                ))?,
                Style::Markers => {
                    band.draw(&Circle::new((x + key / 2, y), l.px(5.0), colour.filled()))?;
                }
            }
            band.draw_text(&s.label, &style, (x + key + l.px(8.0) as i32, y))?;
        }
        Ok(())
    }
}

/// The x range of the points, for the tick labels.
fn x_span(chart: &LineChart) -> f64 {
    let xs = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0));
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    hi - lo
}

/// Tick labels short enough not to be clipped: plain below 1e4, else
/// scientific. A value within 1e-9 of the axis' `span` of zero is zero: the
/// ticks are sums of steps, and the one at zero lands at ±1e-17 or so.
fn format_tick(v: f64, span: f64) -> String {
    let a = v.abs();
    if a == 0.0 || a <= 1e-9 * span.abs() {
        "0".into()
    } else {
        const TICK: Number = Number::decimals(3).plain_in(1e-3, 1e4, 1);
        TICK.format(v)
    }
}

fn render_into<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    charts: &[LineChart],
    l: Layout,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (area, chart) in root.split_evenly((charts.len(), 1)).iter().zip(charts) {
        let ((x0, x1), y) = bounds(chart)?;
        match chart.x_axis {
            Axis::Linear => draw(area, chart, x0..x1, y, l),
            Axis::Log => draw(area, chart, (x0..x1).log_scale(), y, l),
        }
        .map_err(draw_error)?;
    }
    // Once, for the whole figure: the SVG backend closes the document here.
    root.present().map_err(draw_error)
}

/// A matrix of values in [0, 1] as shaded cells with their values (a MAC
/// matrix): a row per `rows` label, bottom up, a column per `columns` label.
#[derive(Debug, Clone, PartialEq)]
pub struct MatrixChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub columns: Vec<String>,
    pub rows: Vec<String>,
    /// `values[row][column]`.
    pub values: Vec<Vec<f64>>,
}

fn draw_matrix<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    m: &MatrixChart,
    l: Layout,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    use plotters::coord::ranged1d::SegmentValue::{CenterOf, Exact};
    root.fill(&WHITE)?;
    let area = draw_title(root, &m.title, l)?;
    let (nc, nr) = (m.columns.len() as i32, m.rows.len() as i32);
    let mut c = ChartBuilder::on(&area)
        .margin(l.px(16.0))
        .margin_top(l.px(8.0))
        .x_label_area_size(l.px(48.0))
        .y_label_area_size(l.px(72.0))
        // A segmented `a..b` has a segment for each of a..=b.
        .build_cartesian_2d((0..nc - 1).into_segmented(), (0..nr - 1).into_segmented())?;
    let label = |names: &[String], v: &plotters::coord::ranged1d::SegmentValue<i32>| match v {
        CenterOf(i) => names.get(*i as usize).cloned().unwrap_or_default(),
        _ => String::new(),
    };
    c.configure_mesh()
        .disable_mesh()
        .x_desc(&m.x_label)
        .y_desc(&m.y_label)
        .label_style((FAMILY, l.font(15.0)))
        .axis_desc_style((FAMILY, l.font(16.0)))
        .x_label_formatter(&|v| label(&m.columns, v))
        .y_label_formatter(&|v| label(&m.rows, v))
        .draw()?;
    let cells = (0..nr).flat_map(|r| (0..nc).map(move |col| (r, col)));
    let value = |r: i32, col: i32| m.values[r as usize][col as usize].clamp(0.0, 1.0);
    // White at 0 to the palette's first colour at 1.
    let shade = |v: f64| {
        let RGBColor(r, g, b) = PALETTE[0];
        let mix = |t: u8| (255.0 + v * (f64::from(t) - 255.0)).round() as u8;
        RGBColor(mix(r), mix(g), mix(b))
    };
    c.draw_series(cells.clone().map(|(r, col)| {
        let corners = [(Exact(col), Exact(r)), (Exact(col + 1), Exact(r + 1))];
        Rectangle::new(corners, shade(value(r, col)).filled())
    }))?;
    c.draw_series(cells.map(|(r, col)| {
        let v = value(r, col);
        let ink: &'static RGBColor = if v > 0.6 { &WHITE } else { &BLACK };
        let style = TextStyle::from((FAMILY, l.font(15.0)).into_font())
            .color(ink)
            .pos(Pos::new(HPos::Center, VPos::Center));
        Text::new(format!("{v:.2}"), (CenterOf(col), CenterOf(r)), style)
    }))?;
    Ok(())
}

/// Renders a matrix chart in every form a [`Figure`] holds.
pub fn render_matrix(name: &str, chart: &MatrixChart, forms: Forms) -> Result<Figure> {
    let well_formed = !chart.columns.is_empty()
        && chart.values.len() == chart.rows.len()
        && chart
            .values
            .iter()
            .all(|r| r.len() == chart.columns.len() && r.iter().all(|v| v.is_finite()));
    if chart.rows.is_empty() || !well_formed {
        return Err(Error::numerical(
            format!("figure {name}"),
            "a matrix without cells, or one whose values do not match its labels",
        ));
    }
    let mut figure = render_forms(name, 1, forms, &mut |target| match target {
        Target::Vector(root, l) => draw_matrix(&root, chart, l)
            .and_then(|()| root.present())
            .map_err(draw_error),
        Target::Bitmap(root, l) => draw_matrix(&root, chart, l)
            .and_then(|()| root.present())
            .map_err(draw_error),
    })?;
    figure.chart = None;
    Ok(figure)
}

/// Renders `chart` in the `forms` asked for.
pub fn render(name: &str, chart: &LineChart, forms: Forms) -> Result<Figure> {
    render_panels(name, std::slice::from_ref(chart), forms)
}

/// Renders `charts` one above the other (magnitude over phase, say) into
/// one figure, each panel as tall as two thirds of a single chart.
pub fn render_panels(name: &str, charts: &[LineChart], forms: Forms) -> Result<Figure> {
    if charts.is_empty() {
        return Err(Error::numerical(
            format!("figure {name}"),
            "no panels to draw",
        ));
    }
    let mut figure = render_forms(name, charts.len(), forms, &mut |target| match target {
        Target::Vector(root, l) => render_into(root, charts, l),
        Target::Bitmap(root, l) => render_into(root, charts, l),
    })?;
    figure.chart = Some(gzip(chart_json(charts).as_bytes()));
    Ok(figure)
}

/// `data` as one gzip member (RFC 1952) at deflate's best compression,
/// with no file name and a zero time, so that the same data gives the
/// same bytes. The curves' JSON is two thirds digits and deflates to a
/// third: the stages publish it so (`<name>.chart.json.gz`, 2.4 MB of
/// JSON on the shipped study in 0.75 MB, which `zcat` or any gzip reader
/// opens), the report inlines those bytes as they are and the browser
/// inflates them with its own `DecompressionStream`. Compressed where the
/// figure is drawn, in parallel with the other figures, instead of in the
/// report on the run's critical path.
pub fn gzip(data: &[u8]) -> Vec<u8> {
    gzip_at(data, 9)
}

/// [`gzip`] at deflate level `level` (1 fastest … 9 best).
pub fn gzip_at(data: &[u8], level: u32) -> Vec<u8> {
    use std::io::Write as _;
    let mut z = flate2::GzBuilder::new()
        .mtime(0)
        .write(Vec::new(), flate2::Compression::new(level.min(9)));
    // Writing to a Vec cannot fail.
    let _ = z.write_all(data);
    z.finish().unwrap_or_default()
}

/// The JSON of a [`Figure::chart`] (a gzip member): for tests and readers.
pub fn gunzip(member: &[u8]) -> std::io::Result<String> {
    use std::io::Read as _;
    let mut out = String::new();
    flate2::read::GzDecoder::new(member).read_to_string(&mut out)?;
    Ok(out)
}

/// The curves of `charts` as the figure draws them, for a browser to
/// redraw: `{"panels": [{"title", "x_label", "y_label", "x_log",
/// "series": [{"label", "markers", "x", "y"}]}], "xs": [[…]]}`, where a
/// series' `x` is an index into `xs` (curves on one grid share it) and
/// every number keeps six significant figures. A line is decimated as
/// [`decimate`] draws it, so its peaks are the figure's.
pub fn chart_json(charts: &[LineChart]) -> String {
    let mut xs: Vec<Vec<f64>> = Vec::new();
    let mut out = String::from("{\"panels\":[");
    for (p, chart) in charts.iter().enumerate() {
        if p > 0 {
            out.push(',');
        }
        out.push_str(&format!(
            "{{\"title\":{},\"x_label\":{},\"y_label\":{},\"x_log\":{},\"series\":[",
            json_string(&chart.title),
            json_string(&chart.x_label),
            json_string(&chart.y_label),
            chart.x_axis == Axis::Log
        ));
        for (k, s) in chart.series.iter().enumerate() {
            let points = match s.style {
                Style::Line => decimate(&s.points, chart.x_axis, SIZE.0 as usize),
                Style::Markers => s.points.clone(),
            };
            let x: Vec<f64> = points.iter().map(|p| six_figures(p.0)).collect();
            let index = xs.iter().position(|v| *v == x).unwrap_or_else(|| {
                xs.push(x);
                xs.len() - 1
            });
            if k > 0 {
                out.push(',');
            }
            out.push_str(&format!(
                "{{\"label\":{},\"markers\":{},\"x\":{index},\"y\":",
                json_string(&s.label),
                s.style == Style::Markers
            ));
            json_numbers(&mut out, points.iter().map(|p| p.1));
            out.push('}');
        }
        out.push_str("]}");
    }
    out.push_str("],\"xs\":[");
    for (k, x) in xs.iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        json_numbers(&mut out, x.iter().copied());
    }
    out.push_str("]}");
    out
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

fn six_figures(v: f64) -> f64 {
    format!("{v:.5e}").parse().unwrap_or(v)
}

/// `[a,b,…]`, each at six significant figures in the shortest form.
fn json_numbers(out: &mut String, values: impl Iterator<Item = f64>) {
    let mut buf = ryu::Buffer::new();
    out.push('[');
    for (k, v) in values.enumerate() {
        if k > 0 {
            out.push(',');
        }
        let s = buf.format_finite(six_figures(v));
        out.push_str(s.strip_suffix(".0").unwrap_or(s));
    }
    out.push(']');
}

/// Where one form of a figure is drawn, in which layout.
enum Target<'a, 'b> {
    Vector(DrawingArea<&'a mut Vector, Shift>, Layout),
    Bitmap(DrawingArea<BitMapBackend<'b>, Shift>, Layout),
}

/// The forms of one figure of `panels` panels: SVG and PNG of the screen
/// layout, and with [`Forms::ScreenAndPrint`] PNG and PDF of the print
/// layout.
fn render_forms(
    name: &str,
    panels: usize,
    forms: Forms,
    paint: &mut dyn FnMut(Target<'_, '_>) -> Result<()>,
) -> Result<Figure> {
    register_font()?;
    let vector = |size: (u32, u32),
                  l: Layout,
                  paint: &mut dyn FnMut(Target<'_, '_>) -> Result<()>| {
        let mut v = Vector::new(size, DEJAVU_SANS)
            .map_err(|_| Error::numerical("figure rendering", "the embedded font did not load"))?;
        paint(Target::Vector((&mut v).into_drawing_area(), l))?;
        Ok::<_, Error>(v)
    };
    let bitmap =
        |size: (u32, u32), l: Layout, paint: &mut dyn FnMut(Target<'_, '_>) -> Result<()>| {
            let (w, h) = size;
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            paint(Target::Bitmap(
                BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area(),
                l,
            ))?;
            encode_png(&rgb, w, h)
        };
    let (screen, print) = (stacked(SIZE, panels), stacked(PRINT, panels));
    let print = match forms {
        Forms::Nothing | Forms::Screen => None,
        Forms::ScreenAndPrint => Some(PrintForms {
            png: bitmap(print, Layout::PRINT, paint)?,
            pdf: vector(print, Layout::PRINT, paint)?.pdf(PRINT_WIDTH_PT),
        }),
    };
    Ok(Figure {
        name: name.to_owned(),
        svg: vector(screen, Layout::SCREEN, paint)?.svg(),
        png: bitmap(screen, Layout::SCREEN, paint)?,
        print,
        chart: None,
    })
}

/// The deflate level of [`encode_png`].
const PNG_LEVEL: u32 = 2;

/// An 8-bit RGB PNG of `rgb` (rows top to bottom), as the PNG
/// specification (ISO/IEC 15948, W3C PNG 2nd ed.) lays it out: the
/// signature, `IHDR`, one `IDAT` holding the zlib stream of the scanlines,
/// `IEND`, each chunk with its CRC-32. Every scanline takes the `Up`
/// filter: a figure is mostly rows like the one above, so the differences
/// are runs of zeros, and zlib's fast match search (level 2) then gives
/// files less than half the size of the `png` crate's fast mode. Level 6
/// makes the shipped study's 42 figures a tenth smaller (2.04 → 1.84 MB)
/// but made `duhamel`, whose twelve figures lie on the cold run's
/// critical path, 150 ms slower (docs/benchmarks.md).
fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    use std::io::Write as _;
    let stride = 3 * width as usize;
    if rgb.len() != stride * height as usize {
        return Err(Error::numerical("PNG encoding", "buffer size mismatch"));
    }
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(PNG_LEVEL));
    let mut line = vec![0u8; stride + 1];
    line[0] = 2; // Up
    let mut above: &[u8] = &vec![0u8; stride];
    for row in rgb.chunks_exact(stride) {
        for ((d, &x), &a) in line[1..].iter_mut().zip(row).zip(above) {
            *d = x.wrapping_sub(a);
        }
        z.write_all(&line)
            .map_err(|e| Error::numerical("PNG encoding", e.to_string()))?;
        above = row;
    }
    let idat = z
        .finish()
        .map_err(|e| Error::numerical("PNG encoding", e.to_string()))?;
    let mut header = Vec::with_capacity(13);
    header.extend(width.to_be_bytes());
    header.extend(height.to_be_bytes());
    // Bit depth 8, colour type 2 (RGB), deflate, adaptive filtering, no interlace.
    header.extend([8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    for (kind, data) in [(b"IHDR", &header), (b"IDAT", &idat), (b"IEND", &Vec::new())] {
        png.extend((data.len() as u32).to_be_bytes());
        let start = png.len();
        png.extend(kind);
        png.extend(data);
        let crc = crc32fast::hash(&png[start..]);
        png.extend(crc.to_be_bytes());
    }
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine_chart(axis: Axis) -> LineChart {
        LineChart {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_axis: axis,
            series: vec![Series::line(
                "sin",
                (1..100)
                    .map(|i| (i as f64, (i as f64 / 10.0).sin()))
                    .collect(),
            )],
        }
    }

    #[test]
    fn png_files_decode_to_the_pixels_encoded() {
        let (w, h) = (37u32, 23u32);
        let rgb: Vec<u8> = (0..3 * w * h)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        let png = encode_png(&rgb, w, h).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((back.width(), back.height()), (w, h));
        assert_eq!(back.into_raw(), rgb);
        assert!(encode_png(&rgb[1..], w, h).is_err());
    }

    #[test]
    fn renders_deterministically() {
        let a = render("a", &sine_chart(Axis::Linear), Forms::Screen).unwrap();
        let b = render("a", &sine_chart(Axis::Linear), Forms::Screen).unwrap();
        assert_eq!(a, b);
        assert!(a.png.starts_with(b"\x89PNG\r\n\x1a\n"));
        assert!(a.svg.starts_with("<svg") && a.svg.contains("<use href=\"#g"));
        assert!(render("l", &sine_chart(Axis::Log), Forms::Screen).is_ok());
    }

    #[test]
    fn text_is_drawn_with_the_embedded_font() {
        // With no font the bitmap would hold no text pixels in the title area;
        // with one, the caption darkens some of them.
        let fig = render("a", &sine_chart(Axis::Linear), Forms::Screen).unwrap();
        let img = image::load_from_memory(&fig.png).unwrap().to_rgb8();
        let dark = (0..img.width())
            .flat_map(|x| (0..40).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 128))
            .count();
        assert!(dark > 20, "{dark} dark pixels in the caption band");
    }

    /// The curves' published form: a gzip member (RFC 1952: magic 1f 8b,
    /// deflate, no flags, a zero time) that inflates to the JSON, smaller
    /// than it even for one short curve, the same bytes for the same curves.
    #[test]
    fn chart_data_is_a_reproducible_gzip_member_of_the_json() {
        let json = chart_json(&[sine_chart(Axis::Log)]);
        let member = gzip(json.as_bytes());
        assert_eq!(&member[..8], &[0x1f, 0x8b, 8, 0, 0, 0, 0, 0]);
        assert!(
            member.len() < json.len() * 3 / 5,
            "{} of {}",
            member.len(),
            json.len()
        );
        assert_eq!(gunzip(&member).unwrap(), json);
        assert_eq!(gzip(json.as_bytes()), member);
        assert!(gunzip(&member[..member.len() - 4]).is_err(), "a cut member");
    }

    #[test]
    fn panels_stack_and_markers_draw() {
        let mut phase = sine_chart(Axis::Log);
        phase
            .series
            .push(Series::markers("estimates", vec![(2.0, 0.5), (20.0, -0.5)]));
        let fig = render_panels("two", &[sine_chart(Axis::Log), phase], Forms::Screen).unwrap();
        let img = image::load_from_memory(&fig.png).unwrap();
        assert_eq!((img.width(), img.height()), (SIZE.0, SIZE.1 * 2 / 3 * 2));
        assert_eq!(
            gunzip(&fig.chart.unwrap())
                .unwrap()
                .matches("estimates")
                .count(),
            1,
            "one series"
        );
        // One document: the panels share the root element.
        assert_eq!(fig.svg.matches("</svg>").count(), 1);
        assert!(fig.svg.trim_end().ends_with("</svg>"));
        // Two markers and the legend's: three circles.
        assert_eq!(fig.svg.matches("<circle").count(), 3);
        assert!(render_panels("none", &[], Forms::Screen).is_err());
    }

    #[test]
    fn decimation_keeps_the_envelope_in_order() {
        let pts: Vec<(f64, f64)> = (0..100_000)
            .map(|i| (i as f64, (i as f64 / 700.0).sin() * (1.0 + (i % 3) as f64)))
            .collect();
        let d = decimate(&pts, Axis::Linear, 500);
        assert_eq!(d.len(), 1000, "a low and a high point in each column");
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "x stays ascending");
        let top = |v: &[(f64, f64)]| v.iter().fold(f64::MIN, |a, p| a.max(p.1));
        let bottom = |v: &[(f64, f64)]| v.iter().fold(f64::MAX, |a, p| a.min(p.1));
        // Every column keeps its own extremes, not only the whole curve.
        for c in 0..500 {
            let column = &pts[c * 200..(c + 1) * 200];
            assert_eq!(
                &d[2 * c..2 * c + 2]
                    .iter()
                    .map(|p| p.1)
                    .fold(f64::MIN, f64::max),
                &top(column)
            );
            assert_eq!(
                &d[2 * c..2 * c + 2]
                    .iter()
                    .map(|p| p.1)
                    .fold(f64::MAX, f64::min),
                &bottom(column)
            );
        }
        assert_eq!(decimate(&pts[..10], Axis::Linear, 500), pts[..10].to_vec());
        // On a log axis the columns are equal in ln x: the decades keep
        // equal shares of the points.
        let log: Vec<(f64, f64)> = (0..30_000)
            .map(|i| (10f64.powf(i as f64 / 10_000.0), (i as f64).sin()))
            .collect();
        let d = decimate(&log, Axis::Log, 300);
        let per_decade: Vec<usize> = (0..3)
            .map(|k| d.iter().filter(|p| p.0.log10().floor() as i32 == k).count())
            .collect();
        assert_eq!(per_decade, [200, 200, 200], "{per_decade:?}");
    }

    #[test]
    fn a_tick_at_zero_reads_zero() {
        // Ticks are sums of steps: the one at zero lands a rounding off it.
        assert_eq!(format_tick(-5.551115123125783e-17, 2.0), "0");
        assert_eq!(format_tick(6.938893903907228e-18, 0.05), "0");
        // A value that is small on its own axis is not zero.
        assert_eq!(format_tick(2e-12, 1e-9), "2.0e-12");
        assert_eq!(format_tick(-0.25, 2.0), "-0.25");
        assert_eq!(format_tick(12500.0, 1e5), "1.2e4");
    }

    #[test]
    fn long_titles_wrap_to_the_width_and_short_ones_keep_their_size() {
        register_font().unwrap();
        let long = "Controllability Gramian trace (displacement) against the pair's centre (46 mm patches)";
        for (l, width) in [(Layout::SCREEN, SIZE.0), (Layout::PRINT, PRINT.0)] {
            let room = f64::from(width) - 2.0 * f64::from(l.px(16.0));
            let (lines, size) = title_lines(long, width, l);
            assert!(
                lines.len() <= 2 && size >= l.font(15.0),
                "{lines:?} at {size}"
            );
            assert_eq!(lines.join(" "), long);
            for line in &lines {
                let (w, _) = (FAMILY, size).into_font().box_size(line).unwrap();
                assert!(f64::from(w) <= room, "{line}: {w} > {room}");
            }
            assert_eq!(
                title_lines("Mode shapes", width, l),
                (vec!["Mode shapes".to_owned()], l.font(24.0))
            );
        }
    }

    #[test]
    fn the_legend_flows_in_rows_under_the_plot() {
        register_font().unwrap();
        let mut c = sine_chart(Axis::Linear);
        assert_eq!(
            Legend::lay_out(&c, SIZE.0, Layout::SCREEN).height,
            0,
            "one curve, no key"
        );
        for k in 0..6 {
            c.series.push(Series::line(
                &format!("a rather long label for curve {k}"),
                vec![(1.0, 0.0), (2.0, 1.0)],
            ));
        }
        let l = Legend::lay_out(&c, SIZE.0, Layout::SCREEN);
        let rows = l.places.iter().map(|p| p.0).max().unwrap() + 1;
        assert!(
            rows >= 2 && l.height >= rows * Legend::line(Layout::SCREEN),
            "{rows} rows"
        );
        // Each row starts at the left and stays inside the width.
        let font = Legend::font(Layout::SCREEN);
        for (s, &(row, x)) in c.series.iter().zip(&l.places) {
            let w = font.box_size(&s.label).unwrap().0 as i32;
            assert!(x + w < SIZE.0 as i32, "{row}: {x} + {w}");
        }
    }

    #[test]
    fn chart_json_shares_a_grid_and_keeps_six_figures() {
        let mut c = sine_chart(Axis::Log);
        let x: Vec<(f64, f64)> = c.series[0]
            .points
            .iter()
            .map(|p| (p.0, 2.0 * p.1))
            .collect();
        c.series.push(Series::line("twice", x));
        c.series
            .push(Series::markers("one", vec![(1234.5678, 1.0 / 3.0)]));
        let v: serde_json::Value = serde_json::from_str(&chart_json(&[c])).unwrap();
        let series = v["panels"][0]["series"].as_array().unwrap();
        assert_eq!(v["panels"][0]["x_log"], true);
        assert_eq!(
            (series[0]["x"].as_u64(), series[1]["x"].as_u64()),
            (Some(0), Some(0))
        );
        assert_eq!(
            v["xs"].as_array().unwrap().len(),
            2,
            "the markers have their own x"
        );
        assert_eq!(series[2]["markers"], true);
        assert_eq!(v["xs"][1][0], 1234.57);
        assert_eq!(series[2]["y"][0], 0.333333);
        assert_eq!(series[1]["y"].as_array().unwrap().len(), 99);
    }

    #[test]
    fn every_form_of_a_figure_is_drawn_and_only_those_asked_for() {
        let charts = [sine_chart(Axis::Log), sine_chart(Axis::Linear)];
        let f = render_panels("two", &charts, Forms::ScreenAndPrint).unwrap();
        let forms = f.print.as_ref().expect("print forms asked for");
        let print = image::load_from_memory(&forms.png).unwrap();
        assert_eq!((print.width(), print.height()), stacked(PRINT, 2));
        assert!(forms.pdf.starts_with(b"%PDF-1.4") && forms.pdf.ends_with(b"%%EOF\n"));
        // The screen forms do not depend on whether print was asked for.
        let screen = render_panels("two", &charts, Forms::Screen).unwrap();
        assert_eq!(screen.print, None);
        assert_eq!(
            (&screen.svg, &screen.png, &screen.chart),
            (&f.svg, &f.png, &f.chart)
        );
        assert!(
            !f.svg.contains("<text"),
            "text is outlines, not the viewer's fonts"
        );
        assert!(f.chart.is_some());
    }

    #[test]
    fn undrawable_points_are_an_error() {
        let mut c = sine_chart(Axis::Log);
        c.series[0].points.push((0.0, 1.0));
        assert!(
            render("x", &c, Forms::Screen)
                .unwrap_err()
                .to_string()
                .contains("cannot be drawn")
        );
        c.series[0].points = vec![(1.0, f64::NAN)];
        assert!(render("x", &c, Forms::Screen).is_err());
        c.series.clear();
        assert!(
            render("x", &c, Forms::Screen)
                .unwrap_err()
                .to_string()
                .contains("no points")
        );
    }
}
