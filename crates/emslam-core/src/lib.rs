//! # emslam-core
//!
//! The mathematical core of emslam, with no I/O: SE(2) poses ([`Pose2`]),
//! laser scans ([`LaserScan`]), log-odds occupancy grids stored in copy-on-write
//! tiles ([`grid`]), and the information measures of Blanco et al. (2008).
//!
//! Everything above this crate (the particle filter, the simulator, the readers and
//! writers, the command line) builds on these types.
#![warn(missing_docs)]

pub mod cancel;
pub mod entropy;
pub mod evaluation;
pub mod expected;
pub mod gaussian;
pub mod grid;
pub mod information;
pub mod limit;
pub mod motion;
pub mod pose;
#[allow(unsafe_code)]
pub mod prefetch;
pub mod scan;

pub use expected::{ExpectedMap, expected_map};
pub use grid::OccupancyGrid;
pub use information::{EntropyRegion, GridInformation, grid_information};
pub use motion::OdometryNoise;
pub use pose::{Pose2, normalize_angle};
pub use scan::LaserScan;
