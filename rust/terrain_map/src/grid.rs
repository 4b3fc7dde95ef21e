//! A rolling grid around the robot in the odom frame (costmap_2d's rolling window): evidence
//! accumulates across frames, and when the robot moves the window shifts by whole cells,
//! keeping what overlaps and forgetting what falls out.

use crate::fusion::{fuse, CellEvidence, ClassifierVote, Decision, FusionParams};
pub use terrain_core::grid::GridGeometry;

/// How many of a cell's highest stereo points are kept; its height is the lowest of them, so a
/// few stray matches (stereo noise on weak texture) do not raise flat ground into an obstacle.
pub const ROBUST_RANK: usize = 3;

#[derive(Debug, Clone, Copy, Default)]
struct Tops {
    highest: [f32; ROBUST_RANK],
    n: usize,
}

impl Tops {
    fn add(&mut self, h: f32) -> f32 {
        let k = self.n.min(ROBUST_RANK);
        if k < ROBUST_RANK {
            self.highest[k] = h;
        } else if h > self.highest[ROBUST_RANK - 1] {
            self.highest[ROBUST_RANK - 1] = h;
        }
        self.n += 1;
        let k = self.n.min(ROBUST_RANK);
        self.highest[..k].sort_by(|a, b| b.total_cmp(a));
        self.highest[k - 1]
    }
}

#[derive(Debug, Clone)]
pub struct RollingGrid {
    pub geometry: GridGeometry,
    pub cells: Vec<CellEvidence>,
    tops: Vec<Tops>,
}

impl RollingGrid {
    /// A `size_m` × `size_m` window (the paper's map is about 15 m × 15 m) centred on (x, y).
    pub fn new(size_m: f64, resolution_m: f64, x: f64, y: f64) -> RollingGrid {
        let n = (size_m / resolution_m).round() as usize;
        let mut g = RollingGrid {
            geometry: GridGeometry { resolution_m, width: n, height: n, origin_x_m: 0.0, origin_y_m: 0.0 },
            cells: vec![CellEvidence::default(); n * n],
            tops: vec![Tops::default(); n * n],
        };
        g.geometry.origin_x_m = g.aligned(x);
        g.geometry.origin_y_m = g.aligned(y);
        g
    }

    /// The lower-left corner that centres the window on `v`, on the cell lattice.
    fn aligned(&self, v: f64) -> f64 {
        let r = self.geometry.resolution_m;
        ((v - self.geometry.width as f64 * r / 2.0) / r).round() * r
    }

    /// Moves the window to centre on the robot at (x, y), keeping the overlapping cells.
    pub fn recenter(&mut self, x: f64, y: f64) {
        let g = self.geometry;
        let (ox, oy) = (self.aligned(x), self.aligned(y));
        let (dx, dy) = (((ox - g.origin_x_m) / g.resolution_m).round() as i64, ((oy - g.origin_y_m) / g.resolution_m).round() as i64);
        if dx == 0 && dy == 0 {
            return;
        }
        let mut cells = vec![CellEvidence::default(); self.cells.len()];
        let mut tops = vec![Tops::default(); self.cells.len()];
        for ny in 0..g.height as i64 {
            for nx in 0..g.width as i64 {
                let (sx, sy) = (nx + dx, ny + dy);
                if sx >= 0 && sy >= 0 && sx < g.width as i64 && sy < g.height as i64 {
                    let (to, from) = ((ny as usize) * g.width + nx as usize, (sy as usize) * g.width + sx as usize);
                    cells[to] = self.cells[from];
                    tops[to] = self.tops[from];
                }
            }
        }
        self.cells = cells;
        self.tops = tops;
        self.geometry.origin_x_m = ox;
        self.geometry.origin_y_m = oy;
    }

    /// A stereo point's height above the ground at odom (x, y). A cell's height is its
    /// [`ROBUST_RANK`]-th highest point over all frames (fewer points: the lowest of them).
    pub fn add_stereo(&mut self, x: f64, y: f64, height_m: f32) {
        if let Some(i) = self.geometry.cell_of(x, y).filter(|_| height_m.is_finite()) {
            self.cells[i].stereo_height_m = Some(self.tops[i].add(height_m));
        }
    }

    /// A classifier vote at odom (x, y); a cell keeps the more confident of old and new.
    pub fn add_vote(&mut self, x: f64, y: f64, vote: ClassifierVote) {
        if let Some(i) = self.geometry.cell_of(x, y) {
            let c = &mut self.cells[i].classifier;
            if c.is_none_or(|old| vote.confidence >= old.confidence) {
                *c = Some(vote);
            }
        }
    }

    /// Fused costs (costmap_2d scale) and the rule that decided each cell.
    pub fn costs(&self, p: &FusionParams) -> (Vec<i8>, Vec<Decision>) {
        self.cells.iter().map(|c| fuse(c, p)).unzip()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_centres() {
        let g = RollingGrid::new(15.0, 0.1, 0.0, 0.0);
        assert_eq!((g.geometry.width, g.geometry.height), (150, 150));
        assert!((g.geometry.origin_x_m + 7.5).abs() < 1e-9);
        let i = g.geometry.cell_of(1.23, -4.56).unwrap();
        let (x, y) = g.geometry.centre_of(i);
        assert!((x - 1.25).abs() < 1e-9 && (y + 4.55).abs() < 1e-9);
        assert_eq!(g.geometry.cell_of(7.6, 0.0), None);
    }

    #[test]
    fn rolling_keeps_the_overlap() {
        let mut g = RollingGrid::new(10.0, 0.5, 0.0, 0.0);
        g.add_stereo(2.1, 1.1, 0.3);
        g.add_stereo(-4.8, 0.0, 0.3); // near the back edge
        g.recenter(3.0, 0.0); // drive 3 m forward
        let i = g.geometry.cell_of(2.1, 1.1).unwrap();
        assert_eq!(g.cells[i].stereo_height_m, Some(0.3), "kept at the same odom place");
        assert_eq!(g.cells.iter().filter(|c| c.stereo_height_m.is_some()).count(), 1, "the one behind fell out");
        // A lone high point does not make a cell high: its height is the third highest.
        g.add_stereo(2.1, 1.1, 0.1);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.1));
        g.add_stereo(2.1, 1.1, 0.02);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.02));
        g.add_stereo(2.1, 1.1, 0.25);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.1), "top three: 0.3, 0.25, 0.1");
    }
}
