//! CARMEN log files: a streaming reader ([`CarmenReader`], [`open`]), a loader that
//! collects a whole log for the filter ([`read_log`]), and writers for the messages a
//! simulator produces ([`write_flaser`], [`write_robotlaser`], [`write_odom`],
//! [`write_truepos`], [`write_param`]).
//!
//! # Messages
//!
//! | message | layout | record |
//! |---|---|---|
//! | `FLASER` / `RLASER` | `n r1..rn x y theta odom_x odom_y odom_theta ipc host logger` | [`Record::Laser`] / [`Record::RearLaser`] |
//! | `ROBOTLASER1` / `ROBOTLASER2` | `type start fov res max_range accuracy rem_mode n r1..rn k rem1..remk laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fsd ssd turn_axis ipc host logger` | [`Record::Laser`] / [`Record::RearLaser`] |
//! | `ODOM` | `x y theta tv rv accel ipc host logger` | [`Record::Odometry`] |
//! | `TRUEPOS` | `true_x true_y true_theta odom_x odom_y odom_theta ipc host logger` | [`Record::TruePose`] |
//! | `PARAM` | `name value [ipc] host logger` (intel, aces: `name value nohost 0`) | [`Record::Param`] |
//!
//! Other well-formed message names are counted, not errors. The timestamp of every
//! record is the `ipc_timestamp` (the one the relations files refer to).
//!
//! # Laser geometry
//!
//! The laser pose and the robot (odometry) pose of a laser message are both in the
//! odometry frame, so `robot_from_laser = odom_from_robot.inverse() * odom_from_laser`;
//! the odometry the filter uses is the one inside the laser message. When the two
//! poses in a message are identical (intel, aces), the message says nothing about the
//! mounting and `robot_from_laser` is `(offset, 0, 0)` with the offset of a
//! `robot_frontlaser_offset` (`robot_rearlaser_offset`) `PARAM` seen earlier in the
//! file, or the identity. A rear laser's orientation is taken as logged.
//!
//! FLASER carries no angles. We follow CARMEN (`carmen_laser_guess_angle_increment`):
//! beam `i` is at `−π/2 + i·step` with `step = π/180` for 180 or 181 beams, `π/360`
//! for 360 or 361, and `π/(n−1)` otherwise. GMapping lays even counts out
//! symmetrically instead (±1°…±90°, no beam at 0°); the difference is half a degree.
//! A `PARAM` whose name contains `laser` and ends in `resolution` (degrees, e.g.
//! `laser_front_laser_resolution`) sets the step, one ending in `_fov` (degrees) sets
//! the field of view (start = −fov/2, and the step for unusual counts). Names with
//! `rear` apply to RLASER. ROBOTLASER messages use their own start angle and step.
//!
//! # No-return range
//!
//! A reading `>= scan.no_return_range` means "nothing seen" ([`LaserScan::is_return`]).
//! Thresholds are rounded to f32 precision, like the ranges, so a reading logged as
//! the same decimal compares equal. In order of precedence:
//!
//! 1. [`ReadOptions::no_return_range`] (or [`CarmenReader::with_no_return_range`]),
//!    for every laser;
//! 2. ROBOTLASER: the message's `max_range` field (fr-clinic: 81.9; its no-return
//!    readings are 81.91);
//! 3. FLASER/RLASER: a `PARAM` whose name contains `max_range` or `maxrange`, or
//!    contains `laser` and ends in `_max` (e.g. `robot_front_laser_max_range`;
//!    names with `rear` apply to RLASER);
//! 4. FLASER only, in [`read_log`]: the largest range in the whole log, if that exact
//!    value makes up at least 0.1 % of all FLASER readings (and occurs twice or more),
//!    else infinity. A sensor's saturation value shows as such a spike: intel has
//!    81.83 m in 68 313 of 2 453 580 readings (2.8 %), the next value down being
//!    26.37 m (once); aces has 50.0 m in 11 139 of 1 327 320 (0.84 %, so a 1 % rule
//!    would miss it). The streaming reader cannot see ahead and leaves infinity.
//!    The rule is a heuristic for real sensors: a short log without the PARAM, where
//!    the longest beam happens to repeat, would lose those readings; simulators
//!    should write the PARAM (see below).
//!
//! # Order
//!
//! [`read_log`] sorts lasers by timestamp unless [`ReadOptions::keep_file_order`].
//! In intel, 1 612 laser timestamps run backwards (by up to 0.9 s) while the
//! odometry in the messages follows file order, so a filter should step through
//! intel in file order; [`ReadStats::reordered`] counts such messages.
//!
//! # Writing
//!
//! The writers produce logs that [`read_log`] reads back: ranges with the shortest
//! decimal that parses to the same `f32` (bit-exact), poses and timestamps with
//! CARMEN's six decimals (a value read from six decimals is written back unchanged;
//! `robot_from_laser` comes back recomputed from two rounded poses, within about
//! 1e-6). They refuse, with [`std::io::ErrorKind::InvalidInput`] and before writing
//! anything, what the reader would reject or misread. A simulator should write a
//! `PARAM robot_front_laser_max_range` ([`write_param`]) before its FLASER lines, or
//! use ROBOTLASER1 ([`write_robotlaser`]), so that the no-return range comes back.
//!
//! # Errors and limits
//!
//! Each malformed line is a [`CarmenError::Parse`] naming the file and the 1-based
//! line: wrong token count for the beam count, non-numeric, NaN or infinite numbers,
//! negative ranges, beam counts of 0 or over 10 000, invalid UTF-8, lines over 1 MiB.
//! A truncated or corrupt archive is a [`CarmenError::Decompress`]. No input panics.

mod parse;
mod reader;
mod write;

use std::collections::BTreeMap;
use std::path::Path;

use emslam_core::{LaserScan, Pose2};

pub use reader::{CarmenReader, MAX_LINE_BYTES, open};
pub use write::{write_flaser, write_odom, write_param, write_robotlaser, write_truepos};

/// Most beams a laser message may have; larger counts are treated as corruption.
pub const MAX_BEAMS: usize = parse::MAX_BEAMS;

/// One laser scan with the odometry at the time it was taken.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserReading {
    /// `ipc_timestamp`, seconds.
    pub timestamp: f64,
    /// The ranges and their bearings in the laser frame.
    pub scan: LaserScan,
    /// Robot pose in the odometry frame at the time of the scan.
    pub odom_from_robot: Pose2,
    /// Where the laser sits on the robot.
    pub robot_from_laser: Pose2,
    /// 1-based line in the log.
    pub line: usize,
}

/// An `ODOM` message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryReading {
    /// `ipc_timestamp`, seconds.
    pub timestamp: f64,
    /// Robot pose in the odometry frame.
    pub odom_from_robot: Pose2,
    /// 1-based line in the log.
    pub line: usize,
}

/// A `TRUEPOS` message (simulators): the true pose with the odometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruePose {
    /// `ipc_timestamp`, seconds.
    pub timestamp: f64,
    /// True robot pose in the world.
    pub world_from_robot: Pose2,
    /// Robot pose in the odometry frame at the same time.
    pub odom_from_robot: Pose2,
    /// 1-based line in the log.
    pub line: usize,
}

/// One interpreted line of a log.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// A front laser (`FLASER`, `ROBOTLASER1`): what the filter consumes.
    Laser(LaserReading),
    /// Odometry on its own (`ODOM`).
    Odometry(OdometryReading),
    /// Ground truth (`TRUEPOS`).
    TruePose(TruePose),
    /// A configuration parameter (`PARAM`); the value keeps inner spaces.
    Param {
        /// Parameter name.
        name: String,
        /// Parameter value, as text.
        value: String,
        /// 1-based line in the log.
        line: usize,
    },
    /// A rear laser (`RLASER`, `ROBOTLASER2`), kept apart so that it is never mixed
    /// into the front laser's stream by accident.
    RearLaser(LaserReading),
}

/// How [`read_log`] treats its input.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// Count malformed lines in [`ReadStats`] and go on, instead of failing on the
    /// first one. I/O and decompression errors still fail.
    pub skip_bad_lines: bool,
    /// No-return range (metres) for every laser, overriding the log; must be
    /// positive. `None`: the rules in the [module docs](self).
    pub no_return_range: Option<f64>,
    /// Keep front lasers in file order instead of sorting them by timestamp.
    ///
    /// The intel log has 1 612 FLASER messages whose `ipc_timestamp` is earlier than
    /// one before them (by up to 0.9 s) while their odometry follows file order:
    /// summed over consecutive scans, the odometry travels 508 m in file order and
    /// 661 m in timestamp order. A filter that steps through scans wants file order;
    /// look-ups by timestamp want the (default) sorted order.
    pub keep_file_order: bool,
}

/// What [`read_log`] saw besides the records it returns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadStats {
    /// Lines in the file.
    pub lines: usize,
    /// `#` comment lines.
    pub comments: usize,
    /// Malformed lines skipped (with [`ReadOptions::skip_bad_lines`]).
    pub skipped_bad: usize,
    /// The first (up to 10) skipped lines' errors, `file:line: message`.
    pub first_errors: Vec<String>,
    /// Messages of uninterpreted types, by name.
    pub unknown_messages: BTreeMap<String, usize>,
    /// Front laser messages with a timestamp earlier than one before them in the file.
    pub reordered: usize,
    /// Rear laser messages (read, then left out of [`LaserLog::lasers`]).
    pub rear_lasers: usize,
}

/// A whole log, ready for the filter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LaserLog {
    /// Front laser readings, sorted by timestamp (stable: file order among equals),
    /// or in file order with [`ReadOptions::keep_file_order`].
    pub lasers: Vec<LaserReading>,
    /// `TRUEPOS` messages, sorted by timestamp.
    pub true_poses: Vec<TruePose>,
    /// Number of `ODOM` messages (the filter uses the odometry inside laser messages).
    pub odometry_messages: usize,
    /// `PARAM` name/value pairs in file order.
    pub params: Vec<(String, String)>,
    /// Counts and skipped errors.
    pub stats: ReadStats,
}

/// Why a log could not be read.
#[derive(thiserror::Error, Debug)]
pub enum CarmenError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A line is malformed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// The compressed stream is truncated or corrupt.
    #[error("{path}:{line}: truncated or corrupt compressed file ({message})")]
    Decompress {
        /// The file.
        path: String,
        /// The line being read when the data ran out or went bad (1-based).
        line: usize,
        /// What the decompressor said.
        message: String,
    },
    /// The log holds no front laser messages.
    #[error("{path}: no laser messages (FLASER or ROBOTLASER1) in the log")]
    Empty {
        /// The file.
        path: String,
    },
    /// A [`ReadOptions`] value is unusable.
    #[error("invalid read option: {0}")]
    InvalidOption(String),
}

/// How many skipped-line errors [`ReadStats::first_errors`] keeps.
const KEPT_ERRORS: usize = 10;

/// Reads a whole log (plain, gzip or bzip2) into memory, sorted by time.
///
/// Lasers come out sorted by `ipc_timestamp` (a stable sort, so equal stamps keep
/// file order; see [`ReadOptions::keep_file_order`] for why a filter may not want
/// that), with the no-return range settled as described in the [module
/// docs](self). Rear lasers are counted and left out.
///
/// # Errors
/// The first malformed line (unless [`ReadOptions::skip_bad_lines`]), any I/O or
/// decompression error, [`CarmenError::Empty`] when no front laser was read, and
/// [`CarmenError::InvalidOption`] for a non-positive `no_return_range`.
///
/// # Example
/// ```no_run
/// use emslam_io::carmen::{ReadOptions, read_log};
/// let log = read_log("intel.clf.bz2".as_ref(), &ReadOptions::default())?;
/// println!("{} scans", log.lasers.len());
/// # Ok::<(), emslam_io::carmen::CarmenError>(())
/// ```
pub fn read_log(path: &Path, options: &ReadOptions) -> Result<LaserLog, CarmenError> {
    if let Some(r) = options.no_return_range
        && (r.is_nan() || r <= 0.0)
    {
        return Err(CarmenError::InvalidOption(format!(
            "no_return_range must be positive, got {r}"
        )));
    }
    let mut reader = open(path)?.with_no_return_range(options.no_return_range);
    let mut log = LaserLog::default();
    // Indices into `log.lasers` of FLASER readings whose no-return range is open.
    let mut unsettled = Vec::new();
    let mut latest = f64::NEG_INFINITY;
    while let Some(item) = reader.next_item() {
        match item {
            Ok((Record::Laser(laser), settled)) => {
                if laser.timestamp < latest {
                    log.stats.reordered += 1;
                }
                latest = latest.max(laser.timestamp);
                if !settled {
                    unsettled.push(log.lasers.len());
                }
                log.lasers.push(laser);
            }
            Ok((Record::RearLaser(_), _)) => log.stats.rear_lasers += 1,
            Ok((Record::Odometry(_), _)) => log.odometry_messages += 1,
            Ok((Record::TruePose(t), _)) => log.true_poses.push(t),
            Ok((Record::Param { name, value, .. }, _)) => log.params.push((name, value)),
            Err(e @ CarmenError::Parse { .. }) if options.skip_bad_lines => {
                log.stats.skipped_bad += 1;
                if log.stats.first_errors.len() < KEPT_ERRORS {
                    log.stats.first_errors.push(e.to_string());
                }
            }
            Err(e) => return Err(e),
        }
    }
    log.stats.lines = reader.lines_read();
    log.stats.comments = reader.comments();
    log.stats.unknown_messages = reader.unknown_messages().clone();
    if log.lasers.is_empty() {
        return Err(CarmenError::Empty {
            path: reader.source_name().to_string(),
        });
    }
    let no_return =
        no_return_from_maximum(unsettled.iter().map(|&i| &log.lasers[i].scan.ranges[..]));
    for &i in &unsettled {
        log.lasers[i].scan.no_return_range = no_return;
    }
    if !options.keep_file_order {
        log.lasers
            .sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    }
    log.true_poses
        .sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    Ok(log)
}

/// Rule 4 of the module docs: the largest reading, if it is a saturation spike.
fn no_return_from_maximum<'a>(scans: impl Iterator<Item = &'a [f32]> + Clone) -> f64 {
    let mut readings = 0usize;
    let mut max = f32::NEG_INFINITY;
    for ranges in scans.clone() {
        readings += ranges.len();
        for &r in ranges {
            max = max.max(r);
        }
    }
    if readings == 0 {
        return f64::INFINITY;
    }
    let at_max: usize = scans
        .map(|ranges| ranges.iter().filter(|&&r| r == max).count())
        .sum();
    let needed = readings.div_ceil(1000).max(2);
    if at_max >= needed {
        max as f64
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_spike_rule() {
        let many: Vec<Vec<f32>> = (0..100)
            .map(|i| {
                let mut v: Vec<f32> = (0..180)
                    .map(|b| 1.0 + (b as f32) * 0.01 + i as f32 * 0.001)
                    .collect();
                if i % 5 == 0 {
                    v[3] = 81.83;
                }
                v
            })
            .collect();
        // 20 of 18 000 readings (0.11 %) sit at the maximum.
        let r = no_return_from_maximum(many.iter().map(|v| &v[..]));
        assert_eq!(r, 81.83f32 as f64);
        // One reading at the maximum is just a long range.
        let mut one = many.clone();
        for (i, v) in one.iter_mut().enumerate() {
            if i > 0 {
                v[3] = 1.0;
            }
        }
        assert_eq!(
            no_return_from_maximum(one.iter().map(|v| &v[..])),
            f64::INFINITY
        );
        assert_eq!(no_return_from_maximum(std::iter::empty()), f64::INFINITY);
    }
}
