//! The classifier's online self-labelling (`~self_labels`): a frame's features wait for the
//! labelled cloud of their stamp, stereo labels the pixels it is sure of, and the head is
//! retrained every `~self_label_every` frames, human strokes keeping precedence.

use super::*;

/// Self-labelling state: the human model's trainer, the camera, recent clouds, and the latest
/// frame's features waiting for its cloud.
pub(super) struct SelfLabelling {
    pub(super) training: Option<SelfTraining>,
    pub(super) human_version: String,
    /// Recent camera models by stamp: a frame is projected through the one of its stamp, else
    /// the newest.
    pub(super) cameras: Recent<rosrust::Time, PinholeCamera>,
    /// The last few labelled clouds (points, heights [m]), for the pending frame of their stamp.
    pub(super) clouds: Recent<rosrust::Time, (Vec<[f32; 3]>, Vec<f32>)>,
    pub(super) pending: Option<(rosrust::Time, FrameFeatures, LabelImage)>,
    pub(super) frames: usize,
}

/// Labelled clouds kept for a frame whose features wait for the cloud of their stamp.
const SELF_LABEL_CLOUDS: usize = 4;

/// Camera models kept by stamp (and the camera_info subscription's queue): a second of a
/// 10 Hz camera.
pub(super) const SELF_LABEL_CAMERAS: usize = 10;

impl SelfLabelling {
    pub(super) fn new() -> Self {
        SelfLabelling {
            training: None,
            human_version: String::new(),
            cameras: Recent::new(SELF_LABEL_CAMERAS),
            clouds: Recent::new(SELF_LABEL_CLOUDS),
            pending: None,
            frames: 0,
        }
    }
}

impl Classifier {
    pub(super) fn on_cloud<B: Bus>(&mut self, bus: &B, msg: &PointCloud2) {
        match labelled_from_msg(msg) {
            Ok((cloud, heights)) => {
                let points = cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
                self.selfl.clouds.push(msg.header.stamp, (points, heights));
                self.self_label(bus);
            }
            Err(e) => self.input_errors.log(bus, Level::Error, format!("self-labels: dropping labelled cloud: {e}")),
        }
    }

    /// Learns from the pending frame once its own cloud is here; retrains every n frames.
    pub(super) fn self_label<B: Bus>(&mut self, bus: &B) {
        let sl = &mut self.selfl;
        let Some(stamp) = sl.pending.as_ref().map(|(s, _, _)| *s) else { return };
        // The frame's own camera model (as image_geometry users pair them), else the latest.
        let camera = sl.cameras.at_or_newest(stamp).copied();
        let (Some(training), Some(camera)) = (sl.training.as_mut(), camera) else {
            return;
        };
        let Some((pts, hs)) = sl.clouds.get(stamp) else { return };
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
}
