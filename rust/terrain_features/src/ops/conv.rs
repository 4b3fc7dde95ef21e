//! Convolutions over channels-last maps: 1×1 as one GEMM, larger kernels by im2col in bands, or
//! directly where the patch is small (a stem over RGB).

use super::gemm::{finish_row, gemm_bias, gemm_bias_into};
use super::{same_padding, Activation, BatchNorm, Epilogue, Map, BAND_BYTES};
use rayon::prelude::*;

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
        assert!(then.residual.is_none(), "skips only follow 1x1 projections");
        // im2col a band of output rows at a time, each band's GEMM run while its columns are
        // in cache (the whole image's columns are 9× the input).
        let kk = self.k * self.k * self.cin;
        let mut out = Map::zeros(oh, ow, self.cout);
        if out.data.is_empty() {
            return out;
        }
        let band = (BAND_BYTES / (ow * kk * 4)).max(1);
        let n = self.cout;
        out.data.par_chunks_mut(band * ow * n).enumerate().for_each_init(Vec::new, |cols, (b, o)| {
            let oy0 = b * band;
            let rows = o.len() / (ow * n);
            if kk <= DIRECT_MAX {
                for (r, row) in o.chunks_mut(ow * n).enumerate() {
                    self.direct_row(x, oy0 + r, (pt, pl), then.act, row);
                }
                return;
            }
            cols.clear();
            cols.resize(rows * ow * kk, 0.0);
            for (r, row) in cols.chunks_mut(ow * kk).enumerate() {
                for (ox, dst) in row.chunks_mut(kk).enumerate() {
                    self.patch(x, (oy0 + r, ox), (pt, pl), dst);
                }
            }
            gemm_bias_into(cols, kk, &self.weight, n, &self.bias, then, o);
        });
        out
    }

    /// The input under output pixel (oy, ox), `[ky][kx][cin]`, zero outside the image.
    fn patch(&self, x: &Map, (oy, ox): (usize, usize), (pt, pl): (usize, usize), dst: &mut [f32]) {
        for ky in 0..self.k {
            let iy = (oy * self.stride + ky) as isize - pt as isize;
            for kx in 0..self.k {
                let ix = (ox * self.stride + kx) as isize - pl as isize;
                let at = (ky * self.k + kx) * self.cin;
                if iy >= 0 && ix >= 0 && (iy as usize) < x.h && (ix as usize) < x.w {
                    dst[at..at + self.cin].copy_from_slice(x.at(iy as usize, ix as usize));
                } else {
                    dst[at..at + self.cin].fill(0.0);
                }
            }
        }
    }

    /// One output row of a convolution whose patches are small (a stem over RGB: 27 values),
    /// made directly, [`DIRECT_PIXELS`] pixels at a time: a GEMM's packing and im2col would
    /// cost more than the sums.
    fn direct_row(&self, x: &Map, oy: usize, pad: (usize, usize), act: Activation, row: &mut [f32]) {
        let (kk, n) = (self.k * self.k * self.cin, self.cout);
        let ow = row.len() / n;
        let mut patches = [[0.0f32; DIRECT_MAX]; DIRECT_PIXELS];
        for ox0 in (0..ow).step_by(DIRECT_PIXELS) {
            let px = DIRECT_PIXELS.min(ow - ox0);
            for (p, patch) in patches[..px].iter_mut().enumerate() {
                self.patch(x, (oy, ox0 + p), pad, &mut patch[..kk]);
            }
            let out = &mut row[ox0 * n..(ox0 + px) * n];
            direct_pixels(&self.weight, kk, n, &patches, out);
            for o in out.chunks_mut(n) {
                finish_row(o, &self.bias, act, &[]);
            }
        }
    }
}

/// Output pixels [`Conv::direct_row`] sums side by side.
const DIRECT_PIXELS: usize = 4;
/// The largest patch (k·k·cin) made directly.
const DIRECT_MAX: usize = 32;
/// Output channels summed together: one AVX-512 register.
const LANES: usize = 16;

/// `out[p][o] = Σ_t patches[p][t] · w[t][o]`, t in order, for the pixels `out` holds.
#[inline(always)]
fn direct_pixels_body(w: &[f32], kk: usize, n: usize, patches: &[[f32; DIRECT_MAX]; DIRECT_PIXELS], out: &mut [f32]) {
    let px = out.len() / n;
    let mut c0 = 0;
    while c0 + LANES <= n {
        let mut acc = [[0.0f32; LANES]; DIRECT_PIXELS];
        for t in 0..kk {
            let wt: &[f32; LANES] = w[t * n + c0..][..LANES].try_into().expect("a block of lanes");
            for (acc, patch) in acc.iter_mut().zip(patches) {
                let v = patch[t];
                for l in 0..LANES {
                    acc[l] += v * wt[l];
                }
            }
        }
        for (p, acc) in acc[..px].iter().enumerate() {
            out[p * n + c0..][..LANES].copy_from_slice(acc);
        }
        c0 += LANES;
    }
    for (p, patch) in patches[..px].iter().enumerate() {
        for ch in c0..n {
            out[p * n + ch] = (0..kk).fold(0.0, |acc, t| acc + patch[t] * w[t * n + ch]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn direct_pixels_avx512(
    w: &[f32],
    kk: usize,
    n: usize,
    p: &[[f32; DIRECT_MAX]; DIRECT_PIXELS],
    out: &mut [f32],
) {
    direct_pixels_body(w, kk, n, p, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn direct_pixels_avx2(w: &[f32], kk: usize, n: usize, p: &[[f32; DIRECT_MAX]; DIRECT_PIXELS], out: &mut [f32]) {
    direct_pixels_body(w, kk, n, p, out)
}

/// [`direct_pixels_body`] for the widest vectors the CPU has; no FMA, so every path gives the
/// same bits.
fn direct_pixels(w: &[f32], kk: usize, n: usize, p: &[[f32; DIRECT_MAX]; DIRECT_PIXELS], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just now.
            return unsafe { direct_pixels_avx512(w, kk, n, p, out) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just now.
            return unsafe { direct_pixels_avx2(w, kk, n, p, out) };
        }
    }
    direct_pixels_body(w, kk, n, p, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::same_padding;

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
}
