//! Inflation as costmap_2d does it: cells within the robot's inscribed radius (its half-width,
//! 15 cm in §5.2.1) of an obstacle are INSCRIBED — the robot's centre must not go there — and
//! cost decays exponentially beyond, out to the inflation radius.

use crate::grid::GridGeometry;
use terrain_core::cost::{INSCRIBED, LETHAL, UNKNOWN};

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
    fn default() -> Self {
        InflationParams { inscribed_radius_m: 0.15, inflation_radius_m: 0.6, cost_scaling: 8.0 }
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
    let r = (p.inflation_radius_m / g.resolution_m).ceil() as i64;
    for (i, &c) in costs.iter().enumerate() {
        if c != LETHAL {
            continue;
        }
        let (cx, cy) = ((i % g.width) as i64, (i / g.width) as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x >= g.width as i64 || y >= g.height as i64 {
                    continue;
                }
                let d = ((dx * dx + dy * dy) as f64).sqrt() * g.resolution_m;
                let v = inflated_cost(d, p);
                let k = y as usize * g.width + x as usize;
                if v > 0 && (out[k] == UNKNOWN || v > out[k]) {
                    out[k] = v;
                }
            }
        }
    }
    out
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
}
