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
        // Each model's own untaught threshold, calibrated on its strokes; untaught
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
        // Calibrated on the strokes left out one at a time, "untaught" names what lies farther
        // from the strokes than held-out stroked ground does, not the ground at large (#36;
        // eval-kit strokes, 2026-12-25: 4.1–8.8 % of scored pixels).
        let untaught = r.untaught_share(0, b).unwrap();
        assert!(untaught <= 0.12, "budget {}: {:.1} % of scored pixels untaught", BUDGETS[b], untaught * 100.0);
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

/// #36's case: the obstacle strokes left whole kinds of obstacle out (here: painted only in the
/// top 30 % of the frame, so the bushes, trunks and furniture below were never stroked). Those
/// must not come out silently drivable on the drive's next frames: the untaught threshold,
/// calibrated on the strokes left out one at a time, marks a good part of them untaught, where
/// the head alone calls them drivable; and it leaves the drivable ground alone.
#[test]
fn obstacles_the_strokes_left_out_are_not_silently_drivable() {
    use terrain_learn::classify::{classify, Abstain, UNTAUGHT};
    use terrain_learn::model::{default_classes, Model};
    use terrain_learn::{FrameFeatures, Samples};
    use terrain_yardstick::strokes::{make_strokes, Ids};
    const TOP: f64 = 0.3;
    let scenes = scenes::load(&[real_terrain()]).unwrap();
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let recipe = Recipe::default();
    let mut caught = Vec::new();
    for name in ["orfd_dirt_track", "pcl_floor"] {
        let scene = scenes.iter().find(|s| s.name == name).unwrap();
        let (taught, scored) = (&scene.frames[0], scene.frames.last().unwrap());
        let (w, h) = (taught.width, taught.height);
        let below = |k: usize| k / w >= (TOP * h as f64) as usize;
        // Drivable painted anywhere; obstacle only where the top of the frame shows it.
        let painted_truth: Vec<u8> =
            taught.truth.iter().enumerate().map(|(k, &t)| if t == 2 && below(k) { 0 } else { t }).collect();
        let frame = FrameFeatures::describe(&bb, &recipe, &taught.rgb, w, h);
        let target = FrameFeatures::describe(&bb, &recipe, &scored.rgb, scored.width, scored.height);
        let (mut head_drivable, mut silent, mut drivable_untaught) = (0.0, 0.0, 0.0);
        for seed in SEEDS {
            let ids = Ids { drivable: &[1], obstacle: &[2] };
            let mask = make_strokes(&painted_truth, w, ids, 0.01, seed, None, &StrokeParams::default());
            let mut samples = Samples::default();
            samples.add_frame(&frame, &mask, 5000);
            let mut model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
            model.calibrate_untaught(&[(&frame, &mask)], 5000);
            let (all, gated) =
                (classify(&model, &target, Abstain::default()), classify(&model, &target, Abstain::of(&model)));
            let share = |keep: &dyn Fn(usize) -> bool, of: &dyn Fn(usize) -> bool| {
                let n = (0..scored.truth.len()).filter(|&k| of(k)).count();
                (0..scored.truth.len()).filter(|&k| of(k) && keep(k)).count() as f64 / n.max(1) as f64
            };
            let omitted = |k: usize| scored.truth[k] == 2 && k / scored.width >= (TOP * scored.height as f64) as usize;
            head_drivable += share(&|k| all.label[k] == 1, &omitted) / SEEDS.len() as f64;
            silent += share(&|k| gated.label[k] == 1, &omitted) / SEEDS.len() as f64;
            drivable_untaught += share(&|k| gated.label[k] == UNTAUGHT, &|k| scored.truth[k] == 1) / SEEDS.len() as f64;
        }
        eprintln!(
            "{name}: obstacle never stroked called drivable by the head {head_drivable:.3}, with untaught {silent:.3}; \
             drivable ground untaught {drivable_untaught:.3}"
        );
        assert!(
            head_drivable >= 0.15,
            "{name}: the case is not posed: the head calls only {head_drivable:.3} drivable"
        );
        // Of what the head calls drivable there, the share untaught takes back.
        caught.push(1.0 - silent / head_drivable);
        assert!(drivable_untaught <= 0.1, "{name}: {drivable_untaught:.3} of the drivable ground untaught");
    }
    // Measured 2026-12-25: 0.10 of the dirt track's, 0.19 of the floor's (calibrated on the
    // stroked frame alone, as before: none of the dirt track's).
    let mean = caught.iter().sum::<f64>() / caught.len() as f64;
    assert!(caught.iter().all(|&c| c > 0.03) && mean >= 0.12, "untaught caught too little: {caught:.3?}");
}
