//! Inflation as costmap_2d does it: cells within the robot's inscribed radius (its half-width,
//! 15 cm in §5.2.1) of an obstacle are INSCRIBED — the robot's centre must not go there — and
//! cost decays exponentially beyond, out to the inflation radius.

use crate::cell_window::CellWindow;
use crate::rolling_grid::GridGeometry;
use terrain_core::cost::{INSCRIBED, LETHAL, UNKNOWN};

const _: () = assert!(UNKNOWN < 1, "unknown is below every inflated cost, so a max keeps a cost over it");

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InflationParams {
    /// The robot's half-width [m].
    pub inscribed_radius_m: f64,
    /// How far cost spreads from an obstacle [m].
    pub inflation_radius_m: f64,
    /// Exponential decay rate beyond the inscribed radius [1/m].
    pub cost_scaling: f64,
}

impl Default for InflationParams {
    /// The defaults the inflation layer declares (`crate::layers::inflation`).
    fn default() -> Self {
        crate::layers::LayerParams::default().inflation
    }
}

/// costmap_2d's decay on the OccupancyGrid scale: 99 inside the inscribed radius, then
/// 98·exp(−k (d − r)), rounded; 0 beyond the inflation radius.
pub fn inflated_cost(d: f64, p: &InflationParams) -> i8 {
    // Distances come from cell counts × resolution: allow for their rounding.
    const EPS: f64 = 1e-9;
    if d <= EPS {
        LETHAL
    } else if d <= p.inscribed_radius_m + EPS {
        INSCRIBED
    } else if d <= p.inflation_radius_m + EPS {
        (98.0 * (-p.cost_scaling * (d - p.inscribed_radius_m)).exp()).round() as i8
    } else {
        0
    }
}

/// Inflates every lethal cell of `costs`; a cell keeps the higher of its own and the inflated
/// cost, and unknown cells stay unknown unless an obstacle's inflation reaches them.
pub fn inflate(costs: &[i8], g: &GridGeometry, p: &InflationParams) -> Vec<i8> {
    let mut out = costs.to_vec();
    inflate_in(costs, &mut out, g, p, CellWindow::whole(g));
    out
}

/// How far an obstacle's cost reaches [cells]: a change of obstacles in a window changes the
/// inflated costs within this many cells of it.
pub fn reach_cells(g: &GridGeometry, p: &InflationParams) -> usize {
    (p.inflation_radius_m / g.resolution_m).ceil() as usize
}

/// [`inflate`] of `costs` into `out` (which holds `costs` within `window` on the call), writing
/// only the cells of `window`, from every lethal cell of `costs` within [`reach_cells`] of it.
///
/// Only an obstacle's edge cells spread cost (outside an obstacle the nearest obstacle cell is
/// always an edge cell), through a kernel of costs computed once: per row of it, the run of
/// columns it reaches (a disc's row is one run), merged into the map's row by a max, which is
/// what "the higher of its own and the inflated cost" is (unknown, −1, is below every cost).
pub fn inflate_in(costs: &[i8], out: &mut [i8], g: &GridGeometry, p: &InflationParams, window: CellWindow) {
    if window.is_empty() {
        return;
    }
    let r = reach_cells(g, p) as i64;
    let cost = |dx: i64, dy: i64| inflated_cost(((dx * dx + dy * dy) as f64).sqrt() * g.resolution_m, p);
    // (dy, first dx, costs along the run).
    let kernel: Vec<(i64, i64, Vec<i8>)> = (-r..=r)
        .filter_map(|dy| {
            let first = (-r..=r).find(|&dx| cost(dx, dy) > 0)?;
            let run: Vec<i8> = (first..=r).map(|dx| cost(dx, dy)).take_while(|&c| c > 0).collect();
            Some((dy, first, run))
        })
        .collect();
    debug_assert!(kernel
        .iter()
        .all(|(dy, first, run)| (-r..=r)
            .all(|dx| (cost(dx, *dy) > 0) == (dx >= *first && dx < first + run.len() as i64))));
    let (w, h) = (g.width as i64, g.height as i64);
    let (wx0, wy0, wx1, wy1) = (window.x0 as i64, window.y0 as i64, window.x1 as i64, window.y1 as i64);
    let lethal = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && costs[(y * w + x) as usize] == LETHAL;
    let seeds = window.grown(r as usize, g);
    for cy in seeds.y0 as i64..seeds.y1 as i64 {
        for cx in seeds.x0 as i64..seeds.x1 as i64 {
            if !lethal(cx, cy) {
                continue;
            }
            if lethal(cx + 1, cy) && lethal(cx - 1, cy) && lethal(cx, cy + 1) && lethal(cx, cy - 1) {
                continue; // inside an obstacle: its edge cells reach everything it would
            }
            for (dy, first, run) in &kernel {
                let y = cy + dy;
                let (x0, x1) = ((cx + first).max(wx0), (cx + first + run.len() as i64).min(wx1));
                if y < wy0 || y >= wy1 || x0 >= x1 {
                    continue;
                }
                let row = &mut out[(y * w + x0) as usize..(y * w + x1) as usize];
                let from = (x0 - cx - first) as usize;
                row.iter_mut().zip(&run[from..]).for_each(|(o, &v)| *o = (*o).max(v));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decays_like_costmap_2d() {
        let p = InflationParams::default();
        assert_eq!(inflated_cost(0.0, &p), LETHAL);
        assert_eq!(inflated_cost(0.15, &p), INSCRIBED);
        assert_eq!(inflated_cost(0.16, &p), 90);
        assert!(inflated_cost(0.5, &p) < 10 && inflated_cost(0.5, &p) > 0);
        assert_eq!(inflated_cost(0.61, &p), 0);
    }

    #[test]
    fn inflates_around_an_obstacle() {
        let g = GridGeometry { resolution_m: 0.05, width: 40, height: 40, origin_x_m: 0.0, origin_y_m: 0.0 };
        let mut costs = vec![0i8; 1600];
        costs[20 * 40 + 20] = LETHAL;
        costs[0] = UNKNOWN;
        let out = inflate(&costs, &g, &InflationParams::default());
        assert_eq!(out[20 * 40 + 20], LETHAL);
        assert_eq!(out[20 * 40 + 23], INSCRIBED, "15 cm away");
        assert!(out[20 * 40 + 26] < INSCRIBED && out[20 * 40 + 26] > 0, "30 cm away");
        assert_eq!(out[0], UNKNOWN, "far unknown stays unknown");
    }

    #[test]
    fn edges_only_equals_every_cell() {
        // Blobs and specks on a 60x60 grid: inflating from edge cells only must give exactly
        // what the nearest lethal cell's distance gives.
        let g = GridGeometry { resolution_m: 0.05, width: 60, height: 60, origin_x_m: 0.0, origin_y_m: 0.0 };
        let mut costs = vec![0i8; 3600];
        let mut state = 7u64;
        for _ in 0..12 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            let (cx, cy, r) = ((state >> 33) % 60, (state >> 40) % 60, (state >> 50) % 6);
            for y in 0..60u64 {
                for x in 0..60u64 {
                    if (x as i64 - cx as i64).pow(2) + (y as i64 - cy as i64).pow(2) <= (r * r) as i64 {
                        costs[(y * 60 + x) as usize] = LETHAL;
                    }
                }
            }
        }
        costs[5] = UNKNOWN;
        let p = InflationParams::default();
        let fast = inflate(&costs, &g, &p);
        for i in 0..3600 {
            let (x, y) = ((i % 60) as f64, (i / 60) as f64);
            let d = (0..3600)
                .filter(|&j| costs[j] == LETHAL)
                .map(|j| (((j % 60) as f64 - x).powi(2) + ((j / 60) as f64 - y).powi(2)).sqrt() * 0.05)
                .fold(f64::INFINITY, f64::min);
            let v = if d.is_finite() { inflated_cost(d, &p) } else { 0 };
            let want = if v > 0 && (costs[i] == UNKNOWN || v > costs[i]) { v } else { costs[i] };
            assert_eq!(fast[i], want, "cell {i}");
        }
    }
}
