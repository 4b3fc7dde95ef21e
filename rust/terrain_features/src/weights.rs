//! The project's weight format: safetensors (float32, little-endian) with string metadata
//! recording the backbone, where the weights came from and under which licence. Files are
//! written atomically; loading verifies shapes and reports the file's sha256 so a model can
//! record exactly which weights it was trained on.

pub use crate::torch_legacy::Tensor;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a valid safetensors file: {why}")]
    Format { path: String, why: String },
    #[error("{path}: tensor {name} is {dtype:?}; only F32 is used")]
    Dtype { path: String, name: String, dtype: Dtype },
}

pub struct Weights {
    pub tensors: BTreeMap<String, Tensor>,
    pub metadata: BTreeMap<String, String>,
    /// sha256 of the file's bytes, hex.
    pub sha256: String,
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Writes `tensors` with `metadata` to `path` atomically (`terrain_core::atomic`).
pub fn save(
    path: &Path,
    tensors: &BTreeMap<String, Tensor>,
    metadata: &BTreeMap<String, String>,
) -> Result<(), WeightsError> {
    let io = |source| WeightsError::Io { path: path.display().to_string(), source };
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = tensors
        .iter()
        .map(|(k, t)| (k.clone(), t.data.iter().flat_map(|v| v.to_le_bytes()).collect(), t.shape.clone()))
        .collect();
    let views: Vec<(String, TensorView)> = bytes
        .iter()
        .map(|(k, b, s)| (k.clone(), TensorView::new(Dtype::F32, s.clone(), b).expect("shape matches data")))
        .collect();
    let meta: HashMap<String, String> = metadata.clone().into_iter().collect();
    let out = safetensors::serialize(views, &Some(meta))
        .map_err(|e| WeightsError::Format { path: path.display().to_string(), why: e.to_string() })?;
    terrain_core::atomic::write_atomic(path, &out).map_err(io)
}

pub fn load(path: &Path) -> Result<Weights, WeightsError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| WeightsError::Io { path: p.clone(), source })?;
    let fmt = |e: safetensors::SafeTensorError| WeightsError::Format { path: p.clone(), why: e.to_string() };
    let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(fmt)?;
    let st = SafeTensors::deserialize(&bytes).map_err(fmt)?;
    let mut tensors = BTreeMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(WeightsError::Dtype { path: p, name, dtype: view.dtype() });
        }
        let data = view.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        tensors.insert(name, Tensor { shape: view.shape().to_vec(), data });
    }
    let metadata = meta.metadata().clone().unwrap_or_default().into_iter().collect();
    Ok(Weights { tensors, metadata, sha256: sha256_hex(&bytes) })
}
