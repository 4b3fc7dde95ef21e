//! Node logic, one module per node, written against [`terrain_ros::Bus`] so it is tested with the
//! in-memory bus; `src/bin/terrain_node.rs` is the one binary that runs each on a real master
//! (the program it is called as: [`node_table::programs`]).
//!
//! The shared pieces are the plain modules below; the nodes' and programs' modules are declared
//! by the two tables after them (`graph_nodes!`, `other_programs!`), so adding one is its file
//! and one line there.

pub mod guard;
pub mod move_base_action;
pub mod node;
#[macro_use]
pub mod node_table;
pub mod offline;
pub mod pipeline;
pub mod report;
pub mod run;
pub mod stamp_sync;

// The programs that are no stage of the graph: the graph in one process, the teaching page's node
// (on the laptop, so not a stage of the robot's graph) and the model pusher.
other_programs!(terrain_perception, terrain_teach, push_model);

// The graph's nodes, in graph order (a frame flows down it): each line declares the node's
// module and is its line of `node_table::graph` (where its names resolve, and its remaps as
// `launch/graph.launch` writes them; `tests/node_table.rs` holds the launch file to this).
graph_nodes! {
    terrain_stereo::TerrainStereo, Camera, [];
    stereo_monitor::StereoMonitor, Root, [("points2", "$(arg camera)/points2")];
    stereo_ground::StereoGround, Root, [
        ("points2", "$(arg camera)/points2"),
        ("right/camera_info", "$(arg camera)/right/camera_info"),
    ];
    terrain_classifier::TerrainClassifier, Root, [
        ("image", "$(arg camera)/left/image_rect_color"),
        ("labelled_cloud", "/stereo_ground/labelled_cloud"),
        ("camera_info", "$(arg camera)/left/camera_info"),
    ];
    terrain_costmap::TerrainCostmap, Root, [
        ("labelled_cloud", "/stereo_ground/labelled_cloud"),
        ("ground_plane", "/stereo_ground/ground_plane"),
        ("cost", "/terrain_classifier/cost"),
        ("confidence", "/terrain_classifier/confidence"),
        ("camera_info", "$(arg camera)/left/camera_info"),
    ];
    terrain_planner::TerrainPlanner, Root, [("costmap", "/terrain_costmap/costmap")];
    terrain_motor::TerrainMotor, Root, [
        ("path", "/terrain_planner/path"),
        ("goal", "/terrain_planner/goal"),
        ("odom", "/odom"),
        ("cmd_vel", "$(arg cmd_vel)"),
    ];
}
