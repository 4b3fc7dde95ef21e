//! Which path labels: `cpu`, `gpu` or `auto`, and the fall-back from GPU to CPU. The paths give
//! the same answers (tests/agreement.rs), so falling back changes speed, never labels.

use crate::context::{is_hardware, Gpu, GpuError};
use crate::dense::GpuDense;
use std::str::FromStr;
use terrain_features::backbone::Backbone;
use terrain_learn::classify::{classify, Abstain, LabelImage};
use terrain_learn::model::Model;
use terrain_learn::{FrameFeatures, Recipe};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ComputeChoice {
    /// The CPU path (rayon, sgemm) always.
    Cpu,
    /// A GPU adapter, any (a software one such as lavapipe too): an error when there is none.
    Gpu,
    /// A hardware GPU when there is one, else the CPU path. A software adapter (lavapipe,
    /// llvmpipe) is passed over: on the same cores the CPU path is faster.
    Auto,
}

impl FromStr for ComputeChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cpu" => Ok(ComputeChoice::Cpu),
            "gpu" => Ok(ComputeChoice::Gpu),
            "auto" => Ok(ComputeChoice::Auto),
            other => Err(format!("{other:?}: expected cpu, gpu or auto")),
        }
    }
}

/// Labels frames on the chosen path; after a GPU failure (device lost, out of memory) it says
/// so once and stays on the CPU path. What the GPU path does not support (a model of more
/// classes than it takes, a frame smaller than a cell) goes to the CPU frame by frame, said once
/// while it lasts, and the GPU takes the next frame it can.
pub struct DenseLabeller {
    backbone: Box<dyn Backbone>,
    gpu: Option<GpuDense>,
    /// The last "not supported" said, so a run of such frames is said once.
    unsupported: Option<String>,
}

/// One frame's result.
pub struct Labelled {
    pub labels: LabelImage,
    /// The frame as the model's recipe describes it (the feature grid with it), when asked for.
    pub frame: Option<FrameFeatures>,
    /// Set on the frame where the GPU failed and the CPU path took over for good, or where a
    /// run of frames the GPU path does not support began: why.
    pub fell_back: Option<String>,
}

impl DenseLabeller {
    /// The labeller, and the line to log saying which path runs and why.
    pub fn new(
        backbone: Box<dyn Backbone>,
        choice: ComputeChoice,
        backends: wgpu::Backends,
    ) -> Result<(DenseLabeller, String), GpuError> {
        if choice == ComputeChoice::Cpu {
            return Ok((
                DenseLabeller { backbone, gpu: None, unsupported: None },
                "labelling on the CPU (device cpu)".into(),
            ));
        }
        let opened = Gpu::new(backends).and_then(|gpu| {
            if choice == ComputeChoice::Auto && !is_hardware(gpu.adapter()) {
                return Err(GpuError::Unsupported(format!("{} is a software adapter", gpu.describe())));
            }
            let what = gpu.describe();
            Ok((GpuDense::new(gpu, backbone.as_ref())?, what))
        });
        match (opened, choice) {
            (Ok((dense, what)), _) => Ok((
                DenseLabeller { backbone, gpu: Some(dense), unsupported: None },
                format!("labelling on the GPU: {what}"),
            )),
            (Err(e), ComputeChoice::Auto) => Ok((
                DenseLabeller { backbone, gpu: None, unsupported: None },
                format!("labelling on the CPU (device auto: {e})"),
            )),
            (Err(e), _) => Err(e),
        }
    }

    pub fn backbone(&self) -> &dyn Backbone {
        self.backbone.as_ref()
    }

    pub fn on_gpu(&self) -> bool {
        self.gpu.is_some()
    }

    /// For tests of the fall-back: the GPU this labeller runs on, if any.
    pub fn gpu(&self) -> Option<&Gpu> {
        self.gpu.as_ref().map(|g| g.gpu())
    }

    /// Labels one frame. The CPU path runs in the caller's rayon pool. For the regions recipe
    /// the GPU computes the backbone's features and the CPU the rest (segments, head,
    /// smoothing: a few milliseconds), so both paths share that code and its labels.
    pub fn label(
        &mut self,
        model: &Model,
        rgb: &[u8],
        width: usize,
        height: usize,
        abstain: Abstain,
        with_frame: bool,
    ) -> Labelled {
        let mut fell_back = None;
        if let Some(gpu) = self.gpu.as_mut() {
            let done = match model.recipe {
                Recipe::Pixels => gpu.classify(model, rgb, width, height, abstain, with_frame).map(|(labels, grid)| {
                    (labels, grid.map(|g| FrameFeatures::new(&model.recipe, g, rgb, width, height)))
                }),
                Recipe::Regions(_) => gpu.features(rgb, width, height).map(|grid| {
                    let frame = FrameFeatures::new(&model.recipe, grid, rgb, width, height);
                    (classify(model, &frame, abstain), Some(frame))
                }),
            };
            match done {
                Ok((labels, frame)) => {
                    self.unsupported = None;
                    return Labelled { labels, frame: frame.filter(|_| with_frame), fell_back };
                }
                Err(GpuError::Unsupported(why)) => {
                    let line = format!("the GPU path does not support {why}; labelling such frames on the CPU");
                    if self.unsupported.as_deref() != Some(line.as_str()) {
                        fell_back = Some(line.clone());
                        self.unsupported = Some(line);
                    }
                }
                Err(e) => {
                    fell_back = Some(format!("{e}; labelling on the CPU from now on"));
                    self.gpu = None;
                }
            }
        }
        let frame = FrameFeatures::describe(self.backbone.as_ref(), &model.recipe, rgb, width, height);
        let labels = classify(model, &frame, abstain);
        Labelled { labels, frame: with_frame.then_some(frame), fell_back }
    }
}
