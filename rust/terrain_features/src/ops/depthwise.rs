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
    /// same order as a per-pixel loop, without reading and writing the output k² times.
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
            depthwise_row(self, x.view(), oy, (pt, pl), act, row);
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
/// The same on AVX-512 (`x86::Run::pixels`), whose 32 registers hold 8.
const WIDE_PIXELS: usize = 8;

/// One output row of a depthwise convolution (see [`Depthwise::forward`]).
#[inline(always)]
fn depthwise_row_body<const FMA: bool, const AVX2: bool, const AVX512: bool>(
    d: &Depthwise,
    x: MapView,
    oy: usize,
    (pt, pl): (usize, usize),
    act: Activation,
    row: &mut [f32],
) {
    let (k, s, c) = (d.k, d.stride, d.c);
    debug_assert_eq!(x.c, c, "depthwise channels");
    let rows = taps_inside(oy, s, pt, k, x.h);
    let ow = row.len() / c;
    // Columns whose taps are all inside: ox·s ≥ pl and ox·s − pl + k ≤ w.
    let inside_cols = if x.w + pl >= k { pl.div_ceil(s)..((x.w + pl - k) / s + 1).min(ow) } else { 0..0 };
    // ...and whose rows are too.
    let interior = if rows == (0..k) { inside_cols.clone() } else { 0..0 };
    // Interior runs: 8 pixels × 16 channels in AVX-512 intrinsics where the caller is the
    // AVX-512 variant and the channels come in 16s; on the AVX2 one, runs of columns inside
    // (whatever rows are) in AVX2 intrinsics where the channels come in 8s; 4 pixels in plain
    // loops, else one by one.
    let fits = |ox: usize, n: usize| interior.contains(&ox) && ox + n <= interior.end && (k == 3 || k == 5);
    let fits_cols =
        |ox: usize, n: usize| inside_cols.contains(&ox) && ox + n <= inside_cols.end && (k == 3 || k == 5) && s <= 2;
    let first_tap = |ox: usize| ((oy * s - pt) * x.w + ox * s - pl) * c;
    let mut ox = 0;
    while ox < ow {
        #[cfg(target_arch = "x86_64")]
        if AVX2 && c % 8 == 0 && !rows.is_empty() && fits_cols(ox, 1) {
            let run_len = if s == 1 { x86::AVX2_RUN } else { x86::AVX2_RUN_S2 };
            let n = if fits_cols(ox, run_len) { run_len } else { 1 };
            // The run's first tap in the first row inside.
            let at = ((oy * s + rows.start - pt) * x.w + ox * s - pl) * c;
            let run = x86::Run { x: &x.data[at..], row: x.w * c, stride: s, c, weight: &d.weight, bias: &d.bias };
            let out = &mut row[ox * c..(ox + n) * c];
            // SAFETY: only the AVX2 variant (depthwise_row_avx2) passes AVX2; the run's columns
            // are inside the image and its rows are `rows`, checked in `columns_avx2`. It applies
            // the activation itself, in registers.
            unsafe {
                match (k, s, n) {
                    (3, 1, 1) => run.columns_avx2::<3, 1, 1>(rows.clone(), act, out),
                    (3, 1, _) => run.columns_avx2::<3, 1, { x86::AVX2_RUN }>(rows.clone(), act, out),
                    (3, _, 1) => run.columns_avx2::<3, 2, 1>(rows.clone(), act, out),
                    (3, _, _) => run.columns_avx2::<3, 2, { x86::AVX2_RUN_S2 }>(rows.clone(), act, out),
                    (_, 1, 1) => run.columns_avx2::<5, 1, 1>(rows.clone(), act, out),
                    (_, 1, _) => run.columns_avx2::<5, 1, { x86::AVX2_RUN }>(rows.clone(), act, out),
                    (_, _, 1) => run.columns_avx2::<5, 2, 1>(rows.clone(), act, out),
                    (_, _, _) => run.columns_avx2::<5, 2, { x86::AVX2_RUN_S2 }>(rows.clone(), act, out),
                }
            }
            ox += n;
            continue;
        }
        // Interior runs of 8 pixels in AVX-512 intrinsics.
        #[cfg(target_arch = "x86_64")]
        if AVX512 && c % 16 == 0 && fits(ox, WIDE_PIXELS) {
            let out = &mut row[ox * c..(ox + WIDE_PIXELS) * c];
            let run =
                x86::Run { x: &x.data[first_tap(ox)..], row: x.w * c, stride: s, c, weight: &d.weight, bias: &d.bias };
            // SAFETY: only the AVX-512 variant (depthwise_row_avx512) passes AVX512; `run` holds
            // the taps of its pixels inside the image (they are interior), checked in `pixels`.
            unsafe {
                match k {
                    3 => run.pixels::<3>(out),
                    _ => run.pixels::<5>(out),
                }
            }
            act.apply(out);
            ox += WIDE_PIXELS;
            continue;
        }
        if fits(ox, DW_PIXELS) {
            let out = &mut row[ox * c..(ox + DW_PIXELS) * c];
            match k {
                3 => depthwise_pixels_inside::<3, FMA>(d, x, first_tap(ox), out),
                _ => depthwise_pixels_inside::<5, FMA>(d, x, first_tap(ox), out),
            }
            act.apply(out);
            ox += DW_PIXELS;
        } else {
            let out = &mut row[ox * c..(ox + 1) * c];
            depthwise_pixel::<FMA>(d, x, (oy, ox), (pt, pl), rows.clone(), out);
            act.apply(out);
            ox += 1;
        }
    }
}

/// `acc + v · w`, fused (one rounding) with `FMA`.
#[inline(always)]
fn madd<const FMA: bool>(acc: f32, v: f32, w: f32) -> f32 {
    if FMA {
        v.mul_add(w, acc)
    } else {
        acc + v * w
    }
}

/// One output pixel, the taps inside the image only.
#[inline(always)]
fn depthwise_pixel<const FMA: bool>(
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
                    acc[l] = madd::<FMA>(acc[l], v[l], w[l]);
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
                acc = madd::<FMA>(acc, x.data[pixel(ky, kx) + ch], d.weight[(ky * k + kx) * c + ch]);
            }
        }
        *o = acc;
    }
}

/// [`DW_PIXELS`] neighbouring output pixels whose K×K taps are all inside the image, the first
/// tap of the first at `at` in `x`: per pixel the same sums in the same order as
/// [`depthwise_pixel`], with the kernel's loops unrolled and each weight loaded once for all.
#[inline(always)]
fn depthwise_pixels_inside<const K: usize, const FMA: bool>(d: &Depthwise, x: MapView, at: usize, out: &mut [f32]) {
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
                        acc[l] = madd::<FMA>(acc[l], v[l], w[l]);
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
                    acc = madd::<FMA>(
                        acc,
                        x.data[at + ky * row + (p * s + kx) * c + ch],
                        d.weight[(ky * K + kx) * c + ch],
                    );
                }
            }
            out[p * c + ch] = acc;
        }
    }
}

/// [`depthwise_row_body`] compiled for AVX-512 (a block of lanes is one register), with FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn depthwise_row_avx512(
    d: &Depthwise,
    x: MapView,
    oy: usize,
    pad: (usize, usize),
    act: Activation,
    row: &mut [f32],
) {
    depthwise_row_body::<true, false, true>(d, x, oy, pad, act, row)
}

/// [`depthwise_row_body`] compiled for AVX2 (8 lanes instead of SSE2's 4), with FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn depthwise_row_avx2(
    d: &Depthwise,
    x: MapView,
    oy: usize,
    pad: (usize, usize),
    act: Activation,
    row: &mut [f32],
) {
    depthwise_row_body::<true, true, false>(d, x, oy, pad, act, row)
}

/// One output row `oy` of `d` over `x`, whose first row sits `pad.0` rows below the padded
/// top (so `x` may be a band of a larger map), `act` applied. The sums use FMA where the CPU
/// has it (one rounding a tap), plain multiply-adds elsewhere: the same to float rounding.
pub(crate) fn depthwise_row(
    d: &Depthwise,
    x: MapView,
    oy: usize,
    pad: (usize, usize),
    act: Activation,
    row: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        let fma = std::is_x86_feature_detected!("fma");
        if fma && std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F and FMA, checked just now.
            return unsafe { depthwise_row_avx512(d, x, oy, pad, act, row) };
        }
        if fma && std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 and FMA, checked just now.
            return unsafe { depthwise_row_avx2(d, x, oy, pad, act, row) };
        }
    }
    depthwise_row_body::<false, false, false>(d, x, oy, pad, act, row)
}

/// Runs of a row in intrinsics: the interior on AVX-512 ([`x86::PIXELS`] pixels, 16 channels at
/// a time, each tap's weights loaded once for all the pixels) and the columns inside on AVX2
/// ([`x86::AVX2_RUN`] pixels, 8 channels at a time, each input loaded once for the pixels that
/// read it); the sums in registers, no bounds checks in the loop (one for the whole run). Per
/// pixel the same sums in the same order as [`depthwise_pixel`] with FMA.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    pub(super) const PIXELS: usize = super::WIDE_PIXELS;

    /// The input from a run's first tap on, and what the taps need.
    pub(super) struct Run<'a> {
        pub x: &'a [f32],
        /// Floats a row of the input [floats].
        pub row: usize,
        pub stride: usize,
        pub c: usize,
        pub weight: &'a [f32],
        pub bias: &'a [f32],
    }

    impl Run<'_> {
        /// SAFETY: the CPU has AVX-512F and FMA; `c` is a multiple of 16.
        #[target_feature(enable = "avx512f,fma")]
        #[inline]
        pub(super) unsafe fn pixels<const K: usize>(&self, out: &mut [f32]) {
            let (row, s, c) = (self.row, self.stride, self.c);
            // The last value read: tap (K−1, K−1) of the last pixel, its last channel.
            let last = (K - 1) * row + ((PIXELS - 1) * s + K - 1) * c + c;
            assert!(c % 16 == 0 && self.x.len() >= last && out.len() == PIXELS * c, "an interior run");
            assert!(self.weight.len() >= K * K * c && self.bias.len() >= c, "depthwise weights");
            let (x, w, b, o) = (self.x.as_ptr(), self.weight.as_ptr(), self.bias.as_ptr(), out.as_mut_ptr());
            for c0 in (0..c).step_by(16) {
                // SAFETY: every offset below is under `last`, K·K·c or c (asserted above).
                unsafe {
                    let mut acc = [_mm512_loadu_ps(b.add(c0)); PIXELS];
                    for ky in 0..K {
                        for kx in 0..K {
                            let wt = _mm512_loadu_ps(w.add((ky * K + kx) * c + c0));
                            let tap = x.add(ky * row + kx * c + c0);
                            for (p, acc) in acc.iter_mut().enumerate() {
                                *acc = _mm512_fmadd_ps(_mm512_loadu_ps(tap.add(p * s * c)), wt, *acc);
                            }
                        }
                    }
                    for (p, acc) in acc.iter().enumerate() {
                        _mm512_storeu_ps(o.add(p * c + c0), *acc);
                    }
                }
            }
        }

        /// Output pixels `0..P` of a row, 8 channels at a time, their taps in the rows `rows` of
        /// the kernel (those inside the image; `x` starts at the first pixel's tap in the first of
        /// them) and in all `K` columns. Each input pixel of a kernel row is loaded once and
        /// serves every output that reads it (`K` of them at stride 1), so the loop is bound by
        /// its multiply-adds, not its loads; `P` sums, a row's `K` weights and the input fit the
        /// 16 registers. Per output the bias, then the taps by row and column in order: the same
        /// sums as [`super::depthwise_pixel`] with FMA; then the activation `act`, before the one
        /// store.
        ///
        /// SAFETY: the CPU has AVX2 and FMA; `c` is a multiple of 8.
        #[target_feature(enable = "avx2,fma")]
        #[inline]
        pub(super) unsafe fn columns_avx2<const K: usize, const S: usize, const P: usize>(
            &self,
            rows: std::ops::Range<usize>,
            act: super::Activation,
            out: &mut [f32],
        ) {
            let (row, c) = (self.row, self.c);
            assert_eq!(self.stride, S, "the run's stride");
            // The last value read: the last row's tap K−1 of the last pixel, its last channel.
            let last = (rows.len() - 1) * row + ((P - 1) * S + K - 1) * c + c;
            assert!(c % 8 == 0 && self.x.len() >= last && out.len() == P * c, "a run inside the image");
            assert!(rows.end <= K && self.weight.len() >= K * K * c && self.bias.len() >= c, "depthwise weights");
            let (x, w, b, o) = (self.x.as_ptr(), self.weight.as_ptr(), self.bias.as_ptr(), out.as_mut_ptr());
            for c0 in (0..c).step_by(8) {
                // SAFETY: every offset below is under `last`, K·K·c or c (asserted above).
                unsafe {
                    let mut acc = [_mm256_loadu_ps(b.add(c0)); P];
                    for (i, ky) in rows.clone().enumerate() {
                        let wt: [__m256; K] = std::array::from_fn(|kx| _mm256_loadu_ps(w.add((ky * K + kx) * c + c0)));
                        let tap = x.add(i * row + c0);
                        for j in 0..(P - 1) * S + K {
                            let v = _mm256_loadu_ps(tap.add(j * c));
                            for (p, acc) in acc.iter_mut().enumerate() {
                                if j >= S * p && j - S * p < K {
                                    *acc = _mm256_fmadd_ps(v, wt[j - S * p], *acc);
                                }
                            }
                        }
                    }
                    let (zero, six) = (_mm256_setzero_ps(), _mm256_set1_ps(6.0));
                    for (p, acc) in acc.iter().enumerate() {
                        // As f32::max and clamp (the activation's scalar form), as the 1×1
                        // kernel's epilogue: NaN and -0 pass as they would there.
                        let y = match act {
                            super::Activation::None => *acc,
                            super::Activation::Relu => _mm256_max_ps(*acc, zero),
                            super::Activation::Relu6 => _mm256_min_ps(six, _mm256_max_ps(zero, *acc)),
                        };
                        _mm256_storeu_ps(o.add(p * c + c0), y);
                    }
                }
            }
        }
    }

    /// Output pixels a run of [`Run::columns_avx2`] sums together at stride 1: 8 sums, a 5×5
    /// kernel row's 5 weights and the input are 14 of the 16 registers (10 sums spilled).
    pub(super) const AVX2_RUN: usize = 8;
    /// ...and at stride 2, where a run reads twice the columns: with 8 pixels a run's inputs
    /// (19 columns × 5 rows × 144 channels) outgrew L1 before its second 8 channels were read;
    /// 4 ran the stride-2 layers ~25 % faster (2 and 3 no faster).
    pub(super) const AVX2_RUN_S2: usize = 4;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{same_padding, BatchNorm};

    #[test]
    fn depthwise_matches_a_naive_loop() {
        // The same sums in the same order as the per-pixel loop (to float rounding: the
        // kernels fuse each multiply-add where the CPU can). Kernels 3
        // and 5, strides 1 and 2, images narrower than the kernel too.
        // 3 channels: the scalar tail alone; 35: two blocks of lanes and a tail. Rows wide
        // enough for whole runs of interior pixels (4 generic, 4 or 8 on AVX2 with channels in
        // 8s, 8 on AVX-512 with channels in 16s), and with a run cut short at the edge.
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
            (5, 1, 7, 40, 32),
            (5, 2, 9, 41, 16),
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
                        let got = y.at(oy, ox)[ch];
                        assert!(
                            (got - s).abs() <= 1e-5 * (1.0 + s.abs()),
                            "k {k} stride {stride} {h}x{w} at ({oy},{ox},{ch}): {got} vs {s}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn every_kernel_variant_gives_the_same_rows_to_float_rounding() {
        // Each variant this CPU can run, row by row, against the plain one: interior runs of
        // 4 and 8 pixels, AVX2's runs of 8 (stride 1) and 4 (stride 2) and single columns,
        // in rows whose kernel is cut by the top or bottom edge too; edges; channels in 16s,
        // in 8s only (24), and neither; each activation (the AVX2 runs apply it in registers).
        type Row = fn(&Depthwise, MapView, usize, (usize, usize), Activation, &mut [f32]);
        let mut variants: Vec<(&str, Row)> = vec![("picked", depthwise_row)];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has AVX-512F and FMA.
                variants.push(("avx512", |d, x, oy, pad, act, row| unsafe {
                    depthwise_row_avx512(d, x, oy, pad, act, row)
                }));
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has AVX2 and FMA.
                variants
                    .push(("avx2", |d, x, oy, pad, act, row| unsafe { depthwise_row_avx2(d, x, oy, pad, act, row) }));
            }
        }
        for (k, stride, h, w, c) in [
            (3, 1, 6, 37, 32),
            (5, 2, 11, 45, 48),
            (3, 2, 7, 29, 19),
            (5, 1, 6, 30, 16),
            (5, 1, 9, 23, 24),
            (3, 2, 5, 18, 24),
        ] {
            let x = Map { h, w, c, data: (0..h * w * c).map(|i| (i as f32 * 0.13).sin() * 2.0).collect() };
            let wt: Vec<f32> = (0..c * k * k).map(|i| (i as f32 * 0.07).cos()).collect();
            let bn = BatchNorm { scale: vec![1.0; c], shift: (0..c).map(|i| i as f32 * 0.1).collect() };
            let dw = Depthwise::from_torch(&wt, &[c, 1, k, k], stride, &bn);
            let (oh, pt) = same_padding(h, k, stride);
            let (ow, pl) = same_padding(w, k, stride);
            for (oy, act) in
                (0..oh).flat_map(|oy| [Activation::None, Activation::Relu, Activation::Relu6].map(|a| (oy, a)))
            {
                let mut want = vec![0.0f32; ow * c];
                depthwise_row_body::<false, false, false>(&dw, x.view(), oy, (pt, pl), act, &mut want);
                for (name, row_of) in &variants {
                    let mut got = vec![f32::NAN; ow * c];
                    row_of(&dw, x.view(), oy, (pt, pl), act, &mut got);
                    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                        assert!(
                            (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
                            "{name} k{k} s{stride} row {oy} {act:?} [{i}]: {g} vs {w}"
                        );
                    }
                }
            }
        }
    }
}
