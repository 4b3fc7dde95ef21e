//! Reader for PyTorch's legacy (pre-1.6, non-zip) `torch.save` format, the format of the
//! EfficientNet-Lite0 weights on PyPI: five pickles in a row (magic number, protocol version,
//! system info, the state dict with storages as persistent ids, the storage keys) followed by
//! each storage's raw bytes, in key order, each prefixed by its element count (u64).

use crate::pickle::{self, Value};
use std::collections::{BTreeMap, HashMap};

/// The legacy format's magic number, 0x1950a86a20f9469cfc6c, as pickled (little-endian).
const MAGIC: [u8; 10] = [0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19];
const PROTOCOL_VERSION: i64 = 1001;

/// A dense row-major float tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

#[derive(Debug, thiserror::Error)]
pub enum TorchError {
    #[error("not a legacy torch.save file: {0}")]
    Format(String),
    #[error(transparent)]
    Pickle(#[from] pickle::PickleError),
    #[error("tensor {name}: {why}")]
    Tensor { name: String, why: String },
}

fn fmt_err(s: impl Into<String>) -> TorchError {
    TorchError::Format(s.into())
}

struct StorageRef {
    key: String,
    elem: StorageType,
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum StorageType {
    F32,
    F64,
    F16,
    I64,
}

impl StorageType {
    fn from_name(n: &str) -> Option<Self> {
        Some(match n {
            "FloatStorage" => StorageType::F32,
            "DoubleStorage" => StorageType::F64,
            "HalfStorage" => StorageType::F16,
            "LongStorage" => StorageType::I64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            StorageType::F32 => 4,
            StorageType::F64 | StorageType::I64 => 8,
            StorageType::F16 => 2,
        }
    }
    fn read(self, b: &[u8]) -> f32 {
        match self {
            StorageType::F32 => f32::from_le_bytes(b.try_into().unwrap()),
            StorageType::F64 => f64::from_le_bytes(b.try_into().unwrap()) as f32,
            StorageType::I64 => i64::from_le_bytes(b.try_into().unwrap()) as f32,
            StorageType::F16 => half_to_f32(u16::from_le_bytes(b.try_into().unwrap())),
        }
    }
}

fn half_to_f32(h: u16) -> f32 {
    let (sign, exp, frac) = ((h >> 15) as u32, ((h >> 10) & 0x1f) as u32, (h & 0x3ff) as u32);
    let bits = match exp {
        0 if frac == 0 => sign << 31,
        0 => {
            // Subnormal: renormalise.
            let mut e = 127 - 15 + 1;
            let mut f = frac;
            while f & 0x400 == 0 {
                f <<= 1;
                e -= 1;
            }
            (sign << 31) | ((e as u32) << 23) | ((f & 0x3ff) << 13)
        }
        0x1f => (sign << 31) | (0xff << 23) | (frac << 13),
        _ => (sign << 31) | ((exp + 127 - 15) << 23) | (frac << 13),
    };
    f32::from_bits(bits)
}

fn ints(v: &Value) -> Option<Vec<usize>> {
    match v {
        Value::Tuple(items) => {
            items.iter().map(|i| if let Value::Int(n) = i { usize::try_from(*n).ok() } else { None }).collect()
        }
        _ => None,
    }
}

/// (name, storage, offset, shape, strides) of each `_rebuild_tensor_v2` call in the state dict.
type TensorRef = (String, StorageRef, usize, Vec<usize>, Vec<usize>);

fn tensor_refs(state: &Value) -> Result<Vec<TensorRef>, TorchError> {
    // OrderedDict(): Build(Call(collections.OrderedDict, ()), {..}), possibly wrapped again by a
    // BUILD that sets `_metadata`.
    let mut v = state;
    let pairs = loop {
        match v {
            Value::Dict(p) => break p,
            Value::Build(inner, st) => match (inner.as_ref(), st.as_ref()) {
                (Value::Call(..), Value::Dict(p)) => break p,
                _ => v = inner,
            },
            _ => return Err(fmt_err("state dict is not a dict")),
        }
    };
    let mut out = Vec::new();
    for (k, t) in pairs {
        let Value::Str(name) = k else { return Err(fmt_err("state dict key is not a string")) };
        let bad = |why: &str| TorchError::Tensor { name: name.clone(), why: why.into() };
        let Value::Call(f, args) = t else { return Err(bad("not a tensor")) };
        if !matches!(f.as_ref(), Value::Global(m, n) if m == "torch._utils" && n == "_rebuild_tensor_v2") {
            return Err(bad("not built by torch._utils._rebuild_tensor_v2"));
        }
        let Value::Tuple(a) = args.as_ref() else { return Err(bad("arguments are not a tuple")) };
        let (Some(Value::Persistent(pid)), Some(Value::Int(offset)), Some(shape), Some(strides)) =
            (a.first(), a.get(1), a.get(2).and_then(ints), a.get(3).and_then(ints))
        else {
            return Err(bad("unexpected _rebuild_tensor_v2 arguments"));
        };
        let Value::Tuple(p) = pid.as_ref() else { return Err(bad("storage id is not a tuple")) };
        let (Some(Value::Global(_, ty)), Some(Value::Str(key))) = (p.get(1), p.get(2)) else {
            return Err(bad("storage id lacks type or key"));
        };
        let elem = StorageType::from_name(ty).ok_or_else(|| bad(&format!("storage type {ty} not supported")))?;
        out.push((name.clone(), StorageRef { key: key.clone(), elem }, *offset as usize, shape, strides));
    }
    Ok(out)
}

/// Every float tensor in a legacy `torch.save` state dict, by name.
pub fn load(bytes: &[u8]) -> Result<BTreeMap<String, Tensor>, TorchError> {
    let mut at = 0;
    let next = |at: &mut usize| -> Result<Value, TorchError> {
        let (v, used) = pickle::load(&bytes[*at..])?;
        *at += used;
        Ok(v)
    };
    match next(&mut at)? {
        Value::BigInt(b) if b == MAGIC => {}
        other => {
            return Err(fmt_err(format!(
                "magic number is {other:?} (a zip-format checkpoint? this reads the legacy format)"
            )))
        }
    }
    match next(&mut at)? {
        Value::Int(PROTOCOL_VERSION) => {}
        other => return Err(fmt_err(format!("protocol version {other:?}, expected {PROTOCOL_VERSION}"))),
    }
    let sys = next(&mut at)?;
    if let Value::Dict(items) = &sys {
        if items.iter().any(|(k, v)| *k == Value::Str("little_endian".into()) && *v == Value::Bool(false)) {
            return Err(fmt_err("big-endian checkpoints are not supported"));
        }
    }
    let refs = tensor_refs(&next(&mut at)?)?;
    let Value::List(keys) = next(&mut at)? else { return Err(fmt_err("storage key list missing")) };
    // Storages follow in the order of that list: u64 element count, then the elements.
    let types: HashMap<&str, StorageType> = refs.iter().map(|(_, s, ..)| (s.key.as_str(), s.elem)).collect();
    let mut storages: HashMap<String, Vec<f32>> = HashMap::new();
    for k in keys {
        let Value::Str(key) = k else { return Err(fmt_err("storage key is not a string")) };
        let elem = *types.get(key.as_str()).ok_or_else(|| fmt_err(format!("storage {key} is used by no tensor")))?;
        let count = bytes.get(at..at + 8).ok_or_else(|| fmt_err("file ends inside the storages"))?;
        let count = u64::from_le_bytes(count.try_into().unwrap()) as usize;
        at += 8;
        let len = count.checked_mul(elem.size()).ok_or_else(|| fmt_err("storage size overflows"))?;
        let raw = bytes.get(at..at + len).ok_or_else(|| fmt_err(format!("file ends inside storage {key}")))?;
        at += len;
        storages.insert(key, raw.chunks_exact(elem.size()).map(|b| elem.read(b)).collect());
    }
    let mut out = BTreeMap::new();
    for (name, storage, offset, shape, strides) in refs {
        if storage.elem == StorageType::I64 {
            continue; // counters such as num_batches_tracked
        }
        let data = &storages[&storage.key];
        let n: usize = shape.iter().product();
        let mut t = Vec::with_capacity(n);
        // Gather by strides, so views and non-contiguous tensors come out row-major.
        let mut idx = vec![0usize; shape.len()];
        for _ in 0..n {
            let at = offset + idx.iter().zip(&strides).map(|(i, s)| i * s).sum::<usize>();
            t.push(
                *data
                    .get(at)
                    .ok_or_else(|| TorchError::Tensor { name: name.clone(), why: "indexes past its storage".into() })?,
            );
            for d in (0..shape.len()).rev() {
                idx[d] += 1;
                if idx[d] < shape[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        out.insert(name, Tensor { shape, data: t });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_floats() {
        assert_eq!(half_to_f32(0x3c00), 1.0);
        assert_eq!(half_to_f32(0xc000), -2.0);
        assert_eq!(half_to_f32(0x0001), 2f32.powi(-24));
    }

    #[test]
    fn rejects_other_files() {
        assert!(load(b"PK\x03\x04 not a legacy checkpoint").is_err());
        assert!(load(b"").is_err());
    }
}
