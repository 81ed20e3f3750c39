//! End to end: the engine's caching, staleness reasons and reliability,
//! driven through the built binary.

mod common;
use common::{Project, computed, has_line, outcomes, stages, stages_except};
use std::time::{Duration, Instant};

#[test]
fn fresh_run_computes_all_and_a_second_run_nothing() {
    let p = Project::new();
    let first = p.ok(&["run", "all"]);
    assert_eq!(computed(&first), stages());
    let second = p.run(&["run", "all"]);
    assert!(computed(&second.stdout).is_empty(), "{}", second.stdout);
    assert_eq!(outcomes(&second.stdout).len(), stages().len());
    let status = p.run(&["status"]);
    p.snapshots().bind(|| {
        insta::assert_snapshot!("second_run", second.transcript());
        insta::assert_snapshot!("status_fresh", status.transcript());
    });
}

/// Several stages warn and finish in whatever order the scheduler gives
/// (`closed_loop` and `dynamic` are independent; the latter warns about
/// its optimum when it is designed at γ* itself, with no margin): off a
/// terminal their warnings still come in stage order, the same in a cold
/// run and in a cached one.
#[test]
fn warnings_come_in_stage_order_whichever_stage_finishes_first() {
    let p = Project::new();
    p.edit_config("optimal_margin = 0.01", "optimal_margin = 0.0");
    let cold = p.run(&["run", "all"]);
    assert_eq!(cold.status, 0, "{}", cold.stderr);
    let warned: Vec<&str> = cold
        .stderr
        .lines()
        .filter_map(|l| l.strip_prefix("warning: stage `")?.split('`').next())
        .collect();
    assert!(
        warned.contains(&"closed_loop") && warned.contains(&"dynamic"),
        "{warned:?}"
    );
    let order = |name: &str| stages().iter().position(|s| *s == name).unwrap();
    assert!(
        warned.windows(2).all(|w| order(w[0]) <= order(w[1])),
        "{warned:?}"
    );
    assert_eq!(p.run(&["run", "all"]).stderr, cold.stderr);
}

#[test]
fn a_param_edit_recomputes_exactly_its_dependents_and_status_says_why() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    p.edit_config("figure_modes = 4", "figure_modes = 3");
    let status = p.run(&["status"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("status_after_modal_edit", status.transcript()));
    // modal's result is unchanged (only its figure is), so damping stays
    // fresh; the report embeds modal's figure, so the new one reaches it.
    assert_eq!(computed(&p.ok(&["run", "all"])), ["modal", "report"]);

    p.edit_config("elements = 20", "elements = 24");
    let status = p.ok(&["status"]);
    assert!(
        has_line(&status, "fem", "stale: param changed: beam.elements"),
        "{status}"
    );
    assert!(
        has_line(&status, "modal", "stale: upstream stage is stale: fem"),
        "{status}"
    );
    let run = p.ok(&["run", "all"]);
    let model_free = ["hammer", "response", "frf", "modal_id"];
    assert_eq!(computed(&run), stages_except(&model_free));
    assert!(run.contains("upstream result changed: fem"), "{run}");
}

/// A config changed and changed back takes every result from the cache:
/// each computation is recorded under its key, whichever run made it, and
/// `status` says the published copies are another run's until `run`
/// publishes them.
#[test]
fn a_config_changed_back_recomputes_nothing() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    p.edit_config("gammas = [10.0, 1.0, 0.1, 1.5]", "gammas = [10.0]");
    // The static gains change, the dynamic controllers and their Monte
    // Carlo do not: a γ sweep's point samples only the gains.
    let recomputed = computed(&p.ok(&["run", "all"]));
    for (stage, again) in [
        ("gains", true),
        ("uncertainty", true),
        ("dynamic", false),
        ("dynamic_uncertainty", false),
    ] {
        assert_eq!(
            recomputed.iter().any(|s| s == stage),
            again,
            "{stage}: {recomputed:?}"
        );
    }
    p.edit_config("gammas = [10.0]", "gammas = [10.0, 1.0, 0.1, 1.5]");
    let status = p.ok(&["status"]);
    assert!(
        has_line(
            &status,
            "gains",
            "stale: cached by an earlier run with these inputs; `pipeline run` \
             publishes it"
        ),
        "{status}"
    );
    let run = p.ok(&["run", "all"]);
    assert!(computed(&run).is_empty(), "{run}");
    assert!(
        has_line(
            &run,
            "gains",
            "fresh; cached by an earlier run with these inputs"
        ),
        "{run}"
    );
    let summary: serde_json::Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    assert_eq!(summary["gains"].as_array().unwrap().len(), 5);
    assert!(computed(&p.ok(&["run", "all"])).is_empty());
    assert!(p.ok(&["status"]).lines().all(|l| l.ends_with("fresh")));
}

#[test]
fn cosmetic_config_changes_recompute_nothing() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    // Reordered keys, other spacing, comments, a default spelled out.
    let text = p.read("configs/default.toml");
    let text = text
        .replace("elements = 20\n", "")
        .replace("[beam]\n", "[beam]\nelements    =  20   # mesh\n");
    p.write("configs/default.toml", &format!("# edited\n{text}"));
    let run = p.ok(&["run", "all"]);
    assert!(computed(&run).is_empty(), "{run}");
}

#[test]
fn run_one_stage_runs_what_is_stale_upstream_and_force_and_downstream() {
    let p = Project::new();
    assert_eq!(computed(&p.ok(&["run", "fem"])), ["fem"]);
    assert!(!p.path("results/modal").exists());
    assert_eq!(computed(&p.ok(&["run", "modal"])), ["modal"]);
    let forced = p.ok(&["run", "fem", "--force"]);
    assert_eq!(computed(&forced), ["fem"]);
    assert!(forced.contains("(forced)"), "{forced}");
    // Forcing fem with --downstream reaches modal, which stays fresh: fem's
    // recomputed result is identical, so nothing downstream changed. It
    // also reaches bonded, damping and duhamel, never run (the last two need response and
    // hammer first), and the report, which needs frf and modal_id.
    let down = p.ok(&["run", "fem", "--force", "--downstream"]);
    assert_eq!(
        outcomes(&down),
        [
            ("fem".into(), "computed".into()),
            ("modal".into(), "fresh".into()),
            ("bonded".into(), "computed".into()),
            ("hammer".into(), "computed".into()),
            ("response".into(), "computed".into()),
            ("frf".into(), "computed".into()),
            ("modal_id".into(), "computed".into()),
            ("damping".into(), "computed".into()),
            ("correlation".into(), "computed".into()),
            ("duhamel".into(), "computed".into()),
            ("model".into(), "computed".into()),
            ("gains".into(), "computed".into()),
            ("closed_loop".into(), "computed".into()),
            ("chain_safe".into(), "computed".into()),
            ("dynamic".into(), "computed".into()),
            ("dynamic_uncertainty".into(), "computed".into()),
            ("uncertainty".into(), "computed".into()),
            ("export".into(), "computed".into()),
            ("placement".into(), "computed".into()),
            ("validate".into(), "computed".into()),
            ("report".into(), "computed".into())
        ]
    );
    let again = p.ok(&["run", "fem", "--force", "--downstream"]);
    assert_eq!(computed(&again), ["fem"], "{again}");
}

#[test]
fn corrupted_cache_files_are_detected_and_recomputed() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let manifest = p.manifest("modal");
    let hash = manifest["value"].as_str().unwrap();
    let object = p.object(hash);
    let bytes = std::fs::read(&object).unwrap();
    p.make_writable(&object);
    std::fs::write(&object, &bytes[..bytes.len() / 2]).unwrap();
    let status = p.ok(&["status"]);
    assert!(
        has_line(
            &status,
            "modal",
            "stale: cache damaged: result does not match its hash"
        ),
        "{status}"
    );
    assert_eq!(computed(&p.ok(&["run", "all"])), ["modal"]);
    assert_eq!(
        std::fs::read(&object).unwrap(),
        bytes,
        "the object is rewritten whole"
    );

    // An edited output and a deleted published copy.
    let out = manifest["outputs"][0]["hash"].as_str().unwrap();
    let name = manifest["outputs"][0]["name"].as_str().unwrap().to_owned();
    let path = p.object(out);
    p.make_writable(&path);
    std::fs::write(&path, b"edited").unwrap();
    std::fs::remove_file(p.path("results/modal/mode_shapes.png")).unwrap();
    let status = p.ok(&["status"]);
    assert!(
        status.contains(&format!("modal/{name} does not match its hash")),
        "{status}"
    );
    assert_eq!(computed(&p.ok(&["run", "all"])), ["modal"]);
    assert!(p.path("results/modal/mode_shapes.png").exists());
    // A garbled manifest: the computation is still recorded under its key,
    // and the run publishes it again without computing.
    let key = p.manifest("fem")["key"].as_str().unwrap().to_owned();
    p.write("results/.cache/manifests/fem.json", "{ not json");
    let status = p.ok(&["status"]);
    assert!(
        has_line(
            &status,
            "fem",
            "stale: cached by an earlier run with these inputs"
        ),
        "{status}"
    );
    assert!(computed(&p.ok(&["run", "all"])).is_empty());
    assert_eq!(p.manifest("fem")["key"], key.as_str());
    // Its key's record garbled too: computed again.
    let record = format!("results/.cache/keys/{}/{}.json", &key[..2], &key[2..]);
    p.write(&record, "{ not json");
    p.write("results/.cache/manifests/fem.json", "{ not json");
    let status = p.ok(&["status"]);
    assert!(
        has_line(&status, "fem", "stale: its manifest is unreadable"),
        "{status}"
    );
    assert_eq!(computed(&p.ok(&["run", "all"])), ["fem"]);
    assert!(p.read(&record).contains(&key));
}

/// A cached run judges artifacts by their file stats (length,
/// modification time, inode), as build tools do; an edit that keeps all
/// three is found by `status --verify`, which hashes everything, and by
/// any stage that reads the object.
#[test]
fn status_verify_finds_damage_a_stat_cannot_see() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let hash = p.manifest("modal")["value"].as_str().unwrap().to_owned();
    let object = p.object(&hash);
    let mut bytes = std::fs::read(&object).unwrap();
    let when = std::fs::metadata(&object).unwrap().modified().unwrap();
    p.make_writable(&object);
    // One digit changed in place: the same length and inode.
    let digit = bytes.iter().position(u8::is_ascii_digit).unwrap();
    bytes[digit] = if bytes[digit] == b'1' { b'2' } else { b'1' };
    std::fs::write(&object, &bytes).unwrap();
    let file = std::fs::File::options().write(true).open(&object).unwrap();
    file.set_modified(when).unwrap();
    assert!(!has_line(&p.ok(&["status"]), "modal", "stale"));
    let thorough = p.ok(&["status", "--verify"]);
    assert!(
        has_line(
            &thorough,
            "modal",
            "stale: cache damaged: result does not match its hash"
        ),
        "{thorough}"
    );
}

/// A config slow enough to be caught in the middle of a stage.
fn slow(p: &Project) {
    p.edit_config("elements = 20", "elements = 1500");
    p.edit_config("solver = \"auto\"", "solver = \"dense\"\nmodes = 20");
}

#[test]
fn a_run_killed_mid_stage_leaves_nothing_trusted() {
    let p = Project::new();
    slow(&p);
    let mut child = p
        .command(&["run", "all"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let fem_done = p.path("results/.cache/manifests/fem.json");
    let deadline = Instant::now() + Duration::from_secs(60);
    while !fem_done.exists() {
        assert!(Instant::now() < deadline, "fem never finished");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(100));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !p.path("results/.cache/manifests/modal.json").exists(),
        "modal finished too fast to test"
    );
    let status = p.ok(&["status"]);
    assert!(
        has_line(&status, "fem", "fresh") && has_line(&status, "modal", "stale: never run"),
        "{status}"
    );
    // fem is trusted; modal (and whatever else had not finished) runs again.
    let rerun = computed(&p.ok(&["run", "all"]));
    assert!(
        rerun.contains(&"modal".to_owned()) && !rerun.contains(&"fem".to_owned()),
        "{rerun:?}"
    );
}

#[test]
fn a_second_run_waits_for_the_first() {
    // The test holds the results directory's lock itself, as a first run
    // would, and releases it only once the run has said it is waiting: the
    // order is observed, not assumed from a delay.
    let p = Project::new();
    let cache = p.path("results/.cache");
    std::fs::create_dir_all(&cache).unwrap();
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(cache.join("lock"))
        .unwrap();
    lock.lock().unwrap();
    let mut waiting = p
        .command(&["run", "fem"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = std::io::BufReader::new(waiting.stderr.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut line).unwrap();
    assert!(line.contains("another pipeline run is using"), "{line}");
    assert!(
        waiting.try_wait().unwrap().is_none(),
        "the run went on while the lock was held"
    );
    assert!(
        !p.path("results/.cache/manifests/fem.json").exists(),
        "the run computed while the lock was held"
    );
    drop(lock);
    let out = waiting.wait_with_output().unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(computed(&stdout), ["fem"], "{stdout}");
}

#[test]
fn clean_keeps_what_is_referenced_and_never_touches_raw_data() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    p.edit_config("figure_modes = 4", "figure_modes = 2");
    p.ok(&["run", "all"]);
    let raw_before = tree(&p.path("raw_data"));
    let out = p.ok(&["clean"]);
    assert!(
        out.starts_with("removed ") && !out.starts_with("removed 0 "),
        "{out}"
    );
    assert!(p.ok(&["status"]).lines().all(|l| l.ends_with("fresh")));
    assert!(computed(&p.ok(&["run", "all"])).is_empty());
    assert_eq!(tree(&p.path("raw_data")), raw_before);
}

/// Every file under `dir` with its bytes.
fn tree(dir: &std::path::Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        if e.file_type().unwrap().is_dir() {
            out.extend(tree(&e.path()));
        } else {
            out.push((e.path(), std::fs::read(e.path()).unwrap()));
        }
    }
    out.sort();
    out
}

#[test]
fn results_inside_raw_data_are_refused() {
    let p = Project::new();
    let r = p.run(&["--results", "raw_data/out", "run", "all"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("results_inside_raw_data", r.transcript()));
    assert!(!p.path("raw_data/out").exists());
}

#[test]
fn bad_input_at_every_entry_point_is_named() {
    let p = Project::new();
    let r = p.run(&["run", "modl"]);
    assert_eq!(r.status, 1);
    assert_eq!(
        r.stderr,
        "error: unknown stage `modl`: expected `all` or one of fem, modal, bonded, hammer, response, frf, modal_id, damping, correlation, duhamel, model, gains, closed_loop, chain_safe, dynamic, dynamic_uncertainty, uncertainty, export, placement, validate, report\n"
    );
    let r = p.run(&["--config", "configs/missing.toml", "run", "all"]);
    assert!(
        r.stderr
            .contains("config configs/missing.toml: cannot read it"),
        "{}",
        r.stderr
    );
    p.write("configs/broken.toml", "[beam\nlength_m = 1");
    let broken = p.run(&["--config", "configs/broken.toml", "status"]);
    p.edit_config("[modal]", "[modal]\nsolvr = \"dense\"");
    let typo = p.run(&["status"]);
    let both = format!("{}\n{}", broken.transcript(), typo.transcript());
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_broken_config_and_a_typo", both));
}

#[test]
fn listings_and_graph() {
    let p = Project::new();
    let [list, dag, dot] = [&["list"][..], &["dag"], &["dag", "--dot"]].map(|a| p.run(a));
    p.snapshots().bind(|| {
        insta::assert_snapshot!("list", list.transcript());
        insta::assert_snapshot!("dag", dag.transcript());
        insta::assert_snapshot!("dag_dot", dot.transcript());
    });
    let list: serde_json::Value = serde_json::from_str(&p.ok(&["list", "--json"])).unwrap();
    assert_eq!(list[1]["name"], "modal");
    assert_eq!(list[1]["upstream"][0], "fem");
    p.ok(&["run", "fem"]);
    let status: serde_json::Value = serde_json::from_str(&p.ok(&["status", "--json"])).unwrap();
    assert_eq!(status[0]["fresh"], true);
    assert_eq!(status[1]["reasons"][0], "never run");
}

/// A small hammer record: a 1 ms half-sine pulse sampled at 10 kHz.
fn hammer_csv(peak: f64) -> String {
    let mut s = String::from("time_s,force_N\n");
    for i in 0..200 {
        let t = i as f64 * 1e-4;
        let f = if (0.005..0.006).contains(&t) {
            peak * ((t - 0.005) / 0.001 * std::f64::consts::PI).sin()
        } else {
            0.0
        };
        s.push_str(&format!("{t:.4},{f:.6}\n"));
    }
    s
}

/// The entry of a stage's JSON summary for one raw file.
fn entry(json: &str, file: &str) -> serde_json::Value {
    let all: Vec<serde_json::Value> = serde_json::from_str(json).unwrap();
    all.into_iter()
        .find(|e| e["file"] == file)
        .unwrap_or_else(|| panic!("no entry for {file} in {json}"))
}

/// Adds a short record of the test's own after the shipped inventory's
/// three, so it is `hammer[3]`.
fn with_hammer_record(p: &Project) {
    p.write("raw_data/hammer/tip.csv", &hammer_csv(120.0));
    let text = p.read("configs/default.toml");
    p.write(
        "configs/default.toml",
        &format!("{text}\n[[hammer]]\nfile = \"hammer/tip.csv\"\nimpact_m = 0.33\n"),
    );
}

#[test]
fn raw_files_are_judged_by_their_bytes() {
    let p = Project::new();
    with_hammer_record(&p);
    assert_eq!(computed(&p.ok(&["run", "all"])), stages());
    assert!(
        p.path("results/duhamel/sim_hammer_tip_csv.parquet")
            .exists()
    );
    // Rewritten with the same bytes (a new modification time): nothing to do.
    std::thread::sleep(Duration::from_millis(20));
    p.write("raw_data/hammer/tip.csv", &hammer_csv(120.0));
    assert!(computed(&p.ok(&["run", "all"])).is_empty());
    // New bytes: exactly the stage that reads the file.
    p.write("raw_data/hammer/tip.csv", &hammer_csv(150.0));
    let status = p.ok(&["status"]);
    assert!(
        has_line(&status, "hammer", "stale: raw file changed: hammer/tip.csv"),
        "{status}"
    );
    assert!(has_line(&status, "modal", "fresh"), "{status}");
    assert_eq!(
        computed(&p.ok(&["run", "all"])),
        ["hammer", "duhamel", "report"]
    );
    let summary = entry(&p.read("results/hammer/records.json"), "hammer/tip.csv");
    assert_eq!(summary["samples"], 200);
    stages::assert_close!(summary["peak_force_n"].as_f64().unwrap(), 150.0, abs = 1e-6);
    // The beam's length is part of the hammer stages' params; its mesh is
    // not, and the hammer FRFs and their identification need no model.
    p.edit_config("elements = 20", "elements = 22");
    assert_eq!(
        computed(&p.ok(&["run", "all"])),
        stages_except(&["hammer", "response", "frf", "modal_id"])
    );
}

#[test]
fn mcap_recordings_written_by_the_pipeline_read_back_as_hammer_records() {
    let p = Project::new();
    with_hammer_record(&p);
    p.ok(&["run", "hammer"]);
    let from_csv = entry(&p.read("results/hammer/records.json"), "hammer/tip.csv");
    p.ok(&["convert", "raw_data/hammer/tip.csv", "tip.mcap"]);
    std::fs::rename(p.path("tip.mcap"), p.path("raw_data/hammer/tip.mcap")).unwrap();
    p.edit_config("file = \"hammer/tip.csv\"", "file = \"hammer/tip.mcap\"");
    p.ok(&["run", "hammer"]);
    let (a, b) = (
        from_csv,
        entry(&p.read("results/hammer/records.json"), "hammer/tip.mcap"),
    );
    for key in ["samples", "peak_force_n", "responses"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    stages::assert_close!(
        a["interval_s"].as_f64().unwrap(),
        b["interval_s"].as_f64().unwrap(),
        abs = 1e-12
    );
}

#[test]
fn histories_are_published_in_parquet_and_mcap_and_convert_to_the_csv_asked_for() {
    let p = Project::new();
    with_hammer_record(&p);
    p.ok(&["run", "duhamel"]);
    let sims = p.read("results/duhamel/simulations.json");
    assert_eq!(
        entry(&sims, "hammer/tip.csv")["history_files"],
        serde_json::json!([
            "sim_hammer_tip_csv.parquet",
            "modes_hammer_tip_csv.parquet",
            "sim_hammer_tip_csv.mcap"
        ])
    );
    p.ok(&[
        "convert",
        "results/duhamel/sim_hammer_tip_csv.parquet",
        "converted.csv",
    ]);
    p.edit_config("[duhamel]", "[duhamel]\nhistory_csv = true");
    p.ok(&["run", "duhamel"]);
    assert_eq!(
        p.read("converted.csv"),
        p.read("results/duhamel/sim_hammer_tip_csv.csv"),
        "the CSV convert writes is the one the stage writes"
    );
    let r = p.run(&[
        "convert",
        "results/duhamel/sim_hammer_tip_csv.parquet",
        "x.mcap",
    ]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_published_table_to_mcap", r.transcript()));
}

#[test]
fn records_longer_than_the_limit_publish_their_histories_in_parquet_only() {
    let p = Project::new();
    with_hammer_record(&p);
    // The test's record has 200 samples, the shipped ones 12,800.
    p.edit_config(
        "[duhamel]",
        "[duhamel]\ncsv_mcap_max_samples = 1000\nhistory_csv = true",
    );
    p.ok(&["run", "duhamel"]);
    let sims = p.read("results/duhamel/simulations.json");
    let short = entry(&sims, "hammer/tip.csv");
    let long = entry(&sims, "hammer/tip_impact.csv");
    assert_eq!(
        short["history_files"],
        serde_json::json!([
            "sim_hammer_tip_csv.parquet",
            "modes_hammer_tip_csv.parquet",
            "sim_hammer_tip_csv.csv",
            "modes_hammer_tip_csv.csv",
            "sim_hammer_tip_csv.mcap"
        ])
    );
    assert_eq!(
        long["history_files"],
        serde_json::json!([
            "sim_hammer_tip_impact_csv.parquet",
            "modes_hammer_tip_impact_csv.parquet"
        ])
    );
    for (summary, stem) in [(&short, "hammer_tip_csv"), (&long, "hammer_tip_impact_csv")] {
        let published: Vec<String> = std::fs::read_dir(p.path("results/duhamel"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| {
                let history = n.starts_with(&format!("sim_{stem}."))
                    || n.starts_with(&format!("modes_{stem}."));
                // A figure's forms: .png, .print.png, .svg, .pdf, .chart.json.gz.
                let figure = [".png", ".svg", ".pdf", ".chart.json.gz"]
                    .iter()
                    .any(|e| n.ends_with(e));
                history && !figure
            })
            .collect();
        let listed = summary["history_files"].as_array().unwrap();
        assert_eq!(published.len(), listed.len(), "{published:?}");
        assert!(
            listed
                .iter()
                .all(|f| published.contains(&f.as_str().unwrap().to_owned()))
        );
    }
}

#[test]
fn a_missing_raw_file_is_named() {
    let p = Project::new();
    with_hammer_record(&p);
    std::fs::remove_file(p.path("raw_data/hammer/tip.csv")).unwrap();
    let status = p.ok(&["status"]);
    assert!(
        status.contains("raw file missing: hammer/tip.csv (from `hammer[3].file`)"),
        "{status}"
    );
    let r = p.run(&["run", "hammer"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_missing_raw_file", r.transcript()));
    // Bad data in a raw file: the file, line and column.
    p.write(
        "raw_data/hammer/tip.csv",
        &hammer_csv(120.0).replacen("0.0003,", "0.0002,", 1),
    );
    let r = p.run(&["run", "hammer"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("bad_data_in_a_raw_file", r.transcript()));
}

#[test]
fn analyzer_files_of_every_format_are_ingested() {
    let p = Project::new();
    let external = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/external");
    std::fs::create_dir_all(p.path("raw_data/analyzer")).unwrap();
    std::fs::copy(
        external.join("HP35665A.DAT"),
        p.path("raw_data/analyzer/open.DAT"),
    )
    .unwrap();
    std::fs::copy(
        external.join("sample_dataset58_psd.uff"),
        p.path("raw_data/analyzer/psd.uff"),
    )
    .unwrap();
    p.write(
        "raw_data/analyzer/closed.csv",
        "freq_hz,mag_db\n10,1.5\n20,-3.0\n",
    );
    let text = p.read("configs/default.toml");
    p.write(
        "configs/default.toml",
        &format!(
            "{text}\n[[response]]\nfile = \"analyzer/open.DAT\"\nrole = \"open_loop\"\n\
             \n[[response]]\nfile = \"analyzer/psd.uff\"\nrole = \"open_loop\"\n\
             \n[[response]]\nfile = \"analyzer/closed.csv\"\nrole = \"closed_loop\"\ngain = 0.055268\n"
        ),
    );
    let run = p.ok(&["run", "response"]);
    assert_eq!(computed(&run), ["response"]);
    let summary = p.read("results/response/responses.json");
    let open = entry(&summary, "analyzer/open.DAT");
    assert_eq!(
        (&open["points"], &open["complex"]),
        (&401.into(), &true.into())
    );
    assert_eq!(entry(&summary, "analyzer/psd.uff")["points"], 3201);
    assert_eq!(entry(&summary, "analyzer/closed.csv")["gain"], 0.055268);
    let csv = p.read("results/response/analyzer_open_DAT.csv");
    assert!(
        csv.starts_with("freq_hz,re,im,mag_db\n20.0,"),
        "{}",
        &csv[..60]
    );
    // A closed-loop entry without its gain is an inventory error.
    p.edit_config("gain = 0.055268\n", "");
    let r = p.run(&["run", "response"]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("a_closed_loop_without_its_gain", r.transcript()));
}

/// Issue 41, in part: a measurement copied into the raw data is named by
/// `status` (text and JSON) until an entry reads it; the shipped study's
/// every lab file is read.
#[test]
fn status_lists_the_lab_files_no_entry_reads() {
    let p = Project::new();
    let block = "lab files no config entry reads";
    assert!(!p.ok(&["status"]).contains(block));
    let from =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/external/HP35665A.DAT");
    std::fs::copy(from, p.path("raw_data/analyzer/second.DAT")).unwrap();
    let status = p.ok(&["status"]);
    let listed =
        "  analyzer/second.DAT\n      pipeline add raw_data/analyzer/second.DAT --role open_loop";
    assert!(
        status.contains(block) && status.contains(listed),
        "{status}"
    );
    let json: serde_json::Value = serde_json::from_str(&p.ok(&["status", "--json"])).unwrap();
    let raw = json
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == "raw_data")
        .unwrap();
    assert_eq!(
        raw["reasons"],
        serde_json::json!([
            "analyzer/second.DAT: a lab file no config entry reads; `pipeline add \
             raw_data/analyzer/second.DAT --role open_loop  (or --role closed_loop --gain <g>)` \
             adds one"
        ])
    );
    // An entry that reads it takes it off the list.
    p.edit_config(
        "[[response]]\nfile = \"analyzer/open_loop_swept.dat\"",
        "[[response]]\nfile = \"analyzer/second.DAT\"\nrole = \"open_loop\"\n\n[[response]]\nfile = \"analyzer/open_loop_swept.dat\"",
    );
    assert!(!p.ok(&["status"]).contains(block));
}
