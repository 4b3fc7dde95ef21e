//! The shipped distilled `paper` weights (models/paper-distilled.safetensors) against their
//! teacher, EfficientNet-Lite0, on the classifier's own accuracy tests: PCL's real RGB-D floor
//! frames (strokes on frame 1, frames 2 and 3 labelled, as rust/terrain_learn/tests/
//! real_images.rs) and the simulator's drive (strokes on one frame, the ground surfaces of the
//! 3–20 s frames, as sim_accuracy.rs). The student sees at 16 px per cell what the teacher sees
//! at 4, and was distilled for 13 minutes on 2 cores, so it trails; the test holds it to what
//! was measured.

mod common;

use terrain_features::backbone::{default_weights, default_weights_for, Backbone, EfficientNetFeatures};
use terrain_features::paper_features::PaperFeatures;
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::eval::{evaluate, EvalFrame};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};
use terrain_sim::render::render;
use terrain_sim::scene::{Class, Scene};
use terrain_sim::teacher_strokes::{strokes, teach_label};
use terrain_sim::{ground_from_base, SimConfig};

fn floor(bb: &dyn Backbone) -> (f64, f64) {
    let frame = |name: &str| {
        let img = image::open(common::data(&format!("{name}.png"))).unwrap().to_rgb8();
        let (width, height) = (img.width() as usize, img.height() as usize);
        let truth = image::open(common::data(&format!("{name}_truth.png"))).unwrap().to_luma8().into_raw();
        EvalFrame { frame: FrameFeatures::describe(bb, &Recipe::default(), img.as_raw(), width, height), truth }
    };
    let teach = frame(common::FRAMES[0]);
    let strokes =
        image::open(common::data(&format!("{}_strokes.png", common::FRAMES[0]))).unwrap().to_luma8().into_raw();
    let mut samples = Samples::default();
    samples.add_frame(&teach.frame, &strokes, usize::MAX);
    let model = Model::fit(bb, &samples, default_classes(), None).unwrap();
    let s = evaluate(&model, &[frame(common::FRAMES[1]), frame(common::FRAMES[2])]);
    (s.accuracy, s.mean_iou())
}

/// Drivable and mud IoU over the ground-surface pixels of the 3–20 s frames.
fn drive(bb: &dyn Backbone) -> (f64, f64) {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let view = |t: f64| {
        render(
            &scene,
            &cfg.stereo().left,
            &(ground_from_base(&scene, &cfg, t) * cfg.base_from_camera() * cfg.camera_from_optical(false)),
            cfg.seed,
        )
    };
    let teach = view(2.0);
    let mask = strokes(&teach.class, w, 0.02, 12345);
    let mut samples = Samples::default();
    samples.add_frame(&FrameFeatures::describe(bb, &Recipe::default(), &teach.rgb, w, h), &mask, 5000);
    let model = Model::fit(bb, &samples, default_classes(), None).unwrap();
    let surfaces = [Class::Gravel, Class::ShortGrass, Class::TallGrass, Class::Mud];
    let (mut inter, mut union) = ([0usize; 2], [0usize; 2]);
    for t in (3..=20).step_by(3).map(|s| s as f64) {
        let v = view(t);
        let labels = classify(&model, &FrameFeatures::describe(bb, &model.recipe, &v.rgb, w, h), Abstain::default());
        for (p, &c) in v.class.iter().enumerate().filter(|(_, c)| surfaces.iter().any(|s| *s as u8 == **c)) {
            let truth = teach_label(c).unwrap();
            for (k, cls) in [1u8, 2].into_iter().enumerate() {
                inter[k] += (truth == cls && labels.label[p] == cls) as usize;
                union[k] += (truth == cls || labels.label[p] == cls) as usize;
            }
        }
    }
    (inter[0] as f64 / union[0] as f64, inter[1] as f64 / union[1] as f64)
}

#[test]
fn distilled_paper_weights_label_terrain_near_their_teacher() {
    let teacher = EfficientNetFeatures::load(&default_weights()).unwrap();
    let student = PaperFeatures::load(&default_weights_for("paper")).unwrap();
    let (ta, tiou) = floor(&teacher);
    let (sa, siou) = floor(&student);
    eprintln!("RGB-D floor, frames 2-3: teacher accuracy {ta:.3} mean IoU {tiou:.3}; distilled paper net accuracy {sa:.3} mean IoU {siou:.3}");
    let (td, tm) = drive(&teacher);
    let (sd, sm) = drive(&student);
    eprintln!("simulated drive, 3-20 s: teacher drivable IoU {td:.3} mud IoU {tm:.3}; distilled paper net drivable IoU {sd:.3} mud IoU {sm:.3}");
    // Measured 2026-12-13: floor accuracy 0.869, mean IoU 0.761 (teacher 0.963, 0.926); drive
    // drivable IoU 0.823, mud 0.239 (teacher 0.994, 0.929): the distilled net is usable on the
    // real floor and weak on the simulator's mud.
    assert!(sa > 0.84 && siou > 0.72, "floor: accuracy {sa:.3}, mean IoU {siou:.3}");
    assert!(sd > 0.78 && sm > 0.18, "drive: drivable IoU {sd:.3}, mud IoU {sm:.3}");
}
