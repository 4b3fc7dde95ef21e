//! `rosrun terrain_nav terrain_costmap labelled_cloud:=/stereo_ground/labelled_cloud cost:=/terrain_classifier/cost ...`

use terrain_nodes::{run, terrain_costmap};

fn main() {
    run::serve_tunable(
        "terrain_costmap",
        terrain_costmap::CostmapParams::read,
        terrain_costmap::TUNABLE,
        terrain_costmap::start_tunable,
    );
}
