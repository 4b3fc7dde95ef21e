//! The paper's claim on the simulator's exact truth: strokes on one frame (≤ 2 % of its pixels)
//! label the ground surfaces of other frames of the same drive — gravel, short and tall grass
//! drivable, mud an obstacle. Raised objects (rocks, boxes, posts, bushes) are stereo's to find
//! (§2); their recall by appearance alone is printed, not asserted.
//!
//! Under the default (regions) recipe. Asserted: over the whole drive (frames 3-20 s) IoU
//! ≥ 0.98 for drivable and ≥ 0.9 for mud, and bounds per frame; a frame where only a small far
//! puddle is in view scores lower (printed). Measured 2026-12-15: 0.998 / 0.972 over the drive
//! (the paper's per-pixel recipe: 0.994 / 0.929), the worst frame's mud 0.825.

use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};
use terrain_sim::render::{render, View};
use terrain_sim::scene::{Class, Scene};
use terrain_sim::{ground_from_base, SimConfig};

use terrain_sim::teacher_strokes::{strokes, teach_label as teach_class};

const DRIVABLE: u8 = 1;
const OBSTACLE: u8 = 2;

fn view(cfg: &SimConfig, scene: &Scene, t: f64) -> View {
    let g = ground_from_base(scene, cfg, t) * cfg.base_from_camera() * cfg.camera_from_optical(false);
    render(scene, &cfg.stereo().left, &g, cfg.seed)
}

/// The ground surfaces the classifier is for (the paper's §2: stereo handles what stands higher
/// than the clearance): gravel path, short grass, tall grass (drivable) and mud (obstacle).
const SURFACES: [Class; 4] = [Class::Gravel, Class::ShortGrass, Class::TallGrass, Class::Mud];

/// Intersections and unions of drivable and of obstacle over the ground-surface pixels.
fn counts(v: &View, label: &[u8], max_depth_m: f32) -> ([usize; 2], [usize; 2]) {
    let mut inter = [0usize; 2];
    let mut union = [0usize; 2];
    for (p, &c) in v.class.iter().enumerate() {
        if !SURFACES.iter().any(|s| *s as u8 == c) || v.depth_m[p] > max_depth_m {
            continue;
        }
        let t = teach_class(c).unwrap();
        for (k, cls) in [DRIVABLE, OBSTACLE].into_iter().enumerate() {
            let (a, b) = (t == cls, label[p] == cls);
            inter[k] += (a && b) as usize;
            union[k] += (a || b) as usize;
        }
    }
    (inter, union)
}

fn ratio(i: [usize; 2], u: [usize; 2]) -> (f64, f64) {
    (i[0] as f64 / u[0].max(1) as f64, i[1] as f64 / u[1].max(1) as f64)
}

#[test]
fn strokes_on_one_frame_label_other_frames() {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let backbone = EfficientNetFeatures::load(&default_weights()).unwrap();
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let teach = view(&cfg, &scene, 2.0);
    let mask = strokes(&teach.class, w, 0.02, 12345);
    let labelled = mask.iter().filter(|&&m| m != 0).count();
    assert!(labelled as f64 <= 0.02 * (w * h) as f64, "{labelled} stroked pixels");
    let grid = backbone.features(&teach.rgb, w, h);
    let mut samples = Samples::default();
    samples.add_frame(&FrameFeatures::new(&Recipe::default(), grid, &teach.rgb, w, h), &mask, 5000);
    let t0 = std::time::Instant::now();
    let model = Model::fit(&backbone, &samples, default_classes(), None).unwrap();
    let train_time = t0.elapsed();
    let mut results = Vec::new();
    let (mut all_i, mut all_u) = ([0usize; 2], [0usize; 2]);
    for t in (3..=20).map(|s| s as f64) {
        let v = view(&cfg, &scene, t);
        let labels =
            classify(&model, &FrameFeatures::describe(&backbone, &model.recipe, &v.rgb, w, h), Abstain::default());
        let (i, u) = counts(&v, &labels.label, f32::INFINITY);
        (0..2).for_each(|k| {
            all_i[k] += i[k];
            all_u[k] += u[k];
        });
        results.push((t, ratio(i, u)));
        let mut per = Vec::new();
        for c in 1..9u8 {
            let px: Vec<usize> = (0..v.class.len()).filter(|&p| v.class[p] == c).collect();
            if !px.is_empty() {
                let ok = px.iter().filter(|&&p| Some(labels.label[p]) == teach_class(c)).count();
                per.push((
                    Class::ALL[c as usize].name(),
                    px.len(),
                    (ok as f64 / px.len() as f64 * 1000.0).round() / 1000.0,
                ));
            }
        }
        eprintln!("t={t}: recall by truth class {per:?}");
    }
    eprintln!("{labelled} stroked pixels ({:.2} %), {} samples, head trained in {train_time:?}; IoU (drivable, obstacle) per frame: {results:?}", 100.0 * labelled as f64 / (w * h) as f64, samples.len());
    let (drive, mud) = ratio(all_i, all_u);
    eprintln!("over all {} frames: drivable IoU {drive:.3}, mud IoU {mud:.3}", results.len());
    assert!(drive >= 0.98 && mud >= 0.9, "over the drive: drivable IoU {drive:.3}, mud IoU {mud:.3}");
    for &(t, (d, o)) in &results {
        assert!(d >= 0.98, "t = {t}: drivable IoU {d:.3}");
        assert!(o >= 0.75, "t = {t}: mud IoU {o:.3}");
    }
}

/// `efficientnet-lite0/2` (the frame shrunk twice: a quarter of the work, for a CPU that cannot
/// keep up at full resolution) against the full frame on the same drive and strokes.
#[test]
fn the_half_resolution_backbone_keeps_most_of_the_accuracy() {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let teach = view(&cfg, &scene, 2.0);
    let mask = strokes(&teach.class, w, 0.02, 12345);
    let score = |bb: &dyn Backbone| {
        let mut samples = Samples::default();
        samples.add_frame(&FrameFeatures::describe(bb, &Recipe::default(), &teach.rgb, w, h), &mask, 5000);
        let model = Model::fit(bb, &samples, default_classes(), None).unwrap();
        let (mut all_i, mut all_u) = ([0usize; 2], [0usize; 2]);
        for t in (3..=20).step_by(3).map(|s| s as f64) {
            let v = view(&cfg, &scene, t);
            let labels =
                classify(&model, &FrameFeatures::describe(bb, &model.recipe, &v.rgb, w, h), Abstain::default());
            let (i, u) = counts(&v, &labels.label, f32::INFINITY);
            (0..2).for_each(|k| {
                all_i[k] += i[k];
                all_u[k] += u[k];
            });
        }
        ratio(all_i, all_u)
    };
    let full = terrain_features::backbone::by_name("efficientnet-lite0", &default_weights()).unwrap();
    let half = terrain_features::backbone::by_name("efficientnet-lite0/2", &default_weights()).unwrap();
    let ((fd, fm), (hd, hm)) = (score(full.as_ref()), score(half.as_ref()));
    eprintln!("drive, every 3 s: full frame drivable IoU {fd:.3} mud IoU {fm:.3}; shrunk twice {hd:.3} {hm:.3}");
    // Measured 2026-12-15 (regions recipe): full 0.998 / 0.968, shrunk 0.985 / 0.796: far
    // puddles lose most (the paper's recipe: 0.994 / 0.929 and 0.985 / 0.829).
    assert!(fd > 0.98 && fm > 0.9, "full frame: drivable IoU {fd:.3}, mud IoU {fm:.3}");
    assert!(hd > 0.97 && hm > 0.75, "shrunk twice: drivable IoU {hd:.3}, mud IoU {hm:.3}");
}
