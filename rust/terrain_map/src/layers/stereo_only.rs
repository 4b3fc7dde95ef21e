//! The stereo-only rule (§2) as a layer: obstacle above the stereo-only height, else free;
//! the paper's baseline, and the node's `~stereo_only` map.

use super::{overwrite_known, CostLayer, LayerParam, LayerParams};
use crate::cell_window::CellWindow;
use crate::fusion::stereo_only;
use crate::rolling_grid::RollingGrid;

pub struct StereoOnly;

impl CostLayer for StereoOnly {
    fn name(&self) -> &'static str {
        "stereo_only"
    }
    fn doc(&self) -> &'static str {
        "stereo heights alone: obstacle above the stereo-only height, else free"
    }
    fn params(&self) -> &'static [LayerParam] {
        &[super::fusion::STEREO_OBSTACLE_HEIGHT]
    }
    fn update(&self, grid: &RollingGrid, p: &LayerParams, window: CellWindow, _below: &[i8], costs: &mut [i8]) {
        overwrite_known(costs, window, &grid.geometry, |i| stereo_only(&grid.cells[i], &p.fusion));
    }
}
