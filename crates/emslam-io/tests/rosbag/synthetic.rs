//! The committed synthetic bags (written by `rosbags`, see `make_bags.py synthetic`):
//! a robot at (−2 + 0.4 t, 0.5) turning at 0.3 rad/s in a 10 m × 8 m room, odometry
//! on /tf at 10 Hz, scans at 7 Hz from a laser 0.2 m ahead of base_link, with one
//! reading of each REP 117 kind per scan. Every storage and compression variant must
//! read to the same scans, at the poses the motion says.

use emslam_core::Pose2;
use emslam_io::rosbag::{BagError, BagLog, BagOptions, NO_RETURN, read_bag};

use crate::common::fixture_bag;

fn read(name: &str, options: &BagOptions) -> Result<BagLog, BagError> {
    read_bag(&fixture_bag(name), options)
}

fn read_default(name: &str) -> BagLog {
    read(name, &BagOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The pose the generator drove at `t` seconds after its start.
fn truth(t: f64) -> Pose2 {
    Pose2::new(-2.0 + 0.4 * t, 0.5, 0.3 * t)
}

const T0: f64 = 1_700_000_000.0;

#[test]
fn odometry_is_interpolated_at_every_scan_stamp() {
    let bag = read_default("room_mcap");
    assert_eq!(bag.log.lasers.len(), 41);
    for l in &bag.log.lasers {
        let expected = truth(l.timestamp - T0);
        let o = l.odom_from_robot;
        // Odometry at 10 Hz, scans at 7 Hz: every scan falls between two samples, and
        // the motion is linear in x and in heading, so interpolation is exact.
        assert!(
            (o.x - expected.x).abs() < 1e-6
                && (o.y - expected.y).abs() < 1e-9
                && (o.theta - expected.theta).abs() < 1e-6,
            "{o:?} vs {expected:?} at {}",
            l.timestamp
        );
        assert_eq!(l.robot_from_laser, Pose2::new(0.2, 0.0, 0.0));
    }
    // Stamps are the scans' header stamps, 1/7 s apart from T0 + 1/7 s.
    let first = bag.log.lasers[0].timestamp;
    assert_eq!(format!("{first:.6}"), "1700000000.142857");
    assert_eq!(bag.log.lasers[0].line, 1);
}

#[test]
fn rep117_readings_become_returns_no_returns_and_invalid() {
    let bag = read_default("room_db3");
    assert_eq!(bag.info.no_return_readings, 41);
    assert_eq!(bag.info.invalid_readings, 4 * 41);
    for l in &bag.log.lasers {
        let s = &l.scan;
        assert_eq!(s.ranges.len(), 91);
        assert_eq!(s.ranges[3], NO_RETURN);
        assert!(!s.is_return(s.ranges[3]) && f64::from(s.ranges[3]) >= s.no_return_range);
        assert!(
            s.ranges[4..8].iter().all(|r| r.is_nan()),
            "{:?}",
            &s.ranges[..8]
        );
        let returns = s.ranges.iter().filter(|&&r| s.is_return(r)).count();
        assert_eq!(returns, 91 - 5);
        assert!((s.angle_start + std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    }
}

/// Every return, placed in odom through the odometry and the mounting, lies on the
/// room's walls (x = ±5 or y = ±4): the geometry of frames, bearings and mirroring
/// is right.
fn assert_returns_on_walls(bag: &BagLog) {
    let mut checked = 0;
    for l in &bag.log.lasers {
        let odom_from_laser = l.odom_from_robot * l.robot_from_laser;
        for (bearing, r) in l.scan.beams() {
            if !l.scan.is_return(r) {
                continue;
            }
            let p = odom_from_laser
                .transform_point([f64::from(r) * bearing.cos(), f64::from(r) * bearing.sin()]);
            let off_wall = (p[0].abs() - 5.0).abs().min((p[1].abs() - 4.0).abs());
            assert!(off_wall < 1e-3, "{p:?} is {off_wall} m off the walls");
            checked += 1;
        }
    }
    assert!(checked > 3000, "{checked}");
}

#[test]
fn returns_land_on_the_walls_for_upright_and_upside_down_lasers() {
    let upright = read_default("room_mcap");
    assert_returns_on_walls(&upright);
    let flipped = read_default("room_flipped");
    assert!(flipped.info.lasers[0].upside_down);
    assert!(!upright.info.lasers[0].upside_down);
    assert_returns_on_walls(&flipped);
    // Seen from above the flipped laser sweeps clockwise.
    let s = &flipped.log.lasers[0].scan;
    assert!(s.angle_step < 0.0 && s.angle_start > 0.0);
}

/// The same scans, poses and readings (NaN equal to NaN).
fn assert_same_scans(a: &BagLog, b: &BagLog, name: &str) {
    assert_eq!(a.log.lasers.len(), b.log.lasers.len(), "{name}");
    for (a, b) in a.log.lasers.iter().zip(&b.log.lasers) {
        assert_eq!(a.timestamp, b.timestamp, "{name}");
        assert_eq!(a.odom_from_robot, b.odom_from_robot, "{name}");
        assert_eq!(a.robot_from_laser, b.robot_from_laser, "{name}");
        assert_eq!(a.line, b.line, "{name}");
        assert_eq!(
            (
                a.scan.angle_start,
                a.scan.angle_step,
                a.scan.no_return_range
            ),
            (
                b.scan.angle_start,
                b.scan.angle_step,
                b.scan.no_return_range
            )
        );
        assert_eq!(a.scan.ranges.len(), b.scan.ranges.len());
        for (x, y) in a.scan.ranges.iter().zip(&b.scan.ranges) {
            assert!(x == y || (x.is_nan() && y.is_nan()), "{name}: {x} vs {y}");
        }
    }
}

#[test]
fn every_storage_and_compression_reads_the_same_scans() {
    let reference = read_default("room_mcap");
    for name in ["room_db3", "room_file_compressed"] {
        assert_same_scans(&reference, &read_default(name), name);
    }
    // /chatter is not read, but counted.
    assert_eq!(reference.log.stats.unknown_messages["/chatter"], 41);
    assert_eq!(reference.info.files.len(), 1);
}

#[test]
fn odometry_from_a_nav_msgs_topic() {
    let options = BagOptions {
        odom_topic: Some("/odom".into()),
        ..BagOptions::default()
    };
    // room_odom also compresses every message with zstd (rosbag2's MESSAGE mode).
    let bag = read("room_odom", &options).unwrap();
    let reference = read_default("room_mcap");
    assert_eq!(bag.log.lasers.len(), reference.log.lasers.len());
    for (a, b) in reference.log.lasers.iter().zip(&bag.log.lasers) {
        assert_eq!(a.odom_from_robot, b.odom_from_robot);
    }
    assert!(bag.info.odometry_source.contains("/odom"));
    // Without the flag there is no /tf to use, and the error points at /odom.
    let e = read("room_odom", &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no topic `/tf`") && e.contains("--odom-topic"),
        "{e}"
    );
}

#[test]
fn missing_topics_and_wrong_types_list_the_bag() {
    let e = read(
        "room_mcap",
        &BagOptions {
            scan_topic: "/base_scan".into(),
            ..BagOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no topic `/base_scan`"), "{e}");
    assert!(e.contains("sensor_msgs/msg/LaserScan topics: /scan"), "{e}");
    assert!(
        e.contains("/chatter") && e.contains("std_msgs/msg/String"),
        "{e}"
    );
    assert!(e.contains("room_mcap"), "{e}");

    let e = read(
        "room_mcap",
        &BagOptions {
            scan_topic: "/chatter".into(),
            ..BagOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("`/chatter` has type `std_msgs/msg/String`, not `sensor_msgs/msg/LaserScan`"),
        "{e}"
    );

    let e = read("room_no_tf", &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no topic `/tf`") && e.contains("/tf_static"),
        "{e}"
    );
}

#[test]
fn missing_transforms_list_the_tf_tree() {
    let e = read("room_no_static", &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no transform from `base_link` to `laser`"),
        "{e}"
    );
    assert!(e.contains("odom → base_link (61 samples"), "{e}");
    assert!(
        e.contains("topics in the bag") && e.contains("sensor_msgs/msg/LaserScan"),
        "{e}"
    );

    let e = read(
        "room_mcap",
        &BagOptions {
            base_frame: "base_footprint".into(),
            ..BagOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no transform from `odom` to `base_footprint`"),
        "{e}"
    );
    assert!(
        e.contains("base_link → laser (static; from /tf_static)"),
        "{e}"
    );
}

#[test]
fn a_single_storage_file_reads_like_its_folder() {
    let file = fixture_bag("room_db3").join("room_db3.db3");
    let a = read_bag(&file, &BagOptions::default()).unwrap();
    assert_same_scans(&a, &read_default("room_db3"), "room_db3.db3");
}

#[test]
fn split_bags_read_every_file_in_order() {
    // A bag whose metadata lists two storage files (here the same data twice, as
    // MCAP and as SQLite3): both are read, counts add up, duplicates keep bag order.
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("split");
    std::fs::create_dir(&bag).unwrap();
    std::fs::copy(
        fixture_bag("room_mcap").join("room_mcap.mcap"),
        bag.join("split_0.mcap"),
    )
    .unwrap();
    std::fs::copy(
        fixture_bag("room_db3").join("room_db3.db3"),
        bag.join("split_1.db3"),
    )
    .unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 9\n  relative_file_paths:\n  - split_0.mcap\n  - split_1.db3\n",
    )
    .unwrap();
    let b = read_bag(&bag, &BagOptions::default()).unwrap();
    assert_eq!(b.info.files.len(), 2);
    assert_eq!(b.log.lasers.len(), 82);
    let scan = b.info.topics.iter().find(|t| t.name == "/scan").unwrap();
    assert_eq!(scan.messages, 82);
    // Each stamp twice; the first of each pair from the first file.
    assert_eq!(b.log.lasers[0].timestamp, b.log.lasers[1].timestamp);
    assert_eq!((b.log.lasers[0].line, b.log.lasers[1].line), (1, 42));
}
