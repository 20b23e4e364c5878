//! # emslam-sim
//!
//! A simulator that gives laser SLAM experiments exact ground truth: worlds of
//! exact geometry ([`world`]), a laser range finder and odometry with the same
//! noise models the filter assumes ([`sensor`]), a differential-drive robot that
//! follows waypoint paths ([`robot`]), scenarios that fix all of it in one TOML
//! file ([`scenario`]), and the run that puts them together ([`run`]).
//!
//! It serves the experiments of Blanco et al. (2008): the corridor loop driven
//! twice for the loop-closure statistics of section 6.1 (`loop`), the office floor
//! with marked places for the pose-error experiment of Fig. 6 (`rooms`), the round
//! room of Appendix A (`circle`) and the exploration world of Fig. 9 (`branches`).
//!
//! # Example
//! ```
//! use emslam_sim::{Scenario, simulate};
//! let mut scenario = Scenario::builtin("circle").unwrap();
//! scenario.laser.range_sigma = 0.0;
//! let run = simulate(&scenario).unwrap();
//! let scan = &run.steps[0].scan;
//! assert!(scan.ranges.iter().all(|&r| r == 5.0));
//! ```
//!
//! Depends only on `emslam-core`; file formats (CARMEN logs, maps) live in
//! `emslam-io`, which can write a [`SimulatedRun`] out.
#![warn(missing_docs)]

pub mod robot;
pub mod run;
pub mod scenario;
pub mod sensor;
pub mod world;

pub use robot::{Path, PathFollower, RobotConfig, Trajectory};
pub use run::{LoopClosure, LoopClosures, SimError, SimStep, SimulatedRun, simulate, simulate_in};
pub use scenario::{Scenario, ScenarioError};
pub use sensor::{LaserConfig, OdometrySimulator, simulate_scan};
pub use world::builtin::{BUILTIN_WORLDS, builtin};
pub use world::{World, WorldError};
