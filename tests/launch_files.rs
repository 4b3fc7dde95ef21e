//! The launch files through `roslaunch terrain_nav …` on a real master: robot.launch brings up
//! the whole graph (every node registered and subscribed where its remaps say), and teach.launch
//! — the laptop side — pushes a trained model into that running classifier (on the GPU path),
//! acknowledged. A node of the robot's graph that cannot start ends the launch.
//! (replay.launch is what every replay test runs.)

use std::time::Duration;
use terrain_replay::{graph_inputs, sample, Graph, RosGraph, ONE_PROCESS_NODE};
use terrain_tests::{acknowledged_version, Sample};

#[test]
fn robot_launch_runs_the_graph_and_teach_launch_pushes_a_model() {
    let s = Sample::open("launch");
    let model = s.save(&sample::teach_model(&s.bag, &s.truth, sample::TEACH_FRAME).unwrap(), "model.json");
    let work = s.work;

    let mut g = RosGraph::start(&work).unwrap();
    // On the GPU path (Mesa's lavapipe in CI, the robot's GPU on a robot); the one process, as
    // robot.launch starts by default.
    g.launch("terrain_nav", "robot.launch", &[("classifier_device", "gpu")]).unwrap();
    // Subscribed to what robot.launch wires into it from the robot.
    let goal = ("/move_base_simple/goal", ONE_PROCESS_NODE);
    for (topic, node) in graph_inputs(Graph::OneProcess).into_iter().chain([goal]) {
        g.wait_for_subscriber(topic, node, Duration::from_secs(60))
            .unwrap_or_else(|e| panic!("{node} on {topic}: {e}"));
    }
    let info = g.output("rostopic", &["info", "/cmd_vel"]).unwrap();
    assert!(info.contains(ONE_PROCESS_NODE), "the motor stage publishes /cmd_vel on the robot: {info}");
    // A topic between stages is advertised under the separate graph's name, for rviz and
    // recording, but the stages take it in the process: nobody takes it from ROS.
    let info = g.output("rostopic", &["info", "/stereo_ground/labelled_cloud"]).unwrap();
    assert!(info.contains(ONE_PROCESS_NODE) && info.contains("Subscribers: None"), "{info}");
    let status = g.wait_for_message("/terrain_motor/status", Duration::from_secs(30), |_| true).unwrap();
    assert!(status.contains("stopped: no odometry yet"), "{status}");

    g.launch(
        "terrain_nav",
        "teach.launch",
        &[("model", model.to_str().unwrap()), ("rviz", "false"), ("bind", "127.0.0.1:0")],
    )
    .unwrap();
    // push_model says which version it saw acknowledged: the digest of this push's bytes (the
    // file and a nonce), so neither the file's own digest nor the start-up model's.
    let file_version = &terrain_features::weights::sha256_hex(&std::fs::read(&model).unwrap())[..16];
    let mut version = String::new();
    g.wait_until(Duration::from_secs(60), "push_model's acknowledgement", || {
        let said = g.log_of("roslaunch_teach.launch");
        version = acknowledged_version(&said).unwrap_or("").to_string();
        !version.is_empty()
    })
    .unwrap();
    assert_ne!(&version, file_version, "a push's version carries its nonce");
    let version = &version;
    let ack = g
        .wait_for_message("/terrain_classifier/model_info", Duration::from_secs(60), |s| s.contains(version.as_str()))
        .unwrap();
    assert!(ack.contains(&format!("model {version} backbone efficientnet-lite0")), "{ack}");
    assert!(ack.contains("labelling on the GPU"), "classifier_device:=gpu: {ack}");
    // The teaching page came up with it, subscribed to the robot's camera and acknowledgements.
    g.wait_for_subscriber("/stereo/left/image_rect_color", "/terrain_teach", Duration::from_secs(60)).unwrap();
    g.wait_for_subscriber("/terrain_classifier/model_info", "/terrain_teach", Duration::from_secs(60)).unwrap();

    // A push the classifier cannot fetch (this side advertises a host name nobody can reach,
    // as a laptop without ROS_IP does) is not acknowledged, though the classifier's latched
    // acknowledgement of the same file's earlier push is there to be read (#17: it was taken).
    let model_arg = model.display().to_string();
    let out = g
        .command("rosrun")
        .args(["terrain_nav", "push_model", &model_arg, "--timeout=8"])
        .env("ROS_HOSTNAME", "unreachable.invalid")
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "an unfetchable push must fail: {stdout} {stderr}");
    assert!(!stdout.contains("acknowledged"), "{stdout}");
    assert!(stderr.contains("no acknowledgement of this push") && stderr.contains("ROS_IP"), "{stderr}");
    // The same file pushed properly is acknowledged again, with a version of its own.
    let again = g.output("rosrun", &["terrain_nav", "push_model", &model_arg]).unwrap();
    let v2 = acknowledged_version(&again).unwrap_or_else(|| panic!("{again}"));
    assert_ne!(v2, version.as_str(), "each push has its own version");
    drop(g);
    std::fs::remove_dir_all(&work).ok();
}

#[test]
fn a_robot_node_that_cannot_start_ends_the_launch() {
    // (one_process, what refuses, the parameter as it names it)
    for (one_process, refuser, param) in [
        ("false", "terrain_costmap", "~robot_half_width_m"),
        ("true", "terrain_perception", "~terrain_costmap/robot_half_width_m"),
    ] {
        let work =
            std::env::temp_dir().join(format!("terrain_nav_launch_required_{one_process}_{}", std::process::id()));
        std::fs::create_dir_all(&work).unwrap();
        let mut g = RosGraph::start(&work).unwrap();
        // An out-of-range half-width: the cost map refuses to start (exit 2), and roslaunch, whose
        // node it is `required`, takes the rest of the graph down instead of running it map-less.
        g.launch("terrain_nav", "robot.launch", &[("robot_half_width_m", "99"), ("one_process", one_process)]).unwrap();
        let end = std::time::Instant::now() + Duration::from_secs(90);
        while g.exit_status("roslaunch robot.launch").is_none() {
            assert!(
                std::time::Instant::now() < end,
                "roslaunch still runs a graph without its cost map:\n{}",
                g.log_of("roslaunch_robot.launch")
            );
            std::thread::sleep(Duration::from_millis(200));
        }
        let said = g.log_of("roslaunch_robot.launch");
        assert!(said.contains(&format!("{param} = 99 is outside [0, 5]")), "{said}");
        assert!(said.contains(&format!("REQUIRED process [{refuser}")), "{said}");
        drop(g);
        std::fs::remove_dir_all(&work).ok();
    }
}

#[test]
fn replay_launch_defaults_to_the_sample_goal() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/replay.launch")).unwrap();
    let default = |name: &str| -> f64 {
        let pattern = format!("<arg name=\"{name}\" default=\"");
        let at = text.find(&pattern).unwrap_or_else(|| panic!("no {name} arg")) + pattern.len();
        text[at..].split('"').next().unwrap().parse().unwrap()
    };
    let (x, y) = sample::sample_goal();
    assert!(
        (default("goal_x") - x).abs() < 0.01 && (default("goal_y") - y).abs() < 0.01,
        "replay.launch's goal ({}, {}) is not the sample's ({x:.3}, {y:.3})",
        default("goal_x"),
        default("goal_y")
    );
}
