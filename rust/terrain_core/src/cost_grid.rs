//! A cost map as the algorithm crates and tools hold it: a grid's geometry and one costmap_2d
//! cost per cell ([`crate::cost`]: 0 free … 100 lethal, −1 unknown), row-major from the
//! lower-left corner. `terrain_ros::msg_convert` is the one place it is made from, and turned
//! into, a `nav_msgs/OccupancyGrid`.

use crate::grid_geometry::GridGeometry;

#[derive(Debug, Clone, PartialEq)]
pub struct CostGrid {
    pub geometry: GridGeometry,
    /// One cost per cell of `geometry`, row-major from the lower-left corner.
    pub costs: Vec<i8>,
}

impl CostGrid {
    /// Odom coordinates of the map's centre [m] (the robot's position on a rolling map).
    pub fn centre(&self) -> (f64, f64) {
        let g = &self.geometry;
        (g.origin_x_m + g.width as f64 * g.resolution_m / 2.0, g.origin_y_m + g.height as f64 * g.resolution_m / 2.0)
    }

    /// The cost of the cell holding odom point (x, y), if the map holds it.
    pub fn at(&self, x: f64, y: f64) -> Option<i8> {
        self.geometry.cell_of(x, y).map(|i| self.costs[i])
    }
}
