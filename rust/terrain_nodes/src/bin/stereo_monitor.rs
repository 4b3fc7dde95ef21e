//! `rosrun terrain_nav stereo_monitor points2:=/stereo/points2`

use terrain_nodes::{run, stereo_monitor};
use terrain_ros::RosBus;

fn main() {
    let params = run::start("stereo_monitor", stereo_monitor::MonitorParams::read);
    let _sub = match stereo_monitor::start(&RosBus, params) {
        Ok(s) => s,
        Err(e) => {
            rosrust::ros_err!("stereo_monitor: {e}");
            std::process::exit(1);
        }
    };
    rosrust::spin();
}
