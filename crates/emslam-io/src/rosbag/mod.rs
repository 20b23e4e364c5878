//! ROS 2 bags (rosbag2) as laser logs, without ROS: a bag folder with
//! `metadata.yaml`, or one `.mcap` or `.db3` file, becomes the same [`LaserLog`]
//! a CARMEN log does, so the mapper cannot tell them apart.
//!
//! # What is read
//!
//! | topic (default) | type | used for |
//! |---|---|---|
//! | `/scan` | `sensor_msgs/msg/LaserScan` | the scans |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | odometry: `odom` → `base_link` at each scan's stamp |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | the laser's mounting: `base_link` → the scan's `frame_id` |
//! | an odometry topic, if given | `nav_msgs/msg/Odometry` | odometry instead of `/tf` |
//!
//! Every scan gets, at its header stamp, `odom_from_robot` = the transform
//! `odom` → `base_link` and `robot_from_laser` = `base_link` → `frame_id`, each
//! through any chain of frames (`odom` → `base_footprint` → `base_link`, a mount
//! frame between `base_link` and the laser), interpolated between the samples
//! around the stamp as `tf2` does ([`tf`]). Both are projected onto the plane of
//! `base_link`: heights, roll and pitch are dropped. A laser mounted upside down
//! (its z axis pointing down) has its beams mirrored; one tilted more than
//! [`MAX_LASER_TILT_RAD`] is refused. With an odometry topic, its messages
//! (`header.frame_id` → `child_frame_id`) replace any `/tf` edge with the same
//! child. Scans whose stamp lies outside the transforms' time span (typically a
//! few at either end) are left out and counted ([`BagInfo::scans_without_transform`]),
//! as a ROS node would drop them.
//!
//! Scans come out sorted by header stamp (stable: bag order among equal stamps);
//! [`crate::carmen::LaserReading::line`] is the scan's 1-based index among the scan
//! topic's messages in bag order, [`crate::carmen::ReadStats::reordered`] counts
//! scans stamped earlier than one received before them, and
//! [`crate::carmen::ReadStats::unknown_messages`] counts the messages of every topic
//! not read, by topic.
//!
//! # Ranges (REP 117)
//!
//! A finite reading within `[range_min, range_max]` is a return; `+inf` means no
//! return (nothing within `range_max`: free space along the beam); `NaN`, `-inf`
//! (too close) and finite readings outside the range are invalid and carry nothing.
//! In the [`LaserScan`] handed on, invalid readings are `NaN`, no-returns are
//! [`NO_RETURN`], and `no_return_range` lies just above `range_max`, so every
//! return is [`LaserScan::is_return`] and every no-return clears free space.
//!
//! # Errors
//!
//! Every problem is a [`BagError`] naming the file, and for a message its topic,
//! its index and its stamp. A missing or mistyped topic lists the bag's topics and
//! types; a missing transform lists every transform edge the bag has. Storage
//! files are told apart by their first bytes; rosbag2's zstd compression (`FILE`
//! or `MESSAGE` mode) and zstd-compressed MCAP chunks are read; lz4 chunks are an
//! error saying so. No input panics.
//!
//! # Example
//! ```no_run
//! use emslam_io::rosbag::{BagOptions, read_bag};
//! let bag = read_bag("run1/".as_ref(), &BagOptions::default())?;
//! println!("{} scans from {}", bag.log.lasers.len(), bag.info.scan_topic);
//! # Ok::<(), emslam_io::rosbag::BagError>(())
//! ```

mod metadata;
mod storage;
pub mod tf;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use emslam_core::{LaserScan, Pose2};

use crate::carmen::{LaserLog, LaserReading, ReadStats};
use crate::ros::geometry::Transform3;
use crate::ros::msgs::{self, LaserScanMsg, Nanos};

pub use metadata::{BagFiles, Compression, resolve};
pub use storage::{Format, TopicInfo};
use tf::{LookupError, TfBuffer, seconds};

/// The reading that stands for "no return" (REP 117's `+inf`) in the scans handed
/// on: finite, so that the grid's beam model clears free space along it.
pub const NO_RETURN: f32 = f32::MAX;

/// Most beams a scan may have; more is taken for corruption.
pub const MAX_BEAMS: usize = 100_000;

/// Largest angle between the laser's scan plane and `base_link`'s x–y plane that a
/// 2-D mapper accepts (about 11.5°).
pub const MAX_LASER_TILT_RAD: f64 = 0.2;

/// How many per-message problems [`BagInfo::first_problems`] keeps.
const KEPT_PROBLEMS: usize = 10;

const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
const ODOMETRY: &str = "nav_msgs/msg/Odometry";

/// Which topics and frames to use.
#[derive(Clone, Debug, PartialEq)]
pub struct BagOptions {
    /// The `sensor_msgs/msg/LaserScan` topic.
    pub scan_topic: String,
    /// The odometry frame.
    pub odom_frame: String,
    /// The robot's body frame, whose trajectory is estimated.
    pub base_frame: String,
    /// A `nav_msgs/msg/Odometry` topic to take odometry from instead of `/tf`.
    pub odom_topic: Option<String>,
    /// The `tf2_msgs/msg/TFMessage` topic of time-varying transforms.
    pub tf_topic: String,
    /// The `tf2_msgs/msg/TFMessage` topic of static transforms.
    pub tf_static_topic: String,
    /// Skip (and count) messages that do not decode, and stop at a truncated or
    /// corrupt MCAP's damage, instead of failing.
    pub skip_bad_messages: bool,
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            scan_topic: "/scan".into(),
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
            odom_topic: None,
            tf_topic: "/tf".into(),
            tf_static_topic: "/tf_static".into(),
            skip_bad_messages: false,
        }
    }
}

/// How a laser frame sits on the robot.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserMount {
    /// The scans' `frame_id`.
    pub frame: String,
    /// `base_from_laser` projected on the plane, at the first scan.
    pub base_from_laser: Pose2,
    /// Whether the laser is upside down (beams mirrored).
    pub upside_down: bool,
    /// Angle between its scan plane and the base's x–y plane, radians.
    pub tilt_rad: f64,
}

/// What a bag held and how it was read, besides the scans.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BagInfo {
    /// Storage files read, in order, with their format.
    pub files: Vec<(PathBuf, Format)>,
    /// Every topic of the bag, counts summed over the files.
    pub topics: Vec<TopicInfo>,
    /// The scan topic.
    pub scan_topic: String,
    /// Where odometry came from, in words.
    pub odometry_source: String,
    /// The odometry frame (leading `/` dropped).
    pub odom_frame: String,
    /// The robot's frame, whose poses the trajectory holds.
    pub base_frame: String,
    /// The laser frames met, with their mounting.
    pub lasers: Vec<LaserMount>,
    /// Scan messages in the bag.
    pub scan_messages: usize,
    /// Scans left out because their stamp is outside the transforms' time span.
    pub scans_without_transform: usize,
    /// Readings that were `+inf` (no return).
    pub no_return_readings: u64,
    /// Readings that were invalid (NaN, `-inf`, outside `[range_min, range_max]`).
    pub invalid_readings: u64,
    /// Messages skipped as malformed (with [`BagOptions::skip_bad_messages`]).
    pub bad_messages: usize,
    /// The first few problems (bad messages, scans without transforms, damage).
    pub first_problems: Vec<String>,
    /// Damaged storage files that were read up to the damage.
    pub damaged_files: Vec<String>,
    /// The transform edges, one per line (for reports).
    pub transforms: String,
}

/// A bag read into the filter's representation.
#[derive(Clone, Debug, PartialEq)]
pub struct BagLog {
    /// The scans with odometry and mounting, as for a CARMEN log.
    pub log: LaserLog,
    /// What else the bag said.
    pub info: BagInfo,
}

/// Why a bag could not be read.
#[derive(thiserror::Error, Debug)]
pub enum BagError {
    /// A file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A file is not what it should be (not MCAP or SQLite, truncated, corrupt,
    /// bad `metadata.yaml`).
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Valid, but something this reader does not do (lz4 chunks, ROS 1 messages).
    #[error("{path}: {message}")]
    Unsupported {
        /// The file.
        path: String,
        /// What it is.
        message: String,
    },
    /// One message is malformed.
    #[error("{path}: {topic} message {index}{stamp}: {message}")]
    Message {
        /// The storage file.
        path: String,
        /// Its topic.
        topic: String,
        /// 1-based index among the topic's messages.
        index: u64,
        /// `" (stamp … s)"` when the stamp could be read, else empty.
        stamp: String,
        /// What is wrong.
        message: String,
    },
    /// A needed topic is absent or has the wrong type.
    #[error("{path}: {message}\n{listing}")]
    Topic {
        /// The bag.
        path: String,
        /// What is missing, and which option names it.
        message: String,
        /// The bag's topics and types.
        listing: String,
    },
    /// A needed transform is absent, or unusable.
    #[error("{path}: {message}\ntransforms in the bag:\n{transforms}{listing}")]
    Transform {
        /// The bag.
        path: String,
        /// What is missing.
        message: String,
        /// Every edge of the bag's tf tree.
        transforms: String,
        /// The bag's topics and types.
        listing: String,
    },
    /// A [`BagOptions`] value is unusable.
    #[error("invalid bag option: {0}")]
    InvalidOption(String),
}

impl BagError {
    /// The error with `tmp` (a decompressed copy) replaced by `original` in its path.
    fn with_path(self, original: &Path, tmp: &Path) -> BagError {
        let tmp = tmp.display().to_string();
        let fix = |p: String| {
            if p == tmp {
                original.display().to_string()
            } else {
                p
            }
        };
        match self {
            BagError::Io { path, source } => BagError::Io {
                path: fix(path),
                source,
            },
            BagError::Format { path, message } => BagError::Format {
                path: fix(path),
                message,
            },
            BagError::Unsupported { path, message } => BagError::Unsupported {
                path: fix(path),
                message,
            },
            BagError::Message {
                path,
                topic,
                index,
                stamp,
                message,
            } => BagError::Message {
                path: fix(path),
                topic,
                index,
                stamp,
                message,
            },
            other => other,
        }
    }
}

/// Whether `path` is meant as a ROS 2 bag: a folder, a file named `.mcap` or
/// `.db3` (or `.mcap.zstd`, `.db3.zstd`), or a file that starts with the MCAP or
/// SQLite magic bytes whatever its name. Anything else is left to the CARMEN
/// reader.
pub fn is_bag(path: &Path) -> bool {
    if path.is_dir() {
        return true;
    }
    let name = path.to_string_lossy();
    let base = name.strip_suffix(".zstd").unwrap_or(&name);
    if base.ends_with(".mcap") || base.ends_with(".db3") {
        return true;
    }
    let mut magic = [0u8; 16];
    let Ok(n) = std::fs::File::open(path).and_then(|mut f| std::io::Read::read(&mut f, &mut magic))
    else {
        return false;
    };
    magic[..n].starts_with(mcap::MAGIC) || magic[..n].starts_with(b"SQLite format 3\0")
}

/// Which role a topic plays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Scan,
    Tf,
    TfStatic,
    Odometry,
}

impl Role {
    fn expected_type(self) -> &'static str {
        match self {
            Role::Scan => LASER_SCAN,
            Role::Tf | Role::TfStatic => TF_MESSAGE,
            Role::Odometry => ODOMETRY,
        }
    }
}

/// `tf2` drops a leading `/` (a ROS 1 habit) from frame names.
fn frame_name(f: &str) -> &str {
    f.trim_start_matches('/')
}

/// A decoded scan waiting for its transforms.
struct PendingScan {
    msg: LaserScanMsg,
    /// 1-based index among the scan topic's messages.
    index: u64,
}

/// Everything gathered in the pass over the storage files.
struct Gathered<'o> {
    options: &'o BagOptions,
    scans: Vec<PendingScan>,
    tf_moving: Vec<(String, String, Nanos, Transform3)>,
    tf_static: Vec<(String, String, Transform3)>,
    odometry: Vec<(String, String, Nanos, Transform3)>,
    /// Messages seen per role (any type), for indices in errors.
    counts: BTreeMap<String, u64>,
    /// Wanted topics met with another type: topic → type.
    mistyped: BTreeMap<String, String>,
    info: BagInfo,
}

impl Gathered<'_> {
    fn role(&self, topic: &str) -> Option<Role> {
        let o = self.options;
        if topic == o.scan_topic {
            Some(Role::Scan)
        } else if o.odom_topic.as_deref() == Some(topic) {
            Some(Role::Odometry)
        } else if topic == o.tf_topic {
            Some(Role::Tf)
        } else if topic == o.tf_static_topic {
            Some(Role::TfStatic)
        } else {
            None
        }
    }

    fn problem(&mut self, text: String) {
        if self.info.first_problems.len() < KEPT_PROBLEMS {
            self.info.first_problems.push(text);
        }
    }

    fn add(&mut self, file: &Path, m: storage::RawMessage<'_>) -> Result<(), BagError> {
        let topic = &m.topic.name;
        let Some(role) = self.role(topic) else {
            return Ok(());
        };
        let index = {
            let c = self.counts.entry(topic.clone()).or_insert(0);
            *c += 1;
            *c
        };
        if m.topic.type_name != role.expected_type() {
            self.mistyped
                .insert(topic.clone(), m.topic.type_name.clone());
            return Ok(());
        }
        if !m.topic.encoding.eq_ignore_ascii_case("cdr") {
            return Err(BagError::Unsupported {
                path: file.display().to_string(),
                message: format!(
                    "{topic} is serialized as `{}`; only ROS 2's CDR is read (a ROS 1 bag \
                     converted to MCAP keeps ros1 encoding: convert it with `rosbags-convert`)",
                    m.topic.encoding
                ),
            });
        }
        let bad = |message: String, stamp: Option<Nanos>| BagError::Message {
            path: file.display().to_string(),
            topic: topic.clone(),
            index,
            stamp: stamp.map_or(String::new(), |s| format!(" (stamp {} s)", seconds(s))),
            message,
        };
        let outcome: Result<(), BagError> = match role {
            Role::Scan => match msgs::decode_laser_scan(m.data) {
                Ok(msg) => {
                    self.scans.push(PendingScan { msg, index });
                    Ok(())
                }
                Err(e) => Err(bad(format!("not a valid LaserScan: {e}"), None)),
            },
            Role::Tf | Role::TfStatic => match msgs::decode_tf_message(m.data) {
                Ok(transforms) => transforms.into_iter().try_for_each(|t| {
                    let parent = frame_name(&t.header.frame_id).to_string();
                    let child = frame_name(&t.child_frame_id).to_string();
                    let Some(transform) = t.transform.checked() else {
                        return Err(bad(
                            format!(
                                "transform {parent} → {child} is not finite or its quaternion \
                                 is not unit ({:?})",
                                t.transform.rotation
                            ),
                            Some(t.header.stamp),
                        ));
                    };
                    if parent.is_empty() || child.is_empty() || parent == child {
                        return Err(bad(
                            format!("transform `{parent}` → `{child}` has an unusable frame name"),
                            Some(t.header.stamp),
                        ));
                    }
                    if role == Role::TfStatic {
                        self.tf_static.push((parent, child, transform));
                    } else {
                        self.tf_moving
                            .push((parent, child, t.header.stamp, transform));
                    }
                    Ok(())
                }),
                Err(e) => Err(bad(format!("not a valid TFMessage: {e}"), None)),
            },
            Role::Odometry => match msgs::decode_odometry(m.data) {
                Ok(o) => match o.pose.checked() {
                    Some(pose) => {
                        self.odometry.push((
                            frame_name(&o.header.frame_id).to_string(),
                            frame_name(&o.child_frame_id).to_string(),
                            o.header.stamp,
                            pose,
                        ));
                        Ok(())
                    }
                    None => Err(bad(
                        "pose is not finite or its quaternion is not unit".into(),
                        Some(o.header.stamp),
                    )),
                },
                Err(e) => Err(bad(format!("not a valid Odometry: {e}"), None)),
            },
        };
        match outcome {
            Err(e) if self.options.skip_bad_messages => {
                self.info.bad_messages += 1;
                self.problem(e.to_string());
                Ok(())
            }
            other => other,
        }
    }
}

/// The topics of a bag as a table, for error messages.
fn listing(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "the bag has no topics".into();
    }
    let width = topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    let type_width = topics.iter().map(|t| t.type_name.len()).max().unwrap_or(0);
    let mut s = String::from("topics in the bag:\n");
    for t in topics {
        let plural = if t.messages == 1 { "" } else { "s" };
        let _ = writeln!(
            s,
            "  {:width$}  {:type_width$}  {} message{plural}",
            t.name, t.type_name, t.messages
        );
    }
    s
}

fn topics_of_type<'a>(topics: &'a [TopicInfo], type_name: &str) -> Vec<&'a str> {
    topics
        .iter()
        .filter(|t| t.type_name == type_name)
        .map(|t| t.name.as_str())
        .collect()
}

/// Reads a bag (folder, `.mcap` or `.db3`) into a [`BagLog`].
///
/// # Errors
/// See the [module docs](self): unreadable or damaged files, malformed messages
/// (unless [`BagOptions::skip_bad_messages`]), missing or mistyped topics,
/// missing transforms, a tilted laser, and no usable scan at all.
pub fn read_bag(path: &Path, options: &BagOptions) -> Result<BagLog, BagError> {
    for (name, v) in [
        ("scan topic", &options.scan_topic),
        ("odometry frame", &options.odom_frame),
        ("base frame", &options.base_frame),
        ("tf topic", &options.tf_topic),
        ("tf_static topic", &options.tf_static_topic),
    ] {
        if v.trim().is_empty() {
            return Err(BagError::InvalidOption(format!("the {name} is empty")));
        }
    }
    if options
        .odom_topic
        .as_deref()
        .is_some_and(|t| t.trim().is_empty())
    {
        return Err(BagError::InvalidOption(
            "the odometry topic is empty".into(),
        ));
    }
    let files = resolve(path)?;
    let bag_name = path.display().to_string();
    let mut g = Gathered {
        options,
        scans: Vec::new(),
        tf_moving: Vec::new(),
        tf_static: Vec::new(),
        odometry: Vec::new(),
        counts: BTreeMap::new(),
        mistyped: BTreeMap::new(),
        info: BagInfo {
            scan_topic: options.scan_topic.clone(),
            ..BagInfo::default()
        },
    };
    let wanted_topics: Vec<&str> = [
        Some(options.scan_topic.as_str()),
        Some(options.tf_topic.as_str()),
        Some(options.tf_static_topic.as_str()),
        options.odom_topic.as_deref(),
    ]
    .into_iter()
    .flatten()
    .collect();
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    for file in &files.files {
        let summary = storage::read_file(
            file,
            files.compression,
            options.skip_bad_messages,
            &|t: &TopicInfo| wanted_topics.contains(&t.name.as_str()),
            &mut |m| g.add(file, m),
        )?;
        if let Some(d) = summary.damage {
            let text = format!("{}: {} (read up to there)", d.path.display(), d.message);
            g.info.damaged_files.push(text.clone());
            g.problem(text);
        }
        g.info.files.push((file.clone(), summary.format));
        for t in summary.topics {
            topics
                .entry(t.name.clone())
                .and_modify(|e| e.messages += t.messages)
                .or_insert(t);
        }
    }
    g.info.topics = topics.into_values().collect();
    check_topics(&bag_name, options, &g)?;
    assemble(&bag_name, options, g)
}

/// The needed topics are there with the right types.
fn check_topics(bag: &str, options: &BagOptions, g: &Gathered<'_>) -> Result<(), BagError> {
    let topics = &g.info.topics;
    let find = |name: &str| topics.iter().find(|t| t.name == name);
    let damage: String = g
        .info
        .damaged_files
        .iter()
        .map(|d| format!("\n(damaged: {d})"))
        .collect();
    let topic_error = |message: String| BagError::Topic {
        path: bag.to_string(),
        message: format!("{message}{damage}"),
        listing: listing(topics),
    };
    let mut needed = vec![(options.scan_topic.as_str(), LASER_SCAN, "--scan-topic")];
    if let Some(odom) = &options.odom_topic {
        needed.push((odom.as_str(), ODOMETRY, "--odom-topic"));
    }
    for (name, type_name, flag) in needed {
        match find(name) {
            None => {
                let others = topics_of_type(topics, type_name);
                let hint = if others.is_empty() {
                    format!("the bag has no {type_name} topic")
                } else {
                    format!(
                        "{type_name} topics: {}; choose one with {flag}",
                        others.join(", ")
                    )
                };
                return Err(topic_error(format!("no topic `{name}` ({hint})")));
            }
            Some(t) if t.type_name != type_name => {
                return Err(topic_error(format!(
                    "topic `{name}` has type `{}`, not `{type_name}`",
                    t.type_name
                )));
            }
            Some(_) => {}
        }
    }
    if options.odom_topic.is_none() {
        match find(&options.tf_topic) {
            None => {
                let odometry = topics_of_type(topics, ODOMETRY);
                let hint = if odometry.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; or take odometry from {} with --odom-topic",
                        odometry.join(" or ")
                    )
                };
                return Err(topic_error(format!(
                    "no topic `{}` to take odometry ({} → {}) from{hint}",
                    options.tf_topic, options.odom_frame, options.base_frame
                )));
            }
            Some(t) if t.type_name != TF_MESSAGE => {
                return Err(topic_error(format!(
                    "topic `{}` has type `{}`, not `{TF_MESSAGE}`",
                    t.name, t.type_name
                )));
            }
            Some(_) => {}
        }
    }
    if let Some((topic, found)) = g.mistyped.iter().next() {
        return Err(topic_error(format!(
            "topic `{topic}` has messages of type `{found}`, not the expected one"
        )));
    }
    if g.scans.is_empty() {
        return Err(topic_error(format!(
            "topic `{}` has no readable scans",
            options.scan_topic
        )));
    }
    Ok(())
}

/// The [`LaserScan`] of a message under REP 117, with counts of no-returns and
/// invalid readings.
fn scan_from_message(m: &LaserScanMsg) -> Result<(LaserScan, u64, u64), String> {
    let (amin, inc) = (m.angle_min, m.angle_increment);
    if !(amin.is_finite() && inc.is_finite() && inc != 0.0) {
        return Err(format!(
            "angle_min {amin} / angle_increment {inc}: need finite values and a non-zero increment"
        ));
    }
    if !(m.range_min.is_finite() && m.range_min >= 0.0 && !m.range_max.is_nan())
        || m.range_max <= m.range_min
    {
        return Err(format!(
            "range_min {} / range_max {}: need 0 ≤ range_min < range_max",
            m.range_min, m.range_max
        ));
    }
    if m.ranges.is_empty() || m.ranges.len() > MAX_BEAMS {
        return Err(format!("{} ranges: need 1 to {MAX_BEAMS}", m.ranges.len()));
    }
    let (mut no_return, mut invalid) = (0, 0);
    let ranges = m
        .ranges
        .iter()
        .map(|&r| {
            if r == f32::INFINITY {
                no_return += 1;
                NO_RETURN
            } else if r.is_nan() || r < m.range_min || r > m.range_max {
                invalid += 1;
                f32::NAN
            } else {
                r
            }
        })
        .collect();
    // Just above range_max, so that a reading of exactly range_max is a return and
    // NO_RETURN is not.
    let no_return_range = if m.range_max.is_finite() && m.range_max < f32::MAX {
        f64::from(m.range_max.next_up())
    } else {
        f64::from(NO_RETURN)
    };
    Ok((
        LaserScan {
            angle_start: f64::from(amin),
            angle_step: f64::from(inc),
            ranges,
            no_return_range,
        },
        no_return,
        invalid,
    ))
}

/// `target_from_source` at `stamp`; an extrapolation (the stamp outside the data)
/// is the inner error, for the caller to skip the scan; anything else (unknown
/// frame, separate trees, a cycle) can never succeed and is the outer error's
/// message, with `hint`.
fn locate(
    buffer: &TfBuffer,
    (target, source): (&str, &str),
    stamp: Nanos,
    hint: &str,
) -> Result<Result<Transform3, LookupError>, String> {
    match buffer.lookup(target, source, stamp) {
        Ok(t) => Ok(Ok(t)),
        Err(e @ LookupError::Extrapolation { .. }) => Ok(Err(e)),
        Err(e) => Err(format!(
            "no transform from `{target}` to `{source}`: {e} ({hint})"
        )),
    }
}

/// Seconds since the epoch of a stamp, as `f64`.
fn stamp_seconds(t: Nanos) -> f64 {
    t.div_euclid(1_000_000_000) as f64 + t.rem_euclid(1_000_000_000) as f64 * 1e-9
}

fn assemble(bag: &str, options: &BagOptions, mut g: Gathered<'_>) -> Result<BagLog, BagError> {
    let odom_frame = frame_name(&options.odom_frame).to_string();
    let base_frame = frame_name(&options.base_frame).to_string();

    // The tf tree: static edges, the odometry topic's edges, then /tf's edges except
    // those the odometry topic stands in for.
    let mut buffer = TfBuffer::default();
    for (parent, child, t) in &g.tf_static {
        buffer.insert_static(parent, child, *t, &options.tf_static_topic);
    }
    let mut odometry_children = std::collections::BTreeSet::new();
    if let Some(topic) = &options.odom_topic {
        for (parent, child, stamp, t) in &g.odometry {
            buffer.insert(parent, child, *stamp, *t, topic);
            odometry_children.insert(child.clone());
        }
    }
    for (parent, child, stamp, t) in &g.tf_moving {
        if !odometry_children.contains(child) {
            buffer.insert(parent, child, *stamp, *t, &options.tf_topic);
        }
    }
    buffer.finish();
    g.info.transforms = buffer.describe();
    g.info.odom_frame.clone_from(&odom_frame);
    g.info.base_frame.clone_from(&base_frame);
    g.info.odometry_source = match &options.odom_topic {
        Some(t) => format!("{t} ({ODOMETRY}), {odom_frame} → {base_frame}"),
        None => format!("{} ({odom_frame} → {base_frame})", options.tf_topic),
    };
    let topic_listing = listing(&g.info.topics);
    let transform_error = |message: String| BagError::Transform {
        path: bag.to_string(),
        message,
        transforms: buffer.describe(),
        listing: topic_listing.clone(),
    };

    // Bag order → stamp order.
    let mut scans = std::mem::take(&mut g.scans);
    let mut latest = Nanos::MIN;
    let mut reordered = 0;
    for s in &scans {
        if s.msg.header.stamp < latest {
            reordered += 1;
        }
        latest = latest.max(s.msg.header.stamp);
    }
    scans.sort_by_key(|s| s.msg.header.stamp);
    g.info.scan_messages = scans.len();

    let mut lasers = Vec::with_capacity(scans.len());
    let mut mounts: BTreeMap<String, LaserMount> = BTreeMap::new();
    let mut first_gap: Option<(Nanos, LookupError)> = None;
    for s in &scans {
        let stamp = s.msg.header.stamp;
        let laser_frame = frame_name(&s.msg.header.frame_id).to_string();
        let bad_scan = |message: String| BagError::Message {
            path: bag.to_string(),
            topic: options.scan_topic.clone(),
            index: s.index,
            stamp: format!(" (stamp {} s)", seconds(stamp)),
            message,
        };
        if laser_frame.is_empty() {
            let e = bad_scan("the scan has an empty frame_id".into());
            if options.skip_bad_messages {
                g.info.bad_messages += 1;
                g.problem(e.to_string());
                continue;
            }
            return Err(e);
        }
        let odom_from_base = locate(
            &buffer,
            (&odom_frame, &base_frame),
            stamp,
            "set the frames with --odom-frame / --base-frame, or take odometry from a \
             nav_msgs/msg/Odometry topic with --odom-topic",
        );
        let base_from_laser = locate(
            &buffer,
            (&base_frame, &laser_frame),
            stamp,
            "the laser's mounting comes from /tf_static (or /tf); was the bag recorded \
             with /tf_static?",
        );
        let (odom_from_base, base_from_laser) = match (
            odom_from_base.map_err(&transform_error)?,
            base_from_laser.map_err(&transform_error)?,
        ) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(e), _) | (_, Err(e)) => {
                g.info.scans_without_transform += 1;
                first_gap.get_or_insert((stamp, e));
                continue;
            }
        };
        let z = base_from_laser.z_axis();
        let tilt = z[2].abs().min(1.0).acos();
        if tilt > MAX_LASER_TILT_RAD {
            return Err(transform_error(format!(
                "the laser frame `{laser_frame}` is tilted {:.1}° from `{base_frame}`'s \
                 x–y plane (at most {:.1}° for 2-D mapping)",
                tilt.to_degrees(),
                MAX_LASER_TILT_RAD.to_degrees()
            )));
        }
        let upside_down = z[2] < 0.0;
        let robot_from_laser = base_from_laser.to_pose2();
        mounts.entry(laser_frame.clone()).or_insert(LaserMount {
            frame: laser_frame.clone(),
            base_from_laser: robot_from_laser,
            upside_down,
            tilt_rad: tilt,
        });
        let (mut scan, no_return, invalid) = match scan_from_message(&s.msg) {
            Ok(x) => x,
            Err(message) => {
                let e = bad_scan(message);
                if options.skip_bad_messages {
                    g.info.bad_messages += 1;
                    g.problem(e.to_string());
                    continue;
                }
                return Err(e);
            }
        };
        if upside_down {
            // Seen from above, an upside-down laser sweeps the other way.
            scan.angle_start = -scan.angle_start;
            scan.angle_step = -scan.angle_step;
        }
        g.info.no_return_readings += no_return;
        g.info.invalid_readings += invalid;
        lasers.push(LaserReading {
            timestamp: stamp_seconds(stamp),
            scan,
            odom_from_robot: odom_from_base.to_pose2(),
            robot_from_laser,
            line: s.index as usize,
        });
    }
    for (child, parents) in buffer.conflicts_between(&odom_frame, &base_frame) {
        g.problem(format!(
            "frame `{child}` has more than one parent ({}); the first was used",
            parents.join(", ")
        ));
    }
    if let Some((stamp, e)) = &first_gap {
        g.problem(format!(
            "{} scans without transforms, the first at {} s: {e}",
            g.info.scans_without_transform,
            seconds(*stamp)
        ));
    }
    if lasers.is_empty() {
        let (first, last) = (
            scans.first().map_or(0, |s| s.msg.header.stamp),
            scans.last().map_or(0, |s| s.msg.header.stamp),
        );
        let why = first_gap.map_or_else(
            || "every scan was malformed".to_string(),
            |(_, e)| e.to_string(),
        );
        return Err(transform_error(format!(
            "no scan could be placed: the scans run from {} to {} s, but {why}",
            seconds(first),
            seconds(last)
        )));
    }
    g.info.lasers = mounts.into_values().collect();
    let mut unknown = BTreeMap::new();
    for t in &g.info.topics {
        let used = [
            Some(&options.scan_topic),
            Some(&options.tf_topic),
            Some(&options.tf_static_topic),
            options.odom_topic.as_ref(),
        ]
        .contains(&Some(&t.name));
        if !used {
            unknown.insert(t.name.clone(), t.messages as usize);
        }
    }
    let odometry_messages = match &options.odom_topic {
        Some(_) => g.odometry.len(),
        None => g.tf_moving.len(),
    };
    let log = LaserLog {
        lasers,
        true_poses: Vec::new(),
        odometry_messages,
        params: Vec::new(),
        stats: ReadStats {
            skipped_bad: g.info.bad_messages,
            first_errors: g.info.first_problems.clone(),
            unknown_messages: unknown,
            reordered,
            ..ReadStats::default()
        },
    };
    Ok(BagLog { log, info: g.info })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan_msg(ranges: Vec<f32>) -> LaserScanMsg {
        LaserScanMsg {
            header: msgs::Header {
                stamp: 0,
                frame_id: "laser".into(),
            },
            angle_min: -1.0,
            angle_max: 1.0,
            angle_increment: 0.5,
            time_increment: 0.0,
            scan_time: 0.1,
            range_min: 0.1,
            range_max: 10.0,
            ranges,
        }
    }

    #[test]
    fn rep117_readings() {
        let m = scan_msg(vec![
            5.0,
            10.0,
            f32::INFINITY,
            f32::NAN,
            f32::NEG_INFINITY,
            0.05,
            10.5,
            0.1,
        ]);
        let (scan, no_return, invalid) = scan_from_message(&m).unwrap();
        assert_eq!((no_return, invalid), (1, 4));
        let r = &scan.ranges;
        assert!(scan.is_return(r[0]) && scan.is_return(r[1]) && scan.is_return(r[7]));
        // The no-return is not a return but lies beyond no_return_range (clears space).
        assert!(!scan.is_return(r[2]) && f64::from(r[2]) >= scan.no_return_range);
        assert!(r[3..7].iter().all(|v| v.is_nan()));
        assert_eq!(scan.angle_start, -1.0);
        assert_eq!(scan.angle_step, 0.5);
    }

    #[test]
    fn unusable_scan_parameters_are_refused() {
        let mut m = scan_msg(vec![1.0]);
        m.angle_increment = 0.0;
        assert!(
            scan_from_message(&m)
                .unwrap_err()
                .contains("angle_increment")
        );
        let mut m = scan_msg(vec![1.0]);
        m.range_max = 0.05;
        assert!(scan_from_message(&m).unwrap_err().contains("range_max"));
        let m = scan_msg(vec![]);
        assert!(scan_from_message(&m).unwrap_err().contains("0 ranges"));
        // An infinite range_max is allowed: every finite reading above range_min is a hit.
        let mut m = scan_msg(vec![1e6, f32::INFINITY]);
        m.range_max = f32::INFINITY;
        let (scan, no_return, invalid) = scan_from_message(&m).unwrap();
        assert_eq!((no_return, invalid), (1, 0));
        assert!(scan.is_return(scan.ranges[0]) && !scan.is_return(scan.ranges[1]));
    }

    #[test]
    fn stamps_to_seconds() {
        assert_eq!(
            format!("{:.6}", stamp_seconds(1_232_658_478_161_285_000)),
            "1232658478.161285"
        );
        assert_eq!(stamp_seconds(-500_000_000), -0.5);
    }
}
