//! `emslam demo`, shortened: every output, and a report that adds up.

use emslam_io::trajectory::read_trajectory;

use crate::common::{emslam, listing, stderr};

/// Runs a shortened demo into `dir/demo`, which it returns with its listing.
fn demo(dir: &std::path::Path, extra: &[&str]) -> (std::path::PathBuf, Vec<String>) {
    let out = dir.join("demo");
    let mut args = vec!["demo", "--quiet", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = emslam(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let files = listing(&out);
    (out, files)
}

#[test]
fn a_short_demo_writes_everything() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, files) = demo(
        tmp.path(),
        &["--particles", "3", "--duration", "40", "--seed", "2"],
    );
    for f in [
        "loop.clf.gz",
        "loop.truth.txt",
        "map.pgm",
        "map.png",
        "map.yaml",
        "map_errors.png",
        "expected_map.png",
        "uncertainty.png",
        "metrics.csv",
        "report.txt",
        "trajectory.txt",
    ] {
        assert!(files.contains(&f.to_string()), "{f} missing from {files:?}");
    }
    // No loop in 40 s: no snapshots around a closure, and the report says why.
    assert!(!files.iter().any(|f| f.starts_with("em_")), "{files:?}");
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    for needle in [
        "What happened",
        "odometry drifted",
        "no loop to close",
        "the filter:",
        "contradict the world",
        "Wall time",
    ] {
        assert!(report.contains(needle), "{needle}: {report}");
    }
    // 40 s at 5 Hz: 201 scans, all of them in the trajectory; the outputs evaluate.
    assert!(report.contains("(201 laser scans)"), "{report}");
    // The filter's world frame is the odometry frame at the first scan, which the
    // simulator starts at the true pose: the map needs no alignment to the world.
    let estimate = read_trajectory(&out.join("trajectory.txt")).unwrap();
    let truth = read_trajectory(&out.join("loop.truth.txt")).unwrap();
    assert_eq!(estimate.len(), 201);
    let (e, t) = (estimate[0].pose, truth[0].pose);
    assert!(
        (e.x - t.x).abs() < 2e-6 && (e.y - t.y).abs() < 2e-6 && (e.theta - t.theta).abs() < 2e-6,
        "{e:?} vs {t:?}"
    );
    let o = emslam(&[
        "eval",
        out.join("trajectory.txt").to_str().unwrap(),
        "--truth",
        out.join("loop.clf.gz").to_str().unwrap(),
        "--map",
        out.join("map.yaml").to_str().unwrap(),
        "--world",
        "loop",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn the_demo_shows_the_loop_closing() {
    // One lap and a little more, few particles: the closure at 185 m is in it.
    let tmp = tempfile::tempdir().unwrap();
    let (out, files) = demo(tmp.path(), &["--particles", "6", "--duration", "215"]);
    for f in [
        "em_before_closure.png",
        "em_after_closure.png",
        "uncertainty.png",
    ] {
        assert!(files.contains(&f.to_string()), "{f} missing from {files:?}");
    }
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(report.contains("The loop closed at 18"), "{report}");
    // The story follows its numbers: the cloud is said to be resampled away only
    // when the particle area after the closure is under half of what it was.
    let flat = report.split_whitespace().collect::<Vec<_>>().join(" ");
    let percent: f64 = flat
        .split("m² (")
        .nth(1)
        .and_then(|t| t.split(" % of what it was").next())
        .and_then(|t| t.parse().ok())
        .unwrap_or(f64::INFINITY);
    let told_collapsed = flat.contains("were resampled away");
    assert_eq!(told_collapsed, percent < 50.0, "{percent} %: {report}");
    assert!(
        told_collapsed || flat.contains("did not collapse"),
        "{report}"
    );
    for detector in ["EMMI rise", "N_eff fall", "particle-area fall"] {
        assert!(report.contains(detector), "{detector}: {report}");
    }
    // Every update measured, the closure flags beside the measures.
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let header = metrics.lines().next().unwrap();
    for column in [
        "distance_m",
        "emmi",
        "joint_entropy_nats",
        "n_eff",
        "particle_area_m2",
        "closure_emmi",
    ] {
        assert!(header.split(',').any(|c| c == column), "{column}: {header}");
    }
    assert!(
        metrics.lines().count() > 400,
        "{} rows",
        metrics.lines().count()
    );
}
