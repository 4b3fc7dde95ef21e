//! The classifier's yardstick on real frames (data/real_terrain: 15 frames of 8 scenes, truth
//! drawn as polygons): the stroke protocol at budgets 0.25–2 % × seeds 0–2, with strokes by the
//! port of the eval-kit (CI has no eval-kit; docs/classifier.md gives the eval-kit's own run), the default
//! regions recipe against the paper's per-pixel recipe and the colour-texture baseline, all on
//! the same strokes in the same run.

use std::path::PathBuf;
use terrain_features::backbone::{default_weights, EfficientNetFeatures};
use terrain_learn::Recipe;
use terrain_yardstick::protocol::{run, Method, Options, StrokeSource, BUDGETS, SEEDS};
use terrain_yardstick::scenes;
use terrain_yardstick::strokes::StrokeParams;

fn real_terrain() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/real_terrain")
}

#[test]
fn the_truth_polygons_cover_their_frames() {
    let scenes = scenes::load(&[real_terrain()]).unwrap();
    let frames: usize = scenes.iter().map(|s| s.frames.len()).sum();
    assert!(scenes.len() >= 4 && frames >= 12, "{} scenes, {frames} frames", scenes.len());
    for s in &scenes {
        for f in &s.frames {
            let n = f.truth.len() as f64;
            let share = |c: u8| f.truth.iter().filter(|&&t| t == c).count() as f64 / n;
            let (drivable, obstacle, unscored) = (share(1), share(2), share(0));
            assert!(
                drivable > 0.1 && obstacle > 0.1,
                "{}/{}: drivable {drivable:.2}, obstacle {obstacle:.2}",
                s.name,
                f.name
            );
            assert!(unscored < 0.2, "{}/{}: {unscored:.2} not scored", s.name, f.name);
            assert!(f.truth.iter().all(|&t| t <= 2), "{}/{}: classes beyond 0-2", s.name, f.name);
        }
    }
}

#[test]
fn a_few_strokes_label_real_frames_better_than_the_paper_and_colour() {
    let scenes = scenes::load(&[real_terrain()]).unwrap();
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let methods = [Method::Classifier(Recipe::default()), Method::Classifier(Recipe::Pixels), Method::ColourTexture];
    let work = std::env::temp_dir().join(format!("terrain_yardstick_{}", std::process::id()));
    let opts = Options {
        budgets: BUDGETS.to_vec(),
        seeds: SEEDS.to_vec(),
        strokes: StrokeSource::Port(StrokeParams::default()),
        drivable: vec![1],
        obstacle: vec![2],
        max_per_class: 5000,
        teaching: terrain_yardstick::protocol::Teaching::OneRound,
        self_check: false,
        // Each model's own untaught threshold, calibrated on its stroked frame; untaught
        // pixels are scored as obstacle.
        untaught_novelty: None,
        work_dir: work,
    };
    let r = run(&bb, &scenes, &methods, &opts, |_, _| {}, |_| {}).unwrap();
    eprintln!("{}", terrain_yardstick::yardstick_report::table(&r));
    let summary = |m: usize| -> Vec<(f64, f64)> { (0..BUDGETS.len()).map(|b| r.summary(m, b).unwrap()).collect() };
    let (regions, pixels, colour) = (summary(0), summary(1), summary(2));
    // Measured 2026-12-15 (port strokes, seeds 0-2), mean ± spread: regions 0.813 ± 0.070,
    // 0.801 ± 0.160, 0.893 ± 0.034, 0.893 ± 0.028; the paper's recipe 0.581, 0.632, 0.739,
    // 0.764; colour-texture 0.608, 0.637, 0.687, 0.693.
    for b in 0..BUDGETS.len() {
        let ((m, spread), (p, _), (c, _)) = (regions[b], pixels[b], colour[b]);
        assert!(m >= c + 0.1 && m >= p + 0.1, "budget {}: regions {m:.3}, paper {p:.3}, colour {c:.3}", BUDGETS[b]);
        assert!(m >= if BUDGETS[b] >= 0.01 { 0.87 } else { 0.78 }, "budget {}: regions {m:.3}", BUDGETS[b]);
        if BUDGETS[b] >= 0.01 {
            assert!(spread <= 0.1, "budget {}: spread between seeds {spread:.3}", BUDGETS[b]);
        }
        // Calibrated on the stroked frame, "untaught" names what the strokes never showed, not
        // the ground at large (#36; eval-kit strokes: 0.3–1.8 % of scored pixels).
        let untaught = r.untaught_share(0, b).unwrap();
        assert!(untaught <= 0.05, "budget {}: {:.1} % of scored pixels untaught", BUDGETS[b], untaught * 100.0);
        if b > 0 {
            assert!(
                m >= regions[b - 1].0 - 0.02,
                "more strokes, worse labels: {:.3} at {} after {:.3}",
                m,
                BUDGETS[b],
                regions[b - 1].0
            );
        }
    }
}
