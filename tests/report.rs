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

/// Chromium's headless DOM after load (and ten seconds of virtual time
/// for scripts), and what it logged, with `extra` flags (a window size).
fn render_with(page: &Path, extra: &[&str]) -> (String, String) {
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
        .args(extra)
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

fn render(page: &Path) -> (String, String) {
    render_with(page, &[])
}

/// The value of `attribute` on the dumped DOM's `<body>`, entities undone.
fn body_attribute(dom: &str, attribute: &str) -> String {
    let start = format!("{attribute}=\"");
    let v = dom
        .split(&start)
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap_or_else(|| panic!("no {attribute} in the DOM"));
    v.replace("&quot;", "\"")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&")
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
    let status = body_attribute(&dom, "data-figures");
    assert!(status.starts_with("ok "), "{status}");
    let shown: usize = status[3..].parse().unwrap();
    // One picture a figure (the `<noscript>` copies are not images).
    assert_eq!(shown, html.matches("<figure id=").count());
    assert_eq!(
        html.matches("class=\"picture\"").count(),
        html.matches("class=\"chart-data\"").count(),
        "every figure with curves carries its picture deflated"
    );
    assert!(shown >= 20, "{status}");
    // Every figure with curves became a chart.
    let charts = body_attribute(&dom, "data-charts");
    assert_eq!(
        charts,
        format!("ok {}", html.matches("class=\"chart-data\"").count()),
        "{charts}"
    );
    assert!(html.matches("class=\"chart-data\"").count() >= 20);
    // The budget for the page.
    assert!(html.len() < 3_000_000, "{} bytes", html.len());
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
        "At a glance",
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
    // And a picture stored deflated whose member is not gzip.
    let at = bad.find("class=\"picture\"").unwrap();
    let member = at + bad[at..].find('>').unwrap() + 1;
    let bad = format!("{}AAAA{}", &bad[..member], &bad[member..]);
    std::fs::write(&page, bad).unwrap();
    let (dom, log) = render(&page);
    assert!(
        dom.contains("data-figures=\"broken 2 of"),
        "{}",
        &dom[..dom.len().min(300)]
    );
    assert!(
        console_lines(&log).iter().any(|l| l.contains("deliberate")),
        "{log}"
    );
}

/// Every `href="#…"` of `html` with no element of that `id`.
fn dangling_links(html: &str) -> Vec<String> {
    html.split("href=\"#")
        .skip(1)
        .filter_map(|s| s.split('"').next())
        .filter(|id| !html.contains(&format!("id=\"{id}\"")))
        .map(str::to_owned)
        .collect()
}

#[test]
fn every_link_in_the_page_has_its_target_with_lab_data_and_without() {
    // The assumed-damping study has no hammer records and no measurement:
    // sections the shipped study has are absent, and nothing may link there.
    let p = Project::new();
    p.ok(&["run", "report"]);
    let shipped = p.read("results/report/index.html");
    assert!(shipped.matches("href=\"#").count() > 60);
    assert_eq!(dangling_links(&shipped), Vec::<String>::new());
    let q = Project::new();
    q.ok(&["--config", "configs/assumed_damping.toml", "run", "report"]);
    let assumed = q.read("results/report/index.html");
    assert!(!assumed.contains("id=\"hammer-tests\""));
    assert_eq!(dangling_links(&assumed), Vec::<String>::new());
}

/// The report with `tests/browser/drive.js` appended, its blanks filled
/// with the γ = 1 design's certified peak from `summary.json`; returns
/// the page and the peak (Hz, dB).
fn driven_page(p: &Project) -> (PathBuf, f64, f64) {
    let summary: serde_json::Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    let design = summary["gains"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["gamma"] == 1.0)
        .expect("the shipped study designs γ = 1");
    let peak_hz = design["peak_rad_s"].as_f64().unwrap() / std::f64::consts::TAU;
    let peak_db = 20.0 * design["true_norm"].as_f64().unwrap().log10();
    let driver = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/drive.js"),
    )
    .unwrap()
    .replace("PEAK_HZ", &format!("{peak_hz:e}"))
    .replace("PEAK_DB", &format!("{peak_db:e}"))
    .replace("FIGURE", "'closed-loop-gamma-1'");
    let page = p.path("results/report/driven.html");
    let html = p.read("results/report/index.html");
    let html = html.replacen(
        "</body>",
        &format!("<script>\n{driver}</script>\n</body>"),
        1,
    );
    std::fs::write(&page, html).unwrap();
    (page, peak_hz, peak_db)
}

/// The number after `label: ` in the readout, and the x after ` at `.
fn read_off(readout: &str, label: &str) -> (f64, f64) {
    let part = readout
        .split(" · ")
        .find_map(|s| s.strip_prefix(&format!("{label}: ")))
        .unwrap_or_else(|| panic!("no {label} in the readout: {readout}"));
    let (y, x) = part.split_once(" at ").unwrap();
    (y.parse().unwrap(), x.parse().unwrap())
}

#[test]
fn the_report_is_driven_as_a_user_would_at_a_laptop_and_a_phone_width() {
    let p = Project::new();
    p.ok(&["run", "report"]);
    let (page, peak_hz, peak_db) = driven_page(&p);
    for (width, height) in [(1366, 768), (390, 844)] {
        let size = format!("--window-size={width},{height}");
        let (dom, log) = render_with(&page, &[&size]);
        let seen: serde_json::Value =
            serde_json::from_str(&body_attribute(&dom, "data-test")).unwrap();
        let at = format!("at {width} × {height}: {seen:#}");
        assert_eq!(seen["errors"], serde_json::json!([]), "{at}");
        assert!(console_lines(&log).is_empty(), "{:?}", console_lines(&log));
        // Every link in the contents lands on its section or figure.
        assert_eq!(seen["toc"], serde_json::json!([]), "{at}");
        assert!(seen["links"].as_u64().unwrap() >= 40, "{at}");
        // Nothing wider than the window; wide tables scroll in place.
        assert!(
            seen["scrollWidth"].as_u64() <= seen["width"].as_u64(),
            "{at}"
        );
        assert_eq!(seen["wide"], serde_json::json!([]), "{at}");
        if width < 500 {
            assert!(seen["scrolling"].as_u64().unwrap() > 0, "{at}");
        }
        // The wheel zoomed in about the peak: a narrower range around it.
        let range = |k: &str| -> Vec<f64> {
            seen[k]
                .as_str()
                .unwrap()
                .split(' ')
                .map(|v| v.parse().unwrap())
                .collect()
        };
        let (before, after) = (range("before"), range("after"));
        assert!(
            after[1] / after[0] < (before[1] / before[0]).powf(0.1),
            "{at}"
        );
        assert!(after[0] < peak_hz && peak_hz < after[1], "{at}");
        // The readout at the peak: the certified norm, to the five
        // significant figures the readout shows.
        let readout = seen["readout"].as_str().unwrap();
        let (db, hz) = read_off(readout, "closed loop (ideal differentiator)");
        assert!(
            (db - peak_db).abs() <= 6e-5 * peak_db.abs(),
            "{db} dB against {peak_db}: {readout}"
        );
        assert!(
            (hz - peak_hz).abs() <= 6e-5 * peak_hz,
            "{hz} Hz against {peak_hz}: {readout}"
        );
        // The legend hides and shows its trace; reset restores the range.
        assert_eq!(seen["pressed"], "false", "{at}");
        let traces: Vec<u64> = seen["traces"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(traces, [traces[0], traces[0] - 1, traces[0]], "{at}");
        assert_eq!(seen["reset"], seen["before"], "{at}");
        // First paint from disk, for the README: measured, not asserted.
        eprintln!(
            "first contentful paint at {width} × {height}: {} ms",
            seen["first_paint_ms"]
        );
    }
}

/// Chromium's screenshot of `page` in a window `width` wide and 16,000
/// pixels tall (most of the page, in one picture).
fn screenshot(page: &Path, width: u32) -> image::RgbImage {
    let shot = page.with_extension(format!("{width}.png"));
    let size = format!("--window-size={width},16000");
    let target = format!("--screenshot={}", shot.display());
    render_with(page, &["--hide-scrollbars", &size, &target]);
    image::open(&shot).unwrap().to_rgb8()
}

#[test]
fn screenshots_at_a_laptop_and_a_phone_width_keep_to_the_window() {
    let p = Project::new();
    p.ok(&["run", "report"]);
    let page = p.path("results/report/index.html");
    for width in [1366, 390] {
        let shot = screenshot(&page, width);
        assert_eq!(shot.width(), width);
        // The page keeps a margin of 1 rem on either side: anything drawn
        // in the outer 12 pixels overflowed the layout.
        let inked = |x: u32| {
            (0..shot.height())
                .filter(|&y| shot.get_pixel(x, y).0.iter().any(|&c| c < 250))
                .count()
        };
        let edges: Vec<(u32, usize)> = (0..12)
            .chain(width - 12..width)
            .map(|x| (x, inked(x)))
            .filter(|e| e.1 > 0)
            .collect();
        assert!(
            edges.is_empty(),
            "at {width} px, columns drawn on: {edges:?}"
        );
        // And the picture is the page: text and figures all the way down.
        let bands = (0..8).filter(|k| {
            (k * 2000..(k + 1) * 2000).any(|y| (0..width).any(|x| shot.get_pixel(x, y).0[0] < 100))
        });
        assert_eq!(bands.count(), 8, "at {width} px, a blank stretch");
    }
}

#[test]
fn every_figure_still_renders_with_scripts_off() {
    let p = Project::new();
    p.ok(&["run", "report"]);
    let report = p.path("results/report/index.html");
    let harness = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/no_scripts.html"),
    )
    .unwrap()
    .replace("REPORT", &format!("file://{}", report.display()));
    let page = p.path("results/report/no_scripts.html");
    std::fs::write(&page, harness).unwrap();
    let (dom, _) = render_with(&page, &["--allow-file-access-from-files"]);
    let seen: serde_json::Value = serde_json::from_str(&body_attribute(&dom, "data-test")).unwrap();
    let html = p.read("results/report/index.html");
    assert_eq!(seen["error"], serde_json::Value::Null, "{seen:#}");
    assert_eq!(seen["broken"], serde_json::json!([]), "{seen:#}");
    assert_eq!(
        seen["shown"].as_u64().unwrap() as usize,
        html.matches("<img ").count(),
        "{seen:#}"
    );
    // No script ran: no chart was built, and the page's own check did not run.
    assert_eq!(seen["charts"], 0, "{seen:#}");
    assert_eq!(seen["figures_check"], "unchecked", "{seen:#}");
}
