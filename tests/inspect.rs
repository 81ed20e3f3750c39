//! End to end: `pipeline inspect` and `pipeline convert` on real instrument files.

mod common;
use common::Project;

fn external(p: &Project, name: &str) -> String {
    test_data(p, "external", name)
}

/// Copies `tests/data/<dir>/<name>` into the project.
fn test_data(p: &Project, dir: &str, name: &str) -> String {
    let from = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(dir)
        .join(name);
    std::fs::copy(&from, p.path(name)).unwrap();
    name.to_owned()
}

#[test]
fn inspect_shows_what_the_pipeline_will_see() {
    let p = Project::new();
    for f in [
        "HP35665A.DAT",
        "sample_dataset58_psd.uff",
        "binary8byte.uff",
        "time-history-not-all-columns-filled.uff",
        "short.lvm",
        "with_comments.lvm",
        "Digital_Input.tdms",
        "IncrementalMetaInformationExample_step6.tdms",
    ] {
        let name = external(&p, f);
        insta::assert_snapshot!(f, p.ok(&["inspect", &name]));
    }
    let mat = test_data(&p, "mat", "scipy_v7_compressed.mat");
    insta::assert_snapshot!("scipy_v7_compressed.mat", p.ok(&["inspect", &mat]));
}

#[test]
fn tdms_groups_and_mat_arrays_convert_to_tables_and_damage_is_named() {
    let p = Project::new();
    let tdms = external(&p, "Digital_Input.tdms");
    assert_eq!(
        p.ok(&["convert", "--trace", "2", &tdms, "out/level2.csv"]),
        "wrote 8 rows to out/level2.csv\n"
    );
    let csv = p.read("out/level2.csv");
    assert!(
        csv.starts_with("time_s,Dev1_port3_line7 - line 0\n0.0,0.0\n1.25,1.0\n"),
        "{csv:.120}"
    );
    let mat = test_data(&p, "mat", "scipy_v5.mat");
    assert_eq!(
        p.ok(&["convert", &mat, "out/arrays.csv"]),
        "wrote 6 rows to out/arrays.csv\n"
    );
    let csv = p.read("out/arrays.csv");
    assert!(
        csv.starts_with("time_s,force_N_1,force_N_2,force_N_3,accel_m_s2_1,"),
        "{csv:.120}"
    );
    // Cut files: the reader names the file and the byte it ran out at.
    for (name, bytes) in [
        ("cut.tdms", &p.read_bytes(&tdms)[..5000]),
        ("cut.mat", &p.read_bytes(&mat)[..700]),
    ] {
        std::fs::write(p.path(name), bytes).unwrap();
        let r = p.run(&["inspect", name]);
        assert_eq!(r.status, 1, "{}", r.stderr);
        assert!(
            r.stderr.contains(&format!("{name}, byte")) && r.stderr.contains("truncated"),
            "{}",
            r.stderr
        );
    }
}

#[test]
fn convert_writes_csv_and_parquet_and_refuses_raw_data() {
    let p = Project::new();
    let sdf = external(&p, "HP35665A.DAT");
    assert_eq!(
        p.ok(&["convert", &sdf, "out/trace.csv"]),
        "wrote 401 rows to out/trace.csv\n"
    );
    let csv = p.read("out/trace.csv");
    assert_eq!(csv.lines().count(), 402);
    assert!(csv.starts_with("freq_hz,re,im\n20.0,"), "{csv:.40}");
    p.ok(&["convert", &sdf, "out/trace.parquet"]);
    assert!(
        std::fs::read(p.path("out/trace.parquet"))
            .unwrap()
            .starts_with(b"PAR1")
    );
    let uff = external(&p, "binary8byte.uff");
    assert_eq!(
        p.ok(&["convert", &uff, "out/t.csv"]),
        "wrote 250 rows to out/t.csv\n"
    );

    // Into the raw data; a frequency response to MCAP (it has no
    // timeline); an unknown form; a trace the file does not have.
    let refused = p.transcripts(&[
        vec!["convert", &sdf, "raw_data/trace.csv"],
        vec!["convert", &sdf, "out/trace.mcap"],
        vec!["convert", &sdf, "out/trace.xlsx"],
        vec!["convert", &sdf, "out/x.csv", "--trace", "2"],
    ]);
    p.snapshots()
        .bind(|| insta::assert_snapshot!("conversions_refused", refused));
    assert!(!p.path("raw_data/trace.csv").exists());
    assert!(!p.path("out/trace.mcap").exists());
    p.write("bad.DAT", "not an SDF file");
    let r = p.run(&["inspect", "bad.DAT"]);
    assert_eq!(r.status, 1);
    assert!(
        r.stderr
            .contains("bad.DAT, byte 0: found magic bytes [6e 6f]"),
        "{}",
        r.stderr
    );
}

#[test]
fn mcap_recordings_are_inspected_and_converted_by_topic() {
    let p = Project::new();
    let shown = p.ok(&["inspect", "raw_data/hammer/mid_span_impact.mcap"]);
    assert!(shown.starts_with("MCAP: 2 topic(s)\n"), "{shown}");
    assert!(
        shown.contains("topic /force_N: 5120 messages") && shown.contains(" N\n"),
        "{shown}"
    );
    assert_eq!(
        p.ok(&[
            "convert",
            "raw_data/hammer/mid_span_impact.mcap",
            "out/h.csv"
        ]),
        "wrote 5120 rows to out/h.csv\n"
    );
    assert!(
        p.read("out/h.csv")
            .starts_with("time_s,force_N,sensor_V\n0.0,")
    );
    // A corrupt length is named with its byte, not allocated.
    let bad = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz/mcap-oversized-chunk.mcap");
    let r = p.run(&["inspect", bad.to_str().unwrap()]);
    assert!(
        r.stderr.contains("byte 43") && r.stderr.contains("lengths within their records"),
        "{}",
        r.stderr
    );
}

#[test]
fn an_unknown_extension_is_refused_naming_what_each_command_reads() {
    let p = Project::new();
    p.write("trace.xyz", "20.0,1.0\n");
    let inspect = p.run(&["inspect", "trace.xyz"]);
    let convert = p.run(&["convert", "trace.xyz", "out/trace.csv"]);
    p.snapshots().bind(|| {
        insta::assert_snapshot!("inspect_unknown_extension", inspect.transcript());
        // `convert` also reads the pipeline's Parquet tables, and says so.
        insta::assert_snapshot!("convert_unknown_extension", convert.transcript());
    });
    assert!(!p.path("out/trace.csv").exists());
}

#[test]
fn lvm_segments_convert_to_time_tables_and_a_truncated_file_is_named() {
    let p = Project::new();
    let lvm = external(&p, "short.lvm");
    assert_eq!(
        p.ok(&["convert", &lvm, "out/short.csv"]),
        "wrote 10 rows to out/short.csv\n"
    );
    let csv = p.read("out/short.csv");
    assert!(
        csv.starts_with("time_s,Excitation (Trigger),Response (Trigger)\n0.0,0.914018,1.204792\n"),
        "{csv:.120}"
    );
    let cut = external(&p, "multi_time_column.lvm");
    let r = p.run(&["inspect", &cut]);
    assert_eq!(r.status, 1);
    assert!(
        r.stderr.contains("multi_time_column.lvm") && r.stderr.contains("declares 51200 samples"),
        "{}",
        r.stderr
    );
}
