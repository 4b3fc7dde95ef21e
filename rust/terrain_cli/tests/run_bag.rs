//! `terrain_nav run --bag` as a user runs it: the sample bag through the whole graph in one
//! process, without a roscore. Every stereo frame is labelled and mapped, a path comes out, and
//! two runs give the same cost map to the byte.

use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_terrain_nav")).args(args).output().unwrap();
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn the_sample_bag_runs_offline_every_frame_labelled_and_mapped_the_same_twice() {
    let (bag, truth_dir) = terrain_replay::sample::ensure_sample(|_, _| {}).unwrap();
    let truth = terrain_sim::truth::TruthSet::open(&truth_dir).unwrap();
    let dir = std::env::temp_dir().join(format!("terrain_run_bag_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("model.json");
    terrain_replay::sample::teach_model(&bag, &truth, 20).unwrap().save(&model).unwrap();
    let (x, y) = terrain_replay::sample::sample_goal();
    let goal = format!("{x},{y}");
    let outs: Vec<_> = (0..2)
        .map(|k| {
            let out = dir.join(format!("run{k}"));
            let (ok, text) = run(&[
                "run",
                "--bag",
                s(&bag),
                "--out",
                s(&out),
                "--model",
                s(&model),
                "--goal",
                &goal,
                "--seconds",
                "4",
            ]);
            assert!(ok, "{text}");
            eprintln!("{text}");
            out
        })
        .collect();
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (summary(&outs[0]), summary(&outs[1]));
    let n = |t: &str| a["published"][t].as_u64().unwrap_or(0);
    let clouds = n("/stereo/points2");
    assert!(clouds >= 38, "{clouds} clouds from 4 s of 10 Hz stereo: {a}");
    assert_eq!(n("/stereo_ground/labelled_cloud"), clouds, "every cloud labelled by height: {a}");
    assert_eq!(n("/terrain_classifier/labels"), clouds, "every frame classified: {a}");
    assert!(n("/terrain_costmap/costmap") + 2 >= clouds, "a map per cloud once tf is in: {a}");
    assert!(n("/terrain_planner/path") > 0 && n("/cmd_vel") > 0, "{a}");
    assert_eq!(a["published"], b["published"], "the same outputs on the second run");
    let (ma, mb) =
        (std::fs::read(outs[0].join("costmap.png")).unwrap(), std::fs::read(outs[1].join("costmap.png")).unwrap());
    assert!(ma == mb, "the two runs' last cost maps differ");
    // The map holds free ground and obstacles, and the overlay and path are written.
    let map = image::load_from_memory(&ma).unwrap().to_rgb8();
    let (free, lethal) =
        map.pixels().fold((0, 0), |(f, l), p| (f + (p.0 == [255; 3]) as usize, l + (p.0 == [0; 3]) as usize));
    assert!(free > 1000 && lethal > 20, "free {free}, lethal {lethal} pixels");
    assert!(outs[0].join("overlay.png").is_file() && outs[0].join("path.csv").is_file());
    std::fs::remove_dir_all(&dir).ok();
}
