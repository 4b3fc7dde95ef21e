//! Rounding without libm. The baseline x86-64 target has no SSE4.1 rounding instruction, so
//! `f64::round` and `floor` compile to library calls, once per point or pixel in the loops that
//! use them (projecting a cloud into the image, rectifying an image). These give the same
//! results as `round` through the truncating conversion every x86-64 has.

/// `x.round() as i64` (halves away from zero) for finite `|x| < 2^52`.
#[inline]
pub fn round_i64(x: f64) -> i64 {
    let t = x as i64;
    // Exact: x and its truncation are less than 1 apart and of the same sign.
    let f = x - t as f64;
    t + (f >= 0.5) as i64 - (f <= -0.5) as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounds_as_the_library_does() {
        let below_half = 0.5f64.next_down();
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, below_half, -below_half, 1.0 - f64::EPSILON];
        xs.extend([639.5f64, 639.499_999_999_999_9, 4503599627370495.5, -4503599627370495.5]);
        let mut s = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..100_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            xs.push((s as i64 as f64) * 1e-13);
            xs.push((s % 4096) as f64 * 0.125 - 256.0);
        }
        for x in xs {
            assert_eq!(round_i64(x), x.round() as i64, "{x:e}");
        }
    }
}
