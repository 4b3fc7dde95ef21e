//! The simulator's promise: the same seed gives the same bytes; its bag reads back complete.

use std::collections::HashMap;
use std::path::PathBuf;
use terrain_bag::BagReader;
use terrain_sim::{simulate, topics, SimConfig};

fn small(seed: u64) -> SimConfig {
    SimConfig { seed, duration_s: 0.2, width: 160, height: 120, focal_px: 131.25, ..SimConfig::default() }
}

/// A temporary output folder, removed when the test ends (pass or fail).
struct TempDir(PathBuf);
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn run(cfg: &SimConfig, tag: &str) -> (PathBuf, PathBuf, TempDir) {
    let dir = std::env::temp_dir().join(format!("terrain_sim_{tag}_{}", std::process::id()));
    let out = simulate(cfg, &dir, "drive", |_, _| {}).unwrap();
    (out.bag, out.truth_dir, TempDir(dir))
}

#[test]
fn same_seed_same_bytes_other_seed_other_scene() {
    let (a, ta, _da) = run(&small(3), "a");
    let (b, tb, _db) = run(&small(3), "b");
    let (c, _, _dc) = run(&small(4), "c");
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    for f in ["frames.csv", "scene.json", "map_class.png", "map_height_mm.png", "frames/000002_depth_mm.png"] {
        assert_eq!(std::fs::read(ta.join(f)).unwrap(), std::fs::read(tb.join(f)).unwrap(), "{f}");
    }
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
    assert!(!a.with_extension("bag.partial").exists(), "partial bag left behind");
}

#[test]
fn bag_reads_back_every_message_in_time_order() {
    let (bag, _, _dir) = run(&small(5), "read");
    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut last = HashMap::new();
    for m in BagReader::open(&bag).unwrap() {
        let m = m.unwrap();
        if let Some(prev) = last.insert(m.topic.clone(), m.time) {
            assert!(m.time > prev, "{} goes back in time", m.topic);
        }
        *counts.entry(m.topic).or_default() += 1;
    }
    for t in [topics::LEFT_IMAGE, topics::LEFT_INFO, topics::RIGHT_IMAGE, topics::RIGHT_INFO, topics::TF, topics::ODOM]
    {
        assert_eq!(counts.get(t), Some(&3), "{t}: {counts:?}");
    }
}

#[test]
fn truth_has_obstacles_above_and_below_the_thresholds() {
    let scene = terrain_sim::scene::Scene::generate(7, 10.0);
    use terrain_sim::scene::Class;
    let heights = |c: Class| scene.obstacles.iter().filter(|o| o.class == c).map(|o| o.height_m).collect::<Vec<_>>();
    assert!(scene.obstacles.iter().any(|o| o.height_m < 0.04), "no obstacle under 4 cm");
    assert!(scene.obstacles.iter().filter(|o| o.class != Class::TallGrass && o.height_m > 0.15).count() >= 8);
    for c in [Class::Box, Class::Rock, Class::Post, Class::Bush, Class::TallGrass] {
        assert!(!heights(c).is_empty(), "no {c:?}");
    }
    assert!(scene.patches.iter().any(|p| p.class == Class::Mud));
}
