//! A sweep on a Slurm cluster: a job array with one task per shard, run so
//! many at a time, and a gather job that waits for all of them.
//!
//! The scripts call this same `pipeline` binary with absolute paths, so
//! the nodes must see the binary, the config, the raw data and the
//! results directory at the same paths (a cluster's shared file system).
//! The gather runs after every shard has ended, failed or not
//! (`afterany`): it then says which points are missing, rather than never
//! running.

use super::Sweep;
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// How `--slurm` shares the sweep out.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterOptions {
    /// Array tasks (shards).
    pub shards: usize,
    /// At most this many tasks at once (`--array=…%K`).
    pub throttle: Option<usize>,
    /// CPUs per task; each task runs this many points at once.
    pub cpus: usize,
    /// Slurm's partition, if not the default.
    pub partition: Option<String>,
    /// Submit with `sbatch` after writing the scripts.
    pub submit: bool,
}

/// The paths the scripts hand to `pipeline`, as given on its command line.
pub struct Paths<'a> {
    pub sweep_file: &'a Path,
    pub base: &'a Path,
    pub raw: &'a Path,
    pub results: &'a Path,
}

/// `s` quoted for a POSIX shell: one word, whatever it holds (a newline
/// included), since nothing but `'` ends a single-quoted string.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// `s` as one value of an `#SBATCH` line. sbatch reads those lines itself,
/// not through a shell (Slurm's `src/sbatch/opt.c`, `_get_argument`): a
/// value ends at the first space outside quotes, even an escaped one; a
/// backslash escapes the next character, inside quotes too; an unquoted
/// `#` starts a comment; the line's end ends it all. So the value is put in
/// double quotes with `\` and `"` escaped, `%` (a file-name pattern in
/// `--output`) is doubled where asked, and a control character, which no
/// quoting carries over a line end, is refused.
fn sbatch_value(what: &str, s: &str, pattern: bool) -> Result<String> {
    if let Some(c) = s.chars().find(|c| c.is_control()) {
        return Err(Error::Input {
            path: PathBuf::from(what),
            message: format!(
                "found {c:?} in {s:?}, which an #SBATCH line cannot hold; expected a value \
                 without control characters (newlines, tabs)"
            ),
        });
    }
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' | '\\' => {
                out.push('\\');
                out.push(c);
            }
            '%' if pattern => out.push_str("%%"),
            _ => out.push(c),
        }
    }
    out.push('"');
    Ok(out)
}

/// `s` for a comment line of a script: control characters written as
/// escapes, so the comment stays one line.
fn comment(s: &str) -> String {
    s.chars()
        .flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect()
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).map_err(|e| Error::io(p, "resolve", e))
}

/// `p` made absolute and quoted for the shell.
fn shell_path(p: &Path) -> Result<String> {
    Ok(quote(&absolute(p)?.to_string_lossy()))
}

/// The `pipeline … sweep <file>` command line every script runs.
fn command(paths: &Paths) -> Result<String> {
    let exe = std::env::current_exe().map_err(|e| Error::io("the pipeline binary", "locate", e))?;
    Ok(format!(
        "{} --max-decoded-mib {} --config {} --raw {} --results {} sweep {}",
        shell_path(&exe)?,
        stages::formats::budget::limit() >> 20,
        shell_path(paths.base)?,
        shell_path(paths.raw)?,
        shell_path(paths.results)?,
        shell_path(paths.sweep_file)?
    ))
}

/// The job array's and the gather job's scripts. Every `#SBATCH` line comes
/// before the first command, as sbatch stops reading them there.
fn scripts(sweep: &Sweep, paths: &Paths, o: &ClusterOptions) -> Result<(String, String)> {
    let name = sbatch_value("the sweep's name", &sweep.plan.name, false)?;
    let logs = absolute(&sweep.dir.join("slurm"))?;
    let logs = sbatch_value("--results", &logs.to_string_lossy(), true)?;
    let partition = match &o.partition {
        Some(p) => format!(
            "#SBATCH --partition={}\n",
            sbatch_value("--partition", p, false)?
        ),
        None => String::new(),
    };
    let throttle = o.throttle.map(|k| format!("%{k}")).unwrap_or_default();
    let run = command(paths)?;
    let header = |job: &str, log: &str, extra: &str| {
        format!(
            "#!/bin/bash\n\
             # Written by `pipeline sweep --slurm` for {file}: {points} points in {shards} \
             shards.\n\
             #SBATCH --job-name={job}\n\
             #SBATCH --cpus-per-task={cpus}\n\
             {partition}{extra}#SBATCH --output={logs}/{log}\n\
             set -euo pipefail\n",
            file = comment(&sweep.plan.file.display().to_string()),
            points = sweep.plan.len(),
            shards = o.shards,
            cpus = o.cpus,
        )
    };
    let shards = header(
        &format!("sweep-{name}"),
        "shard-%a.log",
        &format!("#SBATCH --array=0-{}{throttle}\n", o.shards - 1),
    ) + &format!(
        "exec {run} --jobs {} --shard \"$SLURM_ARRAY_TASK_ID/{}\"\n",
        o.cpus, o.shards
    );
    let gather = header(&format!("sweep-{name}-gather"), "gather.log", "")
        + &format!("exec {run} --gather\n");
    Ok((shards, gather))
}

/// Runs `sbatch` with `args`; returns the job id it printed.
fn sbatch(args: &[&str]) -> Result<String> {
    let out = std::process::Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .map_err(|e| Error::io("sbatch", "run", e))?;
    if !out.status.success() {
        return Err(Error::Input {
            path: PathBuf::from("sbatch"),
            message: format!(
                "exited with {}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        });
    }
    let id = String::from_utf8_lossy(&out.stdout);
    // `--parsable` prints `id` or `id;cluster`.
    Ok(id.trim().split(';').next().unwrap_or_default().to_owned())
}

/// `pipeline sweep --slurm`: writes the scripts under the sweep's
/// `slurm/` directory and, with `submit`, submits them.
pub fn slurm(sweep: &Sweep, paths: &Paths, o: &ClusterOptions, out: &mut dyn Write) -> Result<()> {
    let io = |e| Error::io("standard output", "write to", e);
    if o.shards == 0 || o.shards > sweep.plan.len() || o.cpus == 0 || o.throttle == Some(0) {
        return Err(Error::Input {
            path: sweep.plan.file.clone(),
            message: format!(
                "expected 1 ≤ --shards ≤ {} (the points), --cpus ≥ 1 and --throttle ≥ 1, found \
                 {} shards, {} cpus, throttle {:?}",
                sweep.plan.len(),
                o.shards,
                o.cpus,
                o.throttle
            ),
        });
    }
    let (shards, gather) = scripts(sweep, paths, o)?;
    let dir = sweep.dir.join("slurm");
    let (shards_path, gather_path) = (dir.join("shards.sh"), dir.join("gather.sh"));
    sweep.store.write(&shards_path, shards.as_bytes())?;
    sweep.store.write(&gather_path, gather.as_bytes())?;
    writeln!(
        out,
        "wrote {} and {}",
        shards_path.display(),
        gather_path.display()
    )
    .map_err(io)?;
    if !o.submit {
        return writeln!(
            out,
            "submit both (the gather after every shard) with:\n  \
             sbatch --dependency=afterany:\"$(sbatch --parsable {})\" {}",
            quote(&shards_path.to_string_lossy()),
            quote(&gather_path.to_string_lossy())
        )
        .map_err(io);
    }
    let array = sbatch(&[&shards_path.to_string_lossy()])?;
    let dependency = format!("--dependency=afterany:{array}");
    let gatherer = sbatch(&[&dependency, &gather_path.to_string_lossy()])?;
    writeln!(
        out,
        "submitted: shards as job {array}, gather as job {gatherer}"
    )
    .map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_quoted_for_the_shell() {
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), r"'it'\''s'");
    }
}
