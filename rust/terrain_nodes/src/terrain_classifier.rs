//! Terrain classifier: labels every pixel of the camera's images with the pushed model — class
//! ids, confidence, novelty and the red/green overlay — and swaps models without a restart.
//!
//! Model push (the paper trains on the operator's laptop and uploads to the robot): publish a
//! model file's JSON on `~model` (`std_msgs/String`). A model that does not parse, does not
//! validate, or was trained on another backbone is rejected with an ERROR and the running model
//! is kept. `~model_info` (latched) always says which model runs: the acknowledgement.
//!
//! Stereo self-labels (`~self_labels`, off by default): with the labelled cloud and the camera
//! info subscribed, stereo points well above the override height teach "obstacle" and flat
//! near ground "drivable" wherever the pushed (human-taught) model is not sure, and every
//! `~self_label_every` frames the classifier retrains from the human model on those plus the
//! human model's own sure labels, so it labels terrain stereo cannot reach while human teaching
//! keeps precedence (see `terrain_learn::self_labels`). A new push starts over from it.

use crate::report::{kv, publish_or_log, LogOnChange, Reporter};
use crate::run::{retune_by, Started};
use crate::stamp_sync::Recent;
use std::time::Instant;
use terrain_core::cost::NO_COST_PIXEL;
use terrain_core::PinholeCamera;
use terrain_features::backbone;
use terrain_features::weights::sha256_hex;
use terrain_gpu::{Backends, ComputeChoice, DenseLabeller};
use terrain_learn::classify::{classify, overlay, Abstain, UNKNOWN as UNKNOWN_ID};
use terrain_learn::model::Model;
use terrain_learn::self_labels::{SelfLabelParams, SelfTraining};
use terrain_learn::{FrameFeatures, LabelImage};
use terrain_ros::bus::Level;
use terrain_ros::convert::{camera_from_info, image_msg, labelled_from_msg, rgb_from_image};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::sensor_msgs::Image;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, PointCloud2};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::params::Params;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// Input: the rectified left colour image (remap to e.g. `/stereo/left/image_rect_color`).
pub const TOPIC_IMAGE: &str = "image";
/// Smallest frame side the classifier labels [px]: below it a downscaled backbone has no
/// pixels left and superpixels nothing to segment.
pub const MIN_FRAME_PX: usize = 16;
/// Model push: a model file's JSON.
pub const TOPIC_MODEL: &str = "~model";
/// Latched: the running model's version (sha256 of the bytes loaded or pushed: push_model's
/// nonce makes each push's its own), backbone and classes.
pub const TOPIC_MODEL_INFO: &str = "~model_info";
/// mono8 class id per pixel (0 = unknown).
pub const TOPIC_LABELS: &str = "~labels";
/// mono8: per-pixel traversal cost 0..=100 (costmap_2d scale, from the class costs), or
/// [`terrain_core::cost::NO_COST_PIXEL`] where the model abstains: what the cost map fuses.
pub const TOPIC_COST: &str = "~cost";
/// rgb8: the input tinted green (free), red (costly), grey (unknown).
pub const TOPIC_OVERLAY: &str = "~overlay";
/// 32FC1: probability of the chosen class; novelty (1 = as far from the strokes as they are from each other).
pub const TOPIC_CONFIDENCE: &str = "~confidence";
pub const TOPIC_NOVELTY: &str = "~novelty";
/// Self-labels only: the stereo ground node's labelled cloud and the left camera's info.
pub const TOPIC_LABELLED: &str = "labelled_cloud";
pub const TOPIC_CAMERA_INFO: &str = "camera_info";

#[derive(Debug, Clone, PartialEq)]
pub struct ClassifierParams {
    pub model_path: String,
    pub backbone: String,
    pub backbone_weights: String,
    pub min_confidence: f64,
    pub max_novelty: f64,
    /// Worker threads for features and labels on the CPU path (0: one per core).
    pub threads: usize,
    /// Where features and labels are computed: cpu, gpu or auto.
    pub device: ComputeChoice,
    /// Stereo self-labels, if on.
    pub self_labels: Option<SelfLabelParams>,
    pub self_label_every: usize,
}

/// Parameters tunable while the node runs (dynamic_reconfigure): when a pixel is left unknown.
pub const TUNABLE: &[&str] = &["min_confidence", "max_novelty"];

impl ClassifierParams {
    pub fn read(p: &mut Params) -> Self {
        ClassifierParams {
            model_path: p.string("model_path", "", "model file to start with; empty or \"none\" (roslaunch drops an empty arg:= on its command line): wait for a push on ~model"),
            backbone: p.string("backbone", "efficientnet-lite0", "feature extractor (efficientnet-lite0, paper; name/n: on the frame shrunk n times, e.g. efficientnet-lite0/2)"),
            backbone_weights: p.string("backbone_weights", "", "backbone weights (.safetensors); empty: the shipped ones"),
            min_confidence: p.f64("min_confidence", 0.0, "label 0 (unknown) where the winning class is less probable than this [0..1]", (0.0, 1.0)),
            max_novelty: p.f64("max_novelty", 1e9, "label 0 (unknown) where novelty exceeds this (1 = typical distance between labelled pixels)", (0.0, 1e9)),
            threads: p.i64("threads", 0, "worker threads for labelling (0: one per core); fewer leave cores to stereo on a small computer", (0, 256)) as usize,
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

struct Running {
    model: Model,
    version: String,
    /// Cost image value per class id: the class's cost (0–100), NO_COST_PIXEL for unknown.
    class_cost: [u8; 256],
}

impl Running {
    fn new(model: Model, version: String) -> Running {
        let class_cost = std::array::from_fn(|id| model.class(id as u8).map_or(NO_COST_PIXEL, |c| c.cost.min(100)));
        Running { model, version, class_cost }
    }
}

/// Self-labelling state: the human model's trainer, the camera, recent clouds, and the latest
/// frame's features waiting for its cloud.
struct SelfLabelling {
    training: Option<SelfTraining>,
    human_version: String,
    camera: Option<PinholeCamera>,
    /// The last few labelled clouds (points, heights [m]), for the pending frame of their stamp.
    clouds: Recent<rosrust::Time, (Vec<[f32; 3]>, Vec<f32>)>,
    pending: Option<(rosrust::Time, FrameFeatures, LabelImage)>,
    frames: usize,
}

/// Labelled clouds kept for a frame whose features wait for the cloud of their stamp.
const SELF_LABEL_CLOUDS: usize = 4;

impl SelfLabelling {
    fn new() -> Self {
        SelfLabelling {
            training: None,
            human_version: String::new(),
            camera: None,
            clouds: Recent::new(SELF_LABEL_CLOUDS),
            pending: None,
            frames: 0,
        }
    }
}

struct Classifier {
    params: ClassifierParams,
    pool: rayon::ThreadPool,
    labeller: DenseLabeller,
    /// Which path labels ("labelling on the GPU: …"), said on `~model_info` and in the status.
    path: String,
    running: Option<Running>,
    labels: Box<dyn Publisher<Image>>,
    cost: Box<dyn Publisher<Image>>,
    overlay: Box<dyn Publisher<Image>>,
    confidence: Box<dyn Publisher<Image>>,
    novelty: Box<dyn Publisher<Image>>,
    info: Box<dyn Publisher<RosString>>,
    reporter: Reporter,
    /// A stream of bad images or clouds is logged once per kind of fault.
    input_errors: LogOnChange,
    selfl: SelfLabelling,
}

fn floats(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl Classifier {
    fn load(&mut self, bytes: &[u8], origin: &str) -> Result<String, String> {
        let model = Model::from_bytes(bytes, origin).map_err(|e| e.to_string())?;
        model.check_backbone(self.labeller.backbone()).map_err(|e| e.to_string())?;
        let version = sha256_hex(bytes)[..16].to_string();
        let classes: Vec<String> = model.classes.iter().map(|c| format!("{}:{}:{}", c.id, c.name, c.cost)).collect();
        let info = format!(
            "model {version} backbone {} classes {} trained on {} pixels; {}",
            model.backbone.name,
            classes.join(","),
            model.trained_pixels,
            self.path
        );
        if let Err(e) = self.info.publish(RosString { data: info.clone() }) {
            return Err(e.to_string());
        }
        if let Some(p) = self.params.self_labels {
            // A (new) human model: self-training starts over from it.
            self.selfl.training = SelfTraining::new(model.clone(), p);
            self.selfl.human_version = version.clone();
            self.selfl.frames = 0;
            self.selfl.pending = None;
        }
        self.running = Some(Running::new(model, version));
        Ok(info)
    }

    fn on_camera_info<B: Bus>(&mut self, bus: &B, msg: CameraInfo) {
        match camera_from_info(&msg) {
            Ok(c) => self.selfl.camera = Some(c),
            Err(e) => self.input_errors.log(bus, Level::Error, format!("self-labels: bad camera_info: {e}")),
        }
    }

    fn on_cloud<B: Bus>(&mut self, bus: &B, msg: PointCloud2) {
        match labelled_from_msg(&msg) {
            Ok((cloud, heights)) => {
                let points = cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
                self.selfl.clouds.push(msg.header.stamp, (points, heights));
                self.self_label(bus);
            }
            Err(e) => self.input_errors.log(bus, Level::Error, format!("self-labels: dropping labelled cloud: {e}")),
        }
    }

    /// Learns from the pending frame once its own cloud is here; retrains every n frames.
    fn self_label<B: Bus>(&mut self, bus: &B) {
        let sl = &mut self.selfl;
        let (Some(training), Some(camera), Some((stamp, _, _))) =
            (sl.training.as_mut(), sl.camera, sl.pending.as_ref())
        else {
            return;
        };
        let Some((pts, hs)) = sl.clouds.get(*stamp) else { return };
        let (_, frame, human) = sl.pending.take().unwrap();
        if (camera.width as usize, camera.height as usize) != (human.width, human.height) {
            bus.log(
                Level::Error,
                &format!(
                    "self-labels: camera_info is {}x{} but images are {}x{}",
                    camera.width, camera.height, human.width, human.height
                ),
            );
            return;
        }
        training.add_frame(&frame, &human, &camera, pts, hs);
        sl.frames += 1;
        if !sl.frames.is_multiple_of(self.params.self_label_every) || training.self_samples() == 0 {
            return;
        }
        match training.retrain(self.labeller.backbone()) {
            Ok(model) => {
                let version = format!("{}+self{}", sl.human_version, training.retrains);
                let info = format!(
                    "model {version} backbone {} trained on {} pixels: human model {} plus {} stereo self-labels ({} deferred to human teaching)",
                    model.backbone.name, model.trained_pixels, sl.human_version, training.self_samples(), training.deferred
                );
                publish_or_log(bus, self.info.as_ref(), RosString { data: info.clone() });
                bus.log(Level::Info, &format!("now running {info}"));
                self.running = Some(Running::new(model, version));
            }
            Err(e) => bus.log(Level::Warn, &format!("self-labels: retraining failed, keeping the model: {e}")),
        }
    }

    fn on_model<B: Bus>(&mut self, bus: &B, msg: RosString) {
        let now = rosrust::Time::default();
        match self.load(msg.data.as_bytes(), "pushed model") {
            Ok(info) => {
                bus.log(Level::Info, &format!("now running {info}"));
                self.reporter.report(bus, now, "", DiagnosticStatus::OK, &format!("loaded {info}"), vec![]);
            }
            Err(e) => {
                // Named by the digest of what came, as an acknowledgement is: push_model waits
                // for the verdict on its own push, not an old one.
                let pushed = &sha256_hex(msg.data.as_bytes())[..16];
                let keep = self
                    .running
                    .as_ref()
                    .map_or("no model yet".to_string(), |r| format!("keeping model {}", r.version));
                bus.log(Level::Error, &format!("rejected pushed model {pushed}: {e}; {keep}"));
                self.reporter.report(
                    bus,
                    now,
                    "",
                    DiagnosticStatus::ERROR,
                    &format!("rejected pushed model {pushed}: {e}; {keep}"),
                    vec![],
                );
            }
        }
    }

    fn on_image<B: Bus>(&mut self, bus: &B, msg: Image) {
        let (stamp, frame) = (msg.header.stamp, msg.header.frame_id.clone());
        let Some(running) = &self.running else {
            self.reporter.report(bus, stamp, &frame, DiagnosticStatus::WARN, "no model: push one on ~model", vec![]);
            return;
        };
        let checked = rgb_from_image(&msg).map_err(|e| e.to_string()).and_then(|(w, h, rgb)| {
            if w < MIN_FRAME_PX || h < MIN_FRAME_PX {
                Err(format!(
                    "image {w}x{h} is smaller than the {MIN_FRAME_PX}x{MIN_FRAME_PX} pixels the classifier labels"
                ))
            } else {
                Ok((w, h, rgb))
            }
        });
        let (w, h, rgb) = match checked {
            Ok(x) => x,
            Err(e) => {
                self.input_errors.log(bus, Level::Error, format!("dropping image: {e}"));
                self.reporter.report(bus, stamp, &frame, DiagnosticStatus::ERROR, &format!("bad image: {e}"), vec![]);
                return;
            }
        };
        let t0 = Instant::now();
        let abstain =
            Abstain { min_confidence: self.params.min_confidence as f32, max_novelty: self.params.max_novelty as f32 };
        // Self-labelling learns from this frame's features: only then do they come down.
        let with_frame = self.selfl.training.is_some();
        let labeller = &mut self.labeller;
        let done = self.pool.install(|| labeller.label(&running.model, &rgb, w, h, abstain, with_frame));
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        if let Some(why) = &done.fell_back {
            bus.log(Level::Error, why);
            if !self.labeller.on_gpu() {
                self.path = format!("labelling on the CPU (the GPU failed: {why})");
            }
        }
        let labels = done.labels;
        if let (Some(training), Some(frame)) = (&self.selfl.training, done.frame) {
            // Precedence is judged by the human model itself, not by its self-trained successor.
            let human = if running.version == self.selfl.human_version {
                labels.clone()
            } else {
                classify(&training.human, &frame, Abstain::default())
            };
            self.selfl.pending = Some((stamp, frame, human));
        }
        let tinted = overlay(&rgb, &labels, &running.model);
        let hd = msg.header.clone();
        let unknown = labels.label.iter().filter(|&&l| l == UNKNOWN_ID).count();
        let cost = labels
            .label
            .iter()
            .map(|&id| if id == UNKNOWN_ID { NO_COST_PIXEL } else { running.class_cost[id as usize] })
            .collect();
        let results = [
            self.cost.publish(image_msg(hd.clone(), w, h, "mono8", cost)),
            self.labels.publish(image_msg(hd.clone(), w, h, "mono8", labels.label)),
            self.overlay.publish(image_msg(hd.clone(), w, h, "rgb8", tinted)),
            self.confidence.publish(image_msg(hd.clone(), w, h, "32FC1", floats(&labels.confidence))),
            self.novelty.publish(image_msg(hd, w, h, "32FC1", floats(&labels.novelty))),
        ];
        for e in results.into_iter().filter_map(Result::err) {
            bus.log(Level::Warn, &e.to_string());
        }
        let version = running.version.clone();
        let message = format!("labelled {w}x{h} in {ms:.0} ms with model {version}");
        let device = if self.labeller.on_gpu() { "gpu" } else { "cpu" };
        self.reporter.report(
            bus,
            stamp,
            &frame,
            DiagnosticStatus::OK,
            &message,
            vec![
                kv("model", &version),
                kv("latency_ms", format!("{ms:.1}")),
                kv("unknown_pixels", unknown),
                kv("device", device),
            ],
        );
        self.self_label(bus);
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("backbone: {0}")]
    Backbone(#[from] terrain_features::backbone::BackboneError),
    #[error("~threads: {0}")]
    Threads(String),
    #[error("~device gpu: {0}")]
    Gpu(#[from] terrain_gpu::GpuError),
}

/// Wires the classifier to `bus`; keep the returned subscriptions alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: ClassifierParams) -> Result<Vec<Subscription>, StartError> {
    start_tunable(bus, params).map(|s| s.subscriptions)
}

/// As [`start`], with the way new [`TUNABLE`] values reach the node: the next frame uses them.
pub fn start_tunable<B: Bus>(bus: &B, params: ClassifierParams) -> Result<Started<ClassifierParams>, StartError> {
    let weights = if params.backbone_weights.is_empty() {
        backbone::default_weights_for(&params.backbone)
    } else {
        params.backbone_weights.clone().into()
    };
    let backbone = backbone::by_name(&params.backbone, &weights)?;
    let (labeller, path) = DenseLabeller::new(backbone, params.device, Backends::PRIMARY)?;
    bus.log(Level::Info, &path);
    let mut node = Classifier {
        labeller,
        path,
        running: None,
        labels: bus.publisher(TOPIC_LABELS, 1, false)?,
        cost: bus.publisher(TOPIC_COST, 1, false)?,
        overlay: bus.publisher(TOPIC_OVERLAY, 1, false)?,
        confidence: bus.publisher(TOPIC_CONFIDENCE, 1, false)?,
        novelty: bus.publisher(TOPIC_NOVELTY, 1, false)?,
        info: bus.publisher(TOPIC_MODEL_INFO, 1, true)?,
        reporter: Reporter::new(bus, "terrain_nav: classifier")?,
        input_errors: LogOnChange::default(),
        selfl: SelfLabelling::new(),
        pool: rayon::ThreadPoolBuilder::new()
            .num_threads(params.threads)
            .thread_name(|i| format!("classifier-{i}"))
            .build()
            .map_err(|e| StartError::Threads(e.to_string()))?,
        params,
    };
    if !matches!(node.params.model_path.as_str(), "" | "none") {
        // A start-up model that cannot run is reported and the node waits for a push, as it
        // would for a bad push: the robot's graph stays up.
        let path = node.params.model_path.clone();
        match std::fs::read(&path).map_err(|e| e.to_string()).and_then(|bytes| node.load(&bytes, &path)) {
            Ok(info) => bus.log(Level::Info, &format!("running {info}")),
            Err(e) => {
                let what = format!("~model_path {path} not loaded: {e}; waiting for a push on ~model");
                bus.log(Level::Error, &what);
                node.reporter.report(bus, rosrust::Time::default(), "", DiagnosticStatus::ERROR, &what, vec![]);
            }
        }
    }
    let self_labels = node.params.self_labels.is_some();
    let node = std::sync::Arc::new(std::sync::Mutex::new(node));
    let (b1, b2, n1, n2) = (bus.clone(), bus.clone(), node.clone(), node.clone());
    let mut subs = vec![
        // Queue 1: when classifying is slower than the camera, the newest frame wins.
        bus.subscribe(TOPIC_IMAGE, 1, move |m: Image| {
            crate::guard::call(&n1, &b1, "an image", |n| n.on_image(&b1, m))
        })?,
        bus.subscribe(TOPIC_MODEL, 2, move |m: RosString| {
            crate::guard::call(&n2, &b2, "a model push", |n| n.on_model(&b2, m))
        })?,
    ];
    if self_labels {
        let (b3, b4, n3, n4) = (bus.clone(), bus.clone(), node.clone(), node.clone());
        subs.push(bus.subscribe(TOPIC_LABELLED, 4, move |m: PointCloud2| {
            crate::guard::call(&n3, &b3, "a labelled cloud", |n| n.on_cloud(&b3, m))
        })?);
        subs.push(bus.subscribe(TOPIC_CAMERA_INFO, 1, move |m: CameraInfo| {
            crate::guard::call(&n4, &b4, "a camera info", |n| n.on_camera_info(&b4, m))
        })?);
    }
    Ok(Started { subscriptions: subs, retune: retune_by(&node, |n: &mut Classifier, p| n.params = p) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_learn::model::default_classes;
    use terrain_learn::samples::Samples;
    use terrain_ros::MemoryBus;

    /// 96x64: left half green "grass", right half grey "gravel"... labelled 1 and 2.
    fn picture() -> (Vec<u8>, Vec<u8>) {
        let (w, h) = (96, 64);
        let mut rgb = Vec::new();
        let mut mask = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let n = ((x * 7 + y * 13) % 17) as u8 * 3;
                rgb.extend_from_slice(&if x < w / 2 { [40 + n, 140 + n, 30] } else { [150 + n, 150 + n, 150 + n] });
                if y % 8 == 4 && (x % 48) > 8 && (x % 48) < 40 {
                    mask[y * w + x] = if x < w / 2 { 1 } else { 2 };
                }
            }
        }
        (rgb, mask)
    }

    fn model_json(bb: &dyn backbone::Backbone) -> String {
        let (rgb, mask) = picture();
        let mut s = Samples::default();
        s.add_frame(&FrameFeatures::describe(bb, &terrain_learn::Recipe::default(), &rgb, 96, 64), &mask, 1000);
        String::from_utf8(Model::fit(bb, &s, default_classes(), None).unwrap().to_bytes()).unwrap()
    }

    fn params() -> ClassifierParams {
        let unset = std::collections::HashMap::new();
        let mut p = Params::new(&unset);
        let c = ClassifierParams::read(&mut p);
        p.finish().unwrap();
        c
    }

    fn status(bus: &MemoryBus) -> Vec<String> {
        bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect()
    }

    /// W x H in thirds: green "grass" and brown "mud" (both taught), and a blue-grey surface
    /// nobody taught. Thirds wider than the backbone's receptive field (147 px), so each third's
    /// features are its own.
    const W: usize = 480;
    const H: usize = 128;
    const THIRD: usize = W / 3;

    fn thirds() -> Vec<u8> {
        let mut rgb = Vec::new();
        for y in 0..H {
            for x in 0..W {
                let n = ((x * 7 + y * 13) % 17) as u8 * 3;
                rgb.extend_from_slice(&match x / THIRD {
                    0 => [40 + n, 140 + n, 30],
                    1 => [120 + n, 80 + n, 40],
                    _ => [90 + n, 110 + n, 170 + n],
                });
            }
        }
        rgb
    }

    #[test]
    fn a_start_up_model_that_cannot_run_is_reported_and_a_push_still_works() {
        let dir = std::env::temp_dir().join(format!("terrain_nav_classifier_start_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Trained on the frame shrunk twice: another feature space than this node's backbone.
        let half = backbone::by_name("efficientnet-lite0/2", &backbone::default_weights()).unwrap();
        let full = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
        let wrong = dir.join("half.json");
        std::fs::write(&wrong, model_json(half.as_ref())).unwrap();
        for (path, why) in [
            (wrong.clone(), "model was trained on backbone efficientnet-lite0/2"),
            (dir.join("missing.json"), "No such file"),
        ] {
            let bus = MemoryBus::new();
            let _subs = start(
                &bus,
                ClassifierParams { model_path: path.display().to_string(), device: ComputeChoice::Cpu, ..params() },
            )
            .unwrap();
            let s = status(&bus);
            assert!(
                s.len() == 1
                    && s[0].starts_with(&format!("ERROR: ~model_path {} not loaded: ", path.display()))
                    && s[0].contains(why)
                    && s[0].ends_with("waiting for a push on ~model"),
                "{s:?}"
            );
            bus.inject(TOPIC_MODEL, RosString { data: model_json(full.as_ref()) });
            bus.spin();
            assert!(status(&bus).last().unwrap().starts_with("OK: loaded model "), "{:?}", status(&bus));
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn device_param_is_validated_and_the_chosen_path_is_logged() {
        use terrain_ros::params::ParamValue;
        let set = std::collections::HashMap::from([("device".to_string(), ParamValue::Str("cuda".into()))]);
        let mut p = Params::new(&set);
        ClassifierParams::read(&mut p);
        let err = p.finish().unwrap_err().to_string();
        assert!(err.contains("~device \"cuda\": expected cpu, gpu or auto"), "{err}");
        // auto (the default) starts on whatever this machine has, and says which path it took.
        let bus = MemoryBus::new();
        let _subs = start(&bus, params()).unwrap();
        assert!(bus.logs().iter().any(|(_, l)| l.starts_with("labelling on the")), "{:?}", bus.logs());
    }

    #[test]
    fn stereo_self_labels_teach_what_strokes_did_not_and_defer_to_them() {
        let bb = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
        let rgb = thirds();
        let mut mask = vec![0u8; W * H];
        for y in (8..H - 8).step_by(8) {
            for x in (16..2 * THIRD - 16).filter(|x| (x % THIRD) > 16 && (x % THIRD) < THIRD - 16) {
                mask[y * W + x] = if x < THIRD { 1 } else { 2 };
            }
        }
        let mut s = Samples::default();
        s.add_frame(&FrameFeatures::describe(bb.as_ref(), &terrain_learn::Recipe::default(), &rgb, W, H), &mask, 1000);
        let model = Model::fit(bb.as_ref(), &s, default_classes(), None).unwrap();
        let json = String::from_utf8(model.to_bytes()).unwrap();
        // What the human model makes of the untaught blue third (its guess: strokes never said):
        // stereo will say the opposite.
        let human =
            classify(&model, &FrameFeatures::describe(bb.as_ref(), &model.recipe, &rgb, W, H), Abstain::default());
        let blue_drivable =
            (0..H).flat_map(|y| (2 * THIRD..W).map(move |x| y * W + x)).filter(|&k| human.label[k] == 1).count() as f64
                / (H * THIRD) as f64;
        let (blue_height, blue_label) = if blue_drivable > 0.5 { (0.5, 2u8) } else { (0.0, 1u8) };

        let bus = MemoryBus::new();
        let set = std::collections::HashMap::from([
            ("self_labels".to_string(), terrain_ros::params::ParamValue::Bool(true)),
            ("self_label_every".to_string(), terrain_ros::params::ParamValue::Int(1)),
        ]);
        let mut p = Params::new(&set);
        let params = ClassifierParams::read(&mut p);
        p.finish().unwrap();
        let _subs = start(&bus, params).unwrap();
        bus.inject(TOPIC_MODEL, RosString { data: json });
        let (f, cx, cy) = (200.0, W as f64 / 2.0, H as f64 / 2.0);
        let mut info = CameraInfo { width: W as u32, height: H as u32, ..Default::default() };
        info.P = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
        bus.inject(TOPIC_CAMERA_INFO, info);
        // Stereo says: the green third stands 50 cm high (against the human's word), and the
        // untaught blue third is the opposite of the human model's guess.
        let (mut pts, mut heights) = (Vec::new(), Vec::new());
        for v in (0..H).step_by(2) {
            for u in (0..W).step_by(2).filter(|u| !(THIRD..2 * THIRD).contains(u)) {
                pts.push(terrain_core::Point3f::new(
                    ((u as f64 - cx) * 3.0 / f) as f32,
                    ((v as f64 - cy) * 3.0 / f) as f32,
                    3.0,
                ));
                heights.push(if u < THIRD { 0.5 } else { blue_height });
            }
        }
        let n = pts.len();
        let header = terrain_ros::msgs::std_msgs::Header {
            stamp: rosrust::Time::from_nanos(5_000_000_000),
            ..Default::default()
        };
        let cloud = terrain_ros::convert::labelled_cloud_msg(
            &terrain_core::PointCloud { points: pts, ..Default::default() },
            &heights,
            &vec![1; n],
            header.clone(),
        );
        let img = Image {
            header: header.clone(),
            width: W as u32,
            height: H as u32,
            encoding: "rgb8".into(),
            step: (W * 3) as u32,
            data: rgb,
            ..Default::default()
        };
        bus.inject(TOPIC_IMAGE, img.clone());
        bus.inject(TOPIC_LABELLED, cloud);
        bus.spin();
        let before = bus.published::<Image>(TOPIC_LABELS).pop().unwrap();
        let floats =
            |im: Image| im.data.chunks(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect::<Vec<f32>>();
        let (conf, nov) = (
            floats(bus.published::<Image>(TOPIC_CONFIDENCE).pop().unwrap()),
            floats(bus.published::<Image>(TOPIC_NOVELTY).pop().unwrap()),
        );
        let sure: Vec<usize> = (0..H)
            .flat_map(|y| (0..THIRD).map(move |x| y * W + x))
            .filter(|&k| conf[k] >= 0.8 && nov[k] <= 1.5)
            .collect();
        let info = bus.published::<RosString>(TOPIC_MODEL_INFO).pop().unwrap().data;
        assert!(info.contains("+self1") && info.contains("deferred to human teaching"), "{info}");
        bus.inject(
            TOPIC_IMAGE,
            Image {
                header: terrain_ros::msgs::std_msgs::Header {
                    stamp: rosrust::Time::from_nanos(5_100_000_000),
                    ..header
                },
                ..img
            },
        );
        bus.spin();
        let after = bus.published::<Image>(TOPIC_LABELS).pop().unwrap();
        let frac = |im: &Image, third: usize, id: u8| {
            (0..H)
                .flat_map(|y| (third * THIRD..(third + 1) * THIRD).map(move |x| y * W + x))
                .filter(|&k| im.data[k] == id)
                .count() as f64
                / (H * THIRD) as f64
        };
        let sure_kept = sure.iter().filter(|&&k| after.data[k] == 1).count() as f64 / sure.len().max(1) as f64;
        eprintln!(
            "{info}\nblue third as stereo says ({blue_label}) before {:.3} after {:.3}; green third drivable before {:.3} after {:.3}, where the human model was sure ({} px) {sure_kept:.3}",
            frac(&before, 2, blue_label), frac(&after, 2, blue_label), frac(&before, 0, 1), frac(&after, 0, 1), sure.len()
        );
        // Measured 2026-12-13 (the paper's recipe, which guessed the blue third an obstacle):
        // blue drivable 0.008 -> 1.000; green where the human model was sure 0.996 kept drivable
        // (the rest of the green third, image borders where the backbone sees padding and the
        // human model is unsure, stereo may teach: 0.755 of it overall).
        assert!(
            frac(&before, 2, blue_label) < 0.1 && frac(&after, 2, blue_label) > 0.9,
            "stereo teaches the untaught blue third what the human model could only guess"
        );
        assert!(
            sure.len() > H * THIRD / 2 && sure_kept > 0.99,
            "where the human model was sure, its grass stays drivable against stereo's word"
        );
        assert!(frac(&after, 1, 2) > 0.95, "and the human's mud stays an obstacle");
    }

    #[test]
    fn push_swap_reject_and_label() {
        let bus = MemoryBus::new();
        let _subs = start(&bus, params()).unwrap();
        let bb = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
        let (rgb, _) = picture();
        let img =
            Image { width: 96, height: 64, encoding: "rgb8".into(), step: 96 * 3, data: rgb, ..Default::default() };

        bus.inject(TOPIC_IMAGE, img.clone());
        bus.spin();
        assert_eq!(status(&bus).last().unwrap(), "WARN: no model: push one on ~model");

        bus.inject(TOPIC_MODEL, RosString { data: "{ not a model".into() });
        bus.spin();
        assert!(
            status(&bus).last().unwrap().starts_with("ERROR: rejected pushed model ")
                && status(&bus).last().unwrap().ends_with("no model yet")
        );

        let json = model_json(bb.as_ref());
        bus.inject(TOPIC_MODEL, RosString { data: json.clone() });
        bus.spin();
        let info = bus.published::<RosString>(TOPIC_MODEL_INFO);
        let version = &sha256_hex(json.as_bytes())[..16];
        assert!(
            info.last().unwrap().data.starts_with(&format!(
                "model {version} backbone efficientnet-lite0 classes 1:drivable:0,2:obstacle:100"
            )),
            "{info:?}"
        );

        bus.inject(TOPIC_IMAGE, img.clone());
        bus.spin();
        let labels = bus.published::<Image>(TOPIC_LABELS);
        assert_eq!((labels[0].width, labels[0].height, labels[0].encoding.as_str()), (96, 64, "mono8"));
        let left = labels[0].data[32 * 96 + 10];
        let right = labels[0].data[32 * 96 + 85];
        assert_eq!((left, right), (1, 2), "grass half drivable, grey half obstacle");
        let cost = &bus.published::<Image>(TOPIC_COST)[0];
        assert_eq!(
            (cost.encoding.as_str(), cost.data[32 * 96 + 10], cost.data[32 * 96 + 85]),
            ("mono8", 0, 100),
            "the classes' costs"
        );
        assert_eq!(bus.published::<Image>(TOPIC_OVERLAY)[0].data.len(), 96 * 64 * 3);
        assert_eq!(bus.published::<Image>(TOPIC_NOVELTY)[0].data.len(), 96 * 64 * 4);

        // A model from another backbone's weights is rejected; the running one stays.
        let mut other: serde_json::Value = serde_json::from_str(&json).unwrap();
        other["backbone"]["weights_sha256"] = "ab".repeat(32).into();
        bus.inject(TOPIC_MODEL, RosString { data: other.to_string() });
        bus.spin();
        assert!(status(&bus).last().unwrap().contains(&format!("keeping model {version}")), "{:?}", status(&bus));
        assert_eq!(bus.published::<RosString>(TOPIC_MODEL_INFO).len(), 1, "the running model did not change");

        // Wrong encoding: an error, and the node keeps labelling good images.
        bus.inject(TOPIC_IMAGE, Image { encoding: "yuv422".into(), ..img.clone() });
        bus.inject(TOPIC_IMAGE, img.clone());
        bus.spin();
        let s = status(&bus);
        assert!(s[s.len() - 2].starts_with("ERROR: bad image: image encoding \"yuv422\""), "{s:?}");
        assert!(s[s.len() - 1].starts_with("OK: labelled 96x64"), "{s:?}");
        assert_eq!(bus.published::<Image>(TOPIC_LABELS).len(), 2);

        // Images of no pixels (0x480, 0x0) or too few (1x64: the fuzzer's, which panicked a
        // downscaled backbone): an error each, and the node keeps labelling; 16x16 is labelled.
        bus.inject(TOPIC_IMAGE, Image { width: 0, step: 0, data: vec![], ..img.clone() });
        bus.inject(TOPIC_IMAGE, Image { width: 0, height: 0, step: 0, data: vec![], ..img.clone() });
        bus.inject(TOPIC_IMAGE, Image { width: 1, step: 3, data: vec![7; 3 * 64], ..img.clone() });
        bus.inject(
            TOPIC_IMAGE,
            Image { width: 16, height: 16, step: 48, data: img.data[..48 * 16].to_vec(), ..img.clone() },
        );
        bus.inject(TOPIC_IMAGE, img);
        bus.spin();
        let s = status(&bus);
        assert!(s[s.len() - 5].starts_with("ERROR: bad image: image 0x64 has no pixels"), "{s:?}");
        assert!(s[s.len() - 4].starts_with("ERROR: bad image: image 0x0 has no pixels"), "{s:?}");
        assert!(s[s.len() - 3].starts_with("ERROR: bad image: image 1x64 is smaller than the 16x16 pixels"), "{s:?}");
        assert!(s[s.len() - 2].starts_with("OK: labelled 16x16"), "{s:?}");
        assert!(s[s.len() - 1].starts_with("OK: labelled 96x64"), "{s:?}");
        assert_eq!(bus.published::<Image>(TOPIC_LABELS).len(), 4);
    }
}
