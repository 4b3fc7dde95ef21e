//! The whole graph on the shipped bag, as the paper runs it (§2, §5.2): teach on one frame,
//! push the model over ROS (`push_model`, acknowledged on `~model_info`), give a goal with rviz's
//! topic, replay — then judge the classifier's label images, the fused cost map, the stereo-only
//! map, the planner's paths and the motor's commands against the simulator's truth. Scenarios
//! (a) tall grass and (b) flat mud come from the same replay: one replay, every verdict.

use terrain_bag::BagReader;
use terrain_map::inflate::InflationParams;
use terrain_replay::map_eval::{map_error, path_error, Navigation};
use terrain_replay::truth_eval::label_error;
use terrain_replay::{replay, sample, ReplayOptions};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::geometry_msgs::Twist;
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_tests::{acknowledged_version, Sample};

const COSTMAP: &str = "/terrain_costmap/costmap";
const STEREO_ONLY: &str = "/terrain_costmap/stereo_only";
const PATH: &str = "/terrain_planner/path";
const LABELS: &str = "/terrain_classifier/labels";
const MODEL_INFO: &str = "/terrain_classifier/model_info";

#[test]
fn taught_graph_maps_plans_and_drives() {
    let s = Sample::open("navigation");
    let model_path = s.save(&sample::teach_model(&s.bag, &s.truth, sample::TEACH_FRAME).unwrap(), "model.json");
    let Sample { bag, truth, work } = s;
    let goal = sample::sample_goal();
    let topics = [COSTMAP, STEREO_ONLY, PATH, "/terrain_motor/cmd_vel", "/terrain_motor/status", LABELS, MODEL_INFO];
    // Half speed: this test judges what the maps and paths say, not how many a loaded 2-core
    // machine makes at full speed (real time gave 94-147 maps from day to day; throughput is
    // `replay_bench`'s to measure).
    let opts = ReplayOptions {
        rate: 0.5,
        push_model: Some(&model_path),
        goal: Some(goal),
        ..ReplayOptions::new(&bag, &work, &topics)
    };
    let mut said = Vec::new();
    let recorded = replay(&opts, |s| {
        eprintln!("[navigation] {s}");
        said.push(s.to_string());
    })
    .unwrap();

    // The classifier ran the pushed model: the version acknowledged is the digest of what this
    // push sent (the file plus its nonce), and its labels match the truth.
    let info: Vec<String> = BagReader::open(&recorded)
        .unwrap()
        .filter_map(|m| m.ok())
        .filter(|m| m.topic == MODEL_INFO)
        .map(|m| decode::<RosString>(&m.data).unwrap().data)
        .collect();
    let version = said.iter().find_map(|s| acknowledged_version(s)).expect("push_model said acknowledged");
    assert!(
        info.iter().any(|i| i.starts_with(&format!("model {version} "))),
        "the classifier never reported the pushed model {version}: {info:?}"
    );
    let labels = label_error(&recorded, LABELS, &truth).unwrap();
    eprintln!("[navigation] labels: {labels:?}");
    // Measured 2026-12-12 at full speed: 134 frames, drivable 0.994, mud 0.924.
    assert!(labels.frames >= 20, "only {} labelled frames", labels.frames);
    assert!(labels.drivable_iou > 0.97, "{labels:?}");
    assert!(labels.mud_iou > 0.85, "{labels:?}");

    let tm = truth.map().unwrap();

    let nav = Navigation::read(&recorded, COSTMAP, STEREO_ONLY, PATH).unwrap();
    let m = map_error(&nav, &tm, 6.0, 0.15);
    eprintln!("[navigation] {m:#?}");
    // Measured 2026-12-13: 147 maps; every one of 220 seen cells of obstacles over 15 cm lethal,
    // none free; tall grass stereo-only lethal 0.971, fused not lethal 0.853 (passable after
    // inflation 0.518: specks above 15 cm inflate); mud stereo-only free 0.967, fused lethal 0.819.
    assert!(m.maps > 100, "only {} maps", m.maps);
    assert!(
        m.tall_seen > 100 && m.tall_lethal >= 0.95,
        "{:.3} of {} seen cells of obstacles > 15 cm lethal",
        m.tall_lethal,
        m.tall_seen
    );
    assert_eq!(m.tall_free, 0, "an obstacle over 15 cm marked free");
    // (a) Tall grass: an obstacle to stereo alone, drivable once taught.
    assert!(
        m.tall_grass_seen > 1000 && m.tall_grass_stereo_only_lethal > 0.8,
        "stereo alone: tall grass lethal in {:.3}",
        m.tall_grass_stereo_only_lethal
    );
    assert!(
        m.tall_grass_not_lethal > 0.75,
        "taught: tall grass not an obstacle in only {:.3}",
        m.tall_grass_not_lethal
    );
    // (b) A flat mud puddle: drivable to stereo alone, an obstacle once taught.
    assert!(
        m.mud_seen > 500 && m.mud_stereo_only_free > 0.8,
        "stereo alone: mud free in {:.3}",
        m.mud_stereo_only_free
    );
    assert!(m.mud_lethal > 0.7, "taught: mud lethal in only {:.3}", m.mud_lethal);

    let p = path_error(&nav, &tm, goal, &InflationParams::default(), 0.15);
    eprintln!("[navigation] {p:#?}");
    assert!(p.planned > 50, "only {} of {} paths planned", p.planned, p.paths);
    assert!(p.reaching_goal > 10, "{} paths reach the goal", p.reaching_goal);
    assert!(p.final_distance_to_goal_m < 0.1, "the last path ends {:.2} m from the goal", p.final_distance_to_goal_m);
    assert_eq!(p.points_on_impassable, 0, "a path crosses a lethal or inscribed cell");
    assert_eq!(p.points_on_tall_obstacles, 0, "a path crosses a truth obstacle over 15 cm");

    // The motor: commands at its rate, within its limits, driving most of the time.
    let (mut twists, mut driving) = (Vec::new(), false);
    for msg in BagReader::open(&recorded).unwrap() {
        let msg = msg.unwrap();
        match msg.topic.as_str() {
            "/terrain_motor/cmd_vel" => twists.push(decode::<Twist>(&msg.data).unwrap()),
            "/terrain_motor/status" => driving |= decode::<RosString>(&msg.data).unwrap().data == "OK: driving",
            _ => {}
        }
    }
    let moving = twists.iter().filter(|t| t.linear.x > 0.0).count();
    eprintln!("[navigation] {} twists, {moving} moving", twists.len());
    assert!(twists.len() > 150, "only {} commands in a 20 s drive at 10 Hz", twists.len());
    assert!(driving && moving * 2 > twists.len(), "{moving} of {} commands move", twists.len());
    assert!(
        twists.iter().all(|t| t.linear.x >= 0.0 && t.linear.x <= 0.5 && t.angular.z.abs() <= 1.0),
        "a command beyond the limits"
    );
    std::fs::remove_dir_all(&work).ok();
}
