//! Inflation as a layer (costmap_2d's): cells near a lethal one rise to the inscribed cost
//! within the robot's half-width and decay beyond it ([`crate::inflate::inflate`]).

use super::{CostLayer, LayerParam, LayerParams};
use crate::cell_window::CellWindow;
use crate::inflate::{inflate_in, reach_cells};
use crate::rolling_grid::RollingGrid;

pub const ROBOT_HALF_WIDTH: LayerParam = LayerParam {
    name: "robot_half_width_m",
    default: 0.15,
    range: (0.0, 5.0),
    doc: "the robot's half-width: cells this close to an obstacle are inscribed (paper §5.2.1: 15 cm) [m]",
    tunable: true,
};
pub const INFLATION_RADIUS: LayerParam = LayerParam {
    name: "inflation_radius_m",
    default: 0.6,
    range: (0.0, 10.0),
    doc: "cost decays out to this distance from obstacles [m]",
    tunable: true,
};
pub const COST_SCALING: LayerParam = LayerParam {
    name: "cost_scaling_factor",
    default: 8.0,
    range: (0.0, 100.0),
    doc: "exponential decay rate of inflated cost, as costmap_2d [1/m]",
    tunable: true,
};

pub struct Inflation;

impl CostLayer for Inflation {
    fn name(&self) -> &'static str {
        "inflation"
    }
    fn doc(&self) -> &'static str {
        "obstacles grown by the robot's half-width, cost decaying out to the inflation radius"
    }
    fn params(&self) -> &'static [LayerParam] {
        &[ROBOT_HALF_WIDTH, INFLATION_RADIUS, COST_SCALING]
    }
    /// An obstacle's cost reaches out to the inflation radius.
    fn bounds(&self, changed: CellWindow, grid: &RollingGrid, p: &LayerParams) -> CellWindow {
        changed.grown(reach_cells(&grid.geometry, &p.inflation), &grid.geometry)
    }
    fn update(&self, grid: &RollingGrid, p: &LayerParams, window: CellWindow, below: &[i8], costs: &mut [i8]) {
        inflate_in(below, costs, &grid.geometry, &p.inflation, window);
    }
}
