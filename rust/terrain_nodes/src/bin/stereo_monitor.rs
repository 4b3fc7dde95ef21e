//! `rosrun terrain_nav stereo_monitor points2:=/stereo/points2`

fn main() {
    terrain_nodes::run::node_main::<terrain_nodes::stereo_monitor::StereoMonitor>();
}
