//! The offline pipeline (`terrain_nav run --bag`: every node's logic in one process on an
//! in-memory bus, no roscore) gives the same cost maps and paths, stamp by stamp and to the
//! byte, as a real master replaying the bag slowly enough to label every frame through either
//! graph with terrain_stereo as the stereo stage: the separate nodes (`stereo_in_process:=true`)
//! and the one process (`one_process:=true`, the offline run's stages on a bus that passes
//! frames between threads).

use std::collections::BTreeMap;
use terrain_bag::BagReader;
use terrain_nodes::offline::{run_bag, OfflineOptions};
use terrain_nodes::pipeline::PipelineParams;
use terrain_replay::{replay, sample, Graph, ReplayOptions};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::nav_msgs::{OccupancyGrid, Path as RosPath};
use terrain_ros::params::ParamValue;
use terrain_tests::Sample;

const COSTMAP: &str = "/terrain_costmap/costmap";
const PATH: &str = "/terrain_planner/path";
const COST: &str = "/terrain_classifier/cost";
/// As `replay_determinism`: the classifier on the frame shrunk twice at 0.4× keeps up on 2 cores.
const BACKBONE: &str = "efficientnet-lite0/2";
const RATE: f64 = 0.4;
const SECONDS: f64 = 6.0;

#[test]
fn the_offline_pipeline_gives_the_ros_graphs_maps_to_the_byte() {
    let s = Sample::open("offline_vs_ros");
    let model_path =
        s.save(&sample::teach_model_on(&s.bag, &s.truth, sample::TEACH_FRAME, BACKBONE).unwrap(), "model.json");
    let goal = sample::sample_goal();

    // Offline, every map and path by stamp.
    let mut offline_maps: BTreeMap<i64, OccupancyGrid> = BTreeMap::new();
    let mut offline_paths: BTreeMap<i64, RosPath> = BTreeMap::new();
    let params = PipelineParams::with_classifier(&[
        ("backbone", ParamValue::Str(BACKBONE.into())),
        ("model_path", ParamValue::Str(model_path.display().to_string())),
    ])
    .unwrap();
    let opts = OfflineOptions { bag: &s.bag, camera: "/stereo", goal: Some(goal), seconds: Some(SECONDS) };
    run_bag(&opts, params, |bus, _| {
        for m in bus.drain_published::<OccupancyGrid>(COSTMAP) {
            assert!(offline_maps.insert(m.header.stamp.nanos(), m).is_none(), "two offline maps of one stamp");
        }
        for p in bus.drain_published::<RosPath>(PATH) {
            offline_paths.insert(p.header.stamp.nanos(), p);
        }
    })
    .unwrap();

    for graph in [Graph::TerrainStereo, Graph::OneProcess] {
        ros_matches(&s, &model_path, graph, &offline_maps, &offline_paths);
    }
}

/// The same bag's first seconds through `graph` on a real master map as the offline run did.
fn ros_matches(
    s: &Sample,
    model_path: &std::path::Path,
    graph: Graph,
    offline_maps: &BTreeMap<i64, OccupancyGrid>,
    offline_paths: &BTreeMap<i64, RosPath>,
) {
    let goal = sample::sample_goal();
    let work = s.work.join(graph.name());
    let topics = [COSTMAP, PATH, COST];
    let ropts = ReplayOptions {
        rate: RATE,
        seconds: Some(SECONDS),
        push_model: Some(model_path),
        goal: Some(goal),
        backbone: BACKBONE,
        graph,
        ..ReplayOptions::new(&s.bag, &work, &topics)
    };
    let recorded = replay(&ropts, |m| eprintln!("[offline vs {}] {m}", graph.name())).unwrap();
    let (mut ros_maps, mut ros_paths, mut labelled) = (BTreeMap::new(), BTreeMap::new(), 0);
    for m in BagReader::open(&recorded).unwrap() {
        let m = m.unwrap();
        match m.topic.as_str() {
            COSTMAP => {
                let g = decode::<OccupancyGrid>(&m.data).unwrap();
                ros_maps.insert(g.header.stamp.nanos(), g);
            }
            PATH => {
                let p = decode::<RosPath>(&m.data).unwrap();
                ros_paths.insert(p.header.stamp.nanos(), p);
            }
            COST => labelled += 1,
            _ => {}
        }
    }
    eprintln!(
        "[offline vs {}] offline: {} maps, {} paths; ROS: {} maps, {} paths, {labelled} classified frames",
        graph.name(),
        offline_maps.len(),
        offline_paths.len(),
        ros_maps.len(),
        ros_paths.len()
    );
    assert!(offline_maps.len() >= 55, "only {} offline maps from {SECONDS} s of 10 Hz stereo", offline_maps.len());
    assert!(
        labelled >= ros_maps.len(),
        "the ROS classifier labelled {labelled} of {} frames: played too fast for this machine to compare",
        ros_maps.len()
    );
    assert_eq!(
        offline_maps.keys().collect::<Vec<_>>(),
        ros_maps.keys().collect::<Vec<_>>(),
        "offline and ROS ({}) mapped different stereo frames",
        graph.describe()
    );
    let differing: Vec<f64> =
        offline_maps.iter().filter(|(t, m)| ros_maps[*t] != **m).map(|(t, _)| *t as f64 * 1e-9).collect();
    assert!(
        differing.is_empty(),
        "{}: {} of {} maps differ, at {differing:?} s",
        graph.describe(),
        differing.len(),
        offline_maps.len()
    );
    assert!(!offline_paths.is_empty());
    assert_eq!(*offline_paths, ros_paths, "{}: the planner's paths differ", graph.describe());
}
