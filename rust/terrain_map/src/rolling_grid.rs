//! A rolling grid around the robot in the odom frame (costmap_2d's rolling window): evidence
//! accumulates across frames, and when the robot moves the window shifts by whole cells,
//! keeping what overlaps and forgetting what falls out.
//!
//! The nearest view of a cell wins. Stereo depth error grows with the square of range, and a
//! far pixel covers many cells, so evidence seen from nearer replaces evidence seen from
//! farther: each cell remembers the range band ([`RANGE_BAND_M`] wide) of its nearest
//! observation and takes evidence from that band only. Accumulating every frame's far, noisy
//! points instead would lift 8-13 cm grass over a 15 cm override by noise alone.

use crate::cell_window::Changes;
use crate::fusion::{fuse, CellEvidence, ClassifierVote, Decision, FusionParams};
pub use terrain_core::grid_geometry::GridGeometry;

/// How many of a cell's highest stereo points are kept; its height is the lowest of them, so a
/// few stray matches (stereo noise on weak texture) do not raise flat ground into an obstacle.
pub const ROBUST_RANK: usize = 3;

/// Width of the range bands in which evidence competes [m].
pub const RANGE_BAND_M: f64 = 1.0;

/// A range's band; `u8::MAX` for "never observed".
fn band(range_m: f64) -> u8 {
    (range_m / RANGE_BAND_M).clamp(0.0, 254.0) as u8
}

#[derive(Debug, Clone, Copy)]
struct Tops {
    highest: [f32; ROBUST_RANK],
    n: usize,
    /// Range band of the points kept.
    band: u8,
}

impl Default for Tops {
    fn default() -> Self {
        Tops { highest: [0.0; ROBUST_RANK], n: 0, band: u8::MAX }
    }
}

impl Tops {
    /// Adds a (finite) height and gives the `ROBUST_RANK`-th highest so far (the lowest kept
    /// while fewer came). The kept heights stay sorted, highest first: the new one goes in at
    /// the end and moves up past the lower ones, once per point and with no sort call.
    fn add(&mut self, h: f32) -> f32 {
        let k = self.n.min(ROBUST_RANK);
        let mut at = if k < ROBUST_RANK {
            self.highest[k] = h;
            k
        } else if h > self.highest[ROBUST_RANK - 1] {
            self.highest[ROBUST_RANK - 1] = h;
            ROBUST_RANK - 1
        } else {
            0
        };
        while at > 0 && self.highest[at - 1].total_cmp(&self.highest[at]).is_lt() {
            self.highest.swap(at - 1, at);
            at -= 1;
        }
        self.n += 1;
        self.highest[self.n.min(ROBUST_RANK) - 1]
    }
}

/// Moves the window of a `w` × `h` row-major layer by (`dx`, `dy`) cells, in place: cell (x, y)
/// takes what was at (x + dx, y + dy), each kept row's overlap moved as one slice (rows taken
/// in the order that reads each before it is overwritten); what comes into view is `empty`.
pub(crate) fn shift<T: Copy>(v: &mut [T], empty: T, (w, h): (usize, usize), (dx, dy): (i64, i64)) {
    let (wi, hi) = (w as i64, h as i64);
    let (x0, x1) = (0.max(-dx), wi.min(wi - dx));
    let (y0, y1) = (0.max(-dy), hi.min(hi - dy));
    if x0 >= x1 || y0 >= y1 {
        v.fill(empty);
        return;
    }
    let (x0, x1, n) = (x0 as usize, x1 as usize, (x1 - x0) as usize);
    let mut row = |y: i64| {
        let (to, from) = (y as usize * w, ((y + dy) * wi + dx) as usize);
        v.copy_within(from + x0..from + x0 + n, to + x0);
        v[to..to + x0].fill(empty);
        v[to + x1..to + w].fill(empty);
    };
    // A row is read from a row after it (dy > 0) or before it (dy < 0), or from itself.
    if (dy, dx) > (0, 0) {
        (y0..y1).for_each(&mut row);
    } else {
        (y0..y1).rev().for_each(&mut row);
    }
    v[..y0 as usize * w].fill(empty);
    v[y1 as usize * w..].fill(empty);
}

#[derive(Debug, Clone)]
pub struct RollingGrid {
    pub geometry: GridGeometry,
    /// Each cell's evidence. Add to it with [`Self::add_stereo`] and [`Self::add_vote`]: those
    /// record what changed for [`Self::take_changes`]; a write here directly is not recorded.
    pub cells: Vec<CellEvidence>,
    tops: Vec<Tops>,
    /// Range band of each cell's classifier vote.
    vote_band: Vec<u8>,
    /// What changed since the map was last made ([`Self::take_changes`]).
    changes: Changes,
}

impl RollingGrid {
    /// A `size_m` × `size_m` window (the paper's map is about 15 m × 15 m) centred on (x, y).
    pub fn new(size_m: f64, resolution_m: f64, x: f64, y: f64) -> RollingGrid {
        let n = (size_m / resolution_m).round() as usize;
        let mut g = RollingGrid {
            geometry: GridGeometry { resolution_m, width: n, height: n, origin_x_m: 0.0, origin_y_m: 0.0 },
            cells: vec![CellEvidence::default(); n * n],
            tops: vec![Tops::default(); n * n],
            vote_band: vec![u8::MAX; n * n],
            changes: Changes::default(),
        };
        g.changes = Changes::everything(&g.geometry);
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
        let (dx, dy) = (
            ((ox - g.origin_x_m) / g.resolution_m).round() as i64,
            ((oy - g.origin_y_m) / g.resolution_m).round() as i64,
        );
        if dx == 0 && dy == 0 {
            return;
        }
        let (w, h) = (g.width, g.height);
        shift(&mut self.cells, CellEvidence::default(), (w, h), (dx, dy));
        shift(&mut self.tops, Tops::default(), (w, h), (dx, dy));
        shift(&mut self.vote_band, u8::MAX, (w, h), (dx, dy));
        self.geometry.origin_x_m = ox;
        self.geometry.origin_y_m = oy;
        self.changes.record_move((dx, dy), &g);
    }

    /// What changed since the last call (a new grid: everything), for the cost-map layers to
    /// redo only there (`crate::layers::LayerStack::update`).
    pub fn take_changes(&mut self) -> Changes {
        std::mem::take(&mut self.changes)
    }

    /// A stereo point's height above the ground at odom (x, y), seen from `range_m` away. A
    /// cell's height is the [`ROBUST_RANK`]-th highest point (fewer points: the lowest of them)
    /// of its nearest range band.
    pub fn add_stereo(&mut self, x: f64, y: f64, height_m: f32, range_m: f64) {
        if let Some(i) = self.geometry.cell_of(x, y) {
            self.add_stereo_at(i, height_m, range_m);
        }
    }

    /// [`Self::add_stereo`] on cell `i` (row-major, as [`GridGeometry::cell_of`] numbers them).
    pub fn add_stereo_at(&mut self, i: usize, height_m: f32, range_m: f64) {
        if !height_m.is_finite() {
            return;
        }
        let b = band(range_m);
        let t = &mut self.tops[i];
        if b < t.band {
            *t = Tops { band: b, ..Tops::default() };
        }
        if b == t.band {
            self.cells[i].stereo_height_m = Some(t.add(height_m));
            self.changes.touch(i, &self.geometry);
        }
    }

    /// A classifier vote at odom (x, y), from a pixel `range_m` away: a nearer band replaces
    /// the cell's vote; within its band the cell keeps the more confident one, and of equally
    /// confident ones the costlier, so the result does not depend on the order of the votes.
    pub fn add_vote(&mut self, x: f64, y: f64, vote: ClassifierVote, range_m: f64) {
        if let Some(i) = self.geometry.cell_of(x, y) {
            self.add_vote_at(i, vote, range_m);
        }
    }

    /// [`Self::add_vote`] on cell `i` (row-major, as [`GridGeometry::cell_of`] numbers them).
    pub fn add_vote_at(&mut self, i: usize, vote: ClassifierVote, range_m: f64) {
        let b = band(range_m);
        let c = &mut self.cells[i].classifier;
        if b < self.vote_band[i]
            || (b == self.vote_band[i]
                && c.is_none_or(|old| (vote.confidence, vote.cost) >= (old.confidence, old.cost)))
        {
            *c = Some(vote);
            self.vote_band[i] = b;
            self.changes.touch(i, &self.geometry);
        }
    }

    /// Fused costs (costmap_2d scale) and the rule that decided each cell.
    ///
    /// A cell above the override height with no neighbour above it is not trusted to override
    /// the classifier: block matching fattens silhouettes, so rays passing just over a tuft of
    /// tall grass pick up its disparity and land a few centimetres above it — single cells, where
    /// anything the robot must not hit stands over several (a 5 cm post covers two cells at
    /// 5 cm/cell). Such a cell keeps its height for the stereo-only rule.
    /// A cell's cost depends on its own evidence and its 8 neighbours' (see [`Self::cell_cost`]).
    pub fn costs(&self, p: &FusionParams) -> (Vec<i8>, Vec<Decision>) {
        (0..self.cells.len()).map(|i| self.cell_cost(i, p)).unzip()
    }

    /// Cell `i`'s fused cost and the rule that decided it ([`Self::costs`]).
    pub fn cell_cost(&self, i: usize, p: &FusionParams) -> (i8, Decision) {
        let g = &self.geometry;
        let above = |i: usize| self.cells[i].stereo_height_m.is_some_and(|h| h > p.override_height_m);
        let c = &self.cells[i];
        if !above(i) {
            return fuse(c, p);
        }
        let (x, y) = ((i % g.width) as i64, (i / g.width) as i64);
        let supported = (-1..=1i64).flat_map(|dy| (-1..=1i64).map(move |dx| (dx, dy))).any(|(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            (dx, dy) != (0, 0)
                && nx >= 0
                && ny >= 0
                && nx < g.width as i64
                && ny < g.height as i64
                && above(ny as usize * g.width + nx as usize)
        });
        if supported {
            fuse(c, p)
        } else {
            // Below the override for the rule; the stereo-only height still counts.
            fuse(&CellEvidence { stereo_height_m: Some(p.override_height_m), ..*c }, p)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_keeps_the_robust_rank_of_its_heights() {
        // Against sorting all heights so far, highest first, over runs with ties.
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200 {
            let (mut tops, mut all) = (Tops::default(), Vec::new());
            for _ in 0..12 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let h = (s % 7) as f32 * 0.05 - 0.1;
                all.push(h);
                all.sort_by(|a: &f32, b| b.total_cmp(a));
                let want = all[all.len().min(ROBUST_RANK) - 1];
                assert_eq!(tops.add(h).to_bits(), want.to_bits(), "{all:?}");
            }
        }
    }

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
    fn a_shift_moves_each_cell_by_the_offset() {
        let (w, h) = (7usize, 5usize);
        let v: Vec<u32> = (0..(w * h) as u32).collect();
        for (dx, dy) in [(0, 1), (2, -1), (-3, 2), (-1, -4), (7, 0), (0, -5), (9, 9), (3, 0), (-2, 0), (0, 0), (-6, -4)]
        {
            let mut out = v.clone();
            shift(&mut out, u32::MAX, (w, h), (dx, dy));
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    let (sx, sy) = (x + dx, y + dy);
                    let inside = (0..w as i64).contains(&sx) && (0..h as i64).contains(&sy);
                    let want = if inside { v[(sy * w as i64 + sx) as usize] } else { u32::MAX };
                    assert_eq!(out[(y * w as i64 + x) as usize], want, "({x}, {y}) after ({dx}, {dy})");
                }
            }
        }
    }

    #[test]
    fn rolling_keeps_the_overlap() {
        let mut g = RollingGrid::new(10.0, 0.5, 0.0, 0.0);
        g.add_stereo(2.1, 1.1, 0.3, 2.0);
        g.add_stereo(-4.8, 0.0, 0.3, 2.0); // near the back edge
        g.recenter(3.0, 0.0); // drive 3 m forward
        let i = g.geometry.cell_of(2.1, 1.1).unwrap();
        assert_eq!(g.cells[i].stereo_height_m, Some(0.3), "kept at the same odom place");
        assert_eq!(g.cells.iter().filter(|c| c.stereo_height_m.is_some()).count(), 1, "the one behind fell out");
        // A lone high point does not make a cell high: its height is the third highest.
        g.add_stereo(2.1, 1.1, 0.1, 2.0);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.1));
        g.add_stereo(2.1, 1.1, 0.02, 2.0);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.02));
        g.add_stereo(2.1, 1.1, 0.25, 2.0);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.1), "top three: 0.3, 0.25, 0.1");
    }

    #[test]
    fn a_lone_high_cell_does_not_override() {
        let mut g = RollingGrid::new(2.0, 0.1, 0.0, 0.0);
        let p = FusionParams::default();
        let drivable = ClassifierVote::class(0, 0.9);
        for k in 0..g.cells.len() {
            let (x, y) = g.geometry.centre_of(k);
            g.add_stereo(x, y, 0.1, 2.0);
            g.add_vote(x, y, drivable, 2.0);
        }
        // One speck at 18 cm, and a two-cell post at 30 cm.
        for _ in 0..3 {
            g.add_stereo(-0.55, -0.55, 0.18, 2.0);
            g.add_stereo(0.45, 0.45, 0.3, 2.0);
            g.add_stereo(0.55, 0.45, 0.3, 2.0);
        }
        let (costs, decisions) = g.costs(&p);
        let at = |x, y| g.geometry.cell_of(x, y).unwrap();
        assert_eq!(
            (costs[at(-0.55, -0.55)], decisions[at(-0.55, -0.55)]),
            (0, Decision::Classifier),
            "the speck is grass"
        );
        assert_eq!(
            (costs[at(0.45, 0.45)], costs[at(0.55, 0.45)]),
            (terrain_core::cost::LETHAL, terrain_core::cost::LETHAL)
        );
        assert_eq!(costs.iter().filter(|&&c| c != 0).count(), 2);
    }

    #[test]
    fn the_nearest_view_wins() {
        let mut g = RollingGrid::new(10.0, 0.5, 0.0, 0.0);
        let i = g.geometry.cell_of(3.0, 0.0).unwrap();
        // Seen from 7 m: noisy points up to 20 cm.
        for h in [0.2, 0.18, 0.19, 0.05] {
            g.add_stereo(3.0, 0.0, h, 7.0);
        }
        assert_eq!(g.cells[i].stereo_height_m, Some(0.18));
        // From 2 m the grass is 10 cm: that replaces the far view, and far points no longer count.
        for h in [0.1, 0.09, 0.1] {
            g.add_stereo(3.0, 0.0, h, 2.0);
        }
        g.add_stereo(3.0, 0.0, 0.3, 7.5);
        g.add_stereo(3.0, 0.0, 0.3, 6.0);
        assert_eq!(g.cells[i].stereo_height_m, Some(0.09));
        // Votes: a confident far vote gives way to a less confident near one.
        let vote = ClassifierVote::class;
        g.add_vote(3.0, 0.0, vote(100, 0.99), 9.0);
        g.add_vote(3.0, 0.0, vote(0, 0.7), 3.0);
        g.add_vote(3.0, 0.0, vote(100, 0.99), 9.0);
        assert_eq!(g.cells[i].classifier.unwrap().cost, 0);
        g.add_vote(3.0, 0.0, vote(100, 0.8), 3.2);
        assert_eq!(g.cells[i].classifier.unwrap().cost, 100, "same band: the more confident");
    }
}
