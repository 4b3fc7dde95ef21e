//! `rosrun terrain_nav terrain_costmap labelled_cloud:=/stereo_ground/labelled_cloud cost:=/terrain_classifier/cost ...`

use terrain_nodes::{run, terrain_costmap};

fn main() {
    run::serve("terrain_costmap", terrain_costmap::CostmapParams::read, terrain_costmap::start);
}
