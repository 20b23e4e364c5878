//! ROS 2 bags: synthetic bags written by the Python `rosbags` library (committed),
//! bags of a real log written at test time (the data may not be committed), damaged
//! and mutated bags.

mod bad_input;
mod mutation;
mod real_data;
mod synthetic;
