//! `emslam map` on ROS 2 bags: the flags that choose topics and frames, and the
//! summary of what the bag held. The reading itself is [`emslam_io::rosbag`].

use std::path::Path;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use emslam_io::rosbag::{BagInfo, BagLog, BagOptions, read_bag};

/// Flags for ROS 2 bag input.
#[derive(Args, Debug, Default)]
#[command(next_help_heading = "ROS 2 bags (a rosbag2 folder, .mcap or .db3)")]
pub struct BagArgs {
    /// sensor_msgs/msg/LaserScan topic [default: /scan]
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// Odometry frame: odometry is the transform odom → base at each scan's stamp
    /// [default: odom]
    #[arg(long, value_name = "FRAME")]
    pub odom_frame: Option<String>,
    /// The robot's frame, whose trajectory is written [default: base_link]
    #[arg(long, value_name = "FRAME")]
    pub base_frame: Option<String>,
    /// Take odometry from this nav_msgs/msg/Odometry topic instead of /tf
    #[arg(long, value_name = "TOPIC")]
    pub odom_topic: Option<String>,
    /// tf topic [default: /tf]
    #[arg(long, value_name = "TOPIC")]
    pub tf_topic: Option<String>,
    /// Static tf topic, where the laser's mounting is [default: /tf_static]
    #[arg(long, value_name = "TOPIC")]
    pub tf_static_topic: Option<String>,
}

impl BagArgs {
    /// The flags given on the command line, by name.
    fn given(&self) -> Vec<&'static str> {
        [
            ("--scan-topic", self.scan_topic.is_some()),
            ("--odom-frame", self.odom_frame.is_some()),
            ("--base-frame", self.base_frame.is_some()),
            ("--odom-topic", self.odom_topic.is_some()),
            ("--tf-topic", self.tf_topic.is_some()),
            ("--tf-static-topic", self.tf_static_topic.is_some()),
        ]
        .into_iter()
        .filter_map(|(name, set)| set.then_some(name))
        .collect()
    }

    /// Fails when bag flags were given for an input that is not a bag.
    pub fn refuse_for(&self, input: &Path) -> anyhow::Result<()> {
        let given = self.given();
        anyhow::ensure!(
            given.is_empty(),
            "{} is a CARMEN log, not a ROS 2 bag: {} only apply to bags",
            input.display(),
            given.join(", ")
        );
        Ok(())
    }

    /// The reader's options: the flags over the defaults.
    pub fn options(&self, skip_bad_messages: bool) -> BagOptions {
        let d = BagOptions::default();
        BagOptions {
            scan_topic: self.scan_topic.clone().unwrap_or(d.scan_topic),
            odom_frame: self.odom_frame.clone().unwrap_or(d.odom_frame),
            base_frame: self.base_frame.clone().unwrap_or(d.base_frame),
            odom_topic: self.odom_topic.clone(),
            tf_topic: self.tf_topic.clone().unwrap_or(d.tf_topic),
            tf_static_topic: self.tf_static_topic.clone().unwrap_or(d.tf_static_topic),
            skip_bad_messages,
        }
    }

    /// Reads the bag at `path`.
    pub fn read(&self, path: &Path, skip_bad_messages: bool) -> anyhow::Result<BagLog> {
        read_bag(path, &self.options(skip_bad_messages))
            .with_context(|| format!("cannot map the ROS 2 bag {}", path.display()))
    }
}

/// The bag's part of `summary.json`.
pub fn summary(info: &BagInfo) -> serde_json::Value {
    json!({
        "files": info.files.iter().map(|(p, f)| json!({"path": p.display().to_string(), "storage": f.name()})).collect::<Vec<_>>(),
        "topics": info.topics.iter().map(|t| json!({"name": t.name, "type": t.type_name, "messages": t.messages})).collect::<Vec<_>>(),
        "scan_topic": info.scan_topic,
        "odometry": info.odometry_source,
        "lasers": info.lasers.iter().map(|l| json!({
            "frame": l.frame,
            "base_from_laser": [l.base_from_laser.x, l.base_from_laser.y, l.base_from_laser.theta],
            "upside_down": l.upside_down,
            "tilt_deg": l.tilt_rad.to_degrees(),
        })).collect::<Vec<_>>(),
        "scan_messages": info.scan_messages,
        "scans_without_transform": info.scans_without_transform,
        "no_return_readings": info.no_return_readings,
        "invalid_readings": info.invalid_readings,
        "bad_messages": info.bad_messages,
        "damaged_files": info.damaged_files,
        "first_problems": info.first_problems,
    })
}

/// One line for the terminal when scans were dropped or files were damaged.
pub fn warnings(info: &BagInfo) -> Vec<String> {
    let mut out = Vec::new();
    if info.scans_without_transform > 0 {
        out.push(format!(
            "{} of {} scans left out: no transform at their stamp (see summary.json)",
            info.scans_without_transform, info.scan_messages
        ));
    }
    if info.bad_messages > 0 {
        out.push(format!("{} malformed messages skipped", info.bad_messages));
    }
    for d in &info.damaged_files {
        out.push(format!("damaged: {d}"));
    }
    out
}
