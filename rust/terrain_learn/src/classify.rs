//! Dense labels: the head and novelty on every backbone cell, then per-pixel probabilities by
//! bilinear upsampling of the cell probabilities (and novelty), argmax per pixel.

use crate::model::Model;
use rayon::prelude::*;
use terrain_features::backbone::FeatureGrid;

/// Class id 0 in a label image: too novel or too uncertain to say.
pub const UNKNOWN: u8 = 0;

#[derive(Debug, Clone)]
pub struct LabelImage {
    pub width: usize,
    pub height: usize,
    /// Class id per pixel ([`UNKNOWN`] where the model abstains).
    pub label: Vec<u8>,
    /// Probability of the chosen class (before abstaining).
    pub confidence: Vec<f32>,
    /// Per class (in `Model::head.classes` order), its probability per pixel.
    pub probabilities: Vec<Vec<f32>>,
    pub novelty: Vec<f32>,
}

/// When to abstain: below `min_confidence` or above `max_novelty`.
#[derive(Debug, Clone, Copy)]
pub struct Abstain {
    pub min_confidence: f32,
    pub max_novelty: f32,
}

impl Default for Abstain {
    fn default() -> Self {
        Abstain { min_confidence: 0.0, max_novelty: f32::INFINITY }
    }
}

pub fn classify(model: &Model, grid: &FeatureGrid, width: usize, height: usize, abstain: Abstain) -> LabelImage {
    let k = model.head.classes.len();
    let cells = grid.rows * grid.cols;
    // Per cell: k probabilities, then novelty.
    let novelty_cells = model.novelty.score_all(&model.head, &grid.data, grid.dim);
    let per_cell: Vec<Vec<f32>> = (0..cells)
        .into_par_iter()
        .map(|c| {
            let f = &grid.data[c * grid.dim..(c + 1) * grid.dim];
            let mut p = Vec::with_capacity(k + 1);
            model.head.probabilities(f, &mut p);
            p.push(novelty_cells[c]);
            p
        })
        .collect();
    let mut probabilities = vec![vec![0.0f32; width * height]; k];
    let mut novelty = vec![0.0f32; width * height];
    let mut label = vec![UNKNOWN; width * height];
    let mut confidence = vec![0.0f32; width * height];
    for v in 0..height {
        for u in 0..width {
            let px = v * width + u;
            let mut acc = vec![0.0f32; k + 1];
            for (cell, w) in grid.bilinear(u as f32, v as f32) {
                acc.iter_mut().zip(&per_cell[cell]).for_each(|(a, p)| *a += w * p);
            }
            let (best, &p) = acc[..k].iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
            for c in 0..k {
                probabilities[c][px] = acc[c];
            }
            novelty[px] = acc[k];
            confidence[px] = p;
            if p >= abstain.min_confidence && acc[k] <= abstain.max_novelty {
                label[px] = model.head.classes[best];
            }
        }
    }
    LabelImage { width, height, label, confidence, probabilities, novelty }
}

/// The paper's figures' tint over interleaved RGB: green where the class is free (cost < 50),
/// red where it costs, grey where the model abstains.
pub fn overlay(rgb: &[u8], labels: &LabelImage, model: &Model) -> Vec<u8> {
    let mut out = rgb.to_vec();
    for (i, px) in out.chunks_exact_mut(3).enumerate() {
        let tint = match labels.label[i] {
            UNKNOWN => [128u16, 128, 128],
            id => match model.class(id).map(|c| c.cost) {
                Some(c) if c < 50 => [30, 200, 60],
                _ => [230, 30, 30],
            },
        };
        for k in 0..3 {
            px[k] = ((px[k] as u16 + tint[k]) / 2) as u8;
        }
    }
    out
}
