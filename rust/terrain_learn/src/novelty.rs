//! Novelty: how far a feature lies from anything labelled, in units of how far labelled
//! features lie from each other. Computed against a fixed set of prototypes (an evenly spread,
//! class-balanced subset of the training features), in the head's standardised space.

use crate::head::Head;
use crate::training_samples::Samples;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use terrain_features::ops::PackedMatrix;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Novelty {
    /// Standardised prototype features.
    pub prototypes: Vec<Vec<f32>>,
    /// Novelty 1.0: the 95th percentile of the labelled pixels' own distances to their nearest
    /// other prototype — so 1 is "as far out as the labelled pixels themselves go".
    pub scale: f32,
    /// The novelty above which a pixel is untaught: at least
    /// [`crate::classify::DEFAULT_UNTAUGHT_NOVELTY`], raised by [`crate::Model::calibrate_untaught`]
    /// to what the frames the strokes were painted on reach (absent from older model files:
    /// the default).
    #[serde(default = "default_untaught")]
    pub untaught: f32,
}

fn default_untaught() -> f32 {
    crate::classify::DEFAULT_UNTAUGHT_NOVELTY
}

pub const MAX_PROTOTYPES: usize = 256;

/// Squared Euclidean distance.
pub(crate) fn dist2(a: &[f32], b: &[f32]) -> f32 {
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
                prototypes.push(head.standardised(f));
                t += step;
            }
        }
        // Up to 2000 labelled pixels, evenly spread, each against the prototypes other than
        // itself (a sample that is a prototype would otherwise score 0).
        let step = (samples.len() as f64 / 2000.0).max(1.0);
        let mut nn = Vec::new();
        let mut t = 0.0;
        while (t as usize) < samples.len() {
            let f = samples.row(t as usize);
            let z = head.standardised(f);
            let d = prototypes.iter().map(|p| dist2(p, &z)).filter(|&d| d > 1e-9).fold(f32::INFINITY, f32::min);
            if d.is_finite() {
                nn.push(d.sqrt());
            }
            t += step;
        }
        nn.sort_by(f32::total_cmp);
        let scale = nn.get(nn.len() * 95 / 100).copied().unwrap_or(1.0).max(1e-3);
        Novelty { prototypes, scale, untaught: default_untaught() }
    }

    /// Novelty of a raw feature vector: distance to the nearest prototype / `scale`.
    pub fn score(&self, head: &Head, f: &[f32]) -> f32 {
        let z = head.standardised(f);
        self.prototypes.iter().map(|p| dist2(p, &z)).fold(f32::INFINITY, f32::min).sqrt() / self.scale
    }
}

impl Novelty {
    /// Novelty of every row of `features` (n × d, raw), as one GEMM:
    /// |z − p|² = |z|² + (|p|² − 2 z·p) over all prototypes p, the bracket summed by the
    /// convolutions' packed GEMM (FMA) from |p|² as its bias.
    pub fn score_all(&self, head: &Head, features: &[f32], d: usize) -> Vec<f32> {
        let n = features.len() / d;
        let m = self.prototypes.len();
        if m == 0 {
            return vec![f32::INFINITY; n];
        }
        let mut z = vec![0.0f32; n * d];
        z.par_chunks_mut(d).zip(features.par_chunks_exact(d)).for_each(|(z, f)| {
            for (z, (x, (mu, s))) in z.iter_mut().zip(f.iter().zip(head.mean.iter().zip(&head.std))) {
                *z = (x - mu) / s;
            }
        });
        // −2·prototypes, transposed to d × m.
        let mut minus_2p = vec![0.0f32; d * m];
        for (j, q) in self.prototypes.iter().enumerate() {
            for (i, v) in q.iter().enumerate() {
                minus_2p[i * m + j] = -2.0 * v;
            }
        }
        let weights = PackedMatrix::new(&minus_2p, d, m);
        let pn: Vec<f32> = self.prototypes.iter().map(|q| q.iter().map(|v| v * v).sum()).collect();
        const BLOCK: usize = 256;
        let mut out = vec![0.0f32; n];
        out.par_chunks_mut(BLOCK).enumerate().for_each_init(Vec::new, |part, (b, o)| {
            let zb = &z[b * BLOCK * d..(b * BLOCK + o.len()) * d];
            part.resize(o.len() * m, 0.0);
            weights.multiply_into(zb, &pn, part);
            for (r, o) in o.iter_mut().enumerate() {
                let zn: f32 = zb[r * d..(r + 1) * d].iter().map(|v| v * v).sum();
                let best = part[r * m..(r + 1) * m].iter().fold(f32::INFINITY, |a, &v| a.min(v));
                *o = (zn + best).max(0.0).sqrt() / self.scale;
            }
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_scores_match_one_by_one() {
        let mut s = Samples { dim: 3, ..Default::default() };
        for i in 0..40 {
            s.features.extend_from_slice(&[(i % 7) as f32, (i % 3) as f32 * 0.5, i as f32 * 0.1]);
            s.labels.push(1 + (i % 2) as u8);
        }
        let head = Head::train(&s, None, &Default::default()).unwrap();
        let nov = Novelty::fit(&s, &head);
        let probe: Vec<f32> = (0..30).map(|i| (i as f32 * 0.37).sin() * 4.0).collect();
        let all = nov.score_all(&head, &probe, 3);
        for (i, f) in probe.chunks(3).enumerate() {
            assert!(
                (all[i] - nov.score(&head, f)).abs() < 1e-3 * all[i].max(1.0),
                "{} vs {}",
                all[i],
                nov.score(&head, f)
            );
        }
        // Far from everything labelled scores high; a labelled point scores ~0.
        assert!(nov.score(&head, &[100.0, 100.0, 100.0]) > 10.0);
        assert!(nov.score(&head, s.row(0)) < 1e-3);
    }
}
