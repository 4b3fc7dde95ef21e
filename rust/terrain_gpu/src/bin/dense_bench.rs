//! Frames per second of dense labelling at 640×480 (PCL's real RGB-D floor frames, a model
//! taught from the strokes on one of them), the CPU path and the GPU path on every adapter
//! wgpu finds, measured in one run, with the ratio to the CPU path.
//!
//!     cargo run --release -p terrain_gpu --bin dense_bench [-- --frames 20 --threads 0]
//!
//! Each figure: median wall time of `--frames` frames after one warm-up frame; "labels" is
//! frame in, per-pixel labels out (features, head, novelty, pixels; for the GPU the one upload
//! and the one download included), "features" the backbone alone. Both recipes: the paper's
//! per-pixel head (all of it in WGSL on the GPU) and the regions recipe (the GPU's features,
//! then segments, head and smoothing on the CPU).

use std::path::PathBuf;
use std::time::Instant;
use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_gpu::{Gpu, GpuDense};
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};

const FRAMES: [&str; 3] =
    ["frame_20121214T142255.814212", "frame_20121214T142256.068683", "frame_20121214T142256.332395"];

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default, |v| v.parse().unwrap_or_else(|_| panic!("{name} takes a number")))
}

fn median_ms(n: usize, mut f: impl FnMut(usize)) -> f64 {
    f(0);
    let mut t: Vec<f64> = (0..n)
        .map(|i| {
            let t0 = Instant::now();
            f(i);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    // As the nodes run.
    terrain_core::allocator::keep_freed_buffers();
    let n = arg("--frames", 20);
    let threads = arg("--threads", 0);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor");
    let frames: Vec<(Vec<u8>, usize, usize)> = FRAMES
        .iter()
        .map(|f| {
            let img = image::open(dir.join(format!("{f}.png"))).unwrap().to_rgb8();
            (img.width() as usize, img.height() as usize, img.into_raw())
        })
        .map(|(w, h, px)| (px, w, h))
        .collect();
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let strokes = image::open(dir.join(format!("{}_strokes.png", FRAMES[0]))).unwrap().to_luma8().into_raw();
    let (px, w, h) = &frames[0];
    let models: Vec<Model> = [Recipe::Pixels, Recipe::default()]
        .iter()
        .map(|recipe| {
            let mut samples = Samples::default();
            samples.add_frame(&FrameFeatures::describe(&bb, recipe, px, *w, *h), &strokes, usize::MAX);
            Model::fit(&bb, &samples, default_classes(), None).unwrap()
        })
        .collect();
    let frame = |i: usize| &frames[i % frames.len()];
    let label_cpu = |model: &Model, i: usize| {
        classify(model, &FrameFeatures::describe(&bb, &model.recipe, &frame(i).0, *w, *h), Abstain::default())
    };
    println!(
        "dense labelling, {w}x{h}, backbone {}, {} classes, median of {n} frames",
        bb.name(),
        models[0].head.classes.len()
    );
    let cores = pool.current_num_threads();
    let cpu_features = pool.install(|| median_ms(n, |i| drop(bb.features(&frame(i).0, *w, *h))));
    let cpu_labels: Vec<f64> =
        models.iter().map(|m| pool.install(|| median_ms(n, |i| drop(label_cpu(m, i))))).collect();
    let row = |what: &str, f: f64, l: f64, vs: f64| {
        println!(
            "{what:<62} features {f:>8.1} ms   labels {l:>8.1} ms = {:>6.2} fps   ({:.2}x the CPU path)",
            1e3 / l,
            vs / l
        )
    };
    for (m, &l) in models.iter().zip(&cpu_labels) {
        row(&format!("CPU path ({cores} threads), {} recipe", m.recipe.name()), cpu_features, l, l);
    }
    let instance =
        wgpu::Instance::new(&wgpu::InstanceDescriptor { backends: wgpu::Backends::PRIMARY, ..Default::default() });
    let adapters = instance.enumerate_adapters(wgpu::Backends::PRIMARY);
    if adapters.is_empty() {
        println!("GPU path: no adapter (install mesa-vulkan-drivers for lavapipe, or a GPU driver)");
    }
    for adapter in adapters {
        let info = adapter.get_info();
        let gpu = match Gpu::for_adapter(adapter) {
            Ok(g) => g,
            Err(e) => {
                println!("GPU path on {}: {e}", info.name);
                continue;
            }
        };
        let what = format!("GPU path: {}", gpu.describe());
        let mut dense = GpuDense::new(gpu, &bb).unwrap();
        let (pixels, regions) = (&models[0], &models[1]);
        // The same answers first: a benchmark of a wrong result would mean nothing.
        let (gpu_labels, _) = dense.classify(pixels, &frame(1).0, *w, *h, Abstain::default(), false).unwrap();
        assert_eq!(gpu_labels.label, label_cpu(pixels, 1).label, "{what}: labels differ from the CPU path's");
        let f = median_ms(n, |i| drop(dense.features(&frame(i).0, *w, *h).unwrap()));
        let l = median_ms(n, |i| drop(dense.classify(pixels, &frame(i).0, *w, *h, Abstain::default(), false).unwrap()));
        row(&format!("{what}, pixels recipe"), f, l, cpu_labels[0]);
        let mut regions_on_gpu = |i: usize| {
            let grid = dense.features(&frame(i).0, *w, *h).unwrap();
            classify(regions, &FrameFeatures::new(&regions.recipe, grid, &frame(i).0, *w, *h), Abstain::default())
        };
        let l = pool.install(|| median_ms(n, |i| drop(regions_on_gpu(i))));
        row(&format!("{what}, regions recipe"), f, l, cpu_labels[1]);
        let per_kernel: Vec<String> =
            dense.profile(&frame(0).0).iter().map(|(k, ms)| format!("{k:?} {ms:.1}")).collect();
        println!("    per kernel [ms, each dispatch waited for]: {}", per_kernel.join(", "));
    }
}
