//! What the engine and a stage share: a stage's declaration ([`StageDef`],
//! one per file under `pipeline/run/`), the engine's row for it
//! ([`Stage`]) and what a running stage can see ([`Context`]).
//!
//! A stage reads only what it declares, and declares each thing once: its
//! config slices are the fields of its [`Params`] (read from the bytes
//! hashed into its cache key, so config its key does not see cannot be
//! read), its upstream results the members of its [`Inputs`] (decoded
//! before it runs, typed by the upstream stage's `Value`), its raw files
//! through [`Context::raw`] and upstream files through [`Context::file`].

use crate::artifact::Produced;
use crate::config::Config;
use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use stages::output::figure::{Figure, LineChart};
use std::collections::BTreeMap;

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
    /// A stage with no upstream, params, raw files or files read, for the
    /// engine's own tests (the pipeline's stages are [`Stage::of`] their
    /// [`StageDef`]); `upstream` and `prints_run` add to it.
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

    pub const fn upstream(mut self, upstream: &'static [&'static str]) -> Self {
        self.upstream = upstream;
        self
    }

    pub const fn prints_run(mut self) -> Self {
        self.prints_run = true;
        self
    }
}

/// A stage's name, which is its file's under `pipeline/run/`: given by
/// the table there ([`crate::run::STAGES`]), so it is written once.
pub trait Named {
    const NAME: &'static str;
}

/// One stage, declared once, in its own file under `pipeline/run/`: its
/// config slices are the fields of its [`Params`] and its upstream stages
/// the members of its [`Inputs`], so the lists the engine hashes and
/// schedules by and what `run` reads cannot disagree. `run` gets them
/// decoded and packages what the `stages` crate computes from them.
pub trait StageDef: Named + 'static {
    /// Raise it when the stage's results change for the same inputs and
    /// code (the code itself is in the key: `pipeline/sources.rs`).
    const VERSION: u32;
    /// One line for `pipeline stages` and the docs.
    const ABOUT: &'static str;
    /// What downstream stages read of this one.
    type Value: DeserializeOwned;
    /// The config slices it reads, declared with [`params!`](crate::stage::params).
    type Params: Params;
    /// The upstream stages whose values it reads: a tuple of their types.
    type Inputs: Inputs;
    /// Upstream stages whose published files (not only their values) it
    /// reads through [`Context::file`].
    const READS_FILES: &'static [&'static str] = &[];
    /// Whether it prints the run itself ([`Stage::prints_run`]).
    const PRINTS_RUN: bool = false;

    /// The raw files it reads under the raw-data directory.
    fn raw_inputs(_config: &Config) -> Vec<RawInput> {
        Vec::new()
    }

    fn run(
        ctx: &Context,
        params: Self::Params,
        inputs: <Self::Inputs as Inputs>::Values,
    ) -> Result<Produced>;
}

/// The config slices a stage reads: [`params!`](crate::stage::params)
/// writes the struct, its keys and its reading from one list.
pub trait Params: Sized {
    const KEYS: &'static [&'static str];
    fn read(config: &ConfigSlices<'_>) -> Result<Self>;
}

impl Params for () {
    const KEYS: &'static [&'static str] = &[];
    fn read(_: &ConfigSlices<'_>) -> Result<Self> {
        Ok(())
    }
}

/// A stage's config struct, each field with its type and the config key
/// (a section, `beam`, or a dotted key, `beam.length_m`) it is read from.
macro_rules! params {
    ($(#[$meta:meta])* struct $name:ident {
        $($(#[$field_meta:meta])* $field:ident: $ty:ty = $key:literal,)*
    }) => {
        $(#[$meta])*
        pub(crate) struct $name {
            $($(#[$field_meta])* pub(crate) $field: $ty,)*
        }

        impl $crate::stage::Params for $name {
            const KEYS: &'static [&'static str] = &[$($key),*];
            fn read(config: &$crate::stage::ConfigSlices<'_>) -> $crate::error::Result<Self> {
                Ok($name { $($field: config.get($key)?,)* })
            }
        }
    };
}
pub(crate) use params;

/// The declared config slices of a running stage, in the canonical form
/// hashed into its key; only the engine makes one.
pub struct ConfigSlices<'a> {
    stage: &'static str,
    params: &'a serde_json::Value,
}

impl ConfigSlices<'_> {
    /// The slice `key`, deserialised from exactly the value that was
    /// hashed: a stage cannot read config its cache key does not see.
    pub fn get<T: DeserializeOwned>(&self, key: &str) -> Result<T> {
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
}

/// The upstream stages a stage reads, as a tuple of their types: their
/// names are its upstream list, their values what its `run` gets.
pub trait Inputs {
    const NAMES: &'static [&'static str];
    type Values;
    fn load(ctx: &Context) -> Result<Self::Values>;
}

impl Inputs for () {
    const NAMES: &'static [&'static str] = &[];
    type Values = ();
    fn load(_: &Context) -> Result<()> {
        Ok(())
    }
}

macro_rules! tuple_inputs {
    ($($stage:ident),+) => {
        impl<$($stage: StageDef),+> Inputs for ($($stage,)+) {
            const NAMES: &'static [&'static str] = &[$($stage::NAME),+];
            type Values = ($($stage::Value,)+);
            fn load(ctx: &Context) -> Result<Self::Values> {
                Ok(($(ctx.upstream_value::<$stage>()?,)+))
            }
        }
    };
}

tuple_inputs!(A);
tuple_inputs!(A, B);
tuple_inputs!(A, B, C);
tuple_inputs!(A, B, C, D);
tuple_inputs!(A, B, C, D, E);
tuple_inputs!(A, B, C, D, E, F);
tuple_inputs!(A, B, C, D, E, F, G);
tuple_inputs!(A, B, C, D, E, F, G, H);
tuple_inputs!(A, B, C, D, E, F, G, H, I);
tuple_inputs!(A, B, C, D, E, F, G, H, I, J);
tuple_inputs!(A, B, C, D, E, F, G, H, I, J, K);
tuple_inputs!(A, B, C, D, E, F, G, H, I, J, K, L);
tuple_inputs!(A, B, C, D, E, F, G, H, I, J, K, L, M);
tuple_inputs!(A, B, C, D, E, F, G, H, I, J, K, L, M, N);
tuple_inputs!(A, B, C, D, E, F, G, H, I, J, K, L, M, N, O);

impl Stage {
    /// The engine's row for stage `S`: its lists from its types.
    pub const fn of<S: StageDef>() -> Stage {
        Stage {
            name: S::NAME,
            version: S::VERSION,
            about: S::ABOUT,
            upstream: <S::Inputs as Inputs>::NAMES,
            reads_files: S::READS_FILES,
            params: <S::Params as Params>::KEYS,
            prints_run: S::PRINTS_RUN,
            raw_inputs: S::raw_inputs,
            run: run_declared::<S>,
        }
    }
}

/// Reads what `S` declares, then runs it.
fn run_declared<S: StageDef>(ctx: &Context) -> Result<Produced> {
    let config = ConfigSlices {
        stage: ctx.stage,
        params: &ctx.params,
    };
    let params = S::Params::read(&config)?;
    let inputs = S::Inputs::load(ctx)?;
    S::run(ctx, params, inputs)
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
    /// The forms of its figures the stage draws (`[figures]`).
    pub(crate) forms: stages::output::figure::Forms,
}

impl Context<'_> {
    /// The value of upstream stage `S`, decoded (its bytes dropped once
    /// read, so a large upstream value is not held twice).
    fn upstream_value<S: StageDef>(&self) -> Result<S::Value> {
        let name = S::NAME;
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
        let produced = Produced::streaming(value, self.store.clone());
        match self.forms {
            stages::output::figure::Forms::Nothing => produced.summary_only(),
            _ => produced,
        }
    }

    /// Where every stage's current result came from.
    pub fn provenance(&self) -> &[stages::report::Provenance] {
        &self.provenance
    }

    /// The figures of the stages in `reads_files`, as they published
    /// them: each `<name>.svg` with its `.chart.json.gz` (when it has
    /// curves), and its `.print.png` and `.pdf` when they were drawn.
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
            let chart = format!("{name}.chart.json.gz");
            let has = |f: &str| self.files.contains_key(&(stage.clone(), f.to_owned()));
            let (png, pdf) = (format!("{name}.print.png"), format!("{name}.pdf"));
            let print = match has(&png) && has(&pdf) {
                true => Some(stages::output::figure::PrintForms {
                    png: self.file(stage, &png)?,
                    pdf: self.file(stage, &pdf)?,
                }),
                false => None,
            };
            let figure = stages::report::StageFigure {
                svg: text(stage, file)?,
                chart: has(&chart).then(|| self.file(stage, &chart)).transpose()?,
                print,
            };
            figures.insert(stage, name, figure);
        }
        Ok(figures)
    }

    /// `panels` rendered one above the other as the figure `name`.
    fn figure(&self, name: &str, panels: &[LineChart]) -> Result<Figure> {
        self.check(stages::output::figure::render_panels(
            name, panels, self.forms,
        ))
    }

    /// Every `(name, panels)` of `figures` rendered in the forms the run
    /// asks for (none with `Forms::Nothing`, a sweep's point), in parallel: rendering is most of a figure-heavy stage's time,
    /// and the stage is often the last one running.
    pub fn figures_of(&self, figures: Vec<(String, Vec<LineChart>)>) -> Result<Vec<Figure>> {
        use rayon::prelude::*;
        if self.forms == stages::output::figure::Forms::Nothing {
            return Ok(Vec::new());
        }
        figures
            .into_par_iter()
            .map(|(name, panels)| self.figure(&name, &panels))
            .collect()
    }

    /// The forms of its figures the stage draws, for a figure it renders
    /// itself (a matrix): none at all with `Forms::Nothing`.
    pub fn forms(&self) -> stages::output::figure::Forms {
        self.forms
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The engine hands a stage only its declared slices: a key outside
    /// them (which `params!` cannot produce, but a hand-written `Params`
    /// could) is an error naming the stage and the key, not a stale cache.
    #[test]
    fn a_slice_the_params_do_not_declare_is_an_error_naming_it() {
        let params = serde_json::json!({ "beam.length_m": 0.3 });
        let config = ConfigSlices {
            stage: "placement",
            params: &params,
        };
        assert_eq!(config.get::<f64>("beam.length_m").unwrap(), 0.3);
        let e = config
            .get::<usize>("beam.elements")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "stage declarations: stage `placement` reads config `beam.elements`, which its \
             params do not declare"
        );
        let e = config
            .get::<String>("beam.length_m")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read config `beam.length_m`"), "{e}");
    }
}
