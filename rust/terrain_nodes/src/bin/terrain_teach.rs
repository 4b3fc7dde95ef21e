//! `rosrun terrain_nav terrain_teach image:=/stereo/left/image_rect_color model:=/terrain_classifier/model model_info:=/terrain_classifier/model_info`
//! then open http://127.0.0.1:8765/

use terrain_nodes::{run, terrain_teach};

fn main() {
    run::serve("terrain_teach", terrain_teach::TeachParams::read, terrain_teach::start);
}
