//! The one error type of the engine layer.
//!
//! Every message names what the user can act on: the file, the config key,
//! the stage, and what was expected instead.

use std::fmt;
use std::path::PathBuf;

#[derive(Debug)]
pub enum Error {
    /// The config file is missing, malformed or has keys no stage knows.
    Config { file: PathBuf, message: String },
    /// A stage name on the command line that no stage has.
    UnknownStage {
        name: String,
        known: Vec<&'static str>,
    },
    /// A stage's computation refused its inputs or failed.
    Stage {
        stage: &'static str,
        source: stages::Error,
    },
    /// A raw input file a stage needs is missing or unreadable.
    Raw {
        stage: &'static str,
        key: String,
        path: PathBuf,
        message: String,
    },
    /// Reading or writing a file of the results directory failed.
    Io {
        path: PathBuf,
        action: &'static str,
        source: std::io::Error,
    },
    /// `pipeline verify` found differences (printed above the error).
    Verify(PathBuf),
    /// Stage declarations that cannot be ordered (a cycle, an unknown upstream).
    Declaration(String),
    /// A stage's result could not be encoded or decoded.
    Artifact {
        stage: &'static str,
        message: String,
    },
    /// Another run holds the results directory, or its lock cannot be taken.
    Locked { path: PathBuf, message: String },
    /// A cache file needed now is missing or damaged.
    Cache { path: PathBuf, message: String },
    /// A file named on the command line that cannot be used so.
    Input { path: PathBuf, message: String },
    /// A command that reads a lab file (`inspect`, `convert`) refused it.
    Command {
        command: &'static str,
        source: stages::Error,
    },
    /// `run --strict` and the stages warned (each `` `stage`: warning ``).
    Strict(Vec<String>),
    /// A run stopped before every stage ran (`pipeline watch`: a new change
    /// or Ctrl-C): `finished` stages kept their results, `left` did not run.
    Stopped { finished: usize, left: usize },
}

impl Error {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        Error::Io {
            path: path.into(),
            action,
            source,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Config { file, message } => write!(f, "config {}: {message}", file.display()),
            Error::UnknownStage { name, known } => write!(
                f,
                "unknown stage `{name}`: expected `all` or one of {}",
                known.join(", ")
            ),
            Error::Stage { stage, source } => write!(f, "stage `{stage}`: {source}"),
            Error::Command { command, source } => write!(f, "`pipeline {command}`: {source}"),
            Error::Raw {
                stage,
                key,
                path,
                message,
            } => write!(
                f,
                "stage `{stage}`: raw file {} (from `{key}`): {message}",
                path.display()
            ),
            Error::Io {
                path,
                action,
                source,
            } => write!(f, "cannot {action} {}: {source}", path.display()),
            Error::Declaration(message) => write!(f, "stage declarations: {message}"),
            Error::Stopped { finished, left } => write!(
                f,
                "the run was stopped: {finished} stage(s) finished and kept, {left} not run"
            ),
            Error::Strict(warnings) => write!(
                f,
                "--strict: {} warning{} (above): {}",
                warnings.len(),
                if warnings.len() == 1 { "" } else { "s" },
                warnings.join("; ")
            ),
            Error::Verify(reference) => write!(
                f,
                "the run does not reproduce {} (differences above); if the change is intended, review it and run `pipeline verify --update`",
                reference.display()
            ),
            Error::Artifact { stage, message } => write!(f, "stage `{stage}`: {message}"),
            Error::Locked { path, message }
            | Error::Cache { path, message }
            | Error::Input { path, message } => {
                write!(f, "{}: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Stage { source, .. } | Error::Command { source, .. } => Some(source),
            Error::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
