//! Measuring a model against truth masks (class id per pixel, 0 = not evaluated), and the
//! learning curve: quality against the number of labelled pixels (the paper's Fig. 5, measured).

use crate::classify::{classify, Abstain};
use crate::frame::FrameFeatures;
use crate::model::{ClassInfo, Model};
use crate::training_samples::Samples;
use terrain_features::backbone::Backbone;

/// A frame to evaluate on: its features and its truth mask.
pub struct EvalFrame {
    pub frame: FrameFeatures,
    pub truth: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    pub accuracy: f64,
    /// (class id, IoU) for each class of the model.
    pub iou: Vec<(u8, f64)>,
}

impl Scores {
    pub fn mean_iou(&self) -> f64 {
        self.iou.iter().map(|x| x.1).sum::<f64>() / self.iou.len().max(1) as f64
    }
}

pub fn evaluate(model: &Model, frames: &[EvalFrame]) -> Scores {
    let classes = &model.head.classes;
    let (mut correct, mut total) = (0usize, 0usize);
    let mut inter = vec![0usize; classes.len()];
    let mut union = vec![0usize; classes.len()];
    for f in frames {
        let l = classify(model, &f.frame, Abstain::default());
        for (&p, &t) in l.label.iter().zip(&f.truth) {
            if t == 0 {
                continue;
            }
            total += 1;
            correct += (p == t) as usize;
            for (k, &c) in classes.iter().enumerate() {
                inter[k] += (p == c && t == c) as usize;
                union[k] += (p == c || t == c) as usize;
            }
        }
    }
    Scores {
        accuracy: correct as f64 / total.max(1) as f64,
        iou: classes.iter().enumerate().map(|(k, &c)| (c, inter[k] as f64 / union[k].max(1) as f64)).collect(),
    }
}

/// One point of the learning curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    pub labelled_pixels: usize,
    pub scores: Scores,
}

/// Trains on nested, evenly thinned subsets of `all` (2 % … 100 %) and scores each.
pub fn learning_curve(
    backbone: &dyn Backbone,
    all: &Samples,
    classes: &[ClassInfo],
    frames: &[EvalFrame],
    mut progress: impl FnMut(usize, usize),
) -> Vec<CurvePoint> {
    let shares: [f64; 8] = [0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0];
    let mut out = Vec::new();
    for (i, s) in shares.iter().enumerate() {
        let sub = all.every((1.0 / s).round().max(1.0) as usize);
        if out.last().is_some_and(|p: &CurvePoint| p.labelled_pixels == sub.len()) {
            continue;
        }
        if let Ok(model) = Model::fit(backbone, &sub, classes.to_vec(), None) {
            out.push(CurvePoint { labelled_pixels: sub.len(), scores: evaluate(&model, frames) });
        }
        progress(i + 1, shares.len());
    }
    out
}
