//! The one integration-test binary of emslam-io: modules mirror `src/`, plus the
//! bad-input corpus and the real-data checks (skipped with a printed reason when
//! the data folder is absent).

mod carmen;
mod common;
mod maps;
mod real_data;
mod rosbag;
