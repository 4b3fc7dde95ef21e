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
use terrain_core::grid::GridGeometry;
use terrain_map::geo::GeoDatum;
use terrain_map::planner::{plan, PlannerParams};
use terrain_ros::bus::Level;
use terrain_ros::msgs::actionlib_msgs::GoalID;
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::geometry_msgs::PoseStamped;
use terrain_ros::msgs::move_base_msgs::MoveBaseActionGoal;
use terrain_ros::msgs::nav_msgs::{OccupancyGrid, Path};
use terrain_ros::msgs::sensor_msgs::{NavSatFix, NavSatStatus};
use terrain_ros::msgs::std_msgs::Header;
use terrain_ros::msgs::tf2_msgs::TFMessage;
use terrain_ros::params::Params;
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

#[derive(Debug, Clone, PartialEq)]
pub struct PlannerNodeParams {
    pub odom_frame: String,
    pub base_frame: String,
    pub planner: PlannerParams,
    pub lookahead_m: f64,
    pub gps_datum: Option<GeoDatum>,
    /// A `move_base` action goal succeeds with the robot this close to it [m].
    pub goal_tolerance_m: f64,
}

impl PlannerNodeParams {
    pub fn read(p: &mut Params) -> Self {
        let d = PlannerParams::default();
        let unknown = p.i64(
            "unknown_cost",
            d.unknown_cost.map_or(-1, |c| c as i64),
            "cost assumed for unknown cells; -1: never enter them [0..98]",
            (-1, 98),
        );
        let datum = p.string("gps_datum", "", "LAT,LON[,YAW_DEG] of odom's origin (yaw: odom x from east, counter-clockwise); empty: GPS goals are refused");
        let gps_datum = match datum.trim() {
            "" => None,
            s => match GeoDatum::parse(s) {
                Ok(d) => Some(d),
                Err(e) => {
                    p.invalid(format!("~gps_datum {s:?}: {e}"));
                    None
                }
            },
        };
        PlannerNodeParams {
            odom_frame: p.string("odom_frame", "odom", "the cost map's frame; goals are converted to it"),
            base_frame: p.string("base_frame", "base_link", "the robot's frame: where paths start"),
            planner: PlannerParams {
                cost_weight: p.f64("cost_weight", d.cost_weight, "extra path cost per metre through cost-100 cells, relative to free ground", (0.0, 1000.0)),
                unknown_cost: (unknown >= 0).then_some(unknown as i8),
            },
            lookahead_m: p.f64("lookahead_m", 1.0, "the drive direction points at the path this far ahead [m]", (0.05, 20.0)),
            gps_datum,
            goal_tolerance_m: p.f64("goal_tolerance_m", terrain_map::drive::DriveParams::default().goal_tolerance_m, "a move_base action goal succeeds with the robot this close (the motor stops at its own ~goal_tolerance_m: set both alike) [m]", (0.01, 10.0)),
        }
    }
}

struct PlannerNode {
    params: PlannerNodeParams,
    tf: TfBuffer,
    /// A broken tf source repeats at its rate: each distinct fault is logged once.
    tf_errors: LogOnChange,
    goal: Option<(f64, f64)>,
    map: Option<OccupancyGrid>,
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

/// The cost map's geometry, checked: an OccupancyGrid must not be trusted blindly.
fn geometry(m: &OccupancyGrid) -> Result<GridGeometry, String> {
    let i = &m.info;
    let o = &i.origin.orientation;
    if !(i.resolution > 0.0 && i.resolution.is_finite()) || i.width == 0 || i.height == 0 {
        return Err(format!("map has resolution {} and size {}x{}", i.resolution, i.width, i.height));
    }
    if (i.width as usize) * (i.height as usize) != m.data.len() {
        return Err(format!("map is {}x{} but holds {} cells", i.width, i.height, m.data.len()));
    }
    if let Some((at, c)) = m.data.iter().enumerate().find(|(_, &c)| !terrain_core::cost::is_cost(c)) {
        return Err(format!("cell {at} holds {c}: not a cost (-1 unknown, 0..100)"));
    }
    if (o.x.abs() + o.y.abs() + o.z.abs()) > 1e-6
        || !i.origin.position.x.is_finite()
        || !i.origin.position.y.is_finite()
    {
        return Err("map origin is rotated or not finite: only axis-aligned maps are supported".into());
    }
    Ok(GridGeometry {
        resolution_m: i.resolution as f64,
        width: i.width as usize,
        height: i.height as usize,
        origin_x_m: i.origin.position.x,
        origin_y_m: i.origin.position.y,
    })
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
            self.map.as_ref().map_or(0.0, |m| m.header.stamp.seconds())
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
        if let Err(e) = geometry(&msg) {
            return self.warn(bus, &msg.header, DiagnosticStatus::ERROR, &format!("map rejected: {e}"));
        }
        self.map = Some(msg);
        self.replan(bus);
    }

    fn replan<B: Bus>(&mut self, bus: &B) {
        let Some(map) = &self.map else { return };
        let header = Header { frame_id: self.params.odom_frame.clone(), ..map.header.clone() };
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
        let g = geometry(map).expect("checked on arrival");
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
        let planned = plan(&map.data, &g, start, goal, &self.params.planner);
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
                let errors = if fixed { node.tf.insert_static(&m) } else { node.tf.insert(&m) };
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

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_core::cost::{FREE, LETHAL};
    use terrain_ros::convert::occupancy_grid_msg;
    use terrain_ros::msgs::actionlib_msgs::{GoalStatus, GoalStatusArray};
    use terrain_ros::msgs::geometry_msgs::{Transform, TransformStamped};
    use terrain_ros::msgs::move_base_msgs::{MoveBaseActionFeedback, MoveBaseActionResult};
    use terrain_ros::msgs::std_msgs::String as RosString;
    use terrain_ros::MemoryBus;

    fn header(frame: &str, t: f64) -> Header {
        Header { frame_id: frame.into(), stamp: rosrust::Time::from_nanos((t * 1e9) as i64), ..Default::default() }
    }

    fn robot_at(t: f64, x: f64, y: f64) -> TFMessage {
        let mut tr = Transform::default();
        tr.translation.x = x;
        tr.translation.y = y;
        tr.rotation.w = 1.0;
        TFMessage {
            transforms: vec![TransformStamped {
                header: header("odom", t),
                child_frame_id: "base_link".into(),
                transform: tr,
            }],
        }
    }

    /// 10 m x 10 m at 0.1 m around the origin with a wall at x = 2 from y = -3 to 3.
    fn map(t: f64, wall: bool) -> OccupancyGrid {
        let g = GridGeometry { resolution_m: 0.1, width: 100, height: 100, origin_x_m: -5.0, origin_y_m: -5.0 };
        let mut costs = vec![FREE; 100 * 100];
        if wall {
            for (i, cost) in costs.iter_mut().enumerate() {
                let (x, y) = g.centre_of(i);
                if (x - 2.0).abs() < 0.2 && y.abs() < 3.0 {
                    *cost = LETHAL;
                }
            }
        }
        occupancy_grid_msg(&costs, &g, header("odom", t))
    }

    fn node(bus: &MemoryBus, datum: Option<&str>) -> Vec<Subscription> {
        let mut set = std::collections::HashMap::new();
        if let Some(d) = datum {
            set.insert("gps_datum".to_string(), terrain_ros::params::ParamValue::Str(d.into()));
        }
        let mut p = Params::new(&set);
        let params = PlannerNodeParams::read(&mut p);
        p.finish().unwrap();
        start(bus, params).unwrap()
    }

    fn status(bus: &MemoryBus) -> Vec<String> {
        bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect()
    }

    #[test]
    fn plans_around_the_wall_and_replans() {
        let bus = MemoryBus::new();
        let _s = node(&bus, Some("47.0,8.0"));
        bus.inject(TOPIC_TF, robot_at(1.0, 0.0, 0.0));
        bus.inject(TOPIC_MAP, map(1.0, false));
        bus.spin();
        assert_eq!(status(&bus).last().unwrap(), "OK: no goal: send one with rviz's 2D Nav Goal");
        let mut goal = PoseStamped { header: header("odom", 0.0), ..Default::default() };
        goal.pose.position.x = 4.0;
        bus.inject(TOPIC_GOAL, goal);
        bus.spin();
        let straight = bus.published::<Path>(TOPIC_PATH).pop().unwrap();
        assert!(straight.poses.iter().all(|p| p.pose.position.y.abs() < 0.11), "free map: straight to the goal");
        bus.inject(TOPIC_MAP, map(1.1, true));
        bus.spin();
        let around = bus.published::<Path>(TOPIC_PATH).pop().unwrap();
        let end = &around.poses.last().unwrap().pose.position;
        assert!((end.x - 4.0).abs() < 0.1 && end.y.abs() < 0.1, "reaches the goal");
        assert!(around.poses.iter().any(|p| p.pose.position.y.abs() > 3.0), "goes around the wall's end");
        assert!(
            around.poses.iter().all(|p| (p.pose.position.x - 2.0).abs() >= 0.2 || p.pose.position.y.abs() >= 3.0),
            "never through the wall"
        );
        assert!(
            status(&bus).last().unwrap().starts_with("OK: path")
                && status(&bus).last().unwrap().contains("to the goal (4.0, 0.0)")
        );
        let dir = bus.published::<PoseStamped>(TOPIC_DIRECTION).pop().unwrap();
        assert!(dir.pose.orientation.z.abs() > 0.1, "the drive direction turns towards the gap");

        // A GPS goal 0.0001 deg north of the datum: 11.1 m north, beyond the 10 m map.
        bus.inject(
            TOPIC_FIX,
            NavSatFix { header: header("gps", 1.2), latitude: 47.0001, longitude: 8.0, ..Default::default() },
        );
        bus.spin();
        let g = bus.published::<PoseStamped>(TOPIC_GOAL_ODOM).pop().unwrap();
        assert!((g.pose.position.y - 11.13).abs() < 0.01 && g.pose.position.x.abs() < 1e-6, "{:?}", g.pose.position);
        assert!(
            status(&bus).last().unwrap().contains("towards the goal (0.0, 11.1), which lies beyond the map"),
            "{:?}",
            status(&bus)
        );
    }

    #[test]
    fn bad_goals_maps_and_tf_are_reported() {
        let bus = MemoryBus::new();
        let _s = node(&bus, None);
        bus.inject(TOPIC_TF, robot_at(1.0, 0.0, 0.0));
        let mut goal = PoseStamped { header: header("map", 0.0), ..Default::default() };
        goal.pose.position.x = 1.0;
        bus.inject(TOPIC_GOAL, goal.clone());
        goal.pose.position.x = f64::NAN;
        bus.inject(TOPIC_GOAL, goal);
        let mut far = PoseStamped { header: header("odom", 0.0), ..Default::default() };
        (far.pose.position.x, far.pose.position.y) = (1e300, -1e300);
        bus.inject(TOPIC_GOAL, far);
        bus.inject(TOPIC_FIX, NavSatFix { latitude: 47.0, longitude: 8.0, ..Default::default() });
        let mut broken = map(1.0, false);
        broken.data.truncate(10);
        bus.inject(TOPIC_MAP, broken);
        let mut junk = map(1.0, false);
        junk.data[7] = -128;
        bus.inject(TOPIC_MAP, junk);
        bus.inject(TOPIC_MAP, OccupancyGrid { header: header("base_link", 1.0), ..map(1.0, false) });
        let mut ok = PoseStamped { header: header("odom", 0.0), ..Default::default() };
        ok.pose.position.x = 3.0;
        bus.inject(TOPIC_GOAL, ok);
        bus.inject(TOPIC_MAP, map(5.0, false)); // no tf for the robot at 5 s yet
        bus.inject(TOPIC_TF, robot_at(5.0, 0.0, 0.0));
        bus.inject(TOPIC_MAP, map(5.0, false));
        bus.spin();
        let s = status(&bus);
        let expect = [
            "ERROR: goal rejected: frame \"map\" is unknown to tf",
            "ERROR: goal rejected: its position is not finite",
            "ERROR: goal rejected: (1.000e300, -1.000e300) from a goal pose is beyond ±1e6 m of the odom origin",
            "ERROR: GPS goal rejected: no ~gps_datum set",
            "ERROR: map rejected: map is 100x100 but holds 10 cells",
            "ERROR: map rejected: cell 7 holds -128: not a cost (-1 unknown, 0..100)",
            "ERROR: map rejected: it is in frame \"base_link\", not \"odom\"",
            "WARN: not planning: stale or missing tf: tf odom -> base_link has nothing within 0.2 s of t = 5.000",
            "OK: path 3.0 m to the goal (3.0, 0.0)",
        ];
        assert_eq!(s.len(), expect.len(), "{s:#?}");
        for (got, want) in s.iter().zip(expect) {
            assert!(got.starts_with(want), "{got:?} should start with {want:?}");
        }
        let paths = bus.published::<Path>(TOPIC_PATH);
        assert!(paths[0].poses.is_empty(), "no tf: an empty path, so the motor stops");
    }

    fn action_goal(id: &str, t: f64, x: f64) -> MoveBaseActionGoal {
        let mut target = PoseStamped { header: header("odom", 0.0), ..Default::default() };
        target.pose.position.x = x;
        target.pose.orientation.w = 1.0;
        MoveBaseActionGoal {
            goal_id: GoalID { id: id.into(), stamp: header("", t).stamp },
            goal: terrain_ros::msgs::move_base_msgs::MoveBaseGoal { target_pose: target },
            ..Default::default()
        }
    }

    fn results(bus: &MemoryBus) -> Vec<(String, u8, String)> {
        bus.published::<MoveBaseActionResult>(TOPIC_ACTION_RESULT)
            .into_iter()
            .map(|r| (r.status.goal_id.id, r.status.status, r.status.text))
            .collect()
    }

    #[test]
    fn the_move_base_action_succeeds_preempts_cancels_and_rejects() {
        let bus = MemoryBus::new();
        let _s = node(&bus, None);
        bus.set_now(1.0);
        bus.inject(TOPIC_TF, robot_at(1.0, 0.0, 0.0));
        bus.inject(TOPIC_MAP, map(1.0, false));
        bus.inject(TOPIC_ACTION_GOAL, action_goal("a", 1.0, 4.0));
        bus.spin();
        let fb = bus.published::<MoveBaseActionFeedback>(TOPIC_ACTION_FEEDBACK).pop().unwrap();
        assert_eq!((fb.status.goal_id.id.as_str(), fb.status.status), ("a", GoalStatus::ACTIVE));
        let left_m: f64 = fb
            .status
            .text
            .strip_suffix(" m left along the path")
            .and_then(|m| m.parse().ok())
            .unwrap_or_else(|| panic!("{}", fb.status.text));
        assert!((left_m - 4.0).abs() < 0.2, "{left_m} m left of 4");
        assert_eq!(fb.feedback.base_position.pose.position.x, 0.0);
        assert_eq!(
            bus.published::<PoseStamped>(TOPIC_GOAL_ODOM).pop().unwrap().pose.position.x,
            4.0,
            "the motor gets the goal"
        );
        let listed = bus.published::<GoalStatusArray>(TOPIC_ACTION_STATUS).pop().unwrap();
        assert!(listed.status_list.iter().any(|s| s.goal_id.id == "a" && s.status == GoalStatus::ACTIVE), "{listed:?}");

        // A newer goal preempts; the robot reaching it (within 0.3 m) succeeds it.
        bus.inject(TOPIC_ACTION_GOAL, action_goal("b", 2.0, 3.0));
        bus.inject(TOPIC_TF, robot_at(2.0, 2.8, 0.0));
        bus.inject(TOPIC_MAP, map(2.0, false));
        bus.spin();
        assert_eq!(results(&bus)[0], ("a".into(), GoalStatus::PREEMPTED, "preempted by goal b".into()));
        assert_eq!((results(&bus)[1].0.as_str(), results(&bus)[1].1), ("b", GoalStatus::SUCCEEDED));

        // A cancel stops the robot: the path empties; a cancel naming another goal does nothing.
        bus.inject(TOPIC_ACTION_GOAL, action_goal("c", 3.0, -3.0));
        bus.inject(TOPIC_TF, robot_at(3.0, 2.8, 0.0));
        bus.inject(TOPIC_MAP, map(3.0, false));
        bus.inject(TOPIC_ACTION_CANCEL, GoalID { id: "zzz".into(), ..Default::default() });
        bus.spin();
        assert_eq!(results(&bus).len(), 2, "{:?}", results(&bus));
        assert!(!bus.published::<Path>(TOPIC_PATH).pop().unwrap().poses.is_empty());
        bus.inject(TOPIC_ACTION_CANCEL, GoalID::default());
        bus.inject(TOPIC_MAP, map(3.1, false));
        bus.spin();
        assert_eq!(results(&bus)[2], ("c".into(), GoalStatus::PREEMPTED, "cancelled".into()));
        assert!(
            bus.published::<Path>(TOPIC_PATH).pop().unwrap().poses.is_empty(),
            "no path after a cancel, and no replanning"
        );
        assert_eq!(
            bus.published::<PoseStamped>(TOPIC_GOAL_ODOM).pop().unwrap().header.frame_id,
            "",
            "the motor is told there is no goal"
        );
        assert!(status(&bus).last().unwrap().contains("no goal"), "{:?}", status(&bus).last());

        // A goal the planner cannot use is rejected, and a simple goal preempts an action goal.
        let mut bad = action_goal("d", 4.0, f64::NAN);
        bad.goal_id.id.clear();
        bus.inject(TOPIC_ACTION_GOAL, bad);
        bus.inject(TOPIC_ACTION_GOAL, action_goal("e", 4.0, 2.0));
        let mut simple = PoseStamped { header: header("odom", 4.0), ..Default::default() };
        simple.pose.position.x = -2.0;
        bus.inject(TOPIC_GOAL, simple);
        bus.spin();
        let r = results(&bus);
        assert!(
            r[3].0.starts_with("/terrain_planner-1-")
                && r[3].1 == GoalStatus::REJECTED
                && r[3].2.contains("not finite"),
            "{r:?}"
        );
        assert_eq!(r[4], ("e".into(), GoalStatus::PREEMPTED, format!("preempted by a goal on {TOPIC_GOAL}")));
    }

    #[test]
    fn a_bad_datum_is_a_parameter_error() {
        let set = std::collections::HashMap::from([(
            "gps_datum".to_string(),
            terrain_ros::params::ParamValue::Str("north".into()),
        )]);
        let mut p = Params::new(&set);
        PlannerNodeParams::read(&mut p);
        assert!(p.finish().unwrap_err().0[0].starts_with("~gps_datum \"north\""));
    }
}
