//! `rosrun terrain_nav terrain_motor path:=/terrain_planner/path goal:=/terrain_planner/goal _max_speed_mps:=0.5`

use terrain_nodes::{run, terrain_motor};

fn main() {
    let params = run::start("terrain_motor", terrain_motor::MotorParams::read);
    let rate_hz = params.rate_hz;
    let (motor, _subs) = match terrain_motor::start(&terrain_ros::RosBus, params) {
        Ok(x) => x,
        Err(e) => {
            rosrust::ros_err!("terrain_motor: {e}");
            std::thread::sleep(std::time::Duration::from_millis(500));
            std::process::exit(1);
        }
    };
    // Commands go out at a fixed rate on ROS time, so stale inputs stop the robot even when no
    // message arrives at all.
    let rate = rosrust::rate(rate_hz);
    while rosrust::is_ok() {
        motor.lock().unwrap().tick(&terrain_ros::RosBus, rosrust::now());
        rate.sleep();
    }
}
