//! `pipeline sweep` as a user drives it: a grid and draws over a config,
//! reruns that compute nothing, shards as separate processes on one cache,
//! and a real (single-node) Slurm running the shards as a job array.

mod common;

use common::Project;
use std::path::Path;
use std::process::Command;

/// A sweep over the design-before-measurement config (no lab files, so
/// each point is quick), running the stages up to the gains.
const GRID: &str = r#"
base = "../assumed_damping.toml"
stages = ["gains"]

[grid]
"beam.thickness_m" = [0.0015, 0.0016]
"gains.reductions" = [[0.2], [0.5]]
"#;

fn project_with(sweep: &str) -> Project {
    let p = Project::new();
    p.write("configs/sweeps/grid.toml", sweep);
    p
}

fn table(p: &Project, results: &str) -> (Vec<u8>, Vec<u8>) {
    (
        p.read_bytes(&format!("{results}/sweeps/grid/table.csv")),
        p.read_bytes(&format!("{results}/sweeps/grid/table.parquet")),
    )
}

fn keys_in_cache(p: &Project, results: &str) -> usize {
    let keys = p.path(&format!("{results}/.cache/keys"));
    std::fs::read_dir(keys)
        .unwrap()
        .flatten()
        .map(|d| std::fs::read_dir(d.path()).unwrap().count())
        .sum()
}

#[test]
fn a_sweep_shares_stages_between_points_and_a_rerun_computes_nothing() {
    let p = project_with(GRID);
    let out = p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    assert!(
        out.contains("points 0–3 of 4: 4 computed, 0 cached, 0 failed"),
        "{out}"
    );
    // The empty response and frf stages once; fem, modal, bonded, damping
    // and model once per beam; gains once per point.
    assert_eq!(keys_in_cache(&p, "results"), 2 + 2 * 5 + 4);
    let first = table(&p, "results");
    let csv = String::from_utf8(first.0.clone()).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(
        header[..5],
        [
            "point",
            "beam.thickness_m",
            "gains.reductions",
            "state",
            "error"
        ]
    );
    assert_eq!(csv.lines().count(), 5, "{csv}");
    let rerun = p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    assert!(rerun.contains("0 computed, 4 cached, 0 failed"), "{rerun}");
    assert_eq!(table(&p, "results"), first);
    // A point added computes only itself: the thinner beam is cached.
    p.write(
        "configs/sweeps/grid.toml",
        &GRID.replace("[[0.2], [0.5]]", "[[0.2], [0.5], [0.8]]"),
    );
    let more = p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    assert!(more.contains("2 computed, 4 cached"), "{more}");
    assert_eq!(keys_in_cache(&p, "results"), 2 + 2 * 5 + 6);
    assert!(
        p.read("results/sweeps/grid/index.html")
            .contains("6 points, 6 done")
    );
    // Its figures in the forms a stage publishes: the screen's, as the
    // base config asks no print forms.
    let figures: Vec<String> = std::fs::read_dir(p.path("results/sweeps/grid/figures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    for extension in [".svg", ".png"] {
        assert!(
            figures.iter().any(|f| f.ends_with(extension)),
            "{figures:?}"
        );
    }
    assert!(!figures.iter().any(|f| f.ends_with(".pdf")), "{figures:?}");
}

/// Issue 40: the first sweep after a run takes the stages its keys do not
/// change from that run (drawn there; the same values and summaries)
/// instead of computing them again without figures: only the point's own
/// `gains` is new to the cache.
#[test]
fn a_sweep_after_a_run_computes_only_what_its_keys_change() {
    let p = project_with(
        r#"
base = "../assumed_damping.toml"
stages = ["gains"]

[grid]
"gains.reductions" = [[0.3]]
"#,
    );
    p.ok(&["--config", "configs/assumed_damping.toml", "run", "gains"]);
    let before = keys_in_cache(&p, "results");
    let out = p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    assert!(out.contains("1 computed, 0 cached, 0 failed"), "{out}");
    assert_eq!(keys_in_cache(&p, "results"), before + 1, "{out}");
}

#[test]
fn shards_run_at_once_on_one_cache_and_gather_the_local_runs_table() {
    let p = project_with(GRID);
    p.ok(&["--results", "local", "sweep", "configs/sweeps/grid.toml"]);
    let shard = |i: &str| {
        p.command(&["sweep", "configs/sweeps/grid.toml", "--shard", i])
            .spawn()
            .unwrap()
    };
    let (mut a, mut b) = (shard("0/2"), shard("1/2"));
    assert!(a.wait().unwrap().success() && b.wait().unwrap().success());
    let gathered = p.ok(&["sweep", "configs/sweeps/grid.toml", "--gather"]);
    assert!(
        gathered.contains("table of 4 points (0 failed)"),
        "{gathered}"
    );
    assert_eq!(table(&p, "results"), table(&p, "local"));
}

#[test]
fn a_gather_before_every_shard_has_run_names_the_missing_points() {
    let p = project_with(GRID);
    p.ok(&["sweep", "configs/sweeps/grid.toml", "--shard", "1/2"]);
    let r = p.run(&["sweep", "configs/sweeps/grid.toml", "--gather"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!(r.transcript()));
}

#[test]
fn an_invalid_point_stops_the_sweep_before_anything_runs() {
    let p = project_with(&GRID.replace("0.0016]", "-0.0016]"));
    let r = p.run(&["sweep", "configs/sweeps/grid.toml"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!(r.transcript()));
    assert!(!p.path("results/.cache/keys").exists() || keys_in_cache(&p, "results") == 0);
}

#[test]
fn a_failed_point_is_listed_with_its_error_and_the_others_finish() {
    // More modes than a 20-element beam has: refused by `modal` at run time.
    let sweep = GRID.replace(
        "\"beam.thickness_m\" = [0.0015, 0.0016]",
        "\"modal.modes\" = [100, 5]",
    );
    let p = project_with(&sweep);
    // One point at a time: the progress lines come in the points' order.
    let r = p.run(&["sweep", "configs/sweeps/grid.toml", "--jobs", "1"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!(r.transcript()));
    let csv = p.read("results/sweeps/grid/table.csv");
    let states: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap())
        .collect();
    assert_eq!(states, ["failed", "done", "failed", "done"], "{csv}");
    let page = p.read("results/sweeps/grid/index.html");
    assert!(page.contains("Failed points") && page.contains("degrees of freedom"));
}

#[test]
fn a_sweep_file_with_another_ones_name_does_not_overwrite_its_results() {
    let p = project_with(GRID);
    p.write("configs/other/grid.toml", GRID);
    p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    let before = table(&p, "results");
    let r = p.run(&["sweep", "configs/other/grid.toml"]);
    assert_eq!(r.status, 1, "{}{}", r.stdout, r.stderr);
    assert!(
        r.stderr.contains("holds the sweep of")
            && r.stderr.contains("configs/sweeps/grid.toml")
            && r.stderr.contains("rename"),
        "{}",
        r.stderr
    );
    assert_eq!(table(&p, "results"), before);
}

#[test]
fn clean_keeps_what_a_sweep_refers_to() {
    let p = project_with(GRID);
    p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    let before = keys_in_cache(&p, "results");
    p.ok(&["clean"]);
    assert_eq!(keys_in_cache(&p, "results"), before);
    let rerun = p.ok(&["sweep", "configs/sweeps/grid.toml"]);
    assert!(rerun.contains("0 computed, 4 cached"), "{rerun}");
    std::fs::remove_dir_all(p.path("results/sweeps")).unwrap();
    p.ok(&["clean"]);
    assert_eq!(keys_in_cache(&p, "results"), 0);
}

/// A private single-node Slurm (munge, slurmctld, slurmd) in a scratch
/// directory, on ports of its own; stopped when dropped.
struct Slurm {
    dir: tempfile::TempDir,
    daemons: Vec<std::process::Child>,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

impl Slurm {
    fn start() -> Slurm {
        for tool in ["munged", "slurmctld", "slurmd", "sbatch"] {
            let found = Command::new("sh")
                .args(["-c", &format!("command -v {tool}")])
                .output()
                .is_ok_and(|o| o.status.success());
            assert!(
                found,
                "{tool} is needed for this test; scripts/test installs Debian's slurm-wlm and munge"
            );
        }
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for sub in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(d.join(sub)).unwrap();
        }
        use std::os::unix::fs::PermissionsExt;
        let key = d.join("munge/munge.key");
        let bytes: Vec<u8> = (0..128u32).map(|i| (i * 37 + 11) as u8).collect();
        std::fs::write(&key, bytes).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::fs::set_permissions(d.join("munge"), std::fs::Permissions::from_mode(0o700)).unwrap();
        let socket = d.join("munge/munge.sock");
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
        let host = host.trim();
        let conf = format!(
            "ClusterName=pipeline\nSlurmctldHost={host}\nSlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nAuthInfo=socket={socket}\nCredType=cred/munge\n\
             SlurmctldPort={ctld}\nSlurmdPort={slurmd}\nStateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool\nSlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\nSlurmctldLogFile={d}/log/slurmctld.log\n\
             SlurmdLogFile={d}/log/slurmd.log\nProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
             ReturnToService=2\nMpiDefault=none\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             NodeName={host} CPUs=2 RealMemory=2000 State=UNKNOWN\n\
             PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
            ctld = free_port(),
            slurmd = free_port(),
            d = d.display(),
        );
        std::fs::write(d.join("slurm.conf"), conf).unwrap();
        let munged = Command::new("munged")
            .args(["--foreground", "--force"])
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--pid-file={}/munge/munged.pid", d.display()))
            .arg(format!("--log-file={}/log/munged.log", d.display()))
            .arg(format!("--seed-file={}/munge/seed", d.display()))
            .spawn()
            .unwrap();
        let mut slurm = Slurm {
            dir,
            daemons: vec![munged],
        };
        slurm.wait_for(|| slurm_socket_ready(&socket), "munged's socket");
        for daemon in ["slurmctld", "slurmd"] {
            let child = slurm.command(daemon).arg("-D").spawn().unwrap();
            slurm.daemons.push(child);
        }
        slurm.wait_for(
            || {
                let o = slurm.command("sinfo").args(["-h", "-o", "%T"]).output();
                o.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
            },
            "the node to be idle",
        );
        slurm
    }

    fn conf(&self) -> std::path::PathBuf {
        self.dir.path().join("slurm.conf")
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf());
        c
    }

    /// Polls `ready` (a daemon coming up has no other signal) for up to a
    /// minute.
    fn wait_for(&self, ready: impl Fn() -> bool, what: &str) {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while !ready() {
            let log = |f: &str| std::fs::read_to_string(self.dir.path().join("log").join(f));
            assert!(
                std::time::Instant::now() < deadline,
                "timed out waiting for {what}; slurmctld: {:?}; slurmd: {:?}",
                log("slurmctld.log"),
                log("slurmd.log")
            );
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
}

fn slurm_socket_ready(socket: &Path) -> bool {
    std::os::unix::net::UnixStream::connect(socket).is_ok()
}

impl Drop for Slurm {
    fn drop(&mut self) {
        for d in self.daemons.iter_mut().rev() {
            let _ = d.kill();
            let _ = d.wait();
        }
    }
}

#[test]
fn a_slurm_job_array_gathers_the_same_table_as_a_local_run() {
    let p = project_with(GRID);
    p.ok(&["--results", "local", "sweep", "configs/sweeps/grid.toml"]);
    let slurm = Slurm::start();
    // A results path sbatch must read back from the scripts' escaped
    // `#SBATCH --output` (a space, a quote and a `%`).
    let results = "slurm results, it's 100%";
    let submit = p
        .command(&[
            "--results",
            results,
            "sweep",
            "configs/sweeps/grid.toml",
            "--slurm",
            "--submit",
            "--shards",
            "2",
            "--throttle",
            "1",
            "--cpus",
            "1",
        ])
        .env("SLURM_CONF", slurm.conf())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&submit.stdout).into_owned();
    assert!(
        submit.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&submit.stderr)
    );
    let gather = stdout
        .split("gather as job ")
        .nth(1)
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|| panic!("{stdout}"));
    // Returns once the gather job has ended (sbatch --wait on a job that
    // depends on it).
    let waited = slurm
        .command("timeout")
        .args(["600", "sbatch", "--wait", "--quiet"])
        .arg(format!("--dependency=afterany:{gather}"))
        .args(["--wrap", "true", "--output=/dev/null"])
        .status()
        .unwrap();
    assert!(waited.success());
    let log = p.read(&format!("{results}/sweeps/grid/slurm/gather.log"));
    assert!(log.contains("table of 4 points (0 failed)"), "{log}");
    assert!(
        p.path(&format!("{results}/sweeps/grid/slurm/shard-1.log"))
            .exists()
    );
    assert_eq!(table(&p, results), table(&p, "local"));
}
