//! `emslam map --record run.mcap`: what the filter did, as ROS 2 messages in an
//! MCAP file ([`emslam_io::record`]) that Foxglove replays on the log's clock.
//!
//! | topic | type | when |
//! |---|---|---|
//! | `/scan` | `sensor_msgs/msg/LaserScan` | every scan (REP 117: no-returns as `+inf`) |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | every scan: `map` → odom (the filter's correction) and odom → base (the odometry) |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | once: base → laser |
//! | `/particles` | `geometry_msgs/msg/PoseArray` | every filter update: every particle's pose in `map` |
//! | `/uncertainty` | `emslam_msgs/msg/Uncertainty` | every measured update (`--metrics-every`): EMI, EMMI, N_eff, particle area, joint and path entropy, closures |
//! | `/map` | `nav_msgs/msg/OccupancyGrid` | every `--record-map-period` s of log time (default 30), and at the end: the best particle's map |
//! | `/expected_map` | `nav_msgs/msg/OccupancyGrid` | with `/map`: the expected map |
//! | `/trajectory` | `nav_msgs/msg/Path` | with `/map`: the best particle's path, one pose per update |
//!
//! The grids and the path grow with the map and are the bulk of a recording, so
//! they are throttled; everything else is small. Frames: `map`, and the bag's odom,
//! base and laser frames (`odom`, `base_link`, `laser` for CARMEN logs).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use emslam_core::Pose2;
use emslam_io::carmen::{LaserLog, LaserReading};
use emslam_io::mapimage;
use emslam_io::record::{Recorder, occupancy_grid};
use emslam_io::ros::geometry::Transform3;
use emslam_io::ros::msgs::{Header, LaserScanMsg, Nanos, TransformStamped, UncertaintyMsg};
use emslam_io::rosbag::BagInfo;
use emslam_slam::uncertainty::{UncertaintyConfig, measure_with_map};
use emslam_slam::{Rbpf, StepReport};

use crate::metrics::Row;

/// Flags of the recording.
#[derive(Args, Debug)]
#[command(next_help_heading = "Recording")]
pub struct RecordArgs {
    /// Write an MCAP file of the run that Foxglove opens (ROS 2 messages in CDR, as
    /// rosbag2 writes them): scans, tf, particles and the measures at every scan or
    /// update; the map, the expected map and the best trajectory every
    /// --record-map-period seconds of log time and at the end.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Seconds of log time between the maps, expected maps and trajectories of the
    /// recording. They are its bulk and cost: a 130 m × 95 m map is ~1.3 MB per
    /// publication compressed (fr-clinic's first 606 s: 29 MB and +22 % run time at
    /// 30 s, 136 MB at 5 s).
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 30.0,
        requires = "record"
    )]
    pub record_map_period: f64,
}

/// Frame names of the recording.
struct Frames {
    map: String,
    odom: String,
    base: String,
    laser: String,
}

/// A recording in progress.
pub struct Recording {
    recorder: Recorder,
    frames: Frames,
    period_ns: Nanos,
    last_map: Option<Nanos>,
    /// Stamp of each filter update's scan, by update.
    update_stamps: Vec<Nanos>,
    last_stamp: Nanos,
    static_sent: bool,
}

fn nanos(seconds: f64) -> Nanos {
    (seconds * 1e9).round() as Nanos
}

fn header(stamp: Nanos, frame: &str) -> Header {
    Header {
        stamp,
        frame_id: frame.to_string(),
    }
}

fn stamped(stamp: Nanos, parent: &str, child: &str, pose: &Pose2) -> TransformStamped {
    TransformStamped {
        header: header(stamp, parent),
        child_frame_id: child.to_string(),
        transform: Transform3::from_pose2(pose),
    }
}

impl RecordArgs {
    /// Starts the recording, if one was asked for.
    pub fn start(
        &self,
        log: &LaserLog,
        bag: Option<&BagInfo>,
    ) -> anyhow::Result<Option<Recording>> {
        let Some(path) = &self.record else {
            return Ok(None);
        };
        anyhow::ensure!(
            self.record_map_period.is_finite() && self.record_map_period >= 0.0,
            "--record-map-period must be ≥ 0 seconds, got {}",
            self.record_map_period
        );
        if let Some(first) = log.lasers.first() {
            anyhow::ensure!(
                first.timestamp >= 0.0,
                "cannot record {}: the log's clock starts before 1970 ({} s)",
                path.display(),
                first.timestamp
            );
        }
        let frames = match bag {
            Some(b) => Frames {
                map: "map".into(),
                odom: b.odom_frame.clone(),
                base: b.base_frame.clone(),
                laser: b.lasers.first().map_or("laser".into(), |l| l.frame.clone()),
            },
            None => Frames {
                map: "map".into(),
                odom: "odom".into(),
                base: "base_link".into(),
                laser: "laser".into(),
            },
        };
        let recorder = Recorder::create(path)
            .with_context(|| format!("cannot start the recording {}", path.display()))?;
        Ok(Some(Recording {
            recorder,
            frames,
            period_ns: nanos(self.record_map_period),
            last_map: None,
            update_stamps: Vec::new(),
            last_stamp: 0,
            static_sent: false,
        }))
    }
}

/// The scan as REP 117 wants it: no-returns `+inf`, invalid readings NaN.
fn scan_message(laser: &LaserReading, stamp: Nanos, frame: &str) -> LaserScanMsg {
    let s = &laser.scan;
    let n = s.ranges.len();
    LaserScanMsg {
        header: header(stamp, frame),
        angle_min: s.angle_start as f32,
        angle_max: (s.angle_start + s.angle_step * n.saturating_sub(1) as f64) as f32,
        angle_increment: s.angle_step as f32,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.0,
        range_max: s.no_return_range as f32,
        ranges: s
            .ranges
            .iter()
            .map(|&r| {
                if s.is_return(r) || r.is_nan() {
                    r
                } else if f64::from(r) >= s.no_return_range {
                    f32::INFINITY
                } else {
                    f32::NAN
                }
            })
            .collect(),
    }
}

impl Recording {
    /// Call after the filter processed `laser` (scan `scan`); `row` is the metrics
    /// recorder's latest row.
    pub fn after_scan(
        &mut self,
        filter: &Rbpf,
        scan: usize,
        laser: &LaserReading,
        report: &StepReport,
        row: Option<&Row>,
    ) -> anyhow::Result<()> {
        let stamp = nanos(laser.timestamp).max(self.last_stamp);
        self.last_stamp = stamp;
        let f = &self.frames;
        if !self.static_sent {
            let mount = stamped(stamp, &f.base, &f.laser, &laser.robot_from_laser);
            self.recorder.transforms("/tf_static", stamp, &[mount])?;
            self.static_sent = true;
        }
        self.recorder
            .scan("/scan", &scan_message(laser, stamp, &f.laser))?;
        if let Some(best) = filter.best() {
            // The best particle's pose now: its pose at the last update, moved by the
            // odometry since, as the session's trajectory does.
            let odometry_at_update = filter.update_odometry().last().copied();
            let map_from_base = odometry_at_update.map_or(best.world_from_robot, |o| {
                best.world_from_robot * o.between(&laser.odom_from_robot)
            });
            let map_from_odom = map_from_base * laser.odom_from_robot.inverse();
            let tf = [
                stamped(stamp, &f.map, &f.odom, &map_from_odom),
                stamped(stamp, &f.odom, &f.base, &laser.odom_from_robot),
            ];
            self.recorder.transforms("/tf", stamp, &tf)?;
        }
        let Some(update) = report.update else {
            return Ok(());
        };
        self.update_stamps.resize(update + 1, stamp);
        self.update_stamps[update] = stamp;
        let poses: Vec<Transform3> = filter
            .particles()
            .iter()
            .map(|p| Transform3::from_pose2(&p.world_from_robot))
            .collect();
        self.recorder
            .poses("/particles", &header(stamp, &self.frames.map), &poses)?;
        if let Some(r) = row.filter(|r| r.update == update) {
            let m = &r.measures;
            self.recorder.uncertainty(
                "/uncertainty",
                &UncertaintyMsg {
                    header: header(stamp, &self.frames.map),
                    update: update as u32,
                    scan: scan as u32,
                    distance_m: r.distance_m,
                    emi_bits: m.emi_bits,
                    emmi: m.emmi,
                    em_observed_cells: m.em_observed_cells,
                    joint_entropy_nats: m.joint_entropy_nats,
                    path_entropy_nats: m.path_entropy_nats,
                    n_eff: m.n_eff,
                    n_eff_before_resampling: r.n_eff_before_resampling,
                    particle_area_m2: m.particle_area_m2,
                    resampled: r.resampled,
                    closure_emmi: r.closures.emmi,
                    closure_n_eff: r.closures.n_eff,
                    closure_particle_area: r.closures.particle_area,
                },
            )?;
        }
        if self.last_map.is_none_or(|t| stamp - t >= self.period_ns) {
            self.publish_maps(filter, stamp)?;
        }
        Ok(())
    }

    /// The best map, the expected map and the best path at `stamp`.
    fn publish_maps(&mut self, filter: &Rbpf, stamp: Nanos) -> anyhow::Result<()> {
        self.last_map = Some(stamp);
        let Some(best) = filter.best() else {
            return Ok(());
        };
        let map_header = header(stamp, &self.frames.map);
        if let Some(img) = mapimage::image_from_grid(&best.grid, 0) {
            self.recorder
                .grid("/map", &occupancy_grid(&img, map_header.clone()))?;
        }
        let (_, em) = measure_with_map(filter, &UncertaintyConfig::default())
            .context("cannot build the expected map for the recording")?;
        if let Some(img) = mapimage::image_from_expected_map(&em, 0) {
            self.recorder
                .grid("/expected_map", &occupancy_grid(&img, map_header.clone()))?;
        }
        let path: Vec<(Nanos, Transform3)> = best
            .node
            .path()
            .iter()
            .map(|(update, pose)| {
                let t = self.update_stamps.get(*update).copied().unwrap_or(stamp);
                (t, Transform3::from_pose2(pose))
            })
            .collect();
        self.recorder.path("/trajectory", &map_header, &path)?;
        Ok(())
    }

    /// Publishes the final maps (unless just published) and closes the file;
    /// returns the summary's part about the recording.
    pub fn finish(mut self, filter: &Rbpf) -> anyhow::Result<serde_json::Value> {
        if self.last_map != Some(self.last_stamp) {
            self.publish_maps(filter, self.last_stamp)?;
        }
        let s = self.recorder.finish()?;
        Ok(json!({
            "path": s.path.display().to_string(),
            "bytes": s.bytes,
            "messages": s.messages,
            "map_period_s": self.period_ns as f64 * 1e-9,
        }))
    }
}
