//! The map and motion half of terrain_nav (the paper's §2, §5.2): what stereo and the
//! classifier say per cell is fused by the paper's rule into costs on costmap_2d's scale, the
//! obstacles are inflated by the robot's half-width, a grid search finds a path to the goal, and
//! the path becomes skid-steer speed and turn rate. No ROS.

pub mod cell_window;
pub mod fusion;
pub mod geo;
pub mod inflate;
pub mod layers;
pub mod planner;
pub mod project;
pub mod pure_pursuit;
pub mod rolling_grid;
