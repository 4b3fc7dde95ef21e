//! Distillation on a few real frames: the student's error on the teacher's standardised
//! features falls, and what it writes loads as the classifier's `paper` backbone with the
//! frames' mean colour.

mod common;

use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_features::paper_features::PaperFeatures;
use terrain_features::weights;
use terrain_train::backend::{distil_on, TrainDevice};
use terrain_train::distil::{DistilOptions, Frame};

#[test]
fn the_student_learns_the_teachers_features_and_loads_as_paper() {
    let frames: Vec<Frame> = common::FRAMES[..2]
        .iter()
        .map(|n| {
            let img = image::open(common::data(&format!("{n}.png"))).unwrap().to_rgb8();
            Frame { width: img.width() as usize, height: img.height() as usize, rgb: img.into_raw() }
        })
        .collect();
    let teacher = EfficientNetFeatures::load(&default_weights()).unwrap();
    let dir = common::temp("distil");
    let out = dir.join("paper.safetensors");
    let opt = DistilOptions { steps: 60, crops: 2, crop_px: 128, learning_rate: 2e-3, seed: 2 };
    let mut losses = Vec::new();
    let r = distil_on(TrainDevice::Cpu, &teacher, &frames, &out, &opt, &mut |what, _, _, l| {
        if what == "student" {
            losses.push(l)
        }
    })
    .unwrap();
    eprintln!("{r:?}\n{:?}", losses.iter().step_by(5).map(|l| (l * 1000.0).round() / 1000.0).collect::<Vec<_>>());
    assert_eq!(r.frames, 4, "two frames and their mirror images");
    assert!(r.first_loss > 0.8, "an untrained student explains little: {}", r.first_loss);
    // Measured: 1.38 -> 1.12 in 40 steps (the batch-normalised projection starts above 1).
    assert!(r.last_loss < 0.85 * r.first_loss, "mse {} -> {}", r.first_loss, r.last_loss);
    let w = weights::load(&out).unwrap();
    assert_eq!(w.metadata["teacher"], "efficientnet-lite0");
    let mean = &w.tensors["input_mean_rgb"].data;
    let want: Vec<f64> = (0..3)
        .map(|c| {
            frames.iter().flat_map(|f| f.rgb.iter().skip(c).step_by(3)).map(|&v| v as f64).sum::<f64>()
                / (2 * 640 * 480) as f64
        })
        .collect();
    assert!(mean.iter().zip(&want).all(|(m, w)| (*m as f64 - w).abs() < 0.01), "{mean:?} vs {want:?}");
    let bb = PaperFeatures::load(&out).unwrap();
    assert_eq!(bb.features(&frames[0].rgb, 640, 480).rows, 27);
    std::fs::remove_dir_all(&dir).ok();
}
