//! Two replays of the same bag give bit-identical cost maps, stamp by stamp. Stereo only: the
//! classifier sheds frames it cannot keep up with on a loaded machine, so which frames carry its
//! votes depends on timing; the map logic itself has no other source of nondeterminism. At half
//! speed, so that a busy 2-core CI machine drops no frame either (a dropped frame is missing
//! evidence, and every later map differs).

use std::collections::BTreeMap;
use terrain_bag::BagReader;
use terrain_replay::{replay, sample, ReplayOptions};
use terrain_ros::convert::decode;
use terrain_ros::msgs::nav_msgs::OccupancyGrid;

fn maps(run: usize) -> BTreeMap<(u32, u32), Vec<i8>> {
    let (bag, _) = sample::ensure_sample(|_, _| {}).unwrap();
    let work = std::env::temp_dir().join(format!("terrain_nav_determinism_{}_{run}", std::process::id()));
    let topics = ["/terrain_costmap/costmap"];
    let opts = ReplayOptions { rate: 0.5, ..ReplayOptions::new(&bag, &work, &topics) };
    let recorded = replay(&opts, |s| eprintln!("[determinism {run}] {s}")).unwrap();
    let out = BagReader::open(&recorded)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == topics[0])
        .map(|m| {
            let g: OccupancyGrid = decode(&m.data).unwrap();
            ((g.header.stamp.sec, g.header.stamp.nsec), g.data)
        })
        .collect();
    std::fs::remove_dir_all(&work).ok();
    out
}

#[test]
fn two_replays_give_identical_cost_maps() {
    let (a, b) = (maps(1), maps(2));
    eprintln!("[determinism] {} and {} maps", a.len(), b.len());
    assert!(a.len() >= 195, "only {} maps from 201 frames", a.len());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "the replays mapped different frames");
    let differing: Vec<_> = a.iter().filter(|(k, v)| b[*k] != **v).map(|(k, _)| k).collect();
    assert!(differing.is_empty(), "{} of {} maps differ, first at {:?}", differing.len(), a.len(), differing.first());
    assert!(a.values().last().unwrap().iter().any(|&c| c == 100), "the maps hold obstacles");
}
