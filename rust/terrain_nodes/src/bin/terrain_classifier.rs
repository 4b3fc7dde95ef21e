//! `rosrun terrain_nav terrain_classifier image:=/stereo/left/image_rect_color _model_path:=floor.json`

use terrain_nodes::{run, terrain_classifier};

fn main() {
    run::serve_tunable(
        "terrain_classifier",
        terrain_classifier::ClassifierParams::read,
        terrain_classifier::TUNABLE,
        terrain_classifier::start_tunable,
    );
}
