//! Stereo self-labels (the paper's online-learning relative, and what makes the classifier see
//! beyond stereo range): stereo points standing well above the override height are "obstacle",
//! flat ground seen from near is "drivable". The classifier retrains on them together with the
//! human-taught model's own confident decisions, and human teaching always wins:
//!
//! - a self-label is dropped wherever the human-taught model is confident and familiar there
//!   (so stereo's "flat = drivable" cannot undo a person's "this mud is an obstacle");
//! - the human model's confident labels of the same frame are kept as anchors in every retrain,
//!   so what it was taught is not forgotten, and each retrain starts from the human model.

use crate::classify::LabelImage;
use crate::frame::FrameFeatures;
use crate::model::{ClassInfo, Model};
use crate::training_samples::Samples;
use terrain_core::PinholeCamera;
use terrain_features::backbone::Backbone;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfLabelParams {
    /// Points higher than this above the ground label their pixel an obstacle [m].
    pub obstacle_above_m: f32,
    /// Points lower than this (in absolute value) label their pixel drivable [m].
    pub flat_below_m: f32,
    /// Only points nearer than this are trusted [m].
    pub max_range_m: f32,
    /// The human model is "sure" at a pixel with at least this confidence and at most this novelty.
    pub human_confidence: f32,
    pub human_max_novelty: f32,
    /// Self-labelled pixels kept per class per frame, and in all.
    pub per_frame: usize,
    pub max_samples: usize,
}

impl Default for SelfLabelParams {
    fn default() -> Self {
        SelfLabelParams {
            obstacle_above_m: 0.3,
            flat_below_m: 0.02,
            max_range_m: 6.0,
            human_confidence: 0.8,
            human_max_novelty: 1.5,
            per_frame: 300,
            max_samples: 6000,
        }
    }
}

/// The class ids self-labels use: the model's cheapest class for drivable, its dearest for
/// obstacle. `None` if it has no free (cost 0) and no lethal (cost 100) class.
pub fn self_label_classes(classes: &[ClassInfo]) -> Option<(u8, u8)> {
    let free = classes.iter().filter(|c| c.cost == 0).map(|c| c.id).next()?;
    let lethal = classes.iter().filter(|c| c.cost >= 100).map(|c| c.id).next()?;
    Some((free, lethal))
}

/// A label mask (0 none) from stereo points in the camera frame with their heights.
pub fn stereo_mask(
    camera: &PinholeCamera,
    points: &[[f32; 3]],
    heights: &[f32],
    p: &SelfLabelParams,
    (drivable, obstacle): (u8, u8),
) -> Vec<u8> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut mask = vec![0u8; w * h];
    for (q, &ht) in points.iter().zip(heights) {
        let r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
        if r2.is_nan() || r2 > p.max_range_m * p.max_range_m {
            continue;
        }
        let label = if ht > p.obstacle_above_m {
            obstacle
        } else if ht.abs() < p.flat_below_m {
            drivable
        } else {
            continue;
        };
        if let Some((u, v)) = camera.pixel_of(&nalgebra::Point3::new(q[0] as f64, q[1] as f64, q[2] as f64)) {
            let k = v * w + u;
            // An obstacle point wins over ground in the same pixel.
            if mask[k] != obstacle {
                mask[k] = label;
            }
        }
    }
    mask
}

/// Where the human model is sure (confident and familiar) of a pixel.
fn human_sure(human: &LabelImage, k: usize, p: &SelfLabelParams) -> bool {
    !matches!(human.label[k], crate::classify::UNKNOWN | crate::classify::UNTAUGHT)
        && human.confidence[k] >= p.human_confidence
        && human.novelty[k] <= p.human_max_novelty
}

/// Drops self-labels where the human model is sure; returns how many were dropped.
pub fn defer_to_human(mask: &mut [u8], human: &LabelImage, p: &SelfLabelParams) -> usize {
    let mut dropped = 0;
    for (k, m) in mask.iter_mut().enumerate() {
        if *m != 0 && human_sure(human, k, p) {
            dropped += (*m != human.label[k]) as usize;
            *m = 0;
        }
    }
    dropped
}

/// The human model's sure labels of a frame, as a mask: the anchors that keep its teaching.
pub fn anchors(human: &LabelImage, p: &SelfLabelParams) -> Vec<u8> {
    (0..human.label.len()).map(|k| if human_sure(human, k, p) { human.label[k] } else { 0 }).collect()
}

/// Online training from self-labels under a human-taught model.
pub struct SelfTraining {
    pub params: SelfLabelParams,
    pub human: Model,
    classes: (u8, u8),
    self_samples: Samples,
    anchor_samples: Samples,
    /// Self-labelled pixels that disagreed with the human model and were dropped, in all.
    pub deferred: usize,
    pub retrains: usize,
}

impl SelfTraining {
    /// `None` if the model has no free and no lethal class to self-label with.
    pub fn new(human: Model, params: SelfLabelParams) -> Option<SelfTraining> {
        let classes = self_label_classes(&human.classes)?;
        Some(SelfTraining {
            params,
            human,
            classes,
            self_samples: Samples::default(),
            anchor_samples: Samples::default(),
            deferred: 0,
            retrains: 0,
        })
    }

    /// Adds one frame: its features, the human model's labels of it, and its stereo points.
    /// Returns the number of self-labelled pixels kept.
    /// `frame` is described under the human model's recipe; `camera` is its camera (same size).
    pub fn add_frame(
        &mut self,
        frame: &FrameFeatures,
        human: &LabelImage,
        camera: &PinholeCamera,
        points: &[[f32; 3]],
        heights: &[f32],
    ) -> usize {
        let mut mask = stereo_mask(camera, points, heights, &self.params, self.classes);
        self.deferred += defer_to_human(&mut mask, human, &self.params);
        let kept = mask.iter().filter(|&&m| m != 0).count();
        self.self_samples.add_frame(frame, &mask, self.params.per_frame);
        self.anchor_samples = Samples::default(); // the latest frame's anchors: the present scene
                                                  // Anchors outnumber self-labels several to one: the human model's decisions weigh more.
        self.anchor_samples.add_frame(frame, &anchors(human, &self.params), self.params.per_frame * 6);
        trim(&mut self.self_samples, self.params.max_samples);
        kept
    }

    pub fn self_samples(&self) -> usize {
        self.self_samples.len()
    }

    /// A model trained from the human model (warm start) on anchors plus self-labels. Its
    /// untaught threshold is the default: it was taught on no frame a human chose, so none can
    /// calibrate it.
    pub fn retrain(&mut self, backbone: &dyn Backbone) -> Result<Model, crate::model::FitError> {
        let mut all = self.anchor_samples.clone();
        all.extend(&self.self_samples);
        let m = Model::fit(backbone, &all, self.human.classes.clone(), Some(&self.human))?;
        self.retrains += 1;
        Ok(m)
    }
}

/// Keeps the newest `max` samples.
fn trim(s: &mut Samples, max: usize) {
    if s.len() > max {
        let drop = s.len() - max;
        s.features.drain(..drop * s.dim);
        s.labels.drain(..drop);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: PinholeCamera = PinholeCamera { width: 8, height: 4, fx: 4.0, fy: 4.0, cx: 4.0, cy: 2.0 };

    #[test]
    fn stereo_labels_and_human_precedence() {
        let p = SelfLabelParams::default();
        // A high point in pixel (5, 2), flat ground in (2, 2), a 10 cm tuft (neither) in (3, 2),
        // and a flat point too far away.
        let pts = [[0.5, 0.0, 2.0], [-1.0, 0.0, 2.0], [-0.5, 0.0, 2.0], [-2.0, 0.0, 8.0]];
        let heights = [0.5, 0.0, 0.1, 0.0];
        let mask = stereo_mask(&CAM, &pts, &heights, &p, (1, 2));
        assert_eq!((mask[2 * 8 + 5], mask[2 * 8 + 2], mask[2 * 8 + 3], mask[2 * 8 + 3]), (2, 1, 0, 0));
        assert_eq!(mask.iter().filter(|&&m| m != 0).count(), 2);
        // The human model is sure pixel (2, 2) is an obstacle (mud, say): the self-label goes.
        let n = 32;
        let mut human = LabelImage {
            width: 8,
            height: 4,
            label: vec![0; n],
            confidence: vec![0.0; n],
            probabilities: vec![],
            novelty: vec![5.0; n],
        };
        human.label[2 * 8 + 2] = 2;
        human.confidence[2 * 8 + 2] = 0.95;
        human.novelty[2 * 8 + 2] = 0.5;
        let mut m = mask.clone();
        assert_eq!(defer_to_human(&mut m, &human, &p), 1);
        assert_eq!((m[2 * 8 + 2], m[2 * 8 + 5]), (0, 2), "human wins where sure; stereo teaches where it is not");
        assert_eq!(anchors(&human, &p).iter().filter(|&&a| a == 2).count(), 1);
    }

    #[test]
    fn classes_for_self_labels() {
        let c = |id, cost| ClassInfo { id, name: format!("c{id}"), cost };
        assert_eq!(self_label_classes(&[c(1, 0), c(2, 70), c(3, 100)]), Some((1, 3)));
        assert_eq!(self_label_classes(&[c(1, 10), c(2, 100)]), None);
    }
}
