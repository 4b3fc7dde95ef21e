//! The graph's one table of nodes ([`graph`]): each line a node of `launch/graph.launch`, in
//! graph order, with where its names resolve and its remaps as the launch file writes them.
//! The one process (`terrain_perception`) and the offline run start their stages from it
//! (`crate::pipeline`), and `tests/launch_files.rs` holds `graph.launch` to it, so a new node
//! is its own module (implementing [`Node`]) and one line here.

use crate::node::Node;
use crate::{
    stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap, terrain_motor, terrain_planner, terrain_stereo,
};

/// Where a node's relative names resolve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Namespace {
    /// The root namespace (`labelled_cloud` is `/labelled_cloud` unless remapped).
    Root,
    /// The camera's (`<group ns="$(arg camera)">`: `left/image_raw` is `/stereo/left/image_raw`).
    Camera,
}

/// A remap target's placeholder for the camera's namespace (`/stereo`).
pub const CAMERA_ARG: &str = "$(arg camera)";
/// A remap target's placeholder for the base's Twist input. In the one process it stays
/// `/cmd_vel`: the process's own `<remap from="/cmd_vel">` in `graph.launch` moves it.
pub const CMD_VEL_ARG: &str = "$(arg cmd_vel)";

/// One line of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub name: &'static str,
    pub namespace: Namespace,
    /// (from, to) as `<remap>` writes them, with [`CAMERA_ARG`] and [`CMD_VEL_ARG`] in targets.
    pub remaps: &'static [(&'static str, &'static str)],
    pub tunable: &'static [&'static str],
}

impl Row {
    fn of<N: Node>(namespace: Namespace, remaps: &'static [(&'static str, &'static str)]) -> Row {
        Row { name: N::NAME, namespace, remaps, tunable: N::TUNABLE }
    }

    /// The node's global name for a camera in `camera` (`/stereo`).
    pub fn global_name(&self, camera: &str) -> String {
        match self.namespace {
            Namespace::Root => format!("/{}", self.name),
            Namespace::Camera => format!("{camera}/{}", self.name),
        }
    }

    /// Its remaps with the placeholders filled in, for the one process.
    pub fn remaps_for(&self, camera: &str) -> Vec<(&'static str, String)> {
        self.remaps
            .iter()
            .map(|(from, to)| (*from, to.replace(CAMERA_ARG, camera).replace(CMD_VEL_ARG, "/cmd_vel")))
            .collect()
    }
}

/// What walks the table: each node's type with its line.
pub trait Visit {
    fn node<N: Node>(&mut self, row: Row);
}

/// The graph, in order (a frame flows down it).
pub fn graph(v: &mut impl Visit) {
    use Namespace::{Camera, Root};
    const CLOUD: &str = "/stereo_ground/labelled_cloud";
    line::<terrain_stereo::TerrainStereo>(v, Camera, &[]);
    line::<stereo_monitor::StereoMonitor>(v, Root, &[("points2", "$(arg camera)/points2")]);
    line::<stereo_ground::StereoGround>(
        v,
        Root,
        &[("points2", "$(arg camera)/points2"), ("right/camera_info", "$(arg camera)/right/camera_info")],
    );
    line::<terrain_classifier::TerrainClassifier>(
        v,
        Root,
        &[
            ("image", "$(arg camera)/left/image_rect_color"),
            ("labelled_cloud", CLOUD),
            ("camera_info", "$(arg camera)/left/camera_info"),
        ],
    );
    line::<terrain_costmap::TerrainCostmap>(
        v,
        Root,
        &[
            ("labelled_cloud", CLOUD),
            ("ground_plane", "/stereo_ground/ground_plane"),
            ("cost", "/terrain_classifier/cost"),
            ("confidence", "/terrain_classifier/confidence"),
            ("camera_info", "$(arg camera)/left/camera_info"),
        ],
    );
    line::<terrain_planner::TerrainPlanner>(v, Root, &[("costmap", "/terrain_costmap/costmap")]);
    line::<terrain_motor::TerrainMotor>(
        v,
        Root,
        &[
            ("path", "/terrain_planner/path"),
            ("goal", "/terrain_planner/goal"),
            ("odom", "/odom"),
            ("cmd_vel", "$(arg cmd_vel)"),
        ],
    );
}

fn line<N: Node>(v: &mut impl Visit, namespace: Namespace, remaps: &'static [(&'static str, &'static str)]) {
    v.node::<N>(Row::of::<N>(namespace, remaps));
}

/// The table's lines.
pub fn rows() -> Vec<Row> {
    struct Rows(Vec<Row>);
    impl Visit for Rows {
        fn node<N: Node>(&mut self, row: Row) {
            self.0.push(row);
        }
    }
    let mut r = Rows(Vec::new());
    graph(&mut r);
    r.0
}

/// The nodes' names, in graph order.
pub fn names() -> Vec<&'static str> {
    rows().iter().map(|r| r.name).collect()
}
