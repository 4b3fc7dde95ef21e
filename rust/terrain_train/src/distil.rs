//! Distillation, for users without ImageNet: the paper's conv layers learn to reproduce the
//! shipped ImageNet backbone's features (through a learned 1×1 projection, dropped afterwards)
//! on any unlabelled frames — e.g. frames from the user's own bags. The student is trained on
//! random crops whose offsets are multiples of its 16 px stride, so each crop's output cells
//! are cells of the whole frame's grid, and the teacher runs once per frame at full
//! resolution: cell (i, j) is compared with the teacher's features averaged over the 16×16 px
//! around its centre (16·j + 29, 16·i + 29), standardised per channel. Adam, mean-squared
//! error.

use crate::burn_net::{input, PaperNet};
use crate::rng::Rng;
use burn::module::Module;
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams, Optimizer};
use burn::tensor::backend::{AutodiffBackend, Backend};
use burn::tensor::{ElementConversion, Tensor, TensorData};
use std::collections::BTreeMap;
use std::path::Path;
use terrain_features::backbone::Backbone;

/// A frame to learn from: interleaved RGB.
#[derive(Clone)]
pub struct Frame {
    pub rgb: Vec<u8>,
    pub width: usize,
    pub height: usize,
}

impl Frame {
    pub fn mirrored(&self) -> Frame {
        let mut rgb = vec![0u8; self.rgb.len()];
        for y in 0..self.height {
            for x in 0..self.width {
                let (s, d) = ((y * self.width + x) * 3, (y * self.width + self.width - 1 - x) * 3);
                rgb[d..d + 3].copy_from_slice(&self.rgb[s..s + 3]);
            }
        }
        Frame { rgb, ..*self }
    }
}

#[derive(Debug, Clone)]
pub struct DistilOptions {
    pub steps: usize,
    /// Crops per step.
    pub crops: usize,
    /// Crop side [px]; 192 gives 9 × 9 student cells.
    pub crop_px: usize,
    pub learning_rate: f64,
    pub seed: u64,
}

impl Default for DistilOptions {
    fn default() -> Self {
        DistilOptions { steps: 300, crops: 8, crop_px: 192, learning_rate: 2e-3, seed: 1 }
    }
}

/// The paper net's output grid over a `w`×`h` input: (rows, cols).
pub fn paper_grid(w: usize, h: usize) -> (usize, usize) {
    // conv1 8×8 stride 4, pool 2, conv2 5×5, pool 2, all VALID.
    let side = |n: usize| {
        if n < 59 {
            return 0;
        }
        let conv1 = (n - 8) / 4 + 1;
        let pool1 = conv1 / 2;
        (pool1 - 4) / 2
    };
    (side(h), side(w))
}

/// The student's input scale: the §3.1 training's, so both recipes' nets read the same input.
pub const PIXEL_SCALE: f32 = crate::burn_net::PIXEL_SCALE;

/// Pixel of a student cell's centre (the runtime backbone's `offset`, stride 16).
fn centre(j: usize) -> f32 {
    16.0 * j as f32 + 29.0
}

#[derive(Module, Debug)]
pub struct Student<B: Backend> {
    pub net: PaperNet<B>,
    /// Batch-normalises the 96 features before the projection, so the projection's gradients
    /// do not depend on the features' scale; dropped with it (the terrain head standardises
    /// features itself).
    pub norm: BatchNorm<B, 2>,
    pub projection: Linear<B>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct DistilReport {
    pub frames: usize,
    pub steps: usize,
    /// Mean-squared error on standardised teacher features (1.0 = predicting the mean).
    pub first_loss: f64,
    pub last_loss: f64,
    pub seconds: f64,
}

struct Targets {
    rows: usize,
    cols: usize,
    /// rows × cols × dim, standardised.
    data: Vec<f32>,
}

#[derive(Debug, thiserror::Error)]
pub enum DistilError {
    #[error("no frame is at least {0}x{0} px")]
    NoFrames(usize),
    #[error("crop side {0} px: at least 59 and a multiple of 16 plus 0..15 that leaves whole cells")]
    Crop(usize),
    #[error(transparent)]
    Export(#[from] terrain_features::weights::WeightsError),
}

/// Distils `teacher` into the paper net on `frames` (and their mirror images), writes the
/// result to `out` in the classifier's weight format, and reports how well it fits.
pub fn distil<B: AutodiffBackend>(
    teacher: &dyn Backbone,
    frames: &[Frame],
    out: &Path,
    opt: &DistilOptions,
    device: &B::Device,
    mut progress: impl FnMut(&str, usize, usize, f64),
) -> Result<DistilReport, DistilError> {
    let t0 = std::time::Instant::now();
    let (cr, cc) = paper_grid(opt.crop_px, opt.crop_px);
    if cr == 0 {
        return Err(DistilError::Crop(opt.crop_px));
    }
    let frames: Vec<Frame> = frames
        .iter()
        .filter(|f| f.width >= opt.crop_px && f.height >= opt.crop_px)
        .flat_map(|f| [f.clone(), f.mirrored()])
        .collect();
    if frames.is_empty() {
        return Err(DistilError::NoFrames(opt.crop_px));
    }
    // The mean RGB of the frames: the student's only pre-processing, as in §3.1.1.
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    for f in &frames {
        for p in f.rgb.chunks_exact(3) {
            (0..3).for_each(|c| sum[c] += p[c] as f64);
        }
        n += f.width * f.height;
    }
    let mean_rgb = sum.map(|s| (s / n as f64) as f32);
    // Teacher features at every student cell centre of every frame.
    let dim = teacher.dim();
    let mut targets: Vec<Targets> = Vec::new();
    let mut v = Vec::new();
    for (k, f) in frames.iter().enumerate() {
        progress("teacher", k + 1, frames.len(), f64::NAN);
        let grid = teacher.features(&f.rgb, f.width, f.height);
        let (rows, cols) = paper_grid(f.width, f.height);
        let mut data = Vec::with_capacity(rows * cols * dim);
        // The teacher's mean over the student cell's 16 × 16 px around its centre (a 4 × 4
        // block of the teacher's stride-4 grid): what one stride-16 cell can stand for.
        let mut acc = vec![0.0f32; dim];
        for i in 0..rows {
            for j in 0..cols {
                acc.iter_mut().for_each(|a| *a = 0.0);
                for dy in 0..4 {
                    for dx in 0..4 {
                        grid.at_pixel(centre(j) - 6.0 + 4.0 * dx as f32, centre(i) - 6.0 + 4.0 * dy as f32, &mut v);
                        acc.iter_mut().zip(&v).for_each(|(a, x)| *a += x / 16.0);
                    }
                }
                data.extend_from_slice(&acc);
            }
        }
        targets.push(Targets { rows, cols, data });
    }
    // Standardised per channel, so each of the teacher's channels counts alike.
    let cells: usize = targets.iter().map(|t| t.rows * t.cols).sum();
    let mut mu = vec![0.0f64; dim];
    let mut sd = vec![0.0f64; dim];
    for t in &targets {
        for cell in t.data.chunks_exact(dim) {
            cell.iter().enumerate().for_each(|(c, &x)| mu[c] += x as f64);
        }
    }
    mu.iter_mut().for_each(|m| *m /= cells as f64);
    for t in &targets {
        for cell in t.data.chunks_exact(dim) {
            cell.iter().enumerate().for_each(|(c, &x)| sd[c] += (x as f64 - mu[c]).powi(2));
        }
    }
    sd.iter_mut().for_each(|s| *s = (*s / cells as f64).sqrt().max(1e-6));
    for t in &mut targets {
        for cell in t.data.chunks_exact_mut(dim) {
            cell.iter_mut().enumerate().for_each(|(c, x)| *x = ((*x as f64 - mu[c]) / sd[c]) as f32);
        }
    }

    B::seed(opt.seed);
    let mut student = Student {
        net: PaperNet::new(1, device),
        norm: BatchNormConfig::new(96).init(device),
        projection: LinearConfig::new(96, dim).init(device),
    };
    let mut adam = AdamConfig::new().init::<B, Student<B>>();
    let (mut first, mut last) = (f64::NAN, f64::NAN);
    let mut recent = Vec::new();
    for step in 0..opt.steps {
        let mut rng = Rng::keyed(opt.seed, &[0xD157, step as u64]);
        let mut imgs = Vec::with_capacity(opt.crops);
        let mut want = Vec::with_capacity(opt.crops * cr * cc * dim);
        for _ in 0..opt.crops {
            let k = rng.below(frames.len());
            let (f, t) = (&frames[k], &targets[k]);
            let a = rng.below(((f.height - opt.crop_px) / 16 + 1).min(t.rows - cr + 1));
            let b = rng.below(((f.width - opt.crop_px) / 16 + 1).min(t.cols - cc + 1));
            let mut crop = Vec::with_capacity(opt.crop_px * opt.crop_px * 3);
            for y in 16 * a..16 * a + opt.crop_px {
                let row = (y * f.width + 16 * b) * 3;
                crop.extend(f.rgb[row..row + opt.crop_px * 3].iter().map(|&p| p as f32));
            }
            imgs.push(crop);
            for i in a..a + cr {
                want.extend_from_slice(&t.data[(i * t.cols + b) * dim..(i * t.cols + b + cc) * dim]);
            }
        }
        let x = input::<B>(&imgs, opt.crop_px, opt.crop_px, mean_rgb, PIXEL_SCALE, device);
        let y = Tensor::<B, 2>::from_data(TensorData::new(want, [opt.crops * cr * cc, dim]), device);
        let f = student
            .norm
            .forward(student.net.features(x))
            .swap_dims(1, 2)
            .swap_dims(2, 3)
            .reshape([opt.crops * cr * cc, 96]);
        let loss = (student.projection.forward(f) - y).powi_scalar(2).mean();
        let l = loss.clone().into_scalar().elem::<f64>();
        let grads = GradientsParams::from_grads(loss.backward(), &student);
        student = adam.step(opt.learning_rate, student, grads);
        recent.push(l);
        if recent.len() > 20 {
            recent.remove(0);
        }
        let smooth = recent.iter().sum::<f64>() / recent.len() as f64;
        if step == 0 {
            first = l;
        }
        last = smooth;
        progress("student", step + 1, opt.steps, smooth);
    }
    let report = DistilReport {
        frames: frames.len(),
        steps: opt.steps,
        first_loss: first,
        last_loss: last,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let meta: BTreeMap<String, String> = [
        (
            "trained_by",
            "terrain_nav distil (paper conv layers reproducing an ImageNet backbone's features)".to_string(),
        ),
        ("teacher", teacher.name().to_string()),
        ("teacher_weights_sha256", teacher.weights_sha256().to_string()),
        ("frames", format!("{} (with mirror images)", frames.len())),
        ("steps", format!("{} of {} crops of {} px, Adam lr {}", opt.steps, opt.crops, opt.crop_px, opt.learning_rate)),
        ("final_mse_standardised", format!("{last:.4}")),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    crate::export::export(&student.net, mean_rgb, PIXEL_SCALE, out, &meta)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_grid_matches_the_runtime_backbone() {
        // §3.1: a 119 × 119 patch gives 5 × 5 cells; 59 × 59 one; the runtime's 640 × 480.
        assert_eq!(super::paper_grid(119, 119), (5, 5));
        assert_eq!(super::paper_grid(59, 59), (1, 1));
        assert_eq!(super::paper_grid(640, 480), (27, 37));
        assert_eq!(super::paper_grid(192, 192), (9, 9));
    }
}
