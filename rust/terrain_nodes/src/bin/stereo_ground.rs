//! `rosrun terrain_nav stereo_ground points2:=/stereo/points2 _obstacle_height_m:=0.15`

use terrain_nodes::{run, stereo_ground};

fn main() {
    run::serve("stereo_ground", stereo_ground::GroundNodeParams::read, stereo_ground::start);
}
