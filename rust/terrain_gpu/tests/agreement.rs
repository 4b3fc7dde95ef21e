//! The GPU path against the CPU path on the real test images (PCL's RGB-D floor frames,
//! 640×480), on whatever adapter wgpu finds: Mesa's lavapipe in CI (`mesa-vulkan-drivers`,
//! installed by scripts/setup.sh), a real GPU elsewhere. Features agree to float rounding;
//! the paper's per-pixel labels (their head runs in WGSL too) everywhere but at the odd pixel
//! whose decision is within rounding of a threshold or a tie; the regions recipe's
//! labels (GPU features, then the CPU's segments and head) on all but near-tie segments.

use std::collections::BTreeMap;
use std::path::PathBuf;
use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures, FeatureGrid};
use terrain_features::paper_features::PaperFeatures;
use terrain_features::weights::{self, Tensor};
use terrain_gpu::{Backends, ComputeChoice, DenseLabeller, Gpu, GpuDense};
use terrain_learn::classify::{classify, Abstain, UNKNOWN, UNTAUGHT};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};

const FRAMES: [&str; 3] =
    ["frame_20121214T142255.814212", "frame_20121214T142256.068683", "frame_20121214T142256.332395"];

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor").join(rel)
}

fn rgb(name: &str) -> (Vec<u8>, usize, usize) {
    let img = image::open(data(&format!("{name}.png"))).unwrap().to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    (img.into_raw(), w, h)
}

fn gpu() -> Gpu {
    Gpu::new(Backends::PRIMARY).unwrap_or_else(|e| {
        panic!("{e}: these tests need a Vulkan adapter; lavapipe comes with mesa-vulkan-drivers (scripts/setup.sh)")
    })
}

/// Per feature channel, the largest |gpu − cpu| relative to the channel's largest magnitude
/// over the frame; the worst channel's. (Per value it would divide rounding by values that
/// are ~0: ReLU6 outputs and pooled sums cross zero everywhere.)
fn max_relative_error(gpu: &FeatureGrid, cpu: &FeatureGrid) -> f64 {
    assert_eq!((gpu.rows, gpu.cols, gpu.dim, gpu.stride), (cpu.rows, cpu.cols, cpu.dim, cpu.stride));
    assert_eq!(gpu.offset, cpu.offset);
    let d = cpu.dim;
    (0..d)
        .map(|c| {
            let (mut err, mut top) = (0.0f64, 0.0f64);
            for (g, v) in gpu.data.iter().skip(c).step_by(d).zip(cpu.data.iter().skip(c).step_by(d)) {
                err = err.max((*g as f64 - *v as f64).abs());
                top = top.max((*v as f64).abs());
            }
            if top == 0.0 {
                err
            } else {
                err / top
            }
        })
        .fold(0.0, f64::max)
}

#[test]
fn efficientnet_features_and_labels_match_the_cpu_path() {
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let mut dense = GpuDense::new(gpu(), &bb).unwrap();
    eprintln!("adapter: {}", dense.gpu().describe());
    let mut grids = Vec::new();
    for name in FRAMES {
        let (px, w, h) = rgb(name);
        let cpu = bb.features(&px, w, h);
        let gpu = dense.features(&px, w, h).unwrap();
        let err = max_relative_error(&gpu, &cpu);
        eprintln!("{name}: {}x{}x{} features, max relative error {err:.2e}", cpu.rows, cpu.cols, cpu.dim);
        assert!(err <= 1e-4, "{name}: max relative error {err:.2e}");
        grids.push((px, w, h, cpu));
    }
    // Sizes that divide by nothing (SAME padding's odd totals, partial 4-channel and 4-pixel
    // blocks, a trailing row and column the pooling drops), and one smaller than a cell's field.
    for (w, h) in [(203, 151), (37, 29)] {
        let (full, fw, _) = rgb(FRAMES[1]);
        let crop: Vec<u8> = (0..h).flat_map(|y| full[(y * fw) * 3..(y * fw + w) * 3].to_vec()).collect();
        let (cpu, gpu) = (bb.features(&crop, w, h), dense.features(&crop, w, h).unwrap());
        let err = max_relative_error(&gpu, &cpu);
        eprintln!("{w}x{h} crop: {}x{} cells, max relative error {err:.2e}", cpu.rows, cpu.cols);
        assert!(err <= 1e-4, "{w}x{h}: max relative error {err:.2e}");
    }
    // Taught on frame 0's strokes, as the real-image test teaches; frames 1 and 2 labelled.
    let strokes = image::open(data(&format!("{}_strokes.png", FRAMES[0]))).unwrap().to_luma8().into_raw();
    let mut samples = Samples::default();
    let pixels =
        |i: usize| FrameFeatures::new(&Recipe::Pixels, grids[i].3.clone(), &grids[i].0, grids[i].1, grids[i].2);
    samples.add_frame(&pixels(0), &strokes, usize::MAX);
    let model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
    for abstain in [Abstain::default(), Abstain { min_confidence: 0.8, max_novelty: 1.5 }] {
        for (i, (px, w, h, grid)) in grids.iter().enumerate().skip(1) {
            let cpu = classify(&model, &pixels(i), abstain);
            let (gpu, features) = dense.classify(&model, px, *w, *h, abstain, true).unwrap();
            // The features agree to float rounding, not to the bit: a label may differ only
            // where the CPU's own decision is within rounding of a threshold or a tie.
            let borderline = |k: usize| {
                let mut p: Vec<f32> = cpu.probabilities.iter().map(|plane| plane[k]).collect();
                p.sort_by(|a, b| b.total_cmp(a));
                (cpu.confidence[k] - abstain.min_confidence).abs() < 1e-4
                    || (cpu.novelty[k] - abstain.max_novelty).abs() < 1e-3 * abstain.max_novelty.abs().max(1.0)
                    || p.len() > 1 && p[0] - p[1] < 1e-4
            };
            let differ: Vec<usize> = (0..cpu.label.len()).filter(|&k| cpu.label[k] != gpu.label[k]).collect();
            let count = |id: u8| cpu.label.iter().filter(|&&l| l == id).count();
            let (unsure, untaught) = (count(UNKNOWN), count(UNTAUGHT));
            eprintln!(
                "{} ({abstain:?}): {} of {} labels differ; {unsure} unsure, {untaught} untaught",
                FRAMES[i],
                differ.len(),
                cpu.label.len()
            );
            // With a novelty threshold the untaught path is exercised (the cabinet and cartons
            // on these frames were never stroked).
            assert!(abstain.max_novelty.is_infinite() || untaught > 0, "no pixel untaught at {abstain:?}");
            assert!(differ.iter().all(|&k| borderline(k)), "a label differs away from any threshold: {differ:?}");
            assert!(differ.len() <= 10, "{} labels differ", differ.len());
            let close = |a: &[f32], b: &[f32]| {
                a.iter().zip(b).map(|(x, y)| (x - y).abs() / x.abs().max(1e-2)).fold(0.0f32, f32::max)
            };
            assert!(
                close(&cpu.confidence, &gpu.confidence) < 1e-4,
                "confidence {}",
                close(&cpu.confidence, &gpu.confidence)
            );
            assert!(close(&cpu.novelty, &gpu.novelty) < 1e-3, "novelty {}", close(&cpu.novelty, &gpu.novelty));
            for (a, b) in cpu.probabilities.iter().zip(&gpu.probabilities) {
                assert!(close(a, b) < 1e-4);
            }
            // The features that came down with the labels are the features.
            assert!(max_relative_error(&features.unwrap(), grid) <= 1e-4);
        }
    }
    // A retrained model (new head, new prototypes) is uploaded and used.
    let mut fewer = Samples::default();
    let half: Vec<u8> =
        strokes.iter().enumerate().map(|(i, &s)| if (i / grids[0].1) % 2 == 0 { s } else { 0 }).collect();
    fewer.add_frame(&pixels(0), &half, usize::MAX);
    let other = Model::fit(&bb, &fewer, default_classes(), None).unwrap();
    let (px, w, h, _) = &grids[2];
    let (gpu, _) = dense.classify(&other, px, *w, *h, Abstain::default(), false).unwrap();
    assert_eq!(gpu.label, classify(&other, &pixels(2), Abstain::default()).label);
}

/// The paper's net (VALID 8×8 stride-4 and 5×5 convolutions, ReLU, max-pooling) with
/// arbitrary weights: what is compared is the arithmetic, not the features' worth.
#[test]
fn paper_net_features_match_the_cpu_path() {
    let t = |shape: Vec<usize>, scale: f32| {
        let n: usize = shape.iter().product();
        Tensor { shape, data: (0..n).map(|i| (((i * 2654435761usize) % 1000) as f32 / 1000.0 - 0.5) * scale).collect() }
    };
    let mut w = BTreeMap::new();
    w.insert("conv1.weight".to_string(), t(vec![64, 3, 8, 8], 0.05));
    w.insert("conv1.bias".to_string(), t(vec![64], 0.1));
    w.insert("conv2.weight".to_string(), t(vec![96, 64, 5, 5], 0.05));
    w.insert("conv2.bias".to_string(), t(vec![96], 0.1));
    w.insert("input_mean_rgb".to_string(), Tensor { shape: vec![3], data: vec![120.0, 115.0, 100.0] });
    let dir = std::env::temp_dir().join(format!("terrain_gpu_paper_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("paper.safetensors");
    weights::save(&path, &w, &BTreeMap::from([("backbone".to_string(), "paper".to_string())])).unwrap();
    let bb = PaperFeatures::load(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let mut dense = GpuDense::new(gpu(), &bb).unwrap();
    let (px, w, h) = rgb(FRAMES[1]);
    let cpu = bb.features(&px, w, h);
    let gpu = dense.features(&px, w, h).unwrap();
    let err = max_relative_error(&gpu, &cpu);
    eprintln!("paper net: {}x{}x{}, max relative error {err:.2e}", cpu.rows, cpu.cols, cpu.dim);
    assert!(
        cpu.data.iter().filter(|&&v| v > 0.0).count() > cpu.data.len() / 10,
        "the arbitrary weights leave most ReLUs dead"
    );
    assert!(err <= 1e-4, "max relative error {err:.2e}");
}

#[test]
fn auto_falls_back_to_the_cpu_when_there_is_no_adapter_or_only_a_software_one() {
    let bb = || Box::new(EfficientNetFeatures::load(&default_weights()).unwrap()) as Box<dyn Backbone>;
    // No backend to look in: no adapter.
    let (l, line) = DenseLabeller::new(bb(), ComputeChoice::Auto, Backends::empty()).unwrap();
    assert!(!l.on_gpu());
    assert!(line.contains("labelling on the CPU") && line.contains("no GPU adapter"), "{line}");
    // Asked for explicitly, its absence is an error.
    let err = DenseLabeller::new(bb(), ComputeChoice::Gpu, Backends::empty()).err().unwrap();
    assert!(err.to_string().contains("no GPU adapter"), "{err}");
    // auto passes over a software adapter; gpu takes it.
    let software = !terrain_gpu::context::is_hardware(gpu().adapter());
    let (l, line) = DenseLabeller::new(bb(), ComputeChoice::Auto, Backends::PRIMARY).unwrap();
    eprintln!("auto: {line}");
    assert_eq!(l.on_gpu(), !software, "{line}");
    if software {
        assert!(line.contains("software adapter"), "{line}");
    }
    let (l, line) = DenseLabeller::new(bb(), ComputeChoice::Gpu, Backends::PRIMARY).unwrap();
    assert!(l.on_gpu() && line.contains("labelling on the GPU"), "{line}");
}

/// The first floor frame, described under `recipe`, and a model taught from its strokes.
struct Taught {
    bb: EfficientNetFeatures,
    px: Vec<u8>,
    w: usize,
    h: usize,
    frame: FrameFeatures,
    model: Model,
}

fn taught_on_the_first_floor_frame(recipe: &Recipe) -> Taught {
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let (px, w, h) = rgb(FRAMES[0]);
    let frame = FrameFeatures::describe(&bb, recipe, &px, w, h);
    let strokes = image::open(data(&format!("{}_strokes.png", FRAMES[0]))).unwrap().to_luma8().into_raw();
    let mut samples = Samples::default();
    samples.add_frame(&frame, &strokes, usize::MAX);
    let model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
    Taught { bb, px, w, h, frame, model }
}

/// The regions recipe on the GPU path: the backbone's features come from the GPU, the segments,
/// head and smoothing from the same CPU code as the CPU path. Features within 1e-4 of each
/// channel's range can tip a segment whose classes are near a tie: labels agree on all but a
/// few segments' pixels (measured: identical on the floor frames on lavapipe).
#[test]
fn the_regions_recipe_labels_as_the_cpu_path_does() {
    let Taught { bb, model, .. } = taught_on_the_first_floor_frame(&Recipe::default());
    let (mut l, line) = DenseLabeller::new(
        Box::new(EfficientNetFeatures::load(&default_weights()).unwrap()),
        ComputeChoice::Gpu,
        Backends::PRIMARY,
    )
    .unwrap();
    assert!(l.on_gpu(), "{line}");
    for name in &FRAMES[1..] {
        let (px, w, h) = rgb(name);
        let cpu = classify(&model, &FrameFeatures::describe(&bb, &model.recipe, &px, w, h), Abstain::default());
        let gpu = l.label(&model, &px, w, h, Abstain::default(), true);
        assert!(gpu.fell_back.is_none() && l.on_gpu(), "{:?}", gpu.fell_back);
        let differ = cpu.label.iter().zip(&gpu.labels.label).filter(|(a, b)| a != b).count();
        eprintln!("{name}: {differ} of {} labels differ", cpu.label.len());
        assert!(differ as f64 <= 0.005 * cpu.label.len() as f64, "{differ} labels differ");
        assert!(gpu.frame.is_some_and(|f| f.regions.is_some()), "the described frame comes back when asked for");
    }
}

#[test]
fn a_lost_device_falls_back_to_the_cpu_path_with_the_same_labels() {
    let Taught { bb, px, w, h, frame, model } = taught_on_the_first_floor_frame(&Recipe::Pixels);
    let cpu = classify(&model, &frame, Abstain::default());

    let (mut l, _) = DenseLabeller::new(Box::new(bb), ComputeChoice::Gpu, Backends::PRIMARY).unwrap();
    let first = l.label(&model, &px, w, h, Abstain::default(), false);
    assert!(first.fell_back.is_none() && l.on_gpu());
    assert_eq!(first.labels.label, cpu.label);
    l.gpu().unwrap().lose_device();
    let second = l.label(&model, &px, w, h, Abstain::default(), true);
    let why = second.fell_back.expect("the loss is reported on the frame it happened");
    eprintln!("fell back: {why}");
    assert!(why.contains("GPU") && why.contains("CPU from now on"), "{why}");
    assert!(!l.on_gpu());
    assert_eq!(second.labels.label, cpu.label, "the CPU path labelled the frame the GPU lost");
    assert!(second.frame.is_some());
    let third = l.label(&model, &px, w, h, Abstain::default(), false);
    assert!(third.fell_back.is_none(), "said once");
    assert_eq!(third.labels.label, cpu.label);
}

#[test]
fn what_the_gpu_path_does_not_support_goes_to_the_cpu_frame_by_frame() {
    let Taught { bb, px, w, h, frame, model } = taught_on_the_first_floor_frame(&Recipe::Pixels);
    // The same model with 63 more classes nobody would pick (bias −100): 65, one more than the
    // GPU path takes.
    let mut big = model.clone();
    for id in 3..=65u8 {
        big.classes.push(terrain_learn::model::ClassInfo { id, name: format!("class {id}"), cost: 50 });
        big.head.classes.push(id);
        big.head.weights.push(big.head.weights[0].clone());
        big.head.bias.push(-100.0);
    }
    let (cpu, cpu_big) = (classify(&model, &frame, Abstain::default()), classify(&big, &frame, Abstain::default()));
    let (mut l, _) = DenseLabeller::new(Box::new(bb), ComputeChoice::Gpu, Backends::PRIMARY).unwrap();
    let first = l.label(&big, &px, w, h, Abstain::default(), false);
    let why = first.fell_back.expect("said on the first such frame");
    assert!(why.contains("65 classes") && why.contains("on the CPU"), "{why}");
    assert_eq!(first.labels.label, cpu_big.label, "labelled on the CPU");
    assert!(l.on_gpu(), "the GPU stays for what it supports");
    assert!(l.label(&big, &px, w, h, Abstain::default(), false).fell_back.is_none(), "said once while it lasts");
    let back = l.label(&model, &px, w, h, Abstain::default(), false);
    assert!(back.fell_back.is_none() && l.on_gpu());
    assert_eq!(back.labels.label, cpu.label);
    assert!(
        l.label(&big, &px, w, h, Abstain::default(), false).fell_back.is_some(),
        "said again after the GPU ran in between"
    );
}
