//! # emslam-explore
//!
//! Active exploration with a Rao–Blackwellized particle filter, driven by the
//! information of the expected map (EMI), with active loop closing: the second use
//! of the measures of Blanco et al. (IJRR 2008, section 6.2 and Fig. 9).
//!
//! At each decision the robot proposes targets on the most likely map
//! ([`targets`]: frontiers and places of its past trajectory), plans a
//! collision-free path to each for its circular footprint ([`planner`]), predicts
//! the scans along each path by ray casting in that map and integrates them into a
//! copy of the filter ([`predict`]), and scores each path by the predicted gain in
//! EMI — or, for comparison, by the decrease of the joint path–map entropy — minus
//! a cost per metre ([`decide`]). [`run::explore`] puts it in the simulator: the
//! robot drives the chosen path while mapping with the full filter, stops a
//! loop-closing path when EMMI has recovered, and decides again until no
//! reachable frontier is left. The nearest-frontier policy is the baseline that
//! predicts nothing.
//!
//! # Example
//! ```
//! use emslam_explore::planner::{PlannedPath, PlanningGrid};
//! use emslam_explore::config::PlannerConfig;
//! use emslam_core::OccupancyGrid;
//! use emslam_core::grid::cells::log_odds_from_probability;
//! use emslam_core::grid::tiles::CellIndex;
//! // A 6 m × 3 m free room at 0.1 m cells, walled in.
//! let mut grid = OccupancyGrid::new(0.1);
//! for x in -1..=60 {
//!     for y in -1..=30 {
//!         let wall = x == -1 || x == 60 || y == -1 || y == 30;
//!         let p = if wall { 0.95 } else { 0.1 };
//!         grid.set_log_odds(CellIndex { x, y }, log_odds_from_probability(p));
//!     }
//! }
//! let planning = PlanningGrid::new(&grid, &PlannerConfig::default()).unwrap();
//! let reach = planning.search([1.0, 1.5], 1.0).unwrap();
//! let path = PlannedPath::plan(&planning, &reach, [1.0, 1.5], planning.cell_of([5.0, 1.5])).unwrap();
//! assert!((path.length_m - 4.0).abs() < 0.2); // straight across after smoothing
//! ```
#![warn(missing_docs)]

pub mod config;
pub mod decide;
pub mod planner;
pub mod predict;
pub mod run;
pub mod targets;

pub use config::{ExploreConfig, Policy};
pub use decide::{Decision, DecisionContext, Evaluated, decide};
pub use run::{Exploration, Setup, Termination, explore, explore_until};
pub use targets::{Candidate, TargetKind};

/// Errors of an exploration.
#[derive(Debug, thiserror::Error)]
pub enum ExploreError {
    /// A configuration value is out of range.
    #[error("invalid exploration configuration: {0}")]
    Config(String),
    /// An exploration configuration file does not parse or holds an invalid value.
    #[error("{path}: {message}")]
    ConfigFile {
        /// The file.
        path: String,
        /// What is wrong, with the line and column or the field.
        message: String,
    },
    /// The filter has processed no scan yet.
    #[error("the filter has no particles yet")]
    NoScan,
    /// The uncertainty of a (predicted) particle set could not be measured.
    #[error("cannot measure the particle set: {0}")]
    Measure(String),
    /// The observer of decisions failed (e.g. writing a picture).
    #[error("{0}")]
    Observer(String),
}
