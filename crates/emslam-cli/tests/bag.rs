//! `emslam map` on ROS 2 bags and `--record`: a committed synthetic bag mapped end
//! to end with its recording read back by the `mcap` crate (channels, schemas,
//! counts, stamps, byte-identical across thread counts); damaged bags and bag flags
//! on CARMEN logs fail cleanly; and a bag of fr-clinic maps to the trajectory of the
//! CARMEN log it was made from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use emslam_io::carmen::{ReadOptions, read_log};
use emslam_io::ros::cdr::CdrReader;
use emslam_io::ros::msgs::decode_laser_scan;
use emslam_io::trajectory::{Stamped, write_trajectory};
use emslam_slam::{MappingSession, RbpfConfig};

use crate::bags_or_skip;
use crate::common::{data_file, emslam, listing, stderr};

fn synthetic(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../emslam-io/tests/fixtures/bags")
        .join(name)
}

/// Maps `bag` into `out` with `extra` flags; panics with stderr on failure.
fn map(bag: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "map",
        bag.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = emslam(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A recording's channels (topic → (schema name, schema encoding, message
/// encoding)), message counts per topic, and log times in file order.
struct Recording {
    profile: String,
    channels: BTreeMap<String, (String, String, String)>,
    counts: BTreeMap<String, u64>,
    log_times: Vec<u64>,
    messages: Vec<(String, u64, Vec<u8>)>,
}

fn read_recording(path: &Path) -> Recording {
    let bytes = std::fs::read(path).unwrap();
    let mut profile = String::new();
    for record in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Header(h) = record.unwrap() {
            profile = h.profile;
        }
    }
    let mut r = Recording {
        profile,
        channels: BTreeMap::new(),
        counts: BTreeMap::new(),
        log_times: Vec::new(),
        messages: Vec::new(),
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        r.channels.insert(
            m.channel.topic.clone(),
            (
                schema.name.clone(),
                schema.encoding.clone(),
                m.channel.message_encoding.clone(),
            ),
        );
        *r.counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
        r.log_times.push(m.log_time);
        r.messages
            .push((m.channel.topic.clone(), m.log_time, m.data.into_owned()));
    }
    r
}

#[test]
fn a_bag_maps_end_to_end_and_its_recording_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let record = tmp.path().join("run.mcap");
    map(
        &synthetic("room_mcap"),
        &out,
        &[
            "--record",
            record.to_str().unwrap(),
            "--record-map-period",
            "2",
        ],
    );
    for f in [
        "map.png",
        "map.pgm",
        "map.yaml",
        "trajectory.txt",
        "summary.json",
        "metrics.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing: {:?}", listing(&out));
    }
    // One pose per scan, at the scans' header stamps.
    let traj = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
    let stamps: Vec<&str> = traj
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(stamps.len(), 41);
    assert_eq!(stamps[0], "1700000000.142857");
    assert_eq!(stamps[40], "1700000005.857143");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["bag"]["scan_topic"], "/scan");
    assert_eq!(summary["bag"]["no_return_readings"], 41);
    assert_eq!(summary["unknown_messages"]["/chatter"], 41);

    let r = read_recording(&record);
    assert_eq!(r.profile, "ros2");
    let expected = [
        ("/scan", "sensor_msgs/msg/LaserScan"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/tf_static", "tf2_msgs/msg/TFMessage"),
        ("/particles", "geometry_msgs/msg/PoseArray"),
        ("/uncertainty", "emslam_msgs/msg/Uncertainty"),
        ("/map", "nav_msgs/msg/OccupancyGrid"),
        ("/expected_map", "nav_msgs/msg/OccupancyGrid"),
        ("/trajectory", "nav_msgs/msg/Path"),
    ];
    assert_eq!(r.channels.len(), expected.len(), "{:?}", r.channels.keys());
    for (topic, type_name) in expected {
        let (schema, schema_encoding, encoding) = &r.channels[topic];
        assert_eq!(
            (schema.as_str(), schema_encoding.as_str(), encoding.as_str()),
            (type_name, "ros2msg", "cdr"),
            "{topic}"
        );
    }
    let updates = summary["updates"].as_u64().unwrap();
    assert_eq!(r.counts["/scan"], 41);
    assert_eq!(r.counts["/tf"], 41);
    assert_eq!(r.counts["/tf_static"], 1);
    assert_eq!(r.counts["/particles"], updates);
    assert_eq!(
        r.counts["/uncertainty"],
        summary["uncertainty"]["metrics_rows"].as_u64().unwrap()
    );
    // 5.7 s of log at one map per 2 s of log time, plus the final one.
    assert!((3..=4).contains(&r.counts["/map"]), "{:?}", r.counts);
    assert_eq!(r.counts["/expected_map"], r.counts["/map"]);
    assert_eq!(r.counts["/trajectory"], r.counts["/map"]);
    // The summary counts what the file holds.
    let said: BTreeMap<String, u64> =
        serde_json::from_value(summary["record"]["messages"].clone()).unwrap();
    assert_eq!(said, r.counts);
    // On the log's clock (to the microsecond: the mapper holds stamps as f64 seconds),
    // in order, and every header stamp is its message's log time.
    let (first, last) = (1_700_000_000_142_857_143u64, 1_700_000_005_857_142_863u64);
    assert!(r.log_times.windows(2).all(|w| w[0] <= w[1]));
    assert!(
        r.log_times
            .iter()
            .all(|&t| (first - 1000..=last + 1000).contains(&t)),
        "{:?}",
        (r.log_times.first(), r.log_times.last())
    );
    for (topic, log_time, data) in &r.messages {
        let mut c = CdrReader::new(data).unwrap();
        if topic != "/tf" && topic != "/tf_static" {
            let sec = c.i32().unwrap() as u64;
            let nanosec = c.u32().unwrap() as u64;
            assert_eq!(sec * 1_000_000_000 + nanosec, *log_time, "{topic}");
        }
        if topic == "/scan" {
            // REP 117 again: one +inf, four NaN per scan.
            let s = decode_laser_scan(data).unwrap();
            assert_eq!(s.ranges.iter().filter(|r| **r == f32::INFINITY).count(), 1);
            assert_eq!(s.ranges.iter().filter(|r| r.is_nan()).count(), 4);
            assert_eq!(s.header.frame_id, "laser");
        }
        if topic == "/uncertainty" {
            let frame = c.string().unwrap();
            assert_eq!(frame, "map");
            let (_update, _scan) = (c.u32().unwrap(), c.u32().unwrap());
            let (_distance, emi, emmi) = (c.f64().unwrap(), c.f64().unwrap(), c.f64().unwrap());
            assert!(emi > 0.0 && (0.0..=1.0).contains(&emmi), "{emi} {emmi}");
        }
    }
}

#[test]
fn recordings_are_identical_whatever_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for threads in ["1", "2"] {
        let record = tmp.path().join(format!("run{threads}.mcap"));
        let out = tmp.path().join(format!("out{threads}"));
        let o = emslam(&[
            "--threads",
            threads,
            "map",
            synthetic("room_db3").to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--record",
            record.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        files.push(std::fs::read(&record).unwrap());
    }
    assert!(
        files[0] == files[1],
        "the recordings differ between 1 and 2 threads"
    );
}

#[test]
fn damaged_bags_fail_cleanly_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let good = std::fs::read(synthetic("room_mcap").join("room_mcap.mcap")).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &good[..good.len() / 2]).unwrap();
    let out = tmp.path().join("out");
    let record = tmp.path().join("run.mcap");
    let o = emslam(&[
        "map",
        cut.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--record",
        record.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cut.mcap") && err.contains("truncated"),
        "{err}"
    );
    assert!(
        listing(&out).is_empty() && !record.exists(),
        "{:?}",
        listing(tmp.path())
    );

    // A missing topic lists what the bag has.
    let o = emslam(&[
        "map",
        synthetic("room_db3").to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--scan-topic",
        "/base_scan",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no topic `/base_scan`") && err.contains("/chatter"),
        "{err}"
    );
    assert!(listing(&out).is_empty());
}

#[test]
fn bag_flags_are_refused_for_carmen_logs() {
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("one.clf");
    let ranges = vec!["1.0"; 180].join(" ");
    std::fs::write(
        &log,
        format!("FLASER 180 {ranges} 0 0 0 0 0 0 1.0 host 1.0\n"),
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = emslam(&[
        "map",
        log.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--odom-topic",
        "/odom",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("not a ROS 2 bag") && err.contains("--odom-topic"),
        "{err}"
    );
}

/// The bag of the first 300 scans of fr-clinic maps to the trajectory the CARMEN
/// lines it was made of map to, once the CARMEN side carries what the bag carries:
/// the exact 0.22 m mounting (CARMEN derives it per message from two poses rounded to
/// 1e-6 m) and float32 angles. Those two roundings are the only differences between
/// the inputs (see emslam-io's `rosbag::real_data`), but the filter amplifies them:
/// on the first 1000 scans the unpatched trajectories part by up to 9 m, and the
/// CARMEN log alone, mapped once with its per-message mounting and once with 0.22 m,
/// gives trajectories 5.6 m apart.
#[test]
fn a_real_bag_maps_to_the_trajectory_of_its_carmen_log() {
    let Some(log) = data_file("fr-clinic/fr-clinic_robotlaser.clf.bz2") else {
        return;
    };
    let bags = bags_or_skip!(&log, Some(300));
    let tmp = tempfile::tempdir().unwrap();
    let mut from_bags = Vec::new();
    for storage in ["mcap", "db3"] {
        let out = tmp.path().join(storage);
        map(&bags.path().join(storage), &out, &["--metrics-every", "0"]);
        from_bags.push(std::fs::read_to_string(out.join("trajectory.txt")).unwrap());
    }
    assert_eq!(
        from_bags[0], from_bags[1],
        "MCAP and SQLite3 bags map differently"
    );

    let mut carmen = read_log(
        &bags.path().join("log.clf"),
        &ReadOptions {
            keep_file_order: true,
            ..ReadOptions::default()
        },
    )
    .unwrap();
    for l in &mut carmen.lasers {
        l.robot_from_laser = emslam_core::Pose2::new(0.22, 0.0, 0.0);
        l.scan.angle_start = f64::from(l.scan.angle_start as f32);
        l.scan.angle_step = f64::from(l.scan.angle_step as f32);
    }
    let mut session = MappingSession::new(RbpfConfig::default()).unwrap();
    for l in &carmen.lasers {
        session.process(l.odom_from_robot, l.robot_from_laser, &l.scan);
    }
    let stamped: Vec<Stamped> = carmen
        .lasers
        .iter()
        .zip(session.corrected_trajectory())
        .map(|(l, pose)| Stamped {
            timestamp: l.timestamp,
            pose,
        })
        .collect();
    let mut text = Vec::new();
    write_trajectory(&mut text, &stamped).unwrap();
    let expected = String::from_utf8(text).unwrap();
    let poses = |s: &str| -> Vec<(String, [f64; 3])> {
        s.lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| {
                let v: Vec<&str> = l.split_whitespace().collect();
                let n = |i: usize| v[i].parse::<f64>().unwrap();
                (v[0].to_string(), [n(1), n(2), n(3)])
            })
            .collect()
    };
    let (got, want) = (poses(&from_bags[0]), poses(&expected));
    assert_eq!(got.len(), 300);
    // Equal to the printed precision: the odometry's yaw went through a quaternion
    // (4e-16 rad), which may move a last decimal.
    for ((ta, a), (tb, b)) in got.iter().zip(&want) {
        assert_eq!(ta, tb);
        let worst = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
        assert!(worst <= 1.5e-6, "at {ta}: {a:?} vs {b:?}");
    }
}
