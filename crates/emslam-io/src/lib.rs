//! # emslam-io
//!
//! Everything emslam reads from or writes to disk, kept out of the math crates:
//!
//! - [`carmen`]: streaming reader (plain, gzip or bzip2, detected by magic bytes) and
//!   writer for CARMEN logs (`FLASER`, `RLASER`, `ROBOTLASER1`, `ODOM`, `TRUEPOS`, `PARAM`);
//! - [`rosbag`]: ROS 2 bags (rosbag2 folders, `.mcap`, `.db3`) read into the same
//!   laser log as a CARMEN file, with odometry and mounting from tf;
//! - [`record`]: what a mapping run did, as an MCAP file that Foxglove replays;
//! - [`ros`]: the ROS 2 messages and CDR encoding the two share;
//! - [`relations`]: the ground-truth relations of Kümmerle et al. (2009);
//! - [`trajectory`]: plain-text `timestamp x y theta` trajectories;
//! - [`mapimage`]: occupancy grids as map_server PGM + YAML and PNG, expected maps as
//!   grey-level images, and drawing on them;
//! - [`plot`]: every chart (line charts, heat maps, measures against the filter
//!   step), drawn with the one font the repository ships;
//! - [`atomic`]: write-to-temp-then-rename for one file, and a staged output
//!   folder that appears only when every file of a run was written.
//!
//! Every parser returns a typed error naming the file (and the line, where there is
//! one) and never panics on malformed input.
#![warn(missing_docs)]

pub mod atomic;
pub mod carmen;
pub mod mapimage;
pub mod plot;
pub mod record;
pub mod relations;
pub mod ros;
pub mod rosbag;
pub mod trajectory;

pub use atomic::{OutputDir, write_atomically};
