//! The shipped raw data: the virtual lab regenerates it byte for byte, the
//! default config's inventory describes every file, and `run all` ingests
//! them all.

mod common;

use common::Project;
use std::path::Path;

/// Every file under `raw_data/` except the documentation and the truth.
fn lab_files(root: &Path) -> Vec<String> {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, root, out);
            } else {
                out.push(
                    p.strip_prefix(root)
                        .unwrap()
                        .to_string_lossy()
                        .replace('\\', "/"),
                );
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.retain(|f| f != "README.md" && !f.starts_with("virtual_lab/"));
    out.sort();
    out
}

#[test]
fn synth_reproduces_the_shipped_raw_data_byte_for_byte() {
    let p = Project::new();
    let out = p.ok(&["synth", "--check"]);
    let files = lab_files(&p.path("raw_data"));
    assert_eq!(files.len(), 20, "{files:?}");
    for f in &files {
        assert!(
            out.contains(&format!("unchanged  {f}")),
            "{f} not regenerated:\n{out}"
        );
    }
    // A changed file is reported, not silently rewritten.
    p.write("raw_data/analyzer/open_loop.csv", "freq_hz,re,im\n1,2,3\n");
    let r = p.run(&["synth", "--check"]);
    assert_eq!(r.status, 1);
    assert!(
        r.stdout.contains("DIFFERS    analyzer/open_loop.csv"),
        "{}",
        r.stdout
    );
    assert!(r.stderr.contains("1 of 20 files differ"), "{}", r.stderr);
    // Without --overwrite a differing file (it may be real data) is kept.
    let r = p.run(&["synth"]);
    assert!(
        r.stderr.contains("open_loop.csv") && r.stderr.contains("--overwrite"),
        "{}",
        r.stderr
    );
    assert_eq!(
        p.read("raw_data/analyzer/open_loop.csv"),
        "freq_hz,re,im\n1,2,3\n"
    );
    p.ok(&["synth", "--overwrite"]);
    p.ok(&["synth", "--check"]);
}

#[test]
fn the_default_inventory_describes_every_shipped_file_as_the_lab_made_it() {
    let p = Project::new();
    let config: toml::Value = toml::from_str(&p.read("configs/default.toml")).unwrap();
    let generated: toml::Value = toml::from_str(&p.ok(&["synth", "--inventory"])).unwrap();
    let mut listed = Vec::new();
    for kind in ["hammer", "response"] {
        let (ours, lab) = (
            config[kind].as_array().unwrap(),
            generated[kind].as_array().unwrap(),
        );
        assert_eq!(ours.len(), lab.len(), "{kind}");
        for (a, b) in ours.iter().zip(lab) {
            for key in ["file", "role", "impact_m", "holds"] {
                assert_eq!(a.get(key), b.get(key), "{kind} {key}");
            }
            // The applied gain, as the lab computed it (to rounding of the
            // design on another machine).
            let gain = |v: &toml::Value| v.get("gain").and_then(toml::Value::as_float);
            match (gain(a), gain(b)) {
                (Some(x), Some(y)) => stages::assert_close!(x, y, abs = 1e-12 * y, "{x} vs {y}"),
                (x, y) => assert_eq!(x, y),
            }
            let file = a["file"].as_str().unwrap().to_owned();
            if file.ends_with(".TXT") {
                listed.push(file.replace(".TXT", ".X"));
            }
            listed.push(file);
        }
    }
    // The roving test's points: the same names, places, files and channels.
    let (ours, lab) = (
        config["hammer_point"].as_array().unwrap(),
        generated["hammer_point"].as_array().unwrap(),
    );
    assert_eq!(ours.len(), lab.len());
    for (a, b) in ours.iter().zip(lab) {
        for key in ["name", "impact_m", "files", "responses"] {
            assert_eq!(a.get(key), b.get(key), "hammer_point {key}");
        }
        for f in a["files"].as_array().unwrap() {
            listed.push(f.as_str().unwrap().to_owned());
        }
    }
    listed.sort();
    assert_eq!(listed, lab_files(&p.path("raw_data")));
}

#[test]
fn run_all_ingests_every_shipped_file_into_tables_with_units() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let hammer: Vec<serde_json::Value> =
        serde_json::from_str(&p.read("results/hammer/records.json")).unwrap();
    let response: Vec<serde_json::Value> =
        serde_json::from_str(&p.read("results/response/responses.json")).unwrap();
    assert_eq!((hammer.len(), response.len()), (3, 8));
    // Each analyzer file becomes a table of its own; each hammer record's
    // samples stay in the lab's file and reach results/ with its simulation.
    let simulations: Vec<serde_json::Value> =
        serde_json::from_str(&p.read("results/duhamel/simulations.json")).unwrap();
    let tables = response
        .iter()
        .map(|e| format!("response/{}", e["table"].as_str().unwrap()))
        .chain(simulations.iter().map(|s| {
            let parquet = s["history_files"][0].as_str().unwrap();
            format!("duhamel/{}", parquet.trim_end_matches(".parquet"))
        }));
    for table in tables {
        let parquet = std::fs::read(p.path(&format!("results/{table}.parquet"))).unwrap();
        // Units travel in the Parquet key-value metadata.
        let text = String::from_utf8_lossy(&parquet);
        assert!(
            text.contains("\"freq_hz\":\"Hz\"") || text.contains("\"time_s\":\"s\""),
            "{table}"
        );
    }
    for e in &hammer {
        assert!(e["samples"].as_u64().unwrap() > 1000, "{e}");
        assert!(
            e["responses"].as_array().is_some_and(|r| !r.is_empty()),
            "{e}"
        );
    }
    let swept = response
        .iter()
        .find(|e| e["file"] == "analyzer/closed_loop_swept.dat")
        .unwrap();
    assert_eq!(
        (&swept["points"], &swept["role"]),
        (&801.into(), &"closed_loop".into())
    );
    let expwin = response
        .iter()
        .find(|e| e["file"] == "analyzer/open_loop_expwin.dat")
        .unwrap();
    assert_eq!(expwin["exponential_window_s"], 1.0);
}

#[test]
fn the_damping_fit_recovers_the_virtual_labs_rayleigh_coefficients() {
    // The truth's beam, patches, gains and chain all differ from the
    // nominal model; at the paper's 20 elements the fit (with its upper
    // residual, the default) must hold the truth's α1 and α2 inside three
    // of its standard uncertainties and α2 within 5 %. α1, which mode 1's
    // width alone sets, is off by 5.4 % (2.2 σ) there: mode 1's weight
    // under the patch is the coarse mesh's. On four times the mesh (the
    // summary's mesh check) the model is no longer the limit, and both
    // must land within 1 % of the truth.
    let p = Project::new();
    p.ok(&["run", "damping"]);
    let truth: toml::Value = toml::from_str(&p.read("raw_data/virtual_lab/truth.toml")).unwrap();
    let fit: serde_json::Value =
        serde_json::from_str(&p.read("results/damping/summary.json")).unwrap();
    let mesh = &fit["mesh_check"];
    assert_eq!(mesh["elements"], 80);
    for (key, sigma, truth_key) in [
        ("alpha1_per_s", "alpha1_sigma", "alpha1_per_s"),
        ("alpha2_s", "alpha2_sigma", "alpha2_s"),
    ] {
        let (got, sd) = (fit[key].as_f64().unwrap(), fit[sigma].as_f64().unwrap());
        let want = truth["damping"][truth_key].as_float().unwrap();
        stages::assert_close!(
            got,
            want,
            abs = 3.0 * sd,
            "{key}: {got} ± {sd} against {want}"
        );
        let fine = mesh[key].as_f64().unwrap();
        stages::assert_close!(
            fine,
            want,
            rel = 0.01,
            "{key} at 80 elements: {fine} against {want}"
        );
    }
    let a2 = fit["alpha2_s"].as_f64().unwrap();
    let a2_truth = truth["damping"]["alpha2_s"].as_float().unwrap();
    stages::assert_close!(
        a2,
        a2_truth,
        rel = 0.05,
        "alpha2_s: {a2} against {a2_truth}"
    );
    assert!(fit["converged"].as_bool().unwrap());
    assert!(fit["rms_db"].as_f64().unwrap() < 1.5, "{}", fit["rms_db"]);
    // Every σ the Monte Carlo draws is published: the per-mode stiffness
    // factors' too, one for each mode a peak was matched to.
    let modes = fit["mode_stiffness"].as_array().unwrap();
    let matched = fit["matching"]["modes"].as_array().unwrap();
    assert_eq!(
        modes.len(),
        matched.iter().filter(|m| !m.is_null()).count(),
        "{modes:?}"
    );
    for m in modes {
        let (f, s) = (m["factor"].as_f64().unwrap(), m["sigma"].as_f64().unwrap());
        assert!(
            m["mode"].as_u64().unwrap() >= 1 && f > 0.0 && s > 0.0 && s < f,
            "{m}"
        );
    }
    // The residual's share: the band within 1 dB with it, not without
    // (the coarse mesh's high modes shift the in-band anti-resonances).
    let band = fit["rms_db_band"].as_f64().unwrap();
    let modes_only = fit["rms_db_band_modes_only"].as_f64().unwrap();
    assert!(
        band <= 1.0 && modes_only > 2.0 * band,
        "{band} dB, {modes_only} dB without"
    );
    // The mesh's share: on four times the paper's 20 elements the band
    // fits better still, and the damping barely moves.
    assert!(mesh["rms_db_band"].as_f64().unwrap() < band, "{mesh}");
    stages::assert_close!(mesh["alpha2_s"].as_f64().unwrap(), a2, rel = 0.1, "{mesh}");
    assert!(p.path("results/damping/fit_magnitude.svg").exists());
    assert!(p.path("results/damping/damping_ratios.png").exists());
}

#[test]
fn simulated_hammer_tests_match_the_virtual_labs_recordings() {
    // The Duhamel simulation on the fitted model, scaled by its least-squares
    // sensitivity, against each recorded sensor voltage: the sensitivity
    // lands near the truth's and the windowed simulation beats the raw one
    // where the record is clean.
    let p = Project::new();
    p.ok(&["run", "duhamel"]);
    let truth: toml::Value = toml::from_str(&p.read("raw_data/virtual_lab/truth.toml")).unwrap();
    let volts_per_rad = truth["instrument"]["sensor_v_per_rad"].as_float().unwrap();
    let sims: serde_json::Value =
        serde_json::from_str(&p.read("results/duhamel/simulations.json")).unwrap();
    let sim = |file: &str| {
        sims.as_array()
            .unwrap()
            .iter()
            .find(|s| s["file"] == file)
            .unwrap_or_else(|| panic!("{file} not simulated"))
            .clone()
    };
    for file in ["hammer/tip_impact.csv", "hammer/mid_span_impact.mcap"] {
        let s = sim(file);
        let c = &s["comparisons"][0];
        let (scale, error) = (
            c["windowed"]["scale"].as_f64().unwrap(),
            c["windowed"]["relative_error"].as_f64().unwrap(),
        );
        stages::assert_close!(scale, volts_per_rad, rel = 0.02, "{file}: {scale} V/rad");
        assert!(error < 0.03, "{file}: {error}");
        assert_eq!(c["clipped"], 0, "{file}");
        assert!(s["second_hits"].as_array().unwrap().is_empty(), "{file}");
        assert!(s["pre_impact_rms_m"].as_f64().unwrap() > 0.0);
    }
    let clean = sim("hammer/tip_impact.csv");
    let c = &clean["comparisons"][0];
    assert!(
        c["windowed"]["relative_error"].as_f64().unwrap()
            < c["raw"]["relative_error"].as_f64().unwrap()
    );
    // The careless strike: a second hit 4.5 ms after the first, and a
    // sensor channel driven onto its rails, whose flat tops are left out.
    let double = sim("hammer/tip_impact_double_hit.csv");
    let hits = double["second_hits"].as_array().unwrap();
    assert_eq!(hits.len(), 1);
    let delay = hits[0][0].as_f64().unwrap() - double["onset_s"].as_f64().unwrap();
    stages::assert_close!(delay, 0.0045, abs = 2e-4, "{delay}");
    let c = &double["comparisons"][0];
    assert!(c["clipped"].as_u64().unwrap() > 100);
    assert!(c["windowed"]["relative_error"].as_f64().unwrap() < 0.05);
    for stem in ["force", "tip", "modes", "response_sensor_V"] {
        assert!(
            p.path(&format!("results/duhamel/{stem}_hammer_tip_impact_csv.png"))
                .exists()
        );
    }
    let inspect = p.ok(&["inspect", "results/duhamel/sim_hammer_tip_impact_csv.mcap"]);
    for topic in [
        "/force_window_N",
        "/sensor_windowed_rad",
        "/tip_m",
        "/sensor_V_simulated",
    ] {
        assert!(inspect.contains(topic), "{topic}:\n{inspect}");
    }
}

/// The columns of a published CSV table, by header name.
fn csv_columns(text: &str) -> std::collections::BTreeMap<String, Vec<f64>> {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|h| h.split(" [").next().unwrap().to_owned())
        .collect();
    let mut columns: std::collections::BTreeMap<String, Vec<f64>> =
        header.iter().map(|h| (h.clone(), Vec::new())).collect();
    for line in lines {
        for (h, v) in header.iter().zip(line.split(',')) {
            columns.get_mut(h).unwrap().push(v.parse().unwrap());
        }
    }
    columns
}

#[test]
fn the_damping_fit_from_hammer_frfs_agrees_with_the_analyzers() {
    // The roving test's four accelerances alone, fitted on the same model
    // as the analyzer's loop FRF: α1 and α2 agree within twice their
    // combined standard uncertainty (measured: 0.32 and 1.99 of it), and
    // both fits lie within 5 % of the truth. The hammer fit's own σ counts
    // the noise, not the model's error (its α2 is 2.4 % off at σ 0.3 %),
    // so the check is against the analyzer's as the issue asks, not the
    // truth's.
    let p = Project::new();
    let summary = |p: &Project| -> serde_json::Value {
        p.ok(&["run", "damping"]);
        serde_json::from_str(&p.read("results/damping/summary.json")).unwrap()
    };
    let analyzer = summary(&p);
    let hammer_frfs = ["p1", "p2", "p3", "p4"].map(|n| format!("\"{n}: accel_m_s2\""));
    p.edit_config(
        r#"measurements = ["analyzer/open_loop_swept.dat"]"#,
        &format!("measurements = [{}]", hammer_frfs.join(", ")),
    );
    let hammer = summary(&p);
    assert_eq!(hammer["files"].as_array().unwrap().len(), 4, "{hammer}");
    let truth: toml::Value = toml::from_str(&p.read("raw_data/virtual_lab/truth.toml")).unwrap();
    for (key, sigma) in [
        ("alpha1_per_s", "alpha1_sigma"),
        ("alpha2_s", "alpha2_sigma"),
    ] {
        let value = |f: &serde_json::Value| (f[key].as_f64().unwrap(), f[sigma].as_f64().unwrap());
        let ((a, sa), (h, sh)) = (value(&analyzer), value(&hammer));
        assert!(
            (a - h).abs() <= 2.0 * sa.hypot(sh),
            "{key}: analyzer {a} ± {sa}, hammer {h} ± {sh}"
        );
        let want = truth["damping"][key].as_float().unwrap();
        stages::assert_close!(h, want, rel = 0.05, "{key}: hammer {h}, truth {want}");
    }
    // Calibrated sensors on a model whose mass is 1 % off the truth's: the
    // hammer gain is near 1, and the loop gain, not seen, is not fitted.
    let gain = hammer["hammer_gain"].as_f64().unwrap();
    stages::assert_close!(gain, 1.0, rel = 0.02, "{hammer}");
    assert_eq!(hammer["gain_sigma"], 0.0);
    assert!(hammer["converged"].as_bool().unwrap());
}

#[test]
fn the_identified_modes_pair_with_the_models_by_shape() {
    // The roving test's four identified modes against the nominal model
    // (20 elements, the truth's 240): each pairs with its own mode, the
    // shapes' MAC over the four points above 0.999 (measured: 0.99984 and
    // up), every other entry of the matrix below 0.7 (mode 5, above the
    // band, is the nearest: 0.65), and the fit's frequency within 0.1 %.
    let p = Project::new();
    p.ok(&["run", "correlation"]);
    let c: serde_json::Value =
        serde_json::from_str(&p.read("results/correlation/summary.json")).unwrap();
    let pairs = c["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 4, "{c}");
    for (i, pair) in pairs.iter().enumerate() {
        assert_eq!(pair["model_mode"], i + 1, "{pair}");
        assert!(pair["mac"].as_f64().unwrap() > 0.999, "{pair}");
        let (found, fitted) = (
            pair["frequency_hz"].as_f64().unwrap(),
            pair["fitted_hz"].as_f64().unwrap(),
        );
        stages::assert_close!(fitted, found, rel = 1e-3, "{pair}");
    }
    let mac = c["mac"].as_array().unwrap();
    for (i, row) in mac.iter().enumerate() {
        for (j, v) in row.as_array().unwrap().iter().enumerate() {
            if i != j {
                assert!(v.as_f64().unwrap() < 0.7, "MAC[{i}][{j}] = {v}");
            }
        }
    }
    assert!(p.path("results/correlation/mac.svg").exists());
    assert!(p.path("results/correlation/mode_pairs.csv").exists());
}

#[test]
fn the_roving_tests_frfs_and_modes_match_the_truth() {
    let p = Project::new();
    let out = p.run(&["run", "modal_id"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    // Screening caught the bounce and the overload, and only those.
    assert!(
        out.stderr
            .contains("p2: roving/p2_hit3.csv left out of the average (double hit")
    );
    assert!(out.stderr.contains(
        "p3: roving/p3.tdms (group \"hit 2\") left out of the average (response overload"
    ));
    assert_eq!(out.stderr.matches("left out").count(), 2, "{}", out.stderr);
    let truth: stages::lab::virtual_lab::Truth =
        toml::from_str(&p.read("raw_data/virtual_lab/truth.toml")).unwrap();
    let exact = stages::lab::virtual_lab::roving_truth(&truth)
        .unwrap()
        .unwrap();

    // Identified modes: frequencies within 0.1 %, damping within 5 %, the
    // exponential window's share taken out.
    let summary: serde_json::Value =
        serde_json::from_str(&p.read("results/modal_id/summary.json")).unwrap();
    common::assert_modes_match(&summary, &exact.beam.modes, 600.0);

    // H1 at every point within its coherence-predicted error of the exact
    // accelerance at jω + 1/τ: the 95 %
    // confidence circle holds the truth at 90 % of the lines at least
    // (neighbouring lines of windowed records are not independent, so the
    // share scatters more than 1200 independent lines' would).
    let frf: serde_json::Value = serde_json::from_str(&p.read("results/frf/summary.json")).unwrap();
    for (k, point) in frf.as_array().unwrap().iter().enumerate() {
        let name = point["point"].as_str().unwrap();
        let averages = point["accepted"].as_u64().unwrap() as usize;
        let c = csv_columns(&p.read(&format!("results/frf/frf_{name}.csv")));
        let (mut inside, mut lines, mut radii) = (0, 0, Vec::new());
        let (re, im) = (&c["accel_m_s2_re"], &c["accel_m_s2_im"]);
        let gamma2 = &c["accel_m_s2_coherence"];
        for (i, &f) in c["freq_hz"].iter().enumerate().skip(1) {
            let s = faer::c64::new(1.0 / 0.25, 2.0 * std::f64::consts::PI * f);
            let want = exact.accelerance(k, s).unwrap();
            let got = faer::c64::new(re[i], im[i]);
            let radius = stages::hammer::spectra::confidence_radius(gamma2[i], averages, 0.05);
            inside += usize::from((got - want).norm() <= radius * got.norm());
            radii.push(radius);
            lines += 1;
        }
        let share = inside as f64 / lines as f64;
        // And the prediction is not vacuous: the circles are small.
        radii.sort_by(f64::total_cmp);
        let median = radii[radii.len() / 2];
        assert!(
            share >= 0.9 && median < 1e-2,
            "{name}: {share} of {lines} lines, median radius {median}"
        );
    }
}

#[test]
fn the_fitted_loop_matches_every_analyzer_measurement_over_the_band() {
    // The validation closes the fitted loop (modes and the fit's upper
    // residual) by the applied gain: at the paper's 20 elements it must
    // match every shipped measurement, open and closed loop, swept, FFT
    // and zoom, within 1 dB RMS over the whole band, not only at the peaks.
    let p = Project::new();
    p.ok(&["run", "validate"]);
    let v: serde_json::Value =
        serde_json::from_str(&p.read("results/validate/summary.json")).unwrap();
    let measurements = v.as_array().unwrap();
    assert!(measurements.len() >= 8, "{v}");
    for m in measurements {
        let rms = m["rms_db"].as_f64().unwrap();
        assert!(rms <= 1.0, "{}: {rms} dB over the band", m["file"]);
    }
}
