//! The cost map's parameters: declared once (default, unit, range, doc) and read once at
//! start-up; the names [`tunable`] gives may change while it runs.

use terrain_map::layers::{LayerParams, LayerStack, LayerValues};
use terrain_ros::params::Params;

#[derive(Debug, Clone, PartialEq)]
pub struct CostmapParams {
    pub odom_frame: String,
    pub base_frame: String,
    pub size_m: f64,
    pub resolution_m: f64,
    /// What the layers read: every layer parameter's value, as read, and the built-in layers'
    /// views of them.
    pub layer_params: LayerParams,
    /// The `~costmap`'s layers, in order (`terrain_map::layers`).
    pub layers: LayerStack,
    pub max_stereo_range_m: f64,
    pub max_vote_range_m: f64,
    pub vote_step_px: usize,
    pub tf_tolerance_s: f64,
    /// Newer clouds a map may wait behind for the classifier's frame of its stamp (0: none).
    pub classifier_wait_frames: usize,
}

/// Parameters tunable while the node runs (dynamic_reconfigure): those its cost-map layers
/// declare tunable (how heights, the classifier's labels and the robot's size become costs), so a
/// new layer's are served with no list to extend. The map's size, frames and matching are fixed.
pub fn tunable() -> Vec<&'static str> {
    terrain_map::layers::declared().iter().filter(|d| d.tunable).map(|d| d.name).collect()
}

/// The paper's map: fused, then inflated.
pub const DEFAULT_LAYERS: &str = "fusion,inflation";

impl CostmapParams {
    pub fn read(p: &mut Params) -> Self {
        let size_m =
            p.f64("size_m", 15.0, "side of the square rolling map around the robot (paper: ~15 m) [m]", (1.0, 200.0));
        let resolution_m = p.f64("resolution_m", 0.05, "map cell size [m/cell]", (0.01, 1.0));
        // The layers' own parameters, as they declare them (terrain_map::layers).
        let mut values = LayerValues::default();
        for d in terrain_map::layers::declared() {
            values.set(d.name, p.f64(d.name, d.default, d.doc, d.range));
        }
        let layer_params = LayerParams::from_values(values);
        let names = p.string(
            "layers",
            DEFAULT_LAYERS,
            &format!("the ~costmap's layers in order, comma-separated, of: {}", terrain_map::layers::describe()),
        );
        let layers = LayerStack::parse(&names).unwrap_or_else(|e| {
            p.invalid(format!("~layers = {names:?}: {e}"));
            LayerStack::parse(DEFAULT_LAYERS).expect("the default layers exist")
        });
        CostmapParams {
            odom_frame: p.string("odom_frame", "odom", "the map's fixed frame"),
            base_frame: p.string("base_frame", "base_link", "the robot's frame: the map rolls with it"),
            size_m,
            resolution_m,
            layer_params,
            layers,
            max_stereo_range_m: p.f64("max_stereo_range_m", 8.0, "stereo points farther than this are not mapped: height error grows with range squared [m]", (0.5, 100.0)),
            max_vote_range_m: p.f64("max_classifier_range_m", 12.0, "classifier pixels landing farther than this are not mapped [m]", (0.5, 100.0)),
            vote_step_px: p.i64("classifier_step_px", 2, "every n-th pixel of the classifier's images is placed on the map", (1, 64)) as usize,
            tf_tolerance_s: p.f64("tf_tolerance_s", 0.2, "tf may be this far from a message's stamp before it counts as stale [s]", (0.0, 10.0)),
            classifier_wait_frames: p.i64("classifier_wait_frames", 3, "a stereo frame's map waits for the classifier's frame of the same stamp while fewer than this many newer clouds are ready (0: publish at once; maps then depend on timing) [frames]", (0, 50)) as usize,
        }
    }
}
