//! Issue 41: `pipeline watch` follows the bench. A measurement dropped in
//! and added is re-run, and the page open in Chromium shows its numbers
//! without being reloaded by hand; a change arriving mid-run stops the run
//! between stages and restarts it, leaving no partial result; Ctrl-C ends
//! the command cleanly.

mod common;
use common::Project;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

/// How long a step may take before the test gives up: the change is
/// taken within the poll and settling times (50 + 200 ms here), and a
/// debug build's runs take seconds.
const STEP: Duration = Duration::from_secs(180);

/// How soon a change must be taken: the stated time of issue 41.
const NOTICED: Duration = Duration::from_secs(10);

/// `pipeline watch` in `p`, its standard output as lines on a channel.
struct Watching {
    child: Child,
    lines: Receiver<String>,
    seen: Vec<String>,
}

impl Watching {
    fn start(p: &Project) -> Watching {
        let mut child = p
            .command(&[
                "watch",
                "--port",
                "0",
                "--poll-ms",
                "50",
                "--settle-ms",
                "200",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let (send, lines) = channel();
        let out = BufReader::new(child.stdout.take().unwrap());
        std::thread::spawn(move || {
            for line in out.lines().map_while(Result::ok) {
                if send.send(line).is_err() {
                    break;
                }
            }
        });
        Watching {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// The next line that starts with `prefix` (every line read is kept).
    fn until(&mut self, prefix: &str) -> String {
        self.within(prefix, STEP)
    }

    /// [`Self::until`], given up after `time`.
    fn within(&mut self, prefix: &str, time: Duration) -> String {
        let deadline = Instant::now() + time;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(e) => panic!(
                    "no line {prefix:?} ({e}); so far:\n{}",
                    self.seen.join("\n")
                ),
            }
        }
    }

    /// Ctrl-C, and the exit status with the last line.
    fn interrupt(mut self) -> (i32, String) {
        let pid = self.child.id().to_string();
        assert!(
            Command::new("kill")
                .args(["-INT", &pid])
                .status()
                .unwrap()
                .success()
        );
        let last = self.until("stopped");
        let status = self.child.wait().unwrap();
        (status.code().unwrap_or(-1), last)
    }
}

/// The served page's URL from watch's first line.
fn url_of(line: &str) -> String {
    let start = line.find("http://").expect("a URL");
    line[start..].split_whitespace().next().unwrap().to_owned()
}

#[test]
fn a_measurement_added_under_watch_reaches_the_open_page() {
    let p = Project::new();
    let mut watch = Watching::start(&p);
    let url = url_of(&watch.until("serving the report on"));
    watch.until("the report is up to date");
    // The page opens, then the bench moves on.
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/watch.py");
    let mut browser = Command::new(common::field_python())
        .arg(&script)
        .args([url.as_str(), "analyzer/closed_2.dat", "180"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut driver = BufReader::new(browser.stdout.take().unwrap()).lines();
    assert_eq!(driver.next().unwrap().unwrap(), "loaded");
    std::fs::copy(
        p.path("raw_data/analyzer/closed_loop_swept.dat"),
        p.path("raw_data/analyzer/closed_2.dat"),
    )
    .unwrap();
    p.ok(&[
        "add",
        "raw_data/analyzer/closed_2.dat",
        "--role",
        "closed_loop",
        "--gain",
        "0.04",
    ]);
    // Taken within the poll and the settling time (250 ms here) and the
    // walk of the raw data; ten seconds leave a loaded machine its due.
    let changed = watch.within("changed:", NOTICED);
    assert!(
        changed.contains("closed_2.dat (new)") && changed.contains("default.toml"),
        "{changed}"
    );
    let ran = watch.until("ran in");
    assert!(ran.contains("validate") && ran.contains("report"), "{ran}");
    watch.until("the report is up to date");
    let seen: serde_json::Value = serde_json::from_str(&driver.next().unwrap().unwrap()).unwrap();
    assert!(browser.wait().unwrap().success());
    assert_eq!(
        seen["shown"], true,
        "the page never showed the new file: {seen}"
    );
    assert_eq!(seen["navigation"], "reload", "{seen}");
    // Its numbers, as the report prints them: the reduction measured.
    let summary: serde_json::Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    let entry = summary["validate"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["file"] == "analyzer/closed_2.dat")
        .expect("validated");
    let measured = entry["hinf_reduction_measured"].as_f64().unwrap();
    let shown = format!("{:.1} %", 100.0 * measured);
    assert!(
        seen["text"].as_str().unwrap().contains(&shown),
        "no {shown} on the page"
    );
    let (status, last) = watch.interrupt();
    assert_eq!(status, 0, "{last}");
}

#[test]
fn a_change_mid_run_restarts_it_and_leaves_no_partial_result() {
    let p = Project::new();
    let mut watch = Watching::start(&p);
    watch.until("the report is up to date");
    // A long Monte Carlo, then, while it runs, the one wanted.
    p.edit_config("samples = 200", "samples = 4000");
    watch.until("changed:");
    watch.until("running what is stale");
    // Written whole (beside, then renamed), so that the run stopped is the
    // long one, not a read of a half-written config (which restarts too).
    let text = p
        .read("configs/default.toml")
        .replacen("samples = 4000", "samples = 300", 1);
    p.write("configs/next.toml", &text);
    std::fs::rename(p.path("configs/next.toml"), p.path("configs/default.toml")).unwrap();
    watch.until("a change arrived mid-run");
    let changed = watch.until("changed:");
    assert!(changed.contains("default.toml"), "{changed}");
    let ran = watch.until("ran in");
    assert!(ran.contains("uncertainty"), "{ran}");
    watch.until("the report is up to date");
    let (status, last) = watch.interrupt();
    assert_eq!(status, 0, "{last}");
    let summary: serde_json::Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    assert_eq!(summary["uncertainty"]["samples"], 300);
    let state = p.ok(&["status"]);
    assert!(
        state.lines().all(|l| l.contains(" fresh")),
        "a stage or the cache is not whole after the stopped run:\n{state}"
    );
}
