//! `rosrun terrain_nav terrain_planner costmap:=/terrain_costmap/costmap _gps_datum:="47.1,8.5"`

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::terrain_planner::TerrainPlanner>();
}
