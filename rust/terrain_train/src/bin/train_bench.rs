//! Training images per second of the paper's network (§3.1: batches of 64 augmented 119×119
//! patches, forward, NLL, backward, SGD step) on the CPU (burn's ndarray backend) and on the
//! wgpu adapter (lavapipe in CI, a GPU where there is one), measured in one run.
//!
//!     cargo run --release -p terrain_train --bin train_bench [-- --steps 3]

use burn::backend::wgpu::WgpuDevice;
use burn::backend::{Autodiff, NdArray, Wgpu};
use burn::optim::GradientsParams;
use burn::tensor::backend::AutodiffBackend;
use burn::tensor::{Int, Tensor, TensorData};
use std::time::Instant;
use terrain_train::augment::{Augment, SOURCE};
use terrain_train::net::{patches, PaperNet};
use terrain_train::rng::Rng;
use terrain_train::schedule::{learning_rate, BATCH, MOMENTUM};
use terrain_train::sgd::MomentumSgd;
use terrain_train::train::nll;

/// Images/s over `steps` steps after one warm-up step (the GPU compiles its kernels then).
fn bench<B: AutodiffBackend>(device: &B::Device, batch: &[Vec<f32>], steps: usize) -> f64 {
    B::seed(1);
    let mut model = PaperNet::<B>::new(1000, device);
    let mut sgd = MomentumSgd::<B>::new(MOMENTUM);
    let targets: Vec<i64> = (0..batch.len() as i64).map(|i| i * 7 % 1000).collect();
    let mut t0 = Instant::now();
    for s in 0..=steps {
        if s == 1 {
            t0 = Instant::now();
        }
        let x = patches::<B>(batch, [120.0, 115.0, 100.0], device);
        let y = Tensor::<B, 1, Int>::from_data(TensorData::new(targets.clone(), [targets.len()]), device);
        let loss = nll(model.forward(x), y);
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = sgd.step(learning_rate(BATCH, 0), model, grads);
        // Wait for the device: read the loss back.
        let _ = model.conv1.bias.as_ref().unwrap().val().into_data();
    }
    (steps * batch.len()) as f64 / t0.elapsed().as_secs_f64()
}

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
    let cpu = bench::<Autodiff<NdArray>>(&Default::default(), &batch, steps);
    println!("{:<70} {cpu:>8.1} images/s", format!("CPU (burn ndarray, {} threads)", rayon::current_num_threads()));
    match terrain_gpu::Gpu::new(terrain_gpu::Backends::PRIMARY) {
        Ok(g) => {
            let gpu = bench::<Autodiff<Wgpu>>(&WgpuDevice::default(), &batch, steps);
            println!(
                "{:<70} {gpu:>8.1} images/s ({:.2}x the CPU)",
                format!("GPU (burn wgpu): {}", g.describe()),
                gpu / cpu
            );
        }
        Err(e) => println!("GPU: {e}"),
    }
}
