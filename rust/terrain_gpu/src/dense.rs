//! Dense classification on the GPU: the frame uploaded once, backbone, head and per-pixel
//! labels in one pass, the result downloaded once. Pipelines, weights and each frame size's
//! buffers are created once and reused; the head is re-uploaded only when the model changes.

use crate::context::{Gpu, GpuError, Kernel, Step};
use crate::net::{GpuNet, NetPlan};
use terrain_features::backbone::{Backbone, FeatureGrid};
use terrain_learn::classify::{Abstain, LabelImage};
use terrain_learn::model::Model;
use terrain_learn::novelty::Novelty;
use terrain_learn::Head;

/// The head's parameters on the device.
struct HeadOnGpu {
    head: Head,
    novelty: Novelty,
    mean: wgpu::Buffer,
    std: wgpu::Buffer,
    /// dim × (k + m): the head's weights, then the prototypes, one column each (the GEMM's
    /// right-hand side), and the GEMM's bias: the head's, then zeros.
    columns: wgpu::Buffer,
    column_bias: wgpu::Buffer,
    /// |p|² per prototype.
    prototype_norms: wgpu::Buffer,
    classes: wgpu::Buffer,
}

/// A frame size's head and pixel dispatches for the uploaded head.
struct LabelPlan {
    head_steps: Vec<Step>,
    /// The pixel planes: label, confidence, novelty, a probability per class.
    pixels: wgpu::Buffer,
    pixel_floats: usize,
    /// The pixel planes, then (when asked for) the features.
    staging: wgpu::Buffer,
    /// Abstention thresholds the pixel step was recorded with.
    abstain: (u32, u32),
    pixel_step: Step,
}

struct FramePlan {
    width: usize,
    height: usize,
    net: NetPlan,
    labels: Option<LabelPlan>,
    /// The features alone.
    staging: wgpu::Buffer,
}

pub struct GpuDense {
    gpu: Gpu,
    net: GpuNet,
    dim: usize,
    plan: Option<FramePlan>,
    head: Option<HeadOnGpu>,
}

/// Classes a model may have on the GPU path (far beyond any taught model; more falls back to
/// the CPU path, which has no limit).
pub const MAX_CLASSES: usize = 64;

impl GpuDense {
    pub fn new(gpu: Gpu, backbone: &dyn Backbone) -> Result<GpuDense, GpuError> {
        let net = GpuNet::upload(&gpu, backbone)?;
        gpu.check()?;
        Ok(GpuDense { gpu, net, dim: backbone.dim(), plan: None, head: None })
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    fn frame_plan(&mut self, width: usize, height: usize) -> &mut FramePlan {
        if self.plan.as_ref().is_none_or(|p| (p.width, p.height) != (width, height)) {
            let net = self.net.plan(&self.gpu, width, height);
            let staging = self.gpu.staging(net.features.len() as u64 * 4);
            self.plan = Some(FramePlan { width, height, net, labels: None, staging });
        }
        self.plan.as_mut().unwrap()
    }

    fn grid(&self, plan: &FramePlan, data: Vec<f32>) -> FeatureGrid {
        let f = &plan.net.features;
        FeatureGrid { rows: f.h, cols: f.w, dim: f.c, stride: plan.net.stride, offset: plan.net.offset, data }
    }

    /// Dense features of an interleaved RGB frame, as `Backbone::features` gives them.
    pub fn features(&mut self, rgb: &[u8], width: usize, height: usize) -> Result<FeatureGrid, GpuError> {
        check_frame(rgb, width, height)?;
        self.frame_plan(width, height);
        let plan = self.plan.as_ref().unwrap();
        let steps: Vec<&Step> = plan.net.steps.iter().collect();
        let bytes = plan.net.features.len() as u64 * 4;
        let data = self.gpu.run(&plan.net.frame, rgb, &steps, &[(&plan.net.features.buf, bytes)], &plan.staging)?;
        Ok(self.grid(plan, data))
    }

    /// Where one frame's time goes on this device, per kernel [ms] (after `classify` has run
    /// once at this size with this model).
    pub fn profile(&self, rgb: &[u8]) -> Vec<(crate::context::Kernel, f64)> {
        let Some(plan) = self.plan.as_ref() else { return Vec::new() };
        let mut steps: Vec<&Step> = plan.net.steps.iter().collect();
        if let Some(l) = plan.labels.as_ref() {
            steps.extend(&l.head_steps);
            steps.push(&l.pixel_step);
        }
        self.gpu.profile(&plan.net.frame, rgb, &steps)
    }

    fn upload_head(&mut self, model: &Model) -> Result<(), GpuError> {
        if self.head.as_ref().is_some_and(|h| h.head == model.head && h.novelty == model.novelty) {
            return Ok(());
        }
        let (h, nov) = (&model.head, &model.novelty);
        let k = h.classes.len();
        if k == 0 || k > MAX_CLASSES {
            return Err(GpuError::Unsupported(format!(
                "a model of {k} classes (the GPU path takes 1..={MAX_CLASSES})"
            )));
        }
        if h.dim() != self.dim || nov.prototypes.iter().any(|p| p.len() != self.dim) {
            return Err(GpuError::Unsupported(format!(
                "a head of dimension {} on {}-dimensional features",
                h.dim(),
                self.dim
            )));
        }
        let m = nov.prototypes.len();
        let mut columns = vec![0.0f32; self.dim * (k + m)];
        for j in 0..self.dim {
            let row = &mut columns[j * (k + m)..(j + 1) * (k + m)];
            for (c, w) in h.weights.iter().enumerate() {
                row[c] = w[j];
            }
            for (q, proto) in nov.prototypes.iter().enumerate() {
                row[k + q] = proto[j];
            }
        }
        let column_bias: Vec<f32> = h.bias.iter().copied().chain(std::iter::repeat_n(0.0, m)).collect();
        let norms: Vec<f32> = nov.prototypes.iter().map(|q| q.iter().map(|v| v * v).sum::<f32>()).collect();
        let classes: Vec<u32> = h.classes.iter().map(|&c| c as u32).collect();
        let g = &self.gpu;
        self.head = Some(HeadOnGpu {
            head: h.clone(),
            novelty: nov.clone(),
            mean: g.floats("mean", &h.mean),
            std: g.floats("std", &h.std),
            columns: g.floats("head columns", &columns),
            column_bias: g.floats("head bias", &column_bias),
            prototype_norms: g.floats("prototype norms", &norms),
            classes: g.words("classes", &classes),
        });
        if let Some(p) = self.plan.as_mut() {
            p.labels = None;
        }
        Ok(())
    }

    /// Per-pixel labels exactly as `terrain_learn::classify` gives them on the CPU path, and
    /// with `with_features` the feature grid too (in the same download).
    pub fn classify(
        &mut self,
        model: &Model,
        rgb: &[u8],
        width: usize,
        height: usize,
        abstain: Abstain,
        with_features: bool,
    ) -> Result<(LabelImage, Option<FeatureGrid>), GpuError> {
        check_frame(rgb, width, height)?;
        self.upload_head(model)?;
        self.frame_plan(width, height);
        let gpu = &self.gpu;
        let head = self.head.as_ref().expect("uploaded above");
        let plan = self.plan.as_mut().unwrap();
        let (k, m) = (head.head.classes.len(), head.novelty.prototypes.len());
        let f = &plan.net.features;
        let (rows, cols, dim) = (f.h, f.w, f.c);
        if rows == 0 || cols == 0 {
            return Err(GpuError::Unsupported(format!("a {width}x{height} frame: smaller than one feature cell")));
        }
        let wanted = (abstain.min_confidence.to_bits(), abstain.max_novelty.to_bits());
        if plan.labels.as_ref().is_none_or(|l| l.abstain != wanted) {
            let cells = (rows * cols) as u32;
            let z = gpu.storage("standardised", f.len() as u64 * 4);
            let scores = gpu.storage("scores", cells as u64 * (k + m) as u64 * 4);
            let cells_buf = gpu.storage("cells", cells as u64 * (k as u64 + 1) * 4);
            let gemm = [cells, dim as u32, (k + m) as u32, 0, 0];
            let head_steps = vec![
                gpu.step(
                    Kernel::Standardise,
                    &[f.len() as u32, dim as u32],
                    &[&f.buf, &head.mean, &head.std, &z],
                    f.len() as u64,
                ),
                // The pointwise kernel's GEMM; its residual binding is unread (residual 0).
                gpu.step(
                    Kernel::Pointwise,
                    &gemm,
                    &[&z, &head.columns, &head.column_bias, &z, &scores],
                    ((k + m) as u64).div_ceil(4) * (cells as u64).div_ceil(4),
                ),
                gpu.step(
                    Kernel::Head,
                    &[cells, dim as u32, k as u32, m as u32, head.novelty.scale.to_bits()],
                    &[&z, &scores, &head.prototype_norms, &cells_buf],
                    cells as u64,
                ),
            ];
            let n = width * height;
            let pixel_floats = n * (3 + k);
            let pixels = gpu.storage("pixels", pixel_floats as u64 * 4);
            // Room for all one frame downloads: the pixel planes, then the features.
            let staging = gpu.staging((pixel_floats + f.len()) as u64 * 4);
            let b = |v: f32| v.to_bits();
            let params = [
                width as u32,
                height as u32,
                rows as u32,
                cols as u32,
                k as u32,
                b(plan.net.stride as f32),
                b(plan.net.offset),
                wanted.0,
                wanted.1,
            ];
            let pixel_step = gpu.step(Kernel::Pixels, &params, &[&cells_buf, &head.classes, &pixels], n as u64);
            plan.labels = Some(LabelPlan { head_steps, pixels, pixel_floats, staging, abstain: wanted, pixel_step });
        }
        let plan = self.plan.as_ref().unwrap();
        let labels = plan.labels.as_ref().unwrap();
        let mut steps: Vec<&Step> = plan.net.steps.iter().chain(&labels.head_steps).collect();
        steps.push(&labels.pixel_step);
        let n = width * height;
        let mut results = vec![(&labels.pixels, labels.pixel_floats as u64 * 4)];
        if with_features {
            results.push((&plan.net.features.buf, plan.net.features.len() as u64 * 4));
        }
        let mut data = self.gpu.run(&plan.net.frame, rgb, &steps, &results, &labels.staging)?;
        let features = with_features.then(|| self.grid(plan, data.split_off(labels.pixel_floats)));
        let plane = |i: usize| data[i * n..(i + 1) * n].to_vec();
        let image = LabelImage {
            width,
            height,
            label: data[..n].iter().map(|&v| v as u8).collect(),
            confidence: plane(1),
            novelty: plane(2),
            probabilities: (0..k).map(|c| plane(3 + c)).collect(),
        };
        Ok((image, features))
    }
}

fn check_frame(rgb: &[u8], width: usize, height: usize) -> Result<(), GpuError> {
    if rgb.len() != width * height * 3 || width == 0 || height == 0 {
        return Err(GpuError::Unsupported(format!("{} bytes for a {width}x{height} RGB frame", rgb.len())));
    }
    Ok(())
}
