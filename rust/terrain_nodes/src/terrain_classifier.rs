//! Terrain classifier: labels every pixel of the camera's images with the pushed model — class
//! ids, confidence, novelty and the red/green overlay — and swaps models without a restart.
//!
//! Model push (the paper trains on the operator's laptop and uploads to the robot): publish a
//! model file's JSON on `~model` (`std_msgs/String`). A model that does not parse, does not
//! validate, or was trained on another backbone is rejected with an ERROR and the running model
//! is kept. `~model_info` (latched) always says which model runs: the acknowledgement.

use crate::report::{kv, Reporter};
use std::time::Instant;
use terrain_features::backbone::{self, Backbone};
use terrain_features::weights::sha256_hex;
use terrain_core::cost::NO_COST_PIXEL;
use terrain_learn::classify::{classify, overlay, Abstain, UNKNOWN as UNKNOWN_ID};
use terrain_learn::model::Model;
use terrain_ros::bus::Level;
use terrain_ros::convert::{image_msg, rgb_from_image};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::sensor_msgs::Image;
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::params::Params;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// Input: the rectified left colour image (remap to e.g. `/stereo/left/image_rect_color`).
pub const TOPIC_IMAGE: &str = "image";
/// Model push: a model file's JSON.
pub const TOPIC_MODEL: &str = "~model";
/// Latched: the running model's version (sha256 of its file), backbone and classes.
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

#[derive(Debug, Clone, PartialEq)]
pub struct ClassifierParams {
    pub model_path: String,
    pub backbone: String,
    pub backbone_weights: String,
    pub min_confidence: f64,
    pub max_novelty: f64,
}

impl ClassifierParams {
    pub fn read(p: &mut Params) -> Self {
        ClassifierParams {
            model_path: p.string("model_path", "", "model file to start with; empty: wait for a push on ~model"),
            backbone: p.string("backbone", "efficientnet-lite0", "feature extractor (efficientnet-lite0, paper)"),
            backbone_weights: p.string("backbone_weights", "", "backbone weights (.safetensors); empty: the shipped ones"),
            min_confidence: p.f64("min_confidence", 0.0, "label 0 (unknown) where the winning class is less probable than this [0..1]", (0.0, 1.0)),
            max_novelty: p.f64("max_novelty", 1e9, "label 0 (unknown) where novelty exceeds this (1 = typical distance between labelled pixels)", (0.0, 1e9)),
        }
    }
}

struct Running {
    model: Model,
    version: String,
}

struct Classifier {
    params: ClassifierParams,
    backbone: Box<dyn Backbone>,
    running: Option<Running>,
    labels: Box<dyn Publisher<Image>>,
    cost: Box<dyn Publisher<Image>>,
    overlay: Box<dyn Publisher<Image>>,
    confidence: Box<dyn Publisher<Image>>,
    novelty: Box<dyn Publisher<Image>>,
    info: Box<dyn Publisher<RosString>>,
    reporter: Reporter,
}

fn floats(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl Classifier {
    fn load(&mut self, bytes: &[u8], origin: &str) -> Result<String, String> {
        let model = Model::from_bytes(bytes, origin).map_err(|e| e.to_string())?;
        model.check_backbone(self.backbone.as_ref()).map_err(|e| e.to_string())?;
        let version = sha256_hex(bytes)[..16].to_string();
        let classes: Vec<String> = model.classes.iter().map(|c| format!("{}:{}:{}", c.id, c.name, c.cost)).collect();
        let info = format!("model {version} backbone {} classes {} trained on {} pixels", model.backbone.name, classes.join(","), model.trained_pixels);
        if let Err(e) = self.info.publish(RosString { data: info.clone() }) {
            return Err(e.to_string());
        }
        self.running = Some(Running { model, version });
        Ok(info)
    }

    fn on_model<B: Bus>(&mut self, bus: &B, msg: RosString) {
        let now = rosrust::Time::default();
        match self.load(msg.data.as_bytes(), "pushed model") {
            Ok(info) => {
                bus.log(Level::Info, &format!("now running {info}"));
                self.reporter.report(bus, now, "", DiagnosticStatus::OK, &format!("loaded {info}"), vec![]);
            }
            Err(e) => {
                let keep = self.running.as_ref().map_or("no model yet".to_string(), |r| format!("keeping model {}", r.version));
                bus.log(Level::Error, &format!("rejected pushed model: {e}; {keep}"));
                self.reporter.report(bus, now, "", DiagnosticStatus::ERROR, &format!("rejected pushed model: {e}; {keep}"), vec![]);
            }
        }
    }

    fn on_image<B: Bus>(&mut self, bus: &B, msg: Image) {
        let (stamp, frame) = (msg.header.stamp, msg.header.frame_id.clone());
        let Some(running) = &self.running else {
            self.reporter.report(bus, stamp, &frame, DiagnosticStatus::WARN, "no model: push one on ~model", vec![]);
            return;
        };
        let (w, h, rgb) = match rgb_from_image(&msg) {
            Ok(x) => x,
            Err(e) => {
                bus.log(Level::Error, &format!("dropping image: {e}"));
                self.reporter.report(bus, stamp, &frame, DiagnosticStatus::ERROR, &format!("bad image: {e}"), vec![]);
                return;
            }
        };
        let t0 = Instant::now();
        let abstain = Abstain { min_confidence: self.params.min_confidence as f32, max_novelty: self.params.max_novelty as f32 };
        let labels = classify(&running.model, &self.backbone.features(&rgb, w, h), w, h, abstain);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let tinted = overlay(&rgb, &labels, &running.model);
        let hd = msg.header.clone();
        let unknown = labels.label.iter().filter(|&&l| l == UNKNOWN_ID).count();
        let class_cost: Vec<u8> = (0..=255u8).map(|id| running.model.class(id).map_or(NO_COST_PIXEL, |c| c.cost.min(100))).collect();
        let cost = labels.label.iter().map(|&id| if id == UNKNOWN_ID { NO_COST_PIXEL } else { class_cost[id as usize] }).collect();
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
        self.reporter.report(bus, stamp, &frame, DiagnosticStatus::OK, &message, vec![kv("model", &version), kv("latency_ms", format!("{ms:.1}")), kv("unknown_pixels", unknown)]);
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("backbone: {0}")]
    Backbone(#[from] terrain_features::backbone::BackboneError),
    #[error("~model_path {0}: {1}")]
    Model(String, String),
}

/// Wires the classifier to `bus`; keep the returned subscriptions alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: ClassifierParams) -> Result<Vec<Subscription>, StartError> {
    let weights = if params.backbone_weights.is_empty() { backbone::default_weights() } else { params.backbone_weights.clone().into() };
    let backbone = backbone::by_name(&params.backbone, &weights)?;
    let mut node = Classifier {
        backbone,
        running: None,
        labels: bus.publisher(TOPIC_LABELS, 1, false)?,
        cost: bus.publisher(TOPIC_COST, 1, false)?,
        overlay: bus.publisher(TOPIC_OVERLAY, 1, false)?,
        confidence: bus.publisher(TOPIC_CONFIDENCE, 1, false)?,
        novelty: bus.publisher(TOPIC_NOVELTY, 1, false)?,
        info: bus.publisher(TOPIC_MODEL_INFO, 1, true)?,
        reporter: Reporter::new(bus, "terrain_nav: classifier")?,
        params,
    };
    if !node.params.model_path.is_empty() {
        let path = node.params.model_path.clone();
        let bytes = std::fs::read(&path).map_err(|e| StartError::Model(path.clone(), e.to_string()))?;
        let info = node.load(&bytes, &path).map_err(|e| StartError::Model(path.clone(), e))?;
        bus.log(Level::Info, &format!("running {info}"));
    }
    let node = std::sync::Arc::new(std::sync::Mutex::new(node));
    let (b1, b2, n1, n2) = (bus.clone(), bus.clone(), node.clone(), node);
    Ok(vec![
        // Queue 1: when classifying is slower than the camera, the newest frame wins.
        bus.subscribe(TOPIC_IMAGE, 1, move |m: Image| n1.lock().unwrap().on_image(&b1, m))?,
        bus.subscribe(TOPIC_MODEL, 2, move |m: RosString| n2.lock().unwrap().on_model(&b2, m))?,
    ])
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

    fn model_json(bb: &dyn Backbone) -> String {
        let (rgb, mask) = picture();
        let mut s = Samples::default();
        s.add_frame(&bb.features(&rgb, 96, 64), &mask, 96, 1000);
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

    #[test]
    fn push_swap_reject_and_label() {
        let bus = MemoryBus::new();
        let _subs = start(&bus, params()).unwrap();
        let bb = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
        let (rgb, _) = picture();
        let img = Image { width: 96, height: 64, encoding: "rgb8".into(), step: 96 * 3, data: rgb, ..Default::default() };

        bus.inject(TOPIC_IMAGE, img.clone());
        bus.spin();
        assert_eq!(status(&bus).last().unwrap(), "WARN: no model: push one on ~model");

        bus.inject(TOPIC_MODEL, RosString { data: "{ not a model".into() });
        bus.spin();
        assert!(status(&bus).last().unwrap().starts_with("ERROR: rejected pushed model:") && status(&bus).last().unwrap().ends_with("no model yet"));

        let json = model_json(bb.as_ref());
        bus.inject(TOPIC_MODEL, RosString { data: json.clone() });
        bus.spin();
        let info = bus.published::<RosString>(TOPIC_MODEL_INFO);
        let version = &sha256_hex(json.as_bytes())[..16];
        assert!(info.last().unwrap().data.starts_with(&format!("model {version} backbone efficientnet-lite0 classes 1:drivable:0,2:obstacle:100")), "{info:?}");

        bus.inject(TOPIC_IMAGE, img.clone());
        bus.spin();
        let labels = bus.published::<Image>(TOPIC_LABELS);
        assert_eq!((labels[0].width, labels[0].height, labels[0].encoding.as_str()), (96, 64, "mono8"));
        let left = labels[0].data[32 * 96 + 10];
        let right = labels[0].data[32 * 96 + 85];
        assert_eq!((left, right), (1, 2), "grass half drivable, grey half obstacle");
        let cost = &bus.published::<Image>(TOPIC_COST)[0];
        assert_eq!((cost.encoding.as_str(), cost.data[32 * 96 + 10], cost.data[32 * 96 + 85]), ("mono8", 0, 100), "the classes' costs");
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
        bus.inject(TOPIC_IMAGE, img);
        bus.spin();
        let s = status(&bus);
        assert!(s[s.len() - 2].starts_with("ERROR: bad image: image encoding \"yuv422\""), "{s:?}");
        assert!(s[s.len() - 1].starts_with("OK: labelled 96x64"), "{s:?}");
        assert_eq!(bus.published::<Image>(TOPIC_LABELS).len(), 2);
    }
}
