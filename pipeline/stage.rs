//! What the engine and a stage's `run` function share: the declaration of a
//! stage ([`Stage`]) and what a running stage can see ([`Context`]).
//!
//! A stage reads only what it declares: its config slices through
//! [`Context::param`] (from the bytes hashed into its cache key, so a key it
//! forgot to declare is an error, not a silently stale cache), its upstream
//! results through typed [`Upstream`] keys, its raw files through
//! [`Context::raw`] and upstream files through [`Context::file`].

use crate::artifact::Produced;
use crate::config::Config;
use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use stages::output::figure::{Figure, LineChart};
use std::collections::BTreeMap;
use std::marker::PhantomData;

/// A raw file a stage reads: its path under the raw-data directory and the
/// config key that names it (for error messages).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawInput {
    pub key: String,
    pub path: String,
}

impl RawInput {
    /// Entry `index` of the config's `section` list (`[[hammer]]`), whose
    /// `file` key names `path`.
    pub fn new(index: usize, section: &str, path: &str) -> Self {
        RawInput {
            key: format!("{section}[{index}].file"),
            path: path.to_owned(),
        }
    }
}

/// One stage of the DAG.
pub struct Stage {
    pub name: &'static str,
    pub version: u32,
    pub about: &'static str,
    pub upstream: &'static [&'static str],
    /// Upstream stages whose published files (not only their values) the
    /// stage reads through [`Context::file`]: their files' hashes join its
    /// cache key, so a changed figure upstream reaches it.
    pub reads_files: &'static [&'static str],
    /// Config sections (`beam`) or single keys (`beam.length_m`) the stage
    /// reads: its params, hashed into its cache key.
    pub params: &'static [&'static str],
    /// Whether the stage prints the run itself (the config's hash and
    /// every stage's computation, as the report does): those then join
    /// its cache key.
    pub prints_run: bool,
    pub raw_inputs: fn(&Config) -> Vec<RawInput>,
    pub run: fn(&Context) -> Result<Produced>,
}

impl Stage {
    /// A stage with no upstream, params, raw files or files read; the
    /// methods below declare them.
    pub const fn new(
        name: &'static str,
        version: u32,
        run: fn(&Context) -> Result<Produced>,
    ) -> Self {
        Stage {
            name,
            version,
            about: "",
            upstream: &[],
            reads_files: &[],
            params: &[],
            prints_run: false,
            raw_inputs: no_raw,
            run,
        }
    }

    pub const fn about(mut self, about: &'static str) -> Self {
        self.about = about;
        self
    }

    pub const fn upstream(mut self, upstream: &'static [&'static str]) -> Self {
        self.upstream = upstream;
        self
    }

    pub const fn reads_files(mut self, stages: &'static [&'static str]) -> Self {
        self.reads_files = stages;
        self
    }

    pub const fn prints_run(mut self) -> Self {
        self.prints_run = true;
        self
    }

    pub const fn params(mut self, params: &'static [&'static str]) -> Self {
        self.params = params;
        self
    }

    pub const fn raw_inputs(mut self, raw_inputs: fn(&Config) -> Vec<RawInput>) -> Self {
        self.raw_inputs = raw_inputs;
        self
    }
}

/// The result of upstream stage `name`, of type `T`: declared once, so the
/// declaration table and the `run` functions cannot disagree on a name or a
/// type.
pub struct Upstream<T> {
    pub name: &'static str,
    value: PhantomData<fn() -> T>,
}

impl<T> Upstream<T> {
    pub const fn new(name: &'static str) -> Self {
        Upstream {
            name,
            value: PhantomData,
        }
    }
}

/// What a running stage can see: the config slices it declares (its
/// `params`, as hashed into its cache key), its upstream results, the
/// files of the stages it reads files of, and the bytes of its raw files
/// (read by the engine).
pub struct Context<'a> {
    pub stage: &'static str,
    /// The declared params in canonical form, keyed by their names.
    pub(crate) params: serde_json::Value,
    /// BLAKE3 of the canonical config.
    pub config_hash: String,
    /// Each upstream stage's value by its object hash: read from the store
    /// when a stage asks for it and dropped once decoded, so a stage does
    /// not hold the bytes of a large upstream value (every mode shape of a
    /// fine mesh) beside the decoded value for its whole run.
    pub(crate) upstream: BTreeMap<&'static str, crate::store::Hash>,
    /// The files of the `reads_files` stages: (stage, name) → object hash.
    pub(crate) files: BTreeMap<(String, String), crate::store::Hash>,
    pub(crate) store: &'a crate::store::Store,
    pub(crate) raw: BTreeMap<String, Vec<u8>>,
    /// Every stage's last computation as its manifest records it, in
    /// declaration order (for the report's provenance).
    pub(crate) provenance: Vec<stages::report::Provenance>,
}

impl Context<'_> {
    /// The config slice `key` (a section, `beam`, or a dotted key,
    /// `beam.length_m`), deserialised from exactly the canonical value that
    /// was hashed: a stage cannot read config its cache key does not see.
    pub fn param<T: DeserializeOwned>(&self, key: &str) -> Result<T> {
        let value = self.params.get(key).ok_or_else(|| {
            Error::Declaration(format!(
                "stage `{}` reads config `{key}`, which its params do not declare",
                self.stage
            ))
        })?;
        T::deserialize(value).map_err(|e| Error::Artifact {
            stage: self.stage,
            message: format!("cannot read config `{key}`: {e}"),
        })
    }

    /// The typed result of an upstream stage.
    pub fn get<T: DeserializeOwned>(&self, key: Upstream<T>) -> Result<T> {
        let name = key.name;
        let hash = self.upstream.get(name).ok_or_else(|| {
            Error::Declaration(format!(
                "stage `{}` reads `{name}`, which it does not declare upstream",
                self.stage
            ))
        })?;
        let bytes = self.store.get(hash).map_err(|p| Error::Artifact {
            stage: self.stage,
            message: format!("the result of upstream `{name}` is {p:?} in the cache"),
        })?;
        serde_json::from_slice(&bytes).map_err(|e| Error::Artifact {
            stage: self.stage,
            message: format!("cannot read the result of `{name}`: {e}"),
        })
    }

    /// The bytes of a declared raw file.
    ///
    /// # Panics
    /// If the stage's `raw_inputs` did not declare `path`: a declaration bug.
    pub fn raw(&self, path: &str) -> &[u8] {
        self.raw.get(path).unwrap_or_else(|| {
            panic!(
                "stage `{}` reads raw file {path:?}, which its raw_inputs do not declare",
                self.stage
            )
        })
    }

    /// The bytes of file `name` of upstream stage `stage`, checked against
    /// its hash; the stage must declare `stage` in `reads_files`.
    pub fn file(&self, stage: &str, name: &str) -> Result<Vec<u8>> {
        let hash = self
            .files
            .get(&(stage.to_owned(), name.to_owned()))
            .ok_or_else(|| Error::Artifact {
                stage: self.stage,
                message: format!(
                    "reads `{stage}/{name}`, which `{stage}` did not write or which the \
                     stage does not declare in reads_files"
                ),
            })?;
        self.store.get(hash).map_err(|p| Error::Artifact {
            stage: self.stage,
            message: format!("the file `{stage}/{name}` is {p:?} in the cache"),
        })
    }

    /// The stage's output, starting from its typed value: files added to it
    /// go to the artifact store as they are added.
    pub fn produce<T: serde::Serialize>(&self, value: &T) -> Produced {
        Produced::streaming(value, self.store.clone())
    }

    /// Where every stage's current result came from.
    pub fn provenance(&self) -> &[stages::report::Provenance] {
        &self.provenance
    }

    /// The figures of the stages in `reads_files`, as they published
    /// them: each `<name>.svg` with its `.chart.json` (when it has
    /// curves), `.print.png` and `.pdf`.
    pub fn figures(&self) -> Result<stages::report::StageFigures> {
        let mut figures = stages::report::StageFigures::default();
        let text = |stage: &str, file: &str| {
            String::from_utf8(self.file(stage, file)?).map_err(|e| Error::Artifact {
                stage: self.stage,
                message: format!("{stage}/{file} is not UTF-8: {e}"),
            })
        };
        for (stage, file) in self.files.keys() {
            let Some(name) = file.strip_suffix(".svg") else {
                continue;
            };
            let chart = format!("{name}.chart.json");
            let has = |f: &str| self.files.contains_key(&(stage.clone(), f.to_owned()));
            let figure = stages::report::StageFigure {
                svg: text(stage, file)?,
                chart: has(&chart).then(|| text(stage, &chart)).transpose()?,
                print_png: self.file(stage, &format!("{name}.print.png"))?,
                pdf: self.file(stage, &format!("{name}.pdf"))?,
            };
            figures.insert(stage, name, figure);
        }
        Ok(figures)
    }

    /// `panels` rendered one above the other as the figure `name`.
    pub fn figure(&self, name: &str, panels: &[LineChart]) -> Result<Figure> {
        self.check(stages::output::figure::render_panels(name, panels))
    }

    /// Every `(name, panels)` of `figures` rendered as [`Context::figure`]
    /// does, in parallel: rendering is most of a figure-heavy stage's time,
    /// and the stage is often the last one running.
    pub fn figures_of(&self, figures: Vec<(String, Vec<LineChart>)>) -> Result<Vec<Figure>> {
        use rayon::prelude::*;
        figures
            .into_par_iter()
            .map(|(name, panels)| self.figure(&name, &panels))
            .collect()
    }

    /// An error of this stage about its artifacts.
    pub fn error(&self, message: String) -> Error {
        Error::Artifact {
            stage: self.stage,
            message,
        }
    }

    /// Attaches this stage's name to a computation error.
    pub fn check<T>(&self, r: stages::Result<T>) -> Result<T> {
        r.map_err(|source| Error::Stage {
            stage: self.stage,
            source,
        })
    }
}

/// A stage that reads no raw file.
pub fn no_raw(_: &Config) -> Vec<RawInput> {
    Vec::new()
}
