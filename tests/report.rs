//! The report and the reproduction check end to end: `pipeline verify`
//! reproduces the committed reference and names a changed number; the
//! report renders in a real browser (Debian's Chromium, which
//! `scripts/test` installs) with every figure drawn and no console error.

mod common;

use common::Project;
use std::path::{Path, PathBuf};
use std::process::Command;

fn reference() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("results/reference")
}

#[test]
fn verify_reproduces_the_reference_and_names_what_moved() {
    let p = Project::new();
    let reference = reference();
    let out = p.ok(&["verify", "--reference", reference.to_str().unwrap()]);
    assert!(out.contains("0 quantities differ"), "{out}");
    let (figures, total) = out
        .lines()
        .find_map(|l| l.strip_suffix(" figures byte-identical across two runs"))
        .and_then(|l| l.split_once(" of "))
        .unwrap_or_else(|| panic!("{out}"));
    assert_eq!(figures, total, "{out}");
    // A changed number fails with the quantity, both values and the tolerance.
    p.edit_config(
        "gammas = [10.0, 1.0, 0.1, 1.5]",
        "gammas = [11.0, 1.0, 0.1, 1.5]",
    );
    let r = p.run(&["verify", "--reference", reference.to_str().unwrap()]);
    assert_eq!(r.status, 1, "{}", r.stdout);
    assert!(
        r.stdout
            .contains("summary.gains[0].gamma: reference 10, now 11, tolerance 1e-6 relative"),
        "{}",
        r.stdout
    );
    assert!(
        r.stderr.contains("pipeline verify --update"),
        "{}",
        r.stderr
    );
}

/// Chromium's headless DOM after load, and what it logged.
fn render(page: &Path) -> (String, String) {
    let chromium = ["chromium", "/usr/bin/chromium"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("Debian's chromium is needed for this test; scripts/test installs it");
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=10000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn console_lines(log: &str) -> Vec<&str> {
    log.lines().filter(|l| l.contains(":CONSOLE")).collect()
}

#[test]
fn the_report_renders_in_a_browser_with_every_figure_and_no_console_error() {
    let p = Project::new();
    p.ok(&["run", "report"]);
    let page = p.path("results/report/index.html");
    let html = p.read("results/report/index.html");
    // Self-contained: no fetches of any kind.
    for needle in ["src=\"http", "href=\"http", "<link", "@import"] {
        assert!(!html.contains(needle), "the report refers out: {needle}");
    }
    let (dom, log) = render(&page);
    let status = dom
        .split("data-figures=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap_or_else(|| panic!("no figure check in the DOM"));
    assert!(status.starts_with("ok "), "{status}");
    let shown: usize = status[3..].parse().unwrap();
    assert_eq!(shown, html.matches("<img ").count());
    assert!(shown >= 20, "{status}");
    assert!(console_lines(&log).is_empty(), "{:?}", console_lines(&log));
    // The Markdown twin links the same figures, written beside it.
    let md = p.read("results/report/report.md");
    for link in md.split("](figures/").skip(1) {
        let file = link.split(')').next().unwrap();
        assert!(
            p.path(&format!("results/report/figures/{file}")).exists(),
            "{file}"
        );
    }
    for section in [
        "Table I",
        "Placement",
        "Hammer tests",
        "Damping fit",
        "Static H∞ gains",
        "Validation",
        "Timing",
        "Provenance",
    ] {
        assert!(html.contains(section), "{section}");
    }
}

#[test]
fn the_browser_check_catches_a_broken_figure_and_a_console_error() {
    // The same check the report carries, on a page that has both faults:
    // the test above can fail.
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("bad.html");
    let p = Project::new();
    p.ok(&["run", "report"]);
    let good = p.read("results/report/index.html");
    let bad = good
        .replacen(
            "src=\"data:image/svg+xml,<svg",
            "src=\"data:image/svg+xml,<svgbroken",
            1,
        )
        .replacen("<script>", "<script>console.error('deliberate');\n", 1);
    std::fs::write(&page, bad).unwrap();
    let (dom, log) = render(&page);
    assert!(
        dom.contains("data-figures=\"broken 1 of"),
        "{}",
        &dom[..dom.len().min(300)]
    );
    assert!(
        console_lines(&log).iter().any(|l| l.contains("deliberate")),
        "{log}"
    );
}
