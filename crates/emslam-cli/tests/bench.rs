//! `emslam bench DIR`: every log with relations beside it, one table.

use std::path::Path;

use crate::common::{emslam, stderr, stdout};

/// Writes `NAME.relations` beside a simulated log from its ground truth: each
/// pose relative to the one 2 s before it (the benchmark's file format).
fn write_relations(truth: &Path, relations: &Path) {
    let poses: Vec<[f64; 4]> = std::fs::read_to_string(truth)
        .unwrap()
        .lines()
        .map(|l| {
            let f: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [f[0], f[1], f[2], f[3]]
        })
        .collect();
    let mut text = String::new();
    for (a, b) in poses.iter().zip(poses.iter().skip(10)) {
        let (dx, dy) = (b[1] - a[1], b[2] - a[2]);
        let (s, c) = a[3].sin_cos();
        let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
        let yaw = emslam_core::normalize_angle(b[3] - a[3]);
        text.push_str(&format!("{} {} {x} {y} 0 0 0 {yaw}\n", a[0], b[0]));
    }
    std::fs::write(relations, text).unwrap();
}

#[test]
fn a_folder_is_benchmarked_log_by_log() {
    let tmp = tempfile::tempdir().unwrap();
    let sub = tmp.path().join("building");
    std::fs::create_dir(&sub).unwrap();
    let log = sub.join("loop-perturbed.clf.gz");
    let o = emslam(&[
        "simulate",
        "--quiet",
        "loop",
        "--duration",
        "30",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    write_relations(
        &sub.join("loop-perturbed.truth.txt"),
        &sub.join("loop-perturbed.relations"),
    );
    // A log without relations is not part of the benchmark.
    std::fs::copy(&log, tmp.path().join("other.clf.gz")).unwrap();
    let o = emslam(&[
        "bench",
        tmp.path().to_str().unwrap(),
        "--particles",
        "5",
        "--markdown",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| l.starts_with("| building/"))
        .collect();
    assert_eq!(rows.len(), 1, "{out}");
    let cells: Vec<&str> = rows[0].split('|').map(str::trim).collect();
    assert_eq!(cells[1], "building/loop-perturbed", "{out}");
    let trans: f64 = cells[2].parse().unwrap();
    // A simulated log with a perfect laser maps to within centimetres.
    assert!(trans < 0.05, "{out}");
    assert!(!out.contains("other"), "{out}");

    // A folder with no benchmark log says so and fails.
    let empty = tempfile::tempdir().unwrap();
    let o = emslam(&["bench", empty.path().to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no log with a .relations file"),
        "{}",
        stderr(&o)
    );
}
