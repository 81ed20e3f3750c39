//! The pipeline's config: one TOML file, one section per concern.
//!
//! Unknown keys are errors (`deny_unknown_fields` everywhere), so a typo
//! such as `lenght_m` is caught instead of silently falling back to a
//! default. Each stage depends on named sections only; the engine hashes
//! those sections in canonical form (parsed, defaults filled in, keys
//! sorted), so reordering keys, reformatting or spelling out a default does
//! not make anything stale.

use crate::error::{Error, Result};
use crate::stage::RawInput;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use stages::beam::fem::BeamSection;
use stages::beam::modal::ModalConfig;
use stages::beam::piezo::PiezoConfig;
use stages::control::dynamic::DynamicConfig;
use stages::control::hinf::closed_loop::ClosedLoopConfig;
use stages::control::hinf::design::{GainsConfig, ModelConfig};
use stages::control::placement::PlacementConfig;
use stages::control::target::discrete::ExportConfig;
use stages::control::uncertainty::UncertaintyConfig;
use stages::dynamics::SensorChain;
use stages::dynamics::duhamel::DuhamelConfig;
use stages::fitting::damping::DampingConfig;
use stages::fitting::identification::IdentificationConfig;
use stages::formats::hammer::{HammerConfig, HammerPoint};
use stages::formats::response::ResponseConfig;
use stages::hammer::FrfConfig;
use stages::hammer::analyzer::AnalyzerPoint;
use stages::output::figure::Forms;
use stages::output::names::output_stem;
use std::path::{Path, PathBuf};

/// The whole config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The beam: geometry, material, mesh and supports (stage `fem`); the
    /// length alone for a hammer test's FRFs and identification.
    pub beam: BeamSection,
    /// Modal analysis (stage `modal`).
    #[serde(default)]
    pub modal: ModalConfig,
    /// The collocated PZT pairs: material, size and places (paper §4).
    #[serde(default = "PiezoConfig::pzt5a_at_root")]
    pub piezo: PiezoConfig,
    /// What lies between the PZT sensor and the measured signal (§9).
    #[serde(default)]
    pub sensor_chain: SensorChain,
    /// Impact-hammer records (stage `hammer`), one `[[hammer]]` table each.
    #[serde(default)]
    pub hammer: Vec<HammerConfig>,
    /// Impact tests measured point by point (stage `frf`), one
    /// `[[hammer_point]]` each: every hit at one place.
    #[serde(default)]
    pub hammer_point: Vec<HammerPoint>,
    /// Modal tests an analyzer measured (stage `frf`), one
    /// `[[analyzer_point]]` per FRF: the points of a roving-hammer or
    /// roving-sensor test, read from the analyzer's files.
    #[serde(default)]
    pub analyzer_point: Vec<AnalyzerPoint>,
    /// How hammer records become FRFs (stage `frf`).
    #[serde(default)]
    pub frf: FrfConfig,
    /// Modal identification from the hammer FRFs (stage `modal_id`).
    #[serde(default)]
    pub modal_id: IdentificationConfig,
    /// Analyzer frequency responses (stage `response`), one `[[response]]` each.
    #[serde(default)]
    pub response: Vec<ResponseConfig>,
    /// The Rayleigh damping fit (stage `damping`).
    #[serde(default)]
    pub damping: DampingConfig,
    /// The simulated hammer tests (stage `duhamel`).
    #[serde(default)]
    pub duhamel: DuhamelConfig,
    /// The design loop's damping: fitted, or assumed (stage `model`).
    #[serde(default)]
    pub model: ModelConfig,
    /// The static H∞ designs (stage `gains`).
    #[serde(default)]
    pub gains: GainsConfig,
    /// The closed-loop responses (stage `closed_loop`).
    #[serde(default)]
    pub closed_loop: ClosedLoopConfig,
    /// The dynamic comparison controller (stage `dynamic`).
    #[serde(default)]
    pub dynamic: DynamicConfig,
    /// The pair's placement sweep (stage `placement`).
    #[serde(default)]
    pub placement: PlacementConfig,
    /// The designs on loops sampled from the fit's uncertainties (stage
    /// `uncertainty`).
    #[serde(default)]
    pub uncertainty: UncertaintyConfig,
    /// The designs for a real-time target (stage `export`).
    #[serde(default)]
    pub export: ExportConfig,
    /// Which forms of their figures the stages draw.
    #[serde(default)]
    pub figures: FigureConfig,
}

/// The `[figures]` section.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureConfig {
    /// Also draw every figure's print forms (PNG at 300 dpi and PDF),
    /// which the report then links; the screen's (SVG, PNG and the
    /// curves the report shows) are always drawn.
    #[serde(default)]
    pub print: bool,
}

impl FigureConfig {
    pub fn forms(self) -> Forms {
        if self.print {
            Forms::ScreenAndPrint
        } else {
            Forms::Screen
        }
    }
}

impl Config {
    /// The lab files of the `[[hammer]]` entries, for the stages that read them.
    pub fn hammer_files(&self) -> Vec<RawInput> {
        let file = |(i, h): (usize, &HammerConfig)| RawInput::new(i, "hammer", &h.file);
        self.hammer.iter().enumerate().map(file).collect()
    }

    /// The record files of the `[[hammer_point]]` entries.
    pub fn hammer_point_files(&self) -> Vec<RawInput> {
        let mut out = Vec::new();
        for (i, p) in self.hammer_point.iter().enumerate() {
            out.extend(p.files.iter().map(|f| RawInput::new(i, "hammer_point", f)));
        }
        out
    }

    /// The analyzer files of the `[[analyzer_point]]` entries.
    pub fn analyzer_point_files(&self) -> Vec<RawInput> {
        let files = |(i, p): (usize, &AnalyzerPoint)| {
            let each = move |f: String| RawInput::new(i, "analyzer_point", &f);
            p.files().into_iter().map(each)
        };
        self.analyzer_point
            .iter()
            .enumerate()
            .flat_map(files)
            .collect()
    }

    /// The analyzer files of the `[[response]]` entries (an entry may name
    /// several, one per trace).
    pub fn response_files(&self) -> Vec<RawInput> {
        let files = |(i, r): (usize, &ResponseConfig)| {
            let each = move |f: String| RawInput::new(i, "response", &f);
            r.files().into_iter().map(each)
        };
        self.response.iter().enumerate().flat_map(files).collect()
    }

    /// Checks every value the moment the config is read, so `status`,
    /// `list` and `run` refuse the same configs before any stage runs: each
    /// section's own ranges, the patches against the beam, and the lab
    /// inventory's output names (two entries that would publish under one
    /// name would overwrite each other's results).
    pub fn validate(&self) -> std::result::Result<(), String> {
        let sections = || -> stages::Result<()> {
            let length_m = self.beam.validate()?;
            self.modal.validate()?;
            self.piezo.validate(length_m)?;
            self.sensor_chain.validate("sensor_chain")?;
            stages::formats::hammer::validate(&self.hammer, length_m)?;
            stages::formats::hammer::validate_points(&self.hammer_point, length_m)?;
            stages::hammer::analyzer::validate(&self.analyzer_point, length_m)?;
            self.frf.validate()?;
            self.modal_id.validate()?;
            for (i, r) in self.response.iter().enumerate() {
                r.validate(&format!("response[{i}]"))?;
            }
            self.damping.validate()?;
            self.duhamel.validate()?;
            self.model.validate()?;
            self.gains.validate()?;
            self.closed_loop.validate()?;
            self.dynamic.validate()?;
            self.placement.validate()?;
            self.uncertainty.validate()?;
            self.export.validate()
        };
        // First: a path outside the raw data is refused before anything
        // else is said about the file (its format, its name).
        self.check_lab_paths()?;
        sections().map_err(|e| e.to_string())?;
        self.check_measurements()?;
        unique_stems(self.hammer.iter().map(|h| &h.file), "hammer")?;
        unique_stems(self.response.iter().map(|r| &r.file), "response")?;
        unique_stems(self.hammer_point.iter().map(|p| &p.name), "hammer_point")?;
        self.check_point_names()?;
        for (i, p) in self.hammer_point.iter().enumerate() {
            unique_stems(
                p.responses.iter().map(|c| &c.column),
                &format!("hammer_point[{i}].responses"),
            )?;
        }
        for (i, h) in self.hammer.iter().enumerate() {
            unique_stems(
                h.responses.iter().map(|c| &c.column),
                &format!("hammer[{i}].responses"),
            )?;
        }
        Ok(())
    }

    /// Every lab file is named relative to the raw-data directory and stays
    /// inside it: no absolute path, no `..` (links inside the raw data are
    /// resolved and checked when the file is read).
    fn check_lab_paths(&self) -> std::result::Result<(), String> {
        use std::path::Component;
        let files = self.hammer_files().into_iter();
        let files = files
            .chain(self.hammer_point_files())
            .chain(self.analyzer_point_files())
            .chain(self.response_files());
        for r in files {
            let path = std::path::Path::new(&r.path);
            let inside = path
                .components()
                .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
            if r.path.is_empty() || !inside || path.components().next().is_none() {
                return Err(format!(
                    "`{}` = {:?}: expected a path relative to the raw-data directory and \
                     inside it (such as \"hammer/tip.csv\"; no leading `/`, no `..`)",
                    r.key, r.path
                ));
            }
        }
        Ok(())
    }

    /// `damping.measurements` names files of the inventory or hammer FRFs
    /// to a point sensor.
    fn check_measurements(&self) -> std::result::Result<(), String> {
        let length_m = self.beam.length_m;
        let hammer_frfs = self.hammer_point.iter().flat_map(|p| {
            p.responses
                .iter()
                .filter(move |c| {
                    stages::dynamics::Motion::point_sensor(c.measures, c.at_m, length_m).is_some()
                })
                .map(|c| stages::hammer::frf_name(&p.name, &c.column))
        });
        let names: Vec<String> = self
            .response
            .iter()
            .map(|r| r.file.clone())
            .chain(hammer_frfs)
            .collect();
        for (i, f) in self.damping.measurements.iter().enumerate() {
            if !names.contains(f) {
                let known: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
                return Err(format!(
                    "`damping.measurements[{i}]` = {f:?}: expected a file of a [[response]] \
                     entry or a hammer FRF to a point sensor ({})",
                    if known.is_empty() {
                        "there are none".to_owned()
                    } else {
                        known.join(", ")
                    }
                ));
            }
        }
        Ok(())
    }
}

/// Refuses two names of the list `key` that fold to one output stem.
fn unique_stems<'a>(
    names: impl Iterator<Item = &'a String>,
    key: &str,
) -> std::result::Result<(), String> {
    let mut seen: std::collections::BTreeMap<String, (usize, &str)> = Default::default();
    for (i, name) in names.enumerate() {
        let stem = output_stem(name);
        if let Some((j, other)) = seen.insert(stem.clone(), (i, name)) {
            return Err(format!(
                "`{key}[{j}]` {other:?} and `{key}[{i}]` {name:?} would both publish \
                 their results as `{stem}`: expected names that differ in more than \
                 punctuation (rename one of them)"
            ));
        }
    }
    Ok(())
}

impl Config {
    /// Every point of the `frf` stage publishes under its name's stem:
    /// an analyzer point's name (shared by its channels) may be neither a
    /// hammer point's nor another analyzer point's that differs only in
    /// punctuation.
    fn check_point_names(&self) -> std::result::Result<(), String> {
        let mut seen: std::collections::BTreeMap<String, (String, &str)> = Default::default();
        for (i, p) in self.hammer_point.iter().enumerate() {
            seen.insert(
                output_stem(&p.name),
                (format!("hammer_point[{i}]"), &p.name),
            );
        }
        for (i, p) in self.analyzer_point.iter().enumerate() {
            let stem = output_stem(&p.name);
            match seen.get(&stem) {
                Some((key, name)) if !(key.starts_with("analyzer") && *name == p.name) => {
                    return Err(format!(
                        "`{key}` {name:?} and `analyzer_point[{i}]` {:?} would both publish \
                         their FRFs as `{stem}`: expected another name (an analyzer point's \
                         channels share its name exactly)",
                        p.name
                    ));
                }
                Some(_) => {}
                None => {
                    seen.insert(stem, (format!("analyzer_point[{i}]"), &p.name));
                }
            }
        }
        Ok(())
    }
}

/// A parsed config and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    pub path: PathBuf,
    pub config: Config,
    canonical: Value,
}

impl LoadedConfig {
    /// Parses `text` as the config file `path`.
    pub fn parse(path: &Path, text: &str) -> Result<LoadedConfig> {
        let config: Config = toml::from_str(text).map_err(|e| Error::Config {
            file: path.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        Self::checked(path, config)
    }

    /// The config a TOML table holds (a sweep's point: a config file with
    /// keys replaced), checked as a file is.
    pub fn from_table(path: &Path, table: toml::Table) -> Result<LoadedConfig> {
        let config: Config =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| Error::Config {
                    file: path.to_owned(),
                    message: e.to_string().trim_end().to_owned(),
                })?;
        Self::checked(path, config)
    }

    fn checked(path: &Path, config: Config) -> Result<LoadedConfig> {
        config.validate().map_err(|message| Error::Config {
            file: path.to_owned(),
            message,
        })?;
        let canonical = serde_json::to_value(&config).map_err(|e| Error::Config {
            file: path.to_owned(),
            message: format!("cannot canonicalise: {e}"),
        })?;
        Ok(LoadedConfig {
            path: path.to_owned(),
            config,
            canonical,
        })
    }

    /// Reads and parses the config file at `path`.
    pub fn load(path: &Path) -> Result<LoadedConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Config {
            file: path.to_owned(),
            message: format!("cannot read it: {e}"),
        })?;
        Self::parse(path, &text)
    }

    /// BLAKE3 of the whole canonical config: what the report's provenance
    /// names.
    pub fn hash(&self) -> String {
        crate::store::hash_bytes(
            &serde_json::to_vec(&self.canonical).expect("JSON values serialise"),
        )
    }

    /// The named sections (or dotted keys, such as `beam.length_m`) in
    /// canonical form, as one JSON object keyed by those names.
    pub fn sections(&self, names: &[&str]) -> Value {
        Value::Object(
            names
                .iter()
                .map(|&n| {
                    let v = n
                        .split('.')
                        .try_fold(&self.canonical, |v, k| v.get(k))
                        .cloned()
                        .unwrap_or(Value::Null);
                    (n.to_owned(), v)
                })
                .collect(),
        )
    }
}

/// Dotted keys whose values differ between two canonical JSON values.
pub fn changed_keys(old: &Value, new: &Value) -> Vec<String> {
    fn walk(prefix: &str, old: Option<&Value>, new: Option<&Value>, out: &mut Vec<String>) {
        match (old, new) {
            (Some(Value::Object(a)), Some(Value::Object(b))) => {
                let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&p, a.get(k), b.get(k), out);
                }
            }
            (a, b) if a != b => out.push(prefix.to_owned()),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(old), Some(new), &mut out);
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The paper's beam, the one section a config must have.
    pub(crate) const BEAM: &str = r#"
[beam]
length_m = 0.330
width_m = 0.0508
thickness_m = 0.0015494
youngs_modulus_pa = 6.89e10
density_kg_m3 = 2730.0
elements = 20
root = "clamped"
tip = "free"
"#;

    #[test]
    fn formatting_and_defaults_do_not_change_the_canonical_form() {
        let a = LoadedConfig::parse(Path::new("a.toml"), BEAM).unwrap();
        let reordered = BEAM.replace("elements = 20\n", "") + "\n[modal]\nfigure_modes = 4\n";
        let reordered = reordered.replace("[beam]\n", "[beam]\nelements   =   20 # mesh\n");
        let b = LoadedConfig::parse(Path::new("b.toml"), &reordered).unwrap();
        assert_eq!(
            a.sections(&["beam", "modal"]),
            b.sections(&["beam", "modal"])
        );
    }

    #[test]
    fn misspelled_keys_are_named() {
        let bad = BEAM.replace("length_m", "lenght_m");
        let err = LoadedConfig::parse(Path::new("c.toml"), &bad)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("lenght_m") && err.contains("c.toml") && err.contains("line 3"),
            "{err}"
        );
        let bad = BEAM.replace("\"free\"", "\"fixed\"");
        let err = LoadedConfig::parse(Path::new("c.toml"), &bad)
            .unwrap_err()
            .to_string();
        assert!(err.contains("fixed") && err.contains("clamped"), "{err}");
        let bad = BEAM.to_owned() + "[modl]\nmodes = 3\n";
        let err = LoadedConfig::parse(Path::new("c.toml"), &bad)
            .unwrap_err()
            .to_string();
        assert!(err.contains("modl"), "{err}");
    }

    #[test]
    fn entries_whose_output_stems_collide_are_refused() {
        let names = ["hammer/tip_impact.csv", "hammer/tip_impact.mcap"].map(String::from);
        assert!(unique_stems(names.iter(), "hammer").is_ok());
        let names = ["hammer/tip_impact.csv", "hammer/tip impact.csv"].map(String::from);
        let e = unique_stems(names.iter(), "hammer").unwrap_err();
        assert!(
            e.contains(
                "`hammer[0]` \"hammer/tip_impact.csv\" and `hammer[1]` \"hammer/tip impact.csv\""
            ),
            "{e}"
        );
    }

    #[test]
    fn changed_keys_are_dotted_paths() {
        let a = serde_json::json!({"beam": {"elements": 20, "length_m": 0.33}, "modal": {"modes": null}});
        let b =
            serde_json::json!({"beam": {"elements": 40, "length_m": 0.33}, "modal": {"modes": 5}});
        assert_eq!(changed_keys(&a, &b), ["beam.elements", "modal.modes"]);
        assert!(changed_keys(&a, &a).is_empty());
    }
}
