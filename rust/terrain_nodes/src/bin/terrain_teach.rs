//! `rosrun terrain_nav terrain_teach image:=/stereo/left/image_rect_color model:=/terrain_classifier/model model_info:=/terrain_classifier/model_info`
//! then open http://127.0.0.1:8765/

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::terrain_teach::TerrainTeach>();
}
