//! The pipeline's UFF files as the field reads them: pyuff, the Python
//! reader labs use (installed by `scripts/test` from the Python registry
//! into a scratch virtual environment), reads every UFF file the pipeline
//! writes (the hammer FRFs of `frf`, the virtual lab's analyzer files)
//! and every layout the writer has (real and complex, single and double,
//! even and uneven, ASCII and binary). Every header field the writer
//! sets and every value must be what the project's own reader gets from
//! the same bytes, bit for bit: both parse the same decimal text, or the
//! same IEEE bytes.

mod common;

use common::Project;
use serde_json::Value;
use stages::formats::uff::{self, AxisInfo, Function};
use std::path::{Path, PathBuf};

/// pyuff's reading of `files`: file → its datasets 58.
fn read_with_pyuff(files: &[PathBuf]) -> serde_json::Map<String, Value> {
    common::run_field_reader("pyuff/read.py", files)
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Bit for bit: both readers parse the same text or bytes.
fn same_bits(what: &str, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{what}: count");
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert_eq!(
            a.to_bits(),
            b.to_bits(),
            "{what}[{k}]: {a} against pyuff's {b}"
        );
    }
}

fn same_axis(what: &str, ours: &AxisInfo, theirs: &Value, prefix: &str) {
    let field = |k: &str| &theirs[format!("{prefix}_{k}")];
    assert_eq!(field("spec_data_type"), ours.data_type, "{what}: data type");
    assert_eq!(
        field("len_unit_exp"),
        ours.exponents[0],
        "{what}: length exponent"
    );
    assert_eq!(
        field("force_unit_exp"),
        ours.exponents[1],
        "{what}: force exponent"
    );
    assert_eq!(field("axis_lab"), ours.label.as_str(), "{what}: label");
    let units = if ours.units == "NONE" {
        "NONE"
    } else {
        ours.units.as_str()
    };
    assert_eq!(field("axis_units_lab"), units, "{what}: units");
}

/// Every dataset of `file` as pyuff read it against the project's reader.
fn same_as_ours(file: &Path, theirs: &[Value]) {
    let name = file.display().to_string();
    let ours = uff::read(&name, &std::fs::read(file).unwrap()).unwrap();
    assert_eq!(ours.len(), theirs.len(), "{name}: datasets");
    for (i, (f, t)) in ours.iter().zip(theirs).enumerate() {
        let what = format!("{name}, dataset {i}");
        assert_eq!(t["func_type"], f.function_type, "{what}: function type");
        assert_eq!(t["ord_data_type"], f.ordinate_type, "{what}: ordinate type");
        assert_eq!(t["num_pts"], f.x.len(), "{what}: points");
        assert_eq!(t["abscissa_spacing"], i32::from(f.even), "{what}: spacing");
        assert_eq!(t["binary"], i32::from(f.binary), "{what}: binary");
        assert_eq!(t["rsp_ent_name"], f.response.0.as_str(), "{what}: response");
        assert_eq!(t["rsp_node"], f.response.1, "{what}: response node");
        assert_eq!(
            t["ref_ent_name"],
            f.reference.0.as_str(),
            "{what}: reference"
        );
        assert_eq!(t["id1"], f.ids[0].as_str(), "{what}: ID line 1");
        same_axis(&what, &f.abscissa, t, "abscissa");
        same_axis(&what, &f.numerator, t, "ordinate");
        same_axis(&what, &f.denominator, t, "orddenom");
        same_bits(&format!("{what}: x"), &f.x, &floats(&t["x"]));
        same_bits(&format!("{what}: re"), &f.re, &floats(&t["re"]));
        match (&f.im, &t["im"]) {
            (Some(im), v) => same_bits(&format!("{what}: im"), im, &floats(v)),
            (None, v) => assert!(v.is_null(), "{what}: pyuff found imaginary parts"),
        }
    }
}

#[test]
fn pyuff_reads_the_hammer_frfs_and_the_virtual_labs_analyzer_files() {
    let p = Project::new();
    p.ok(&["run", "frf"]);
    let mut files = Vec::new();
    for dir in ["results/frf", "raw_data/analyzer"] {
        for entry in std::fs::read_dir(p.path(dir)).unwrap().flatten() {
            if entry.path().extension().is_some_and(|e| e == "uff") {
                files.push(entry.path());
            }
        }
    }
    files.sort();
    // Four points' FRFs and the two analyzer files the virtual lab writes.
    assert_eq!(files.len(), 6, "{files:?}");
    let theirs = read_with_pyuff(&files);
    for f in &files {
        let sets = theirs[&f.display().to_string()].as_array().unwrap();
        assert!(
            !sets.is_empty(),
            "{}: pyuff found no dataset 58",
            f.display()
        );
        same_as_ours(f, sets);
    }
    // What pyuff reads of an accelerance: its specific data types.
    let frf = &theirs[&p.path("results/frf/frf_p1.uff").display().to_string()][0];
    assert_eq!(
        (
            &frf["ordinate_spec_data_type"],
            &frf["orddenom_spec_data_type"]
        ),
        (&Value::from(12), &Value::from(13)),
        "an accelerance's numerator is an acceleration (12), its denominator a force (13)"
    );
}

/// A function of every layout, with values that stress the fields:
/// negative, tiny, huge, and an abscissa step with seven digits.
fn every_layout() -> Vec<Function> {
    let n = 37;
    let x: Vec<f64> = (0..n).map(|k| 1.953125 * k as f64).collect();
    let wild = |k: usize, s: f64| {
        s * (-1.0f64).powi(k as i32) * 10f64.powi(k as i32 * 17 % 61 - 30) * 1.234567890123456
    };
    let mut out = Vec::new();
    for ordinate_type in [2, 4, 5, 6] {
        for even in [true, false] {
            for binary in [false, true] {
                let complex = ordinate_type >= 5;
                out.push(Function {
                    ids: vec![format!("type {ordinate_type} even {even} binary {binary}")],
                    function_type: 4,
                    response: ("TIP".into(), 3, 2),
                    reference: ("ROOT".into(), 1, -2),
                    ordinate_type,
                    even,
                    abscissa: AxisInfo::plain(18, "Frequency", "Hz"),
                    numerator: AxisInfo::measured(
                        stages::formats::hammer::Measures::Velocity,
                        "vibrometer",
                        "m/s",
                    ),
                    denominator: AxisInfo::force(),
                    // The uneven grid starts off zero, as a zoom does.
                    x: x.iter()
                        .map(|v| v + if even { 0.0 } else { 12.5 })
                        .collect(),
                    re: (0..n).map(|k| wild(k, 1.0)).collect(),
                    im: complex.then(|| (0..n).map(|k| wild(k + 3, -0.7)).collect()),
                    binary,
                    si_factors: None,
                    line: 0,
                });
            }
        }
    }
    out
}

#[test]
fn pyuff_reads_every_layout_the_writer_has() {
    let dir = tempfile::tempdir().unwrap();
    let functions = every_layout();
    // Each in a file of its own, and all of them in one.
    let mut files = Vec::new();
    for (i, f) in functions.iter().enumerate() {
        let path = dir.path().join(format!("layout_{i}.uff"));
        std::fs::write(&path, uff::write(std::slice::from_ref(f)).unwrap()).unwrap();
        files.push(path);
    }
    let all = dir.path().join("all.uff");
    std::fs::write(&all, uff::write(&functions).unwrap()).unwrap();
    files.push(all);
    let theirs = read_with_pyuff(&files);
    for f in &files {
        same_as_ours(f, theirs[&f.display().to_string()].as_array().unwrap());
    }
}
