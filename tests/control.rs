//! The static H∞ stages end to end on the shipped data: the exported model
//! reproduces the bound, every design sits under its bound, the chain check
//! and the placement sweep are written, and two pairs give a 2×2 gain.

mod common;

use common::Project;

/// A `.npy` file of `f8` values: its shape and values, row-major.
fn npy(bytes: &[u8]) -> (usize, usize, Vec<f64>) {
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
    assert!(header.contains("'descr': '<f8'") && header.contains("'fortran_order': False"));
    let shape: Vec<usize> = header
        .split("'shape': (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .split(',')
        .filter_map(|v| v.trim().parse().ok())
        .collect();
    let values = bytes[10 + len..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (shape[0], shape[1], values)
}

#[test]
fn designs_sit_under_their_bounds_and_the_exported_model_reproduces_them() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let csv = p.read("results/gains/gains.csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("gamma,gain,bound,true_norm,peak_rad_s"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 5, "the paper's four γ and the 20 % reduction");
    for r in &rows {
        let (gamma, gain, bound, norm) = (r[0], r[1], r[2], r[3]);
        assert!(gain >= 0.0 && norm <= bound * (1.0 + 1e-9), "{r:?}");
        if gain > 0.0 {
            stages::assert_close!(bound, gamma, rel = 1e-9, "{r:?}");
        }
    }
    // The paper's γ = 0.1: the true norm just under the bound (0.099105
    // against 0.1 in the paper).
    let tight = rows.iter().find(|r| r[0] == 0.1).unwrap();
    assert!(tight[3] / tight[2] > 0.98, "{tight:?}");

    // The same rows under `gains` in results/summary.json.
    let summary: serde_json::Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    let listed = summary["gains"].as_array().unwrap();
    assert_eq!(listed.len(), rows.len());
    for (row, entry) in rows.iter().zip(listed) {
        for (k, key) in ["gamma", "gain", "bound", "true_norm", "peak_rad_s"]
            .iter()
            .enumerate()
        {
            let v = entry[key].as_f64().unwrap();
            stages::assert_close!(v, row[k], abs = 1e-12 * v.abs().max(1.0), "{key}");
        }
    }

    // γ0 = λmax(B0ᵀ D⁻¹ B0) from the exported matrices alone.
    let read = |f: &str| npy(&std::fs::read(p.path(&format!("results/model/{f}"))).unwrap());
    let (n, one, d) = read("D_diag.npy");
    let (nb, pairs, b0) = read("B0.npy");
    let (nk, _, k) = read("K_diag.npy");
    assert_eq!((one, nb, nk, pairs), (1, n, n, 1));
    assert!(
        k.windows(2).all(|w| w[0] < w[1]),
        "K's diagonal is ω², rising"
    );
    let gamma0: f64 = (0..n).map(|i| b0[i] * b0[i] / d[i]).sum();
    let gains: serde_json::Value =
        serde_json::from_str(&p.read("results/gains/gains.json")).unwrap();
    let bound = gains["open_loop"]["bound"].as_f64().unwrap();
    stages::assert_close!(gamma0, bound, rel = 1e-12, "{gamma0} vs {bound}");
    let listed = summary["model"]["open_loop_bound"].as_f64().unwrap();
    stages::assert_close!(listed, bound, rel = 1e-12, "{listed} vs {bound}");
    assert_eq!(summary["schema"], 2);
    let mat = std::fs::read(p.path("results/model/model.mat")).unwrap();
    assert!(mat.starts_with(b"MATLAB 5.0 MAT-file"));

    // Through the real chain every design has a verdict, and a chain-safe
    // rescaling that keeps the default margins (6 dB, 30°) at a lower norm
    // than the open loop's there.
    let checks: serde_json::Value =
        serde_json::from_str(&p.read("results/closed_loop/summary.json")).unwrap();
    assert_eq!(checks, summary["closed_loop"]);
    let rescaled: serde_json::Value =
        serde_json::from_str(&p.read("results/chain_safe/summary.json")).unwrap();
    assert_eq!(rescaled, summary["chain_safe"]);
    let rescaled = rescaled["designs"].as_array().unwrap();
    assert_eq!(rescaled.len(), checks.as_array().unwrap().len());
    for (c, r) in checks.as_array().unwrap().iter().zip(rescaled) {
        let chain = &c["through_chain"];
        let stable = chain["stable"].as_bool().unwrap();
        assert_eq!(stable, chain["true_norm"].is_object(), "{c}");
        assert!(
            stable || chain["gain_margin"].as_f64().unwrap() < 1.0,
            "{c}"
        );
        let safe = &r["chain_safe"];
        assert!(
            safe["gain_margin"]
                .as_f64()
                .is_none_or(|m| m >= 2.0 * (1.0 - 1e-3)),
            "{c}"
        );
        assert!(
            safe["phase_margin_deg"]
                .as_f64()
                .is_none_or(|m| m >= 30.0 - 1e-3),
            "{c}"
        );
        assert!(safe["reduction"].as_f64().unwrap() > 0.0, "{c}");
    }
    for f in [
        "results/closed_loop/closed_loop_gamma_0p1.png",
        "results/closed_loop/closed_loops.svg",
        "results/closed_loop/responses.parquet",
        "results/chain_safe/chain_trade_off.svg",
        "results/placement/gramian_trace.png",
        "results/placement/placement_measures.svg",
        "results/placement/placement.csv",
    ] {
        assert!(p.path(f).exists(), "{f}");
    }
    // Figure 4-1 by the displacement trace: the root pair best, the next
    // local maximum where the paper put its second pair (0.1304 m).
    let placement: serde_json::Value =
        serde_json::from_str(&p.read("results/placement/placement.json")).unwrap();
    assert_eq!(placement["measure"], "displacement");
    let peaks = placement["peaks"].as_array().unwrap();
    let centre = |k: usize| peaks[k]["centre_m"].as_f64().unwrap();
    assert!(
        centre(0) < 0.024 && (centre(1) - 0.1304).abs() < 5e-3,
        "{placement}"
    );
    assert!(
        placement["second_pair"]["centre_m"].as_f64().is_some(),
        "{placement}"
    );
}

#[test]
fn a_second_pair_gives_a_two_by_two_gain() {
    // The paper's second collocated pair, centred at 0.1304 m.
    let p = Project::new();
    p.edit_config(
        "[[piezo.pairs]]\nstart_m = 0.0\nlength_m = 0.046\n",
        "[[piezo.pairs]]\nstart_m = 0.0\nlength_m = 0.046\n\n[[piezo.pairs]]\nstart_m = 0.1074\nlength_m = 0.046\n",
    );
    p.ok(&["run", "gains"]);
    let gains: serde_json::Value =
        serde_json::from_str(&p.read("results/gains/gains.json")).unwrap();
    for d in gains["designs"].as_array().unwrap() {
        let g = d["gain"].as_array().unwrap();
        assert_eq!(g.len(), 2, "{d}");
        assert_eq!(g[0].as_array().unwrap().len(), 2);
        // Symmetric, and the closed loop meets its bound.
        stages::assert_close!(
            g[0][1].as_f64().unwrap(),
            g[1][0].as_f64().unwrap(),
            abs = 1e-12
        );
        assert!(d["true_norm"].as_f64().unwrap() <= d["bound"].as_f64().unwrap() * (1.0 + 1e-9));
    }
    let (_, pairs, _) = npy(&std::fs::read(p.path("results/model/B0.npy")).unwrap());
    assert_eq!(pairs, 2);
}

/// At the paper's Table II mesh the fit used to release the upper
/// residual with the modes: it cancelled mode 12, whose factor ran off
/// the band to e³², and the loops' realization reached ‖A‖ ≈ 1e17 (the
/// reference norm lost four digits, a spurious unstable pole, the Monte
/// Carlo's winding failed at 0 Hz).
#[test]
fn the_papers_120_element_mesh_fits_its_modes_and_runs_the_monte_carlo() {
    let p = Project::new();
    p.edit_config("elements = 20", "elements = 120");
    p.ok(&["run", "uncertainty"]);
    let fit: serde_json::Value =
        serde_json::from_str(&p.read("results/damping/summary.json")).unwrap();
    assert!(
        fit["rms_db_band"].as_f64().unwrap() < 0.5,
        "{}",
        fit["rms_db_band"]
    );
    for m in fit["mode_stiffness"].as_array().unwrap() {
        let factor = m["factor"].as_f64().unwrap();
        assert!((factor - 1.0).abs() < 0.05, "{m}");
    }
    let gains: serde_json::Value =
        serde_json::from_str(&p.read("results/gains/gains.json")).unwrap();
    for d in gains["designs"].as_array().unwrap() {
        let (fast, reference) = (d["true_norm"].as_f64().unwrap(), &d["reference_norm"]);
        stages::assert_close!(fast, reference.as_f64().unwrap(), rel = 1e-6);
    }
}

#[test]
fn bench_prints_tables_ii_and_iii_with_agreeing_norms() {
    let p = Project::new();
    let out = p.ok(&["bench"]);
    assert!(
        out.contains("Table II") && out.contains("Table III"),
        "{out}"
    );
    let value = |label: &str| -> f64 {
        let line = out
            .lines()
            .find(|l| l.contains(label))
            .unwrap_or_else(|| panic!("{label}:\n{out}"));
        line.split_whitespace().last().unwrap().parse().unwrap()
    };
    let (reference, fast, bound) = (
        value("true norm, reference"),
        value("true norm, fast"),
        value("analytical bound"),
    );
    stages::assert_close!(fast, reference, rel = 1e-6, "{out}");
    assert!(fast < bound, "{out}");
    // The rows under the `elements` header that follows `title`.
    let rows = |title: &str| -> Vec<Vec<f64>> {
        out.lines()
            .skip_while(|l| !l.contains(title))
            .skip_while(|l| !l.trim_start().starts_with("elements"))
            .skip(1)
            .take_while(|l| !l.trim().is_empty())
            .map(|l| {
                // Numbers, leaving out times (a number followed by its unit).
                let cells: Vec<&str> = l.split_whitespace().collect();
                let is_time = |i: usize| matches!(cells.get(i + 1), Some(&("s" | "ms" | "µs")));
                cells
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| !is_time(i))
                    .filter_map(|(_, c)| c.parse().ok())
                    .collect()
            })
            .collect()
    };
    let statics = rows("Table III: static");
    let dynamics = rows("Table III: the dynamic");
    assert_eq!((statics.len(), dynamics.len()), (3, 3), "{out}");
    for (s, d) in statics.iter().zip(&dynamics) {
        // static: elements, modes, γ, gain, true norm (times are not numbers);
        // dynamic: elements, kept, ‖G − G_r‖∞, true norm, ×static, γ*.
        let (elements, gamma, static_norm) = (s[0], s[2], s[4]);
        assert_eq!((d[0], d[1]), (elements, 20.0), "{out}");
        let (dropped, dynamic_norm, star) = (d[2], d[3], d[5]);
        assert!(static_norm <= gamma, "{out}");
        // As in the paper's Table III, the dynamic controller does better
        // than the static gain for the same γ, and its optimum lies lower.
        assert!(dynamic_norm < static_norm && star < gamma, "{out}");
        assert!(dropped >= 0.0 && dropped < 0.2 * gamma / 0.5, "{out}");
    }
}

#[test]
fn the_dynamic_controller_beats_the_static_gain_on_the_full_model() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let s: serde_json::Value =
        serde_json::from_str(&p.read("results/dynamic/summary.json")).unwrap();
    let f = |path: &[&str]| {
        path.iter()
            .fold(&s, |v, k| &v[*k])
            .as_f64()
            .unwrap_or_else(|| panic!("{path:?} in {s}"))
    };
    let gamma = f(&["gamma"]);
    let (static_norm, dynamic_norm, star) = (
        f(&["static", "true_norm"]),
        f(&["dynamic", "true_norm"]),
        f(&["gamma_star"]),
    );
    assert!(dynamic_norm < static_norm && static_norm < gamma, "{s}");
    // The reported optimum is designed 1 % above γ* (`optimal_margin`).
    let above = f(&["optimal", "gamma"]);
    stages::assert_close!(above, 1.01 * star, rel = 1e-15);
    assert!(star < gamma && f(&["optimal", "true_norm"]) < above, "{s}");
    assert!(f(&["optimal", "conditioning"]) >= 1.0, "{s}");
    assert_eq!(s["dynamic"]["spillover_excluded"], true, "{s}");
    // Every design is also checked through the shipped config's sensor
    // chain, like the static gains.
    for d in ["static", "dynamic", "optimal"] {
        assert!(s[d]["through_chain"]["stable"].is_boolean(), "{d}: {s}");
    }
    // `"auto"`: 4 and 8 modes leave spillover possible, 16 rule it out.
    assert_eq!(
        (f(&["design_modes"]), &s["requested_modes"]),
        (16.0, &serde_json::Value::Null)
    );
    assert_eq!(s["optimal"]["spillover_excluded"], true, "{s}");
    // Figure 8-4's curves peak at the certified norms: the grid holds each
    // peak, so the CSV's maximum is the summary's norm in dB.
    let csv = p.read("results/dynamic/dynamic_comparison.csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("freq_hz,open_loop_db,static_db,dynamic_db,dynamic_optimal_db")
    );
    let mut top = [f64::MIN; 4];
    for l in lines {
        for (t, v) in top.iter_mut().zip(l.split(',').skip(1)) {
            *t = t.max(v.parse().unwrap());
        }
    }
    for (t, n) in top[1..]
        .iter()
        .zip([static_norm, dynamic_norm, f(&["optimal", "true_norm"])])
    {
        stages::assert_close!(t, 20.0 * n.log10(), abs = 1e-6, "{t} dB against {n}");
    }
    let mat = std::fs::read(p.path("results/dynamic/controller.mat")).unwrap();
    assert!(mat.starts_with(b"MATLAB 5.0 MAT-file"));
    let report = p.read("results/report/report.md");
    // Timings are `pipeline bench`'s, so that the report is reproducible.
    assert!(
        report.contains("Figure 8-4")
            && report.contains("`pipeline bench` times Tables II and III")
    );

    // Switched off, the stage records that and the report says so.
    p.edit_config("[dynamic]\nenabled = true", "[dynamic]\nenabled = false");
    p.ok(&["run", "all"]);
    let s: serde_json::Value =
        serde_json::from_str(&p.read("results/dynamic/summary.json")).unwrap();
    assert_eq!(s, serde_json::json!({ "enabled": false }));
    assert!(
        p.read("results/report/report.md")
            .contains("dynamic.enabled = false")
    );
    // A γ the dynamic design cannot reach names the key and the optimum.
    p.edit_config(
        "enabled = false\nreduction = 0.5",
        "enabled = true\ngamma = 0.01",
    );
    let r = p.run(&["run", "dynamic"]);
    assert_ne!(r.status, 0, "{}", r.stdout);
    assert!(
        r.stderr.contains("dynamic.gamma") && r.stderr.contains("γ*"),
        "{}",
        r.stderr
    );
}

/// Issue 18: a design before any measurement. The shipped lab-less config
/// runs from an empty raw-data directory through every stage, the damping
/// it assumes is the model's, and its gains meet their reductions.
#[test]
fn a_config_with_no_lab_files_designs_on_assumed_damping() {
    let p = Project::new();
    std::fs::remove_dir_all(p.path("raw_data")).unwrap();
    std::fs::create_dir(p.path("raw_data")).unwrap();
    let args = ["--config", "configs/assumed_damping.toml", "run", "all"];
    let computed = common::computed(&p.ok(&args));
    for stage in ["model", "gains", "closed_loop", "dynamic", "report"] {
        assert!(computed.iter().any(|s| s == stage), "{stage}: {computed:?}");
    }
    let summary: serde_json::Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    assert_eq!(summary["damping"]["fitted"], false);
    // Rayleigh damping as stated, on the model's frequencies.
    let model = &summary["model"];
    let (f, z) = (&model["frequencies_hz"], &model["damping_ratios"]);
    for i in 0..model["modes"].as_u64().unwrap() as usize {
        let w = std::f64::consts::TAU * f[i].as_f64().unwrap();
        let rayleigh = 1.5 / (2.0 * w) + 2e-6 * w / 2.0;
        let zeta = z[i].as_f64().unwrap();
        assert!(
            (zeta / rayleigh - 1.0).abs() < 1e-12,
            "mode {i}: {zeta} against {rayleigh}"
        );
    }
    let rows = summary["gains"].as_array().unwrap();
    let open = rows[0]["gamma"].as_f64().unwrap() / 0.8;
    for (row, reduction) in rows.iter().zip([0.2, 0.5, 0.8]) {
        let gamma = row["gamma"].as_f64().unwrap();
        stages::assert_close!(gamma, (1.0 - reduction) * open, rel = 1e-12);
        assert!(row["true_norm"].as_f64().unwrap() <= gamma);
    }
    assert!(
        summary["dynamic"]["optimal"].is_object(),
        "{}",
        summary["dynamic"]
    );
    let report = p.read("results/report/report.md");
    assert!(report.contains("designed on assumed damping"), "{report}");
    assert!(!report.contains("## Hammer tests"));
}

/// Issue 37: every design handed out is checked on the sampled loop, the
/// paper's case included. On the shipped study the optimum keeps about
/// 10° of phase margin there (the old delay proxy read 66°, the exact check
/// with a single prewarp at the crossover 7°), the paper's optimum
/// is unstable through the chain (the dynamic stage forwarded only the
/// configured comparison's warnings, so `--strict` passed a study whose
/// only unstable design was that one), and the glance marks both;
/// `--strict` fails on either.
#[test]
fn every_design_is_checked_on_the_target_and_the_paper_case_warns() {
    let p = Project::new();
    let r = p.run(&["run", "export"]);
    assert_eq!(r.status, 0, "{}", r.stderr);
    assert!(
        r.stderr.contains(
            "warning: stage `dynamic`: the paper's case (γ = 1.5, ρ = ε = 0.05 of the open \
             loop's norm): the optimal dynamic controller"
        ),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains(
            "warning: stage `export`: paper's case, dynamic, optimal is unstable on the target at \
             20000 Hz (export.sample_rate_hz) with 1 sample(s) of computation delay"
        ),
        "{}",
        r.stderr
    );
    // Whichever stage warns, `--strict` fails on it, from the cache too.
    let strict = p.run(&["run", "export", "--strict"]);
    assert_ne!(strict.status, 0, "{}", strict.stderr);
    for warned in [
        "`dynamic`: the paper's case",
        "`export`: paper's case, dynamic, optimal is unstable on the target",
    ] {
        assert!(
            strict.stderr.contains(warned),
            "--strict does not name {warned}: {}",
            strict.stderr
        );
    }
    let s: serde_json::Value =
        serde_json::from_str(&p.read("results/export/summary.json")).unwrap();
    let on_target = |design: &str| {
        let all = s["gains"].as_array().unwrap().iter();
        let all = all.chain(s["dynamic"].as_array().unwrap());
        let found = all.clone().find(|d| d["design"] == design);
        found.unwrap_or_else(|| panic!("{design} in {s}"))["target"].clone()
    };
    let optimal = on_target("dynamic, optimal");
    assert_eq!(optimal["stable"], true, "{optimal}");
    let pm = optimal["phase_margin_deg"].as_f64().unwrap();
    assert!(
        (0.0..30.0).contains(&pm),
        "short of the required 30°: {optimal}"
    );
    assert!(
        r.stderr
            .contains("warning: stage `export`: dynamic, optimal keeps a gain margin of"),
        "{}",
        r.stderr
    );
    // A static gain that feeds back is checked there too: γ = 1.5's is
    // unstable once sampled with a sample of delay.
    assert_eq!(on_target("static, γ = 1.5")["stable"], false, "{s}");
    assert_eq!(s["delay_samples"], 1, "{s}");
    // Without the delay the same gain margins grow: the delay is in the loop.
    let central = on_target("dynamic, central")["gain_margin"]
        .as_f64()
        .unwrap();
    p.edit_config("delay_samples = 1", "delay_samples = 0");
    p.ok(&["run", "export"]);
    let s: serde_json::Value =
        serde_json::from_str(&p.read("results/export/summary.json")).unwrap();
    let without = s["dynamic"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["design"] == "dynamic, central");
    let without = without.unwrap()["target"]["gain_margin"].as_f64().unwrap();
    assert!(without > central, "{without} against {central}");
}

/// The glance says which designs keep their margins on the target.
#[test]
fn the_glance_marks_designs_short_on_the_target() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let html = p.read("results/report/index.html");
    assert!(html.contains("on the target"), "no column");
    assert!(
        html.contains("SHORT of the required margins"),
        "no design marked short"
    );
    assert!(
        html.contains("UNSTABLE (4 poles outside the unit circle)"),
        "no unstable design"
    );
}

/// Issue 37: the chain-safe gain of the shipped study keeps a gain
/// margin of only 1.55 on the target (one sample of delay); its
/// target-safe rescaling keeps the required margins there, is in the
/// header and the summary (with its factor on the chain-safe gain), and
/// has its own row in the glance, marked stable.
#[test]
fn the_target_safe_gain_keeps_the_required_margins_on_the_target() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let s: serde_json::Value =
        serde_json::from_str(&p.read("results/export/summary.json")).unwrap();
    let gains = s["gains"].as_array().unwrap();
    let rescaled: Vec<_> = gains.iter().filter(|g| !g["rescales"].is_null()).collect();
    assert!(!rescaled.is_empty(), "{s}");
    for g in rescaled {
        let (name, t) = (g["design"].as_str().unwrap(), &g["target"]);
        assert!(name.starts_with("target-safe, for "), "{g}");
        let from = g["rescales"]["design"].as_str().unwrap();
        assert!(gains.iter().any(|c| c["design"] == from), "{from} in {s}");
        let scale = g["rescales"]["scale"].as_f64().unwrap();
        assert!(
            scale > 0.0 && scale < 1.0,
            "a shorter gain than the chain-safe: {g}"
        );
        assert_eq!(t["stable"], true, "{g}");
        assert!(
            t["gain_margin"].as_f64().unwrap() >= 2.0 * (1.0 - 1e-3),
            "{g}"
        );
        assert!(
            t["phase_margin_deg"]
                .as_f64()
                .is_none_or(|pm| pm >= 30.0 - 1e-3),
            "{g}"
        );
        assert!(
            p.read("results/export/controllers.h")
                .contains(&format!("/* {name}"))
        );
    }
    let report = p.read("results/report/report.md");
    assert!(
        report.contains("| target-safe: the chain-safe gain × "),
        "{report}"
    );
}
