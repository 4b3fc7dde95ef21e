//! `terrain_planner`'s unit tests: the node on the in-memory bus, no master.

use super::*;
use terrain_core::cost::{FREE, LETHAL};
use terrain_core::grid_geometry::GridGeometry;
use terrain_ros::msg_convert::occupancy_grid_msg;
use terrain_ros::msgs::actionlib_msgs::{GoalStatus, GoalStatusArray};
use terrain_ros::msgs::geometry_msgs::{Transform, TransformStamped};
use terrain_ros::msgs::move_base_msgs::{MoveBaseActionFeedback, MoveBaseActionResult};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::params::Params;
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
        r[3].0.starts_with("/terrain_planner-1-") && r[3].1 == GoalStatus::REJECTED && r[3].2.contains("not finite"),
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
