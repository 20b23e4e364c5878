//! End-to-end tests of the `emslam` binary: real logs (when the data is present),
//! determinism across thread counts, bad input that must fail cleanly, and the
//! simulator's logs, ground truth and demo, and the uncertainty measures
//! (`metrics.csv`, `emslam info`).
#![allow(missing_docs)]

mod bad_input;
mod bag;
mod common;
mod demo;
mod eval_truth;
mod explore;
mod figure;
mod limits;
mod messages;
mod real_data;
mod simulate;
mod uncertainty;
