//! The trained conv layers as the classifier's weight format: a safetensors file with
//! `conv1.weight` [64,3,8,8], `conv1.bias`, `conv2.weight` [96,64,5,5], `conv2.bias`,
//! `input_mean_rgb` [3] and metadata `backbone = paper` plus how it was made — what
//! `terrain_features::paper_features::PaperFeatures::load` (`--backbone paper`) reads.

use crate::burn_net::PaperNet;
use burn::tensor::backend::Backend;
use burn::tensor::Tensor;
use std::collections::BTreeMap;
use std::path::Path;
use terrain_features::weights::{self, Tensor as WTensor, WeightsError};

fn tensor<B: Backend, const D: usize>(t: Tensor<B, D>) -> WTensor {
    let shape = t.dims().to_vec();
    WTensor { shape, data: t.into_data().convert::<f32>().to_vec::<f32>().expect("f32 data") }
}

/// Writes the feature extractor of `net`, trained on (pixel − mean) · `pixel_scale`, to `path`
/// (temp file + rename); `provenance` goes into the metadata beside `backbone = paper`.
pub fn export<B: Backend>(
    net: &PaperNet<B>,
    mean_rgb: [f32; 3],
    pixel_scale: f32,
    path: &Path,
    provenance: &BTreeMap<String, String>,
) -> Result<(), WeightsError> {
    let mut t = BTreeMap::new();
    // Trained on scaled pixels; the classifier feeds 0–255 − mean: conv1 takes the scale.
    t.insert("conv1.weight".to_string(), tensor(net.conv1.weight.val().mul_scalar(pixel_scale)));
    t.insert("conv1.bias".to_string(), tensor(net.conv1.bias.as_ref().expect("conv1 has a bias").val()));
    t.insert("conv2.weight".to_string(), tensor(net.conv2.weight.val()));
    t.insert("conv2.bias".to_string(), tensor(net.conv2.bias.as_ref().expect("conv2 has a bias").val()));
    t.insert("input_mean_rgb".to_string(), WTensor { shape: vec![3], data: mean_rgb.to_vec() });
    let mut meta = provenance.clone();
    meta.insert("backbone".into(), terrain_features::paper_features::NAME.into());
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| WeightsError::Io { path: dir.display().to_string(), source })?;
    }
    weights::save(path, &t, &meta)
}
