//! `rosrun terrain_nav terrain_perception _camera:=stereo _terrain_classifier/model_path:=floor.json`
//! (or `roslaunch terrain_nav robot.launch one_process:=true`): the whole graph in one process.

fn main() {
    terrain_nodes::terrain_perception::main();
}
