//! One frame described two ways gives one description: `FrameFeatures::describe` segments the
//! frame while the backbone runs, `FrameFeatures::new` after it; on one thread and on two,
//! the regions, their descriptors and the labels (smoothing's classes solved side by side)
//! are the same to the bit; and every pixel carries its own segment's values.

use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_learn::classify::{classify, Abstain, LabelImage};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};
use terrain_sim::render::render;
use terrain_sim::scene::Scene;
use terrain_sim::teacher_strokes::strokes;
use terrain_sim::{ground_from_base, SimConfig};

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn same_labels(a: &LabelImage, b: &LabelImage) -> bool {
    a.label == b.label
        && bits(&a.confidence) == bits(&b.confidence)
        && bits(&a.novelty) == bits(&b.novelty)
        && a.probabilities.iter().zip(&b.probabilities).all(|(p, q)| bits(p) == bits(q))
}

#[test]
fn describing_while_the_backbone_runs_changes_nothing() {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let g = ground_from_base(&scene, &cfg, 6.0) * cfg.base_from_camera() * cfg.camera_from_optical(false);
    let view = render(&scene, &cfg.stereo().left, &g, cfg.seed);
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let backbone = EfficientNetFeatures::load(&default_weights()).unwrap();
    let recipe = Recipe::default();
    assert!(matches!(recipe, Recipe::Regions(_)), "the default recipe is the one that segments");

    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let before = one.install(|| FrameFeatures::new(&recipe, backbone.features(&view.rgb, w, h), &view.rgb, w, h));
    // A model taught on this frame, so the labels have something to say.
    let mut samples = Samples::default();
    samples.add_frame(&before, &strokes(&view.class, w, 0.01, 12345), 5000);
    let model = Model::fit(&backbone, &samples, default_classes(), None).unwrap();
    let want = one.install(|| classify(&model, &before, Abstain::default()));
    assert!(want.label.iter().any(|&l| l != want.label[0]), "the frame gets more than one label");
    // Each pixel takes its own segment's values (frame rows built once a working row, copied to
    // the rows that share it): one set of values a segment, at every pixel of it.
    let sp = &before.regions.as_ref().unwrap().superpixels;
    let mut first = vec![None; sp.count];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let j = *first[sp.at(u, v) as usize].get_or_insert(i);
            let planes = want.probabilities.iter().all(|p| p[i].to_bits() == p[j].to_bits());
            let same = want.label[i] == want.label[j]
                && want.confidence[i].to_bits() == want.confidence[j].to_bits()
                && want.novelty[i].to_bits() == want.novelty[j].to_bits();
            assert!(same && planes, "pixel ({u}, {v}) differs from pixel {j} of its segment");
        }
    }

    for pool in [&one, &two] {
        let after = pool.install(|| FrameFeatures::describe(&backbone, &recipe, &view.rgb, w, h));
        let (r, q) = (before.regions.as_ref().unwrap(), after.regions.as_ref().unwrap());
        assert_eq!(r.superpixels, q.superpixels);
        assert_eq!(r.edges, q.edges);
        assert_eq!((bits(&r.descriptors), bits(&r.size)), (bits(&q.descriptors), bits(&q.size)));
        assert_eq!(r.mean_lab, q.mean_lab);
        assert_eq!(bits(&before.grid.data), bits(&after.grid.data));
        let got = pool.install(|| classify(&model, &after, Abstain::default()));
        assert!(same_labels(&want, &got), "labels on {} threads", pool.current_num_threads());
    }
}
