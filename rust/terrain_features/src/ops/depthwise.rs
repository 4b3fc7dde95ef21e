//! Depthwise convolutions: direct loops vectorised over channels, summed in registers.

use super::{same_padding, Activation, BatchNorm, Map, MapView};
use rayon::prelude::*;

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
            depthwise_row(self, x.view(), oy, (pt, pl), row);
            act.apply(row);
        });
        out
    }
}

/// Channels summed together in [`Depthwise::forward`]: one AVX-512 register, two AVX2 ones.
const DW_LANES: usize = 16;

/// The taps of a kernel of `k` along one axis that land inside `0..len` from output `o`:
/// `o · stride + t − pad` for t in the returned range.
fn taps_inside(o: usize, stride: usize, pad: usize, k: usize, len: usize) -> std::ops::Range<usize> {
    let at = o * stride;
    let first = pad.saturating_sub(at);
    let end = (len + pad).saturating_sub(at).min(k);
    first..end.max(first)
}

/// Output pixels of a row summed side by side where the whole kernel is inside the image:
/// independent sums, so the adds' latency is hidden.
const DW_PIXELS: usize = 4;

/// One output row of a depthwise convolution (see [`Depthwise::forward`]).
#[inline(always)]
fn depthwise_row_body(d: &Depthwise, x: MapView, oy: usize, (pt, pl): (usize, usize), row: &mut [f32]) {
    let (k, s, c) = (d.k, d.stride, d.c);
    debug_assert_eq!(x.c, c, "depthwise channels");
    let rows = taps_inside(oy, s, pt, k, x.h);
    let ow = row.len() / c;
    // Columns whose taps are all inside: ox·s ≥ pl and ox·s − pl + k ≤ w.
    let interior =
        if rows == (0..k) && x.w + pl >= k { pl.div_ceil(s)..((x.w + pl - k) / s + 1).min(ow) } else { 0..0 };
    let mut ox = 0;
    while ox < ow {
        if interior.contains(&ox) && ox + DW_PIXELS <= interior.end && (k == 3 || k == 5) {
            let out = &mut row[ox * c..(ox + DW_PIXELS) * c];
            let at = ((oy * s - pt) * x.w + ox * s - pl) * c;
            match k {
                3 => depthwise_pixels_inside::<3>(d, x, at, out),
                _ => depthwise_pixels_inside::<5>(d, x, at, out),
            }
            ox += DW_PIXELS;
        } else {
            depthwise_pixel(d, x, (oy, ox), (pt, pl), rows.clone(), &mut row[ox * c..(ox + 1) * c]);
            ox += 1;
        }
    }
}

/// One output pixel, the taps inside the image only.
#[inline(always)]
fn depthwise_pixel(
    d: &Depthwise,
    x: MapView,
    (oy, ox): (usize, usize),
    (pt, pl): (usize, usize),
    rows: std::ops::Range<usize>,
    out: &mut [f32],
) {
    let (k, s, c) = (d.k, d.stride, d.c);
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

/// [`DW_PIXELS`] neighbouring output pixels whose K×K taps are all inside the image, the first
/// tap of the first at `at` in `x`: per pixel the same sums in the same order as
/// [`depthwise_pixel`], with the kernel's loops unrolled and each weight loaded once for all.
#[inline(always)]
fn depthwise_pixels_inside<const K: usize>(d: &Depthwise, x: MapView, at: usize, out: &mut [f32]) {
    let (s, c) = (d.stride, d.c);
    let row = x.w * c;
    let mut c0 = 0;
    while c0 + DW_LANES <= c {
        let bias: [f32; DW_LANES] = d.bias[c0..c0 + DW_LANES].try_into().expect("a block of lanes");
        let mut acc = [bias; DW_PIXELS];
        for ky in 0..K {
            for kx in 0..K {
                let w: &[f32; DW_LANES] =
                    d.weight[(ky * K + kx) * c + c0..][..DW_LANES].try_into().expect("a block of lanes");
                for (p, acc) in acc.iter_mut().enumerate() {
                    let i = at + ky * row + (p * s + kx) * c + c0;
                    let v: &[f32; DW_LANES] = x.data[i..i + DW_LANES].try_into().expect("a block of lanes");
                    for l in 0..DW_LANES {
                        acc[l] += v[l] * w[l];
                    }
                }
            }
        }
        for (p, acc) in acc.iter().enumerate() {
            out[p * c + c0..][..DW_LANES].copy_from_slice(acc);
        }
        c0 += DW_LANES;
    }
    for p in 0..DW_PIXELS {
        for ch in c0..c {
            let mut acc = d.bias[ch];
            for ky in 0..K {
                for kx in 0..K {
                    acc += x.data[at + ky * row + (p * s + kx) * c + ch] * d.weight[(ky * K + kx) * c + ch];
                }
            }
            out[p * c + ch] = acc;
        }
    }
}

/// [`depthwise_row_body`] compiled for AVX-512 (a block of lanes is one register). Multiplies
/// and adds stay separate (no FMA), so the result is the same to the bit on every path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn depthwise_row_avx512(d: &Depthwise, x: MapView, oy: usize, pad: (usize, usize), row: &mut [f32]) {
    depthwise_row_body(d, x, oy, pad, row)
}

/// [`depthwise_row_body`] compiled for AVX2 (8 lanes instead of SSE2's 4).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn depthwise_row_avx2(d: &Depthwise, x: MapView, oy: usize, pad: (usize, usize), row: &mut [f32]) {
    depthwise_row_body(d, x, oy, pad, row)
}

/// One output row `oy` of `d` over `x`, whose first row sits `pad.0` rows below the padded
/// top (so `x` may be a band of a larger map).
pub(crate) fn depthwise_row(d: &Depthwise, x: MapView, oy: usize, pad: (usize, usize), row: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just now.
            return unsafe { depthwise_row_avx512(d, x, oy, pad, row) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just now.
            return unsafe { depthwise_row_avx2(d, x, oy, pad, row) };
        }
    }
    depthwise_row_body(d, x, oy, pad, row)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{same_padding, BatchNorm};

    #[test]
    fn depthwise_matches_a_naive_loop_bit_for_bit() {
        // The same sums in the same order as the per-pixel loop: equal to the bit. Kernels 3
        // and 5, strides 1 and 2, images narrower than the kernel too.
        // 3 channels: the scalar tail alone; 35: two blocks of lanes and a tail. Rows wide
        // enough for whole runs of interior pixels, and with a run cut short at the edge.
        for (k, stride, h, w, c) in [
            (5, 2, 6, 5, 3),
            (3, 1, 7, 9, 3),
            (5, 1, 4, 3, 35),
            (3, 2, 9, 12, 35),
            (5, 2, 2, 2, 3),
            (3, 1, 5, 6, 32),
            (5, 1, 9, 14, 35),
            (5, 2, 12, 23, 19),
            (3, 2, 8, 31, 48),
        ] {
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
