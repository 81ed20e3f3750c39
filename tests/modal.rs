//! End to end: `pipeline run modal` on the shipped config reproduces Table I
//! and draws Figure 2-4; bad parameters are refused with clear messages.

mod common;
use common::Project;

/// Table I of the paper, rad/s.
const TABLE_I: [f64; 21] = [
    72.736, 454.66, 1272.9, 2494.5, 4123.8, 6161.6, 8609.4, 11471.0, 14754.0, 18469.0, 22637.0,
    27289.0, 32473.0, 38249.0, 44684.0, 51806.0, 59513.0, 67410.0, 74640.0, 79898.0, 2.27e5,
];

#[test]
fn run_modal_writes_table_i_and_the_mode_shape_figure() {
    let p = Project::new();
    p.ok(&["run", "modal"]);
    let csv = p.read("results/modal/frequencies.csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("mode,omega_rad_s,freq_hz,analytic_rad_s")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 21);
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row[0], (i + 1) as f64);
        let tol = if i < 20 { 3e-3 } else { 1.5e-2 };
        stages::assert_close!(row[1], TABLE_I[i], rel = tol, "mode {}: {}", i + 1, row[1]);
        stages::assert_close!(
            row[2],
            row[1] / (2.0 * std::f64::consts::PI),
            abs = 1e-9 * row[2]
        );
    }
    // Mode 1 against Euler–Bernoulli theory, both columns.
    stages::assert_close!(rows[0][1], 72.5478, abs = 1e-3);
    stages::assert_close!(rows[0][3], 72.5478, abs = 1e-3);
    let png = std::fs::read(p.path("results/modal/mode_shapes.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    let curves =
        stages::output::figure::gunzip(&p.read_bytes("results/modal/mode_shapes.chart.json.gz"))
            .expect("the curves are a gzip member");
    assert!(
        curves.contains("mode 4 (397.1 Hz)"),
        "the legend names the modes"
    );
    let svg = p.read("results/modal/mode_shapes.svg");
    assert!(
        !svg.contains("<text") && svg.contains("<use href=\"#g"),
        "text as outlines"
    );
    assert!(p.path("results/modal/frequencies.parquet").exists());
    assert!(p.path("results/modal/mode_shapes.csv").exists());
    // The print forms only when asked for: drawn then, and the report
    // links them.
    assert!(!p.path("results/modal/mode_shapes.pdf").exists());
    assert!(!p.path("results/modal/mode_shapes.print.png").exists());
    p.edit_config("[figures]\nprint = false", "[figures]\nprint = true");
    p.ok(&["run", "modal"]);
    assert!(
        p.read_bytes("results/modal/mode_shapes.pdf")
            .starts_with(b"%PDF-")
    );
    let print = p.read_bytes("results/modal/mode_shapes.print.png");
    assert!(print.starts_with(b"\x89PNG\r\n\x1a\n"));
    assert_eq!(
        std::fs::read(p.path("results/modal/mode_shapes.png")).unwrap(),
        png
    );
}

#[test]
fn figures_are_byte_identical_across_runs() {
    let (a, b) = (Project::new(), Project::new());
    for p in [&a, &b] {
        p.edit_config("[figures]\nprint = false", "[figures]\nprint = true");
    }
    a.ok(&["run", "modal"]);
    b.ok(&["run", "modal"]);
    for f in [
        "mode_shapes.png",
        "mode_shapes.svg",
        "mode_shapes.print.png",
        "mode_shapes.pdf",
        "mode_shapes.chart.json.gz",
        "frequencies.parquet",
        "frequencies.csv",
    ] {
        let rel = format!("results/modal/{f}");
        assert_eq!(
            std::fs::read(a.path(&rel)).unwrap(),
            std::fs::read(b.path(&rel)).unwrap(),
            "{f}"
        );
    }
}

fn refused(edit: (&str, &str), expect: &[&str]) {
    let p = Project::new();
    p.edit_config(edit.0, edit.1);
    let r = p.run(&["run", "modal"]);
    assert_eq!(r.status, 1, "{}", r.stdout);
    for e in expect {
        assert!(r.stderr.contains(e), "stderr lacks {e:?}:\n{}", r.stderr);
    }
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    assert!(!p.path("results/modal/frequencies.csv").exists());
}

#[test]
fn bad_parameters_are_refused_by_key_and_value() {
    refused(
        ("length_m = 0.330", "length_m = -0.33"),
        &["`beam.length_m` = -0.33", "from 1e-3 to 1e2 m"],
    );
    refused(
        ("thickness_m = 0.0015494", "thickness_m = 0.0"),
        &["`beam.thickness_m` = 0"],
    );
    refused(
        (
            "youngs_modulus_pa = 6.89e10",
            "youngs_modulus_pa = -6.89e10",
        ),
        &["beam.youngs_modulus_pa"],
    );
    refused(
        ("density_kg_m3 = 2730.0", "density_kg_m3 = 0"),
        &["density_kg_m3"],
    );
    refused(
        ("elements = 20", "elements = 0"),
        &["`beam.elements` = 0", "an integer from 3", "to 3000"],
    );
    refused(
        ("tip = \"free\"", "tip = \"fre\""),
        &["configs/default.toml", "unknown variant `fre`", "clamped"],
    );
    refused(
        ("length_m = 0.330", "lenght_m = 0.330"),
        &["configs/default.toml", "unknown field `lenght_m`", "line"],
    );
    refused(
        ("[modal]", "[modal]\nmodes = 30"),
        &["`modal.modes` = 30", "21 degrees of freedom"],
    );
}

/// A clamped-free Euler–Bernoulli mode of the shipped beam: `βL`, its
/// angular frequency and its mass-normalised shape at `x`.
struct CantileverMode {
    beta: f64,
    omega: f64,
    sigma: f64,
    scale: f64,
}

impl CantileverMode {
    /// Mode `i` (0-based) of the shipped aluminium beam (`[beam]`).
    fn of(i: usize) -> CantileverMode {
        let (l, e, w, t, rho): (f64, f64, f64, f64, f64) =
            (0.330, 6.89e10, 0.0508, 0.0015494, 2730.0);
        let beta_l: f64 = [
            1.875104068711961,
            4.694091132974175,
            7.854757438237613,
            10.99554073487547,
        ][i];
        let (ei, rho_a) = (e * w * t.powi(3) / 12.0, rho * w * t);
        let beta = beta_l / l;
        let sigma = (beta_l.cosh() + beta_l.cos()) / (beta_l.sinh() + beta_l.sin());
        // ψ with ∫₀ᴸψ² = L, so φ = ψ/√(ρAL) has ∫ρAφ² = 1.
        CantileverMode {
            beta,
            omega: beta * beta * (ei / rho_a).sqrt(),
            sigma,
            scale: 1.0 / (rho_a * l).sqrt(),
        }
    }

    fn shape(&self, x: f64) -> f64 {
        let b = self.beta * x;
        self.scale * (b.cosh() - b.cos() - self.sigma * (b.sinh() - b.sin()))
    }
}

/// The accelerance between a force at `force_m` and an accelerometer at
/// `sensor_m` of the first four cantilever modes, each damped `zeta`.
fn accelerance(force_m: f64, sensor_m: f64, zeta: f64, freq_hz: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let modes: Vec<CantileverMode> = (0..4).map(CantileverMode::of).collect();
    let h: Vec<(f64, f64)> = freq_hz
        .iter()
        .map(|&f| {
            let w = 2.0 * std::f64::consts::PI * f;
            modes.iter().fold((0.0, 0.0), |(re, im), m| {
                // −ω² φφ / (ωᵢ² − ω² + 2jζωᵢω)
                let a = -w * w * m.shape(force_m) * m.shape(sensor_m);
                let (dr, di) = (m.omega * m.omega - w * w, 2.0 * zeta * m.omega * w);
                let d = dr * dr + di * di;
                (re + a * dr / d, im - a * di / d)
            })
        })
        .collect();
    (
        h.iter().map(|v| v.0).collect(),
        h.iter().map(|v| v.1).collect(),
    )
}

#[test]
fn an_analyzers_uff_frf_set_is_identified_and_correlated_with_the_model() {
    // A roving-accelerometer test on the shipped beam, saved by the
    // analyzer as one UFF file of four datasets 58 (accelerances, force
    // at the tip, accelerometer at four places). Its FRFs are the
    // Euler–Bernoulli cantilever's four lowest modes in closed form, at
    // ζ = 0.5 %, so the identification must give their frequencies and
    // the correlation pair them with the model's modes 1 to 4.
    use stages::formats::uff::{AxisInfo, Function};
    let p = Project::new();
    let freq_hz: Vec<f64> = (1..=2400).map(|k| 0.25 * k as f64).collect();
    let sensors = [0.08, 0.16, 0.24, 0.32];
    let functions: Vec<Function> = sensors
        .iter()
        .enumerate()
        .map(|(i, &at)| {
            let (re, im) = accelerance(0.32, at, 0.005, &freq_hz);
            Function {
                ids: vec![format!("accelerometer at {at} m")],
                function_type: 4,
                response: ("BEAM".into(), i as i32 + 1, 3),
                reference: ("BEAM".into(), 4, 3),
                ordinate_type: 6,
                even: true,
                abscissa: AxisInfo::plain(18, "Frequency", "Hz"),
                numerator: AxisInfo::measured(
                    stages::formats::hammer::Measures::Acceleration,
                    "Acceleration",
                    "m/s^2",
                ),
                denominator: AxisInfo::force(),
                x: freq_hz.clone(),
                re,
                im: Some(im),
                binary: false,
                si_factors: None,
                line: 0,
            }
        })
        .collect();
    std::fs::create_dir_all(p.path("raw_data/modal")).unwrap();
    std::fs::write(
        p.path("raw_data/modal/roving_accelerometer.uff"),
        stages::formats::uff::write(&functions).unwrap(),
    )
    .unwrap();
    let mut config = p.read("configs/assumed_damping.toml");
    config.push_str("\n[modal_id]\nband_hz = [2.0, 600.0]\n");
    for (i, at) in sensors.iter().enumerate() {
        config.push_str(&format!(
            "\n[[analyzer_point]]\nname = \"a{}\"\nfile = \"modal/roving_accelerometer.uff\"\n\
             trace = {i}\nexcitation_m = 0.32\nresponse_m = {at}\nmeasures = \"acceleration\"\n\
             quantity = \"m/s^2 / N\"\n",
            i + 1
        ));
    }
    p.write("configs/analyzer.toml", &config);
    p.ok(&["--config", "configs/analyzer.toml", "run", "correlation"]);
    let id: serde_json::Value =
        serde_json::from_str(&p.read("results/modal_id/summary.json")).unwrap();
    assert_eq!(id["roving"], "sensor");
    assert_eq!(id["positions_m"], serde_json::json!(sensors));
    let modes = id["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 4, "{modes:?}");
    for (i, m) in modes.iter().enumerate() {
        let want = CantileverMode::of(i).omega / (2.0 * std::f64::consts::PI);
        let (f, zeta) = (
            m["frequency_hz"].as_f64().unwrap(),
            m["damping_ratio"].as_f64().unwrap(),
        );
        stages::assert_close!(f, want, rel = 1e-6, "mode {}", i + 1);
        stages::assert_close!(zeta, 0.005, rel = 1e-4, "mode {}", i + 1);
    }
    let c: serde_json::Value =
        serde_json::from_str(&p.read("results/correlation/summary.json")).unwrap();
    for (i, pair) in c["pairs"].as_array().unwrap().iter().enumerate() {
        assert_eq!(pair["model_mode"], i + 1, "{pair}");
        let mac = pair["mac"].as_f64().unwrap();
        assert!(mac > 0.99, "mode {}: MAC {mac}", i + 1);
    }
}

/// The FRF table of `point`: (re, im) per line.
fn frf_lines(p: &Project, point: &str) -> Vec<(f64, f64)> {
    let text = p.read(&format!("results/frf/frf_{point}.csv"));
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[1], v[2])
        })
        .collect()
}

#[test]
fn a_hammer_recorded_negative_and_in_g_gives_the_frfs_it_would_in_newtons() {
    // p2's five hits rewritten as an acquisition set up with the hammer's
    // channel in g and the other sign records them: pulses near -2 g.
    // Declared with its sensitivity the FRFs are those of the record in
    // N (the sign folded into a negative sensitivity, or kept, when the
    // FRFs change sign); every hit screened as before, none a double hit.
    let p = Project::new();
    p.ok(&["run", "frf"]);
    let newtons = frf_lines(&p, "p2");
    let screened = |p: &Project| -> Vec<(bool, f64)> {
        let s: serde_json::Value =
            serde_json::from_str(&p.read("results/frf/summary.json")).unwrap();
        s[1]["screening"]
            .as_array()
            .unwrap()
            .iter()
            .map(|h| {
                (
                    h["accepted"].as_bool().unwrap(),
                    h["peak_n"].as_f64().unwrap(),
                )
            })
            .collect()
    };
    let before = screened(&p);
    const N_PER_G: f64 = 9.7;
    for k in 1..=5 {
        let file = format!("raw_data/roving/p2_hit{k}.csv");
        let text = p.read(&file);
        let mut out = String::new();
        for (i, line) in text.lines().enumerate() {
            if i == 0 {
                out.push_str(line);
            } else {
                let f: Vec<&str> = line.split(',').collect();
                let g = -f[1].parse::<f64>().unwrap() / N_PER_G;
                out.push_str(&format!("{},{g},{}", f[0], f[2]));
            }
            out.push('\n');
        }
        p.make_writable(&p.path(&file));
        p.write(&file, &out);
    }
    let entry = r#"files = ["roving/p2_hit1.csv""#;
    p.edit_config(
        entry,
        &format!(
            "force_unit = \"g\"\nforce_n_per_unit = {}\n{entry}",
            -N_PER_G
        ),
    );
    p.ok(&["run", "frf"]);
    // Each force sample is rounded twice (to g and back), so the lines
    // agree to a few ε of the largest, not bit for bit.
    let largest = newtons.iter().map(|(r, i)| r.hypot(*i)).fold(0.0, f64::max);
    let close = |a: &[(f64, f64)], sign: f64| {
        for ((r, i), (r0, i0)) in a.iter().zip(&newtons) {
            stages::assert_close!(*r, sign * r0, abs = 64.0 * f64::EPSILON * largest);
            stages::assert_close!(*i, sign * i0, abs = 64.0 * f64::EPSILON * largest);
        }
    };
    close(&frf_lines(&p, "p2"), 1.0);
    assert_eq!(
        screened(&p).iter().map(|h| h.0).collect::<Vec<_>>(),
        before.iter().map(|h| h.0).collect::<Vec<_>>()
    );
    // A positive sensitivity keeps the record's sign: the pulses are
    // negative, said so by their peaks, and the FRFs change sign.
    p.edit_config(
        &format!("force_n_per_unit = {}", -N_PER_G),
        &format!("force_n_per_unit = {N_PER_G}"),
    );
    p.ok(&["run", "frf"]);
    close(&frf_lines(&p, "p2"), -1.0);
    let negative = screened(&p);
    for ((accepted, peak), (was, peak0)) in negative.iter().zip(&before) {
        assert_eq!(accepted, was);
        stages::assert_close!(*peak, -peak0, rel = 1e-12);
    }
}

#[test]
fn a_study_with_only_analyzer_responses_is_told_why_nothing_was_identified() {
    // The loop's [[response]] measurements are not a modal test: modal_id
    // publishes nothing, and says why and what to write instead.
    let p = Project::new();
    let text = p.read("configs/default.toml");
    let responses: String = text
        .split("\n[[")
        .filter(|t| t.starts_with("response]]"))
        .map(|t| format!("\n[[{}\n", t.split("\n\n").next().unwrap()))
        .collect();
    p.write(
        "configs/config_of_responses.toml",
        &format!("[beam]\nlength_m = 0.33\n{responses}"),
    );
    let r = p.run(&[
        "--config",
        "configs/config_of_responses.toml",
        "run",
        "modal_id",
    ]);
    assert_eq!(r.status, 0, "{}", r.stderr);
    assert!(
        r.stderr
            .contains("warning: stage `modal_id`: no modal test to identify")
            && r.stderr.contains("the 8 [[response]] entries")
            && r.stderr.contains("[[analyzer_point]]"),
        "{}",
        r.stderr
    );
    let summary: serde_json::Value =
        serde_json::from_str(&p.read("results/modal_id/summary.json")).unwrap();
    assert_eq!(summary, serde_json::json!({ "points": [], "modes": [] }));
}
