//! # emslam-io
//!
//! Everything emslam reads from or writes to disk, kept out of the math crates:
//!
//! - [`carmen`]: streaming reader (plain, gzip or bzip2, detected by magic bytes) and
//!   writer for CARMEN logs (`FLASER`, `RLASER`, `ROBOTLASER1`, `ODOM`, `TRUEPOS`, `PARAM`);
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
pub mod relations;
pub mod trajectory;

pub use atomic::{OutputDir, write_atomically};
