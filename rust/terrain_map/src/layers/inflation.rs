//! Inflation as a layer (costmap_2d's): cells near a lethal one rise to the inscribed cost
//! within the robot's half-width and decay beyond it ([`crate::inflate::inflate`]).

use super::{CostLayer, LayerParams};
use crate::inflate::inflate;
use crate::rolling_grid::RollingGrid;

pub struct Inflation;

impl CostLayer for Inflation {
    fn name(&self) -> &'static str {
        "inflation"
    }
    fn doc(&self) -> &'static str {
        "obstacles grown by the robot's half-width, cost decaying out to the inflation radius"
    }
    fn update(&self, grid: &RollingGrid, p: &LayerParams, costs: &mut Vec<i8>) {
        *costs = inflate(costs, &grid.geometry, &p.inflation);
    }
}
