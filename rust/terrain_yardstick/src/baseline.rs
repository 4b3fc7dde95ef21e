//! The peer every claim is measured against in the same run: colour and texture features with
//! logistic regression, no ConvNet (what the classifier issue found beating the paper's recipe
//! at every budget). Per pixel: CIELAB, the mean and spread of CIELAB over 7×7 and 15×15
//! windows, and the mean lightness gradient over 7×7 (16 values); a class-balanced softmax
//! (the same head the classifier uses) trained on the stroked pixels.

use rayon::prelude::*;
use terrain_learn::colour::{lab, lightness_gradient};
use terrain_learn::head::{Head, TrainError, TrainOptions};
use terrain_learn::Samples;

pub const DIM: usize = 16;

/// Window sums of `channels` planes by an integral image: the mean over the (2r+1)² window
/// around each pixel, clipped at the frame's edge.
fn box_mean(plane: &[f32], width: usize, height: usize, r: usize) -> Vec<f32> {
    let (w1, h1) = (width + 1, height + 1);
    let mut sum = vec![0.0f64; w1 * h1];
    for y in 0..height {
        let mut row = 0.0f64;
        for x in 0..width {
            row += plane[y * width + x] as f64;
            sum[(y + 1) * w1 + x + 1] = sum[y * w1 + x + 1] + row;
        }
    }
    let mut out = vec![0.0f32; width * height];
    out.par_chunks_mut(width.max(1)).enumerate().for_each(|(y, o)| {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(height));
        for (x, o) in o.iter_mut().enumerate() {
            let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(width));
            let s = sum[y1 * w1 + x1] - sum[y0 * w1 + x1] - sum[y1 * w1 + x0] + sum[y0 * w1 + x0];
            *o = (s / ((y1 - y0) * (x1 - x0)) as f64) as f32;
        }
    });
    out
}

/// The 16 values per pixel (pixel-major).
pub fn features(rgb: &[u8], width: usize, height: usize) -> Vec<f32> {
    let l = lab(rgb);
    let n = width * height;
    let mut planes: Vec<Vec<f32>> = (0..3).map(|c| (0..n).map(|k| l[3 * k + c]).collect()).collect();
    let base = planes.clone();
    for r in [3, 7] {
        for plane in &base {
            let m = box_mean(plane, width, height, r);
            let sq: Vec<f32> = plane.iter().map(|v| v * v).collect();
            let m2 = box_mean(&sq, width, height, r);
            planes.push(m2.iter().zip(&m).map(|(q, m)| (q - m * m).max(0.0).sqrt()).collect());
            planes.push(m);
        }
    }
    planes.push(box_mean(&lightness_gradient(&l, width, height), width, height, 3));
    (0..n).flat_map(|k| planes.iter().map(move |p| p[k])).collect()
}

/// A baseline model: the head on [`features`].
pub struct ColourTexture {
    head: Head,
}

impl ColourTexture {
    /// Trains on the stroked pixels of frames `(rgb, width, height, mask)` (`mask`: class ids,
    /// 0 none), at most `max_per_class` of a class per frame, evenly spread.
    pub fn train(frames: &[(&[u8], usize, usize, &[u8])], max_per_class: usize) -> Result<ColourTexture, TrainError> {
        let mut s = Samples { dim: DIM, ..Default::default() };
        for &(rgb, width, height, mask) in frames {
            let f = features(rgb, width, height);
            for class in 1..=255u8 {
                let px: Vec<usize> = (0..mask.len()).filter(|&k| mask[k] == class).collect();
                let step = (px.len() as f64 / max_per_class.max(1) as f64).max(1.0);
                let mut t = 0.0;
                while (t as usize) < px.len() {
                    let k = px[t as usize];
                    s.features.extend_from_slice(&f[k * DIM..(k + 1) * DIM]);
                    s.labels.push(class);
                    t += step;
                }
            }
        }
        Ok(ColourTexture { head: Head::train(&s, None, &TrainOptions { iterations: 50, ..Default::default() })? })
    }

    /// The winning class id per pixel.
    pub fn label(&self, rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
        let f = features(rgb, width, height);
        let mut out = vec![0u8; width * height];
        out.par_chunks_mut(1024).enumerate().for_each_init(Vec::new, |p, (b, o)| {
            for (i, o) in o.iter_mut().enumerate() {
                let k = b * 1024 + i;
                self.head.probabilities(&f[k * DIM..(k + 1) * DIM], p);
                let best = (0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap_or(0);
                *o = self.head.classes[best];
            }
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_means_and_a_colour_split() {
        let (w, h) = (5, 3);
        let plane: Vec<f32> = (0..w * h).map(|k| k as f32).collect();
        let m = box_mean(&plane, w, h, 1);
        // Centre (2, 1): the mean of 1..3, 6..8, 11..13 = 7; corner (0, 0): mean of 0, 1, 5, 6.
        assert_eq!((m[7], m[0]), (7.0, 3.0));
        // Green left, grey right, a few strokes each: every pixel right.
        let (w, h) = (64, 32);
        let rgb: Vec<u8> =
            (0..w * h).flat_map(|k| if k % w < 32 { [40u8, 160, 40] } else { [128u8, 128, 128] }).collect();
        let mask: Vec<u8> = (0..w * h)
            .map(|k| match (k % w, k / w) {
                (8, 10..=20) => 1,
                (50, 10..=20) => 2,
                _ => 0,
            })
            .collect();
        let m = ColourTexture::train(&[(&rgb, w, h, &mask)], 1000).unwrap();
        let l = m.label(&rgb, w, h);
        assert!(l.iter().enumerate().all(|(k, &c)| c == if k % w < 32 { 1 } else { 2 }));
    }
}
