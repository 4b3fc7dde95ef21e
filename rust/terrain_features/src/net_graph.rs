//! A backbone's layers as data: what another compute path (the GPU one in `terrain_gpu`) needs
//! to run the very network a backbone runs on the CPU, without knowing which backbone it is.
//! A backbone describes itself through [`crate::contract::Backbone::graph`]; a new backbone
//! built from these ops runs on the GPU with no change outside this crate.

pub use crate::ops::Activation;
use crate::ops::{Conv, Depthwise};

/// One step. Steps read maps by index: map 0 is the scaled input, and step i makes map i + 1.
#[derive(Debug)]
pub enum Op<'a> {
    /// `conv`, then `act`, then plus map `skip` (an MBConv residual; after 1×1 convolutions).
    Conv { input: usize, conv: &'a Conv, act: Activation, skip: Option<usize> },
    /// SAME-padded depthwise convolution, then `act`.
    Depthwise { input: usize, conv: &'a Depthwise, act: Activation },
    /// 2×2 max pooling, stride 2.
    MaxPool2 { input: usize },
    /// The hypercolumn of `taps` ((map, its stride [px]), channel blocks in this order) on the
    /// grid of the tap whose stride is `base_stride`: finer taps averaged into its cells,
    /// coarser ones bilinearly upsampled (as [`crate::backbone::hypercolumn`]).
    Hypercolumn { taps: Vec<(usize, usize)>, base_stride: usize },
}

/// A whole backbone: input scaling, steps, and the grid of the last map.
#[derive(Debug)]
pub struct NetGraph<'a> {
    /// Input scaling per channel, of 0…255 values: (v − sub) · mul.
    pub input_sub: [f32; 3],
    pub input_mul: [f32; 3],
    pub ops: Vec<Op<'a>>,
    /// The last map's grid as the CPU path's `FeatureGrid`: stride [px], cell 0's centre [px].
    pub stride: usize,
    pub offset: f32,
}

impl NetGraph<'_> {
    /// Every step reads only maps made before it, and skips and taps name existing maps.
    pub fn check(&self) -> Result<(), String> {
        for (i, op) in self.ops.iter().enumerate() {
            let reads: Vec<usize> = match op {
                Op::Conv { input, skip, .. } => std::iter::once(*input).chain(*skip).collect(),
                Op::Depthwise { input, .. } | Op::MaxPool2 { input } => vec![*input],
                Op::Hypercolumn { taps, base_stride } => {
                    if !taps.iter().any(|&(_, s)| s == *base_stride) {
                        return Err(format!("step {i}: no tap has the base stride {base_stride}"));
                    }
                    taps.iter().map(|&(m, _)| m).collect()
                }
            };
            if let Some(m) = reads.iter().find(|&&m| m > i) {
                return Err(format!("step {i} reads map {m}, which is not made yet"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_reading_a_map_not_yet_made_is_refused() {
        let graph = |ops| NetGraph { input_sub: [0.0; 3], input_mul: [1.0; 3], ops, stride: 2, offset: 0.5 };
        assert!(graph(vec![Op::MaxPool2 { input: 0 }, Op::MaxPool2 { input: 1 }]).check().is_ok());
        let e = graph(vec![Op::MaxPool2 { input: 1 }]).check().unwrap_err();
        assert!(e.contains("step 0 reads map 1"), "{e}");
        let e = graph(vec![Op::MaxPool2 { input: 0 }, Op::Hypercolumn { taps: vec![(1, 2)], base_stride: 4 }])
            .check()
            .unwrap_err();
        assert!(e.contains("base stride 4"), "{e}");
    }
}
