//! Shared types for terrain_nav. Knows nothing of ROS: nodes convert messages to these types in
//! `terrain_ros` and hand them to the algorithm crates.

pub mod allocator;
pub mod atomic;
pub mod camera;
pub mod cloud;
pub mod cost;
pub mod cost_grid;
pub mod grid_geometry;
pub mod raster;
pub mod rng;
pub mod round;

pub use camera::{PinholeCamera, StereoCamera};
pub use cloud::{Point3f, PointCloud};
