//! Training images per second of the paper's network (§3.1: batches of 64 augmented 119×119
//! patches, forward, NLL, backward, SGD step) on the CPU (burn's ndarray backend) and on the
//! wgpu adapter (lavapipe in CI, a GPU where there is one), measured in one run.
//!
//!     cargo run --release -p terrain_train --bin train_bench [-- --steps 3]

use terrain_train::augment::{Augment, SOURCE};
use terrain_train::backend::{step_images_per_s, TrainDevice};
use terrain_train::rng::Rng;
use terrain_train::schedule::BATCH;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps = args
        .iter()
        .position(|a| a == "--steps")
        .and_then(|i| args.get(i + 1))
        .map_or(3, |v| v.parse().expect("--steps N"));
    // 64 augmented patches of a real frame (PCL's RGB-D floor), as the trainer makes them.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor");
    let img = image::open(dir.join("frame_20121214T142255.814212.png")).unwrap().to_rgb8();
    let src =
        image::imageops::resize(&img, SOURCE as u32, SOURCE as u32, image::imageops::FilterType::Triangle).into_raw();
    let batch: Vec<Vec<f32>> = (0..BATCH).map(|i| Augment::draw(&mut Rng::keyed(1, &[i as u64])).apply(&src)).collect();
    println!("paper net training step, batch {BATCH} of 119x119, 1000 classes, {steps} steps after a warm-up");
    let cpu = step_images_per_s(TrainDevice::Cpu, &batch, steps);
    println!("{:<70} {cpu:>8.1} images/s", format!("CPU (burn ndarray, {} threads)", rayon::current_num_threads()));
    match terrain_gpu::Gpu::new(terrain_gpu::Backends::PRIMARY) {
        Ok(g) => {
            let gpu = step_images_per_s(TrainDevice::Gpu, &batch, steps);
            println!(
                "{:<70} {gpu:>8.1} images/s ({:.2}x the CPU)",
                format!("GPU (burn wgpu): {}", g.describe()),
                gpu / cpu
            );
        }
        Err(e) => println!("GPU: {e}"),
    }
}
