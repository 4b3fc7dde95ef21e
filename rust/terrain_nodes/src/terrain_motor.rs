//! Motor: turns the planner's path into `geometry_msgs/Twist` for a skid-steer base (pure
//! pursuit with speed and turn-rate limits, turning on the spot when the path lies well to the
//! side), at a fixed rate. It stops — zero twist — and says why on `~status` when there is no
//! goal or no safe path, the goal is reached, or odometry or the path go stale.

use crate::report::{publish_or_log, Reporter};
use nalgebra::{Quaternion, UnitQuaternion};
use std::sync::{Arc, Mutex};
use terrain_map::pure_pursuit::{command, DriveCommand, DriveParams, StopReason};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::geometry_msgs::{PoseStamped, Twist};
use terrain_ros::msgs::nav_msgs::{Odometry, Path};
use terrain_ros::params::Params;
use terrain_ros::sense::stamp_problem;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// The planner's path (remap to `/terrain_planner/path`).
pub const TOPIC_PATH: &str = "path";
/// The goal in odom (remap to `/terrain_planner/goal`). A goal with an empty frame is no goal:
/// the planner sends it when its goal is cancelled, and the motor stops, waiting for the next.
pub const TOPIC_GOAL: &str = "goal";
pub const TOPIC_ODOM: &str = "odom";
pub const TOPIC_CMD_VEL: &str = "cmd_vel";

#[derive(Debug, Clone, PartialEq)]
pub struct MotorParams {
    pub odom_frame: String,
    pub drive: DriveParams,
    pub rate_hz: f64,
}

/// Parameters tunable while the motor runs (dynamic_reconfigure): the limits people adjust on
/// the field. The command rate and frames are fixed at start-up.
pub const TUNABLE: &[&str] =
    &["max_speed_mps", "max_turn_rate_radps", "lookahead_m", "turn_in_place_deg", "goal_tolerance_m"];

impl MotorParams {
    pub fn read(p: &mut Params) -> Self {
        let d = DriveParams::default();
        MotorParams {
            odom_frame: p.string("odom_frame", "odom", "the frame of odometry, path and goal"),
            drive: DriveParams {
                max_speed_mps: p.f64("max_speed_mps", d.max_speed_mps, "forward speed limit [m/s]", (0.0, 10.0)),
                max_turn_rate_radps: p.f64(
                    "max_turn_rate_radps",
                    d.max_turn_rate_radps,
                    "turn-rate limit [rad/s]",
                    (0.0, 10.0),
                ),
                lookahead_m: p.f64(
                    "lookahead_m",
                    d.lookahead_m,
                    "pure-pursuit lookahead along the path [m]",
                    (0.05, 20.0),
                ),
                turn_in_place_rad: p
                    .f64(
                        "turn_in_place_deg",
                        d.turn_in_place_rad.to_degrees(),
                        "heading error beyond which the base turns on the spot [deg]",
                        (1.0, 180.0),
                    )
                    .to_radians(),
                stale_after_s: p.f64(
                    "stale_after_s",
                    d.stale_after_s,
                    "odometry or a path older than this stops the robot [s]",
                    (0.01, 60.0),
                ),
                goal_tolerance_m: p.f64(
                    "goal_tolerance_m",
                    d.goal_tolerance_m,
                    "the goal counts as reached this close [m]",
                    (0.01, 10.0),
                ),
            },
            rate_hz: p.f64("rate_hz", 10.0, "command rate [Hz]", (0.5, 200.0)),
        }
    }
}

struct Pose {
    stamp: f64,
    x: f64,
    y: f64,
    yaw: f64,
}

pub struct Motor {
    params: MotorParams,
    odom: Option<Pose>,
    path: Option<(f64, Vec<(f64, f64)>)>,
    goal: Option<(f64, f64)>,
    cmd: Box<dyn Publisher<Twist>>,
    reporter: Reporter,
    /// The latest rejected input and when (ROS time [s]): shown on the status for a while, so
    /// the next tick does not hide it.
    rejected: Option<(f64, String)>,
}

/// How long a rejected input stays on the status line [s].
const SHOW_REJECTION_S: f64 = 5.0;

impl Motor {
    fn reject<B: Bus>(&mut self, bus: &B, stamp: rosrust::Time, what: String) {
        self.rejected = Some((bus.now().seconds(), what.clone()));
        self.reporter.problem(bus, stamp, "", DiagnosticStatus::ERROR, &what);
    }

    fn frame_ok(&self, frame: &str) -> bool {
        frame.trim_start_matches('/') == self.params.odom_frame
    }

    fn on_odom<B: Bus>(&mut self, bus: &B, m: Odometry) {
        let (p, q) = (&m.pose.pose.position, &m.pose.pose.orientation);
        let q = Quaternion::new(q.w, q.x, q.y, q.z);
        if ![p.x, p.y, p.z].iter().chain(q.coords.iter()).all(|v| v.is_finite()) || q.norm() < 1e-6 {
            return self.reject(bus, m.header.stamp, "odometry rejected: NaN or zero-quaternion pose".into());
        }
        let (v, w) = (&m.twist.twist.linear, &m.twist.twist.angular);
        if ![v.x, v.y, v.z, w.x, w.y, w.z].iter().all(|x| x.is_finite()) {
            return self.reject(bus, m.header.stamp, "odometry rejected: a twist that is not a number".into());
        }
        // A stamp far from the clock is odometry of no use now: an old one would be stale at once,
        // one from the future would never be (#39: 2^32-1 s was taken as fresh).
        let tolerance_s = self.params.drive.stale_after_s;
        if let Some(why) = stamp_problem(m.header.stamp.seconds(), bus.now().seconds(), tolerance_s) {
            return self.reject(bus, m.header.stamp, format!("odometry rejected: {why}"));
        }
        if !self.frame_ok(&m.header.frame_id) {
            return self.reject(
                bus,
                m.header.stamp,
                format!("odometry rejected: frame {:?} is not {:?}", m.header.frame_id, self.params.odom_frame),
            );
        }
        let yaw = terrain_ros::tf::heading(&nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(p.x, p.y, p.z),
            UnitQuaternion::from_quaternion(q),
        ));
        self.odom = Some(Pose { stamp: m.header.stamp.seconds(), x: p.x, y: p.y, yaw });
    }

    fn on_path<B: Bus>(&mut self, bus: &B, m: Path) {
        if !self.frame_ok(&m.header.frame_id) && !m.poses.is_empty() {
            return self.reject(
                bus,
                m.header.stamp,
                format!("path rejected: frame {:?} is not {:?}", m.header.frame_id, self.params.odom_frame),
            );
        }
        let pts: Vec<(f64, f64)> = m.poses.iter().map(|p| (p.pose.position.x, p.pose.position.y)).collect();
        if pts.iter().any(|(x, y)| !x.is_finite() || !y.is_finite()) {
            return self.reject(bus, m.header.stamp, "path rejected: a point is not finite".into());
        }
        self.path = Some((m.header.stamp.seconds(), pts));
    }

    fn on_goal<B: Bus>(&mut self, bus: &B, m: PoseStamped) {
        let p = &m.pose.position;
        if m.header.frame_id.is_empty() {
            self.goal = None;
            return;
        }
        if !(self.frame_ok(&m.header.frame_id) && p.x.is_finite() && p.y.is_finite()) {
            return self.reject(
                bus,
                m.header.stamp,
                format!("goal rejected: ({}, {}) in frame {:?}", p.x, p.y, m.header.frame_id),
            );
        }
        self.goal = Some((p.x, p.y));
    }

    /// One command at ROS time `now`; published, and returned for tests.
    pub fn tick<B: Bus>(&mut self, bus: &B, now: rosrust::Time) -> DriveCommand {
        let t = now.seconds();
        let c = match (&self.odom, &self.goal, &self.path) {
            (None, _, _) => DriveCommand::stop(StopReason::Waiting("odometry")),
            (_, None, _) => DriveCommand::stop(StopReason::Waiting("goal")),
            (_, _, None) => DriveCommand::stop(StopReason::Waiting("path")),
            (Some(o), Some(g), Some((path_t, path))) => {
                let age = t - o.stamp.min(*path_t);
                command((o.x, o.y, o.yaw), (!path.is_empty()).then_some(path.as_slice()), *g, age, &self.params.drive)
            }
        };
        let mut twist = Twist::default();
        twist.linear.x = c.linear_mps;
        twist.angular.z = c.angular_radps;
        publish_or_log(bus, self.cmd.as_ref(), twist);
        let (level, message) = match c.stopped {
            Some(StopReason::GoalReached) => (DiagnosticStatus::OK, c.stopped.unwrap().to_string()),
            Some(r @ StopReason::Waiting(_)) => (DiagnosticStatus::OK, r.to_string()),
            Some(r @ StopReason::StaleInputs { .. }) => (
                DiagnosticStatus::WARN,
                format!(
                    "stopped: odometry or path is stale (older than {:.1} s: {:.1} s)",
                    self.params.drive.stale_after_s,
                    if let StopReason::StaleInputs { age_s } = r { age_s } else { 0.0 }
                ),
            ),
            Some(r) => (DiagnosticStatus::WARN, r.to_string()),
            None => (DiagnosticStatus::OK, "driving".to_string()),
        };
        let (level, message) = match &self.rejected {
            Some((at, what)) if t - at <= SHOW_REJECTION_S => {
                (level.max(DiagnosticStatus::WARN), format!("{message}; input rejected: {what}"))
            }
            _ => (level, message),
        };
        self.reporter.report(
            bus,
            now,
            "",
            level,
            &message,
            vec![
                crate::report::kv("linear_mps", format!("{:.2}", c.linear_mps)),
                crate::report::kv("angular_radps", format!("{:.2}", c.angular_radps)),
            ],
        );
        c
    }
}

impl Motor {
    /// New limits from live tuning; the next command obeys them.
    pub fn retune(&mut self, params: MotorParams) {
        self.params = params;
    }
}

/// Wires the node to `bus`. The caller ticks the returned motor at `rate_hz` (the binary does,
/// on ROS time); keep the subscriptions alive while it runs.
pub fn start<B: Bus>(bus: &B, params: MotorParams) -> Result<(Arc<Mutex<Motor>>, Vec<Subscription>), BusError> {
    let motor = Arc::new(Mutex::new(Motor {
        params,
        odom: None,
        path: None,
        goal: None,
        cmd: bus.publisher(TOPIC_CMD_VEL, 1, false)?,
        reporter: Reporter::new(bus, "terrain_nav: motor")?,
        rejected: None,
    }));
    let mut subs = Vec::new();
    let (m, b) = (motor.clone(), bus.clone());
    subs.push(bus.subscribe(TOPIC_ODOM, 5, move |msg: Odometry| {
        crate::guard::call(&m, &b, "an odometry message", |m| m.on_odom(&b, msg))
    })?);
    let (m, b) = (motor.clone(), bus.clone());
    subs.push(
        bus.subscribe(TOPIC_PATH, 1, move |msg: Path| crate::guard::call(&m, &b, "a path", |m| m.on_path(&b, msg)))?,
    );
    let (m, b) = (motor.clone(), bus.clone());
    subs.push(bus.subscribe(TOPIC_GOAL, 1, move |msg: PoseStamped| {
        crate::guard::call(&m, &b, "a goal", |m| m.on_goal(&b, msg))
    })?);
    Ok((motor, subs))
}

/// When the motor's next command is due, on ROS time: every `period_s`, catching up neither
/// after a jump ahead (a bag seeked, a stalled machine) nor waiting out a jump back (a bag
/// played again). Kept in seconds as f64: `rosrust::Time - Time` is a Duration of i32 seconds,
/// which wraps for a clock past 2^31 s (a malformed /clock) and once froze the motor for good.
pub struct Ticker {
    period_s: f64,
    next_s: f64,
}

impl Ticker {
    pub fn new(rate_hz: f64, now_s: f64) -> Self {
        Ticker { period_s: 1.0 / rate_hz, next_s: now_s }
    }

    /// Whether a command is due at `now_s` [s]; if so, the next one is scheduled.
    pub fn due(&mut self, now_s: f64) -> bool {
        if now_s >= self.next_s {
            self.next_s += self.period_s;
            if self.next_s < now_s {
                self.next_s = now_s + self.period_s;
            }
            true
        } else {
            if self.next_s - now_s > 2.0 * self.period_s {
                self.next_s = now_s; // the clock went back
            }
            false
        }
    }
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct TerrainMotor;

impl crate::node::Node for TerrainMotor {
    const NAME: &'static str = "terrain_motor";
    type Params = MotorParams;
    fn tunable() -> Vec<&'static str> {
        TUNABLE.to_vec()
    }
    fn read(p: &mut terrain_ros::params::Params) -> MotorParams {
        MotorParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: MotorParams) -> Result<crate::node::Running<MotorParams>, String> {
        use crate::node::Running;
        let mut ticker = Ticker::new(params.rate_hz, bus.now().seconds());
        let (motor, subscriptions) = start(bus, params).map_err(|e| e.to_string())?;
        let retune = crate::run::retune_by(&motor, Motor::retune);
        let bus = bus.clone();
        // Commands go out at a fixed rate on ROS time, so stale inputs stop the robot even when
        // no message arrives at all.
        let tick = move |now: rosrust::Time| {
            if ticker.due(now.seconds()) {
                motor.lock().unwrap_or_else(std::sync::PoisonError::into_inner).tick(&bus, now);
            }
        };
        Ok(Running { subscriptions, retune: Some(retune), tick: Some(Box::new(tick)) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_ros::msgs::geometry_msgs::PoseStamped as Pose3;
    use terrain_ros::msgs::std_msgs::{Header, String as RosString};
    use terrain_ros::MemoryBus;

    fn header(frame: &str, t: f64) -> Header {
        Header { frame_id: frame.into(), stamp: rosrust::Time::from_nanos((t * 1e9) as i64), ..Default::default() }
    }

    fn odom(t: f64, x: f64) -> Odometry {
        let mut o = Odometry { header: header("odom", t), child_frame_id: "base_link".into(), ..Default::default() };
        o.pose.pose.position.x = x;
        o.pose.pose.orientation.w = 1.0;
        o
    }

    fn at(x: f64, y: f64) -> Pose3 {
        let mut p = Pose3 { header: header("odom", 0.0), ..Default::default() };
        p.pose.position.x = x;
        p.pose.position.y = y;
        p
    }

    fn path(t: f64, pts: &[(f64, f64)]) -> Path {
        Path { header: header("odom", t), poses: pts.iter().map(|&(x, y)| at(x, y)).collect() }
    }

    fn motor(bus: &MemoryBus) -> (Arc<Mutex<Motor>>, Vec<Subscription>) {
        let unset = std::collections::HashMap::new();
        let mut p = Params::new(&unset);
        let params = MotorParams::read(&mut p);
        p.finish().unwrap();
        start(bus, params).unwrap()
    }

    #[test]
    fn the_ticker_keeps_its_rate_through_clock_jumps_either_way() {
        let mut t = Ticker::new(10.0, 100.0);
        let ticks = |t: &mut Ticker, from: f64, n: usize| (0..n).filter(|i| t.due(from + *i as f64 * 0.005)).count();
        assert_eq!(ticks(&mut t, 100.0, 200), 10, "10 Hz over 1 s of 5 ms polls");
        // A malformed /clock far ahead (past 2^31 s, where rosrust's Duration wraps), then the
        // bag's clock again: the ticker goes on at 10 Hz on each.
        assert_eq!(ticks(&mut t, 4.29e9, 200), 10);
        assert_eq!(ticks(&mut t, 101.0, 200), 10, "after the jump back");
        assert_eq!(ticks(&mut t, 0.5, 200), 10, "after another");
    }

    fn tick(bus: &MemoryBus, m: &Arc<Mutex<Motor>>, t: f64) -> (DriveCommand, String) {
        bus.spin();
        let c = m.lock().unwrap().tick(bus, rosrust::Time::from_nanos((t * 1e9) as i64));
        bus.spin();
        (c, bus.published::<RosString>(TOPIC_STATUS).pop().unwrap().data)
    }

    #[test]
    fn drives_and_stops_with_reasons() {
        let bus = MemoryBus::new();
        let (m, _s) = motor(&bus);
        assert_eq!(tick(&bus, &m, 1.0).1, "OK: stopped: no odometry yet");
        bus.inject(TOPIC_ODOM, odom(1.0, 0.0));
        assert_eq!(tick(&bus, &m, 1.0).1, "OK: stopped: no goal yet");
        bus.inject(TOPIC_GOAL, at(3.0, 0.0));
        bus.inject(TOPIC_PATH, path(1.0, &[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]));
        let (c, s) = tick(&bus, &m, 1.1);
        assert_eq!((c.linear_mps, c.angular_radps, s.as_str()), (0.5, 0.0, "OK: driving"));
        let twist = bus.published::<Twist>(TOPIC_CMD_VEL).pop().unwrap();
        assert_eq!((twist.linear.x, twist.angular.z), (0.5, 0.0));
        // A path to the left: a left turn within the limit.
        bus.inject(TOPIC_PATH, path(1.2, &[(0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (3.0, 0.0)]));
        let (c, _) = tick(&bus, &m, 1.2);
        assert!(c.angular_radps > 0.0 && c.angular_radps <= 1.0 && c.linear_mps > 0.0, "{c:?}");
        // No safe path: the planner sends an empty one.
        bus.inject(TOPIC_PATH, path(1.3, &[]));
        let (c, s) = tick(&bus, &m, 1.3);
        assert_eq!((c.linear_mps, s.as_str()), (0.0, "WARN: stopped: no safe path to the goal"));
        // Odometry stops coming: stale after 1 s.
        bus.inject(TOPIC_PATH, path(2.5, &[(0.0, 0.0), (3.0, 0.0)]));
        let (c, s) = tick(&bus, &m, 2.5);
        assert_eq!(c.linear_mps, 0.0);
        assert!(s.starts_with("WARN: stopped: odometry or path is stale"), "{s}");
        // At the goal.
        bus.inject(TOPIC_ODOM, odom(2.6, 2.9));
        assert_eq!(tick(&bus, &m, 2.6).1, "OK: stopped: goal reached");
        // The planner's goal cancelled: a goal without a frame is none.
        bus.inject(TOPIC_ODOM, odom(2.7, 0.0));
        bus.inject(TOPIC_GOAL, PoseStamped::default());
        let (c, s) = tick(&bus, &m, 2.7);
        assert_eq!((c.linear_mps, s.as_str()), (0.0, "OK: stopped: no goal yet"));
    }

    #[test]
    fn bad_odometry_and_frames_are_refused() {
        let bus = MemoryBus::new();
        let (m, _s) = motor(&bus);
        bus.inject(TOPIC_ODOM, odom(1.0, 0.0));
        bus.inject(TOPIC_GOAL, at(3.0, 0.0));
        bus.inject(TOPIC_PATH, path(1.0, &[(0.0, 0.0), (3.0, 0.0)]));
        let mut nan = odom(1.05, f64::NAN);
        nan.pose.pose.position.y = 1.0;
        bus.inject(TOPIC_ODOM, nan);
        bus.inject(TOPIC_ODOM, Odometry { header: header("map", 1.05), ..odom(1.05, 1.0) });
        bus.inject(TOPIC_PATH, Path { header: header("base_link", 1.05), ..path(1.05, &[(0.0, 0.0), (0.0, 3.0)]) });
        bus.spin();
        let s: Vec<String> = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        assert_eq!(
            s,
            [
                "ERROR: odometry rejected: NaN or zero-quaternion pose",
                "ERROR: odometry rejected: frame \"map\" is not \"odom\"",
                "ERROR: path rejected: frame \"base_link\" is not \"odom\""
            ]
        );
        let (c, s) = tick(&bus, &m, 1.1);
        assert_eq!(
            (c.linear_mps, s.as_str()),
            (0.5, "WARN: driving; input rejected: path rejected: frame \"base_link\" is not \"odom\""),
            "the last good inputs still drive"
        );
        bus.inject(TOPIC_ODOM, odom(7.0, 0.0));
        bus.inject(TOPIC_PATH, path(7.0, &[(0.0, 0.0), (3.0, 0.0)]));
        assert_eq!(tick(&bus, &m, 7.0).1, "OK: driving", "the rejection shows for 5 s");
    }

    #[test]
    fn odometry_of_no_sense_is_refused_and_the_last_good_one_kept() {
        let bus = MemoryBus::new();
        bus.set_now(1000.0);
        let (m, _s) = motor(&bus);
        bus.inject(TOPIC_ODOM, odom(1000.0, 0.0));
        bus.inject(TOPIC_GOAL, at(3.0, 0.0));
        bus.inject(TOPIC_PATH, path(1000.0, &[(0.0, 0.0), (3.0, 0.0)]));
        let mut nan_twist = odom(1000.0, 2.95);
        nan_twist.twist.twist.linear.x = f64::NAN;
        bus.inject(TOPIC_ODOM, nan_twist);
        for t in [0.0, 1.0, 4294967295.0] {
            bus.inject(TOPIC_ODOM, odom(t, 2.95));
        }
        bus.spin();
        let s: Vec<String> = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        assert_eq!(s.len(), 4, "{s:#?}");
        assert_eq!(s[0], "ERROR: odometry rejected: a twist that is not a number");
        assert!(s[1].starts_with("ERROR: odometry rejected: stamped 0"), "{}", s[1]);
        assert!(s[2].contains("stamped 1.000 s, 999.0 s behind the clock"), "{}", s[2]);
        assert!(s[3].contains("ahead of the clock"), "{}", s[3]);
        let logged = bus.logs().iter().filter(|(_, l)| l.starts_with("odometry rejected")).count();
        assert_eq!(logged, 4, "each refusal logged with its reason");
        let (c, _) = tick(&bus, &m, 1000.1);
        assert_eq!(c.linear_mps, 0.5, "driving on the last good odometry (x = 0), not at the goal (x = 2.95): {c:?}");
    }
}
