//! `emslam demo`, shortened: every output, and a report that adds up.

use emslam_io::trajectory::read_trajectory;

use crate::common::{emslam, listing, stderr};

#[test]
fn a_short_demo_writes_everything() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = emslam(&[
        "demo",
        "--quiet",
        "--particles",
        "3",
        "--duration",
        "40",
        "--seed",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let files = listing(&out);
    for f in [
        "loop.clf.gz",
        "loop.truth.txt",
        "map.pgm",
        "map.png",
        "map.yaml",
        "report.txt",
        "trajectory.txt",
    ] {
        assert!(files.contains(&f.to_string()), "{f} missing from {files:?}");
    }
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    for needle in [
        "scans",
        "odometry drift",
        "odometry",
        "filter",
        "map error",
        "wall time",
    ] {
        assert!(report.contains(needle), "{needle}: {report}");
    }
    // 40 s at 5 Hz: 201 scans, all of them in the trajectory; the outputs evaluate.
    assert!(report.contains("201 scans"), "{report}");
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
