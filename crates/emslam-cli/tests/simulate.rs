//! `emslam simulate`: determinism, and the log reading back as what was simulated.

use std::path::Path;

use emslam_core::normalize_angle;
use emslam_io::carmen::{ReadOptions, read_log};
use emslam_io::trajectory::read_trajectory;
use emslam_sim::{Scenario, simulate};

use crate::common::{emslam, stderr};

fn run_simulate(args: &[&str]) {
    let o = emslam(&[&["simulate", "--quiet"], args].concat());
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn the_same_seed_writes_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["a.clf", "b.clf", "a.clf.gz", "b.clf.gz", "c.clf"] {
        let seed = if name == "c.clf" { "8" } else { "7" };
        let out = tmp.path().join(name);
        run_simulate(&[
            "loop",
            "--seed",
            seed,
            "--duration",
            "20",
            "--out",
            out.to_str().unwrap(),
        ]);
    }
    let read = |n: &str| std::fs::read(tmp.path().join(n)).unwrap();
    assert_eq!(read("a.clf"), read("b.clf"));
    assert_eq!(read("a.clf.gz"), read("b.clf.gz"));
    assert_ne!(read("a.clf"), read("c.clf"));
    assert_eq!(read("a.truth.txt"), read("b.truth.txt"));
    // The compressed log is the plain one, compressed.
    let mut plain = Vec::new();
    std::io::Read::read_to_end(
        &mut flate2::read::GzDecoder::new(&read("a.clf.gz")[..]),
        &mut plain,
    )
    .unwrap();
    assert_eq!(plain, read("a.clf"));
}

/// Reads `log` back and checks it against the run the scenario gives in memory.
fn check_round_trip(scenario: &Scenario, log: &Path) {
    let run = simulate(scenario).unwrap();
    let read = read_log(
        log,
        &ReadOptions {
            keep_file_order: true,
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(read.lasers.len(), run.steps.len());
    assert_eq!(read.true_poses.len(), run.steps.len());
    assert_eq!(read.odometry_messages, run.steps.len());
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol;
    let pose_close = |a: &emslam_core::Pose2, b: &emslam_core::Pose2, tol: f64| {
        close(a.x, b.x, tol)
            && close(a.y, b.y, tol)
            && normalize_angle(a.theta - b.theta).abs() <= tol
    };
    for ((l, t), s) in read.lasers.iter().zip(&read.true_poses).zip(&run.steps) {
        // Six decimals: half a micro-unit of rounding.
        assert!(close(l.timestamp, s.timestamp, 5e-7));
        assert_eq!(l.scan.ranges, s.scan.ranges, "ranges are bit-exact");
        assert!(
            close(l.scan.angle_start, s.scan.angle_start, 1e-12),
            "{} {}",
            l.scan.angle_start,
            s.scan.angle_start
        );
        assert!(close(l.scan.angle_step, s.scan.angle_step, 1e-12));
        assert_eq!(
            l.scan.no_return_range,
            scenario.laser.max_range as f32 as f64
        );
        assert!(pose_close(&l.odom_from_robot, &s.odom_from_robot, 5e-7));
        // Recomputed from two rounded poses.
        assert!(
            pose_close(&l.robot_from_laser, &s.robot_from_laser, 3e-6),
            "{:?}",
            l.robot_from_laser
        );
        assert!(close(t.timestamp, s.timestamp, 5e-7));
        assert!(pose_close(&t.world_from_robot, &s.world_from_robot, 5e-7));
        assert!(pose_close(&t.odom_from_robot, &s.odom_from_robot, 5e-7));
    }
    let mut stem = log.to_path_buf();
    while stem.extension().is_some() {
        stem.set_extension("");
    }
    let truth = read_trajectory(&stem.with_extension("truth.txt")).unwrap();
    assert_eq!(truth.len(), run.steps.len());
    for (t, s) in truth.iter().zip(&run.steps) {
        assert!(close(t.timestamp, s.timestamp, 5e-7));
        assert!(pose_close(&t.pose, &s.world_from_robot, 5e-7));
    }
}

#[test]
fn the_log_reads_back_as_simulated() {
    let tmp = tempfile::tempdir().unwrap();
    // loop: FLASER (181 beams over 180°), a laser 10 cm ahead of the axle.
    let log = tmp.path().join("loop.clf.gz");
    run_simulate(&[
        "loop",
        "--seed",
        "3",
        "--duration",
        "30",
        "--out",
        log.to_str().unwrap(),
    ]);
    let mut scenario = Scenario::builtin("loop").unwrap();
    scenario.seed = 3;
    scenario.duration_s = 30.0;
    check_round_trip(&scenario, &log);
    let text = String::from_utf8(
        std::io::Read::bytes(flate2::read::GzDecoder::new(
            std::fs::File::open(&log).unwrap(),
        ))
        .map(|b| b.unwrap())
        .collect(),
    )
    .unwrap();
    assert!(text.contains("\nPARAM robot_front_laser_max_range 30 "));
    assert!(text.contains("\nFLASER 181 ") && !text.contains("ROBOTLASER1"));

    // circle: a 360° sensor, which FLASER cannot describe, goes out as ROBOTLASER1.
    let log = tmp.path().join("circle.clf");
    run_simulate(&["circle", "--out", log.to_str().unwrap()]);
    check_round_trip(&Scenario::builtin("circle").unwrap(), &log);
    assert!(
        std::fs::read_to_string(&log)
            .unwrap()
            .contains("\nROBOTLASER1 ")
    );
}

#[test]
fn scenario_files_and_bad_scenarios() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("short.toml");
    let mut scenario = Scenario::builtin("rooms").unwrap();
    scenario.duration_s = 5.0;
    scenario.seed = 11;
    std::fs::write(&file, scenario.to_toml_string()).unwrap();
    let log = tmp.path().join("short.clf");
    run_simulate(&[file.to_str().unwrap(), "--out", log.to_str().unwrap()]);
    check_round_trip(&scenario, &log);

    let o = emslam(&[
        "simulate",
        "nowhere",
        "--out",
        tmp.path().join("x.clf").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("neither a scenario file nor a built-in"),
        "{}",
        stderr(&o)
    );
    std::fs::write(
        &file,
        "[world]\nkind = \"builtin\"\nname = \"loop\"\n[path]\nbuiltin = \"loop\"\nlaps = 0\n",
    )
    .unwrap();
    let o = emslam(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        tmp.path().join("y.clf").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("path.laps"), "{}", stderr(&o));
    assert!(!tmp.path().join("x.clf").exists() && !tmp.path().join("y.clf").exists());
}
