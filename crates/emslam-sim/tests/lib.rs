//! Integration tests of emslam-sim, one module per source module.
#![allow(missing_docs)]

mod robot;
mod run;
mod scenario;
mod sensor;
mod world;
