//! Planner: A* on the fused cost map from the robot to the goal, replanned on every map. Goals
//! come from rviz's "2D Nav Goal" (`geometry_msgs/PoseStamped`, any frame tf can map to odom) or
//! a GPS fix (`sensor_msgs/NavSatFix`, through the `gps_datum` param). Publishes the path
//! (`nav_msgs/Path`, empty when there is no safe one), the drive direction (a pose at the robot
//! facing the path's lookahead point) and the goal in odom (latched, for the motor node).
//!
//! Mission executives and scripts use the `move_base` action instead (`move_base_msgs/MoveBase`
//! under `move_base/`, as move_base serves it): a goal, feedback (the robot's pose; the distance
//! left in the status text), a result when the robot is within `~goal_tolerance_m`, cancel
//! (the path empties and the motor stops), preemption by any newer goal.

use crate::move_base_action::{ActiveGoal, MoveBaseServer, STATUS_PERIOD_S};
use crate::report::{kv, publish_or_log, LogOnChange, Reporter};
use nalgebra::{Point3, UnitQuaternion};
use std::sync::{Arc, Mutex};
use terrain_core::cost_grid::CostGrid;
use terrain_map::planner::plan;
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::cost_grid_from_msg;
use terrain_ros::msgs::actionlib_msgs::GoalID;
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::geometry_msgs::PoseStamped;
use terrain_ros::msgs::move_base_msgs::MoveBaseActionGoal;
use terrain_ros::msgs::nav_msgs::{OccupancyGrid, Path};
use terrain_ros::msgs::sensor_msgs::{NavSatFix, NavSatStatus};
use terrain_ros::msgs::std_msgs::Header;
use terrain_ros::msgs::tf2_msgs::TFMessage;
use terrain_ros::tf::TfBuffer;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// The fused cost map (remap to `/terrain_costmap/costmap`).
pub const TOPIC_MAP: &str = "costmap";
/// rviz's 2D Nav Goal publishes here.
pub const TOPIC_GOAL: &str = "/move_base_simple/goal";
/// A GPS goal (remap to e.g. `/goal_fix`).
pub const TOPIC_FIX: &str = "goal_fix";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_TF_STATIC: &str = "/tf_static";
pub const TOPIC_PATH: &str = "~path";
pub const TOPIC_DIRECTION: &str = "~direction";
/// Latched: the goal in the odom frame; after a cancel, a pose with an empty frame (no goal).
pub const TOPIC_GOAL_ODOM: &str = "~goal";
/// The `move_base` action's topics (see [`crate::move_base_action`]).
pub use crate::move_base_action::{
    TOPIC_ACTION_CANCEL, TOPIC_ACTION_FEEDBACK, TOPIC_ACTION_GOAL, TOPIC_ACTION_RESULT, TOPIC_ACTION_STATUS,
};

mod params;
pub use params::PlannerNodeParams;

struct PlannerNode {
    params: PlannerNodeParams,
    tf: TfBuffer,
    /// A broken tf source repeats at its rate: each distinct fault is logged once.
    tf_errors: LogOnChange,
    goal: Option<(f64, f64)>,
    /// The latest map, checked on arrival (`msg_convert::cost_grid_from_msg`), with its header.
    map: Option<(Header, CostGrid)>,
    path: Box<dyn Publisher<Path>>,
    direction: Box<dyn Publisher<PoseStamped>>,
    goal_odom: Box<dyn Publisher<PoseStamped>>,
    reporter: Reporter,
    action: MoveBaseServer,
}

fn pose(header: &Header, x: f64, y: f64, yaw: f64) -> PoseStamped {
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    let mut p = PoseStamped { header: header.clone(), ..Default::default() };
    p.pose.position.x = x;
    p.pose.position.y = y;
    p.pose.orientation.x = q.i;
    p.pose.orientation.y = q.j;
    p.pose.orientation.z = q.k;
    p.pose.orientation.w = q.w;
    p
}

/// Goals are refused beyond this distance from the odom origin on either axis [m] (1000 km:
/// past any drive, short of where float precision runs out).
pub const MAX_GOAL_M: f64 = 1e6;

impl PlannerNode {
    fn warn<B: Bus>(&mut self, bus: &B, header: &Header, level: i8, what: &str) {
        self.reporter.problem(bus, header.stamp, &header.frame_id, level, what);
    }

    fn check_goal(&self, x: f64, y: f64, from: &str) -> Result<(f64, f64), String> {
        if !(x.abs() <= MAX_GOAL_M && y.abs() <= MAX_GOAL_M) {
            return Err(format!(
                "goal rejected: ({x:.3e}, {y:.3e}) from {from} is beyond ±{MAX_GOAL_M:.0e} m of the {} origin",
                self.params.odom_frame
            ));
        }
        Ok((x, y))
    }

    /// A goal pose in the odom frame, or why it cannot be one.
    fn goal_in_odom(&self, msg: &PoseStamped, from: &str) -> Result<(f64, f64), String> {
        let p = &msg.pose.position;
        if ![p.x, p.y, p.z].iter().all(|v| v.is_finite()) {
            return Err("goal rejected: its position is not finite".into());
        }
        let frame = msg.header.frame_id.trim_start_matches('/');
        if frame == self.params.odom_frame {
            return self.check_goal(p.x, p.y, from);
        }
        // Stamp 0 means "latest", as rviz sends it: use the latest map's time.
        let t = if msg.header.stamp.nanos() == 0 {
            self.map.as_ref().map_or(0.0, |(h, _)| h.stamp.seconds())
        } else {
            msg.header.stamp.seconds()
        };
        let odom_from = self.tf.lookup(&self.params.odom_frame, frame, t).map_err(|e| format!("goal rejected: {e}"))?;
        let q = odom_from * Point3::new(p.x, p.y, p.z);
        self.check_goal(q.x, q.y, from)
    }

    fn set_goal<B: Bus>(&mut self, bus: &B, header: &Header, x: f64, y: f64, from: &str) {
        self.goal = Some((x, y));
        let h = Header { frame_id: self.params.odom_frame.clone(), ..header.clone() };
        publish_or_log(bus, self.goal_odom.as_ref(), pose(&h, x, y, 0.0));
        bus.log(Level::Info, &format!("new goal ({x:.2}, {y:.2}) in {} from {from}", self.params.odom_frame));
        self.replan(bus);
    }

    fn on_goal<B: Bus>(&mut self, bus: &B, msg: PoseStamped) {
        match self.goal_in_odom(&msg, "a goal pose") {
            Ok((x, y)) => {
                self.action.preempt(bus, &format!("a goal on {TOPIC_GOAL}"));
                self.set_goal(bus, &msg.header, x, y, "a goal pose");
            }
            Err(e) => self.warn(bus, &msg.header, DiagnosticStatus::ERROR, &e),
        }
    }

    fn on_action_goal<B: Bus>(&mut self, bus: &B, msg: MoveBaseActionGoal) {
        let id = self.action.goal_id(bus, msg.goal_id);
        let from = format!("move_base goal {}", id.id);
        match self.goal_in_odom(&msg.goal.target_pose, &from) {
            Ok((x, y)) => {
                self.action.accept(bus, ActiveGoal { id, x, y });
                self.set_goal(bus, &msg.goal.target_pose.header, x, y, &from);
            }
            Err(e) => {
                self.action.reject(bus, id, &e);
                self.warn(bus, &msg.header, DiagnosticStatus::ERROR, &format!("{from}: {e}"));
            }
        }
    }

    /// A cancel of the running action goal clears the goal: the path empties and the motor is
    /// told there is no goal (a pose without a frame), so the robot stops.
    fn on_action_cancel<B: Bus>(&mut self, bus: &B, msg: GoalID) {
        let Some(id) = self.action.cancel(bus, &msg) else {
            return bus.log(Level::Info, &format!("move_base cancel {:?} names no active goal", msg.id));
        };
        bus.log(Level::Info, &format!("move_base goal {} cancelled: the path is cleared and the robot stops", id.id));
        self.goal = None;
        let now = bus.now();
        publish_or_log(
            bus,
            self.goal_odom.as_ref(),
            PoseStamped { header: Header { stamp: now, ..Default::default() }, ..Default::default() },
        );
        let header = Header { frame_id: self.params.odom_frame.clone(), stamp: now, ..Default::default() };
        self.publish_path(bus, &header, &[]);
        self.reporter.report(bus, now, "", DiagnosticStatus::OK, "goal cancelled: no path, the robot stops", vec![]);
    }

    fn on_fix<B: Bus>(&mut self, bus: &B, msg: NavSatFix) {
        let Some(datum) = self.params.gps_datum else {
            return self.warn(bus, &msg.header, DiagnosticStatus::ERROR, "GPS goal rejected: no ~gps_datum set");
        };
        if msg.status.status < NavSatStatus::STATUS_FIX
            || !(msg.latitude.is_finite() && msg.longitude.is_finite())
            || msg.latitude.abs() > 90.0
        {
            return self.warn(
                bus,
                &msg.header,
                DiagnosticStatus::ERROR,
                &format!(
                    "GPS goal rejected: no valid fix (status {}, {} {})",
                    msg.status.status, msg.latitude, msg.longitude
                ),
            );
        }
        let (x, y) = datum.to_local(msg.latitude, msg.longitude);
        let from = format!("GPS {:.7} {:.7}", msg.latitude, msg.longitude);
        match self.check_goal(x, y, &from) {
            Ok((x, y)) => {
                self.action.preempt(bus, "a GPS goal");
                self.set_goal(bus, &msg.header, x, y, &from);
            }
            Err(e) => self.warn(bus, &msg.header, DiagnosticStatus::ERROR, &e),
        }
    }

    fn on_map<B: Bus>(&mut self, bus: &B, msg: OccupancyGrid) {
        if msg.header.frame_id.trim_start_matches('/') != self.params.odom_frame {
            return self.warn(
                bus,
                &msg.header,
                DiagnosticStatus::ERROR,
                &format!("map rejected: it is in frame {:?}, not {:?}", msg.header.frame_id, self.params.odom_frame),
            );
        }
        match cost_grid_from_msg(&msg) {
            Ok(grid) => self.map = Some((msg.header, grid)),
            Err(e) => return self.warn(bus, &msg.header, DiagnosticStatus::ERROR, &format!("map rejected: {e}")),
        }
        self.replan(bus);
    }

    fn replan<B: Bus>(&mut self, bus: &B) {
        let Some((map_header, map)) = &self.map else { return };
        let header = Header { frame_id: self.params.odom_frame.clone(), ..map_header.clone() };
        let Some(goal) = self.goal else {
            self.reporter.report(
                bus,
                header.stamp,
                "",
                DiagnosticStatus::OK,
                "no goal: send one with rviz's 2D Nav Goal",
                vec![],
            );
            return;
        };
        let g = map.geometry;
        let robot = match self.tf.lookup(&self.params.odom_frame, &self.params.base_frame, header.stamp.seconds()) {
            Ok(t) => t,
            Err(e) => {
                self.publish_path(bus, &header, &[]);
                return self.warn(
                    bus,
                    &header,
                    DiagnosticStatus::WARN,
                    &format!("not planning: stale or missing tf: {e}"),
                );
            }
        };
        let start = (robot.translation.x, robot.translation.y);
        let robot_yaw = robot.rotation.euler_angles().2;
        let planned = plan(&map.costs, &g, start, goal, &self.params.planner);
        let left_m = planned
            .as_ref()
            .ok()
            .map(|p| p.path.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum::<f64>());
        self.action.progress(bus, &pose(&header, start.0, start.1, robot_yaw), left_m, self.params.goal_tolerance_m);
        match planned {
            Ok(p) => {
                self.publish_path(bus, &header, &p.path);
                let ahead = p
                    .path
                    .iter()
                    .find(|(x, y)| (x - start.0).hypot(y - start.1) >= self.params.lookahead_m)
                    .or(p.path.last())
                    .copied()
                    .unwrap_or(start);
                let yaw = (ahead.1 - start.1).atan2(ahead.0 - start.0);
                publish_or_log(bus, self.direction.as_ref(), pose(&header, start.0, start.1, yaw));
                let length = left_m.unwrap_or(0.0);
                // The goal is always named the same way ("goal (x, y)"), wherever it lies.
                let (to, beyond) = if p.reaches_goal { ("to", "") } else { ("towards", ", which lies beyond the map") };
                let out = if p.escapes { ", first leaving the obstacle the robot stands in" } else { "" };
                let message = format!("path {length:.1} m {to} the goal ({:.1}, {:.1}){beyond}{out}", goal.0, goal.1);
                let values = vec![
                    kv("length_m", format!("{length:.2}")),
                    kv("reaches_goal", p.reaches_goal),
                    kv("direction_deg", format!("{:.1}", yaw.to_degrees())),
                ];
                self.reporter.report(bus, header.stamp, "", DiagnosticStatus::OK, &message, values);
            }
            Err(e) => {
                self.publish_path(bus, &header, &[]);
                self.warn(bus, &header, DiagnosticStatus::WARN, &format!("no safe path: {e}"));
            }
        }
    }

    fn publish_path<B: Bus>(&self, bus: &B, header: &Header, path: &[(f64, f64)]) {
        let poses = path
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| {
                let next = path.get(i + 1).or(path.get(i.saturating_sub(1))).copied().unwrap_or((x, y));
                let yaw =
                    if i + 1 < path.len() { (next.1 - y).atan2(next.0 - x) } else { (y - next.1).atan2(x - next.0) };
                pose(header, x, y, yaw)
            })
            .collect();
        publish_or_log(bus, self.path.as_ref(), Path { header: header.clone(), poses });
    }
}

/// Wires the node to `bus`; keep the returned subscriptions alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: PlannerNodeParams) -> Result<Vec<Subscription>, BusError> {
    let node = Arc::new(Mutex::new(PlannerNode {
        params,
        tf: TfBuffer::default(),
        tf_errors: LogOnChange::default(),
        goal: None,
        map: None,
        path: bus.publisher(TOPIC_PATH, 2, true)?,
        direction: bus.publisher(TOPIC_DIRECTION, 2, false)?,
        goal_odom: bus.publisher(TOPIC_GOAL_ODOM, 1, true)?,
        reporter: Reporter::new(bus, "terrain_nav: planner")?,
        action: MoveBaseServer::new(bus)?,
    }));
    let mut subs = Vec::new();
    for (topic, fixed) in [(TOPIC_TF, false), (TOPIC_TF_STATIC, true)] {
        let (n, b) = (node.clone(), bus.clone());
        subs.push(bus.subscribe(topic, 100, move |m: TFMessage| {
            crate::guard::call(&n, &b, "a tf message", |node| {
                let errors = if fixed { node.tf.insert_static(&m) } else { node.tf.insert_at(&m, b.now().seconds()) };
                for e in errors {
                    node.tf_errors.log(&b, Level::Error, format!("ignoring {e}"));
                }
            })
        })?);
    }
    let (n, b) = (node.clone(), bus.clone());
    subs.push(
        bus.subscribe(TOPIC_MAP, 1, move |m: OccupancyGrid| crate::guard::call(&n, &b, "a map", |n| n.on_map(&b, m)))?,
    );
    let (n, b) = (node.clone(), bus.clone());
    subs.push(
        bus.subscribe(TOPIC_GOAL, 1, move |m: PoseStamped| crate::guard::call(&n, &b, "a goal", |n| n.on_goal(&b, m)))?,
    );
    let (n, b) = (node.clone(), bus.clone());
    subs.push(
        bus.subscribe(TOPIC_FIX, 1, move |m: NavSatFix| crate::guard::call(&n, &b, "a GPS goal", |n| n.on_fix(&b, m)))?,
    );
    let (n, b) = (node.clone(), bus.clone());
    subs.push(bus.subscribe(TOPIC_ACTION_GOAL, 5, move |m: MoveBaseActionGoal| {
        crate::guard::call(&n, &b, "a move_base goal", |n| n.on_action_goal(&b, m))
    })?);
    let (n, b) = (node.clone(), bus.clone());
    subs.push(bus.subscribe(TOPIC_ACTION_CANCEL, 5, move |m: GoalID| {
        crate::guard::call(&n, &b, "a move_base cancel", |n| n.on_action_cancel(&b, m))
    })?);
    // The status list's heartbeat, on wall-clock time (under sim time a paused bag stops ROS
    // time, and a client must still see the server). It ends with the node.
    let (weak, b) = (Arc::downgrade(&node), bus.clone());
    std::thread::Builder::new()
        .name("move_base-status".into())
        .spawn(move || {
            while let Some(n) = weak.upgrade() {
                crate::guard::call(&n, &b, "the move_base status", |n| n.action.publish_status(&b));
                drop(n);
                std::thread::sleep(std::time::Duration::from_secs_f64(STATUS_PERIOD_S));
            }
        })
        .map_err(|e| BusError::Advertise { topic: TOPIC_ACTION_STATUS.into(), reason: e.to_string() })?;
    Ok(subs)
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct TerrainPlanner;

impl crate::node::Node for TerrainPlanner {
    const NAME: &'static str = "terrain_planner";
    type Params = PlannerNodeParams;
    fn read(p: &mut terrain_ros::params::Params) -> PlannerNodeParams {
        PlannerNodeParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: PlannerNodeParams) -> Result<crate::node::Running<PlannerNodeParams>, String> {
        use crate::node::Running;
        start(bus, params).map(Running::reacting).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests;
