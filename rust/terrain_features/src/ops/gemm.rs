//! The convolutions' GEMM on a CPU without AVX2 and FMA (`pointwise`'s fallback):
//! matrixmultiply's sgemm with a bias, activation and skip fused into one pass over each block
//! of rows; and that pass, which the AVX2 kernel ends with too.

use super::{Activation, Epilogue};

/// `out[rows × n] = act(a[rows × k] · b[k × n] + bias) + residual` on this thread, the
/// activation and the residual applied while the block is in cache; `out`'s length gives the
/// rows, `a` holds at least those rows, `epilogue.residual` starts at the first of them. Each
/// output value is the same to the bit however the rows are split, so callers may split them as
/// suits their caches.
pub(crate) fn gemm_bias_into(
    a: &[f32],
    k: usize,
    b: &[f32],
    n: usize,
    bias: &[f32],
    epilogue: Epilogue,
    out: &mut [f32],
) {
    let r = out.len() / n;
    assert!(out.len() == r * n && a.len() >= r * k && b.len() >= k * n && bias.len() == n, "gemm shapes");
    // Where the sums over k are one of sgemm's blocks, the bias is added after them, in the
    // epilogue's pass (the same one rounding as sgemm adding the sums to a bias already in
    // `out`); beyond one block it must go in first, as the sum of the first block starts there.
    let bias_first = k > SGEMM_KC;
    if bias_first {
        for row in out.chunks_mut(n) {
            row.copy_from_slice(bias);
        }
    }
    // SAFETY: the slices hold at least r×k, k×n and exactly r×n f32s (checked above) with the
    // strides given.
    unsafe {
        let beta = if bias_first { 1.0 } else { 0.0 };
        matrixmultiply::sgemm(
            r,
            k,
            n,
            1.0,
            a.as_ptr(),
            k as isize,
            1,
            b.as_ptr(),
            n as isize,
            1,
            beta,
            out.as_mut_ptr(),
            n as isize,
            1,
        );
    }
    // One pass per row: bias (where it was not put in first), activation, skip.
    let zero = [0.0f32; 0];
    let add = if bias_first { &zero[..] } else { bias };
    match epilogue.residual {
        None => out.chunks_mut(n).for_each(|o| finish_row(o, add, epilogue.act, &zero)),
        Some(res) => out.chunks_mut(n).zip(res.chunks(n)).for_each(|(o, res)| finish_row(o, add, epilogue.act, res)),
    }
}

/// `o = act(o + bias) + residual`, an empty `bias` or `residual` being none.
#[inline(always)]
pub(super) fn finish_row(o: &mut [f32], bias: &[f32], act: Activation, residual: &[f32]) {
    if !bias.is_empty() {
        match act {
            Activation::None => o.iter_mut().zip(bias).for_each(|(o, b)| *o += b),
            Activation::Relu => o.iter_mut().zip(bias).for_each(|(o, b)| *o = (*o + b).max(0.0)),
            Activation::Relu6 => o.iter_mut().zip(bias).for_each(|(o, b)| *o = (*o + b).clamp(0.0, 6.0)),
        }
    } else {
        act.apply(o);
    }
    o.iter_mut().zip(residual).for_each(|(o, r)| *o += r);
}

/// matrixmultiply's block of the summed dimension for f32 (its `S_KC`, 0.3.x).
const SGEMM_KC: usize = 256;
