//! `rosrun terrain_nav stereo_ground points2:=/stereo/points2 _obstacle_height_m:=0.15`

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::stereo_ground::StereoGround>();
}
