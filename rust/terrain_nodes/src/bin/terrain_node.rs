//! Every terrain_nav node and tool in one binary, which runs the program it is called as (as
//! busybox does): catkin links `devel/lib/terrain_nav/<program>` to it for each name that
//! `terrain_node --list` prints (`catkin_ws/src/terrain_nav/link_programs.cmake`), so
//!
//!   rosrun terrain_nav terrain_classifier image:=/stereo/left/image_rect_color _model_path:=floor.json
//!   rosrun terrain_nav terrain_costmap labelled_cloud:=/stereo_ground/labelled_cloud cost:=/terrain_classifier/cost ...
//!   rosrun terrain_nav terrain_perception _camera:=stereo _terrain_classifier/model_path:=floor.json
//!   rosrun terrain_nav terrain_teach image:=/stereo/left/image_rect_color   (then open http://127.0.0.1:8765/)
//!   rosrun terrain_nav push_model MODEL.json [CLASSIFIER_NODE] [--timeout=SECONDS]
//!
//! and a launch file's `type="terrain_motor"` each run their own node. The programs are
//! `terrain_nodes::node_table::programs` (the graph's table and the few others); one binary
//! links the dependencies once rather than ten times.

fn main() {
    terrain_nodes::node_table::program_main();
}
