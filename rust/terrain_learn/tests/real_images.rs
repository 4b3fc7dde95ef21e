//! Real images (PCL's RGB-D floor frames, BSD-3; masks in `data/rgbd_floor/`, made by the
//! `floor_masks` example): strokes on one frame — carpet drivable; hard floor, laptop, box and
//! cartons obstacle — label the two other frames.

use std::path::PathBuf;
use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_learn::eval::{evaluate, learning_curve, EvalFrame};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};

const FRAMES: [&str; 3] =
    ["frame_20121214T142255.814212", "frame_20121214T142256.068683", "frame_20121214T142256.332395"];

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor").join(rel)
}

fn gray(rel: &str) -> Vec<u8> {
    image::open(data(rel)).unwrap().to_luma8().into_raw()
}

fn frame(bb: &dyn Backbone, recipe: &Recipe, name: &str) -> EvalFrame {
    let img = image::open(data(&format!("{name}.png"))).unwrap().to_rgb8();
    let (width, height) = (img.width() as usize, img.height() as usize);
    EvalFrame {
        frame: FrameFeatures::describe(bb, recipe, img.as_raw(), width, height),
        truth: gray(&format!("{name}_truth.png")),
    }
}

#[test]
fn strokes_on_one_floor_frame_label_the_others() {
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let strokes = gray(&format!("{}_strokes.png", FRAMES[0]));
    let stroked = strokes.iter().filter(|&&s| s != 0).count();
    let taught = |recipe: &Recipe| {
        let mut samples = Samples::default();
        samples.add_frame(&frame(&bb, recipe, FRAMES[0]).frame, &strokes, usize::MAX);
        let model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
        let others = [frame(&bb, recipe, FRAMES[1]), frame(&bb, recipe, FRAMES[2])];
        (evaluate(&model, &others), samples, others)
    };
    let (regions, _, _) = taught(&Recipe::default());
    let (s, samples, others) = taught(&Recipe::Pixels);
    eprintln!(
        "{stroked} stroked pixels ({:.2} % of the frame): regions recipe {regions:?}, the paper's {s:?}",
        100.0 * stroked as f64 / strokes.len() as f64
    );
    // Measured 2026-12-15: regions accuracy 0.971, IoU carpet 0.951, obstacle 0.935; the paper's
    // per-pixel recipe 0.957, 0.928, 0.905.
    assert!(regions.accuracy > 0.96, "{regions:?}");
    assert!(regions.iou.iter().all(|&(_, v)| v > 0.92), "{regions:?}");
    assert!(s.accuracy > 0.94, "{s:?}");
    assert!(s.iou.iter().all(|&(_, v)| v > 0.88), "{s:?}");

    // More labels never make it worse by more than noise (the paper's Fig. 5, measured on its
    // recipe by thinning the stroked pixels; the regions recipe's curve over budgets is the
    // real-frame yardstick's, tests/real_yardstick.rs).
    let curve = learning_curve(&bb, &samples, &default_classes(), &others, |_, _| {});
    eprintln!(
        "curve: {:?}",
        curve.iter().map(|p| (p.labelled_pixels, (p.scores.mean_iou() * 1000.0).round() / 1000.0)).collect::<Vec<_>>()
    );
    assert!(curve.len() >= 6 && curve[0].labelled_pixels < 200);
    let best_so_far = curve.iter().scan(0.0f64, |best, p| {
        let drop = *best - p.scores.mean_iou();
        *best = best.max(p.scores.mean_iou());
        Some(drop)
    });
    for (p, drop) in curve.iter().zip(best_so_far) {
        assert!(
            drop < 0.02,
            "at {} labelled pixels the mean IoU fell {drop:.3} below the best with fewer",
            p.labelled_pixels
        );
    }
}
