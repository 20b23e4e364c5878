//! What the writers write, `read_log` reads back: ranges bit for bit, poses and
//! timestamps at CARMEN's six decimals.

use std::f64::consts::PI;

use emslam_core::{LaserScan, Pose2};
use emslam_io::carmen::{
    LaserReading, OdometryReading, ReadOptions, Record, TruePose, open, read_log, write_flaser,
    write_odom, write_param, write_robotlaser, write_truepos,
};
use emslam_io::write_atomically;

/// A value on the six-decimal grid, as a log would hold it.
fn six(v: f64) -> f64 {
    format!("{v:.6}").parse().unwrap()
}

fn reading(i: usize, robot_from_laser: Pose2, no_return_range: f64) -> LaserReading {
    let f = i as f64;
    let ranges: Vec<f32> = (0..180)
        .map(|b| {
            if (b + i).is_multiple_of(17) {
                no_return_range as f32
            } else {
                0.1 + ((b * 31 + i * 7) % 1000) as f32 * 0.0123
            }
        })
        .collect();
    LaserReading {
        timestamp: six(976052857.337530 + f * 0.2),
        scan: LaserScan {
            angle_start: -PI / 2.0,
            angle_step: PI / 180.0,
            ranges,
            no_return_range,
        },
        odom_from_robot: Pose2 {
            x: six(f * 0.0321),
            y: six(-f * 0.011),
            // Wrapped first, then on the grid: what a log line holds.
            theta: six(emslam_core::normalize_angle(f * 0.37 - 3.0)),
        },
        robot_from_laser,
        line: 0,
    }
}

fn assert_close(a: &Pose2, b: &Pose2, tol: f64, what: &str) {
    assert!(
        (a.x - b.x).abs() <= tol
            && (a.y - b.y).abs() <= tol
            && emslam_core::normalize_angle(a.theta - b.theta).abs() <= tol,
        "{what}: {a:?} vs {b:?}"
    );
}

#[test]
fn flaser_odom_truepos_param_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim.clf");
    let max_range = 30.1f32 as f64;
    let mount = Pose2::new(0.2, -0.05, 0.01);
    let lasers: Vec<LaserReading> = (0..50)
        .map(|i| {
            reading(
                i,
                if i % 2 == 0 { mount } else { Pose2::IDENTITY },
                max_range,
            )
        })
        .collect();
    write_atomically(&path, |w| {
        write_param(w, "robot_front_laser_max_range", "30.1", 0.0, "sim")?;
        for (i, l) in lasers.iter().enumerate() {
            write_odom(
                w,
                &OdometryReading {
                    timestamp: l.timestamp - 0.05,
                    odom_from_robot: l.odom_from_robot,
                    line: 0,
                },
                "sim",
            )?;
            write_flaser(w, l, "sim")?;
            write_truepos(
                w,
                &TruePose {
                    timestamp: l.timestamp,
                    world_from_robot: Pose2::new(six(i as f64), 2.0, six(0.5)),
                    odom_from_robot: l.odom_from_robot,
                    line: 0,
                },
                "sim",
            )?;
        }
        Ok(())
    })
    .unwrap();
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert_eq!(log.lasers.len(), 50);
    assert_eq!(log.odometry_messages, 50);
    assert_eq!(log.true_poses.len(), 50);
    assert_eq!(
        log.params,
        vec![("robot_front_laser_max_range".into(), "30.1".into())]
    );
    assert_eq!(log.stats.reordered, 0);
    for (i, (a, b)) in lasers.iter().zip(&log.lasers).enumerate() {
        assert_eq!(a.timestamp, b.timestamp);
        assert_eq!(
            a.scan, b.scan,
            "scan {i}: ranges, layout and no-return range exactly"
        );
        assert_eq!(
            a.odom_from_robot, b.odom_from_robot,
            "odometry on the 6-decimal grid is exact"
        );
        assert_close(&a.robot_from_laser, &b.robot_from_laser, 2e-6, "mounting");
        assert_eq!(b.line, 3 * i + 3);
        let t = &log.true_poses[i];
        assert_eq!(
            (t.timestamp, t.world_from_robot.x, t.world_from_robot.theta),
            (a.timestamp, i as f64, 0.5)
        );
    }
    let no_returns = log.lasers[0]
        .scan
        .ranges
        .iter()
        .filter(|&&r| !log.lasers[0].scan.is_return(r))
        .count();
    assert_eq!(no_returns, 11);
}

#[test]
fn robotlaser_carries_any_layout_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim.clf");
    let mut l = reading(3, Pose2::new(0.22, 0.0, 0.0), 5.6);
    l.scan.angle_start = -2.356194490192345;
    l.scan.angle_step = 0.004363323129985824 * 1.5;
    l.scan.ranges.truncate(100);
    write_atomically(&path, |w| write_robotlaser(w, &l, "sim")).unwrap();
    let back = read_log(&path, &ReadOptions::default()).unwrap();
    let b = &back.lasers[0];
    assert_eq!(b.scan.angle_start, l.scan.angle_start);
    assert_eq!(b.scan.angle_step, l.scan.angle_step);
    assert_eq!(b.scan.ranges, l.scan.ranges);
    assert_eq!(b.scan.no_return_range, 5.6f32 as f64);
    assert_close(&b.robot_from_laser, &l.robot_from_laser, 2e-6, "mounting");
}

#[test]
fn writers_refuse_what_the_reader_would_reject_or_misread() {
    let mut out = Vec::new();
    let good = reading(0, Pose2::IDENTITY, 30.0);
    let mut odd_layout = good.clone();
    odd_layout.scan.angle_step *= 1.01;
    let mut empty = good.clone();
    empty.scan.ranges.clear();
    let mut negative = good.clone();
    negative.scan.ranges[4] = -1.0;
    let mut nan_pose = good.clone();
    nan_pose.odom_from_robot.x = f64::NAN;
    for (what, r) in [
        ("layout", &odd_layout),
        ("empty", &empty),
        ("negative", &negative),
        ("nan", &nan_pose),
    ] {
        let e = write_flaser(&mut out, r, "sim").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{what}");
    }
    assert!(write_flaser(&mut out, &good, "two words").is_err());
    let mut infinite = good.clone();
    infinite.scan.no_return_range = f64::INFINITY;
    assert!(write_robotlaser(&mut out, &infinite, "sim").is_err());
    assert!(write_param(&mut out, "a b", "1", 0.0, "sim").is_err());
    assert!(write_param(&mut out, "a", "1\n2", 0.0, "sim").is_err());
    assert!(out.is_empty(), "nothing written on refusal");
}

#[test]
fn streaming_reader_sees_rear_lasers_and_params_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.clf");
    let front = reading(1, Pose2::IDENTITY, 30.0);
    write_atomically(&path, |w| {
        write_param(w, "robot_frontlaser_offset", "0.1", 0.0, "sim")?;
        write_flaser(w, &front, "sim")?;
        let mut text = Vec::new();
        write_flaser(&mut text, &front, "sim")?;
        let text = String::from_utf8(text)
            .unwrap()
            .replacen("FLASER", "RLASER", 1);
        std::io::Write::write_all(w, text.as_bytes())
    })
    .unwrap();
    let records: Vec<Record> = open(&path).unwrap().map(Result::unwrap).collect();
    assert_eq!(records.len(), 3);
    assert!(
        matches!(&records[0], Record::Param { name, value, line: 1 } if name == "robot_frontlaser_offset" && value == "0.1")
    );
    let Record::Laser(l) = &records[1] else {
        panic!()
    };
    // Identical laser and odometry poses: the PARAM offset supplies the mounting.
    assert_eq!(l.robot_from_laser, Pose2::new(0.1, 0.0, 0.0));
    // The streaming reader cannot know the log's maximum: no-return stays open.
    assert_eq!(l.scan.no_return_range, f64::INFINITY);
    assert!(matches!(&records[2], Record::RearLaser(r) if r.line == 3));
}
