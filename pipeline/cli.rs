//! The `pipeline` command line.

use crate::config::LoadedConfig;
use crate::engine::{Engine, Outcome, RunOptions, StageReport};
use crate::error::{Error, Result};
use crate::run::STAGES;
use crate::stage::Stage;
use clap::{Parser, Subcommand};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Batch pipeline for static H∞ control of a cantilevered beam.
#[derive(Debug, Parser)]
#[command(name = "pipeline", version, about)]
pub struct Cli {
    /// The config file.
    #[arg(long, global = true, default_value = "configs/default.toml")]
    pub config: PathBuf,
    /// Where results and the cache are kept.
    #[arg(long, global = true, default_value = "results")]
    pub results: PathBuf,
    /// The raw lab data (read only).
    #[arg(long, global = true, default_value = "raw_data")]
    pub raw: PathBuf,
    /// How much one lab file may decode to, MiB: inflated bytes and
    /// values across its variables, chunks and segments (a file past it
    /// is refused, naming the budget).
    #[arg(long, global = true, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1 << 20))]
    pub max_decoded_mib: u64,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run stages (`all`, or named ones and what is stale upstream of them).
    Run {
        /// Stage names, or `all`.
        #[arg(required = true)]
        stages: Vec<String>,
        /// Recompute the named stages even when they are fresh.
        #[arg(long)]
        force: bool,
        /// Also refresh every stage downstream of the named ones.
        #[arg(long)]
        downstream: bool,
        /// Fail (exit 1) when a stage warns: a fit that did not converge,
        /// a design unstable through the sensor chain, a failed check.
        #[arg(long)]
        strict: bool,
    },
    /// Show each stage as fresh or stale, and why, and the lab files
    /// under the raw data that no config entry reads.
    Status {
        #[arg(long)]
        json: bool,
        /// Hash every artifact instead of trusting unchanged file stats
        /// (length, modification time, inode, device) as a run does.
        #[arg(long)]
        verify: bool,
    },
    /// Print the JSON Schema of results/summary.json, derived from the
    /// stages' summary types.
    Schema,
    /// Show the stage graph.
    Dag {
        /// Graphviz dot instead of text.
        #[arg(long)]
        dot: bool,
    },
    /// List the stages with what they read.
    List {
        #[arg(long)]
        json: bool,
    },
    /// Remove cache files no stage refers to (never raw data).
    Clean,
    /// Print a lab file's header fields and a summary of its traces.
    Inspect {
        /// An HP SDF (.dat, .sdf), UFF (.uff, .unv), HP ASCII (.TXT with
        /// its .X), CSV or MCAP file.
        file: PathBuf,
        #[command(flatten)]
        how: ReadArgs,
    },
    /// Append the config entry that reads each lab file ([[response]],
    /// [[hammer]], or with --point one [[hammer_point]] of them all),
    /// keeping the config's comments and layout; each entry is read back
    /// by the stages' readers first.
    Add {
        /// Lab files under the raw-data directory (as paths, or relative
        /// to it).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        #[command(flatten)]
        told: AddArgs,
        /// Print the entries; change nothing.
        #[arg(long)]
        dry_run: bool,
    },
    /// Run what is stale whenever the config or a lab file changes, and
    /// serve the report on a local port, reloading after each run
    /// (Ctrl-C stops between stages).
    Watch {
        /// The report's port on 127.0.0.1 (0: a free one, printed).
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// How often the files are looked at, ms.
        #[arg(long, default_value_t = 250, value_parser = clap::value_parser!(u64).range(10..=60_000))]
        poll_ms: u64,
        /// How long the files must keep still before a change is taken, ms
        /// (a file being written is waited for).
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(0..=600_000))]
        settle_ms: u64,
    },
    /// Write the virtual lab's synthetic files into the raw-data directory.
    Synth {
        /// The truth, by default `virtual_lab/truth.toml` in the raw-data
        /// directory.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Compare the files with what would be written; change nothing.
        #[arg(long)]
        check: bool,
        /// Replace files whose contents differ (they may be real data).
        #[arg(long)]
        overwrite: bool,
        /// Print the config entries (`[[hammer]]`, `[[response]]`) that
        /// describe the files.
        #[arg(long)]
        inventory: bool,
    },
    /// Rerun everything from raw data into scratch directories and compare
    /// with the committed reference: figures byte-identical across two
    /// runs, numbers within the reference's tolerances.
    Verify {
        /// The reference directory.
        #[arg(long, default_value = "results/reference")]
        reference: PathBuf,
        /// Write the reference from this run instead of comparing.
        #[arg(long)]
        update: bool,
    },
    /// Print the paper's Tables II and III (bound against true norm, static
    /// design and verification), timed on this machine.
    Bench,
    /// Run the pipeline at every point of a sweep file (config keys on a
    /// grid or drawn at random), sharing the results' cache; then write
    /// the table and report under `results/sweeps/<name>/`.
    Sweep {
        /// The sweep file (TOML: `[grid]`, `[monte_carlo]`; docs/sweep.md).
        file: PathBuf,
        /// Run only share I of N of the points (another machine runs the
        /// others over the same results directory); no table.
        #[arg(long, conflicts_with = "gather")]
        shard: Option<crate::sweep::Shard>,
        /// Build the table and report from every shard's records.
        #[arg(long)]
        gather: bool,
        /// Points at once (default: the machine's cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Write a Slurm job array (a task per shard) and a gather job that
        /// waits for it, under `results/sweeps/<name>/slurm/`.
        #[arg(long, conflicts_with_all = ["shard", "gather"])]
        slurm: bool,
        /// With --slurm: submit both with `sbatch`.
        #[arg(long, requires = "slurm")]
        submit: bool,
        /// With --slurm: array tasks (shards).
        #[arg(long, default_value_t = 8, requires = "slurm")]
        shards: usize,
        /// With --slurm: at most this many tasks at once.
        #[arg(long, requires = "slurm")]
        throttle: Option<usize>,
        /// With --slurm: CPUs per task.
        #[arg(long, default_value_t = 2, requires = "slurm")]
        cpus: usize,
        /// With --slurm: the partition to run on.
        #[arg(long, requires = "slurm")]
        partition: Option<String>,
    },
    /// Turn a lab file into CSV, Parquet or, for a time record, MCAP (by the
    /// output's extension); or a published Parquet table into CSV.
    Convert {
        input: PathBuf,
        output: PathBuf,
        #[command(flatten)]
        how: ReadArgs,
    },
}

/// What `add` cannot read from a lab file.
#[derive(Debug, clap::Args)]
pub struct AddArgs {
    /// A response's role: open_loop or closed_loop.
    #[arg(long, value_parser = parse_snake::<stages::formats::response::Role>)]
    role: Option<stages::formats::response::Role>,
    /// The gain applied during a closed-loop response.
    #[arg(long)]
    gain: Option<f64>,
    /// The struck point the files are hits of: one [[hammer_point]].
    #[arg(long)]
    point: Option<String>,
    /// Where the hammer struck, m from the root.
    #[arg(long)]
    impact: Option<f64>,
    /// A record's response column (repeat for several; by default the one
    /// channel beside time and force).
    #[arg(long)]
    column: Vec<String>,
    /// What the response columns measure: sensor, sensor_rate,
    /// tip_displacement, tip_velocity, displacement, velocity, acceleration.
    #[arg(long, value_parser = parse_snake::<stages::formats::hammer::Measures>)]
    measures: Option<stages::formats::hammer::Measures>,
    /// The response columns' unit (by default the SI unit of what they
    /// measure).
    #[arg(long)]
    unit: Option<String>,
    /// Where a point sensor sits, m from the root.
    #[arg(long)]
    at: Option<f64>,
    /// A record's time column, when not `time_s`.
    #[arg(long)]
    time_column: Option<String>,
    /// A record's force column, when not `force_N`.
    #[arg(long)]
    force_column: Option<String>,
    /// Which trace (SDF) or dataset (UFF) of a response, from 0.
    #[arg(long)]
    trace: Option<usize>,
    /// What a real-valued response trace holds: db_magnitude, magnitude,
    /// power, phase_deg, real or imaginary.
    #[arg(long, value_parser = parse_holds)]
    holds: Option<stages::formats::response::RealTrace>,
    /// A MAT-file response's variables: FREQUENCIES,RESPONSE.
    #[arg(long, value_parser = parse_variables)]
    variables: Option<(String, String)>,
    /// What a response measures, as text ("sensor V / drive V").
    #[arg(long)]
    quantity: Option<String>,
}

impl AddArgs {
    fn told(&self) -> crate::add::Told {
        crate::add::Told {
            role: self.role,
            gain: self.gain,
            point: self.point.clone(),
            impact_m: self.impact,
            columns: self.column.clone(),
            unit: self.unit.clone(),
            measures: self.measures,
            at_m: self.at,
            trace: self.trace,
            holds: self.holds,
            quantity: self.quantity.clone(),
            variables: self.variables.clone(),
            time_column: self.time_column.clone(),
            force_column: self.force_column.clone(),
        }
    }
}

/// A config enum by its name in the config (`closed_loop`).
fn parse_snake<T: serde::de::DeserializeOwned>(s: &str) -> std::result::Result<T, String> {
    serde_json::from_value(serde_json::Value::String(s.to_owned())).map_err(|e| e.to_string())
}

fn parse_variables(s: &str) -> std::result::Result<(String, String), String> {
    match s.split_once(',') {
        Some((f, r)) if !f.trim().is_empty() && !r.trim().is_empty() => {
            Ok((f.trim().to_owned(), r.trim().to_owned()))
        }
        _ => Err("expected FREQUENCIES,RESPONSE: two variable names".into()),
    }
}

/// How `inspect` and `convert` read a lab file.
#[derive(Debug, clap::Args)]
pub struct ReadArgs {
    /// The format, when the extension does not say (or says wrong).
    #[arg(long, value_enum)]
    format: Option<crate::inspect::LabFormat>,
    /// What a real-valued trace holds, as a [[response]] entry's `holds`:
    /// db_magnitude, magnitude, power, phase_deg, real or imaginary.
    #[arg(long, value_parser = parse_holds)]
    holds: Option<stages::formats::response::RealTrace>,
    /// Which trace (SDF) or dataset (UFF), from 0.
    #[arg(long, default_value_t = 0)]
    trace: usize,
}

impl ReadArgs {
    fn read_as(&self) -> crate::inspect::ReadAs {
        crate::inspect::ReadAs {
            format: self.format,
            holds: self.holds,
            trace: self.trace,
        }
    }
}

fn parse_holds(s: &str) -> std::result::Result<stages::formats::response::RealTrace, String> {
    stages::formats::response::RealTrace::from_name(s).ok_or_else(|| {
        format!(
            "expected one of {}",
            stages::formats::response::RealTrace::NAMES.join(", ")
        )
    })
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn describe(report: &StageReport) -> String {
    let w = crate::run::name_width();
    match &report.outcome {
        Outcome::Fresh { repaired, recalled } if repaired.is_empty() && !recalled => {
            format!("{:<w$} fresh", report.stage)
        }
        Outcome::Fresh { recalled: true, .. } => format!(
            "{:<w$} fresh; cached by an earlier run with these inputs",
            report.stage
        ),
        Outcome::Fresh { repaired, .. } => format!(
            "{:<w$} fresh; restored results/{}/ from the cache ({})",
            report.stage,
            report.stage,
            crate::engine::listing(repaired)
        ),
        Outcome::Computed { seconds, reasons } => {
            let why: Vec<String> = reasons.iter().map(ToString::to_string).collect();
            format!(
                "{:<w$} computed in {:>9}  ({})",
                report.stage,
                crate::progress::format_seconds(*seconds),
                why.join("; ")
            )
        }
    }
}

/// Where a command's report goes wrong: standard output refused a write.
fn io(e: std::io::Error) -> Error {
    Error::io("standard output", "write to", e)
}

/// Runs one command, writing its report to `out`.
pub fn run(cli: &Cli, out: &mut dyn Write) -> Result<()> {
    stages::formats::budget::set_limit(cli.max_decoded_mib << 20);
    match &cli.command {
        Command::List { json } => {
            // The stages do not depend on the config, but a user listing
            // them expects to hear that the config they would run is bad.
            LoadedConfig::load(&cli.config)?;
            list(STAGES, *json, out)
        }
        Command::Verify { reference, update } => {
            if crate::verify::run(&cli.config, &cli.raw, reference, *update, out)? {
                Ok(())
            } else {
                Err(Error::Verify(reference.join("reference.json")))
            }
        }
        Command::Bench => {
            let config = LoadedConfig::load(&cli.config)?;
            crate::bench::run(&config.config.piezo, out)
        }
        Command::Dag { dot } => dag(STAGES, *dot, out),
        Command::Schema => write!(out, "{}", crate::summary::schema()).map_err(io),
        Command::Inspect { file, how } => {
            write!(out, "{}", crate::inspect::inspect(file, how.read_as())?).map_err(io)
        }
        Command::Convert { input, output, how } => {
            let done = crate::inspect::convert(input, output, how.read_as(), &cli.raw)?;
            write!(out, "{done}").map_err(io)
        }
        Command::Synth {
            truth,
            check,
            overwrite,
            inventory,
        } => {
            let truth = truth
                .clone()
                .unwrap_or_else(|| cli.raw.join(crate::synth::TRUTH));
            let how = SynthOptions {
                check: *check,
                overwrite: *overwrite,
                inventory: *inventory,
            };
            synth(cli, &truth, how, out)
        }
        Command::Run {
            stages,
            force,
            downstream,
            strict,
        } => {
            let opts = RunOptions {
                targets: stages.clone(),
                force: *force,
                downstream: *downstream,
                stop: None,
            };
            with_engine(cli, |e| run_stages(e, &opts, *strict, out))
        }
        Command::Sweep {
            file,
            shard,
            gather,
            jobs,
            slurm,
            submit,
            shards,
            throttle,
            cpus,
            partition,
        } => {
            let cluster = slurm.then(|| crate::sweep::ClusterOptions {
                shards: *shards,
                throttle: *throttle,
                cpus: *cpus,
                partition: partition.clone(),
                submit: *submit,
            });
            let opts = crate::sweep::SweepOptions {
                shard: *shard,
                gather: *gather,
                jobs: *jobs,
                cluster,
            };
            crate::sweep::command(file, &cli.config, &cli.raw, &cli.results, &opts, out)
        }
        Command::Watch {
            port,
            poll_ms,
            settle_ms,
        } => {
            let study = crate::watch::Study {
                config: &cli.config,
                raw: &cli.raw,
                results: &cli.results,
            };
            let opts = crate::watch::WatchOptions {
                port: *port,
                poll: std::time::Duration::from_millis(*poll_ms),
                settle: std::time::Duration::from_millis(*settle_ms),
            };
            crate::watch::watch(&study, &opts, out)
        }
        Command::Add {
            files,
            told,
            dry_run,
        } => add(cli, files, &told.told(), *dry_run, out),
        Command::Status { json, verify } => with_engine(cli, |e| status(e, *json, *verify, out)),
        Command::Clean => with_engine(cli, |e| clean(e, out)),
    }
}

/// Runs `command` on the engine over the CLI's config, raw data and
/// results.
fn with_engine(cli: &Cli, command: impl FnOnce(&Engine) -> Result<()>) -> Result<()> {
    let config = LoadedConfig::load(&cli.config)?;
    command(&Engine::new(STAGES, &config, &cli.raw, &cli.results)?)
}

/// What `pipeline synth` was asked to do with the virtual lab's files.
struct SynthOptions {
    check: bool,
    overwrite: bool,
    inventory: bool,
}

/// `pipeline synth`: the virtual lab's files from `truth`, written (or
/// checked, or listed); an error names the files that differ.
fn synth(cli: &Cli, truth: &std::path::Path, how: SynthOptions, out: &mut dyn Write) -> Result<()> {
    let config = LoadedConfig::load(&cli.config)?;
    let lab = crate::synth::generate(&crate::synth::load_truth(truth)?, &config)?;
    if how.inventory {
        return write!(out, "{}", crate::synth::inventory(&lab)).map_err(io);
    }
    let outcomes = crate::synth::apply(&lab, &cli.raw, how.check, how.overwrite)?;
    write!(out, "{}", crate::synth::report(&lab, &outcomes)).map_err(io)?;
    let differing: Vec<&str> = outcomes
        .iter()
        .filter(|(_, o)| *o == crate::synth::FileOutcome::Differs)
        .map(|(n, _)| n.as_str())
        .collect();
    if differing.is_empty() {
        return Ok(());
    }
    Err(Error::Input {
        path: cli.raw.clone(),
        message: format!(
            "{} of {} files differ from what the virtual lab generates: {}",
            differing.len(),
            outcomes.len(),
            differing.join(", ")
        ),
    })
}

/// Whether a terminal has shown the stage lines live, so that the summary
/// on stdout leaves them out.
fn stage_lines_shown_live() -> bool {
    crate::progress::live() && std::io::IsTerminal::is_terminal(&std::io::stdout())
}

/// A run that failed: what finished before it stopped (their lines, in
/// stage order, unless a terminal showed them live) and which stages did
/// not run, so that a user sees which results stand (a model-free
/// identification, say) and which need the failed stage; then `e`.
fn stopped(
    engine: &Engine,
    opts: &RunOptions,
    mut finished: Vec<(Option<usize>, &'static str, String)>,
    e: Error,
    out: &mut dyn Write,
) -> Error {
    finished.sort_by_key(|(order, _, _)| *order);
    let shown = stage_lines_shown_live();
    let mut lines: Vec<String> = if shown {
        Vec::new()
    } else {
        finished.iter().map(|(_, _, line)| line.clone()).collect()
    };
    let not_run: Vec<&str> = engine
        .selected(opts)
        .unwrap_or_default()
        .into_iter()
        .filter(|s| !finished.iter().any(|(_, done, _)| done == s))
        .collect();
    lines.push(format!(
        "not run: {} (see the error below)",
        not_run.join(", ")
    ));
    // The error matters more than its context: a failed write here is
    // left to the error's own report.
    let _ = lines.iter().try_for_each(|l| writeln!(out, "{l}"));
    e
}

/// `pipeline run`: the stages under the results lock, live progress and
/// warnings on stderr, the summary on `out`; with `strict`, warnings fail.
fn run_stages(engine: &Engine, opts: &RunOptions, strict: bool, out: &mut dyn Write) -> Result<()> {
    let _lock = engine.store().lock(|dir| {
        eprintln!(
            "another pipeline run is using {}; waiting for it to finish",
            dir.display()
        );
    })?;
    let started = Instant::now();
    // Live progress on a terminal's stderr as stages finish; the
    // summary on `out` afterwards, in stage order, for logs and tools.
    // Off a terminal the warnings wait too and come in stage order, so
    // that a log does not depend on which stage finished first; they are
    // printed whether or not the run then fails.
    let live = crate::progress::live();
    let held = std::sync::Mutex::new(Vec::new());
    let finished = std::sync::Mutex::new(Vec::new());
    let observe = |r: &StageReport| {
        crate::progress::announce(&describe(r));
        let order = STAGES.iter().position(|s| s.name == r.stage);
        let mut done = finished.lock().unwrap_or_else(|e| e.into_inner());
        done.push((order, r.stage, describe(r)));
        let lines = r
            .warnings()
            .iter()
            .map(|w| format!("warning: stage `{}`: {w}", r.stage));
        if live {
            lines.for_each(|line| crate::progress::warn(&line));
        } else {
            let order = STAGES.iter().position(|s| s.name == r.stage);
            let mut held = held.lock().unwrap_or_else(|e| e.into_inner());
            held.extend(lines.map(|line| (order, line)));
        }
    };
    let reports = engine.run(opts, &observe);
    let mut held = held.into_inner().unwrap_or_else(|e| e.into_inner());
    // A stable sort: one stage's warnings keep their order.
    held.sort_by_key(|(order, _)| *order);
    held.iter()
        .for_each(|(_, line)| crate::progress::warn(line));
    let finished = finished.into_inner().unwrap_or_else(|e| e.into_inner());
    let reports = match reports {
        Ok(reports) => reports,
        Err(e) => return Err(stopped(engine, opts, finished, e, out)),
    };
    // At a terminal the stage lines have just been shown live.
    let shown = stage_lines_shown_live();
    if !shown {
        for r in &reports {
            writeln!(out, "{}", describe(r)).map_err(io)?;
        }
    }
    let computed = reports
        .iter()
        .filter(|r| matches!(r.outcome, Outcome::Computed { .. }))
        .count();
    writeln!(
        out,
        "{computed} computed, {} fresh in {}",
        reports.len() - computed,
        crate::progress::format_seconds(started.elapsed().as_secs_f64())
    )
    .map_err(io)?;
    let warnings: Vec<String> = reports
        .iter()
        .flat_map(|r| {
            r.warnings()
                .iter()
                .map(move |w| format!("`{}`: {w}", r.stage))
        })
        .collect();
    if strict && !warnings.is_empty() {
        return Err(Error::Strict(warnings));
    }
    Ok(())
}

/// `pipeline status`: each stage fresh or stale with its reasons, and
/// `results/summary.json` when it disagrees with the cache.
fn status(engine: &Engine, json: bool, verify: bool, out: &mut dyn Write) -> Result<()> {
    let mut status = engine.status(verify);
    if let Some(problem) = engine.summary_problem() {
        status.push(crate::engine::StageStatus {
            stage: "summary.json",
            fresh: false,
            reasons: vec![format!(
                "results/summary.json {problem}; `pipeline run` rewrites it"
            )],
        });
    }
    // Those in a stage's own directory are that stage's stray files, listed
    // on its line already.
    let results = engine.store().results();
    let temporaries: Vec<_> = engine
        .store()
        .temporaries()
        .into_iter()
        .filter(|t| {
            let top = t
                .strip_prefix(results)
                .ok()
                .and_then(|r| r.components().next());
            let top = top.map(|c| c.as_os_str().to_string_lossy().into_owned());
            !STAGES.iter().any(|s| top.as_deref() == Some(s.name))
        })
        .collect();
    if let Some(first) = temporaries.first() {
        status.push(crate::engine::StageStatus {
            stage: "cache",
            fresh: false,
            reasons: vec![format!(
                "{} temporary file(s) of a killed or running run, such as {}; `pipeline \
                 clean` removes them",
                temporaries.len(),
                first.display()
            )],
        });
    }
    let unread = engine.unread_lab_files();
    if json {
        if !unread.is_empty() {
            status.push(crate::engine::StageStatus {
                stage: "raw_data",
                fresh: false,
                reasons: unread
                    .iter()
                    .map(|f| {
                        format!(
                            "{f}: a lab file no config entry reads; `{}` adds one",
                            add_command(engine.raw_dir(), f)
                        )
                    })
                    .collect(),
            });
        }
        return writeln!(out, "{}", to_json(&status)).map_err(io);
    }
    let w = crate::run::name_width();
    for s in status {
        if s.fresh {
            writeln!(out, "{:<w$} fresh", s.stage).map_err(io)?;
        } else {
            writeln!(out, "{:<w$} stale: {}", s.stage, s.reasons.join("; ")).map_err(io)?;
        }
    }
    unread_lab_files(engine.raw_dir(), &unread, out)
}

/// The command that adds an entry for the unread lab file `f` (relative
/// to `raw`), with the flags its kind needs.
fn add_command(raw: &Path, f: &str) -> String {
    let path = raw.join(f);
    format!(
        "pipeline add {} {}",
        path.display(),
        crate::add::needs(&path)
    )
}

/// The lab files no config entry reads, as `git status` lists untracked
/// files: each with the command that adds the entry reading it, under a
/// line that names the entries which read lab files and where they are
/// described.
fn unread_lab_files(raw: &Path, unread: &[String], out: &mut dyn Write) -> Result<()> {
    if unread.is_empty() {
        return Ok(());
    }
    let io = |e| Error::io("standard output", "write to", e);
    writeln!(
        out,
        "\nlab files no config entry reads (`pipeline inspect FILE` shows one; `pipeline \
         add` appends the entry that reads it: docs/bench.md):"
    )
    .map_err(io)?;
    for f in unread {
        writeln!(out, "  {f}\n      {}", add_command(raw, f)).map_err(io)?;
    }
    Ok(())
}

/// `pipeline add`: the entries printed, and unless `dry_run` appended to
/// the config.
fn add(
    cli: &Cli,
    files: &[PathBuf],
    told: &crate::add::Told,
    dry_run: bool,
    out: &mut dyn Write,
) -> Result<()> {
    let added = crate::add::add(&cli.config, &cli.raw, files, told)?;
    if dry_run {
        return write!(out, "{}", added.entries).map_err(io);
    }
    crate::add::replace_config(&cli.config, &added.config)?;
    writeln!(out, "added to {}:\n", cli.config.display()).map_err(io)?;
    write!(out, "{}", added.entries).map_err(io)
}

/// `pipeline clean`: the cache's unreferenced files, under the lock.
fn clean(engine: &Engine, out: &mut dyn Write) -> Result<()> {
    let _lock = engine.store().lock_all(|dir| {
        eprintln!(
            "another pipeline run or sweep is using {}; waiting",
            dir.display()
        );
    })?;
    let (files, bytes) = engine.clean(&crate::sweep::referenced(engine.store().results()))?;
    writeln!(
        out,
        "removed {files} files no stage refers to ({bytes} bytes)"
    )
    .map_err(io)
}

fn to_json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).expect("plain data serialises to JSON")
}

#[derive(serde::Serialize)]
struct Listed<'a> {
    name: &'a str,
    about: &'a str,
    upstream: &'a [&'a str],
    params: &'a [&'a str],
}

fn list(stages: &[Stage], json: bool, out: &mut dyn Write) -> Result<()> {
    let io = |e| Error::io("standard output", "write to", e);
    let order = crate::engine::topological_order(stages)?;
    let listed: Vec<Listed> = order
        .iter()
        .map(|&i| Listed {
            name: stages[i].name,
            about: stages[i].about,
            upstream: stages[i].upstream,
            params: stages[i].params,
        })
        .collect();
    if json {
        writeln!(out, "{}", to_json(&listed)).map_err(io)?;
    } else {
        let w = crate::run::name_width();
        for l in listed {
            writeln!(out, "{:<w$} {}", l.name, l.about).map_err(io)?;
            let params: Vec<String> = l.params.iter().map(|p| format!("[{p}]")).collect();
            writeln!(
                out,
                "{:<w$} upstream: {}; params: {}",
                "",
                if l.upstream.is_empty() {
                    "-".into()
                } else {
                    l.upstream.join(", ")
                },
                if params.is_empty() {
                    "-".into()
                } else {
                    params.join(" ")
                },
            )
            .map_err(io)?;
        }
    }
    Ok(())
}

fn dag(stages: &[Stage], dot: bool, out: &mut dyn Write) -> Result<()> {
    let io = |e| Error::io("standard output", "write to", e);
    let order = crate::engine::topological_order(stages)?;
    if dot {
        writeln!(out, "digraph pipeline {{\n  rankdir=LR;").map_err(io)?;
        for &i in &order {
            writeln!(out, "  \"{}\";", stages[i].name).map_err(io)?;
            for u in stages[i].upstream {
                writeln!(out, "  \"{u}\" -> \"{}\";", stages[i].name).map_err(io)?;
            }
        }
        writeln!(out, "}}").map_err(io)?;
    } else {
        for &i in &order {
            let s = &stages[i];
            if s.upstream.is_empty() {
                writeln!(out, "{}", s.name).map_err(io)?;
            } else {
                writeln!(out, "{} <- {}", s.name, s.upstream.join(", ")).map_err(io)?;
            }
        }
    }
    Ok(())
}
