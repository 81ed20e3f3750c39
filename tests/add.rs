//! Issue 41: `pipeline add` places a new lab file, appends the entry that
//! reads it with the config's comments and layout kept, and `run` then
//! reads it; a file it cannot place is refused with the reason.

mod common;
use common::Project;

/// The config `after` is `before` with `blocks` inserted whole, each
/// after a blank line: every line `add` did not write is the same bytes.
fn only_inserted(before: &str, after: &str, blocks: &[String]) -> bool {
    let mut rest = after.to_owned();
    for b in blocks {
        let inserted = format!("\n{b}");
        let Some(at) = rest.find(&inserted) else {
            return false;
        };
        rest.replace_range(at..at + inserted.len(), "");
    }
    rest == before
}

/// The entry `add` printed after its first line (`added to …:`).
fn entry_of(stdout: &str) -> String {
    let (first, entry) = stdout.split_once("\n\n").expect("a line, then the entry");
    assert!(
        first.starts_with("added to configs/default.toml"),
        "{stdout}"
    );
    entry.to_owned()
}

#[test]
fn added_entries_are_read_by_the_next_run_and_the_config_keeps_its_lines() {
    let p = Project::new();
    p.copy(
        "raw_data/analyzer/closed_loop_swept.dat",
        "raw_data/analyzer/closed_2.dat",
    );
    p.copy(
        "raw_data/analyzer/open_loop_fft.uff",
        "raw_data/analyzer/open_2.uff",
    );
    p.copy("raw_data/roving/p3.tdms", "raw_data/roving/p5.tdms");
    p.copy(
        "raw_data/hammer/tip_impact.csv",
        "raw_data/hammer/tip_2.csv",
    );
    let status = p.ok(&["status"]);
    for f in ["closed_2.dat", "open_2.uff", "p5.tdms", "tip_2.csv"] {
        assert!(status.contains(f), "{f} not listed:\n{status}");
    }
    assert!(
        status.contains("pipeline add raw_data/analyzer/closed_2.dat --role open_loop"),
        "{status}"
    );
    let before = p.read("configs/default.toml");
    let closed = [
        "add",
        "raw_data/analyzer/closed_2.dat",
        "--role",
        "closed_loop",
        "--gain",
        "0.05",
    ];
    let dry = p.ok(&[&closed[..], &["--dry-run"]].concat());
    assert_eq!(p.read("configs/default.toml"), before, "--dry-run wrote");
    assert_eq!(
        dry,
        "[[response]]\nfile = \"analyzer/closed_2.dat\"\nrole = \"closed_loop\"\ngain = 0.05\n"
    );
    let added = [
        &closed[..],
        &[
            "add",
            "analyzer/open_2.uff",
            "--role",
            "open_loop",
            "--quantity",
            "sensor V / drive V",
        ],
        &[
            "add",
            "raw_data/roving/p5.tdms",
            "--point",
            "p5",
            "--impact",
            "0.28",
            "--measures",
            "acceleration",
            "--at",
            "0.30",
        ],
        &["add", "raw_data/hammer/tip_2.csv", "--impact", "0.32"],
    ]
    .map(|args| entry_of(&p.ok(args)));
    assert!(added[2].contains("name = \"p5\"") && added[2].contains("unit = \"m/s^2\""));
    let after = p.read("configs/default.toml");
    assert!(
        only_inserted(&before, &after, &added),
        "lines other than the entries changed:\n{after}"
    );
    assert!(
        !p.ok(&["status"])
            .contains("lab files no config entry reads")
    );
    p.ok(&["run", "response", "hammer", "frf"]);
    let responses = p.read("results/response/responses.json");
    assert!(
        responses.contains("\"analyzer/closed_2.dat\"")
            && responses.contains("\"analyzer/open_2.uff\""),
        "{responses}"
    );
    assert!(
        p.read("results/hammer/records.json")
            .contains("hammer/tip_2.csv")
    );
    assert!(p.path("results/frf/frf_p5.csv").exists());
}

#[test]
fn files_add_cannot_place_are_refused_with_the_reason() {
    let p = Project::new();
    p.copy(
        "raw_data/analyzer/closed_loop_swept.dat",
        "raw_data/analyzer/closed_2.dat",
    );
    p.copy("raw_data/roving/p1.lvm", "raw_data/roving/p6.lvm");
    p.copy("raw_data/hammer/tip_impact.csv", "outside.csv");
    // A record with two channels beside the force: which is the response?
    let two: String = p
        .read("raw_data/hammer/tip_impact.csv")
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l},probe_m\n")
            } else {
                format!("{l},0\n")
            }
        })
        .collect();
    p.write("raw_data/hammer/two_channels.csv", &two);
    let before = p.read("configs/default.toml");
    let transcripts = p.transcripts(&[
        vec!["add", "raw_data/analyzer/closed_2.dat"],
        vec![
            "add",
            "raw_data/analyzer/closed_2.dat",
            "--role",
            "closed_loop",
        ],
        vec!["add", "raw_data/roving/p6.lvm", "--impact", "0.08"],
        vec!["add", "outside.csv", "--impact", "0.3"],
        vec![
            "add",
            "raw_data/analyzer/open_loop_swept.dat",
            "--role",
            "open_loop",
        ],
        vec!["add", "raw_data/hammer/two_channels.csv", "--impact", "0.3"],
        vec![
            "add",
            "raw_data/hammer/tip_impact_missing.csv",
            "--impact",
            "0.3",
        ],
    ]);
    assert_eq!(
        p.read("configs/default.toml"),
        before,
        "a refused add wrote"
    );
    p.snapshots()
        .bind(|| insta::assert_snapshot!("refusals", transcripts));
}
