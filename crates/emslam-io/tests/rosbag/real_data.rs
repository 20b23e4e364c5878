//! Bags of a real log: fr-clinic (ROBOTLASER1, laser 0.22 m ahead of the robot)
//! written by `rosbags` in MCAP (zstd chunks), SQLite3, and MCAP with odometry on a
//! nav_msgs topic, must read to the scans, odometry and mounting of the CARMEN log
//! they came from, to the precision the formats carry. Skipped, with the reason,
//! without the data, Python or `rosbags`.

use std::time::Instant;

use emslam_io::carmen::{LaserLog, ReadOptions, read_log};
use emslam_io::rosbag::{BagLog, BagOptions, NO_RETURN, read_bag};

use crate::{bags_or_skip, data_or_skip};

/// Largest differences between a CARMEN log and a bag of it.
#[derive(Debug, Default)]
struct Differences {
    stamp_s: f64,
    odometry: f64,
    mounting: f64,
    bearing_rad: f64,
}

fn compare(carmen: &LaserLog, bag: &BagLog) -> Differences {
    assert_eq!(bag.log.lasers.len(), carmen.lasers.len());
    let mut d = Differences::default();
    for (c, b) in carmen.lasers.iter().zip(&bag.log.lasers) {
        d.stamp_s = d.stamp_s.max((c.timestamp - b.timestamp).abs());
        assert_eq!(format!("{:.6}", c.timestamp), format!("{:.6}", b.timestamp));
        let pose_diff = |p: emslam_core::Pose2, q: emslam_core::Pose2| {
            let dt = emslam_core::pose::normalize_angle(p.theta - q.theta).abs();
            (p.x - q.x).abs().max((p.y - q.y).abs()).max(dt)
        };
        d.odometry = d
            .odometry
            .max(pose_diff(c.odom_from_robot, b.odom_from_robot));
        d.mounting = d
            .mounting
            .max(pose_diff(c.robot_from_laser, b.robot_from_laser));
        assert_eq!(c.scan.ranges.len(), b.scan.ranges.len());
        let last = c.scan.ranges.len() - 1;
        d.bearing_rad = d
            .bearing_rad
            .max((c.scan.bearing(0) - b.scan.bearing(0)).abs())
            .max((c.scan.bearing(last) - b.scan.bearing(last)).abs());
        for (&rc, &rb) in c.scan.ranges.iter().zip(&b.scan.ranges) {
            if c.scan.is_return(rc) {
                assert_eq!(rc, rb);
                assert!(b.scan.is_return(rb));
            } else {
                // fr-clinic's saturation readings (81.91 ≥ 81.9) are +inf in the bag.
                assert!(f64::from(rc) >= c.scan.no_return_range, "{rc}");
                assert_eq!(rb, NO_RETURN);
            }
        }
    }
    d
}

#[test]
fn fr_clinic_bags_read_as_the_carmen_log() {
    let log = data_or_skip!("fr-clinic/fr-clinic_robotlaser.clf.bz2");
    let bags = bags_or_skip!(&log, None);
    let started = Instant::now();
    let carmen = read_log(
        &log,
        &ReadOptions {
            keep_file_order: true,
            ..ReadOptions::default()
        },
    )
    .unwrap();
    println!(
        "CARMEN: {} scans in {:.3} s",
        carmen.lasers.len(),
        started.elapsed().as_secs_f64()
    );
    let odom_topic = BagOptions {
        odom_topic: Some("/odom".into()),
        ..BagOptions::default()
    };
    for (name, options) in [
        ("mcap", BagOptions::default()),
        ("db3", BagOptions::default()),
        ("odom", odom_topic),
    ] {
        let path = bags.path().join(name);
        let bytes: u64 = std::fs::read_dir(&path)
            .unwrap()
            .map(|e| e.unwrap().metadata().unwrap().len())
            .sum();
        let started = Instant::now();
        let bag = read_bag(&path, &options).unwrap_or_else(|e| panic!("{name}: {e}"));
        let s = started.elapsed().as_secs_f64();
        println!(
            "{name}: {} scans, {:.1} MB in {s:.3} s ({:.0} MB/s, {:.0} scans/s)",
            bag.log.lasers.len(),
            bytes as f64 / 1e6,
            bytes as f64 / 1e6 / s,
            bag.log.lasers.len() as f64 / s
        );
        let d = compare(&carmen, &bag);
        println!("{name}: largest differences from the CARMEN log: {d:?}");
        // Stamps: nanoseconds from six decimals; odometry: a yaw through a
        // quaternion and back; mounting: CARMEN derives it per message from two
        // poses rounded to 1e-6, the bag has the exact 0.22 m; bearings: the bag's
        // angles are float32.
        assert!(d.stamp_s < 1e-6, "{d:?}");
        assert!(d.odometry < 1e-9, "{d:?}");
        assert!(d.mounting < 5e-6, "{d:?}");
        assert!(d.bearing_rad < 1e-6, "{d:?}");
        assert_eq!(bag.info.lasers.len(), 1);
        let mount = bag.info.lasers[0].base_from_laser;
        assert!((mount.x - 0.22).abs() < 1e-12 && mount.y.abs() < 1e-12);
        assert_eq!(bag.info.scans_without_transform, 0);
        assert_eq!(bag.log.stats.reordered, carmen.stats.reordered);
    }
}

#[test]
fn a_truncated_real_bag_reads_up_to_the_damage_when_asked() {
    let log = data_or_skip!("fr-clinic/fr-clinic_robotlaser.clf.bz2");
    let bags = bags_or_skip!(&log, None);
    let file = bags.path().join("mcap/mcap.mcap");
    let bytes = std::fs::read(&file).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let e = read_bag(&cut, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("cut.mcap") && e.contains("truncated"), "{e}");
    let options = BagOptions {
        skip_bad_messages: true,
        ..BagOptions::default()
    };
    let part = read_bag(&cut, &options).unwrap();
    let whole = read_bag(&file, &BagOptions::default()).unwrap();
    let n = part.log.lasers.len();
    println!("2/3 of the file: {n} of {} scans", whole.log.lasers.len());
    assert!(
        n > whole.log.lasers.len() / 3 && n < whole.log.lasers.len(),
        "{n}"
    );
    assert_eq!(part.info.damaged_files.len(), 1);
    for (a, b) in part.log.lasers.iter().zip(&whole.log.lasers) {
        assert_eq!(
            (a.timestamp, a.odom_from_robot),
            (b.timestamp, b.odom_from_robot)
        );
    }
}
