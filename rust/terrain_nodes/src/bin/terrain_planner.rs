//! `rosrun terrain_nav terrain_planner costmap:=/terrain_costmap/costmap _gps_datum:="47.1,8.5"`

use terrain_nodes::{run, terrain_planner};

fn main() {
    run::serve("terrain_planner", terrain_planner::PlannerNodeParams::read, terrain_planner::start);
}
