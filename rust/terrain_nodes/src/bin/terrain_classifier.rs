//! `rosrun terrain_nav terrain_classifier image:=/stereo/left/image_rect_color _model_path:=floor.json`

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::terrain_classifier::TerrainClassifier>();
}
