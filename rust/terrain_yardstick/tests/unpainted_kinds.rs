//! #36's case on real frames (data/real_terrain): the obstacle strokes fall only on the top of
//! the frame, so the obstacles below are never painted, and the head calls much of them
//! drivable. Novelty cannot flag them: they are in the stroked frame its threshold is
//! calibrated on. The suggestions must point at them anyway, as kinds of ground no stroke
//! touched (`terrain_learn::kinds`), where a kind was left out, without pointing at the
//! drivable ground at large.
//! (`scripts/omitted_obstacles.py --second-round` measures the same with the eval-kit's own
//! strokes and the operator's second round; docs/classifier.md.)

use std::path::PathBuf;
use terrain_features::backbone::{default_weights, EfficientNetFeatures};
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::kinds::unpainted;
use terrain_learn::model::{default_classes, Model};
use terrain_learn::suggest::{suggest, Looked, SuggestParams, Suggestion};
use terrain_learn::{FrameFeatures, Recipe, Samples};
use terrain_yardstick::scenes;
use terrain_yardstick::strokes::{make_strokes, Ids, StrokeParams};

/// Obstacle strokes only above this share of the frame's height.
const TOP: f64 = 0.3;

fn real_terrain() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/real_terrain")
}

/// The share of `wanted` pixels inside the suggested boxes.
fn covered(regions: &[Suggestion], wanted: &[bool], width: usize) -> f64 {
    let inside = |k: usize| {
        let (x, y) = (k % width, k / width);
        regions.iter().any(|s| x >= s.bbox.0 && x < s.bbox.2 && y >= s.bbox.1 && y < s.bbox.3)
    };
    let n = wanted.iter().filter(|&&w| w).count();
    wanted.iter().enumerate().filter(|&(k, &w)| w && inside(k)).count() as f64 / n.max(1) as f64
}

#[test]
fn the_suggestions_point_at_obstacles_the_strokes_left_out() {
    let scenes = scenes::load(&[real_terrain()]).unwrap();
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let ids = Ids { drivable: &[1], obstacle: &[2] };
    for name in ["wvn_campus", "wvn_trail", "wvn_street", "pcl_floor", "orfd_dirt_track"] {
        let scene = scenes.iter().find(|s| s.name == name).unwrap_or_else(|| panic!("scene {name}"));
        let f = &scene.frames[0];
        let (w, h) = (f.width, f.height);
        let cut = (TOP * h as f64) as usize * w;
        let frame = FrameFeatures::describe(&bb, &Recipe::default(), &f.rgb, w, h);
        let (mut without, mut with, mut drivable_asked) = (0.0, 0.0, 0.0f64);
        for seed in 0..3u64 {
            // Drivable strokes as usual (1 %); obstacle strokes (0.5 %) only above the cut.
            let drivable_truth: Vec<u8> = f.truth.iter().map(|&t| if t == 1 { 1 } else { 0 }).collect();
            let top_obstacle: Vec<u8> =
                f.truth.iter().enumerate().map(|(k, &t)| if t == 2 && k < cut { 2 } else { 0 }).collect();
            let only = |split| StrokeParams { split, ..StrokeParams::default() };
            let d = make_strokes(&drivable_truth, w, ids, 0.01, seed, None, &only(1.0));
            let o = make_strokes(&top_obstacle, w, ids, 0.005, seed, None, &only(0.0));
            let strokes: Vec<u8> = d.iter().zip(&o).map(|(&a, &b)| a.max(b)).collect();
            let mut samples = Samples::default();
            samples.add_frame(&frame, &strokes, 5000);
            let mut model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
            model.calibrate_untaught(&[&frame]);
            let labels = classify(&model, &frame, Abstain::of(&model));
            let omitted: Vec<bool> = (0..w * h).map(|k| f.truth[k] == 2 && k >= cut && strokes[k] == 0).collect();
            let params = SuggestParams::default();
            let plain = suggest(&[(&labels).into()], &params);
            let kinds = unpainted(&model, &frame, &labels, &strokes).expect("the regions recipe has kinds");
            let asked = suggest(&[Looked { labels: &labels, unpainted: Some(&kinds) }], &params);
            let (a, b) = (covered(&plain, &omitted, w), covered(&asked, &omitted, w));
            // Unpainted and called drivable, on what the truth says is drivable and unstroked.
            let free: Vec<bool> = (0..w * h).map(|k| f.truth[k] == 1 && strokes[k] == 0).collect();
            let false_alarm =
                (0..w * h).filter(|&k| free[k] && kinds[k]).count() as f64 / free.iter().filter(|&&x| x).count() as f64;
            eprintln!(
                "{name} seed {seed}: omitted obstacle boxed {a:.2} -> {b:.2}; drivable asked about {false_alarm:.3}"
            );
            (without, with, drivable_asked) = (without + a / 3.0, with + b / 3.0, drivable_asked.max(false_alarm));
        }
        // Measured 2026-12-25 (port strokes, seeds 0-2, mean): the campus 0.13 -> 0.94, the
        // street 0.19 -> 0.54, the trail 0.29 -> 0.24, the floor 0.92 -> 0.92, the dirt track
        // 0.27 -> 0.31 (its lower bushes are the kind of its stroked trees: the head's error,
        // not a kind left out); at most 0.14 of a scene's unstroked drivable ground asked about.
        if ["wvn_campus", "wvn_street"].contains(&name) {
            assert!(with >= 0.5 && with >= without + 0.25, "{name}: omitted obstacle boxed {without:.2} -> {with:.2}");
        }
        assert!(with >= without - 0.1, "{name}: omitted obstacle boxed {without:.2} -> {with:.2}");
        assert!(drivable_asked <= 0.2, "{name}: up to {drivable_asked:.3} of the drivable ground asked about");
    }
}
