//! `controllers.h` as the real-time target reads it: a C harness,
//! compiled by the system C compiler (`cc`, installed by `scripts/test`)
//! with every warning an error, includes the header, runs each dynamic
//! controller's channels (its feedthrough and parallel sections, as the
//! header's comment says) on an impulse and a step and prints every
//! static gain; the test compares them sample by sample with the
//! controllers of `controllers.json` run in direct form I here, a
//! realization other than the harness's transposed direct form II.

mod common;

use common::Project;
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

#[test]
fn the_header_compiles_and_its_controllers_run_as_the_exported_ones() {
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
    std::fs::write(dir.path().join("harness.c"), harness(&detail)).unwrap();
    let built = Command::new("cc")
        .current_dir(dir.path())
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
    let ran = Command::new(dir.path().join("harness")).output().unwrap();
    assert!(ran.status.success());
    let out = String::from_utf8(ran.stdout).unwrap();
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
