//! # emslam-slam
//!
//! A Rao–Blackwellized particle filter for 2D laser SLAM on occupancy grids, of the
//! GMapping class: an odometry motion model ([`emslam_core::motion`]), a
//! scan-matching improved proposal ([`matcher`]), adaptive systematic resampling
//! ([`resample`]), a trajectory tree shared by particles ([`trajectory`]) and
//! copy-on-write map tiles shared by particles ([`emslam_core::grid`]). The filter
//! itself is [`filter::Rbpf`], configured by [`config::RbpfConfig`]; after any step,
//! [`uncertainty::measure`] gives every uncertainty measure of its particle set (the
//! expected map's EMI and EMMI, path and joint entropies, N_eff, particle area).
//!
//! # Example
//! ```
//! use emslam_core::{LaserScan, Pose2};
//! use emslam_slam::{Rbpf, RbpfConfig};
//! let mut filter = Rbpf::new(RbpfConfig { particles: 5, ..RbpfConfig::default() }).unwrap();
//! let scan = LaserScan {
//!     angle_start: -1.5, angle_step: 0.01, ranges: vec![3.0; 300], no_return_range: 80.0,
//! };
//! let report = filter.process(Pose2::IDENTITY, Pose2::IDENTITY, &scan);
//! assert_eq!(report.update, Some(0));
//! assert_eq!(filter.particles().len(), 5);
//! ```
#![warn(missing_docs)]

pub mod config;
pub mod detect;
pub mod filter;
pub mod matcher;
pub mod memory;
pub mod resample;
pub mod session;
pub mod trajectory;
pub mod uncertainty;

pub use config::RbpfConfig;
pub use filter::{Particle, Rbpf, StepReport};
pub use session::{MappingSession, SessionStats};
pub use uncertainty::{StepMeasures, UncertaintyConfig, measure};

/// Errors of the filter.
#[derive(Debug, thiserror::Error)]
pub enum SlamError {
    /// A configuration value is out of range or a file does not parse.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A configuration file does not parse or holds an invalid value.
    #[error("{path}: invalid configuration: {message}")]
    ConfigFile {
        /// The file.
        path: String,
        /// What is wrong, with the line and column or the key.
        message: String,
    },
}
