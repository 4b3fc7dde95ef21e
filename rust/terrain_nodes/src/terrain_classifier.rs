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
use crate::run::retune_by;
use crate::stamp_sync::Recent;
use std::time::Instant;
use terrain_core::cost::{NO_COST_PIXEL, UNTAUGHT_COST_PIXEL};
use terrain_core::PinholeCamera;
use terrain_features::backbone;
use terrain_features::weights::sha256_hex;
use terrain_gpu::{Backends, DenseLabeller};
use terrain_learn::classify::{classify, overlay, Abstain, UNKNOWN as UNKNOWN_ID, UNTAUGHT};
use terrain_learn::model::Model;
use terrain_learn::self_labels::SelfTraining;
use terrain_learn::{FrameFeatures, LabelImage};
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::{camera_from_info, image_msg, labelled_from_msg, le_bytes, rgb_from_image};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::sensor_msgs::Image;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, PointCloud2};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::sense::frame_stamp_problem;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// The name of its `/diagnostics` entry, one per input it judged (what `replay_bench` and the
/// main job count frames by).
pub const DIAGNOSTIC: &str = "terrain_nav: classifier";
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
/// mono8 class id per pixel (0 = unsure, 255 = untaught: like nothing taught).
pub const TOPIC_LABELS: &str = "~labels";
/// mono8: per-pixel traversal cost 0..=100 (costmap_2d scale, from the class costs),
/// [`terrain_core::cost::UNTAUGHT_COST_PIXEL`] where the pixel is untaught, or
/// [`terrain_core::cost::NO_COST_PIXEL`] where the model is unsure: what the cost map fuses.
pub const TOPIC_COST: &str = "~cost";
/// rgb8: the input tinted green (free), red (costly), grey (unsure), violet (untaught).
pub const TOPIC_OVERLAY: &str = "~overlay";
/// 32FC1: probability of the chosen class; novelty (1 = as far from the strokes as they are from each other).
pub const TOPIC_CONFIDENCE: &str = "~confidence";
pub const TOPIC_NOVELTY: &str = "~novelty";
/// Self-labels only: the stereo ground node's labelled cloud and the left camera's info.
pub const TOPIC_LABELLED: &str = "labelled_cloud";
pub const TOPIC_CAMERA_INFO: &str = "camera_info";

mod params;
mod self_labelling;
pub use params::{ClassifierParams, TUNABLE};
use self_labelling::SelfLabelling;

struct Running {
    model: Model,
    version: String,
    /// Cost image value per class id: the class's cost (0–100), NO_COST_PIXEL for unsure,
    /// UNTAUGHT_COST_PIXEL for untaught.
    class_cost: [u8; 256],
}

impl Running {
    fn new(model: Model, version: String) -> Running {
        let mut class_cost: [u8; 256] =
            std::array::from_fn(|id| model.class(id as u8).map_or(NO_COST_PIXEL, |c| c.cost.min(100)));
        class_cost[UNTAUGHT as usize] = UNTAUGHT_COST_PIXEL;
        Running { model, version, class_cost }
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

impl Classifier {
    fn load(&mut self, bytes: &[u8], origin: &str) -> Result<String, String> {
        let model = Model::from_bytes(bytes, origin).map_err(|e| e.to_string())?;
        model.check_backbone(self.labeller.backbone()).map_err(|e| e.to_string())?;
        let version = sha256_hex(bytes)[..16].to_string();
        let classes: Vec<String> = model.classes.iter().map(|c| format!("{}:{}:{}", c.id, c.name, c.cost)).collect();
        let info = format!(
            "model {version} backbone {} classes {} trained on {} pixels, untaught above novelty {:.2}; {}",
            model.backbone.name,
            classes.join(","),
            model.trained_pixels,
            model.novelty.untaught,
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
            Ok(c) => self.selfl.cameras.push(msg.header.stamp, c),
            Err(e) => self.input_errors.log(bus, Level::Error, format!("self-labels: bad camera_info: {e}")),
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

    fn on_image<B: Bus>(&mut self, bus: &B, msg: &Image) {
        let (stamp, frame) = (msg.header.stamp, msg.header.frame_id.clone());
        // Labels of no time could be paired with no cloud and would go out stamped with none.
        if let Some(why) = frame_stamp_problem(stamp) {
            self.reporter.count("images_refused");
            return self.reporter.problem(
                bus,
                stamp,
                &frame,
                DiagnosticStatus::ERROR,
                &format!("dropping image: {why}"),
            );
        }
        let Some(running) = &self.running else {
            self.reporter.report(bus, stamp, &frame, DiagnosticStatus::WARN, "no model: push one on ~model", vec![]);
            return;
        };
        let checked = rgb_from_image(msg).map_err(|e| e.to_string()).and_then(|(w, h, rgb)| {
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
        let abstain = Abstain {
            min_confidence: self.params.min_confidence as f32,
            max_novelty: match self.params.untaught_novelty {
                0.0 => running.model.novelty.untaught,
                t => t as f32,
            },
        };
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
        let hd = msg.header.clone();
        let unknown = labels.label.iter().filter(|&&l| l == UNKNOWN_ID).count();
        let untaught = labels.label.iter().filter(|&&l| l == UNTAUGHT).count();
        let cost = labels.label.iter().map(|&id| running.class_cost[id as usize]).collect();
        // The overlay is for people (rviz, recording): tinted only while someone takes it.
        let tinted = self.overlay.has_subscribers().then(|| overlay(&rgb, &labels, &running.model));
        let results = [
            Some(self.cost.publish(image_msg(hd.clone(), w, h, "mono8", cost))),
            Some(self.labels.publish(image_msg(hd.clone(), w, h, "mono8", labels.label))),
            tinted.map(|t| self.overlay.publish(image_msg(hd.clone(), w, h, "rgb8", t))),
            Some(self.confidence.publish(image_msg(hd.clone(), w, h, "32FC1", le_bytes(&labels.confidence)))),
            Some(self.novelty.publish(image_msg(hd, w, h, "32FC1", le_bytes(&labels.novelty)))),
        ];
        for e in results.into_iter().flatten().filter_map(Result::err) {
            bus.log(Level::Warn, &e.to_string());
        }
        let version = running.version.clone();
        let message = format!("labelled {w}x{h} in {ms:.0} ms with model {version}");
        // Labels that are all unsure or untaught are no labelling (#39: never OK when empty).
        let (level, message) = if unknown + untaught == w * h {
            (DiagnosticStatus::WARN, format!("no pixel labelled: all untaught or unsure ({message})"))
        } else {
            (DiagnosticStatus::OK, message)
        };
        let device = if self.labeller.on_gpu() { "gpu" } else { "cpu" };
        self.reporter.report(
            bus,
            stamp,
            &frame,
            level,
            &message,
            vec![
                kv("model", &version),
                kv("latency_ms", format!("{ms:.1}")),
                kv("unknown_pixels", unknown),
                kv("untaught_pixels", untaught),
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
pub fn start_tunable<B: Bus>(
    bus: &B,
    params: ClassifierParams,
) -> Result<crate::node::Running<ClassifierParams>, StartError> {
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
        reporter: Reporter::new(bus, DIAGNOSTIC)?,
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
    let image_queue = node.params.image_queue;
    let node = std::sync::Arc::new(std::sync::Mutex::new(node));
    let (b1, b2, n1, n2) = (bus.clone(), bus.clone(), node.clone(), node.clone());
    let mut subs = vec![
        // By default (queue 1) the newest frame wins when classifying is slower than the camera.
        bus.subscribe_ref(TOPIC_IMAGE, image_queue, move |m: &Image| {
            crate::guard::call(&n1, &b1, "an image", |n| n.on_image(&b1, m))
        })?,
        bus.subscribe(TOPIC_MODEL, 2, move |m: RosString| {
            crate::guard::call(&n2, &b2, "a model push", |n| n.on_model(&b2, m))
        })?,
    ];
    if self_labels {
        let (b3, b4, n3, n4) = (bus.clone(), bus.clone(), node.clone(), node.clone());
        // Read in place, as the cost map reads the same cloud.
        subs.push(bus.subscribe_ref(TOPIC_LABELLED, 4, move |m: &PointCloud2| {
            crate::guard::call(&n3, &b3, "a labelled cloud", |n| n.on_cloud(&b3, m))
        })?);
        subs.push(bus.subscribe(TOPIC_CAMERA_INFO, self_labelling::SELF_LABEL_CAMERAS, move |m: CameraInfo| {
            crate::guard::call(&n4, &b4, "a camera info", |n| n.on_camera_info(&b4, m))
        })?);
    }
    // Frames the classifier skipped (it was busy with an older one) are counted, not lost.
    node.lock().unwrap_or_else(|e| e.into_inner()).reporter.watch("images_skipped", &subs[0]);
    Ok(crate::node::Running::tunable(subs, retune_by(&node, |n: &mut Classifier, p| n.params = p)))
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct TerrainClassifier;

impl crate::node::Node for TerrainClassifier {
    const NAME: &'static str = "terrain_classifier";
    type Params = ClassifierParams;
    fn tunable() -> Vec<&'static str> {
        TUNABLE.to_vec()
    }
    fn read(p: &mut terrain_ros::params::Params) -> ClassifierParams {
        ClassifierParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: ClassifierParams) -> Result<crate::node::Running<ClassifierParams>, String> {
        start_tunable(bus, params).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests;
