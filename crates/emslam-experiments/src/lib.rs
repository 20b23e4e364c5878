//! # emslam-experiments
//!
//! The experiments of Blanco et al. (2008) and the runs around them, as functions a
//! program or a test calls and that return their data; the `emslam` binary only
//! parses flags into their inputs and reports what they return.
//!
//! - [`demo`]: the paper in one run (`emslam demo`): the loop world simulated,
//!   mapped with every measure, the closure seen in them, the result scored;
//! - [`simulation`]: scenarios and worlds by name, simulated runs written as CARMEN
//!   logs with their ground truth;
//! - [`evaluation`]: relative-pose and absolute trajectory errors, and maps scored
//!   against a simulated world ([`mapscore`] holds the scoring rule and the perfect
//!   map of a world);
//! - [`explore`]: explorations run to the end and scored, with a picture of every
//!   decision ([`decision_picture`]);
//! - [`figure`]: the paper's figures, each a computation that returns its table
//!   and a writer of the PNG and CSV;
//! - [`uncertainty_plot`]: one run's measures against the distance travelled
//!   (`uncertainty.png`).
//!
//! Errors are `anyhow` errors: these are whole experiments whose failures a person
//! reads (the file, the parameter, the step), not conditions a caller matches on;
//! the typed errors of the libraries below travel inside them as their causes.
//! Nothing here prints: long computations report progress through a [`Progress`]
//! callback.
#![warn(missing_docs)]

pub mod decision_picture;
pub mod demo;
pub mod evaluation;
pub mod explore;
pub mod figure;
pub mod mapscore;
pub mod outputs;
pub mod simulation;
pub mod uncertainty_plot;

/// A callback that receives one line of progress (a finished realization, a
/// finished run); the command line prints it, tests ignore it.
pub type Progress<'a> = &'a (dyn Fn(&str) + Sync);

/// `one` for a count of 1, `many` otherwise: "1 seed", "10 seeds".
pub fn plural<'a>(n: usize, one: &'a str, many: &'a str) -> &'a str {
    if n == 1 { one } else { many }
}
