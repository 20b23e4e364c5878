//! The real logs: accuracy against the ground-truth relations, and determinism
//! across thread counts. Skipped, with a message, where the data is absent.

use crate::common::{data_file, emslam, stderr, stdout};

fn map(log: &std::path::Path, out: &std::path::Path, extra: &[&str]) {
    let mut args: Vec<&str> = extra.to_vec();
    args.extend([
        "map",
        log.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let o = emslam(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// (translational mean m, rotational mean deg) from `emslam eval --json`.
fn eval(traj: &std::path::Path, rel: &std::path::Path) -> (f64, f64) {
    let o = emslam(&[
        "eval",
        "--json",
        traj.to_str().unwrap(),
        rel.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["matched"], v["total"]);
    (
        v["translation_m"]["mean"].as_f64().unwrap(),
        v["rotation_deg"]["mean"].as_f64().unwrap(),
    )
}

#[test]
fn intel_is_accurate_and_identical_for_one_and_two_threads() {
    let (Some(log), Some(rel)) = (
        data_file("intel/intel.clf.bz2"),
        data_file("intel/intel.relations"),
    ) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("t1"), tmp.path().join("t2"));
    map(&log, &one, &["--threads", "1"]);
    map(&log, &two, &["--threads", "2"]);
    for f in ["trajectory.txt", "map.pgm", "map.yaml", "map.png"] {
        let a = std::fs::read(one.join(f)).unwrap();
        let b = std::fs::read(two.join(f)).unwrap();
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    let scans = std::fs::read_to_string(one.join("trajectory.txt"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(scans, 13631, "one pose per FLASER message");
    let (trans, rot) = eval(&one.join("trajectory.txt"), &rel);
    println!("intel: {trans:.4} m, {rot:.3} deg");
    // GMapping (30 particles): 0.046–0.048 m, 1.93 deg.
    assert!(
        trans < 0.045 && rot < 1.9,
        "intel error {trans} m {rot} deg"
    );
}

#[test]
fn aces_is_accurate() {
    let (Some(log), Some(rel)) = (
        data_file("aces/aces.clf.bz2"),
        data_file("aces/aces.relations"),
    ) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    map(&log, tmp.path(), &[]);
    let (trans, rot) = eval(&tmp.path().join("trajectory.txt"), &rel);
    println!("aces: {trans:.4} m, {rot:.3} deg");
    // GMapping (30 particles): 0.055–0.060 m, 1.08–1.11 deg.
    assert!(trans < 0.08 && rot < 1.08, "aces error {trans} m {rot} deg");
}
