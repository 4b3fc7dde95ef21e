//! Two replays of the same bag through the whole graph (taught model, goal) give the same cost
//! maps, stereo-only maps and paths, bit for bit, stamp by stamp: the separate nodes (with
//! Debian's stereo_image_proc) and the one process (terrain_perception), each twice. The classifier runs on the
//! frame shrunk twice (`efficientnet-lite0/2`, ~50 ms a frame here) and the bag plays at 0.4×
//! speed, so it labels every frame on 2 cores. Its frames then reach the cost map sometimes
//! before, sometimes after the stereo frame of the same stamp (both take ~60 ms from the
//! camera); the cost map fuses each stereo frame with the classifier's frame of its stamp
//! whatever the order, so the maps do not depend on it.

use std::collections::BTreeMap;
use std::path::Path;
use terrain_bag::BagReader;
use terrain_replay::{replay, sample, Graph, ReplayOptions};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::nav_msgs::{OccupancyGrid, Path as RosPath};
use terrain_tests::Sample;

const COSTMAP: &str = "/terrain_costmap/costmap";
const STEREO_ONLY: &str = "/terrain_costmap/stereo_only";
const PATH: &str = "/terrain_planner/path";
const COST: &str = "/terrain_classifier/cost";
const BACKBONE: &str = "efficientnet-lite0/2";
/// 4 Hz input: the classifier keeps up with 10 Hz on this backbone when the machine is idle;
/// at half speed one run of five here dropped a frame (100 of 101) on a loaded 2-core VM, which
/// makes the comparison impossible, so 0.4 leaves a wider margin.
const RATE: f64 = 0.4;
/// The bag's first 6 s (61 stereo frames) as the robot drives into the scene, the stretch
/// `offline_matches_ros` plays: four replays of 10 s cost CI ~40 s more for no other verdict.
const SECONDS: f64 = 6.0;

/// What one replay published, keyed by topic and stamp [ns]: the message bytes.
type Published = BTreeMap<&'static str, BTreeMap<i64, Vec<u8>>>;

fn stamp_ns(topic: &str, data: &[u8]) -> i64 {
    match topic {
        COSTMAP | STEREO_ONLY => decode::<OccupancyGrid>(data).unwrap().header.stamp.nanos(),
        PATH => decode::<RosPath>(data).unwrap().header.stamp.nanos(),
        _ => decode::<terrain_ros::msgs::sensor_msgs::Image>(data).unwrap().header.stamp.nanos(),
    }
}

fn published(recorded: &Path) -> Published {
    let mut out: Published = BTreeMap::new();
    for msg in BagReader::open(recorded).unwrap() {
        let msg = msg.unwrap();
        let Some(&topic) = [COSTMAP, STEREO_ONLY, PATH, COST].iter().find(|t| **t == msg.topic) else { continue };
        let t = stamp_ns(topic, &msg.data);
        let previous = out.entry(topic).or_default().insert(t, msg.data);
        assert!(previous.is_none(), "two {topic} messages stamped {t} ns in one replay");
    }
    out
}

/// One graph on the machine at a time: two at once would share its 2 cores and drop frames.
static ONE_GRAPH: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn two_replays_of_the_separate_nodes_give_bit_identical_cost_maps() {
    two_replays_give_bit_identical_cost_maps(Graph::StereoImageProc, "determinism");
}

#[test]
fn two_replays_of_the_one_process_give_bit_identical_cost_maps() {
    two_replays_give_bit_identical_cost_maps(Graph::OneProcess, "determinism_one_process");
}

fn two_replays_give_bit_identical_cost_maps(graph: Graph, name: &str) {
    let _one = ONE_GRAPH.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let s = Sample::open(name);
    let model_path =
        s.save(&sample::teach_model_on(&s.bag, &s.truth, sample::TEACH_FRAME, BACKBONE).unwrap(), "model.json");
    let Sample { bag, work, .. } = s;
    let topics = [COSTMAP, STEREO_ONLY, PATH, COST];
    let runs: Vec<Published> = (0..2)
        .map(|k| {
            let dir = work.join(format!("run{k}"));
            let opts = ReplayOptions {
                rate: RATE,
                seconds: Some(SECONDS),
                push_model: Some(&model_path),
                goal: Some(sample::sample_goal()),
                backbone: BACKBONE,
                graph,
                ..ReplayOptions::new(&bag, &dir, &topics)
            };
            published(&replay(&opts, |s| eprintln!("[{name} {k}] {s}")).unwrap())
        })
        .collect();
    let count = |r: &Published, t: &str| r.get(t).map_or(0, |m| m.len());
    for (k, r) in runs.iter().enumerate() {
        eprintln!(
            "[{name}] run {k}: {} maps, {} stereo-only, {} paths, {} classifier frames",
            count(r, COSTMAP),
            count(r, STEREO_ONLY),
            count(r, PATH),
            count(r, COST)
        );
    }
    let maps = count(&runs[0], COSTMAP);
    assert!(maps >= 55, "only {maps} maps from {SECONDS} s of 10 Hz stereo");
    assert!(count(&runs[0], PATH) >= 50, "only {} paths", count(&runs[0], PATH));
    for r in &runs {
        assert!(
            count(r, COST) >= maps,
            "the classifier labelled {} of {maps} frames: played too fast for this machine to compare",
            count(r, COST)
        );
    }
    for topic in topics {
        let (a, b) = (&runs[0][topic], &runs[1][topic]);
        assert_eq!(
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>(),
            "{topic}: the replays published different stamps"
        );
        let differing: Vec<_> = a.iter().filter(|(t, m)| b[*t] != **m).map(|(t, _)| *t as f64 * 1e-9).collect();
        assert!(
            differing.is_empty(),
            "{topic}: {} of {} messages differ, first at t = {:.3} s",
            differing.len(),
            a.len(),
            differing[0]
        );
    }
    std::fs::remove_dir_all(&work).ok();
}
