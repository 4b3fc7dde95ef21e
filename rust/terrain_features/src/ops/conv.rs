//! Convolutions over channels-last maps: 1×1 as one GEMM of the input's pixels, larger kernels
//! by im2col in bands of rows, each band's GEMM run while its patches are in cache. Both on the
//! packed-weight kernel of `pointwise`.

use super::pointwise::{pointwise_into, Panels};
use super::{same_padding, BatchNorm, Epilogue, Map, BAND_BYTES};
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
    /// `weight` packed for [`pointwise_into`], made by [`Conv::from_torch`] (so `weight` is
    /// not to change after).
    packed: Panels,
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
        let packed = Panels::pack(&weight, k * k * cin, cout);
        Conv { k, stride, cin, cout, weight, bias, same: true, packed }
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
            // Every value is written by the GEMM below.
            let mut data = super::recycled::take(x.h * x.w * self.cout);
            const BLOCK: usize = 256;
            let n = self.cout;
            data.par_chunks_mut(BLOCK * n).enumerate().for_each(|(i, o)| {
                let r0 = i * BLOCK;
                let residual = then.residual.map(|r| &r[r0 * n..]);
                self.pointwise_into(&x.data[r0 * self.cin..], Epilogue { residual, ..then }, o);
            });
            return Map { h: x.h, w: x.w, c: self.cout, data };
        }
        assert!(then.residual.is_none(), "skips only follow 1x1 projections");
        let (oh, ow) = self.output_size(x);
        // Every value is written by a band's GEMM.
        let mut out = Map::for_overwrite(oh, ow, self.cout);
        if out.data.is_empty() {
            return out;
        }
        // A band of output rows at a time, each band's patches in cache while its GEMM runs
        // (the whole image's patches are 9× the input).
        let band = (BAND_BYTES / (ow * self.k * self.k * self.cin * 4)).max(1);
        out.data.par_chunks_mut(band * ow * self.cout).enumerate().for_each_init(Vec::new, |cols, (b, o)| {
            self.rows_into(x, b * band, then, o, cols);
        });
        out
    }

    /// Output height and width [px] for input `x`: SAME or VALID padding.
    pub(crate) fn output_size(&self, x: &Map) -> (usize, usize) {
        let ((oh, _), (ow, _)) = self.geometry(x);
        (oh, ow)
    }

    /// Output size and padding before the first row and column [px], per axis.
    fn geometry(&self, x: &Map) -> ((usize, usize), (usize, usize)) {
        let valid = |i: usize| if i >= self.k { ((i - self.k) / self.stride + 1, 0) } else { (0, 0) };
        if self.same {
            (same_padding(x.h, self.k, self.stride), same_padding(x.w, self.k, self.stride))
        } else {
            (valid(x.h), valid(x.w))
        }
    }

    /// Output rows `oy0..` of the convolution of `x` (as many as `out` holds), on this thread,
    /// `then` applied (its residual starting at row `oy0`). Larger kernels im2col the rows'
    /// patches into `cols` first (grown as needed; what it held is overwritten). Each value is
    /// the same to the bit however the rows are split.
    pub(crate) fn rows_into(&self, x: &Map, oy0: usize, then: Epilogue, out: &mut [f32], cols: &mut Vec<f32>) {
        if self.k == 1 && self.stride == 1 {
            return self.pointwise_into(&x.data[oy0 * x.w * self.cin..], then, out);
        }
        let ((_, pt), (ow, pl)) = self.geometry(x);
        let kk = self.k * self.k * self.cin;
        let rows = out.len() / (ow * self.cout);
        if cols.len() < rows * ow * kk {
            cols.resize(rows * ow * kk, 0.0);
        }
        // Every patch value is written (zero outside the image), so no clearing first.
        let cols = &mut cols[..rows * ow * kk];
        for (r, row) in cols.chunks_mut(ow * kk).enumerate() {
            for (ox, dst) in row.chunks_mut(kk).enumerate() {
                self.patch(x, (oy0 + r, ox), (pt, pl), dst);
            }
        }
        self.pointwise_into(cols, then, out);
    }

    /// The convolution as a GEMM of rows of `x` (a 1×1's input pixels, `cin` values each, or
    /// im2col patches, k·k·cin) into `out`, on this thread, `then` applied (its residual
    /// starting at the first row).
    pub(crate) fn pointwise_into(&self, x: &[f32], then: Epilogue, out: &mut [f32]) {
        pointwise_into(x, &self.packed, &self.weight, &self.bias, then, out);
    }

    /// The input under output pixel (oy, ox), `[ky][kx][cin]`, zero outside the image (a
    /// kernel row inside the image is one contiguous run of the input).
    fn patch(&self, x: &Map, (oy, ox): (usize, usize), (pt, pl): (usize, usize), dst: &mut [f32]) {
        let (k, c) = (self.k, self.cin);
        let ix0 = (ox * self.stride) as isize - pl as isize;
        for (ky, dst) in dst.chunks_mut(k * c).enumerate() {
            let iy = (oy * self.stride + ky) as isize - pt as isize;
            if iy < 0 || iy as usize >= x.h {
                dst.fill(0.0);
            } else if ix0 >= 0 && ix0 as usize + k <= x.w {
                let at = (iy as usize * x.w + ix0 as usize) * c;
                dst.copy_from_slice(&x.data[at..at + k * c]);
            } else {
                for (kx, dst) in dst.chunks_mut(c).enumerate() {
                    let ix = ix0 + kx as isize;
                    if ix >= 0 && (ix as usize) < x.w {
                        dst.copy_from_slice(x.at(iy as usize, ix as usize));
                    } else {
                        dst.fill(0.0);
                    }
                }
            }
        }
    }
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
