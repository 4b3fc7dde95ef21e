//! Backbones behind one trait: a frozen ImageNet ConvNet run fully convolutionally over the
//! whole frame, giving a grid of feature vectors (no per-patch loop).

use crate::efficientnet::{self, EfficientNetLite0};
use crate::ops::Map;
use crate::weights::{self, WeightsError};
use std::path::Path;

/// Features on a regular grid over the image: cell (i, j) is centred on pixel
/// (stride·j + offset, stride·i + offset).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureGrid {
    pub rows: usize,
    pub cols: usize,
    pub dim: usize,
    /// Pixels between cell centres.
    pub stride: usize,
    /// Pixel coordinate of cell 0's centre.
    pub offset: f32,
    /// rows × cols × dim, row-major.
    pub data: Vec<f32>,
}

impl FeatureGrid {
    pub fn cell(&self, i: usize, j: usize) -> &[f32] {
        let k = (i * self.cols + j) * self.dim;
        &self.data[k..k + self.dim]
    }

    /// Bilinear weights of the (up to) four cells around pixel (u, v): [(cell index, weight)].
    pub fn bilinear(&self, u: f32, v: f32) -> [(usize, f32); 4] {
        let gx = ((u - self.offset) / self.stride as f32).clamp(0.0, (self.cols - 1) as f32);
        let gy = ((v - self.offset) / self.stride as f32).clamp(0.0, (self.rows - 1) as f32);
        let (x0, y0) = (gx.floor() as usize, gy.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.cols - 1), (y0 + 1).min(self.rows - 1));
        let (fx, fy) = (gx - x0 as f32, gy - y0 as f32);
        [
            (y0 * self.cols + x0, (1.0 - fx) * (1.0 - fy)),
            (y0 * self.cols + x1, fx * (1.0 - fy)),
            (y1 * self.cols + x0, (1.0 - fx) * fy),
            (y1 * self.cols + x1, fx * fy),
        ]
    }

    /// The feature vector at pixel (u, v), bilinearly interpolated between cells.
    pub fn at_pixel(&self, u: f32, v: f32, out: &mut Vec<f32>) {
        out.clear();
        out.resize(self.dim, 0.0);
        for (k, w) in self.bilinear(u, v) {
            for (o, f) in out.iter_mut().zip(&self.data[k * self.dim..(k + 1) * self.dim]) {
                *o += w * f;
            }
        }
    }
}

/// A frozen feature extractor.
pub trait Backbone: Send + Sync {
    /// The name `--backbone` selects it by.
    fn name(&self) -> &str;
    /// sha256 of the weights file, recorded in models trained on these features.
    fn weights_sha256(&self) -> &str;
    /// Feature dimension, grid stride [px] and receptive field [px].
    fn dim(&self) -> usize;
    fn stride(&self) -> usize;
    fn receptive_field(&self) -> usize;
    /// Dense features over a whole RGB frame (interleaved, row-major).
    fn features(&self, rgb: &[u8], width: usize, height: usize) -> FeatureGrid;
    /// The concrete backbone, for other compute paths (the GPU one) that run the same layers.
    fn as_any(&self) -> &dyn std::any::Any;
}

#[derive(Debug, thiserror::Error)]
pub enum BackboneError {
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Net(#[from] efficientnet::NetError),
    #[error("unknown backbone {0:?} (known: efficientnet-lite0, paper)")]
    Unknown(String),
    #[error("backbone {0:?} has no trained weights yet: train or distil them first (random weights are never used as pretrained)")]
    Untrained(String),
    #[error("{path}: weights are for {found:?}, not {wanted:?}")]
    WrongWeights { path: String, found: String, wanted: String },
}

/// EfficientNet-Lite0 truncated after block 7, as a hypercolumn on a stride-4 grid: the outputs
/// of blocks 0 (stride 2, 16 channels: colour and fine texture) and 2 (stride 4, 24) averaged
/// over each cell, block 4 (stride 8, 40 channels, receptive field 67 px ≥ the paper's 59 × 59
/// patches) as is, and block 7 (stride 16, 80 channels, 147 px of context) bilinearly
/// upsampled: 160 values per cell. Fine taps keep surfaces apart whose larger context looks
/// alike at a distance (a far mud puddle and far gravel).
pub struct EfficientNetFeatures {
    net: EfficientNetLite0,
    sha256: String,
}

/// The blocks tapped, and where the network is truncated.
pub const TAPS: [usize; 4] = [0, 2, 4, 7];
/// The tap whose grid the hypercolumn uses; the GPU path assembles the same channel blocks.
pub const BASE_TAP: usize = 2;

impl EfficientNetFeatures {
    pub fn load(path: &Path) -> Result<Self, BackboneError> {
        let w = weights::load(path)?;
        let found = w.metadata.get("backbone").cloned().unwrap_or_default();
        if found != efficientnet::NAME {
            return Err(BackboneError::WrongWeights { path: path.display().to_string(), found, wanted: efficientnet::NAME.into() });
        }
        Ok(EfficientNetFeatures { net: EfficientNetLite0::from_weights(&w.tensors, TAPS[TAPS.len() - 1] + 1)?, sha256: w.sha256 })
    }

    /// The truncated network whose taps [`TAPS`] make the hypercolumn.
    pub fn net(&self) -> &EfficientNetLite0 {
        &self.net
    }
}


/// `fine` (stride s / f) averaged over f × f blocks onto the grid of `base`.
pub fn pooled(base: &Map, fine: &Map) -> Map {
    let f = fine.h.div_ceil(base.h).max(1);
    let mut out = Map::zeros(base.h, base.w, fine.c);
    for y in 0..base.h {
        for x in 0..base.w {
            let dst = &mut out.data[(y * base.w + x) * fine.c..(y * base.w + x + 1) * fine.c];
            let mut n = 0.0f32;
            for fy in y * f..((y + 1) * f).min(fine.h) {
                for fx in x * f..((x + 1) * f).min(fine.w) {
                    dst.iter_mut().zip(fine.at(fy, fx)).for_each(|(d, v)| *d += v);
                    n += 1.0;
                }
            }
            dst.iter_mut().for_each(|d| *d /= n.max(1.0));
        }
    }
    out
}

/// Channel-wise concatenation of maps of one size.
fn concat(maps: &[Map]) -> Map {
    let (h, w) = (maps[0].h, maps[0].w);
    let c: usize = maps.iter().map(|m| m.c).sum();
    let mut out = Map::zeros(h, w, c);
    for p in 0..h * w {
        let mut at = p * c;
        for m in maps {
            out.data[at..at + m.c].copy_from_slice(&m.data[p * m.c..(p + 1) * m.c]);
            at += m.c;
        }
    }
    out
}

/// Bilinear resampling of `coarse` (stride `sc` px) onto the grid of `fine` (stride `sf` px),
/// matching cell centres (a stride-s SAME stack centres cell j near s·j + (s − 1)/2).
pub fn upsampled(fine: &Map, sf: usize, coarse: &Map, sc: usize) -> Map {
    let c = coarse.c;
    let centre = |j: usize, s: usize| s as f32 * j as f32 + (s as f32 - 1.0) / 2.0;
    let coord = |j: usize, n: usize| ((centre(j, sf) - (sc as f32 - 1.0) / 2.0) / sc as f32).clamp(0.0, (n - 1) as f32);
    let mut out = Map::zeros(fine.h, fine.w, c);
    for y in 0..fine.h {
        let gy = coord(y, coarse.h);
        let (y0, fy) = (gy.floor() as usize, gy - gy.floor());
        let y1 = (y0 + 1).min(coarse.h - 1);
        for x in 0..fine.w {
            let gx = coord(x, coarse.w);
            let (x0, fx) = (gx.floor() as usize, gx - gx.floor());
            let x1 = (x0 + 1).min(coarse.w - 1);
            let dst = &mut out.data[(y * fine.w + x) * c..(y * fine.w + x + 1) * c];
            for (k, d) in dst.iter_mut().enumerate() {
                *d = (1.0 - fy) * ((1.0 - fx) * coarse.at(y0, x0)[k] + fx * coarse.at(y0, x1)[k]) + fy * ((1.0 - fx) * coarse.at(y1, x0)[k] + fx * coarse.at(y1, x1)[k]);
            }
        }
    }
    out
}

impl Backbone for EfficientNetFeatures {
    fn name(&self) -> &str {
        efficientnet::NAME
    }
    fn weights_sha256(&self) -> &str {
        &self.sha256
    }
    fn dim(&self) -> usize {
        TAPS.iter().map(|&t| efficientnet::BLOCKS[t].4).sum()
    }
    fn stride(&self) -> usize {
        efficientnet::geometry_after(BASE_TAP).0
    }
    fn receptive_field(&self) -> usize {
        efficientnet::geometry_after(TAPS[TAPS.len() - 1]).1
    }
    fn features(&self, rgb: &[u8], width: usize, height: usize) -> FeatureGrid {
        let taps = self.net.features_at(&EfficientNetLite0::input(rgb, width, height), &TAPS);
        // Grid of block 2 (stride 4): finer than the paper's needs, so small and far obstacles
        // keep their own cells; deeper taps are upsampled onto it, block 0 averaged into it.
        let stride = |t: usize| efficientnet::geometry_after(t).0;
        let base = &taps[1];
        let m = concat(&[pooled(base, &taps[0]), base.clone(), upsampled(base, stride(2), &taps[2], stride(4)), upsampled(base, stride(2), &taps[3], stride(7))]);
        let stride = self.stride();
        // A SAME-padded stride-s stack centres cell j at about s·j + (s − 1)/2.
        FeatureGrid { rows: m.h, cols: m.w, dim: m.c, stride, offset: (stride as f32 - 1.0) / 2.0, data: m.data }
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// A backbone by name with its weights file. "paper" needs a file of trained `paper` weights
/// (see [`crate::paper`]); without one it is an error, never random weights passed off as
/// pretrained.
pub fn by_name(name: &str, weights: &Path) -> Result<Box<dyn Backbone>, BackboneError> {
    match name {
        "efficientnet-lite0" => Ok(Box::new(EfficientNetFeatures::load(weights)?)),
        "paper" => Ok(Box::new(crate::paper::PaperFeatures::load(weights)?)),
        other => Err(BackboneError::Unknown(other.into())),
    }
}

/// The shipped default weights (stem + blocks 0-7, in the repository).
pub fn default_weights() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/efficientnet-lite0-blocks8.safetensors")
}

/// The shipped weights of the backbone `name`: EfficientNet-Lite0's, or for `paper` the conv
/// layers distilled from it (`models/paper-distilled.safetensors`, see models/README.md).
pub fn default_weights_for(name: &str) -> std::path::PathBuf {
    match name {
        "paper" => default_weights().with_file_name("paper-distilled.safetensors"),
        _ => default_weights(),
    }
}
