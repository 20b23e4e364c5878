//! The real logs of `shared/data` (see its README): counts, layouts, no-return
//! ranges, mounting, and relations that refer to laser timestamps.
//! Each test prints "skipped: …" and passes when the data is absent.

use std::time::Instant;

use emslam_io::carmen::{LaserLog, ReadOptions, read_log};
use emslam_io::relations::read_relations;

use crate::data_or_skip;

fn read_timed(path: &std::path::Path) -> LaserLog {
    let start = Instant::now();
    let log = read_log(path, &ReadOptions::default()).unwrap();
    println!(
        "read {} in {:.3} s",
        path.display(),
        start.elapsed().as_secs_f64()
    );
    log
}

fn count_at_or_above(log: &LaserLog, range: f64) -> usize {
    log.lasers
        .iter()
        .flat_map(|l| l.scan.ranges.iter())
        .filter(|&&r| r as f64 >= range)
        .count()
}

/// Every relation timestamp is a laser timestamp (within 1e-4 s).
fn assert_relations_match(log: &LaserLog, relations: &std::path::Path, lines: usize) {
    let rel = read_relations(relations).unwrap();
    assert_eq!(rel.len(), lines);
    let stamps: Vec<f64> = log.lasers.iter().map(|l| l.timestamp).collect();
    let nearest = |t: f64| {
        let i = stamps.partition_point(|&s| s < t);
        [i.saturating_sub(1), i.min(stamps.len() - 1)]
            .iter()
            .map(|&j| (stamps[j] - t).abs())
            .fold(f64::INFINITY, f64::min)
    };
    let worst = rel
        .iter()
        .flat_map(|r| [r.t1, r.t2])
        .map(nearest)
        .fold(0.0, f64::max);
    assert!(worst < 1e-4, "a relation is {worst} s from any laser");
}

fn assert_flaser_basics(log: &LaserLog, scans: usize, no_return: f32, at_no_return: usize) {
    assert_eq!(log.lasers.len(), scans);
    assert!(log.lasers.iter().all(|l| l.scan.ranges.len() == 180));
    assert!(
        log.lasers
            .iter()
            .all(|l| l.scan.no_return_range == no_return as f64)
    );
    assert_eq!(count_at_or_above(log, no_return as f64), at_no_return);
    let l = &log.lasers[0];
    assert_eq!(l.scan.angle_start, -std::f64::consts::FRAC_PI_2);
    assert_eq!(l.scan.angle_step, std::f64::consts::PI / 180.0);
    assert!(
        log.lasers
            .iter()
            .all(|l| l.robot_from_laser == emslam_core::Pose2::IDENTITY)
    );
    assert!(
        log.lasers
            .windows(2)
            .all(|w| w[0].timestamp <= w[1].timestamp)
    );
    assert_eq!(log.stats.skipped_bad, 0);
    assert!(
        log.stats.unknown_messages.is_empty(),
        "{:?}",
        log.stats.unknown_messages
    );
}

#[test]
fn intel() {
    let path = data_or_skip!("intel/intel.clf.bz2");
    let log = read_timed(&path);
    assert_flaser_basics(&log, 13631, 81.83, 68313);
    assert_eq!(log.odometry_messages, 26915);
    assert_eq!(log.params.len(), 2);
    assert_eq!(log.stats.comments, 9);
    let span = log.lasers.last().unwrap().timestamp - log.lasers[0].timestamp;
    assert!((span - 2691.3).abs() < 1.0, "duration {span}");
    assert_eq!(log.stats.reordered, 1612);
    let relations = data_or_skip!("intel/intel.relations");
    assert_relations_match(&log, &relations, 2984);
    // Odometry follows file order, not timestamp order (see ReadOptions::keep_file_order).
    let in_file_order = read_log(
        &path,
        &ReadOptions {
            keep_file_order: true,
            ..Default::default()
        },
    )
    .unwrap();
    let travel = |log: &LaserLog| -> f64 {
        log.lasers
            .windows(2)
            .map(|w| {
                w[0].odom_from_robot
                    .between(&w[1].odom_from_robot)
                    .translation_norm()
            })
            .sum()
    };
    let (sorted, file) = (travel(&log), travel(&in_file_order));
    println!("intel odometry travel: {file:.1} m in file order, {sorted:.1} m in timestamp order");
    assert!((file - 508.4).abs() < 1.0 && (sorted - 660.9).abs() < 1.0);
}

#[test]
fn aces() {
    let path = data_or_skip!("aces/aces.clf.bz2");
    let log = read_timed(&path);
    assert_flaser_basics(&log, 7374, 50.0, 11139);
    assert_eq!(log.odometry_messages, 7375);
    assert_eq!(log.params.len(), 4);
    assert_eq!(log.stats.reordered, 0);
    let relations = data_or_skip!("aces/aces.relations");
    assert_relations_match(&log, &relations, 1279);
}

#[test]
// -1.570796 is the start angle as logged, not an attempt at π/2.
#[allow(clippy::approx_constant)]
fn fr_clinic_robotlaser() {
    let path = data_or_skip!("fr-clinic/fr-clinic_robotlaser.clf.bz2");
    let log = read_timed(&path);
    assert_eq!(log.lasers.len(), 6917);
    assert_eq!(log.odometry_messages, 0);
    assert_eq!(log.stats.reordered, 0);
    let mut starts: Vec<f64> = log.lasers.iter().map(|l| l.scan.angle_start).collect();
    starts.sort_by(f64::total_cmp);
    starts.dedup();
    assert_eq!(starts, vec![-1.570796, -1.566433, -1.56207, -1.557706]);
    for l in &log.lasers {
        assert!(matches!(l.scan.ranges.len(), 180 | 181));
        assert_eq!(l.scan.angle_step, 0.017453);
        assert_eq!(l.scan.no_return_range, 81.9f32 as f64);
        let m = l.robot_from_laser;
        assert!(
            (m.x - 0.22).abs() < 1e-4 && m.y.abs() < 1e-4 && m.theta.abs() < 1e-6,
            "line {}: {m:?}",
            l.line
        );
    }
    let no_returns = log
        .lasers
        .iter()
        .flat_map(|l| &l.scan.ranges)
        .filter(|&&r| r == 81.91)
        .count();
    assert!(no_returns > 0 && count_at_or_above(&log, 81.9f32 as f64) == no_returns);
}

#[test]
fn corrected_logs_with_neff_lines() {
    let path = data_or_skip!("intel/intel-corrected.log.gz");
    let log = read_timed(&path);
    assert_eq!(log.lasers.len(), 910);
    assert_eq!(log.stats.unknown_messages.get("NEFF"), Some(&910));
}
