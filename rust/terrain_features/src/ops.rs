//! The layers the backbones use, on channels-last (HWC) f32 maps. Convolutions with more than
//! one input channel per output are GEMMs (`matrixmultiply`'s sgemm, split over row blocks with
//! rayon); depthwise convolutions are direct loops vectorised over channels.

use rayon::prelude::*;

/// A feature map, height × width × channels, row-major, channels innermost.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    pub h: usize,
    pub w: usize,
    pub c: usize,
    pub data: Vec<f32>,
}

impl Map {
    pub fn zeros(h: usize, w: usize, c: usize) -> Map {
        Map { h, w, c, data: vec![0.0; h * w * c] }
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
    fn apply(self, v: &mut [f32]) {
        match self {
            Activation::None => {}
            Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Relu6 => v.iter_mut().for_each(|x| *x = x.clamp(0.0, 6.0)),
        }
    }
}

/// `out[rows × n] = act(a[rows × k] · b[k × n] + bias) + residual`, rows split across threads
/// in blocks; the activation and the residual are applied to each block while it is in cache,
/// not in passes of their own over the whole map.
fn gemm_bias(a: &[f32], rows: usize, k: usize, b: &[f32], n: usize, bias: &[f32], epilogue: Epilogue) -> Vec<f32> {
    let mut out = vec![0.0f32; rows * n];
    const BLOCK: usize = 256;
    out.par_chunks_mut(BLOCK * n).enumerate().for_each(|(i, o)| {
        let r0 = i * BLOCK;
        let r = o.len() / n;
        for row in o.chunks_mut(n) {
            row.copy_from_slice(bias);
        }
        // SAFETY: the slices hold exactly r×k, k×n and r×n f32s with the strides given.
        unsafe {
            matrixmultiply::sgemm(
                r,
                k,
                n,
                1.0,
                a[r0 * k..].as_ptr(),
                k as isize,
                1,
                b.as_ptr(),
                n as isize,
                1,
                1.0,
                o.as_mut_ptr(),
                n as isize,
                1,
            );
        }
        epilogue.act.apply(o);
        if let Some(res) = epilogue.residual {
            o.iter_mut().zip(&res[r0 * n..]).for_each(|(o, i)| *o += i);
        }
    });
    out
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

/// A convolution with weights laid out `[ky][kx][cin][cout]` (the GEMM's right-hand side).
#[derive(Debug, Clone)]
pub struct Conv {
    pub k: usize,
    pub stride: usize,
    pub cin: usize,
    pub cout: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
    /// TensorFlow SAME padding (EfficientNet); `false` is VALID, no padding (the paper's net).
    pub same: bool,
}

impl Conv {
    /// From PyTorch's `[cout][cin][ky][kx]` with batch-norm folded in (eps as the model's).
    pub fn from_torch(w: &[f32], shape: &[usize], stride: usize, bn: Option<&BatchNorm>) -> Conv {
        let (cout, cin, k) = (shape[0], shape[1], shape[2]);
        let mut weight = vec![0.0; k * k * cin * cout];
        for o in 0..cout {
            let scale = bn.map_or(1.0, |b| b.scale[o]);
            for i in 0..cin {
                for ky in 0..k {
                    for kx in 0..k {
                        weight[((ky * k + kx) * cin + i) * cout + o] = w[((o * cin + i) * k + ky) * k + kx] * scale;
                    }
                }
            }
        }
        let bias = (0..cout).map(|o| bn.map_or(0.0, |b| b.shift[o])).collect();
        Conv { k, stride, cin, cout, weight, bias, same: true }
    }

    /// SAME-padded convolution. 1×1 stride-1 layers skip im2col.
    pub fn forward(&self, x: &Map) -> Map {
        self.forward_fused(x, Epilogue::NONE)
    }

    /// [`Self::forward`], then the activation and residual of `then`, in one pass.
    pub fn forward_fused(&self, x: &Map, then: Epilogue) -> Map {
        assert_eq!(x.c, self.cin, "conv input channels");
        if self.k == 1 && self.stride == 1 {
            if let Some(r) = then.residual {
                assert_eq!(r.len(), x.h * x.w * self.cout, "residual shape");
            }
            let data = gemm_bias(&x.data, x.h * x.w, self.cin, &self.weight, self.cout, &self.bias, then);
            return Map { h: x.h, w: x.w, c: self.cout, data };
        }
        let valid = |i: usize| if i >= self.k { ((i - self.k) / self.stride + 1, 0) } else { (0, 0) };
        let ((oh, pt), (ow, pl)) = if self.same {
            (same_padding(x.h, self.k, self.stride), same_padding(x.w, self.k, self.stride))
        } else {
            (valid(x.h), valid(x.w))
        };
        let kk = self.k * self.k * self.cin;
        let mut cols = vec![0.0f32; oh * ow * kk];
        cols.par_chunks_mut(ow * kk).enumerate().for_each(|(oy, row)| {
            for ox in 0..ow {
                let dst = &mut row[ox * kk..(ox + 1) * kk];
                for ky in 0..self.k {
                    let iy = (oy * self.stride + ky) as isize - pt as isize;
                    for kx in 0..self.k {
                        let ix = (ox * self.stride + kx) as isize - pl as isize;
                        if iy >= 0 && ix >= 0 && (iy as usize) < x.h && (ix as usize) < x.w {
                            let at = (ky * self.k + kx) * self.cin;
                            dst[at..at + self.cin].copy_from_slice(x.at(iy as usize, ix as usize));
                        }
                    }
                }
            }
        });
        assert!(then.residual.is_none(), "skips only follow 1x1 projections");
        let data = gemm_bias(&cols, oh * ow, kk, &self.weight, self.cout, &self.bias, then);
        Map { h: oh, w: ow, c: self.cout, data }
    }
}

/// Depthwise convolution, weights `[ky][kx][c]`.
#[derive(Debug, Clone)]
pub struct Depthwise {
    pub k: usize,
    pub stride: usize,
    pub c: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Depthwise {
    /// From PyTorch's `[c][1][ky][kx]`, batch-norm folded in.
    pub fn from_torch(w: &[f32], shape: &[usize], stride: usize, bn: &BatchNorm) -> Depthwise {
        let (c, k) = (shape[0], shape[2]);
        let mut weight = vec![0.0; k * k * c];
        for ch in 0..c {
            for t in 0..k * k {
                weight[t * c + ch] = w[ch * k * k + t] * bn.scale[ch];
            }
        }
        Depthwise { k, stride, c, weight, bias: bn.shift.clone() }
    }

    /// Per output pixel and block of [`DW_LANES`] channels, the bias then every tap (ky, kx)
    /// inside the image in turn, summed in registers and stored once: the same sums in the
    /// same order as a per-pixel loop (equal to the bit), without reading and writing the
    /// output k² times.
    pub fn forward(&self, x: &Map) -> Map {
        self.forward_fused(x, Activation::None)
    }

    /// [`Self::forward`] with `act` applied to each row as it is made.
    pub fn forward_fused(&self, x: &Map, act: Activation) -> Map {
        assert_eq!(x.c, self.c, "depthwise channels");
        let (oh, pt) = same_padding(x.h, self.k, self.stride);
        let (ow, pl) = same_padding(x.w, self.k, self.stride);
        let mut out = Map::zeros(oh, ow, self.c);
        out.data.par_chunks_mut(ow * self.c).enumerate().for_each(|(oy, row)| {
            depthwise_row(self, x, oy, (pt, pl), row);
            act.apply(row);
        });
        out
    }
}

/// Channels summed together in [`Depthwise::forward`]: two AVX2 registers.
const DW_LANES: usize = 16;

/// The taps of a kernel of `k` along one axis that land inside `0..len` from output `o`:
/// `o · stride + t − pad` for t in the returned range.
fn taps_inside(o: usize, stride: usize, pad: usize, k: usize, len: usize) -> std::ops::Range<usize> {
    let at = o * stride;
    let first = pad.saturating_sub(at);
    let end = (len + pad).saturating_sub(at).min(k);
    first..end.max(first)
}

/// One output row of a depthwise convolution (see [`Depthwise::forward`]).
#[inline(always)]
fn depthwise_row_body(d: &Depthwise, x: &Map, oy: usize, (pt, pl): (usize, usize), row: &mut [f32]) {
    let (k, s, c) = (d.k, d.stride, d.c);
    let rows = taps_inside(oy, s, pt, k, x.h);
    for (ox, out) in row.chunks_exact_mut(c).enumerate() {
        let cols = taps_inside(ox, s, pl, k, x.w);
        let pixel = |ky: usize, kx: usize| ((oy * s + ky - pt) * x.w + ox * s + kx - pl) * c;
        let mut c0 = 0;
        while c0 + DW_LANES <= c {
            let mut acc: [f32; DW_LANES] = d.bias[c0..c0 + DW_LANES].try_into().expect("a block of lanes");
            for ky in rows.clone() {
                for kx in cols.clone() {
                    let v = &x.data[pixel(ky, kx) + c0..][..DW_LANES];
                    let w = &d.weight[(ky * k + kx) * c + c0..][..DW_LANES];
                    for l in 0..DW_LANES {
                        acc[l] += v[l] * w[l];
                    }
                }
            }
            out[c0..c0 + DW_LANES].copy_from_slice(&acc);
            c0 += DW_LANES;
        }
        for (ch, o) in out.iter_mut().enumerate().skip(c0) {
            let mut acc = d.bias[ch];
            for ky in rows.clone() {
                for kx in cols.clone() {
                    acc += x.data[pixel(ky, kx) + ch] * d.weight[(ky * k + kx) * c + ch];
                }
            }
            *o = acc;
        }
    }
}

/// [`depthwise_row_body`] compiled for AVX2 (8 lanes instead of SSE2's 4). Multiplies and adds
/// stay separate (no FMA), so the result is the same to the bit on either path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn depthwise_row_avx2(d: &Depthwise, x: &Map, oy: usize, pad: (usize, usize), row: &mut [f32]) {
    depthwise_row_body(d, x, oy, pad, row)
}

fn depthwise_row(d: &Depthwise, x: &Map, oy: usize, pad: (usize, usize), row: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just now.
        return unsafe { depthwise_row_avx2(d, x, oy, pad, row) };
    }
    depthwise_row_body(d, x, oy, pad, row)
}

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

    #[test]
    fn conv_matches_a_naive_loop() {
        // 5x4 input, 2 channels, 3x3 stride 2, 3 outputs, against the definition.
        let x = Map { h: 5, w: 4, c: 2, data: (0..40).map(|i| (i as f32 * 0.37).sin()).collect() };
        let shape = [3, 2, 3, 3];
        let w: Vec<f32> = (0..54).map(|i| (i as f32 * 0.11).cos()).collect();
        let conv = Conv::from_torch(&w, &shape, 2, None);
        let y = conv.forward(&x);
        let (oh, pt) = same_padding(5, 3, 2);
        let (ow, pl) = same_padding(4, 3, 2);
        assert_eq!((y.h, y.w, y.c), (oh, ow, 3));
        for oy in 0..oh {
            for ox in 0..ow {
                for o in 0..3 {
                    let mut s = 0.0;
                    for i in 0..2 {
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let (iy, ix) =
                                    ((oy * 2 + ky) as isize - pt as isize, (ox * 2 + kx) as isize - pl as isize);
                                if iy >= 0 && ix >= 0 && iy < 5 && ix < 4 {
                                    s += w[((o * 2 + i) * 3 + ky) * 3 + kx] * x.at(iy as usize, ix as usize)[i];
                                }
                            }
                        }
                    }
                    assert!((y.at(oy, ox)[o] - s).abs() < 1e-5, "({oy},{ox},{o}): {} vs {s}", y.at(oy, ox)[o]);
                }
            }
        }
    }

    #[test]
    fn depthwise_matches_a_naive_loop_bit_for_bit() {
        // The same sums in the same order as the per-pixel loop: equal to the bit. Kernels 3
        // and 5, strides 1 and 2, images narrower than the kernel too.
        // 3 channels: the scalar tail alone; 35: two blocks of lanes and a tail.
        for (k, stride, h, w, c) in
            [(5, 2, 6, 5, 3), (3, 1, 7, 9, 3), (5, 1, 4, 3, 35), (3, 2, 9, 12, 35), (5, 2, 2, 2, 3), (3, 1, 5, 6, 32)]
        {
            let x = Map { h, w, c, data: (0..h * w * c).map(|i| (i as f32 * 0.21).sin()).collect() };
            let wt: Vec<f32> = (0..c * k * k).map(|i| (i as f32 * 0.07).cos()).collect();
            let bn = BatchNorm { scale: vec![1.0; c], shift: vec![0.5; c] };
            let dw = Depthwise::from_torch(&wt, &[c, 1, k, k], stride, &bn);
            let y = dw.forward(&x);
            let (oh, pt) = same_padding(h, k, stride);
            let (ow, pl) = same_padding(w, k, stride);
            assert_eq!((y.h, y.w), (oh, ow));
            for oy in 0..y.h {
                for ox in 0..y.w {
                    for ch in 0..c {
                        let mut s = 0.5f32;
                        for ky in 0..k {
                            for kx in 0..k {
                                let (iy, ix) = (
                                    (oy * stride + ky) as isize - pt as isize,
                                    (ox * stride + kx) as isize - pl as isize,
                                );
                                if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                                    s += x.at(iy as usize, ix as usize)[ch] * wt[ch * k * k + ky * k + kx];
                                }
                            }
                        }
                        assert_eq!(
                            y.at(oy, ox)[ch].to_bits(),
                            s.to_bits(),
                            "k {k} stride {stride} {h}x{w} at ({oy},{ox},{ch})"
                        );
                    }
                }
            }
        }
    }
}
