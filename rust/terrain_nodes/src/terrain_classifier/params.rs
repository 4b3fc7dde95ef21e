//! The classifier's parameters: declared once (default, unit, range, doc) and read once at
//! start-up; the names in [`TUNABLE`] may change while it runs.

use terrain_gpu::ComputeChoice;
use terrain_learn::self_labels::SelfLabelParams;
use terrain_ros::params::Params;

#[derive(Debug, Clone, PartialEq)]
pub struct ClassifierParams {
    pub model_path: String,
    pub backbone: String,
    pub backbone_weights: String,
    pub min_confidence: f64,
    /// Novelty above which a pixel is untaught; 0: the model's own calibrated threshold.
    pub untaught_novelty: f64,
    /// Worker threads for features and labels on the CPU path (0: one per core).
    pub threads: usize,
    /// Camera frames that may wait while one is labelled [frames]; past it the oldest waiting
    /// is dropped (1: the newest frame always wins).
    pub image_queue: usize,
    /// Where features and labels are computed: cpu, gpu or auto.
    pub device: ComputeChoice,
    /// Stereo self-labels, if on.
    pub self_labels: Option<SelfLabelParams>,
    pub self_label_every: usize,
}

/// Parameters tunable while the node runs (dynamic_reconfigure): when a pixel is unsure or
/// untaught.
pub const TUNABLE: &[&str] = &["min_confidence", "untaught_novelty"];

impl ClassifierParams {
    pub fn read(p: &mut Params) -> Self {
        ClassifierParams {
            model_path: p.string("model_path", "", "model file to start with; empty or \"none\" (roslaunch drops an empty arg:= on its command line): wait for a push on ~model"),
            backbone: p.string("backbone", "efficientnet-lite0", &format!("feature extractor ({}; name/n: on the frame shrunk n times, e.g. efficientnet-lite0/2)", terrain_features::backbone::names())),
            backbone_weights: p.string("backbone_weights", "", "backbone weights (.safetensors); empty: the shipped ones"),
            min_confidence: p.f64("min_confidence", 0.0, "label 0 (unsure) where the winning class is less probable than this [0..1]", (0.0, 1.0)),
            untaught_novelty: p.f64("untaught_novelty", 0.0, "label 255 (untaught; cost image 254) where novelty exceeds this (1 = as far from the taught features as the strokes go); 0: the model's own threshold, calibrated on the frames it was taught on", (0.0, 1e9)),
            threads: p.i64("threads", 0, "worker threads for labelling (0: one per core); fewer leave cores to stereo on a small computer", (0, 256)) as usize,
            image_queue: p.i64("image_queue", 1, "camera frames that may wait while one is labelled; past it the oldest waiting is dropped (1: the newest frame always wins; 2 lets a slow frame be made up at up to a frame's more latency) [frames]", (1, 10)) as usize,
            device: {
                let d = p.string("device", "auto", "where to label: cpu, gpu (any wgpu adapter; an error without one) or auto (a hardware GPU if there is one, else the CPU)");
                d.parse().unwrap_or_else(|e| {
                    p.invalid(format!("~device {e}"));
                    ComputeChoice::Cpu
                })
            },
            self_labels: {
                let on = p.bool("self_labels", false, "also train online from stereo self-labels (human teaching keeps precedence)");
                let d = SelfLabelParams::default();
                let s = SelfLabelParams {
                    obstacle_above_m: p.f64("self_label_obstacle_above_m", d.obstacle_above_m as f64, "stereo points this far above the ground self-label obstacle: well above the override height [m]", (0.05, 5.0)) as f32,
                    flat_below_m: p.f64("self_label_flat_below_m", d.flat_below_m as f64, "stereo points within this of the ground self-label drivable [m]", (0.001, 0.5)) as f32,
                    max_range_m: p.f64("self_label_max_range_m", d.max_range_m as f64, "only stereo points nearer than this self-label: well observed [m]", (0.5, 50.0)) as f32,
                    ..d
                };
                on.then_some(s)
            },
            self_label_every: p.i64("self_label_every", 10, "retrain from self-labels every this many self-labelled frames", (1, 10_000)) as usize,
        }
    }
}
