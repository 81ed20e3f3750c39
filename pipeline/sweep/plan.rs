//! A sweep file and the points it names.
//!
//! ```toml
//! base = "../default.toml"        # optional: the config to vary (else --config)
//! stages = ["gains", "closed_loop"] # optional: what each point runs (else all but `report`)
//!
//! [grid]                           # every combination, the last key fastest
//! "beam.thickness_m" = [0.0015, 0.0016]
//! "gains.gammas" = [[10.0], [1.0]]
//! "beam.elements" = { from = 20, to = 60, count = 3 }
//!
//! [monte_carlo]                    # `samples` draws at every grid point
//! samples = 200
//! seed = 1
//! [monte_carlo.draw]
//! "beam.thickness_m" = { normal = { relative_sd = 0.01 } }
//! "beam.youngs_modulus_pa" = { uniform = { relative = 0.02 } }
//! ```
//!
//! A point does not cross-check its norms by the reference method unless
//! the base config or the sweep sets `gains.verify` (`unverified_unless_asked`).
//!
//! A key is a dotted path into the config, with `[i]` for an entry of a
//! list (`piezo.pairs[1].start_m`; index one past the end adds an entry).
//! Keys are taken in name order. Point `i` is the base config with its keys
//! replaced; nothing about a point depends on another or on how the points
//! are shared out, so a shard builds exactly the points a local run does.
//! Draw `j` of the Monte Carlo comes from SplitMix64 stream `(seed, j)`
//! whatever the grid point, so every grid point sees the same draws
//! (common random numbers: differences between grid points are not noise).

use crate::config::LoadedConfig;
use crate::error::{Error, Result};
use serde::Deserialize;
use stages::random::SplitMix64;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The most points a sweep may have: beyond what a cluster runs in a day,
/// and what keeps the plan's bookkeeping small.
pub const MAX_POINTS: usize = 1_000_000;

/// The sweep file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    base: Option<PathBuf>,
    #[serde(default)]
    stages: Vec<String>,
    #[serde(default)]
    grid: BTreeMap<String, toml::Value>,
    monte_carlo: Option<MonteCarloFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MonteCarloFile {
    samples: usize,
    #[serde(default = "one")]
    seed: u64,
    draw: BTreeMap<String, Distribution>,
}

fn one() -> u64 {
    1
}

/// `{ from, to, count }`: `count` values evenly spaced from `from` to `to`
/// inclusive (in the logarithm with `log = true`); integers when both ends
/// are integers and the steps come out whole.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Range {
    from: toml::Value,
    to: toml::Value,
    count: usize,
    #[serde(default)]
    log: bool,
}

/// How a key is drawn. Without `mean` (normal) or `low`/`high` (uniform)
/// it is centred on the base config's value; `relative_sd` and `relative`
/// are fractions of that value.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum Distribution {
    Normal {
        mean: Option<f64>,
        sd: Option<f64>,
        relative_sd: Option<f64>,
    },
    Uniform {
        low: Option<f64>,
        high: Option<f64>,
        relative: Option<f64>,
    },
}

/// A distribution resolved against the base value.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Draw {
    Normal { mean: f64, sd: f64 },
    Uniform { low: f64, high: f64 },
}

impl Draw {
    fn sample(self, rng: &mut SplitMix64) -> f64 {
        match self {
            Draw::Normal { mean, sd } => mean + sd * rng.normal(),
            Draw::Uniform { low, high } => low + (high - low) * rng.uniform(),
        }
    }
}

/// One step of a key's path.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

/// A sweep: the base config, the keys varied and how.
#[derive(Debug)]
pub struct Plan {
    /// The sweep's name (its file's stem): results go to `sweeps/<name>/`.
    pub name: String,
    pub file: PathBuf,
    pub base_file: PathBuf,
    base: toml::Table,
    /// What each point runs; empty means every stage but `report`.
    pub stages: Vec<String>,
    /// The grid's keys and values, in key order.
    grid: Vec<(String, Vec<toml::Value>)>,
    /// The Monte Carlo's draws, samples and seed.
    draws: Vec<(String, Draw)>,
    samples: usize,
    seed: u64,
    len: usize,
}

fn invalid(file: &Path, message: String) -> Error {
    Error::Config {
        file: file.to_owned(),
        message,
    }
}

impl Plan {
    /// The forms the base config's `[figures]` asks figures to be drawn
    /// in, for the sweep's own report.
    pub fn figure_forms(&self) -> stages::output::figure::Forms {
        let print = self
            .base
            .get("figures")
            .and_then(|f| f.get("print"))
            .and_then(toml::Value::as_bool)
            .unwrap_or(false);
        crate::config::FigureConfig { print }.forms()
    }

    /// Reads the sweep file `path`; its base config is `base` unless the
    /// file names one (relative to itself).
    pub fn load(path: &Path, base: &Path) -> Result<Plan> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| invalid(path, format!("cannot read it: {e}")))?;
        let file: SweepFile = toml::from_str(&text)
            .map_err(|e| invalid(path, e.to_string().trim_end().to_owned()))?;
        let base_file = match &file.base {
            Some(b) => path.parent().unwrap_or(Path::new("")).join(b),
            None => base.to_owned(),
        };
        let base_text = std::fs::read_to_string(&base_file)
            .map_err(|e| invalid(&base_file, format!("cannot read it: {e}")))?;
        let base_table: toml::Table = toml::from_str(&base_text)
            .map_err(|e| invalid(&base_file, e.to_string().trim_end().to_owned()))?;
        let name = path
            .file_stem()
            .map(|s| stages::output::names::output_stem(&s.to_string_lossy()))
            .unwrap_or_default();
        Self::build(path, &name, base_file, base_table, file)
    }

    fn build(
        path: &Path,
        name: &str,
        base_file: PathBuf,
        base: toml::Table,
        file: SweepFile,
    ) -> Result<Plan> {
        let bad = |m: String| invalid(path, m);
        let mut grid = Vec::new();
        for (key, v) in file.grid {
            parse_key(&key).map_err(|m| bad(format!("`grid.\"{key}\"`: {m}")))?;
            let values = grid_values(&v).map_err(|m| bad(format!("`grid.\"{key}\"`: {m}")))?;
            grid.push((key, values));
        }
        let (mut draws, mut samples, mut seed) = (Vec::new(), 1, 1);
        if let Some(mc) = file.monte_carlo {
            if mc.samples == 0 || mc.draw.is_empty() {
                return Err(bad(
                    "`monte_carlo`: expected `samples` ≥ 1 and at least one key under \
                     `monte_carlo.draw`"
                        .into(),
                ));
            }
            for (key, d) in mc.draw {
                let steps = parse_key(&key)
                    .map_err(|m| bad(format!("`monte_carlo.draw.\"{key}\"`: {m}")))?;
                if grid.iter().any(|(k, _)| *k == key) {
                    return Err(bad(format!(
                        "`{key}` is both in `grid` and in `monte_carlo.draw`: expected each \
                         key varied one way"
                    )));
                }
                let at_base = lookup(&base, &steps).and_then(as_number);
                let draw = resolve(&d, at_base)
                    .map_err(|m| bad(format!("`monte_carlo.draw.\"{key}\"`: {m}")))?;
                draws.push((key, draw));
            }
            (samples, seed) = (mc.samples, mc.seed);
        }
        let len = grid
            .iter()
            .try_fold(samples, |n, (_, v)| n.checked_mul(v.len()))
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| {
                bad(format!(
                    "the grid and samples make more than {MAX_POINTS} points: expected a \
                     smaller sweep (or several)"
                ))
            })?;
        if len == 0 || (grid.is_empty() && draws.is_empty()) {
            return Err(bad(
                "expected keys to vary: a `[grid]` of lists or ranges, or \
                 `[monte_carlo.draw]`"
                    .into(),
            ));
        }
        Ok(Plan {
            name: name.to_owned(),
            file: path.to_owned(),
            base_file,
            base,
            stages: file.stages,
            grid,
            draws,
            samples,
            seed,
            len,
        })
    }

    /// How many points.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The keys varied: the grid's, then the draws', each in name order.
    pub fn keys(&self) -> Vec<&str> {
        let grid = self.grid.iter().map(|(k, _)| k.as_str());
        grid.chain(self.draws.iter().map(|(k, _)| k.as_str()))
            .collect()
    }

    /// Whether the points are draws (for the report's scatter).
    pub fn is_monte_carlo(&self) -> bool {
        !self.draws.is_empty()
    }

    /// Point `i`'s values of [`Plan::keys`].
    pub fn values(&self, i: usize) -> Vec<(String, toml::Value)> {
        let (mut grid_index, sample) = (i / self.samples, i % self.samples);
        let mut out = Vec::with_capacity(self.grid.len() + self.draws.len());
        // The last key varies fastest.
        for (key, values) in self.grid.iter().rev() {
            out.push((key.clone(), values[grid_index % values.len()].clone()));
            grid_index /= values.len();
        }
        out.reverse();
        let mut rng = SplitMix64::stream(self.seed, sample as u64);
        for (key, draw) in &self.draws {
            out.push((key.clone(), toml::Value::Float(draw.sample(&mut rng))));
        }
        out
    }

    /// Point `i`'s config: the base with its values set, parsed and
    /// validated as a config file is. An error names the point and what it
    /// set.
    pub fn config(&self, i: usize) -> Result<LoadedConfig> {
        let values = self.values(i);
        let mut table = self.base.clone();
        unverified_unless_asked(&mut table);
        let described = describe(&values);
        let fail =
            |message: String| invalid(&self.file, format!("point {i} ({described}): {message}"));
        for (key, value) in &values {
            let steps = parse_key(key).map_err(|m| fail(format!("`{key}`: {m}")))?;
            set(&mut table, &steps, value.clone()).map_err(|m| fail(format!("`{key}`: {m}")))?;
        }
        LoadedConfig::from_table(&self.base_file, table).map_err(|e| match e {
            Error::Config { message, .. } => fail(message),
            e => e,
        })
    }
}

/// `gains.verify = false` where the base config leaves it to the default
/// (a point's own keys are set after, so a sweep over it decides): a
/// point's norms are certified by the fast method alone. The reference
/// method's cross-check (a Hamiltonian eigenvalue iteration per norm) is a
/// test of the fast one that `run` and `verify` keep making; no headline
/// column reads it, and it was a third of a two-stage γ point.
fn unverified_unless_asked(table: &mut toml::Table) {
    let gains = table
        .entry("gains")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(gains) = gains {
        gains.entry("verify").or_insert(toml::Value::Boolean(false));
    }
}

/// `key = value, …` for messages.
pub fn describe(values: &[(String, toml::Value)]) -> String {
    let each: Vec<String> = values.iter().map(|(k, v)| format!("{k} = {v}")).collect();
    each.join(", ")
}

fn as_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// A grid entry's values: a list, or a range.
fn grid_values(v: &toml::Value) -> std::result::Result<Vec<toml::Value>, String> {
    match v {
        toml::Value::Array(values) if !values.is_empty() => Ok(values.clone()),
        toml::Value::Array(_) => Err("expected at least one value".into()),
        toml::Value::Table(_) => {
            let r = Range::deserialize(v.clone()).map_err(|e| e.to_string())?;
            range_values(&r)
        }
        other => Err(format!(
            "expected a list of values or {{ from, to, count }}, found {other}"
        )),
    }
}

fn range_values(r: &Range) -> std::result::Result<Vec<toml::Value>, String> {
    let (Some(from), Some(to)) = (as_number(&r.from), as_number(&r.to)) else {
        return Err("expected numbers for `from` and `to`".into());
    };
    if !from.is_finite() || !to.is_finite() {
        return Err(format!(
            "expected finite ends, found from = {from}, to = {to}"
        ));
    }
    if !(1..=MAX_POINTS).contains(&r.count) {
        return Err(format!(
            "expected 1 ≤ count ≤ {MAX_POINTS}, found count = {}",
            r.count
        ));
    }
    if r.log && (from <= 0.0 || to <= 0.0) {
        return Err("a logarithmic range needs positive ends".into());
    }
    let steps = r.count.saturating_sub(1).max(1) as f64;
    let at = |k: usize| {
        let t = k as f64 / steps;
        if r.log {
            (from.ln() + t * (to.ln() - from.ln())).exp()
        } else {
            from + t * (to - from)
        }
    };
    if let (toml::Value::Integer(a), toml::Value::Integer(b), false) = (&r.from, &r.to, r.log) {
        let span = b - a;
        let n = r.count.saturating_sub(1).max(1) as i64;
        if span % n != 0 {
            return Err(format!(
                "integers from {a} to {b} in {} values do not come out whole: expected a \
                 count that divides the span, or float ends",
                r.count
            ));
        }
        return Ok((0..r.count as i64)
            .map(|k| toml::Value::Integer(a + k * span / n))
            .collect());
    }
    Ok((0..r.count).map(|k| toml::Value::Float(at(k))).collect())
}

fn resolve(d: &Distribution, base: Option<f64>) -> std::result::Result<Draw, String> {
    let centre = |given: Option<f64>| {
        given.or(base).ok_or_else(|| {
            "the base config has no number at this key to centre the draw on: expected \
             `mean` (normal) or `low` and `high` (uniform)"
                .to_owned()
        })
    };
    let draw = match *d {
        Distribution::Normal {
            mean,
            sd,
            relative_sd,
        } => {
            let mean = centre(mean)?;
            let sd = match (sd, relative_sd) {
                (Some(sd), None) => sd,
                (None, Some(r)) => r * mean.abs(),
                _ => return Err("expected one of `sd` and `relative_sd`".into()),
            };
            Draw::Normal { mean, sd }
        }
        Distribution::Uniform {
            low,
            high,
            relative,
        } => match (low, high, relative) {
            (Some(low), Some(high), None) => Draw::Uniform { low, high },
            (None, None, Some(r)) => {
                let c = centre(None)?;
                Draw::Uniform {
                    low: c - r * c.abs(),
                    high: c + r * c.abs(),
                }
            }
            _ => return Err("expected `low` and `high`, or `relative`".into()),
        },
    };
    let ok = match draw {
        Draw::Normal { mean, sd } => mean.is_finite() && sd.is_finite() && sd >= 0.0,
        Draw::Uniform { low, high } => low.is_finite() && high.is_finite() && low <= high,
    };
    if ok {
        Ok(draw)
    } else {
        Err(format!(
            "expected finite values, sd ≥ 0 and low ≤ high, found {draw:?}"
        ))
    }
}

/// `piezo.pairs[1].start_m` as its steps.
fn parse_key(key: &str) -> std::result::Result<Vec<Step>, String> {
    let mut steps = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = part.split_once('[').map_or((part, ""), |(n, r)| (n, r));
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "expected a dotted path of config keys such as `beam.thickness_m` or \
                 `piezo.pairs[0].start_m`, found {key:?}"
            ));
        }
        steps.push(Step::Key(name.to_owned()));
        while !rest.is_empty() {
            let (index, after) = rest
                .split_once(']')
                .ok_or_else(|| format!("unclosed `[` in {key:?}"))?;
            let i: usize = index
                .parse()
                .map_err(|_| format!("expected an index in `[…]` of {key:?}, found {index:?}"))?;
            steps.push(Step::Index(i));
            rest = after.strip_prefix('[').unwrap_or(after);
            if !after.is_empty() && !after.starts_with('[') {
                return Err(format!("unexpected {after:?} after `]` in {key:?}"));
            }
        }
    }
    Ok(steps)
}

fn lookup<'t>(table: &'t toml::Table, steps: &[Step]) -> Option<&'t toml::Value> {
    let (first, rest) = steps.split_first()?;
    let Step::Key(k) = first else { return None };
    rest.iter().try_fold(table.get(k)?, |v, step| match step {
        Step::Key(k) => v.as_table()?.get(k),
        Step::Index(i) => v.as_array()?.get(*i),
    })
}

/// Sets the value at `steps`, creating the tables on the way (and a
/// list's entry one past its end).
fn set(
    table: &mut toml::Table,
    steps: &[Step],
    value: toml::Value,
) -> std::result::Result<(), String> {
    let Some((Step::Key(first), rest)) = steps.split_first() else {
        return Err("expected a key first".into());
    };
    let mut slot = table
        .entry(first.clone())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    for step in rest {
        slot = match step {
            Step::Key(k) => slot
                .as_table_mut()
                .ok_or_else(|| format!("expected a table above `{k}`"))?
                .entry(k.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            Step::Index(i) => {
                let list = slot
                    .as_array_mut()
                    .ok_or_else(|| format!("expected a list before `[{i}]`"))?;
                if *i == list.len() {
                    list.push(toml::Value::Table(toml::Table::new()));
                }
                let len = list.len();
                list.get_mut(*i).ok_or_else(|| {
                    format!("the list has {len} entries: expected an index up to {len}")
                })?
            }
        };
    }
    *slot = value;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's beam with one pair at the root.
    fn base() -> String {
        format!(
            "{}\n[[piezo.pairs]]\nstart_m = 0.0\nlength_m = 0.046\n",
            crate::config::tests::BEAM
        )
    }

    fn plan(sweep: &str) -> Result<Plan> {
        let file: SweepFile = toml::from_str(sweep).unwrap();
        let base: toml::Table = toml::from_str(&base()).unwrap();
        Plan::build(Path::new("s.toml"), "s", "base.toml".into(), base, file)
    }

    #[test]
    fn a_grid_is_every_combination_with_the_last_key_fastest() {
        let p = plan(
            r#"[grid]
"beam.elements" = { from = 20, to = 40, count = 3 }
"gains.gammas" = [[10.0], [1.0]]
"#,
        )
        .unwrap();
        assert_eq!(p.len(), 6);
        let v: Vec<String> = (0..6).map(|i| describe(&p.values(i))).collect();
        assert_eq!(v[0], "beam.elements = 20, gains.gammas = [10.0]");
        assert_eq!(v[1], "beam.elements = 20, gains.gammas = [1.0]");
        assert_eq!(v[5], "beam.elements = 40, gains.gammas = [1.0]");
        let c = p.config(3).unwrap();
        assert_eq!(c.config.beam.elements, Some(30));
        assert_eq!(c.config.gains.gammas, [1.0]);
    }

    #[test]
    fn draws_are_the_same_at_every_grid_point_and_follow_their_distribution() {
        let p = plan(
            r#"[grid]
"beam.elements" = [20, 30]
[monte_carlo]
samples = 4000
seed = 3
[monte_carlo.draw]
"beam.thickness_m" = { normal = { relative_sd = 0.01 } }
"beam.youngs_modulus_pa" = { uniform = { relative = 0.02 } }
"#,
        )
        .unwrap();
        assert_eq!(p.len(), 8000);
        assert_eq!(p.values(7)[1..], p.values(4007)[1..]);
        let draws: Vec<(f64, f64)> = (0..4000)
            .map(|i| {
                let v = p.values(i);
                (v[1].1.as_float().unwrap(), v[2].1.as_float().unwrap())
            })
            .collect();
        let n = draws.len() as f64;
        let mean = draws.iter().map(|d| d.0).sum::<f64>() / n;
        let sd = (draws.iter().map(|d| (d.0 - mean).powi(2)).sum::<f64>() / n).sqrt();
        let (t, s) = (0.0015494, 0.0015494 * 0.01);
        // Four standard errors of the mean and of the standard deviation.
        stages::assert_close!(mean, t, abs = 4.0 * s / n.sqrt());
        stages::assert_close!(sd, s, abs = 4.0 * s / (2.0 * n).sqrt());
        let (lo, hi) = (6.89e10 * 0.98, 6.89e10 * 1.02);
        assert!(draws.iter().all(|d| (lo..hi).contains(&d.1)));
    }

    #[test]
    fn points_skip_the_reference_check_unless_the_base_or_the_sweep_asks() {
        let swept = |sweep: &str| plan(sweep).unwrap().config(0).unwrap().config.gains.verify;
        assert_eq!(swept("[grid]\n\"gains.gammas\" = [[2.0]]\n"), Some(false));
        assert_eq!(swept("[grid]\n\"gains.verify\" = [true]\n"), Some(true));
        let file: SweepFile = toml::from_str("[grid]\n\"gains.gammas\" = [[2.0]]\n").unwrap();
        let asked = format!("{}\n[gains]\nverify = true\n", base());
        let base: toml::Table = toml::from_str(&asked).unwrap();
        let p = Plan::build(Path::new("s.toml"), "s", "base.toml".into(), base, file).unwrap();
        assert_eq!(p.config(0).unwrap().config.gains.verify, Some(true));
    }

    #[test]
    fn an_invalid_point_is_named_by_its_index_and_key() {
        let p = plan("[grid]\n\"beam.thickness_m\" = [0.0015, -0.001]\n").unwrap();
        assert!(p.config(0).is_ok());
        let e = p.config(1).unwrap_err().to_string();
        assert!(
            e.contains("point 1 (beam.thickness_m = -0.001)") && e.contains("thickness_m"),
            "{e}"
        );
        let p = plan("[grid]\n\"beam.elements\" = [20.5]\n").unwrap();
        let e = p.config(0).unwrap_err().to_string();
        assert!(e.contains("point 0") && e.contains("elements"), "{e}");
    }

    #[test]
    fn a_list_entry_one_past_the_end_adds_an_entry() {
        let p = plan(
            r#"[grid]
"piezo.pairs[1].start_m" = [0.1, 0.2]
"piezo.pairs[1].length_m" = [0.046]
"#,
        )
        .unwrap();
        let c = p.config(1).unwrap();
        assert_eq!(c.config.piezo.pairs.len(), 2);
        let p = plan("[grid]\n\"piezo.pairs[3].start_m\" = [0.1]\n").unwrap();
        let e = p.config(0).unwrap_err().to_string();
        assert!(e.contains("the list has 1 entries"), "{e}");
    }

    #[test]
    fn careless_sweep_files_are_refused_with_the_key() {
        let e = plan("[grid]\n\"beam.elements\" = { from = 20, to = 45, count = 3 }\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`grid.\"beam.elements\"`") && e.contains("whole"),
            "{e}"
        );
        let e = plan("[grid]\n\"beam..x\" = [1]\n").unwrap_err().to_string();
        assert!(e.contains("dotted path"), "{e}");
        let e = plan("[grid]\n\"beam.x\" = []\n").unwrap_err().to_string();
        assert!(e.contains("at least one value"), "{e}");
        let e = plan(
            "[monte_carlo]\nsamples = 2\n[monte_carlo.draw]\n\"gains.x\" = { normal = { sd = 1.0 } }\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("no number at this key"), "{e}");
        let e = plan("[grid]\n\"a\" = { from = 1, to = 2, count = 2000000 }\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("count"), "{e}");
        let e = plan("").unwrap_err().to_string();
        assert!(e.contains("expected keys to vary"), "{e}");
        let many = "[grid]\n\"a\" = { from = 1.0, to = 2.0, count = 1000 }\n\"b\" = { from = 1.0, to = 2.0, count = 1001 }\n";
        assert!(plan(many).unwrap_err().to_string().contains("more than"));
    }

    proptest::proptest! {
        /// Any key text is parsed or refused, never a panic; a key that
        /// parses is set and read back at its place.
        #[test]
        fn keys_parse_or_are_refused_and_set_what_they_name(key in "[a-z_.\\[\\]0-9]{0,24}") {
            if let Ok(steps) = parse_key(&key) {
                let mut t = toml::Table::new();
                if set(&mut t, &steps, toml::Value::Integer(7)).is_ok() {
                    proptest::prop_assert_eq!(lookup(&t, &steps), Some(&toml::Value::Integer(7)));
                }
            }
        }

        /// Every point of a grid is one combination, and each combination
        /// is one point.
        #[test]
        fn grid_points_are_the_combinations(a in 1usize..5, b in 1usize..5) {
            let list = |n: usize| (0..n).map(|i| i.to_string()).collect::<Vec<_>>().join(", ");
            let p = plan(&format!("[grid]\n\"x\" = [{}]\n\"y\" = [{}]\n", list(a), list(b))).unwrap();
            let seen: std::collections::BTreeSet<String> =
                (0..p.len()).map(|i| describe(&p.values(i))).collect();
            proptest::prop_assert_eq!(seen.len(), a * b);
        }
    }

    #[test]
    fn log_ranges_are_even_in_the_logarithm() {
        let v = range_values(&Range {
            from: toml::Value::Float(0.1),
            to: toml::Value::Float(10.0),
            count: 3,
            log: true,
        })
        .unwrap();
        let x: Vec<f64> = v.iter().map(|v| v.as_float().unwrap()).collect();
        stages::assert_close!(x[1], 1.0, abs = 4.0 * f64::EPSILON);
    }
}
