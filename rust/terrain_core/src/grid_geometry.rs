//! A regular 2D grid's geometry, shared by the map (cells) and its ROS encoding
//! (`nav_msgs/OccupancyGrid`: origin at the lower-left corner, row-major, x fastest).

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridGeometry {
    /// Cell size [m/cell].
    pub resolution_m: f64,
    pub width: usize,
    pub height: usize,
    /// Odom coordinates of the grid's lower-left corner [m] (cell (0, 0)'s corner).
    pub origin_x_m: f64,
    pub origin_y_m: f64,
}

impl GridGeometry {
    /// Index of the cell containing odom point (x, y), row-major from the lower-left.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        // In cells from the corner; the cell is the floor, which for a value in [0, width) is
        // its truncation (no libm floor call, as baseline x86-64 has no rounding instruction).
        let (cx, cy) = ((x - self.origin_x_m) / self.resolution_m, (y - self.origin_y_m) / self.resolution_m);
        (cx >= 0.0 && cy >= 0.0 && cx < self.width as f64 && cy < self.height as f64)
            .then(|| cy as usize * self.width + cx as usize)
    }
    /// Odom coordinates of a cell's centre.
    pub fn centre_of(&self, i: usize) -> (f64, f64) {
        self.centre_at(i % self.width, i / self.width)
    }
    /// Odom coordinates of the centre of the cell in column `col`, row `row` (for loops that
    /// walk the grid by rows and columns: no division per cell).
    pub fn centre_at(&self, col: usize, row: usize) -> (f64, f64) {
        (
            self.origin_x_m + (col as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (row as f64 + 0.5) * self.resolution_m,
        )
    }
}
