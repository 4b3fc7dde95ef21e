//! The ROS tools users of costmap_2d-era stacks reach for (#17), on the whole graph replaying
//! the sample bag with its taught model: Debian's `dynparam` retunes the cost map and the motor
//! while they run (the next cost map shows it; a value out of range is refused and changes
//! nothing), and Debian's Python actionlib client drives the planner's `move_base` action:
//! preemption by a newer goal, feedback, a cancel that stops the motor, a goal driven to success.
//! On the one process, as robot.launch starts it: each tunable stage is its own dynparam server
//! (`/terrain_perception/terrain_costmap`), the action's topics are the separate graph's.

use std::time::Duration;
use terrain_bag::BagReader;
use terrain_replay::ros_graph::RosGraph;
use terrain_replay::{graph_inputs, sample, Graph, ONE_PROCESS_NODE};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::nav_msgs::Odometry;
use terrain_tests::Sample;

/// Slow enough for every step below to happen while the bag plays (80 s), on a loaded 2-core
/// machine: they take about 25 s here.
const RATE: &str = "0.25";
const CLIENT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/ros_clients/move_base_client.py");
/// Half-resolution features: this test is about the tools, and leaves the cores to the graph.
const BACKBONE: &str = "efficientnet-lite0/2";

/// The cost map published after this call (not the latched one from before): its cells.
fn next_map(g: &RosGraph) -> Vec<i8> {
    let text = g.output("timeout", &["30", "rostopic", "echo", "-n", "2", "/terrain_costmap/costmap"]).unwrap();
    let data = text
        .lines()
        .rev()
        .find_map(|l| l.trim().strip_prefix("data: ["))
        .unwrap_or_else(|| panic!("no map in {text:.300}"));
    data.trim_end_matches(']').split(',').map(|v| v.trim().parse().unwrap()).collect()
}

/// Cells the robot's centre must not enter (inscribed or lethal), and lethal cells alone.
fn impassable_and_lethal(map: &[i8]) -> (usize, usize) {
    (map.iter().filter(|&&c| c >= 99).count(), map.iter().filter(|&&c| c == 100).count())
}

/// `KEY value...` lines the client printed, by key.
fn fact<'a>(out: &'a str, key: &str) -> &'a str {
    out.lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(' ').map(str::trim))
        .unwrap_or_else(|| panic!("no {key} in:\n{out}"))
}

/// The dynparam server (and parameter namespace) of the one process's stage `stage`.
fn server(stage: &str) -> String {
    format!("{ONE_PROCESS_NODE}/{stage}")
}

fn dynparam(g: &RosGraph, args: &[&str]) -> Result<String, String> {
    let mut all = vec!["30", "rosrun", "dynamic_reconfigure", "dynparam"];
    all.extend_from_slice(args);
    g.output("timeout", &all).map_err(|e| format!("{e:#}"))
}

#[test]
fn dynparam_retunes_and_actionlib_drives_the_running_graph() {
    let s = Sample::open("ros_tools");
    let model = s.save(&sample::teach_model_on(&s.bag, &s.truth, sample::TEACH_FRAME, BACKBONE).unwrap(), "model.json");
    // A goal the drive reaches: where the robot ends, so however late the goal is sent while
    // the bag plays, the robot still gets there.
    let odom: Vec<Odometry> = BagReader::open(&s.bag)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == "/odom")
        .map(|m| decode::<Odometry>(&m.data).unwrap())
        .collect();
    let at = &odom.last().expect("odometry in the sample bag").pose.pose.position;
    let (gx, gy) = (format!("{:.3}", at.x), format!("{:.3}", at.y));

    let mut g = RosGraph::start(&s.work).unwrap();
    let model = model.display().to_string();
    g.launch(
        "terrain_nav",
        "replay.launch",
        &[
            ("play", "false"),
            ("rviz", "false"),
            ("goal", "false"),
            ("model", &model),
            ("backbone", BACKBONE),
            ("one_process", "true"),
        ],
    )
    .unwrap();
    for (topic, node) in graph_inputs(Graph::OneProcess) {
        g.wait_for_subscriber(topic, node, Duration::from_secs(60)).unwrap();
    }
    let bag = s.bag.display().to_string();
    g.spawn("play", "rosbag", &["play", "--clock", "--quiet", "--delay=1", &format!("--rate={RATE}"), &bag]).unwrap();

    // --- dynparam: the cost map's robot half-width, live.
    let listed = dynparam(&g, &["list"]).unwrap();
    let (costmap, classifier, motor) =
        (server("terrain_costmap"), server("terrain_classifier"), server("terrain_motor"));
    for node in [&costmap, &classifier, &motor] {
        assert!(listed.lines().any(|l| l.trim() == node), "{node} not among dynparam's servers:\n{listed}");
    }
    let before = impassable_and_lethal(&next_map(&g));
    let said = dynparam(&g, &["get", &costmap]).unwrap();
    assert!(said.contains("'robot_half_width_m': 0.15"), "{said}");
    dynparam(&g, &["set", &costmap, "robot_half_width_m", "0.6"]).unwrap();
    let after = impassable_and_lethal(&next_map(&g));
    eprintln!("[ros_tools] impassable/lethal cells: {before:?} at 0.15 m, {after:?} at 0.6 m");
    assert!(before.1 > 20 && after.1 > 20, "obstacles in view: {before:?} {after:?}");
    // A disc of 0.6 m around each obstacle instead of 0.15 m: far more cells the centre avoids.
    let ratio = |(imp, leth): (usize, usize)| imp as f64 / leth as f64;
    assert!(ratio(after) > 2.0 * ratio(before), "half-width 0.6 m: {after:?}, 0.15 m: {before:?}");
    // Out of range: refused, nothing changed, and the parameter server agrees with the node.
    assert!(dynparam(&g, &["set", &costmap, "robot_half_width_m", "9"]).is_err(), "9 m accepted");
    assert!(dynparam(&g, &["get", &costmap]).unwrap().contains("'robot_half_width_m': 0.6"));
    assert_eq!(g.output("rosparam", &["get", &format!("{costmap}/robot_half_width_m")]).unwrap().trim(), "0.6");
    dynparam(&g, &["set", &classifier, "min_confidence", "0.2"]).unwrap();
    assert_eq!(g.output("rosparam", &["get", &format!("{classifier}/min_confidence")]).unwrap().trim(), "0.2");

    // --- actionlib: preemption, feedback, a cancel that stops the motor.
    let out = g.output("timeout", &["120", "/usr/bin/python3", CLIENT, "preempt_and_cancel", &gx, &gy]).unwrap();
    eprintln!("[ros_tools] preempt_and_cancel:\n{out}");
    assert!(fact(&out, "FIRST").starts_with("PREEMPTED preempted by goal "), "{out}");
    let fb: Vec<&str> = fact(&out, "FEEDBACK").split_whitespace().collect();
    assert_eq!(fb[0], "odom", "feedback is the robot's pose in odom");
    let left = fact(&out, "SECOND_TEXT");
    assert!(left.ends_with("m left along the path") || left.starts_with("no safe path yet"), "{left}");
    assert!(fact(&out, "DRIVING").parse::<f64>().unwrap() > 0.0);
    assert_eq!(fact(&out, "SECOND"), "PREEMPTED cancelled");
    assert!(fact(&out, "STOPPED_AFTER_S").parse::<f64>().unwrap() < 5.0);
    assert!(fact(&out, "MOTOR_STATUS").contains("stopped: no goal"), "{out}");

    // --- the motor's speed limit, live; then a goal the drive reaches.
    dynparam(&g, &["set", &motor, "max_speed_mps", "0.2"]).unwrap();
    let out = g.output("timeout", &["300", "/usr/bin/python3", CLIENT, "reach", &gx, &gy, "200"]).unwrap();
    eprintln!("[ros_tools] reach ({gx}, {gy}):\n{out}");
    assert!(fact(&out, "RESULT").starts_with("SUCCEEDED reached:"), "{out}");
    assert!(fact(&out, "FEEDBACKS").parse::<usize>().unwrap() > 5, "{out}");
    let fastest: f64 = fact(&out, "MAX_LINEAR").parse().unwrap();
    assert!(fastest > 0.0 && fastest <= 0.2 + 1e-9, "commands up to {fastest} m/s under a 0.2 m/s limit");

    assert!(g.output("rosnode", &["list"]).unwrap().lines().any(|l| l == ONE_PROCESS_NODE), "{ONE_PROCESS_NODE} gone");
    let logs = std::fs::read_to_string(g.home().join("log/latest/rosout.log")).unwrap_or_default();
    assert!(
        logs.contains("reconfiguration refused, nothing changed")
            && logs.contains("~robot_half_width_m = 9 is outside [0, 5]"),
        "the refusal is logged with why"
    );
    g.shut_down().unwrap();
    std::fs::remove_dir_all(&s.work).ok();
}
