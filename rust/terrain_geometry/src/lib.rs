//! Stereo geometry: the ground plane by a 3D Hough transform (C++/PCL behind a cxx bridge),
//! heights above it, obstacle labels, and cloud statistics. Knows nothing of ROS.

pub mod block_match;
mod bridge;
pub mod cloud_stats;
pub mod ground;
pub mod ground_tracker;
pub mod height_grid;
pub mod pcd;
pub mod rectify;
pub mod stereo;
pub mod v_disparity;

pub use cloud_stats::{CloudStats, StereoHealth};
pub use ground::{GroundParams, GroundPlane, StereoNoise};
pub use ground_tracker::{GroundEstimate, GroundTracker, Mount, PlaneSource, TrackerParams};
