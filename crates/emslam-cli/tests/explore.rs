//! `emslam explore`: bad input fails cleanly, a short exploration writes every
//! output, and the outputs do not depend on the thread count.

use std::path::Path;

use crate::common::{emslam, listing, stderr};

fn explore(dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "explore",
        "--world",
        "branches",
        "--seed",
        "3",
        "--particles",
        "6",
        "--max-distance",
        "20",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    emslam(&args)
}

#[test]
fn bad_parameters_exit_2_without_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: [&[&str]; 6] = [
        &["--world", "nowhere"],
        &["--particles", "0"],
        &["--alpha", "-1"],
        &["--max-distance", "nan"],
        &["--repetitions", "0"],
        &["--resolution", "0"],
    ];
    for (i, extra) in cases.iter().enumerate() {
        let dir = tmp.path().join(format!("case{i}"));
        let mut args = vec!["explore", "--out", dir.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = emslam(&args);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {}", stderr(&out));
        assert!(
            stderr(&out).starts_with("error:"),
            "{extra:?}: {}",
            stderr(&out)
        );
        assert!(!dir.exists(), "{extra:?} left {:?}", listing(&dir));
    }
}

#[test]
fn a_short_exploration_writes_every_output() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("emi");
    let out = explore(&dir, &["--policy", "emi"]);
    assert!(out.status.success(), "{}", stderr(&out));
    for f in [
        "map.pgm",
        "map.yaml",
        "map.png",
        "expected_map.png",
        "trajectory.txt",
        "truth.txt",
        "decisions.csv",
        "paths.csv",
        "coverage.csv",
        "summary.json",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing: {:?}", listing(&dir));
    }
    let decisions = std::fs::read_to_string(dir.join("decisions.csv")).unwrap();
    let rows: Vec<Vec<&str>> = decisions
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert!(!rows.is_empty());
    // Every candidate of the EMI policy has both gains and both utilities.
    for r in &rows {
        assert_eq!(r.len(), 13, "{r:?}");
        for v in &r[7..11] {
            assert!(v.parse::<f64>().is_ok(), "{r:?}");
        }
    }
    // One chosen candidate per decision that had candidates.
    let decisions_made: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[0]).collect();
    let chosen = rows.iter().filter(|r| r[11] == "1").count();
    assert_eq!(chosen, decisions_made.len());
    // A picture per decision.
    let pictures = listing(&dir.join("decisions"));
    assert_eq!(pictures.len(), decisions_made.len(), "{pictures:?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let distance = summary["distance_m"].as_f64().unwrap();
    assert!((20.0..40.0).contains(&distance), "{summary}");
    assert_eq!(summary["termination"], "distance");
    assert!(
        summary["map_error_rate"].as_f64().unwrap() < 0.01,
        "{summary}"
    );
    assert!(summary["ate_rms_m"].as_f64().unwrap() < 0.2, "{summary}");
    assert!(
        summary["observed_m2"].as_f64().unwrap() > 100.0,
        "{summary}"
    );
}

#[test]
fn outputs_do_not_depend_on_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |threads: &str| {
        let dir = tmp.path().join(format!("t{threads}"));
        let mut args = vec!["--threads", threads];
        let d = dir.to_str().unwrap().to_string();
        args.extend_from_slice(&[
            "explore",
            "--world",
            "branches",
            "--policy",
            "joint",
            "--seed",
            "5",
            "--particles",
            "6",
            "--max-distance",
            "15",
            "--out",
            &d,
        ]);
        let out = emslam(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        dir
    };
    let (a, b) = (run("1"), run("2"));
    let files = listing(&a);
    assert_eq!(files, listing(&b));
    for f in files
        .iter()
        .filter(|f| f.as_str() != "summary.json" && f.as_str() != "decisions")
    {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    for f in listing(&a.join("decisions")) {
        assert_eq!(
            std::fs::read(a.join("decisions").join(&f)).unwrap(),
            std::fs::read(b.join("decisions").join(&f)).unwrap(),
            "decisions/{f} differs"
        );
    }
}

#[test]
fn the_frontier_policy_predicts_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("frontier");
    let out = explore(&dir, &["--policy", "frontier", "--no-pictures"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!dir.join("decisions").exists());
    let decisions = std::fs::read_to_string(dir.join("decisions.csv")).unwrap();
    for l in decisions.lines().skip(1) {
        let r: Vec<&str> = l.split(',').collect();
        assert_eq!(r[3], "frontier", "{l}");
        assert!(r[7].is_empty() && r[8].is_empty(), "{l}");
    }
}
