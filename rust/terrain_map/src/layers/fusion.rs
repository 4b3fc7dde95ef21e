//! The paper's fusion rule (§2, §5.2) as a layer: stereo above the override height is lethal,
//! else the classifier's confident label, else stereo alone ([`crate::fusion::fuse`], with the
//! grid's isolated-cell check, [`RollingGrid::costs`]).

use super::{overwrite_known, CostLayer, LayerParams};
use crate::rolling_grid::RollingGrid;

pub struct Fusion;

impl CostLayer for Fusion {
    fn name(&self) -> &'static str {
        "fusion"
    }
    fn doc(&self) -> &'static str {
        "the paper's rule: stereo over the override height, else the classifier, else stereo alone"
    }
    fn update(&self, grid: &RollingGrid, p: &LayerParams, costs: &mut Vec<i8>) {
        overwrite_known(costs, &grid.costs(&p.fusion).0);
    }
}
