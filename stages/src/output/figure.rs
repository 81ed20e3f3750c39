//! Figures as data: a line chart rendered to SVG text and PNG bytes in memory.
//!
//! Stages describe what to draw ([`LineChart`]); [`render`] turns it into
//! bytes and the engine writes them. Text is drawn with DejaVu Sans, embedded
//! in the binary (its licence is in `stages/assets/`), so a PNG comes out the
//! same on a machine with no fonts installed, and nothing in the bytes
//! depends on the time or the machine: two renders are byte-identical.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::sync::OnceLock;

static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() -> Result<()> {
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

/// A rendered figure; `name` is the file stem the engine writes it under.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub name: String,
    pub svg: String,
    pub png: Vec<u8>,
}

/// Pixel size of every figure.
pub const SIZE: (u32, u32) = (960, 640);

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

fn draw<DB, X>(
    root: &DrawingArea<DB, Shift>,
    chart: &LineChart,
    x: X,
    y: (f64, f64),
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    root.fill(&WHITE)?;
    let mut c = ChartBuilder::on(root)
        .caption(&chart.title, (FAMILY, 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x, y.0..y.1)?;
    c.configure_mesh()
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 16))
        .x_label_formatter(&|v| format_tick(*v))
        .y_label_formatter(&|v| format_tick(*v))
        .light_line_style(RGBColor(235, 235, 235))
        // A light line at most every quarter of a label step: plotters'
        // default of ten made a third of every SVG's bytes and a grid too
        // fine to read.
        .max_light_lines(4)
        .draw()?;
    for (i, s) in chart.series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        match s.style {
            Style::Line => c
                .draw_series(LineSeries::new(
                    decimate(&s.points, chart.x_axis, SIZE.0 as usize),
                    colour.stroke_width(2),
                ))?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(2))
                }),
            Style::Markers => c
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 5, colour.filled())))?
                .label(s.label.clone())
                .legend(move |(x, y)| Circle::new((x + 12, y), 5, colour.filled())),
        };
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 15))
        .draw()
}

/// Tick labels short enough not to be clipped: plain below 1e4, else scientific.
fn format_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&a) {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        format!("{v:.1e}")
    }
}

fn render_into<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, charts: &[LineChart]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (area, chart) in root.split_evenly((charts.len(), 1)).iter().zip(charts) {
        let ((x0, x1), y) = bounds(chart)?;
        match chart.x_axis {
            Axis::Linear => draw(area, chart, x0..x1, y),
            Axis::Log => draw(area, chart, (x0..x1).log_scale(), y),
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
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    use plotters::coord::ranged1d::SegmentValue::{CenterOf, Exact};
    root.fill(&WHITE)?;
    let (nc, nr) = (m.columns.len() as i32, m.rows.len() as i32);
    let mut c = ChartBuilder::on(root)
        .caption(&m.title, (FAMILY, 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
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
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 16))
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
        let style = TextStyle::from((FAMILY, 15).into_font())
            .color(ink)
            .pos(Pos::new(HPos::Center, VPos::Center));
        Text::new(format!("{v:.2}"), (CenterOf(col), CenterOf(r)), style)
    }))?;
    Ok(())
}

/// Renders a matrix chart to SVG and PNG.
pub fn render_matrix(name: &str, chart: &MatrixChart) -> Result<Figure> {
    register_font()?;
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
    let mut svg = String::new();
    let svg_root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
    draw_matrix(&svg_root, chart).map_err(draw_error)?;
    svg_root.present().map_err(draw_error)?;
    drop(svg_root);
    let (w, h) = SIZE;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw_matrix(&root, chart).map_err(draw_error)?;
        root.present().map_err(draw_error)?;
    }
    let png = encode_png(&rgb, w, h)?;
    Ok(Figure {
        name: name.to_owned(),
        svg,
        png,
    })
}

/// Renders `chart` to SVG and PNG.
pub fn render(name: &str, chart: &LineChart) -> Result<Figure> {
    render_panels(name, std::slice::from_ref(chart))
}

/// Renders `charts` one above the other (magnitude over phase, say) into
/// one figure, each panel as tall as two thirds of a single chart.
pub fn render_panels(name: &str, charts: &[LineChart]) -> Result<Figure> {
    register_font()?;
    if charts.is_empty() {
        return Err(Error::numerical(
            format!("figure {name}"),
            "no panels to draw",
        ));
    }
    let size = match charts.len() {
        1 => SIZE,
        n => (SIZE.0, SIZE.1 * 2 / 3 * n as u32),
    };
    let mut svg = String::new();
    render_into(
        SVGBackend::with_string(&mut svg, size).into_drawing_area(),
        charts,
    )?;
    let (w, h) = size;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    render_into(
        BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area(),
        charts,
    )?;
    let png = encode_png(&rgb, w, h)?;
    Ok(Figure {
        name: name.to_owned(),
        svg,
        png,
    })
}

/// An 8-bit RGB PNG of `rgb` (rows top to bottom), as the PNG
/// specification (ISO/IEC 15948, W3C PNG 2nd ed.) lays it out: the
/// signature, `IHDR`, one `IDAT` holding the zlib stream of the scanlines,
/// `IEND`, each chunk with its CRC-32. Every scanline takes the `Up`
/// filter: a figure is mostly rows like the one above, so the differences
/// are runs of zeros, and zlib's fast match search (level 2) then gives
/// files less than half the size of the `png` crate's fast mode. On the
/// shipped study's 31 figures level 2 does half the work of level 3 for
/// files 3 % larger (45 kB in all); level 6 is a further fifth smaller
/// but three times slower than level 3.
fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    use std::io::Write as _;
    let stride = 3 * width as usize;
    if rgb.len() != stride * height as usize {
        return Err(Error::numerical("PNG encoding", "buffer size mismatch"));
    }
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(2));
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
        let a = render("a", &sine_chart(Axis::Linear)).unwrap();
        let b = render("a", &sine_chart(Axis::Linear)).unwrap();
        assert_eq!(a, b);
        assert!(a.png.starts_with(b"\x89PNG\r\n\x1a\n"));
        assert!(a.svg.starts_with("<svg") && a.svg.contains("sin"));
        assert!(render("l", &sine_chart(Axis::Log)).is_ok());
    }

    #[test]
    fn text_is_drawn_with_the_embedded_font() {
        // With no font the bitmap would hold no text pixels in the title area;
        // with one, the caption darkens some of them.
        let fig = render("a", &sine_chart(Axis::Linear)).unwrap();
        let img = image::load_from_memory(&fig.png).unwrap().to_rgb8();
        let dark = (0..img.width())
            .flat_map(|x| (0..40).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 128))
            .count();
        assert!(dark > 20, "{dark} dark pixels in the caption band");
    }

    #[test]
    fn panels_stack_and_markers_draw() {
        let mut phase = sine_chart(Axis::Log);
        phase
            .series
            .push(Series::markers("estimates", vec![(2.0, 0.5), (20.0, -0.5)]));
        let fig = render_panels("two", &[sine_chart(Axis::Log), phase]).unwrap();
        let img = image::load_from_memory(&fig.png).unwrap();
        assert_eq!((img.width(), img.height()), (SIZE.0, SIZE.1 * 2 / 3 * 2));
        assert_eq!(fig.svg.matches("estimates").count(), 1, "one legend entry");
        // One document: the panels share the root element.
        assert_eq!(fig.svg.matches("</svg>").count(), 1);
        assert!(fig.svg.trim_end().ends_with("</svg>"));
        // Two markers and the legend's: three circles.
        assert_eq!(fig.svg.matches("<circle").count(), 3);
        assert!(render_panels("none", &[]).is_err());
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
    fn undrawable_points_are_an_error() {
        let mut c = sine_chart(Axis::Log);
        c.series[0].points.push((0.0, 1.0));
        assert!(
            render("x", &c)
                .unwrap_err()
                .to_string()
                .contains("cannot be drawn")
        );
        c.series[0].points = vec![(1.0, f64::NAN)];
        assert!(render("x", &c).is_err());
        c.series.clear();
        assert!(
            render("x", &c)
                .unwrap_err()
                .to_string()
                .contains("no points")
        );
    }
}
