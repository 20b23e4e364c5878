//! End-to-end tests of the `emslam` binary: real logs (when the data is present),
//! determinism across thread counts, and bad input that must fail cleanly.
#![allow(missing_docs)]

mod bad_input;
mod common;
mod real_data;
