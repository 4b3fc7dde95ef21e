//! Novelty: how far a feature lies from anything labelled, in units of how far labelled
//! features lie from each other. Computed against a fixed set of prototypes (an evenly spread,
//! class-balanced subset of the training features), in the head's standardised space.

use crate::head::Head;
use crate::samples::Samples;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Novelty {
    /// Standardised prototype features.
    pub prototypes: Vec<Vec<f32>>,
    /// Median distance from a prototype to its nearest other prototype: novelty 1.0.
    pub scale: f32,
}

pub const MAX_PROTOTYPES: usize = 256;

fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl Novelty {
    pub fn fit(samples: &Samples, head: &Head) -> Novelty {
        let per_class = MAX_PROTOTYPES / head.classes.len().max(1);
        let mut prototypes = Vec::new();
        for &c in &head.classes {
            let rows: Vec<usize> = (0..samples.len()).filter(|&i| samples.labels[i] == c).collect();
            let step = (rows.len() as f64 / per_class as f64).max(1.0);
            let mut t = 0.0;
            while (t as usize) < rows.len() {
                let f = samples.row(rows[t as usize]);
                prototypes.push(f.iter().zip(head.mean.iter().zip(&head.std)).map(|(x, (m, s))| (x - m) / s).collect::<Vec<f32>>());
                t += step;
            }
        }
        let mut nn: Vec<f32> = (0..prototypes.len())
            .map(|i| (0..prototypes.len()).filter(|&j| j != i).map(|j| dist2(&prototypes[i], &prototypes[j])).fold(f32::INFINITY, f32::min).sqrt())
            .filter(|d| d.is_finite())
            .collect();
        nn.sort_by(f32::total_cmp);
        let scale = nn.get(nn.len() / 2).copied().unwrap_or(1.0).max(1e-3);
        Novelty { prototypes, scale }
    }

    /// Novelty of a raw feature vector: distance to the nearest prototype / `scale`.
    pub fn score(&self, head: &Head, f: &[f32]) -> f32 {
        let z: Vec<f32> = f.iter().zip(head.mean.iter().zip(&head.std)).map(|(x, (m, s))| (x - m) / s).collect();
        self.prototypes.iter().map(|p| dist2(p, &z)).fold(f32::INFINITY, f32::min).sqrt() / self.scale
    }
}
