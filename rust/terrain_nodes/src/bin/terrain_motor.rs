//! `rosrun terrain_nav terrain_motor path:=/terrain_planner/path goal:=/terrain_planner/goal _max_speed_mps:=0.5`

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::terrain_motor::TerrainMotor>();
}
