//! `rosrun terrain_nav stereo_monitor points2:=/stereo/points2`

use terrain_nodes::{run, stereo_monitor};

fn main() {
    run::serve("stereo_monitor", stereo_monitor::MonitorParams::read, stereo_monitor::start);
}
