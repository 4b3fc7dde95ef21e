//! 1×1 convolutions (an MBConv's expand and project) as a GEMM written for their shape: 16–480
//! input channels and 16–480 outputs over tens of thousands of pixels. The weights are packed
//! once, in groups of [`GROUP`] outputs; the pixels are read where they lie, a few rows at a
//! time, each input value broadcast against a group's row and summed in registers with FMA
//! (AVX-512 or AVX2 intrinsics). A general sgemm packs the pixels again on every call, a copy
//! as large as the layer's input; here nothing is copied but the weights, once. Without AVX2
//! and FMA it is matrixmultiply's sgemm.

use super::Epilogue;

/// Output channels a group of packed weights holds: one AVX-512 register, two AVX2 ones. The
/// AVX-512 kernel sums two groups a pass, the AVX2 kernel one.
pub const GROUP: usize = 16;

/// A `k × n` weight matrix in groups of [`GROUP`] columns, each group's `k` rows contiguous (the
/// last group zero-padded): what the kernels read, in the order they read it.
#[derive(Debug, Clone, PartialEq)]
pub struct Panels {
    pub k: usize,
    pub n: usize,
    data: Vec<f32>,
}

impl Panels {
    /// From `w`, `k` rows of `n`, row-major.
    pub fn pack(w: &[f32], k: usize, n: usize) -> Panels {
        assert_eq!(w.len(), k * n, "weights k x n");
        let groups = n.div_ceil(GROUP);
        let mut data = vec![0.0; groups * k * GROUP];
        for (j, group) in data.chunks_mut(k * GROUP).enumerate() {
            for (t, row) in group.chunks_mut(GROUP).enumerate() {
                let (c0, c1) = (j * GROUP, ((j + 1) * GROUP).min(n));
                row[..c1 - c0].copy_from_slice(&w[t * n + c0..t * n + c1]);
            }
        }
        Panels { k, n, data }
    }

    /// Group `j`'s `k` rows of [`GROUP`] weights.
    fn group(&self, j: usize) -> &[f32] {
        &self.data[j * self.k * GROUP..(j + 1) * self.k * GROUP]
    }
}

/// A `k × n` matrix packed for the 1×1 convolutions' GEMM, for other products of the same
/// shape (many rows of `k` against `n` columns: the classifier's distances to prototypes).
#[derive(Debug, Clone, PartialEq)]
pub struct PackedMatrix {
    packed: Panels,
    unpacked: Vec<f32>,
}

impl PackedMatrix {
    /// From `w`, `k` rows of `n`, row-major.
    pub fn new(w: &[f32], k: usize, n: usize) -> PackedMatrix {
        PackedMatrix { packed: Panels::pack(w, k, n), unpacked: w.to_vec() }
    }

    /// `out[rows × n] = a[rows × k] · w + bias` on this thread (`out`'s length gives the rows).
    pub fn multiply_into(&self, a: &[f32], bias: &[f32], out: &mut [f32]) {
        pointwise_into(a, &self.packed, &self.unpacked, bias, super::Epilogue::NONE, out)
    }
}

/// `out[rows × n] = act(a[rows × k] · w + bias) + residual` on this thread; `out`'s length
/// gives the rows, `a` holds at least as many, `epilogue.residual` starts at the first. On a
/// CPU without AVX2 and FMA, matrixmultiply's sgemm on `unpacked` (the same `k × n` weights).
pub(crate) fn pointwise_into(
    a: &[f32],
    w: &Panels,
    unpacked: &[f32],
    bias: &[f32],
    epilogue: Epilogue,
    out: &mut [f32],
) {
    let rows = out.len() / w.n;
    assert!(out.len() == rows * w.n && a.len() >= rows * w.k && bias.len() == w.n, "pointwise shapes");
    if let Some(r) = epilogue.residual {
        assert!(r.len() >= out.len(), "residual shape");
    }
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just now; the shapes were checked above.
            return unsafe { x86::pointwise_avx512(a, w, bias, epilogue, out) };
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA, checked just now; the shapes were checked above.
            return unsafe { x86::pointwise_avx2(a, w, bias, epilogue, out) };
        }
    }
    super::gemm::gemm_bias_into(a, w.k, unpacked, w.n, bias, epilogue, out)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Panels, GROUP};
    use crate::ops::{Activation, Epilogue};
    use std::arch::x86_64::*;

    /// Rows summed together on AVX-512: 8 rows × 2 registers of 16 = 16 of its 32 registers.
    const MR512: usize = 8;
    /// On AVX2: 6 rows × 2 registers of 8 = 12 of its 16, 2 for a group's row, 1 broadcast.
    const MR256: usize = 6;

    /// The rows a block reads (a short last block repeats its last row; only its own rows are
    /// stored).
    ///
    /// SAFETY (callers): `a` holds `rows × k` values.
    unsafe fn block_rows<const MR: usize>(a: &[f32], k: usize, r0: usize, rows: usize) -> [*const f32; MR] {
        let mr = MR.min(rows - r0);
        std::array::from_fn(|p| unsafe { a.as_ptr().add((r0 + p.min(mr - 1)) * k) })
    }

    /// SAFETY: the CPU has AVX-512F; `a` holds `rows × k`, `out` and any residual `rows × n`.
    ///
    /// Two groups (32 outputs) at a time, each pair staying in cache while every row passes, 8
    /// rows at a time; the sums start from the bias, and the activation and skip are applied in
    /// registers before a masked store, so lanes past the last output write nothing. A tail of
    /// at most 16 outputs takes one register a row instead of two.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn pointwise_avx512(a: &[f32], w: &Panels, bias: &[f32], epilogue: Epilogue, out: &mut [f32]) {
        let (k, n) = (w.k, w.n);
        let rows = out.len() / n;
        for j in 0..n.div_ceil(2 * GROUP) {
            let c0 = j * 2 * GROUP;
            let valid = (n - c0).min(2 * GROUP);
            let mask = |lanes: usize| -> __mmask16 { ((1u32 << lanes.min(16)) - 1) as __mmask16 };
            let masks = [mask(valid), mask(valid.saturating_sub(16))];
            // SAFETY: masked-off lanes are not read; `bias` holds n values.
            let b = unsafe {
                [
                    _mm512_maskz_loadu_ps(masks[0], bias.as_ptr().add(c0)),
                    _mm512_maskz_loadu_ps(masks[1], bias.as_ptr().add(c0 + 16)),
                ]
            };
            // The second group exists when more than 16 outputs are left (then `run::<2>`).
            let groups =
                [w.group(2 * j).as_ptr(), if valid > GROUP { w.group(2 * j + 1).as_ptr() } else { std::ptr::null() }];
            for r0 in (0..rows).step_by(MR512) {
                let mr = MR512.min(rows - r0);
                let src = unsafe { block_rows::<MR512>(a, k, r0, rows) };
                let at: [usize; MR512] = std::array::from_fn(|p| (r0 + p.min(mr - 1)) * n + c0);
                let block = Block512 { src, k, groups, bias: b, masks, at, rows: mr };
                // SAFETY: as this function's.
                unsafe {
                    if valid > GROUP {
                        block.run::<2>(epilogue, out);
                    } else {
                        block.run::<1>(epilogue, out);
                    }
                }
            }
        }
    }

    /// One block of up to [`MR512`] rows against two groups of weights.
    struct Block512 {
        src: [*const f32; MR512],
        k: usize,
        groups: [*const f32; 2],
        bias: [__m512; 2],
        masks: [__mmask16; 2],
        /// Where each row's outputs for these groups start in `out` (and in the residual).
        at: [usize; MR512],
        rows: usize,
    }

    impl Block512 {
        /// `R` registers a row (2: both groups; 1: the first).
        ///
        /// SAFETY: AVX-512F; the pointers and offsets are within `a`, the groups and `out`.
        #[inline(always)]
        unsafe fn run<const R: usize>(&self, epilogue: Epilogue, out: &mut [f32]) {
            let mut c = [_mm512_setzero_ps(); 2 * MR512];
            for p in 0..MR512 {
                for q in 0..R {
                    c[2 * p + q] = self.bias[q];
                }
            }
            for t in 0..self.k {
                // SAFETY: a group holds k rows of GROUP values (the second is read only for R =
                // 2, when it exists); each source row k values.
                unsafe {
                    let w0 = _mm512_loadu_ps(self.groups[0].add(t * GROUP));
                    let w1 = if R == 2 { _mm512_loadu_ps(self.groups[1].add(t * GROUP)) } else { w0 };
                    for p in 0..MR512 {
                        let v = _mm512_set1_ps(*self.src[p].add(t));
                        c[2 * p] = _mm512_fmadd_ps(v, w0, c[2 * p]);
                        if R == 2 {
                            c[2 * p + 1] = _mm512_fmadd_ps(v, w1, c[2 * p + 1]);
                        }
                    }
                }
            }
            let (zero, six) = (_mm512_setzero_ps(), _mm512_set1_ps(6.0));
            for p in 0..self.rows {
                for q in 0..R {
                    let mut x = c[2 * p + q];
                    x = match epilogue.act {
                        Activation::None => x,
                        Activation::Relu => _mm512_max_ps(x, zero),
                        Activation::Relu6 => _mm512_min_ps(_mm512_max_ps(x, zero), six),
                    };
                    let at = self.at[p] + 16 * q;
                    // SAFETY: masked-off lanes are neither read nor written; the rest are
                    // within `out` and the residual (`rows × n`).
                    unsafe {
                        if let Some(r) = epilogue.residual {
                            x = _mm512_add_ps(x, _mm512_maskz_loadu_ps(self.masks[q], r.as_ptr().add(at)));
                        }
                        _mm512_mask_storeu_ps(out.as_mut_ptr().add(at), self.masks[q], x);
                    }
                }
            }
        }
    }

    /// SAFETY: the CPU has AVX2 and FMA; `a` holds `rows × k`, `out` and any residual `rows × n`.
    ///
    /// [`MC256`] rows at a time (they stay in the core's L2 cache), and over them one group of
    /// weights at a time (it stays in L1 while those rows pass), [`MR256`] rows a block: each
    /// weight loaded serves six rows (three rows against 32 outputs would stream twice the
    /// weights from L2 for the same sums). The sums start from zero and run over the inputs in
    /// order; then the bias, the activation and the skip, each rounded once, in registers, and
    /// one store (masked in the last group).
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn pointwise_avx2(a: &[f32], w: &Panels, bias: &[f32], epilogue: Epilogue, out: &mut [f32]) {
        // One copy of the loops for each epilogue, so that a block's epilogue is straight-line
        // code on registers. With the epilogue chosen per row inside the loop, whether LLVM
        // kept the sums in registers changed with unrelated edits elsewhere in the crate: one
        // build ran the same layer 25 % slower than another.
        let residual = epilogue.residual.map_or(std::ptr::null(), |r| r.as_ptr());
        // SAFETY: as this function's.
        unsafe {
            match (epilogue.act, epilogue.residual.is_some()) {
                (Activation::None, false) => with_epilogue::<NONE, false>(a, w, bias, residual, out),
                (Activation::None, true) => with_epilogue::<NONE, true>(a, w, bias, residual, out),
                (Activation::Relu, false) => with_epilogue::<RELU, false>(a, w, bias, residual, out),
                (Activation::Relu, true) => with_epilogue::<RELU, true>(a, w, bias, residual, out),
                (Activation::Relu6, false) => with_epilogue::<RELU6, false>(a, w, bias, residual, out),
                (Activation::Relu6, true) => with_epilogue::<RELU6, true>(a, w, bias, residual, out),
            }
        }
    }

    /// [`Activation`] as a const parameter.
    const NONE: u8 = 0;
    const RELU: u8 = 1;
    const RELU6: u8 = 2;

    /// [`pointwise_avx2`] for one activation `ACT` and with (`RES`) or without a skip.
    ///
    /// SAFETY: as [`pointwise_avx2`]'s; `residual` holds `rows × n` values when `RES`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn with_epilogue<const ACT: u8, const RES: bool>(
        a: &[f32],
        w: &Panels,
        bias: &[f32],
        residual: *const f32,
        out: &mut [f32],
    ) {
        let (k, n) = (w.k, w.n);
        let rows = out.len() / n;
        for c0 in (0..rows).step_by(MC256) {
            let c1 = (c0 + MC256).min(rows);
            for j in 0..n.div_ceil(GROUP) {
                let col = j * GROUP;
                let valid = (n - col).min(GROUP);
                let group = w.group(j).as_ptr();
                for r0 in (c0..c1).step_by(MR256) {
                    // SAFETY: `a` holds rows × k values, and c1 ≤ rows.
                    let src = unsafe { block_rows::<MR256>(a, k, r0, c1) };
                    let block = Block256 { src, k, group, col, valid, rows: MR256.min(c1 - r0), r0, n };
                    // SAFETY: as this function's.
                    unsafe {
                        match valid {
                            GROUP => block.run::<2, true, ACT, RES>(bias, residual, out),
                            9.. => block.run::<2, false, ACT, RES>(bias, residual, out),
                            _ => block.run::<1, false, ACT, RES>(bias, residual, out),
                        }
                    }
                }
            }
        }
    }

    /// Rows an AVX2 chunk holds: 96 rows of up to 480 inputs are 184 KB, within a 512 KB L2.
    const MC256: usize = 16 * MR256;

    /// One block of up to [`MR256`] rows against one group of weights.
    struct Block256 {
        src: [*const f32; MR256],
        k: usize,
        group: *const f32,
        /// The group's first output, and how many of its outputs are real (≤ GROUP).
        col: usize,
        valid: usize,
        /// Rows of the block to store, from row `r0` of `out` (`n` outputs a row).
        rows: usize,
        r0: usize,
        n: usize,
    }

    impl Block256 {
        /// `R` registers a row (2: the whole group; 1: its first 8 outputs); `FULL` when all
        /// [`GROUP`] outputs are real (no masks); activation `ACT`; the skip added when `RES`.
        ///
        /// SAFETY: AVX2 and FMA; the pointers are within `a` and the group; `out` and, when
        /// `RES`, `residual` hold `(r0 + rows) × n` values.
        #[inline(always)]
        unsafe fn run<const R: usize, const FULL: bool, const ACT: u8, const RES: bool>(
            &self,
            bias: &[f32],
            residual: *const f32,
            out: &mut [f32],
        ) {
            let mut c = [_mm256_setzero_ps(); 2 * MR256];
            for t in 0..self.k {
                // SAFETY: the group holds k rows of GROUP values; each source row k values.
                unsafe {
                    let w0 = _mm256_loadu_ps(self.group.add(t * GROUP));
                    let w1 = if R == 2 { _mm256_loadu_ps(self.group.add(t * GROUP + 8)) } else { w0 };
                    for p in 0..MR256 {
                        let v = _mm256_broadcast_ss(&*self.src[p].add(t));
                        c[2 * p] = _mm256_fmadd_ps(v, w0, c[2 * p]);
                        if R == 2 {
                            c[2 * p + 1] = _mm256_fmadd_ps(v, w1, c[2 * p + 1]);
                        }
                    }
                }
            }
            // Lanes of each register that are real outputs: all of them but in the last group.
            let lanes = |q: usize| self.valid.saturating_sub(8 * q).min(8);
            // Lane i is real when i < lanes(q), as SLIC's AVX2 assignment masks its candidates.
            let mask = |q: usize| {
                _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes(q) as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7))
            };
            let masks = [mask(0), mask(1)];
            // SAFETY: masked-off lanes are neither read nor written; the rest are within `bias`,
            // `out` and the residual.
            unsafe {
                let load = |p: *const f32, q: usize| {
                    if FULL {
                        _mm256_loadu_ps(p)
                    } else {
                        _mm256_maskload_ps(p, masks[q])
                    }
                };
                let b = [load(bias.as_ptr().add(self.col), 0), load(bias.as_ptr().add(self.col + 8), 1)];
                let (zero, six) = (_mm256_setzero_ps(), _mm256_set1_ps(6.0));
                // Every row of the block, unrolled (the sums stay in registers); a short last
                // block stores only its own.
                for p in 0..MR256 {
                    if p >= self.rows {
                        break;
                    }
                    for q in 0..R {
                        let mut x = _mm256_add_ps(c[2 * p + q], b[q]);
                        // As f32::max and clamp: NaN and -0 pass as they would there.
                        x = match ACT {
                            NONE => x,
                            RELU => _mm256_max_ps(x, zero),
                            _ => _mm256_min_ps(six, _mm256_max_ps(zero, x)),
                        };
                        let at = (self.r0 + p) * self.n + self.col + 8 * q;
                        if RES {
                            x = _mm256_add_ps(x, load(residual.add(at), q));
                        }
                        if FULL {
                            _mm256_storeu_ps(out.as_mut_ptr().add(at), x);
                        } else {
                            _mm256_maskstore_ps(out.as_mut_ptr().add(at), masks[q], x);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::Activation;

    #[test]
    fn pointwise_agrees_with_the_definition() {
        // Rows not a multiple of any block or chunk, outputs not a multiple of a group, k from 1 up.
        for (rows, k, n) in
            [(1, 1, 1), (7, 3, 5), (17, 16, 96), (33, 96, 24), (9, 480, 80), (40, 24, 33), (203, 40, 20)]
        {
            let a: Vec<f32> = (0..rows * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let w: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let bias: Vec<f32> = (0..n).map(|i| i as f32 * 0.01 - 0.2).collect();
            let residual: Vec<f32> = (0..rows * n).map(|i| (i as f32 * 0.05).sin()).collect();
            let panels = Panels::pack(&w, k, n);
            // Every kernel this CPU can run, not only the one `pointwise_into` picks.
            type Kernel = fn(&[f32], &Panels, &[f32], &[f32], Epilogue, &mut [f32]);
            let mut kernels: Vec<(&str, Kernel)> = vec![
                ("picked", pointwise_into),
                ("sgemm", |a, w, u, b, e, o| super::super::gemm::gemm_bias_into(a, w.k, u, w.n, b, e, o)),
            ];
            #[cfg(target_arch = "x86_64")]
            {
                if std::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has AVX-512F; the shapes are the test's own, in bounds.
                    kernels.push(("avx512", |a, w, _, b, e, o| unsafe { x86::pointwise_avx512(a, w, b, e, o) }));
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU has AVX2 and FMA; the shapes are the test's own.
                    kernels.push(("avx2", |a, w, _, b, e, o| unsafe { x86::pointwise_avx2(a, w, b, e, o) }));
                }
            }
            for ((name, kernel), (act, res)) in kernels.iter().flat_map(|k| {
                [(Activation::None, None), (Activation::Relu, None), (Activation::Relu6, Some(&residual[..]))]
                    .map(|e| (k, e))
            }) {
                let mut out = vec![f32::NAN; rows * n];
                kernel(&a, &panels, &w, &bias, Epilogue { act, residual: res }, &mut out);
                for r in 0..rows {
                    for c in 0..n {
                        let mut s = bias[c] as f64;
                        for t in 0..k {
                            s += a[r * k + t] as f64 * w[t * n + c] as f64;
                        }
                        let mut want = s as f32;
                        match act {
                            Activation::None => {}
                            Activation::Relu => want = want.max(0.0),
                            Activation::Relu6 => want = want.clamp(0.0, 6.0) + residual[r * n + c],
                        }
                        let got = out[r * n + c];
                        assert!(
                            (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                            "{name} {rows}x{k}x{n} ({r},{c}): {got} vs {want}"
                        );
                    }
                }
            }
        }
    }
}
