//! What goes out after every cloud: the costs of `~layers`, the stereo-only map, and the
//! status line.

use super::*;

fn percent(n: usize, of: usize) -> f64 {
    100.0 * n as f64 / of.max(1) as f64
}

impl CostmapNode {
    pub(super) fn publish<B: Bus>(
        &mut self,
        bus: &B,
        cloud_header: &Header,
        points: usize,
        mapped_ms: f64,
        t0: Instant,
        degraded: Option<String>,
    ) {
        let Some(grid) = &mut self.grid else { return };
        let p = &self.params.layer_params;
        let changes = grid.take_changes();
        let costs = self.params.layers.update(grid, p, &changes, &mut self.kept_costmap);
        let stereo = self.stereo_only_layers.update(grid, p, &changes, &mut self.kept_stereo_only);
        let header =
            Header { seq: cloud_header.seq, stamp: cloud_header.stamp, frame_id: self.params.odom_frame.clone() };
        let n = costs.len();
        let (lethal, unknown) =
            (costs.iter().filter(|&&c| c == LETHAL).count(), costs.iter().filter(|&&c| c == UNKNOWN).count());
        let g = grid.geometry;
        for r in [
            self.costmap.publish(occupancy_grid_msg(costs, &g, header.clone())),
            self.stereo_only.publish(occupancy_grid_msg(stereo, &g, header)),
        ] {
            if let Err(e) = r {
                bus.log(Level::Warn, &e.to_string());
            }
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let message = format!(
            "{}x{} map at {} m/cell: {:.1}% lethal, {:.0}% unknown",
            g.width,
            g.height,
            g.resolution_m,
            percent(lethal, n),
            percent(unknown, n)
        );
        let values = vec![
            kv("stereo_points", points),
            kv("classifier_frames", self.fused_frames),
            kv("map_ms", format!("{mapped_ms:.1}")),
            kv("latency_ms", format!("{ms:.1}")),
        ];
        self.fused_frames = 0;
        let (level, message) = match degraded {
            None => (DiagnosticStatus::OK, message),
            Some(why) => (DiagnosticStatus::WARN, format!("{message}; {why}")),
        };
        self.reporter.report(bus, cloud_header.stamp, &cloud_header.frame_id, level, &message, values);
    }
}
