//! `rosrun terrain_nav terrain_classifier image:=/stereo/left/image_rect_color _model_path:=floor.json`

use terrain_nodes::{run, terrain_classifier};
use terrain_ros::RosBus;

fn main() {
    let params = run::start("terrain_classifier", terrain_classifier::ClassifierParams::read);
    let _subs = match terrain_classifier::start(&RosBus, params) {
        Ok(s) => s,
        Err(e) => {
            rosrust::ros_err!("terrain_classifier: {e}");
            std::thread::sleep(std::time::Duration::from_millis(500));
            std::process::exit(1);
        }
    };
    rosrust::spin();
}
