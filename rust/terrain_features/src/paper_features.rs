//! The paper's network (§3.1), exactly: 3×119×119 input with the mean RGB subtracted; conv 64
//! filters 8×8 stride 4 → ReLU → max-pool 2×2 stride 2 (64×14×14) → conv 96 filters 5×5 →
//! ReLU → max-pool 2×2 stride 2 (96×5×5); for ImageNet training only, 2400 → 1536 → 1000. The
//! feature extractor is the conv part, run densely over whole frames (stride 16 px; a 59×59
//! patch gives exactly one 96-vector).
//!
//! Its ImageNet training (or distillation) is separate work; until a file of trained weights
//! exists, [`crate::backbone::by_name`] refuses "paper" rather than run random weights.

use crate::contract::{Backbone, BackboneError, FeatureGrid};
use crate::net_graph::{Activation, NetGraph, Op};
use crate::ops::{max_pool2, relu, Conv, Map};
use crate::weights::{self, Tensor};
use std::collections::BTreeMap;
use std::path::Path;

pub const NAME: &str = "paper";

pub struct PaperNet {
    conv1: Conv,
    conv2: Conv,
    /// Mean RGB (0–255) subtracted from every pixel, computed on the training images.
    mean_rgb: [f32; 3],
}

fn tensor<'a>(w: &'a BTreeMap<String, Tensor>, name: &str, shape: &[usize]) -> Result<&'a [f32], BackboneError> {
    let t = w.get(name).ok_or_else(|| BackboneError::Net(crate::efficientnet::NetError::Missing(name.into())))?;
    if t.shape != shape {
        return Err(BackboneError::Net(crate::efficientnet::NetError::Shape {
            name: name.into(),
            got: t.shape.clone(),
            want: shape.to_vec(),
        }));
    }
    Ok(&t.data)
}

fn valid(w: &[f32], b: &[f32], shape: [usize; 4], stride: usize) -> Conv {
    let mut c = Conv::from_torch(w, &shape, stride, None);
    c.bias = b.to_vec();
    c.same = false;
    c
}

impl PaperNet {
    /// From tensors `conv1.weight` [64,3,8,8], `conv1.bias`, `conv2.weight` [96,64,5,5],
    /// `conv2.bias`, `input_mean_rgb` [3].
    pub fn from_weights(w: &BTreeMap<String, Tensor>) -> Result<PaperNet, BackboneError> {
        let m = tensor(w, "input_mean_rgb", &[3])?;
        Ok(PaperNet {
            conv1: valid(tensor(w, "conv1.weight", &[64, 3, 8, 8])?, tensor(w, "conv1.bias", &[64])?, [64, 3, 8, 8], 4),
            conv2: valid(
                tensor(w, "conv2.weight", &[96, 64, 5, 5])?,
                tensor(w, "conv2.bias", &[96])?,
                [96, 64, 5, 5],
                1,
            ),
            mean_rgb: [m[0], m[1], m[2]],
        })
    }

    /// conv1 (8×8 stride 4), conv2 (5×5), both VALID, each followed by ReLU and 2×2 max-pool.
    pub fn convs(&self) -> [&Conv; 2] {
        [&self.conv1, &self.conv2]
    }

    pub fn mean_rgb(&self) -> [f32; 3] {
        self.mean_rgb
    }

    pub fn features(&self, rgb: &[u8], width: usize, height: usize) -> Map {
        let x = Map {
            h: height,
            w: width,
            c: 3,
            data: rgb.iter().enumerate().map(|(i, &v)| v as f32 - self.mean_rgb[i % 3]).collect(),
        };
        let mut y = self.conv1.forward(&x);
        relu(&mut y);
        let mut y = self.conv2.forward(&max_pool2(&y));
        relu(&mut y);
        max_pool2(&y)
    }
}

/// The paper backbone with trained weights loaded from a file whose metadata says so.
pub struct PaperFeatures {
    net: PaperNet,
    sha256: String,
}

impl PaperFeatures {
    pub fn load(path: &Path) -> Result<Self, BackboneError> {
        if !path.exists() {
            return Err(BackboneError::Untrained(NAME.into()));
        }
        let w = weights::load(path)?;
        let found = w.metadata.get("backbone").cloned().unwrap_or_default();
        if found != NAME {
            return Err(BackboneError::WrongWeights { path: path.display().to_string(), found, wanted: NAME.into() });
        }
        Ok(PaperFeatures { net: PaperNet::from_weights(&w.tensors)?, sha256: w.sha256 })
    }

    pub fn net(&self) -> &PaperNet {
        &self.net
    }
}

impl Backbone for PaperFeatures {
    fn name(&self) -> &str {
        NAME
    }
    fn weights_sha256(&self) -> &str {
        &self.sha256
    }
    fn dim(&self) -> usize {
        96
    }
    fn stride(&self) -> usize {
        16
    }
    fn receptive_field(&self) -> usize {
        59
    }
    fn features(&self, rgb: &[u8], width: usize, height: usize) -> FeatureGrid {
        let m = self.net.features(rgb, width, height);
        // Output cell j pools conv2 cells 2j, 2j+1, which see input pixels 16j … 16j + 59.
        FeatureGrid { rows: m.h, cols: m.w, dim: m.c, stride: 16, offset: 29.0, data: m.data }
    }
    fn graph(&self) -> Option<NetGraph<'_>> {
        let [conv1, conv2] = self.net.convs();
        let ops = vec![
            Op::Conv { input: 0, conv: conv1, act: Activation::Relu, skip: None },
            Op::MaxPool2 { input: 1 },
            Op::Conv { input: 2, conv: conv2, act: Activation::Relu, skip: None },
            Op::MaxPool2 { input: 3 },
        ];
        Some(NetGraph { input_sub: self.net.mean_rgb(), input_mul: [1.0; 3], ops, stride: 16, offset: 29.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Shapes only: these weights are arbitrary test values, never used as a backbone.
    fn arbitrary() -> BTreeMap<String, Tensor> {
        let t = |shape: Vec<usize>| {
            let n = shape.iter().product();
            Tensor { shape, data: (0..n).map(|i| ((i * 2654435761usize) % 1000) as f32 / 1000.0 - 0.5).collect() }
        };
        [
            ("conv1.weight", vec![64, 3, 8, 8]),
            ("conv1.bias", vec![64]),
            ("conv2.weight", vec![96, 64, 5, 5]),
            ("conv2.bias", vec![96]),
            ("input_mean_rgb", vec![3]),
        ]
        .into_iter()
        .map(|(k, s)| (k.to_string(), t(s)))
        .collect()
    }

    #[test]
    fn section_3_1_shapes() {
        let net = PaperNet::from_weights(&arbitrary()).unwrap();
        let x = vec![100u8; 119 * 119 * 3];
        let m = net.features(&x, 119, 119);
        assert_eq!((m.h, m.w, m.c), (5, 5, 96), "96×5×5 = the 2400-vector of §3.1");
        // One 59×59 patch → exactly one 96-vector.
        let p = net.features(&vec![100u8; 59 * 59 * 3], 59, 59);
        assert_eq!((p.h, p.w, p.c), (1, 1, 96));
    }

    #[test]
    fn untrained_is_refused() {
        let err =
            crate::backbone::by_name("paper", Path::new("/nonexistent/paper.safetensors")).err().unwrap().to_string();
        assert!(err.contains("no trained weights yet"), "{err}");
    }
}
