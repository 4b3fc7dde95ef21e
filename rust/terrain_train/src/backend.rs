//! The two backends training runs on, and the trainer, the distiller and the step benchmark
//! compiled for them here, once. burn's training code is generic over the backend and Rust
//! compiles a generic where it is used with concrete types: every crate that called
//! `train::<Autodiff<NdArray>>` itself (the CLI, the benchmark, each test) spent about three
//! minutes of a cold 2-core build compiling all of burn's autodiff again. The callbacks are
//! `dyn` for the same reason: a closure type of the caller's would make a new copy per caller.

use crate::burn_net::{patches, PaperNet};
use crate::dataset::ImageFolder;
use crate::distil::{distil, DistilError, DistilOptions, DistilReport, Frame};
use crate::schedule::{learning_rate, BATCH, MOMENTUM};
use crate::sgd::MomentumSgd;
use crate::train::{nll, train, IterationStats, Progress, TrainError, TrainOptions};
use burn::backend::wgpu::WgpuDevice;
use burn::backend::{Autodiff, NdArray, Wgpu};
use burn::optim::GradientsParams;
use burn::tensor::backend::AutodiffBackend;
use burn::tensor::{Int, Tensor, TensorData};
use std::path::Path;
use std::time::Instant;
use terrain_features::backbone::Backbone;

/// burn's ndarray backend on every core.
pub type CpuBackend = Autodiff<NdArray>;
/// burn's wgpu backend on the default adapter (Vulkan, Metal, DX12).
pub type GpuBackend = Autodiff<Wgpu>;

/// Where burn computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainDevice {
    Cpu,
    Gpu,
}

impl TrainDevice {
    /// `cpu` or `gpu`, as the CLI's `--device` spells them.
    pub fn by_name(name: &str) -> Result<TrainDevice, String> {
        match name {
            "cpu" => Ok(TrainDevice::Cpu),
            "gpu" => Ok(TrainDevice::Gpu),
            other => Err(format!("--device {other:?}: expected cpu or gpu")),
        }
    }
}

/// [`train`] on `device`: the progress of the run (its weights are in `out`).
pub fn train_on(
    device: TrainDevice,
    images: &ImageFolder,
    val: Option<&ImageFolder>,
    out: &Path,
    opt: &TrainOptions,
    on_batch: &mut dyn FnMut(usize, usize, usize, f64),
    on_iteration: &mut dyn FnMut(&IterationStats),
) -> Result<Progress, TrainError> {
    Ok(match device {
        TrainDevice::Cpu => train::<CpuBackend>(images, val, out, opt, &Default::default(), on_batch, on_iteration)?.1,
        TrainDevice::Gpu => {
            train::<GpuBackend>(images, val, out, opt, &WgpuDevice::default(), on_batch, on_iteration)?.1
        }
    })
}

/// [`distil`] on `device`.
pub fn distil_on(
    device: TrainDevice,
    teacher: &dyn Backbone,
    frames: &[Frame],
    out: &Path,
    opt: &DistilOptions,
    progress: &mut dyn FnMut(&str, usize, usize, f64),
) -> Result<DistilReport, DistilError> {
    match device {
        TrainDevice::Cpu => distil::<CpuBackend>(teacher, frames, out, opt, &Default::default(), progress),
        TrainDevice::Gpu => distil::<GpuBackend>(teacher, frames, out, opt, &WgpuDevice::default(), progress),
    }
}

/// Training images per second of §3.1's step (forward, NLL, backward, SGD) on `batch` (119×119
/// patches) over `steps` steps after one warm-up step (the GPU compiles its kernels then).
pub fn step_images_per_s(device: TrainDevice, batch: &[Vec<f32>], steps: usize) -> f64 {
    match device {
        TrainDevice::Cpu => step_rate::<CpuBackend>(&Default::default(), batch, steps),
        TrainDevice::Gpu => step_rate::<GpuBackend>(&WgpuDevice::default(), batch, steps),
    }
}

fn step_rate<B: AutodiffBackend>(device: &B::Device, batch: &[Vec<f32>], steps: usize) -> f64 {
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
        // Wait for the device: read a parameter back.
        let _ = model.conv1.bias.as_ref().unwrap().val().into_data();
    }
    (steps * batch.len()) as f64 / t0.elapsed().as_secs_f64()
}
