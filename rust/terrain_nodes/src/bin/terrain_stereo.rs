//! `rosrun terrain_nav terrain_stereo __ns:=/stereo`: the raw pair to `points2` in one process.

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::terrain_stereo::TerrainStereo>();
}
