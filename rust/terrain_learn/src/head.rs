//! The paper's single-layer perceptron: a multinomial logistic (softmax) layer on standardised
//! features, class-balanced, L2-regularised, trained full-batch by L-BFGS, each evaluation one
//! pass over the samples. Retraining warm-starts from the previous weights.

use crate::training_samples::Samples;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Head {
    /// Class ids, in the order of the weight rows.
    pub classes: Vec<u8>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    /// classes × dim.
    pub weights: Vec<Vec<f32>>,
    pub bias: Vec<f32>,
}

pub use crate::train_options::TrainOptions;

/// Class-weighted cross-entropy + L2 of a softmax layer, and its gradient.
struct Objective<'a> {
    x: &'a [f32],
    n: usize,
    d: usize,
    k: usize,
    idx: &'a [usize],
    sw: &'a [f32],
    /// L2 penalty per feature (the options' `l2` times the prior's multiplier).
    l2: &'a [f32],
}

impl Objective<'_> {
    /// Loss and gradient in one pass over the samples: for a softmax layer with a handful of
    /// classes the work is memory-bound, so reading each feature row once (logits, softmax,
    /// residual, and its outer product into the gradient) is what makes training fast.
    fn eval(&self, w: &[f32], grad: &mut [f32]) -> f32 {
        let (d, k) = (self.d, self.k);
        // Weights per class as contiguous rows for the dot products: wt[c][j] = w[j*k + c].
        let wt: Vec<f32> = (0..k).flat_map(|c| (0..d).map(move |j| w[j * k + c])).collect();
        let mut gt = vec![0.0f32; k * d];
        let mut gb = vec![0.0f32; k];
        let mut loss = 0.0f64;
        let mut z = vec![0.0f32; k];
        for (i, x) in self.x.chunks_exact(d).enumerate().take(self.n) {
            for c in 0..k {
                z[c] = w[d * k + c] + dot(x, &wt[c * d..(c + 1) * d]);
            }
            softmax_rows(&mut z, k);
            loss -= (self.sw[i] * z[self.idx[i]].max(1e-12).ln()) as f64;
            z[self.idx[i]] -= 1.0;
            for c in 0..k {
                let r = z[c] * self.sw[i];
                gb[c] += r;
                gt[c * d..(c + 1) * d].iter_mut().zip(x).for_each(|(g, x)| *g += r * x);
            }
        }
        for j in 0..d {
            for c in 0..k {
                grad[j * k + c] = gt[c * d + j] + self.l2[j] * w[j * k + c];
                loss += 0.5 * (self.l2[j] * w[j * k + c] * w[j * k + c]) as f64;
            }
        }
        grad[d * k..].copy_from_slice(&gb);
        loss as f32
    }
}

/// Dot product with eight independent accumulators, so the compiler can keep it in SIMD lanes
/// (a single running sum is a dependency chain it may not reorder).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Limited-memory BFGS (7 pairs) with a backtracking Armijo line search.
fn lbfgs(f: &Objective, w: &mut [f32], iterations: usize) {
    const M: usize = 7;
    let mut g = vec![0.0f32; w.len()];
    let mut loss = f.eval(w, &mut g);
    let (mut s_hist, mut y_hist): (Vec<Vec<f32>>, Vec<Vec<f32>>) = (Vec::new(), Vec::new());
    let mut g_new = vec![0.0f32; w.len()];
    for _ in 0..iterations {
        if dot(&g, &g).sqrt() < 1e-5 {
            break;
        }
        // Two-loop recursion: direction = −H·g.
        let mut q = g.clone();
        let mut alpha = vec![0.0f32; s_hist.len()];
        for i in (0..s_hist.len()).rev() {
            let rho = 1.0 / dot(&y_hist[i], &s_hist[i]);
            alpha[i] = rho * dot(&s_hist[i], &q);
            q.iter_mut().zip(&y_hist[i]).for_each(|(q, y)| *q -= alpha[i] * y);
        }
        let gamma = s_hist
            .last()
            .map_or(1.0, |s| dot(s, y_hist.last().unwrap()) / dot(y_hist.last().unwrap(), y_hist.last().unwrap()));
        q.iter_mut().for_each(|v| *v *= gamma);
        for i in 0..s_hist.len() {
            let rho = 1.0 / dot(&y_hist[i], &s_hist[i]);
            let beta = rho * dot(&y_hist[i], &q);
            q.iter_mut().zip(&s_hist[i]).for_each(|(q, s)| *q += (alpha[i] - beta) * s);
        }
        let dir: Vec<f32> = q.iter().map(|v| -v).collect();
        let slope = dot(&dir, &g);
        if slope >= 0.0 {
            // Not a descent direction (numerical trouble): restart from steepest descent.
            s_hist.clear();
            y_hist.clear();
            continue;
        }
        let mut step = 1.0f32;
        let mut trial = w.to_vec();
        let mut new_loss;
        loop {
            trial.iter_mut().zip(w.iter().zip(&dir)).for_each(|(t, (w, d))| *t = w + step * d);
            new_loss = f.eval(&trial, &mut g_new);
            if new_loss <= loss + 1e-4 * step * slope || step < 1e-6 {
                break;
            }
            step *= 0.5;
        }
        let s: Vec<f32> = trial.iter().zip(w.iter()).map(|(a, b)| a - b).collect();
        let y: Vec<f32> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
        if dot(&s, &y) > 1e-10 {
            s_hist.push(s);
            y_hist.push(y);
            if s_hist.len() > M {
                s_hist.remove(0);
                y_hist.remove(0);
            }
        }
        w.copy_from_slice(&trial);
        g.copy_from_slice(&g_new);
        if (loss - new_loss).abs() < 1e-7 * loss.abs().max(1.0) {
            break;
        }
        loss = new_loss;
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrainError {
    #[error("need strokes of at least two classes, got {0:?}")]
    OneClass(Vec<u8>),
    #[error("no labelled pixels")]
    Empty,
}

fn softmax_rows(z: &mut [f32], k: usize) {
    for row in z.chunks_mut(k) {
        let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let mut s = 0.0;
        for v in row.iter_mut() {
            *v = (*v - m).exp();
            s += *v;
        }
        row.iter_mut().for_each(|v| *v /= s);
    }
}

/// What the head is told besides its samples.
#[derive(Debug, Clone, Copy, Default)]
pub struct Prior<'a> {
    /// Standardise with this mean and spread instead of the samples' own.
    pub standardise: Option<(&'a [f32], &'a [f32])>,
    /// Multipliers of the L2 penalty per feature (a small one lets a feature weigh more).
    pub penalty: Option<&'a [f32]>,
}

impl Head {
    /// Trains on `samples`; with `warm`, starts from its weights (and keeps its standardisation)
    /// when it has the same classes and dimension.
    pub fn train(samples: &Samples, warm: Option<&Head>, opt: &TrainOptions) -> Result<Head, TrainError> {
        Head::train_with(samples, warm, opt, &Prior::default())
    }

    /// [`Head::train`] with a prior: the frames' own spread to standardise by, and per-feature
    /// penalties.
    pub fn train_with(
        samples: &Samples,
        warm: Option<&Head>,
        opt: &TrainOptions,
        prior: &Prior,
    ) -> Result<Head, TrainError> {
        if samples.is_empty() {
            return Err(TrainError::Empty);
        }
        let mut classes: Vec<u8> = samples.labels.clone();
        classes.sort_unstable();
        classes.dedup();
        if classes.len() < 2 {
            return Err(TrainError::OneClass(classes));
        }
        let (n, d, k) = (samples.len(), samples.dim, classes.len());
        let warm = warm.filter(|h| h.classes == classes && h.mean.len() == d);
        let (mean, std) = match (warm, prior.standardise) {
            (Some(h), _) => (h.mean.clone(), h.std.clone()),
            (None, Some((m, s))) if m.len() == d && s.len() == d => {
                (m.to_vec(), s.iter().map(|s| s.max(1e-3)).collect())
            }
            _ => {
                let mut mean = vec![0.0f64; d];
                let mut sq = vec![0.0f64; d];
                for i in 0..n {
                    for (j, &v) in samples.row(i).iter().enumerate() {
                        mean[j] += v as f64;
                        sq[j] += (v as f64) * (v as f64);
                    }
                }
                let mean: Vec<f32> = mean.iter().map(|m| (m / n as f64) as f32).collect();
                let std = sq
                    .iter()
                    .zip(&mean)
                    .map(|(s, &m)| ((s / n as f64 - (m as f64).powi(2)).max(0.0).sqrt() as f32).max(1e-3))
                    .collect();
                (mean, std)
            }
        };
        let x: Vec<f32> = (0..n)
            .flat_map(|i| samples.row(i).iter().enumerate().map(|(j, &v)| (v - mean[j]) / std[j]).collect::<Vec<_>>())
            .collect();
        // One-hot targets and class-balancing sample weights: each class weighs the same in total.
        let idx: Vec<usize> = samples.labels.iter().map(|l| classes.binary_search(l).unwrap()).collect();
        let mut count = vec![0usize; k];
        idx.iter().for_each(|&c| count[c] += 1);
        let sw: Vec<f32> = idx.iter().map(|&c| 1.0 / (k as f32 * count[c] as f32)).collect();
        // Parameters as a (d+1) × k matrix, bias last.
        let mut w = vec![0.0f32; (d + 1) * k];
        if let Some(h) = warm {
            for c in 0..k {
                for j in 0..d {
                    w[j * k + c] = h.weights[c][j];
                }
                w[d * k + c] = h.bias[c];
            }
        }
        let l2: Vec<f32> = match prior.penalty {
            Some(p) if p.len() == d => p.iter().map(|p| opt.l2 * p).collect(),
            _ => vec![opt.l2; d],
        };
        let objective = Objective { x: &x, n, d, k, idx: &idx, sw: &sw, l2: &l2 };
        lbfgs(&objective, &mut w, opt.iterations);
        let weights = (0..k).map(|c| (0..d).map(|j| w[j * k + c]).collect()).collect();
        Ok(Head { classes, mean, std, weights, bias: w[d * k..].to_vec() })
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// A raw feature vector in the head's standardised space (each value less its mean, over
    /// its spread): where novelty's prototypes and the kinds' clusters live.
    pub fn standardised(&self, f: &[f32]) -> Vec<f32> {
        f.iter().zip(self.mean.iter().zip(&self.std)).map(|(x, (m, s))| (x - m) / s).collect()
    }

    /// Class probabilities of one raw feature vector, in `classes` order.
    pub fn probabilities(&self, f: &[f32], out: &mut Vec<f32>) {
        out.clear();
        for (w, b) in self.weights.iter().zip(&self.bias) {
            out.push(
                b + w
                    .iter()
                    .zip(f)
                    .zip(self.mean.iter().zip(&self.std))
                    .map(|((w, x), (m, s))| w * (x - m) / s)
                    .sum::<f32>(),
            );
        }
        softmax_rows(out, self.classes.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs(n: usize, shift: f32) -> Samples {
        // Two Gaussian-ish blobs in 4-D, class 1 around 0, class 2 around `shift`; 4:1 imbalance.
        let mut s = Samples { dim: 4, ..Default::default() };
        for i in 0..n {
            let class = if i % 5 == 0 { 2 } else { 1 };
            let c = if class == 2 { shift } else { 0.0 };
            for j in 0..4 {
                s.features.push(c + ((i * 7 + j * 13) % 17) as f32 / 17.0 - 0.5);
            }
            s.labels.push(class);
        }
        s
    }

    #[test]
    fn separates_and_balances_classes() {
        let s = blobs(1000, 1.5);
        let h = Head::train(&s, None, &TrainOptions::default()).unwrap();
        let mut p = Vec::new();
        let mut correct = [0, 0];
        let mut total = [0, 0];
        for i in 0..s.len() {
            h.probabilities(s.row(i), &mut p);
            let pred = h.classes[if p[0] > p[1] { 0 } else { 1 }];
            let c = (s.labels[i] - 1) as usize;
            total[c] += 1;
            correct[c] += (pred == s.labels[i]) as usize;
        }
        // The minority class is recalled as well as the majority.
        assert!(
            correct[0] as f64 / total[0] as f64 > 0.97 && correct[1] as f64 / total[1] as f64 > 0.97,
            "{correct:?} of {total:?}"
        );
    }

    #[test]
    fn warm_start_begins_where_it_left_off() {
        let s = blobs(500, 2.0);
        let h = Head::train(&s, None, &TrainOptions::default()).unwrap();
        let again = Head::train(&s, Some(&h), &TrainOptions { iterations: 0, ..Default::default() }).unwrap();
        assert_eq!(again.weights, h.weights);
        assert_eq!(again.mean, h.mean);
    }

    #[test]
    fn needs_two_classes() {
        let mut s = blobs(10, 1.0);
        s.labels.iter_mut().for_each(|l| *l = 1);
        assert_eq!(Head::train(&s, None, &TrainOptions::default()), Err(TrainError::OneClass(vec![1])));
        assert_eq!(Head::train(&Samples::default(), None, &TrainOptions::default()), Err(TrainError::Empty));
    }
}
