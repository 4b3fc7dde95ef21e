//! What every backbone honours: the [`Backbone`] trait, the [`FeatureGrid`] it returns and its
//! errors. A leaf module: backbones (`backbone`, `paper`) implement it, and the name registry
//! (`backbone::by_name`) picks one, without either importing the other.

use crate::efficientnet;
use crate::net_graph::NetGraph;
use crate::weights::WeightsError;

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

    /// Along one axis of `n` cells, pixel coordinate `p`: the cells before and after it and
    /// the weight of the one after.
    pub fn axis(&self, p: f32, n: usize) -> (usize, usize, f32) {
        let g = ((p - self.offset) / self.stride as f32).clamp(0.0, (n - 1) as f32);
        let i0 = g.floor() as usize;
        (i0, (i0 + 1).min(n - 1), g - i0 as f32)
    }

    /// Bilinear weights of the (up to) four cells around pixel (u, v): [(cell index, weight)].
    pub fn bilinear(&self, u: f32, v: f32) -> [(usize, f32); 4] {
        let (x0, x1, fx) = self.axis(u, self.cols);
        let (y0, y1, fy) = self.axis(v, self.rows);
        Self::corners(self.cols, (x0, x1, fx), (y0, y1, fy))
    }

    /// [`Self::bilinear`] from each axis's [`Self::axis`], so a caller walking rows and
    /// columns computes each axis once and gets the very same weights.
    pub fn corners(
        cols: usize,
        (x0, x1, fx): (usize, usize, f32),
        (y0, y1, fy): (usize, usize, f32),
    ) -> [(usize, f32); 4] {
        [
            (y0 * cols + x0, (1.0 - fx) * (1.0 - fy)),
            (y0 * cols + x1, fx * (1.0 - fy)),
            (y1 * cols + x0, (1.0 - fx) * fy),
            (y1 * cols + x1, fx * fy),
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
    /// The layers as data, for other compute paths (the GPU one) to run the same network;
    /// `None` where there is no such description (that path then falls back or refuses).
    fn graph(&self) -> Option<NetGraph<'_>> {
        None
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BackboneError {
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Net(#[from] efficientnet::NetError),
    #[error("unknown backbone {name:?} (known: {known}, and any of them on a frame shrunk n times as NAME/n, n from 2 to {max_downscale})")]
    Unknown { name: String, known: String, max_downscale: usize },
    #[error("backbone {0:?} has no trained weights yet: train or distil them first (random weights are never used as pretrained)")]
    Untrained(String),
    #[error("{path}: weights are for {found:?}, not {wanted:?}")]
    WrongWeights { path: String, found: String, wanted: String },
}
