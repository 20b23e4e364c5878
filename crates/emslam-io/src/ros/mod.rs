//! The ROS 2 side of emslam's formats, shared by the bag reader
//! ([`crate::rosbag`]) and the MCAP recorder ([`crate::record`]): the CDR wire
//! format ([`cdr`]), the messages read and written ([`msgs`]) and the rigid
//! transforms they carry ([`geometry`]). No ROS installation is involved.

pub mod cdr;
pub mod geometry;
pub mod msgs;
