//! A cloud onto the map: the rolling grid at its stamp (rolled to the robot through tf) and
//! its stereo heights added.

use super::*;

impl CostmapNode {
    /// The grid, centred on the robot at `stamp` (created on first use).
    pub(super) fn grid_at(&mut self, stamp: f64) -> Result<&mut RollingGrid, String> {
        let odom_from_base = self
            .tf
            .lookup(&self.params.odom_frame, &self.params.base_frame, stamp)
            .map_err(|e| format!("stale or missing tf: {e}"))?;
        let (x, y) = (odom_from_base.translation.x, odom_from_base.translation.y);
        let p = &self.params;
        let grid = self.grid.get_or_insert_with(|| RollingGrid::new(p.size_m, p.resolution_m, x, y));
        grid.recenter(x, y);
        Ok(grid)
    }

    /// Adds a cloud's stereo heights to the grid (rolled to the robot at its stamp); the number
    /// of points mapped, or `None` (reported) when it could not be.
    pub(super) fn map_cloud<B: Bus>(&mut self, bus: &B, msg: Cloud) -> Option<usize> {
        let stamp = msg.header.stamp.seconds();
        let odom_from_cam = match self.tf.lookup(&self.params.odom_frame, &msg.header.frame_id, stamp) {
            Ok(t) => t,
            Err(e) => {
                self.reporter.count("clouds_unmapped");
                self.error(
                    bus,
                    &msg.header,
                    DiagnosticStatus::WARN,
                    &format!("stale or missing tf, cloud not mapped: {e}"),
                );
                return None;
            }
        };
        let range_m = self.params.max_stereo_range_m;
        let grid = match self.grid_at(stamp) {
            Ok(g) => g,
            Err(e) => {
                self.reporter.count("clouds_unmapped");
                self.error(bus, &msg.header, DiagnosticStatus::WARN, &format!("{e}; cloud not mapped"));
                return None;
            }
        };
        let mapped = add_stereo_points(grid, &odom_from_cam, &msg.points, &msg.heights, range_m);
        // Kept for the depth of the classifier frame of its stamp: moved, not copied.
        self.clouds.push(msg.header.stamp, msg.points);
        Some(mapped)
    }
}
