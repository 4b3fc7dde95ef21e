//! `rosrun terrain_nav stereo_ground points2:=/stereo/points2 _obstacle_height_m:=0.15`

use terrain_nodes::{run, stereo_ground};
use terrain_ros::RosBus;

fn main() {
    let params = run::start("stereo_ground", stereo_ground::GroundNodeParams::read);
    let _sub = match stereo_ground::start(&RosBus, params) {
        Ok(s) => s,
        Err(e) => {
            rosrust::ros_err!("stereo_ground: {e}");
            std::process::exit(1);
        }
    };
    rosrust::spin();
}
