//! The stereo-only rule (§2) as a layer: obstacle above the stereo-only height, else free;
//! the paper's baseline, and the node's `~stereo_only` map.

use super::{overwrite_known, CostLayer, LayerParam, LayerParams};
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
    fn update(&self, grid: &RollingGrid, p: &LayerParams, costs: &mut Vec<i8>) {
        let decided: Vec<i8> = grid.cells.iter().map(|c| stereo_only(c, &p.fusion)).collect();
        overwrite_known(costs, &decided);
    }
}
