//! 1×1 convolutions (an MBConv's expand and project) as a GEMM written for their shape: 16–480
//! input channels and 16–480 outputs over tens of thousands of pixels. The weights are packed
//! once, in panels of [`PANEL`] outputs; the pixels are read where they lie, a few rows at a
//! time, each input value broadcast against a panel's row and summed in registers with FMA
//! (AVX-512 or AVX2 intrinsics). A general sgemm packs the pixels again on every call, a copy
//! as large as the layer's input; here nothing is copied but the weights, once. Without AVX2
//! and FMA it is matrixmultiply's sgemm.

use super::gemm::finish_row;
use super::Epilogue;

/// Output channels a panel holds: two AVX-512 registers.
pub const PANEL: usize = 32;

/// A `k × n` weight matrix in panels of [`PANEL`] columns, each panel's `k` rows contiguous
/// (the last panel zero-padded).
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
        let panels = n.div_ceil(PANEL);
        let mut data = vec![0.0; panels * k * PANEL];
        for (j, panel) in data.chunks_mut(k * PANEL).enumerate() {
            for (t, row) in panel.chunks_mut(PANEL).enumerate() {
                let (c0, c1) = (j * PANEL, ((j + 1) * PANEL).min(n));
                row[..c1 - c0].copy_from_slice(&w[t * n + c0..t * n + c1]);
            }
        }
        Panels { k, n, data }
    }

    fn panel(&self, j: usize) -> &[f32] {
        &self.data[j * self.k * PANEL..(j + 1) * self.k * PANEL]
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

/// The stored sums of a block: per row, one panel's [`PANEL`] values, then the epilogue.
fn store_block(
    sums: &[[f32; PANEL]],
    r0: usize,
    j: usize,
    w: &Panels,
    bias: &[f32],
    epilogue: Epilogue,
    out: &mut [f32],
) {
    let n = w.n;
    let (c0, c1) = (j * PANEL, ((j + 1) * PANEL).min(n));
    for (p, s) in sums.iter().enumerate() {
        let at = (r0 + p) * n;
        let o = &mut out[at + c0..at + c1];
        o.copy_from_slice(&s[..c1 - c0]);
        let residual = epilogue.residual.map_or(&[][..], |r| &r[at + c0..at + c1]);
        finish_row(o, &bias[c0..c1], epilogue.act, residual);
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{store_block, Panels, PANEL};
    use crate::ops::{Activation, Epilogue};
    use std::arch::x86_64::*;

    /// Rows summed together on AVX-512: 8 rows × 2 registers of 16 = 16 of its 32 registers.
    const MR512: usize = 8;
    /// On AVX2: 3 rows × 4 registers of 8 = 12 of its 16, 4 left for a panel's row.
    const MR256: usize = 3;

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
    /// Panel by panel (it stays in cache while every row passes), 8 rows at a time; the sums
    /// start from the bias, and the activation and skip are applied in registers before a
    /// masked store, so a panel past the last output writes nothing there. A tail of at most
    /// 16 outputs takes one register a row instead of two.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn pointwise_avx512(a: &[f32], w: &Panels, bias: &[f32], epilogue: Epilogue, out: &mut [f32]) {
        let (k, n) = (w.k, w.n);
        let rows = out.len() / n;
        for j in 0..n.div_ceil(PANEL) {
            let c0 = j * PANEL;
            let valid = (n - c0).min(PANEL);
            let mask = |lanes: usize| -> __mmask16 { ((1u32 << lanes.min(16)) - 1) as __mmask16 };
            let masks = [mask(valid), mask(valid.saturating_sub(16))];
            // SAFETY: masked-off lanes are not read; `bias` holds n values.
            let b = unsafe {
                [
                    _mm512_maskz_loadu_ps(masks[0], bias.as_ptr().add(c0)),
                    _mm512_maskz_loadu_ps(masks[1], bias.as_ptr().add(c0 + 16)),
                ]
            };
            let panel = w.panel(j).as_ptr();
            for r0 in (0..rows).step_by(MR512) {
                let mr = MR512.min(rows - r0);
                let src = unsafe { block_rows::<MR512>(a, k, r0, rows) };
                let at: [usize; MR512] = std::array::from_fn(|p| (r0 + p.min(mr - 1)) * n + c0);
                let block = Block512 { src, k, panel, bias: b, masks, at, rows: mr };
                // SAFETY: as this function's.
                unsafe {
                    if valid > 16 {
                        block.run::<2>(epilogue, out);
                    } else {
                        block.run::<1>(epilogue, out);
                    }
                }
            }
        }
    }

    /// One block of up to [`MR512`] rows against one panel.
    struct Block512 {
        src: [*const f32; MR512],
        k: usize,
        panel: *const f32,
        bias: [__m512; 2],
        masks: [__mmask16; 2],
        /// Where each row's outputs for this panel start in `out` (and in the residual).
        at: [usize; MR512],
        rows: usize,
    }

    impl Block512 {
        /// `R` registers a row (2: a whole panel; 1: its first 16 outputs).
        ///
        /// SAFETY: AVX-512F; the pointers and offsets are within `a`, the panel and `out`.
        #[inline(always)]
        unsafe fn run<const R: usize>(&self, epilogue: Epilogue, out: &mut [f32]) {
            let mut c = [_mm512_setzero_ps(); 2 * MR512];
            for p in 0..MR512 {
                for q in 0..R {
                    c[2 * p + q] = self.bias[q];
                }
            }
            for t in 0..self.k {
                // SAFETY: the panel holds k rows of PANEL values; each source row k values.
                unsafe {
                    let w0 = _mm512_loadu_ps(self.panel.add(t * PANEL));
                    let w1 = if R == 2 { _mm512_loadu_ps(self.panel.add(t * PANEL + 16)) } else { w0 };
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

    /// SAFETY: the CPU has AVX2 and FMA; `a` holds `rows × k`, `out` `rows × n`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn pointwise_avx2(a: &[f32], w: &Panels, bias: &[f32], epilogue: Epilogue, out: &mut [f32]) {
        let (k, n) = (w.k, w.n);
        let rows = out.len() / n;
        let mut sums = [[0.0f32; PANEL]; MR256];
        for r0 in (0..rows).step_by(MR256) {
            let src = unsafe { block_rows::<MR256>(a, k, r0, rows) };
            for j in 0..n.div_ceil(PANEL) {
                let panel = w.panel(j).as_ptr();
                let mut c = [_mm256_setzero_ps(); 4 * MR256];
                for t in 0..k {
                    // SAFETY: the panel holds k rows of PANEL; each row of `a` k values.
                    let wt: [__m256; 4] =
                        std::array::from_fn(|q| unsafe { _mm256_loadu_ps(panel.add(t * PANEL + 8 * q)) });
                    for p in 0..MR256 {
                        let v = _mm256_set1_ps(unsafe { *src[p].add(t) });
                        for q in 0..4 {
                            c[4 * p + q] = _mm256_fmadd_ps(v, wt[q], c[4 * p + q]);
                        }
                    }
                }
                for (p, s) in sums.iter_mut().enumerate() {
                    for q in 0..4 {
                        // SAFETY: each row of `sums` holds 32 floats.
                        unsafe { _mm256_storeu_ps(s.as_mut_ptr().add(8 * q), c[4 * p + q]) };
                    }
                }
                store_block(&sums[..MR256.min(rows - r0)], r0, j, w, bias, epilogue, out);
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
        // Rows not a multiple of any block, outputs not a multiple of a panel, k from 1 up.
        for (rows, k, n) in [(1, 1, 1), (7, 3, 5), (17, 16, 96), (33, 96, 24), (9, 480, 80), (40, 24, 33)] {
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
            for ((name, kernel), (act, res)) in kernels
                .iter()
                .flat_map(|k| [(Activation::None, None), (Activation::Relu6, Some(&residual[..]))].map(|e| (k, e)))
            {
                let mut out = vec![f32::NAN; rows * n];
                kernel(&a, &panels, &w, &bias, Epilogue { act, residual: res }, &mut out);
                for r in 0..rows {
                    for c in 0..n {
                        let mut s = bias[c] as f64;
                        for t in 0..k {
                            s += a[r * k + t] as f64 * w[t * n + c] as f64;
                        }
                        let mut want = s as f32;
                        if act == Activation::Relu6 {
                            want = want.clamp(0.0, 6.0) + residual[r * n + c];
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
