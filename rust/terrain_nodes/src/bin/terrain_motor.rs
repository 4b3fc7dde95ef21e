//! `rosrun terrain_nav terrain_motor path:=/terrain_planner/path goal:=/terrain_planner/goal _max_speed_mps:=0.5`

use terrain_nodes::{run, terrain_motor};

fn main() {
    let read = terrain_motor::MotorParams::read;
    let (params, specs) = run::start_declared("terrain_motor", read);
    let rate_hz = params.rate_hz;
    let (motor, _subs) = run::wired("terrain_motor", terrain_motor::start(&terrain_ros::RosBus, params));
    let _tuning = run::tune(read, &specs, terrain_motor::TUNABLE, run::retune_by(&motor, terrain_motor::Motor::retune));
    // Commands go out at a fixed rate on ROS time, so stale inputs stop the robot even when no
    // message arrives at all.
    let mut ticker = terrain_motor::Ticker::new(rate_hz, rosrust::now().seconds());
    run::tick_until_shutdown(|now| {
        if ticker.due(now.seconds()) {
            motor.lock().unwrap_or_else(std::sync::PoisonError::into_inner).tick(&terrain_ros::RosBus, now);
        }
    });
}
