//! The paper's network (§3.1) in burn, for training: conv 64 × 8×8 stride 4 → ReLU → max-pool
//! 2×2 → conv 96 × 5×5 → ReLU → max-pool 2×2 (96×5×5 = 2400 on a 119×119 patch) → 1536 →
//! ReLU → classes (1000 for ImageNet). PyTorch/Torch7 layouts (NCHW, weights [out][in][ky][kx]),
//! the same as `terrain_features::paper_features`, which runs the conv part densely after export.

use crate::augment::PATCH;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, LinearConfig, Relu};
use burn::tensor::backend::Backend;
use burn::tensor::{Tensor, TensorData};

/// The flattened conv output of one 119×119 patch.
pub const FEATURES: usize = 2400;
pub const HIDDEN: usize = 1536;

#[derive(Module, Debug)]
pub struct PaperNet<B: Backend> {
    pub conv1: Conv2d<B>,
    pub conv2: Conv2d<B>,
    pub fc1: Linear<B>,
    pub fc2: Linear<B>,
    pool: MaxPool2d,
    relu: Relu,
}

impl<B: Backend> PaperNet<B> {
    /// Freshly initialised (burn's defaults, PyTorch's: Kaiming-uniform), `classes` outputs.
    pub fn new(classes: usize, device: &B::Device) -> Self {
        PaperNet {
            conv1: Conv2dConfig::new([3, 64], [8, 8]).with_stride([4, 4]).init(device),
            conv2: Conv2dConfig::new([64, 96], [5, 5]).init(device),
            fc1: LinearConfig::new(FEATURES, HIDDEN).init(device),
            fc2: LinearConfig::new(HIDDEN, classes).init(device),
            pool: MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init(),
            relu: Relu::new(),
        }
    }

    /// The feature extractor: what the classifier runs densely over whole frames.
    pub fn features(&self, x: Tensor<B, 4>) -> Tensor<B, 4> {
        let x = self.pool.forward(self.relu.forward(self.conv1.forward(x)));
        self.pool.forward(self.relu.forward(self.conv2.forward(x)))
    }

    /// Class scores (logits) of a batch of 119×119 patches.
    pub fn forward(&self, x: Tensor<B, 4>) -> Tensor<B, 2> {
        let f = self.features(x);
        let n = f.dims()[0];
        self.fc2.forward(self.relu.forward(self.fc1.forward(f.reshape([n, FEATURES]))))
    }
}

impl<B: Backend> PaperNet<B> {
    /// Freshly initialised from `seed` alone (not burn's process-wide generator, which anything
    /// else in the process may reseed): Torch7's and PyTorch's default, uniform in ±1/√fan-in
    /// for every weight and bias.
    pub fn seeded(classes: usize, seed: u64, device: &B::Device) -> Self {
        let net = PaperNet::new(classes, device);
        let mut fan_in = 1;
        let values: Vec<(Vec<usize>, Vec<f32>)> = crate::sgd::parameters(&net)
            .into_iter()
            .enumerate()
            .map(|(i, (shape, data))| {
                // Conv weights [out][in][ky][kx], linear weights [in][out] (burn's), biases after
                // their weight.
                match shape.len() {
                    4 => fan_in = shape[1] * shape[2] * shape[3],
                    2 => fan_in = shape[0],
                    _ => {}
                }
                let bound = 1.0 / (fan_in as f64).sqrt();
                let mut rng = crate::rng::Rng::keyed(seed, &[0x1417, i as u64]);
                (shape, data.iter().map(|_| rng.uniform(-bound, bound) as f32).collect())
            })
            .collect();
        crate::sgd::load_parameters(net, &values).expect("the network's own shapes")
    }
}

/// Pixel scale in training: Torch7's `image.load`, which the paper used, gives pixels in
/// [0, 1], and the paper's learning rate is for that scale (on 0–255 pixels SGD diverges at
/// once). The export folds it into conv1, so the classifier keeps reading 0–255 − mean.
pub const PIXEL_SCALE: f32 = 1.0 / 255.0;

/// A batch of interleaved-RGB images (0–255, `h`×`w`) as the network's input: NCHW, the mean
/// RGB (0–255) subtracted (§3.1.1: the only pre-processing), times `scale` ([`PIXEL_SCALE`] in
/// the §3.1 training; the export folds it into conv1 whatever it is).
pub fn input<B: Backend>(
    images: &[Vec<f32>],
    h: usize,
    w: usize,
    mean_rgb: [f32; 3],
    scale: f32,
    device: &B::Device,
) -> Tensor<B, 4> {
    let hw = h * w;
    let mut data = vec![0.0f32; images.len() * 3 * hw];
    for (i, img) in images.iter().enumerate() {
        assert_eq!(img.len(), hw * 3, "image {i} size");
        for p in 0..hw {
            for c in 0..3 {
                data[(i * 3 + c) * hw + p] = (img[p * 3 + c] - mean_rgb[c]) * scale;
            }
        }
    }
    Tensor::from_data(TensorData::new(data, [images.len(), 3, h, w]), device)
}

/// Patches of the training size, at the training's pixel scale.
pub fn patches<B: Backend>(images: &[Vec<f32>], mean_rgb: [f32; 3], device: &B::Device) -> Tensor<B, 4> {
    input(images, PATCH, PATCH, mean_rgb, PIXEL_SCALE, device)
}
