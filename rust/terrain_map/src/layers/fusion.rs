//! The paper's fusion rule (§2, §5.2) as a layer: stereo above the override height is lethal,
//! else the classifier's confident label (or the untaught cost), else stereo alone ([`crate::fusion::fuse`], with the
//! grid's isolated-cell check, [`RollingGrid::costs`]).

use super::{overwrite_known, CostLayer, LayerParam, LayerParams};
use crate::cell_window::CellWindow;
use crate::rolling_grid::RollingGrid;

/// The stereo-only height (read by the fusion and stereo-only layers alike).
pub const STEREO_OBSTACLE_HEIGHT: LayerParam = LayerParam {
    name: "stereo_obstacle_height_m",
    default: 0.04,
    range: (0.005, 2.0),
    doc: "stereo-only obstacle height, for the stereo-only map and where the classifier is silent (paper §2: 4 cm) [m]",
    tunable: true,
};
pub const OVERRIDE_HEIGHT: LayerParam = LayerParam {
    name: "override_height_m",
    default: 0.15,
    range: (0.01, 5.0),
    doc: "stereo above this is lethal whatever the classifier says (paper §5.2: 15 cm) [m]",
    tunable: true,
};
pub const MIN_CONFIDENCE: LayerParam = LayerParam {
    name: "min_confidence",
    default: 0.6,
    range: (0.0, 1.0),
    doc: "classifier pixels less confident than this are not used [0..1]",
    tunable: true,
};
pub const UNTAUGHT_COST: LayerParam = LayerParam {
    name: "untaught_cost",
    default: 100.0,
    range: (0.0, 100.0),
    doc: "cost of ground the classifier calls untaught (like nothing taught), unless stereo sees it taller than the override height; lethal by default, lower (e.g. 70) lets the planner cross it where no taught way exists [0..100]",
    tunable: true,
};

pub struct Fusion;

impl CostLayer for Fusion {
    fn name(&self) -> &'static str {
        "fusion"
    }
    fn doc(&self) -> &'static str {
        "the paper's rule: stereo over the override height, else the classifier (untaught ground: its own cost), else stereo alone"
    }
    fn params(&self) -> &'static [LayerParam] {
        &[STEREO_OBSTACLE_HEIGHT, OVERRIDE_HEIGHT, MIN_CONFIDENCE, UNTAUGHT_COST]
    }
    /// A cell's cost reads its 8 neighbours' heights (the isolated-cell check): one cell more.
    fn bounds(&self, changed: CellWindow, grid: &RollingGrid, _p: &LayerParams) -> CellWindow {
        changed.grown(1, &grid.geometry)
    }
    fn update(&self, grid: &RollingGrid, p: &LayerParams, window: CellWindow, _below: &[i8], costs: &mut [i8]) {
        overwrite_known(costs, window, &grid.geometry, |i| grid.cell_cost(i, &p.fusion).0);
    }
}
