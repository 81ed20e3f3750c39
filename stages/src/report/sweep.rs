//! A sweep's outputs: each point's headline numbers taken from its run's
//! summary, the table of every point, and the sweep's report page (each
//! output against each swept key, the best point, the spread of every
//! output, the failed points with their errors).
//!
//! Pure: the engine runs the points and writes the files.

use crate::Result;
use crate::control::uncertainty::quantile;
use crate::output::figure::{self, Axis, Figure, LineChart, Series};
use crate::output::html::escape;
use crate::output::names::output_stem;
use crate::output::number::{Digits, Number, Trim};
use crate::output::table::{Table, Values};
use serde_json::Value;

/// One output of a point: a name (a column of the table) and its value,
/// absent where the point's run has none (no lab data to validate, a
/// design unstable through the chain).
pub type Headline = Vec<(String, Option<f64>)>;

/// A swept key's value at a point.
#[derive(Debug, Clone, PartialEq)]
pub enum Swept {
    Number(f64),
    /// Anything else (a list of γ), as its TOML text.
    Text(String),
}

/// A point of a sweep as the table and the report see it.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub index: usize,
    pub values: Vec<Swept>,
    /// The headline numbers, or the error the point's run stopped at.
    pub outcome: std::result::Result<Headline, String>,
    /// How many warnings the point's stages gave.
    pub warnings: usize,
}

fn path<'v>(v: &'v Value, keys: &[&str]) -> Option<&'v Value> {
    keys.iter().try_fold(v, |v, k| v.get(k))
}

fn number(v: Option<&Value>) -> Option<f64> {
    v.and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// The headline numbers of a run's summary (`results/summary.json`'s
/// layout): the first five natural frequencies, γ0, the damping fit, each
/// design's γ, gain, certified norm and fate through the sensor chain, the
/// chain-safe rescaling and the chain-aware dynamic controller, the
/// validation error where measurements exist, and the lowest norm through
/// the chain of any design stable there (what the report calls best).
pub fn headline(summary: &Value) -> Headline {
    let mut out: Headline = Vec::new();
    let mut put = |name: &str, v: Option<f64>| out.push((name.to_owned(), v));
    let freqs = path(summary, &["modal", "freq_hz"]).and_then(Value::as_array);
    for k in 0..5 {
        put(
            &format!("f{}_hz", k + 1),
            number(freqs.and_then(|f| f.get(k))),
        );
    }
    put(
        "gamma0",
        number(path(summary, &["model", "open_loop_bound"])),
    );
    for key in ["rms_db", "alpha1_per_s", "alpha2_s"] {
        put(
            &format!("damping.{key}"),
            number(path(summary, &["damping", key])),
        );
    }
    let gains = summary.get("gains").and_then(Value::as_array);
    let loops = summary.get("closed_loop").and_then(Value::as_array);
    let rescaled = path(summary, &["chain_safe", "designs"]).and_then(Value::as_array);
    let mut stable_norms = Vec::new();
    let mut chain_safe = None;
    for (k, design) in gains.into_iter().flatten().enumerate() {
        let name = |what: &str| format!("design{}.{what}", k + 1);
        for key in ["gamma", "gain", "true_norm"] {
            put(&name(key), number(design.get(key)));
        }
        let closed = loops.and_then(|l| l.get(k));
        let chain = closed.and_then(|c| c.get("through_chain"));
        let stable = chain.and_then(|c| c.get("stable")).and_then(Value::as_bool);
        put(&name("stable_through_chain"), stable.map(f64::from));
        let norm = number(chain.and_then(|c| path(c, &["true_norm", "value"])));
        let norm = norm.filter(|_| stable == Some(true));
        put(&name("norm_through_chain"), norm);
        stable_norms.extend(norm);
        let safe = rescaled
            .and_then(|r| r.get(k))
            .and_then(|r| r.get("chain_safe"));
        if chain_safe.is_none()
            && let Some(safe) = safe.filter(|s| !s.is_null())
        {
            let gain = number(design.get("gain")).zip(number(safe.get("scale")));
            chain_safe = Some((
                gain.map(|(g, s)| g * s),
                number(path(safe, &["true_norm", "value"])),
            ));
        }
    }
    let (safe_gain, safe_norm) = chain_safe.unwrap_or((None, None));
    put("chain_safe.gain", safe_gain);
    put("chain_safe.norm_through_chain", safe_norm);
    stable_norms.extend(safe_norm);
    let dynamic = summary.get("dynamic");
    put(
        "dynamic.gamma_star",
        number(dynamic.and_then(|d| d.get("gamma_star"))),
    );
    let aware = dynamic.and_then(|d| path(d, &["chain_aware", "through_chain"]));
    let aware_stable = aware.and_then(|a| a.get("stable")).and_then(Value::as_bool);
    let aware_norm = number(aware.and_then(|a| path(a, &["true_norm", "value"])))
        .filter(|_| aware_stable == Some(true));
    put("dynamic.chain_aware_norm_through_chain", aware_norm);
    stable_norms.extend(aware_norm);
    let validations = summary.get("validate").and_then(Value::as_array);
    let rms = validations
        .into_iter()
        .flatten()
        .filter_map(|v| number(v.get("rms_db")))
        .reduce(f64::max);
    put("validation.rms_db_max", rms);
    let reduction_error = validations
        .into_iter()
        .flatten()
        .filter_map(|v| {
            let measured = number(v.get("hinf_reduction_measured"))?;
            Some((measured - number(v.get("hinf_reduction_predicted"))?).abs())
        })
        .reduce(f64::max);
    put("validation.reduction_error_max", reduction_error);
    put(
        "best_norm_through_chain",
        stable_norms.into_iter().reduce(f64::min),
    );
    out
}

/// The output columns of `points`, in the order they first appear.
fn output_names(points: &[Point]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for p in points {
        for (n, _) in p.outcome.iter().flatten() {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
    }
    names
}

fn output(p: &Point, name: &str) -> Option<f64> {
    let row = p.outcome.as_ref().ok()?;
    row.iter().find(|(n, _)| n == name).and_then(|(_, v)| *v)
}

/// The sweep's table: a row per point, by index: `point`, the swept keys
/// (numbers, or text for a list), `state` ("done" or "failed"), `error`,
/// `warnings`, then every headline output (empty where a point has none).
pub fn table(name: &str, keys: &[&str], points: &[Point]) -> Table {
    let mut t = Table::new(name).with(
        "point",
        None,
        Values::I64(points.iter().map(|p| p.index as i64).collect()),
    );
    for (k, key) in keys.iter().enumerate() {
        let numeric = points
            .iter()
            .all(|p| matches!(p.values.get(k), Some(Swept::Number(_))));
        let values = if numeric {
            Values::F64(
                points
                    .iter()
                    .map(|p| match p.values[k] {
                        Swept::Number(x) => x,
                        Swept::Text(_) => f64::NAN,
                    })
                    .collect(),
            )
        } else {
            Values::Str(
                points
                    .iter()
                    .map(|p| match p.values.get(k) {
                        Some(Swept::Number(x)) => format!("{x}"),
                        Some(Swept::Text(s)) => s.clone(),
                        None => String::new(),
                    })
                    .collect(),
            )
        };
        t = t.with(key, None, values);
    }
    let state = |p: &Point| if p.outcome.is_ok() { "done" } else { "failed" };
    t = t
        .with(
            "state",
            None,
            Values::Str(points.iter().map(|p| state(p).to_owned()).collect()),
        )
        .with(
            "error",
            None,
            Values::Str(
                points
                    .iter()
                    .map(|p| p.outcome.as_ref().err().cloned().unwrap_or_default())
                    .collect(),
            ),
        )
        .with(
            "warnings",
            None,
            Values::I64(points.iter().map(|p| p.warnings as i64).collect()),
        );
    for name in output_names(points) {
        let values = points.iter().map(|p| output(p, &name)).collect();
        t = t.with(&name, unit_of(&name), Values::OptF64(values));
    }
    t
}

/// The unit of a headline output, by its name's suffix.
fn unit_of(name: &str) -> Option<&'static str> {
    [
        ("_hz", "Hz"),
        ("_db", "dB"),
        ("_db_max", "dB"),
        ("_per_s", "1/s"),
        ("_s", "s"),
    ]
    .into_iter()
    .find(|(suffix, _)| name.ends_with(suffix))
    .map(|(_, u)| u)
}

/// The outputs the report plots against each key, where any point has them.
const PLOTTED: [&str; 7] = [
    "f1_hz",
    "f2_hz",
    "gamma0",
    "design1.true_norm",
    "design1.norm_through_chain",
    "best_norm_through_chain",
    "validation.rms_db_max",
];

/// What the sweep's report page shows besides its points.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    pub name: &'a str,
    pub sweep_file: &'a str,
    pub base_file: &'a str,
    pub keys: &'a [&'a str],
    pub monte_carlo: bool,
    /// Points of the plan that no shard has recorded.
    pub missing: &'a [usize],
    /// The forms its figures are drawn in.
    pub forms: figure::Forms,
}

/// The report page and its figures.
#[derive(Debug, Clone)]
pub struct SweepReport {
    pub html: String,
    pub figures: Vec<Figure>,
}

/// Each plotted output against key `k`: markers for draws, a line per
/// combination of the other keys for a grid (markers when there are too
/// many combinations to tell apart).
fn chart(input: &ReportInput, points: &[Point], k: usize, output_name: &str) -> Option<LineChart> {
    let x_of = |p: &Point| match p.values.get(k) {
        Some(Swept::Number(x)) => Some(*x),
        _ => None,
    };
    let mut groups: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for p in points {
        let (Some(x), Some(y)) = (x_of(p), output(p, output_name)) else {
            continue;
        };
        let label = if input.monte_carlo {
            "each point".to_owned()
        } else {
            let others: Vec<String> = (0..input.keys.len())
                .filter(|&j| j != k)
                .map(|j| match &p.values[j] {
                    Swept::Number(v) => format!("{} = {v}", input.keys[j]),
                    Swept::Text(s) => format!("{} = {s}", input.keys[j]),
                })
                .collect();
            if others.is_empty() {
                "each point".to_owned()
            } else {
                others.join(", ")
            }
        };
        match groups.iter_mut().find(|(l, _)| *l == label) {
            Some((_, pts)) => pts.push((x, y)),
            None => groups.push((label, vec![(x, y)])),
        }
    }
    if groups.is_empty() {
        return None;
    }
    let lines = !input.monte_carlo && groups.len() <= 8;
    let series = groups
        .into_iter()
        .map(|(label, mut pts)| {
            if lines {
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Series::line(&label, pts)
            } else {
                Series::markers(&label, pts)
            }
        })
        .collect();
    Some(LineChart {
        title: format!("{output_name} against {}", input.keys[k]),
        x_label: input.keys[k].to_owned(),
        y_label: output_name.to_owned(),
        x_axis: Axis::Linear,
        series,
    })
}

/// Summary statistics of one output over the points that have it.
fn spread(values: &mut [f64]) -> Option<[f64; 5]> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let median = quantile(values, 0.5)?;
    Some([values[0], median, values[values.len() - 1], mean, sd])
}

/// Seven significant figures, in scientific notation outside
/// [1e-3, 1e6) (a Rayleigh α2 of 2e-6 s is not `0.000002`).
fn fmt(x: f64) -> String {
    const SWEEP: Number = Number::decimals(0)
        .digits(Digits::Significant(7))
        .plain_in(1e-3, 1e6, 6)
        .trim(Trim::Keep);
    SWEEP.format(x)
}

/// The report page: the counts, the best point, each output's spread, the
/// failed and missing points, and each plotted output against each key.
pub fn report(input: &ReportInput, points: &[Point]) -> Result<SweepReport> {
    let mut figures = Vec::new();
    for k in 0..input.keys.len() {
        for name in PLOTTED {
            if let Some(c) = chart(input, points, k, name) {
                let stem = format!("{}_vs_{}", output_stem(name), output_stem(input.keys[k]));
                figures.push(figure::render(&stem, &c, input.forms)?);
            }
        }
    }
    let mut html = String::new();
    let done = points.iter().filter(|p| p.outcome.is_ok()).count();
    html.push_str(&format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>Sweep {name}</title><style>body{{font-family:sans-serif;max-width:70em;\
         margin:auto;padding:1em}}table{{border-collapse:collapse;display:block;\
         overflow-x:auto}}td,th{{border:1px solid #ccc;padding:0.2em 0.5em;text-align:right}}\
         img{{max-width:100%}}</style></head><body>\n<h1>Sweep {name}</h1>\n\
         <p>{file} over {base}: {n} points, {done} done, {failed} failed, {missing} missing \
         (keys: {keys}).</p>\n",
        name = escape(input.name),
        file = escape(input.sweep_file),
        base = escape(input.base_file),
        n = points.len() + input.missing.len(),
        failed = points.len() - done,
        missing = input.missing.len(),
        keys = escape(&input.keys.join(", ")),
    ));
    html.push_str(&best_point(input, points));
    html.push_str(&spread_table(points));
    html.push_str(&problems(input, points));
    html.push_str("<h2>Outputs against the swept keys</h2>\n");
    for f in &figures {
        html.push_str(&format!(
            "<figure><img src=\"figures/{0}.svg\" alt=\"{0}\"></figure>\n",
            escape(&f.name)
        ));
    }
    html.push_str("</body></html>\n");
    Ok(SweepReport { html, figures })
}

fn best_point(input: &ReportInput, points: &[Point]) -> String {
    let best = points
        .iter()
        .filter_map(|p| Some((p, output(p, "best_norm_through_chain")?)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let Some((p, norm)) = best else {
        return "<p>No point has a design stable through the sensor chain.</p>\n".into();
    };
    let mut s = format!(
        "<h2>Best point</h2>\n<p>Point {} has the lowest true norm through the sensor \
         chain of any design stable there: {}.</p>\n<table><tr><th>key</th><th>value</th></tr>\n",
        p.index,
        fmt(norm)
    );
    for (key, v) in input.keys.iter().zip(&p.values) {
        let v = match v {
            Swept::Number(x) => format!("{x}"),
            Swept::Text(t) => t.clone(),
        };
        s.push_str(&format!(
            "<tr><td>{}</td><td>{}</td></tr>\n",
            escape(key),
            escape(&v)
        ));
    }
    s.push_str("</table>\n");
    s
}

fn spread_table(points: &[Point]) -> String {
    let mut s = String::from(
        "<h2>Outputs over the points</h2>\n<table><tr><th>output</th><th>points</th>\
         <th>min</th><th>median</th><th>max</th><th>mean</th><th>sd</th></tr>\n",
    );
    for name in output_names(points) {
        let mut values: Vec<f64> = points.iter().filter_map(|p| output(p, &name)).collect();
        let Some(stats) = spread(&mut values) else {
            continue;
        };
        let cells: Vec<String> = stats
            .iter()
            .map(|&x| format!("<td>{}</td>", fmt(x)))
            .collect();
        s.push_str(&format!(
            "<tr><td>{}</td><td>{}</td>{}</tr>\n",
            escape(&name),
            values.len(),
            cells.concat()
        ));
    }
    s.push_str("</table>\n");
    s
}

fn problems(input: &ReportInput, points: &[Point]) -> String {
    let mut s = String::new();
    let failed: Vec<&Point> = points.iter().filter(|p| p.outcome.is_err()).collect();
    if !failed.is_empty() {
        s.push_str("<h2>Failed points</h2>\n<table><tr><th>point</th><th>error</th></tr>\n");
        for p in failed {
            let e = p.outcome.as_ref().err().cloned().unwrap_or_default();
            s.push_str(&format!(
                "<tr><td>{}</td><td style=\"text-align:left\">{}</td></tr>\n",
                p.index,
                escape(&e)
            ));
        }
        s.push_str("</table>\n");
    }
    if !input.missing.is_empty() {
        let listed: Vec<String> = input.missing.iter().map(ToString::to_string).collect();
        s.push_str(&format!(
            "<h2>Missing points</h2>\n<p>No shard has recorded points {}.</p>\n",
            listed.join(", ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn summary(stable: bool) -> Value {
        json!({
            "modal": {"freq_hz": [11.5, 72.4]},
            "model": {"open_loop_bound": 44.8},
            "gains": [{"gamma": 10.0, "gain": 0.08, "true_norm": 6.7}],
            "closed_loop": [{"through_chain": {"stable": stable, "true_norm": {"value": 6.73}}}],
            "chain_safe": {"designs": [{"chain_safe": {"scale": 2.0, "true_norm": {"value": 2.98}}}]},
            "validate": [{"rms_db": 3.6}, {"rms_db": 0.5, "hinf_reduction_measured": 0.40,
                          "hinf_reduction_predicted": 0.41}],
        })
    }

    fn get(h: &Headline, name: &str) -> Option<f64> {
        h.iter().find(|(n, _)| n == name).unwrap().1
    }

    #[test]
    fn the_headline_takes_each_number_from_its_place_in_the_summary() {
        let h = headline(&summary(true));
        assert_eq!(get(&h, "f2_hz"), Some(72.4));
        assert_eq!(get(&h, "f3_hz"), None);
        assert_eq!(get(&h, "gamma0"), Some(44.8));
        assert_eq!(get(&h, "design1.stable_through_chain"), Some(1.0));
        assert_eq!(get(&h, "design1.norm_through_chain"), Some(6.73));
        assert_eq!(get(&h, "chain_safe.gain"), Some(0.16));
        assert_eq!(get(&h, "best_norm_through_chain"), Some(2.98));
        assert_eq!(get(&h, "validation.rms_db_max"), Some(3.6));
        let e = get(&h, "validation.reduction_error_max").unwrap();
        crate::assert_close!(e, 0.01, abs = 4.0 * f64::EPSILON);
        assert_eq!(get(&h, "dynamic.gamma_star"), None);
        // Unstable through the chain: no norm there, and not the best.
        let h = headline(&summary(false));
        assert_eq!(get(&h, "design1.stable_through_chain"), Some(0.0));
        assert_eq!(get(&h, "design1.norm_through_chain"), None);
    }

    #[test]
    fn report_numbers_keep_seven_figures_at_every_scale() {
        assert_eq!(fmt(2.0799691e-6), "2.079969e-6");
        assert_eq!(fmt(11.546337389), "11.54634");
        assert_eq!(fmt(44.798873061), "44.79887");
        assert_eq!(fmt(0.0266), "0.02660000");
        assert_eq!(fmt(8355038.17), "8.355038e6");
        assert_eq!(fmt(0.0), "0.000000");
    }

    #[test]
    fn the_table_has_a_row_per_point_and_names_a_failed_points_error() {
        let points = [
            Point {
                index: 0,
                values: vec![Swept::Number(20.0), Swept::Text("[10.0]".into())],
                outcome: Ok(headline(&summary(true))),
                warnings: 2,
            },
            Point {
                index: 1,
                values: vec![Swept::Number(30.0), Swept::Text("[1.0]".into())],
                outcome: Err("stage `fem`: singular".into()),
                warnings: 0,
            },
        ];
        let t = table("sweep", &["beam.elements", "gains.gammas"], &points);
        assert_eq!(t.height(), 2);
        let col = |n: &str| &t.columns.iter().find(|c| c.name == n).unwrap().values;
        assert_eq!(*col("beam.elements"), Values::F64(vec![20.0, 30.0]));
        assert_eq!(
            *col("error"),
            Values::Str(vec![String::new(), "stage `fem`: singular".into()])
        );
        assert_eq!(*col("gamma0"), Values::OptF64(vec![Some(44.8), None]));
        let input = ReportInput {
            name: "sweep",
            sweep_file: "s.toml",
            base_file: "b.toml",
            keys: &["beam.elements", "gains.gammas"],
            monte_carlo: false,
            missing: &[2],
            forms: figure::Forms::Screen,
        };
        let r = report(&input, &points).unwrap();
        assert!(r.html.contains("Point 0 has the lowest"), "{}", r.html);
        assert!(r.html.contains("stage `fem`: singular") && r.html.contains("points 2"));
        assert!(
            r.figures
                .iter()
                .any(|f| f.name == "gamma0_vs_beam_elements")
        );
    }
}
