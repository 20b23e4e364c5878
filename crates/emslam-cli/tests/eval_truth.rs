//! `emslam eval` against simulated ground truth: the absolute trajectory error and
//! the map score.

use std::path::Path;

use emslam_core::Pose2;
use emslam_io::trajectory::{Stamped, read_trajectory, write_trajectory};

use crate::common::{emslam, stderr, stdout};

fn simulate(dir: &Path, extra: &[&str]) -> std::path::PathBuf {
    let log = dir.join("loop.clf");
    let o = emslam(
        &[
            &[
                "simulate",
                "loop",
                "--quiet",
                "--duration",
                "60",
                "--out",
                log.to_str().unwrap(),
            ],
            extra,
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    log
}

fn eval_json(args: &[&str]) -> serde_json::Value {
    let o = emslam(&[&["eval", "--json"], args].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn the_truth_scores_zero_even_when_moved() {
    let tmp = tempfile::tempdir().unwrap();
    let log = simulate(tmp.path(), &[]);
    let truth = tmp.path().join("loop.truth.txt");
    let t = truth.to_str().unwrap();
    for against in [t, log.to_str().unwrap()] {
        let v = eval_json(&[t, "--truth", against]);
        assert_eq!(v["ate"]["matched"], v["ate"]["total"]);
        assert!(
            v["ate"]["translation_m"]["max"].as_f64().unwrap() < 1e-6,
            "{v}"
        );
    }
    // A rigidly moved copy: all of it is alignment, none of it error.
    let motion = Pose2::new(12.0, -3.5, 2.0);
    let moved: Vec<Stamped> = read_trajectory(&truth)
        .unwrap()
        .into_iter()
        .map(|s| Stamped {
            timestamp: s.timestamp,
            pose: motion * s.pose,
        })
        .collect();
    let moved_path = tmp.path().join("moved.txt");
    emslam_io::write_atomically(&moved_path, |w| write_trajectory(w, &moved)).unwrap();
    let v = eval_json(&[moved_path.to_str().unwrap(), "--truth", t]);
    let ate = &v["ate"];
    // Six-decimal files: errors of micrometres.
    assert!(ate["translation_m"]["rms"].as_f64().unwrap() < 1e-5, "{v}");
    assert!(ate["rotation_deg"]["max"].as_f64().unwrap() < 1e-3, "{v}");
    let back = motion.inverse();
    assert!((ate["truth_from_estimate"]["theta_rad"].as_f64().unwrap() - back.theta).abs() < 1e-6);
    assert!((ate["truth_from_estimate"]["x"].as_f64().unwrap() - back.x).abs() < 1e-4);

    // A pose the truth does not have: exit 1, and say so.
    let mut extra = moved;
    extra.push(Stamped {
        timestamp: 1e6,
        pose: Pose2::IDENTITY,
    });
    emslam_io::write_atomically(&moved_path, |w| write_trajectory(w, &extra)).unwrap();
    let o = emslam(&["eval", moved_path.to_str().unwrap(), "--truth", t]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no true pose"), "{}", stderr(&o));
    // Text output, and a trajectory with nothing to compare it with.
    let o = emslam(&["eval", t, "--truth", t]);
    assert!(
        stdout(&o).contains("absolute trajectory error  RMS 0.0000 m"),
        "{}",
        stdout(&o)
    );
    let o = emslam(&["eval", t]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_perfect_map_has_no_errors_and_a_shifted_one_has_many() {
    let tmp = tempfile::tempdir().unwrap();
    simulate(tmp.path(), &["--world-map", "0.05"]);
    let map = tmp.path().join("loop.world.yaml");
    let v = eval_json(&["--map", map.to_str().unwrap(), "--world", "loop"]);
    let m = &v["map"];
    assert_eq!(m["errors"], 0, "{v}");
    assert!(m["observed"].as_u64().unwrap() > 200_000, "{v}");
    assert!(m["occupied"].as_u64().unwrap() > 5_000, "{v}");
    // Also with no band at all beyond half a cell, the rasterisation rule.
    let v = eval_json(&[
        "--map",
        map.to_str().unwrap(),
        "--world",
        "loop",
        "--tolerance",
        "0.5",
    ]);
    assert_eq!(v["map"]["errors"], 0, "{v}");

    // The same image 0.5 m off: walls in corridors, free space in walls.
    let yaml = std::fs::read_to_string(&map).unwrap();
    let shifted = yaml
        .lines()
        .map(|l| match l.strip_prefix("origin: [") {
            Some(rest) => {
                let x: f64 = rest.split(',').next().unwrap().trim().parse().unwrap();
                format!("origin: [{}, {}", x + 0.5, rest.split_once(',').unwrap().1)
            }
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let shifted_path = tmp.path().join("shifted.yaml");
    std::fs::write(&shifted_path, format!("{shifted}\n")).unwrap();
    let v = eval_json(&["--map", shifted_path.to_str().unwrap(), "--world", "loop"]);
    let rate = v["map"]["error_rate"].as_f64().unwrap();
    assert!(rate > 0.01, "{v}");
    assert!(v["map"]["false_occupied"].as_u64().unwrap() > 1000, "{v}");
    assert!(v["map"]["false_free"].as_u64().unwrap() > 1000, "{v}");
}
