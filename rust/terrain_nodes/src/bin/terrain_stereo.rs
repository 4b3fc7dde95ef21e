//! `rosrun terrain_nav terrain_stereo __ns:=/stereo`: the raw pair to `points2` in one process.

use terrain_nodes::{run, terrain_stereo};

fn main() {
    run::serve("terrain_stereo", terrain_stereo::StereoParams::read, terrain_stereo::start);
}
