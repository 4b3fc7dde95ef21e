//! `rosrun terrain_nav terrain_costmap labelled_cloud:=/stereo_ground/labelled_cloud cost:=/terrain_classifier/cost ...`

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::terrain_costmap::TerrainCostmap>();
}
