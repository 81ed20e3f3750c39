//! `controllers.h` as the real-time target reads it: a C harness,
//! compiled by the system C compiler (`cc`, installed by `scripts/test`)
//! with every warning an error, includes the header, runs each dynamic
//! controller's channels (its feedthrough and parallel sections, as the
//! header's comment says) on an impulse and a step and prints every
//! static gain; the test compares them sample by sample with the
//! controllers of `controllers.json` run in direct form I here, a
//! realization other than the harness's transposed direct form II.
//!
//! A second harness closes the loop the target check models: the sampled
//! plant of `sampled_plant.json` stepped in time, every design of the
//! header in its feedback with the computation delay, an impulse at each
//! pair's drive. The z-transform of each simulated response, taken on a
//! circle outside the closed loop's poles, must be the closed loop's
//! transfer `P_d(I + z⁻ᵈK̃P_d)⁻¹` evaluated here from the same files by
//! the check's formula: a time-domain loop in C against a frequency-domain
//! model, one realization checking the other.

mod common;

use common::Project;
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, c64};
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::process::Command;

/// Samples of each response: long enough for the lightly damped poles to
/// ring a few hundred periods, short enough for rounding to stay small.
const SAMPLES: usize = 2000;

/// The C source that runs every channel of every dynamic controller and
/// prints `controller a b input n value` lines, then `gain i a b value`.
fn harness(detail: &serde_json::Value) -> String {
    let mut c = String::from(
        "#include <stdio.h>\n#include \"controllers.h\"\n\n\
         static double input(int kind, int n) { return kind == 0 ? (n == 0 ? 1.0 : 0.0) : 1.0; }\n\n\
         int main(void) {\n",
    );
    for (i, k) in detail["dynamic"].as_array().unwrap().iter().enumerate() {
        let pairs = k["controller"]["pairs"].as_u64().unwrap();
        for a in 0..pairs {
            for b in 0..pairs {
                let id = format!("beam_hinf_dynamic_{i}");
                let count = format!("BEAM_HINF_DYNAMIC_{i}_SECTIONS_{a}_{b}");
                write!(
                    c,
                    "  for (int kind = 0; kind < 2; kind++) {{\n\
                     \x20   double s1[{count} + 1] = {{0}}, s2[{count} + 1] = {{0}};\n\
                     \x20   for (int n = 0; n < {SAMPLES}; n++) {{\n\
                     \x20     double x = input(kind, n), y = {id}_d[{a}][{b}] * x;\n\
                     \x20     for (int k = 0; k < {count}; k++) {{\n\
                     \x20       const double *s = {id}_sos_{a}_{b}[k];\n\
                     \x20       double out = s[0] * x + s1[k];\n\
                     \x20       s1[k] = s[1] * x - s[4] * out + s2[k];\n\
                     \x20       s2[k] = s[2] * x - s[5] * out;\n\
                     \x20       y += out;\n\
                     \x20     }}\n\
                     \x20     printf(\"%d {a} {b} %d %d %.17g\\n\", {i}, kind, n, y);\n\
                     \x20   }}\n\
                     \x20 }}\n"
                )
                .unwrap();
            }
        }
    }
    for (i, g) in detail["static"].as_array().unwrap().iter().enumerate() {
        for (a, row) in g["gain"].as_array().unwrap().iter().enumerate() {
            for b in 0..row.as_array().unwrap().len() {
                writeln!(
                    c,
                    "  printf(\"gain {i} {a} {b} %.17g\\n\", beam_hinf_static_{i}[{a}][{b}]);"
                )
                .unwrap();
            }
        }
    }
    c + "  return 0;\n}\n"
}

/// One channel's response in direct form I: `y[n] = D x[n] + Σ sections`,
/// each `b₀x[n] + b₁x[n−1] + b₂x[n−2] − a₁y[n−1] − a₂y[n−2]`.
fn direct_form_one(d: f64, sections: &[Vec<f64>], kind: usize) -> Vec<f64> {
    let x: Vec<f64> = (0..SAMPLES)
        .map(|n| if kind == 1 || n == 0 { 1.0 } else { 0.0 })
        .collect();
    let mut total: Vec<f64> = x.iter().map(|v| d * v).collect();
    for s in sections {
        let mut y = vec![0.0; SAMPLES];
        for n in 0..SAMPLES {
            let at = |v: &[f64], k: usize| if n >= k { v[n - k] } else { 0.0 };
            y[n] = s[0] * x[n] + s[1] * at(&x, 1) + s[2] * at(&x, 2)
                - s[4] * at(&y, 1)
                - s[5] * at(&y, 2);
        }
        for (t, v) in total.iter_mut().zip(&y) {
            *t += v;
        }
    }
    total
}

/// `source` as `harness.c` in `dir` (beside the headers it includes),
/// compiled with every warning an error and run: its standard output.
fn compile_and_run(dir: &std::path::Path, source: &str) -> String {
    std::fs::write(dir.join("harness.c"), source).unwrap();
    let built = Command::new("cc")
        .current_dir(dir)
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-pedantic",
            "-Werror",
            "-O1",
        ])
        .args(["harness.c", "-o", "harness"])
        .output()
        .expect("a C compiler (`cc`; scripts/test installs gcc)");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let ran = Command::new(dir.join("harness")).output().unwrap();
    assert!(ran.status.success());
    String::from_utf8(ran.stdout).unwrap()
}

/// The shipped study's export: the project, `controllers.json`, and a
/// directory holding `controllers.h` for a harness.
fn exported() -> (Project, serde_json::Value, tempfile::TempDir) {
    let p = Project::new();
    p.ok(&["run", "export"]);
    let detail: serde_json::Value =
        serde_json::from_str(&p.read("results/export/controllers.json")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        p.path("results/export/controllers.h"),
        dir.path().join("controllers.h"),
    )
    .unwrap();
    (p, detail, dir)
}

#[test]
fn the_header_compiles_and_its_controllers_run_as_the_exported_ones() {
    let (_project, detail, dir) = exported();
    let out = compile_and_run(dir.path(), &harness(&detail));
    let mut responses = std::collections::BTreeMap::<(usize, usize, usize, usize), Vec<f64>>::new();
    let mut gains = 0;
    for line in out.lines() {
        let f: Vec<&str> = line.split(' ').collect();
        if f[0] == "gain" {
            let (i, a, b): (usize, usize, usize) = (
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
            );
            let want = detail["static"][i]["gain"][a][b].as_f64().unwrap();
            // The header's 17 digits read back as the same double.
            assert_eq!(f[4].parse::<f64>().unwrap(), want, "{line}");
            gains += 1;
            continue;
        }
        let key: Vec<usize> = f[..4].iter().map(|v| v.parse().unwrap()).collect();
        let entry = responses
            .entry((key[0], key[1], key[2], key[3]))
            .or_default();
        entry.push(f[5].parse().unwrap());
    }
    assert_eq!(gains, detail["static"].as_array().unwrap().len());
    let controllers = detail["dynamic"].as_array().unwrap();
    assert!(!controllers.is_empty());
    assert_eq!(
        responses.len(),
        controllers.len() * 2,
        "one pair, two inputs each"
    );
    for ((i, a, b, kind), got) in responses {
        let k = &controllers[i]["controller"];
        let sections: Vec<Vec<f64>> = k["sections"][a][b]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                s.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect();
        let d = k["feedthrough"][a][b].as_f64().unwrap();
        let want = direct_form_one(d, &sections, kind);
        let peak = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert_eq!(got.len(), SAMPLES);
        for (n, (g, w)) in got.iter().zip(&want).enumerate() {
            stages::assert_close!(
                g,
                w,
                abs = 1e-12 * peak,
                "controller {i} channel ({a}, {b}) input {kind} sample {n}"
            );
        }
    }
}

/// Samples of each closed-loop response (an unstable loop's stop where
/// they pass 1e100).
const LOOP_SAMPLES: usize = 3000;

/// The radius of the circle a response's z-transform is taken on: a
/// tenth above the growth the response shows, and above the unit circle
/// (near it, where the loop's margins lie), so that it lies outside every
/// closed-loop pole (an unstable design's too) and the terms past the
/// last sample `n` weigh less than about `1.1⁻ⁿ` of the transform: the transform of the simulated response is then the closed
/// loop's transfer there, to rounding, whether the loop is stable or not.
fn radius(y: &[Vec<f64>]) -> f64 {
    let size = |yn: &Vec<f64>| yn.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let early = y.iter().take(10).map(size).fold(0.0f64, f64::max);
    // From the second half on, where the largest pole's growth shows
    // through the response's rise.
    let growth = y
        .iter()
        .enumerate()
        .skip((y.len() / 2).max(10))
        .map(|(n, yn)| (size(yn) / early).powf(1.0 / n as f64))
        .fold(0.0f64, f64::max);
    1.1 * growth.max(1.0)
}

/// A JSON number or nested array as a C initializer (`{:?}` prints the
/// shortest decimal that reads back as the same double).
fn c_literal(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Array(items) => {
            let inner: Vec<String> = items.iter().map(c_literal).collect();
            format!("{{{}}}", inner.join(", "))
        }
        v => format!("{:?}", v.as_f64().unwrap()),
    }
}

/// `plant.h`: `sampled_plant.json` as C arrays.
fn plant_header(plant: &serde_json::Value) -> String {
    let nums = |v: &serde_json::Value| c_literal(v);
    let modes = plant["modes"].as_array().unwrap();
    let nf = plant["chain_output"].as_array().unwrap().len();
    let field = |name: &str| -> String {
        let rows: Vec<String> = modes.iter().map(|m| nums(&m[name])).collect();
        format!("{{{}}}", rows.join(",\n  "))
    };
    // C99 has no empty arrays: the chain's arrays have one entry more than
    // its order, and where there is no chain that entry is `empty`.
    let padded = |v: &serde_json::Value, empty: &str| {
        let items: Vec<String> = v.as_array().unwrap().iter().map(&nums).collect();
        if items.is_empty() {
            format!("{{{empty}}}")
        } else {
            format!("{{{}}}", items.join(", "))
        }
    };
    let mut h = format!(
        "#define PAIRS {}\n#define MODES {}\n#define NF {nf}\n#define DELAY {}\n",
        plant["pairs"],
        modes.len(),
        plant["delay_samples"]
    );
    let pad_rows = |name: &str, empty: &str| -> String {
        let rows: Vec<String> = modes.iter().map(|m| padded(&m[name], empty)).collect();
        format!("{{{}}}", rows.join(",\n  "))
    };
    write!(
        h,
        "static const double plant_input[MODES][PAIRS] = {};\n\
         static const double plant_step[MODES][2][2] = {};\n\
         static const double plant_held[MODES][2] = {};\n\
         static const double plant_into_chain[MODES][NF + 1][2] = {};\n\
         static const double plant_held_chain[MODES][NF + 1] = {};\n\
         static const double chain_step[NF + 1][NF + 1] = {};\n\
         static const double chain_output[NF + 1] = {};\n",
        field("input"),
        field("step"),
        field("held"),
        pad_rows("into_chain", "{0, 0}"),
        pad_rows("held_chain", "0"),
        padded(&plant["chain_step"], "{0}"),
        padded(&plant["chain_output"], "0"),
    )
    .unwrap();
    h
}

/// The C source that closes the sampled plant with every design of the
/// header, an impulse at each pair's drive, and prints
/// `design i pair n y…` lines (`design` is `static` or `dynamic`).
fn loop_harness(detail: &serde_json::Value) -> String {
    let mut c = String::from(
        "#include <stdio.h>\n#include <string.h>\n#include \"controllers.h\"\n#include \"plant.h\"\n\n\
         static double m[MODES][2], xf[PAIRS][NF + 1];\n\n\
         static void measure(double *y) {\n\
         \x20 for (int j = 0; j < PAIRS; j++) {\n\
         \x20   y[j] = 0.0;\n\
         \x20   if (NF > 0) { for (int r = 0; r < NF; r++) y[j] += chain_output[r] * xf[j][r]; }\n\
         \x20   else { for (int i = 0; i < MODES; i++) y[j] += plant_input[i][j] * m[i][1]; }\n\
         \x20 }\n}\n\n\
         static void advance(const double *u) {\n\
         \x20 double next[PAIRS][NF + 1];\n\
         \x20 for (int j = 0; j < PAIRS; j++) for (int r = 0; r < NF; r++) {\n\
         \x20   next[j][r] = 0.0;\n\
         \x20   for (int k = 0; k < NF; k++) next[j][r] += chain_step[r][k] * xf[j][k];\n\
         \x20 }\n\
         \x20 for (int i = 0; i < MODES; i++) {\n\
         \x20   double f = 0.0;\n\
         \x20   for (int j = 0; j < PAIRS; j++) f += plant_input[i][j] * u[j];\n\
         \x20   for (int r = 0; r < NF; r++) {\n\
         \x20     double into = plant_into_chain[i][r][0] * m[i][0] + plant_into_chain[i][r][1] * m[i][1] + plant_held_chain[i][r] * f;\n\
         \x20     for (int j = 0; j < PAIRS; j++) next[j][r] += plant_input[i][j] * into;\n\
         \x20   }\n\
         \x20   double m0 = plant_step[i][0][0] * m[i][0] + plant_step[i][0][1] * m[i][1] + plant_held[i][0] * f;\n\
         \x20   double m1 = plant_step[i][1][0] * m[i][0] + plant_step[i][1][1] * m[i][1] + plant_held[i][1] * f;\n\
         \x20   m[i][0] = m0;\n\
         \x20   m[i][1] = m1;\n\
         \x20 }\n\
         \x20 for (int j = 0; j < PAIRS; j++) for (int r = 0; r < NF; r++) xf[j][r] = next[j][r];\n\
         }\n\n\
         int main(void) {\n",
    );
    let run = |c: &mut String, label: &str, i: usize, feedback: &str, reset: &str| {
        write!(
            c,
            "  for (int hit = 0; hit < PAIRS; hit++) {{\n\
             \x20   double line[DELAY + 1][PAIRS];\n\
             \x20   memset(m, 0, sizeof m); memset(xf, 0, sizeof xf); memset(line, 0, sizeof line);\n\
             {reset}\
             \x20   for (int n = 0; n < {LOOP_SAMPLES}; n++) {{\n\
             \x20     double y[PAIRS], v[PAIRS], u[PAIRS];\n\
             \x20     measure(y);\n\
             \x20     int diverged = 0;\n\
             \x20     for (int j = 0; j < PAIRS; j++) diverged |= !(y[j] < 1e100 && y[j] > -1e100);\n\
             \x20     if (diverged) break;\n\
             \x20     printf(\"{label} {i} %d %d\", hit, n);\n\
             \x20     for (int j = 0; j < PAIRS; j++) printf(\" %.17g\", y[j]);\n\
             \x20     printf(\"\\n\");\n\
             {feedback}\
             \x20     memcpy(line[n % (DELAY + 1)], v, sizeof v);\n\
             \x20     for (int j = 0; j < PAIRS; j++)\n\
             \x20       u[j] = (n >= DELAY ? line[(n + 1) % (DELAY + 1)][j] : 0.0) + (n == 0 && j == hit ? 1.0 : 0.0);\n\
             \x20     advance(u);\n\
             \x20   }}\n\
             \x20 }}\n"
        )
        .unwrap();
    };
    for (i, g) in detail["static"].as_array().unwrap().iter().enumerate() {
        let pairs = g["gain"].as_array().unwrap().len();
        let mut feedback = String::new();
        for a in 0..pairs {
            writeln!(feedback, "      v[{a}] = 0.0;").unwrap();
            for b in 0..pairs {
                writeln!(
                    feedback,
                    "      v[{a}] -= beam_hinf_static_{i}[{a}][{b}] * y[{b}];"
                )
                .unwrap();
            }
        }
        run(&mut c, "static", i, &feedback, "");
    }
    for (i, k) in detail["dynamic"].as_array().unwrap().iter().enumerate() {
        let pairs = k["controller"]["pairs"].as_u64().unwrap();
        let id = format!("beam_hinf_dynamic_{i}");
        let (mut states, mut feedback) = (String::new(), String::new());
        for a in 0..pairs {
            writeln!(feedback, "      v[{a}] = 0.0;").unwrap();
            for b in 0..pairs {
                let count = format!("BEAM_HINF_DYNAMIC_{i}_SECTIONS_{a}_{b}");
                writeln!(
                    states,
                    "    double s1_{a}_{b}[{count} + 1] = {{0}}, s2_{a}_{b}[{count} + 1] = {{0}};"
                )
                .unwrap();
                write!(
                    feedback,
                    "      v[{a}] += {id}_d[{a}][{b}] * y[{b}];\n\
                     \x20     for (int k = 0; k < {count}; k++) {{\n\
                     \x20       const double *s = {id}_sos_{a}_{b}[k];\n\
                     \x20       double out = s[0] * y[{b}] + s1_{a}_{b}[k];\n\
                     \x20       s1_{a}_{b}[k] = s[1] * y[{b}] - s[4] * out + s2_{a}_{b}[k];\n\
                     \x20       s2_{a}_{b}[k] = s[2] * y[{b}] - s[5] * out;\n\
                     \x20       v[{a}] += out;\n\
                     \x20     }}\n"
                )
                .unwrap();
            }
        }
        run(&mut c, "dynamic", i, &feedback, &states);
    }
    c + "  return 0;\n}\n"
}

/// `P_d(z)` from `sampled_plant.json` by its own formula
/// (`Σᵢ bᵢbᵢᵀ c_f(zI − Φ_f)⁻¹[F(zI − Φ_m)⁻¹Γ_m + Γ_f]`), as a frequency
/// response where the harness steps it in time.
fn plant_at(plant: &serde_json::Value, z: c64) -> Mat<c64> {
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let p = plant["pairs"].as_u64().unwrap() as usize;
    let c_f: Vec<f64> = plant["chain_output"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let nf = c_f.len();
    let step_f = Mat::from_fn(nf, nf, |r, c| {
        let e = c64::new(-f(&plant["chain_step"][r][c]), 0.0);
        if r == c { e + z } else { e }
    });
    // c_f(zI − Φ_f)⁻¹ as the solution of (zI − Φ_f)ᵀ vᵀ = c_fᵀ.
    let reader = if nf == 0 {
        None
    } else {
        let rhs = Mat::from_fn(nf, 1, |r, _| c64::new(c_f[r], 0.0));
        Some(step_f.transpose().partial_piv_lu().solve(&rhs))
    };
    let mut out = Mat::<c64>::zeros(p, p);
    for m in plant["modes"].as_array().unwrap() {
        let s = |r: usize, c: usize| f(&m["step"][r][c]);
        let (a, b, c, d) = (
            z - s(0, 0),
            c64::new(-s(0, 1), 0.0),
            c64::new(-s(1, 0), 0.0),
            z - s(1, 1),
        );
        let det = a * d - b * c;
        let (h0, h1) = (f(&m["held"][0]), f(&m["held"][1]));
        let r = [(d * h0 - b * h1) / det, (a * h1 - c * h0) / det];
        let g = match &reader {
            None => r[1],
            Some(v) => (0..nf)
                .map(|k| {
                    let row = &m["into_chain"][k];
                    v[(k, 0)] * (r[0] * f(&row[0]) + r[1] * f(&row[1]) + f(&m["held_chain"][k]))
                })
                .sum(),
        };
        let input: Vec<f64> = m["input"].as_array().unwrap().iter().map(f).collect();
        for i in 0..p {
            for j in 0..p {
                out[(i, j)] += g * (input[i] * input[j]);
            }
        }
    }
    out
}

/// What closes the loop at `z`, `K̃` with `u = w − z⁻ᵈK̃ y`: `G` for a
/// gain, `−K(z)` for a controller adding `K(z) y`, from `controllers.json`.
fn feedback_at(design: &serde_json::Value, dynamic: bool, z: c64) -> Mat<c64> {
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    if !dynamic {
        let g = design["gain"].as_array().unwrap();
        return Mat::from_fn(g.len(), g.len(), |a, b| c64::new(f(&g[a][b]), 0.0));
    }
    let k = &design["controller"];
    let p = k["pairs"].as_u64().unwrap() as usize;
    let zi = z.inv();
    Mat::from_fn(p, p, |a, b| {
        let sections = k["sections"][a][b].as_array().unwrap();
        let sum: c64 = sections
            .iter()
            .map(|s| {
                assert_eq!(f(&s[3]), 1.0, "a section's a₀ is 1");
                (zi * (zi * f(&s[2]) + f(&s[1])) + f(&s[0]))
                    / (zi * (zi * f(&s[5]) + f(&s[4])) + 1.0)
            })
            .sum();
        -(sum + f(&k["feedthrough"][a][b]))
    })
}

#[test]
fn the_header_closes_the_sampled_plant_as_the_check_models_it() {
    let (p, detail, dir) = exported();
    let plant: serde_json::Value =
        serde_json::from_str(&p.read("results/export/sampled_plant.json")).unwrap();
    std::fs::write(dir.path().join("plant.h"), plant_header(&plant)).unwrap();
    let out = compile_and_run(dir.path(), &loop_harness(&detail));
    // (design kind, index, hit pair) → the measured responses y[n].
    let mut responses = std::collections::BTreeMap::<(String, usize, usize), Vec<Vec<f64>>>::new();
    for line in out.lines() {
        let f: Vec<&str> = line.split(' ').collect();
        let key = (
            f[0].to_owned(),
            f[1].parse().unwrap(),
            f[2].parse().unwrap(),
        );
        let y = f[4..].iter().map(|v| v.parse().unwrap()).collect();
        responses.entry(key).or_default().push(y);
    }
    let pairs = plant["pairs"].as_u64().unwrap() as usize;
    let delay = plant["delay_samples"].as_u64().unwrap() as i32;
    let designs =
        detail["static"].as_array().unwrap().len() + detail["dynamic"].as_array().unwrap().len();
    assert_eq!(responses.len(), designs * pairs);
    for ((kind, i, hit), y) in &responses {
        assert!(
            y.len() > 100,
            "{kind} {i}: {} samples before 1e100",
            y.len()
        );
        let design = &detail[kind.as_str()][*i];
        let r = radius(y);
        for step in 0..=8 {
            let z = c64::from_polar(r, PI * step as f64 / 8.0);
            let pd = plant_at(&plant, z);
            let k = feedback_at(design, kind == "dynamic", z);
            let mut loop_ = &k * &pd * faer::Scale(z.powi(-delay));
            for a in 0..pairs {
                loop_[(a, a)] += 1.0;
            }
            let want = &pd * loop_.partial_piv_lu().inverse();
            for out_pair in 0..pairs {
                // The transform of the response, and the sum of its terms'
                // sizes that scales its rounding (√n ε of it: the
                // probabilistic bound for a sum of n terms, Higham,
                // *Accuracy and Stability*, §4.2).
                let (mut got, mut size) = (c64::new(0.0, 0.0), 0.0);
                for (n, yn) in y.iter().enumerate() {
                    let term = z.powi(-(n as i32)) * yn[out_pair];
                    got += term;
                    size += term.norm();
                }
                let w = want[(out_pair, *hit)];
                let scale = size.max(w.norm());
                for (g, w, part) in [(got.re, w.re, "re"), (got.im, w.im, "im")] {
                    stages::assert_close!(
                        g,
                        w,
                        eps_n = (y.len() as f64).sqrt().ceil() as usize,
                        scale = scale,
                        "{kind} {i} ({}): T[{out_pair}][{hit}]({z}) {part}",
                        design["design"]
                    );
                }
            }
        }
    }
}
