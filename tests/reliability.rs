//! End to end: the reliability promises of `docs/architecture.md` ("Reliability"),
//! each a defect found by using the pipeline as a new user would. Every
//! test is named after what it protects.

mod common;
use common::{Project, computed, has_line};

/// The default config with `entry` appended (a `[[hammer]]` or `[[response]]`).
fn with_entry(p: &Project, entry: &str) {
    let text = p.read("configs/default.toml");
    p.write("configs/default.toml", &format!("{text}\n{entry}\n"));
}

fn fails(p: &Project, args: &[&str]) -> common::Run {
    let r = p.run(args);
    assert_eq!(
        r.status, 1,
        "{args:?} did not fail:\n{}{}",
        r.stdout, r.stderr
    );
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    r
}

#[test]
fn files_with_the_same_stem_keep_their_own_outputs() {
    let p = Project::new();
    let uff = p.ok(&["convert", "raw_data/analyzer/open_loop_fft.uff", "out.csv"]);
    assert!(uff.starts_with("wrote "), "{uff}");
    std::fs::copy(
        p.path("out.csv"),
        p.path("raw_data/analyzer/open_loop_fft.csv"),
    )
    .unwrap();
    with_entry(
        &p,
        "[[response]]\nfile = \"analyzer/open_loop_fft.csv\"\nrole = \"open_loop\"",
    );
    p.ok(&["run", "response"]);
    for stem in ["analyzer_open_loop_fft_uff", "analyzer_open_loop_fft_csv"] {
        assert!(
            p.path(&format!("results/response/{stem}.csv")).exists(),
            "{stem}"
        );
    }
    let summary = p.read("results/response/responses.json");
    assert!(
        summary.contains("\"table\": \"analyzer_open_loop_fft_csv\""),
        "{summary}"
    );
}

#[test]
fn entries_that_would_publish_under_one_name_are_refused_before_anything_runs() {
    let p = Project::new();
    std::fs::copy(
        p.path("raw_data/hammer/tip_impact.csv"),
        p.path("raw_data/hammer/tip impact.csv"),
    )
    .unwrap();
    with_entry(
        &p,
        "[[hammer]]\nfile = \"hammer/tip impact.csv\"\nimpact_m = 0.32\n\
         responses = [{ column = \"sensor_V\", unit = \"V\" }]",
    );
    for args in [&["run", "all"][..], &["status"], &["list"]] {
        let r = fails(&p, args);
        p.snapshots()
            .bind(|| insta::assert_snapshot!("same_stem_refused", r.transcript()));
    }
    assert!(!p.path("results/.cache/manifests/fem.json").exists());
}

#[test]
fn status_reports_published_copies_that_differ_and_run_restores_them() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let table = "results/modal/frequencies.csv";
    let original = p.read(table);
    // Replaced as an editor saves: a new file in the old one's place.
    std::fs::remove_file(p.path(table)).unwrap();
    p.write(table, "mode,omega_rad_s\n1,0\n");
    std::fs::remove_file(p.path("results/modal/mode_shapes.png")).unwrap();
    p.write("results/modal/.frequencies.csv.tmp-4242-7", "half a copy");
    p.write("results/summary.json", "{}");
    let status = p.ok(&["status"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("status_published_differs", status));
    let run = p.ok(&["run", "all"]);
    assert!(computed(&run).is_empty(), "{run}");
    assert!(
        run.lines()
            .any(|l| l.starts_with("modal") && l.contains("restored results/modal/")),
        "{run}"
    );
    assert_eq!(p.read(table), original);
    assert!(p.path("results/modal/mode_shapes.png").exists());
    assert!(!p.path("results/modal/.frequencies.csv.tmp-4242-7").exists());
    assert!(p.ok(&["status"]).lines().all(|l| l.ends_with("fresh")));
}

#[test]
fn a_published_copy_edited_in_place_is_cache_damage_and_the_stage_reruns() {
    let p = Project::new();
    p.ok(&["run", "modal"]);
    let table = "results/modal/frequencies.csv";
    let original = p.read(table);
    // In place, as `>>` appends once made writable (or as root): the copy
    // is a link, so the object changes.
    p.make_writable(&p.path(table));
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(p.path(table))
        .unwrap();
    std::io::Write::write_all(&mut f, b"99,0\n").unwrap();
    drop(f);
    let status = p.ok(&["status"]);
    assert!(
        has_line(
            &status,
            "modal",
            "stale: cache damaged: modal/frequencies.csv does not match its hash \
             (edited in place? it is linked to results/)"
        ),
        "{status}"
    );
    assert_eq!(computed(&p.ok(&["run", "modal"])), ["modal"]);
    assert_eq!(p.read(table), original);
}

#[cfg(unix)]
#[test]
fn published_copies_are_links_to_their_objects_not_second_copies() {
    use std::os::unix::fs::MetadataExt;
    let p = Project::new();
    p.ok(&["run", "duhamel"]);
    let manifest = p.manifest("duhamel");
    let outputs = manifest["outputs"].as_array().unwrap();
    assert!(!outputs.is_empty());
    for o in outputs {
        let (name, hash) = (o["name"].as_str().unwrap(), o["hash"].as_str().unwrap());
        let published = std::fs::metadata(p.path(&format!("results/duhamel/{name}"))).unwrap();
        let object = std::fs::metadata(p.object(hash)).unwrap();
        assert_eq!(published.ino(), object.ino(), "{name}");
        assert!(object.permissions().readonly(), "{name}");
    }
}

#[test]
fn outputs_of_entries_removed_from_the_inventory_are_removed() {
    let p = Project::new();
    p.ok(&["run", "response"]);
    let gone = "results/response/analyzer_open_loop_zoom_uff.csv";
    assert!(p.path(gone).exists());
    p.edit_config(
        "[[response]]\nfile = \"analyzer/open_loop_zoom.uff\"\nrole = \"open_loop\"\n\
         quantity = \"sensor V / drive V (through the sensor chain)\"\n",
        "",
    );
    p.ok(&["run", "response"]);
    assert!(!p.path(gone).exists());
    assert!(
        p.path("results/response/analyzer_open_loop_fft_uff.csv")
            .exists()
    );
}

#[test]
fn clean_removes_the_temporary_files_of_a_killed_run() {
    let p = Project::new();
    p.ok(&["run", "hammer"]);
    for tmp in [
        "results/hammer/.records.json.tmp-99999-3",
        "results/.summary.json.tmp-99999-4",
        "results/.cache/manifests/.hammer.json.tmp-99999-5",
        "results/.cache/objects/ab/.cdef.tmp-99999-6",
        // A streamed artifact's, beside the objects' directories, and a
        // sweep point's record.
        "results/.cache/objects/.written.tmp-99999-7",
        "results/sweeps/grid/points/.0000003.json.tmp-99999-8",
    ] {
        p.write(tmp, "cut short");
    }
    let status = p.ok(&["status"]);
    // The one in results/hammer/ is on hammer's line, as a stray file.
    assert!(
        has_line(&status, "cache", "stale: 5 temporary file(s)"),
        "{status}"
    );
    let out = p.ok(&["clean"]);
    assert!(out.starts_with("removed 6 "), "{out}");
    assert!(!p.ok(&["status"]).contains("temporary"));
    for dir in [
        "results",
        "results/hammer",
        "results/.cache/manifests",
        "results/.cache/objects",
        "results/sweeps/grid/points",
    ] {
        let names: Vec<String> = std::fs::read_dir(p.path(dir))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(
            names.iter().all(|n| !n.contains(".tmp-")),
            "{dir}: {names:?}"
        );
    }
    assert!(computed(&p.ok(&["run", "hammer"])).is_empty());
}

#[test]
fn results_overlapping_the_raw_data_are_refused_by_every_route() {
    let p = Project::new();
    std::os::unix::fs::symlink(p.path("raw_data"), p.path("link")).unwrap();
    std::os::unix::fs::symlink(p.path("raw_data"), p.path("raw_data/inner")).unwrap();
    let routes = ["sub/../raw_data/r", "link/r", "link", "raw_data/inner/r"];
    let refused: Vec<String> = (routes.iter())
        .map(|results| {
            let r = fails(&p, &["--results", results, "run", "fem"]);
            format!("$ pipeline --results {results} run fem\n{}", r.transcript())
        })
        .collect();
    p.snapshots()
        .bind(|| insta::assert_snapshot!("results_inside_the_raw_data", refused.join("\n")));
    // A stage's directory inside the results that links into the raw data.
    std::fs::create_dir_all(p.path("results")).unwrap();
    std::os::unix::fs::symlink(p.path("raw_data/hammer"), p.path("results/hammer")).unwrap();
    let r = fails(&p, &["run", "hammer"]);
    p.snapshots().bind(|| {
        insta::assert_snapshot!(
            "a_stage_directory_linking_into_the_raw_data",
            r.transcript()
        );
    });
    std::fs::remove_file(p.path("results/hammer")).unwrap();
    // The raw data inside the results, the other way round.
    let r = fails(
        &p,
        &[
            "--raw",
            "raw_data/hammer",
            "--results",
            "raw_data",
            "run",
            "fem",
        ],
    );
    p.snapshots()
        .bind(|| insta::assert_snapshot!("the_raw_data_inside_the_results", r.transcript()));
    let raw: Vec<_> = walk(&p.path("raw_data"));
    assert!(
        raw.iter()
            .all(|f| !f.contains(".cache") && !f.ends_with("summary.json")),
        "{raw:?}"
    );
}

fn walk(dir: &std::path::Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let t = e.file_type().unwrap();
            if t.is_dir() {
                stack.push(e.path());
            } else if !t.is_symlink() {
                out.push(e.path().display().to_string());
            }
        }
    }
    out
}

#[test]
fn unknown_and_repeated_csv_columns_are_refused_with_the_columns_understood() {
    let p = Project::new();
    p.write(
        "raw_data/analyzer/typo.csv",
        "freq_hz,mag_db,phase_dge\n10,1,2\n20,3,4\n",
    );
    with_entry(
        &p,
        "[[response]]\nfile = \"analyzer/typo.csv\"\nrole = \"open_loop\"",
    );
    let r = fails(&p, &["run", "response"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("unknown_response_column", r.transcript()));
    let p = Project::new();
    let csv = p.read("raw_data/hammer/tip_impact.csv");
    p.write(
        "raw_data/hammer/tip_impact.csv",
        &csv.replacen("time_s,force_N,sensor_V", "time_s,force_N,force_N", 1),
    );
    let r = fails(&p, &["run", "hammer"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_column_named_twice", r.transcript()));
    p.write("raw_data/hammer/tip_impact.csv", "");
    let r = fails(&p, &["run", "hammer"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("an_empty_record", r.transcript()));
}

#[test]
fn piezo_defaults_apply_key_by_key() {
    let p = Project::new();
    let text = p.read("configs/default.toml");
    let start = text.find("[piezo]").unwrap();
    let end = text.find("[[piezo.pairs]]").unwrap();
    p.write(
        "configs/default.toml",
        &format!("{}{}", &text[..start], &text[end..]),
    );
    p.ok(&["status"]);
    p.ok(&["run", "model"]);
}

#[test]
fn config_values_are_checked_when_the_config_is_read_by_every_command() {
    for (from, to) in [
        ("d31_m_per_v = 1.9e-10", "d31_m_per_v = nan"),
        ("youngs_modulus_pa = 6.89e10", "youngs_modulus_pa = 1e308"),
        ("[damping]", "[damping]\nmax_iterations = 0"),
        ("[duhamel.impact]", "[duhamel.impact]\nonset_fraction = 2.0"),
        (
            "[[piezo.pairs]]\nstart_m = 0.0",
            "[[piezo.pairs]]\nstart_m = 0.32",
        ),
    ] {
        let p = Project::new();
        p.edit_config(from, to);
        let mut seen = Vec::new();
        for args in [&["status"][..], &["list"], &["run", "fem"]] {
            seen.push(fails(&p, args).stderr);
        }
        assert!(seen.windows(2).all(|w| w[0] == w[1]), "{seen:?}");
        insta::assert_snapshot!(
            format!(
                "config_refused_{}",
                to.replace(['\n', ' ', '"', '{', '}', '[', ']', '='], "_")
            ),
            seen[0]
        );
        assert!(!p.path("results/.cache/manifests/fem.json").exists());
    }
}

#[test]
fn a_fit_that_did_not_converge_warns_and_fails_under_strict() {
    let p = Project::new();
    p.edit_config("[damping]", "[damping]\nmax_iterations = 1");
    // The warning says why the fit stopped: here the cap, not the data
    // (which name the parameters they leave undetermined when they are the
    // reason: the unit test `parameters_the_peaks_do_not_determine_are_named`).
    let r = p.run(&["run", "damping"]);
    assert_eq!(r.status, 0, "{}", r.stderr);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_fit_that_did_not_converge", r.transcript()));
    // The cached result warns again, and --strict makes it an error (with
    // the two hits the roving test's FRFs leave out: the frf stage is
    // upstream of the fit, for its hammer FRFs).
    let r = fails(&p, &["run", "damping", "--strict"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_fit_that_did_not_converge_strict", r.transcript()));
}

#[test]
fn designs_unstable_through_the_sensor_chain_warn() {
    let p = Project::new();
    let r = p.run(&["run", "closed_loop"]);
    assert_eq!(r.status, 0, "{}", r.stderr);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("closed_loop_warnings", r.transcript()));
}

#[test]
fn inspect_applies_the_checks_run_applies() {
    let p = Project::new();
    let csv = p.read("raw_data/hammer/tip_impact.csv");
    let mut lines: Vec<&str> = csv.lines().collect();
    lines.swap(5, 6);
    p.write("bad_time.csv", &(lines.join("\n") + "\n"));
    let inspect = fails(&p, &["inspect", "bad_time.csv"]);
    let convert = fails(&p, &["convert", "bad_time.csv", "out.csv"]);
    let both = format!("{}\n{}", inspect.transcript(), convert.transcript());
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_time_that_goes_back", both));
    let ok = p.ok(&["inspect", "raw_data/hammer/tip_impact.csv"]);
    assert!(ok.starts_with("hammer record: 12800 samples"), "{ok}");
}

#[test]
fn inspect_and_convert_read_the_hp_ascii_export() {
    let p = Project::new();
    let r = fails(&p, &["inspect", "raw_data/analyzer/OLMAG.TXT"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("hp_ascii_without_holds", r.transcript()));
    for file in ["raw_data/analyzer/OLMAG.TXT", "raw_data/analyzer/OLMAG.X"] {
        let out = p.ok(&["inspect", file, "--holds", "db_magnitude"]);
        assert!(
            out.starts_with("frequency response: 401 points, real, holding mag_db"),
            "{out}"
        );
    }
    p.ok(&[
        "convert",
        "raw_data/analyzer/OLMAG.X",
        "olmag.csv",
        "--holds",
        "db_magnitude",
    ]);
    assert!(p.read("olmag.csv").starts_with("freq_hz,mag_db\n"));
    // A usage error: clap's exit status 2, as for any malformed command line.
    let r = p.run(&[
        "inspect",
        "raw_data/analyzer/OLMAG.TXT",
        "--holds",
        "decibels",
    ]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("hp_ascii_holding_an_unknown_quantity", r.transcript()));
}

#[test]
fn a_converted_frequency_response_reads_back_as_a_response_entry() {
    let p = Project::new();
    p.ok(&[
        "convert",
        "raw_data/analyzer/open_loop_swept.dat",
        "raw_swept.csv",
    ]);
    std::fs::copy(
        p.path("raw_swept.csv"),
        p.path("raw_data/analyzer/swept.csv"),
    )
    .unwrap();
    with_entry(
        &p,
        "[[response]]\nfile = \"analyzer/swept.csv\"\nrole = \"open_loop\"",
    );
    p.ok(&["run", "response"]);
    let summary: serde_json::Value =
        serde_json::from_str(&p.read("results/response/responses.json")).unwrap();
    let by_file = |f: &str| {
        summary
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["file"] == f)
            .cloned()
            .unwrap()
    };
    let (a, b) = (
        by_file("analyzer/open_loop_swept.dat"),
        by_file("analyzer/swept.csv"),
    );
    for key in ["points", "first_hz", "last_hz", "complex"] {
        assert_eq!(a[key], b[key], "{key}");
    }
}

#[test]
fn a_power_spectrum_is_read_as_a_power() {
    let p = Project::new();
    p.write(
        "raw_data/analyzer/pwr.csv",
        "freq_hz,power\n10,100\n20,0.01\n",
    );
    with_entry(
        &p,
        "[[response]]\nfile = \"analyzer/pwr.csv\"\nrole = \"open_loop\"",
    );
    p.ok(&["run", "response"]);
    let table = p.read("results/response/analyzer_pwr_csv.csv");
    assert_eq!(
        table,
        "freq_hz,power,mag_db\n10.0,100.0,20.0\n20.0,0.01,-20.0\n"
    );
}

#[test]
fn a_failed_stage_leaves_the_results_that_stand_and_names_what_did_not_run() {
    // A damping band with no resonance: the model-free stages (the hammer
    // FRFs and their identification) finish and say so; every stage that
    // needs the fit is named as not run, above the error.
    let p = Project::new();
    p.edit_config("[damping]", "[damping]\nband_hz = [25.0, 60.0]");
    let r = fails(&p, &["run", "all"]);
    for stage in ["fem", "modal", "frf", "modal_id"] {
        assert!(
            r.stdout
                .lines()
                .any(|l| l.starts_with(stage) && l.contains("computed")),
            "{stage}: {}",
            r.stdout
        );
    }
    assert!(
        r.stdout.contains(
            "not run: damping, correlation, duhamel, model, gains, closed_loop, chain_safe, \
             dynamic, dynamic_uncertainty, uncertainty, export, placement, validate, report (see the \
             error below)"
        ),
        "{}",
        r.stdout
    );
    assert!(r.stderr.contains("error: stage `damping`"), "{}", r.stderr);
    assert!(p.path("results/modal_id/summary.json").exists());
}

#[test]
fn a_first_impact_test_at_25_6_khz_gets_its_frfs_and_modes_with_only_a_length() {
    // A lab's first impact test as it comes: force and acceleration at
    // 25.6 kHz, 1 s per hit, five hits a point, ringing past the record's
    // end, and a beam known only by a rough length; nothing set for the
    // FRFs or the identification. The FRFs (with the automatic window)
    // and the model-free identification run and find the four modes in
    // the force's band and nothing at its edge; the model names the key
    // it lacks, and every stage that needs it is listed as not run.
    let p = Project::new();
    let truth_file = "raw_data/virtual_lab/truth.toml";
    let truth = p.read(truth_file);
    let rig = "sample_rate_hz = 2048.0\nduration_s = 2.0\n";
    assert!(truth.contains(rig), "the roving test's sampling moved");
    p.write(
        truth_file,
        &truth.replacen(rig, "sample_rate_hz = 25600.0\nduration_s = 1.0\n", 1),
    );
    p.ok(&["synth", "--overwrite"]);
    let text = p.read("configs/default.toml");
    let points: String = text
        .split("\n[[")
        .filter(|t| t.starts_with("hammer_point]]"))
        .map(|t| format!("\n[[{}\n", t.split("\n\n").next().unwrap()))
        .collect();
    let config = format!("[beam]\nlength_m = 0.35\n{points}");
    p.write("configs/default.toml", &config);
    let r = fails(&p, &["run", "all"]);
    for stage in ["frf", "modal_id"] {
        assert!(
            r.stdout
                .lines()
                .any(|l| l.starts_with(stage) && l.contains("computed")),
            "{stage}: {}\n{config}",
            r.stdout
        );
    }
    assert!(
        r.stdout
            .contains("not run: fem, modal, bonded, damping, correlation,"),
        "{}",
        r.stdout
    );
    assert!(
        r.stderr.contains(
            "error: stage `fem`: `beam.width_m` = not set: expected the beam's width, m: the \
             beam model (stage fem and every stage that needs it) cannot run without it"
        ),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr
            .contains("every point's FRFs are estimated with an exponential window"),
        "{}",
        r.stderr
    );
    let truth: stages::lab::virtual_lab::Truth = toml::from_str(&p.read(truth_file)).unwrap();
    let exact = stages::lab::virtual_lab::roving_truth(&truth)
        .unwrap()
        .unwrap();
    let found: serde_json::Value =
        serde_json::from_str(&p.read("results/modal_id/summary.json")).unwrap();
    assert_eq!(found["modes"].as_array().unwrap().len(), 4, "{found}");
    let top = found["band_hz"][1].as_f64().unwrap();
    common::assert_modes_match(&found, &exact.beam.modes, top);
}

// Issue 36: hostile or careless input, each item's regression test.

/// A tiny sweep over the assumed-damping config (no lab files).
const SMALL_SWEEP: &str = r#"
base = "../assumed_damping.toml"
stages = ["gains"]

[grid]
"gains.reductions" = [[0.2], [0.5]]
"#;

/// Runs `script` under bash with every simple command recorded (as bash
/// holds it, NUL-terminated) and none executed: bash's `extdebug` skips a
/// command whose DEBUG trap fails. Returns the commands.
fn commands_of(p: &Project, script: &std::path::Path) -> Vec<String> {
    let log = p.path("commands.log");
    let _ = std::fs::remove_file(&log);
    let status = std::process::Command::new("bash")
        .arg("-c")
        .arg(
            r#"record() {
  [[ $BASH_COMMAND == 'source "$1"' ]] && return 0
  printf '%s\0' "$BASH_COMMAND" >> "$LOG"
  return 1
}
shopt -s extdebug
trap record DEBUG
source "$1""#,
        )
        .arg("recorder")
        .arg(script)
        .env("LOG", &log)
        .env("SLURM_ARRAY_TASK_ID", "0")
        .current_dir(p.dir.path())
        .status()
        .unwrap();
    assert!(status.success(), "{status}");
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    text.split_terminator('\0').map(str::to_owned).collect()
}

/// The values of a script's `#SBATCH` lines as sbatch reads them (Slurm's
/// `_get_argument`: a space outside quotes ends a value, escaped or not; a
/// backslash escapes the next character; quotes group; an unquoted `#`
/// ends the line), and where the first command starts.
fn sbatch_options(script: &str) -> (Vec<String>, usize) {
    let mut options = Vec::new();
    for (i, line) in script.lines().enumerate() {
        let Some(rest) = line.strip_prefix("#SBATCH ") else {
            if line.starts_with('#') {
                continue;
            }
            return (options, i);
        };
        let (mut value, mut escaped, mut quote) = (String::new(), false, None);
        for c in rest.chars() {
            if quote.is_none() && c == ' ' {
                break;
            }
            match (c, quote) {
                _ if escaped => {
                    escaped = false;
                    value.push(c);
                }
                ('\\', _) => escaped = true,
                (q, Some(open)) if q == open => quote = None,
                (_, Some(_)) => value.push(c),
                ('"' | '\'', None) => quote = Some(c),
                ('#', None) => break,
                _ => value.push(c),
            }
        }
        options.push(value);
    }
    (options, usize::MAX)
}

#[test]
fn generated_slurm_scripts_run_no_command_hidden_in_a_name() {
    let p = Project::new();
    let sweep = "configs/sweeps/a\ntouch owned\n.toml";
    p.write(sweep, SMALL_SWEEP);
    let results = "res it's %a #1 $(touch owned2)";
    let out = p.ok(&[
        "--results",
        results,
        "sweep",
        sweep,
        "--slurm",
        "--shards",
        "2",
    ]);
    assert!(out.contains("sbatch --dependency=afterany:"), "{out}");
    let sweeps = p.path(results).join("sweeps");
    let name = std::fs::read_dir(&sweeps)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .file_name();
    let dir = sweeps.join(name).join("slurm");
    for (script, log) in [("shards.sh", "shard-%a.log"), ("gather.sh", "gather.log")] {
        let path = dir.join(script);
        let text = std::fs::read_to_string(&path).unwrap();
        // Every option before the first command, the log path whole.
        let (options, first_command) = sbatch_options(&text);
        assert!(first_command < text.lines().count(), "{text}");
        let want = format!(
            "--output={}/{}",
            dir.display().to_string().replace('%', "%%"),
            log
        );
        assert!(options.contains(&want), "{options:?}\n{want}");
        if script == "shards.sh" {
            assert!(options.contains(&"--array=0-1".to_owned()), "{options:?}");
        }
        // Run under a recording shell: exactly the script's own commands.
        let commands = commands_of(&p, &path);
        assert_eq!(commands.len(), 2, "{commands:?}");
        assert_eq!(commands[0], "set -euo pipefail");
        // The sweep file's name, newlines and all, inside one quoted word.
        let file = p.path(sweep).display().to_string();
        assert!(commands[1].starts_with("exec '"), "{commands:?}");
        assert!(
            commands[1].contains(&format!(" sweep '{file}'")),
            "{commands:?}"
        );
    }
    assert!(!p.path("owned").exists() && !p.path("owned2").exists());

    // What an #SBATCH line cannot hold is refused, naming the option.
    let r = fails(
        &p,
        &[
            "--results",
            "r2",
            "sweep",
            sweep,
            "--slurm",
            "--shards",
            "2",
            "--partition",
            "x\ntouch owned\n#",
        ],
    );
    assert!(
        r.stderr.contains("--partition") && r.stderr.contains("'\\n'"),
        "{}",
        r.stderr
    );
    let r = fails(
        &p,
        &[
            "--results",
            "r\n3",
            "sweep",
            sweep,
            "--slurm",
            "--shards",
            "2",
        ],
    );
    assert!(
        r.stderr.contains("--results") && r.stderr.contains("#SBATCH"),
        "{}",
        r.stderr
    );
    assert!(!p.path("owned").exists());
}

/// Every file below `dir` with its bytes, links not followed.
fn snapshot(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = walk(dir)
        .into_iter()
        .map(|f| {
            let bytes = std::fs::read(&f).unwrap();
            (f, bytes)
        })
        .collect();
    files.sort();
    files
}

#[test]
fn links_below_the_results_directory_carry_no_write_into_the_raw_data() {
    let p = Project::new();
    let raw = snapshot(&p.path("raw_data"));
    // A sweep's directory, two levels down, linked into the raw data.
    std::fs::create_dir_all(p.path("results/sweeps")).unwrap();
    std::os::unix::fs::symlink(p.path("raw_data/analyzer"), p.path("results/sweeps/small"))
        .unwrap();
    p.write("configs/sweeps/small.toml", SMALL_SWEEP);
    let r = fails(&p, &["sweep", "configs/sweeps/small.toml"]);
    p.snapshots().bind(|| {
        insta::assert_snapshot!(
            "a_sweep_directory_linking_into_the_raw_data",
            r.transcript()
        );
    });
    // A stage's subdirectory, the report's figures, linked likewise; the
    // stages before it run and publish as usual.
    std::fs::remove_file(p.path("results/sweeps/small")).unwrap();
    let config = ["--config", "configs/assumed_damping.toml"];
    p.ok(&[&config[..], &["run", "report"]].concat());
    std::fs::remove_dir_all(p.path("results/report/figures")).unwrap();
    std::os::unix::fs::symlink(
        p.path("raw_data/analyzer"),
        p.path("results/report/figures"),
    )
    .unwrap();
    let r = fails(&p, &[&config[..], &["run", "report", "--force"]].concat());
    assert!(
        r.stderr.contains("results/report/figures") && r.stderr.contains("remove the link"),
        "{}",
        r.stderr
    );
    assert!(snapshot(&p.path("raw_data")) == raw, "the raw data changed");
}

#[test]
fn lab_files_are_read_only_from_inside_the_raw_data() {
    let p = Project::new();
    let entry = |file: &str| format!("[[response]]\nfile = \"{file}\"\nrole = \"open_loop\"");
    // Named outside it: refused when the config is read, by every command.
    for file in [
        "/etc/passwd",
        "../configs/default.toml",
        "analyzer/../../x.csv",
        "/dev/zero",
    ] {
        let q = Project::new();
        with_entry(&q, &entry(file));
        let r = fails(&q, &["status"]);
        assert!(
            r.stderr.contains("response[") && r.stderr.contains("inside it"),
            "{file}: {}",
            r.stderr
        );
        assert!(!r.stderr.contains("root:"), "{}", r.stderr);
    }
    // inspect and convert read what the user names, but not a device.
    let r = fails(&p, &["inspect", "/dev/zero"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("inspect_a_device", r.transcript()));
    // A link inside it that leads out, and a FIFO: refused when read,
    // without reading them (the FIFO would block, /dev/zero never end).
    std::os::unix::fs::symlink("/etc/passwd", p.path("raw_data/analyzer/passwd.csv")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", p.path("raw_data/analyzer/zero.csv")).unwrap();
    for (file, why) in [
        ("analyzer/passwd.csv", "outside the raw-data directory"),
        ("analyzer/zero.csv", "outside the raw-data directory"),
        ("analyzer/pipe.csv", "FIFO"),
    ] {
        let q = Project::new();
        if file.ends_with("pipe.csv") {
            let made = std::process::Command::new("mkfifo")
                .arg(q.path("raw_data").join(file))
                .status()
                .unwrap();
            assert!(made.success());
        } else {
            std::fs::rename(p.path("raw_data").join(file), q.path("raw_data").join(file)).unwrap();
        }
        with_entry(&q, &entry(file));
        let status = q.ok(&["status"]);
        assert!(
            status.contains("raw file refused") && status.contains(why),
            "{status}"
        );
        let r = fails(&q, &["run", "response"]);
        assert!(r.stderr.contains(why), "{}", r.stderr);
        assert!(!r.stderr.contains("root:"), "{}", r.stderr);
    }
}

#[test]
fn the_markdown_report_keeps_what_it_did_not_write_as_text() {
    let p = Project::new();
    // A lab file whose name is markup, measured as the shipped closed loop.
    let hostile = "<img src=x onerror=alert(1)> [a](javascript:b)";
    std::fs::copy(
        p.path("raw_data/analyzer/closed_loop_swept.dat"),
        p.path(&format!("raw_data/analyzer/{hostile}.dat")),
    )
    .unwrap();
    with_entry(
        &p,
        &format!(
            "[[response]]\nfile = \"analyzer/{hostile}.dat\"\nrole = \"closed_loop\"\n\
             gain = 0.054485142086300564"
        ),
    );
    p.ok(&["run", "report"]);
    let md = p.read("results/report/report.md");
    assert!(
        md.contains("\\<img src=x onerror=alert(1)\\>"),
        "the file's name is not in report.md"
    );
    let raw_html = md
        .match_indices("<img")
        .any(|(i, _)| !md[..i].ends_with('\\'));
    assert!(!raw_html, "raw HTML in report.md");
    assert!(!md.contains("[a](javascript"), "a live link in report.md");
    let html = p.read("results/report/index.html");
    assert!(!html.contains("<img src=x"), "raw HTML in index.html");
}

#[test]
fn values_the_config_accepts_do_not_fail_later() {
    // γ far above any norm: a short label, on every rerun.
    let p = Project::new();
    let config = "configs/assumed_damping.toml";
    let text = p.read(config);
    let designs = "gammas = []\nreductions = [0.2, 0.5, 0.8]\n";
    assert!(text.contains(designs), "{text}");
    p.write(
        config,
        &text.replacen(designs, "gammas = [1e308]\nreductions = []\n", 1),
    );
    for _ in 0..2 {
        p.ok(&["--config", config, "run", "closed_loop"]);
    }
    assert!(
        p.path("results/closed_loop/closed_loop_gamma_1e308.svg")
            .exists()
    );
    // A sample rate no target has: refused when the config is read.
    let q = Project::new();
    q.edit_config("sample_rate_hz = 20000.0", "sample_rate_hz = 1e308");
    let r = fails(&q, &["status"]);
    q.snapshots()
        .bind(|| insta::assert_snapshot!("an_absurd_sample_rate", r.transcript()));
    // A negative frequency in a response file: refused naming the point.
    let q = Project::new();
    q.write(
        "raw_data/analyzer/negative.csv",
        "freq_hz,re,im\n-5,1,0\n10,1,0\n",
    );
    with_entry(
        &q,
        "[[response]]\nfile = \"analyzer/negative.csv\"\nrole = \"open_loop\"",
    );
    let r = fails(&q, &["run", "response"]);
    q.snapshots()
        .bind(|| insta::assert_snapshot!("a_negative_frequency", r.transcript()));
}

#[test]
fn sweep_bookkeeping_names_one_file_one_way() {
    let p = Project::new();
    p.write("configs/sweeps/small.toml", SMALL_SWEEP);
    p.ok(&["sweep", "configs/sweeps/small.toml", "--shard", "0/2"]);
    // The same file by another path is the same sweep.
    p.ok(&[
        "sweep",
        "configs/sweeps/../sweeps/small.toml",
        "--shard",
        "1/2",
    ]);
    // Another file of that name is refused, in one readable sentence.
    p.write("configs/other/small.toml", SMALL_SWEEP);
    let r = fails(&p, &["sweep", "configs/other/small.toml"]);
    assert!(
        r.stderr
            .contains("another file of the same name: rename one"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("  "), "{}", r.stderr);
    // More shards than points: an empty share says so.
    let out = p.ok(&["sweep", "configs/sweeps/small.toml", "--shard", "0/3"]);
    assert!(out.starts_with("no points of 2:"), "{out}");
    // A range end that is not a number is named as such.
    p.write(
        "configs/sweeps/nan.toml",
        "base = \"../assumed_damping.toml\"\n[grid]\n\"beam.thickness_m\" = { from = nan, to = 0.002, count = 3 }\n",
    );
    let r = fails(&p, &["sweep", "configs/sweeps/nan.toml"]);
    assert!(
        r.stderr.contains("finite ends, found from = NaN"),
        "{}",
        r.stderr
    );
}
