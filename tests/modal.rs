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
    let curves = p.read("results/modal/mode_shapes.chart.json");
    assert!(
        curves.contains("mode 4 (397.1 Hz)"),
        "the legend names the modes"
    );
    let svg = p.read("results/modal/mode_shapes.svg");
    assert!(
        !svg.contains("<text") && svg.contains("<use href=\"#g"),
        "text as outlines"
    );
    assert!(
        p.read_bytes("results/modal/mode_shapes.pdf")
            .starts_with(b"%PDF-")
    );
    let print = p.read_bytes("results/modal/mode_shapes.print.png");
    assert!(print.starts_with(b"\x89PNG\r\n\x1a\n"));
    assert!(p.path("results/modal/frequencies.parquet").exists());
    assert!(p.path("results/modal/mode_shapes.csv").exists());
}

#[test]
fn figures_are_byte_identical_across_runs() {
    let (a, b) = (Project::new(), Project::new());
    a.ok(&["run", "modal"]);
    b.ok(&["run", "modal"]);
    for f in [
        "mode_shapes.png",
        "mode_shapes.svg",
        "mode_shapes.print.png",
        "mode_shapes.pdf",
        "mode_shapes.chart.json",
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
