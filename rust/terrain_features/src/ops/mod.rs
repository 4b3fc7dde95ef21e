//! The layers the backbones use, on channels-last (HWC) f32 maps: convolutions (`conv`: 1×1
//! over the input's pixels, larger kernels over im2col patches, both by our own GEMM on packed
//! weights, `pointwise`, with matrixmultiply's sgemm, `gemm`, where the CPU lacks AVX2 and FMA)
//! and depthwise convolutions (`depthwise`: direct loops vectorised over channels). The kernels
//! are compiled for AVX-512 and AVX2 as well as the baseline and picked at run time, and fuse
//! multiply-adds where the CPU can: results agree with the definition to float rounding, and
//! are the same to the bit run to run, and however a layer's rows are split.
//! [`crate::mbconv`] runs whole blocks in bands of rows on these.

mod conv;
mod depthwise;
mod gemm;
mod pointwise;
mod recycled;

pub use conv::Conv;
pub(crate) use depthwise::depthwise_row;
pub use depthwise::Depthwise;
pub use pointwise::PackedMatrix;

use rayon::prelude::*;

/// A feature map, height × width × channels, row-major, channels innermost.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    pub h: usize,
    pub w: usize,
    pub c: usize,
    pub data: Vec<f32>,
}

/// Rows of a [`Map`] (or of a buffer laid out as one), borrowed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MapView<'a> {
    pub h: usize,
    pub w: usize,
    pub c: usize,
    pub data: &'a [f32],
}

impl Map {
    pub(crate) fn view(&self) -> MapView<'_> {
        MapView { h: self.h, w: self.w, c: self.c, data: &self.data }
    }

    /// Rows `lo..hi`.
    pub(crate) fn rows(&self, lo: usize, hi: usize) -> MapView<'_> {
        let row = self.w * self.c;
        MapView { h: hi - lo, w: self.w, c: self.c, data: &self.data[lo * row..hi * row] }
    }

    pub fn zeros(h: usize, w: usize, c: usize) -> Map {
        Map { h, w, c, data: vec![0.0; h * w * c] }
    }

    /// A map whose every value the caller writes: a recycled buffer, not zeroed first, holding
    /// whatever an earlier map left in it.
    pub(crate) fn for_overwrite(h: usize, w: usize, c: usize) -> Map {
        Map { h, w, c, data: recycled::take(h * w * c) }
    }

    /// Done with: its buffer is kept for a later [`Map::for_overwrite`].
    pub fn recycle(self) {
        recycled::give(self.data)
    }
    pub fn at(&self, y: usize, x: usize) -> &[f32] {
        let i = (y * self.w + x) * self.c;
        &self.data[i..i + self.c]
    }
}

/// TensorFlow "SAME" padding: output ceil(i / s); the extra pixel of an odd total goes after
/// (bottom / right), which is what makes stride-2 layers asymmetric.
pub fn same_padding(input: usize, kernel: usize, stride: usize) -> (usize, usize) {
    let out = input.div_ceil(stride);
    let total = ((out - 1) * stride + kernel).saturating_sub(input);
    (out, total / 2)
}

/// What follows a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    None,
    Relu,
    /// min(max(x, 0), 6): MobileNet's and EfficientNet-Lite's.
    Relu6,
}

impl Activation {
    #[inline]
    pub(crate) fn apply(self, v: &mut [f32]) {
        match self {
            Activation::None => {}
            Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Relu6 => v.iter_mut().for_each(|x| *x = x.clamp(0.0, 6.0)),
        }
    }
}

/// What [`Conv::forward_fused`] does to its output after the sums.
#[derive(Debug, Clone, Copy)]
pub struct Epilogue<'a> {
    pub act: Activation,
    /// Added after the activation (an MBConv skip: the block's input, same shape as the output).
    pub residual: Option<&'a [f32]>,
}

impl Epilogue<'_> {
    pub const NONE: Epilogue<'static> = Epilogue { act: Activation::None, residual: None };
}

/// Working set a band of a layer aims at [bytes]: about half of a core's L2.
pub(crate) const BAND_BYTES: usize = 512 * 1024;

/// Inference batch-norm as a per-channel affine map: y = scale·x + shift.
#[derive(Debug, Clone)]
pub struct BatchNorm {
    pub scale: Vec<f32>,
    pub shift: Vec<f32>,
}

impl BatchNorm {
    pub fn new(gamma: &[f32], beta: &[f32], mean: &[f32], var: &[f32], eps: f32) -> BatchNorm {
        let scale: Vec<f32> = gamma.iter().zip(var).map(|(g, v)| g / (v + eps).sqrt()).collect();
        let shift = beta.iter().zip(mean).zip(&scale).map(|((b, m), s)| b - m * s).collect();
        BatchNorm { scale, shift }
    }
}

pub fn relu(x: &mut Map) {
    x.data.par_iter_mut().for_each(|v| *v = v.max(0.0));
}

/// Max-pooling over 2×2 windows with stride 2 (a trailing odd row or column is dropped).
pub fn max_pool2(x: &Map) -> Map {
    let (h, w, c) = (x.h / 2, x.w / 2, x.c);
    let mut out = Map::zeros(h, w, c);
    for y in 0..h {
        for xx in 0..w {
            let dst = &mut out.data[(y * w + xx) * c..(y * w + xx + 1) * c];
            dst.copy_from_slice(x.at(2 * y, 2 * xx));
            for (dy, dx) in [(0, 1), (1, 0), (1, 1)] {
                dst.iter_mut().zip(x.at(2 * y + dy, 2 * xx + dx)).for_each(|(d, v)| *d = d.max(*v));
            }
        }
    }
    out
}

pub fn relu6(x: &mut Map) {
    x.data.par_iter_mut().for_each(|v| *v = v.clamp(0.0, 6.0));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_padding_matches_tensorflow() {
        assert_eq!(same_padding(224, 3, 2), (112, 0)); // total 1: 0 before, 1 after
        assert_eq!(same_padding(56, 5, 2), (28, 1)); // total 3: 1 before, 2 after
        assert_eq!(same_padding(7, 3, 1), (7, 1));
        assert_eq!(same_padding(480, 3, 2), (240, 0));
    }
}
