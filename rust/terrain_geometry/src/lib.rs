//! Stereo geometry. Knows nothing of ROS.

pub mod cloud_stats;

pub use cloud_stats::{CloudStats, StereoHealth};
