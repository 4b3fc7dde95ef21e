//! Block matching that gives OpenCV's `StereoBM` disparities to the bit, on AVX2.
//!
//! OpenCV's matcher (Konolige's) is compiled for the SSE2 baseline in Debian's build: 8 sums a
//! vector. This one keeps the same integer arithmetic on 16 lanes, recomputes the column that
//! leaves the window instead of keeping it in a ring buffer, and holds a pixel's candidate sums
//! in registers. The steps and their order of ties are OpenCV's, so the answer is the same
//! integer image (`tests/block_matching.rs`), in a little over half the time
//! (`benches/block_matching.rs`):
//!
//! 1. the x-Sobel prefilter, clamped to `[0, 2·cap]` (`cv::StereoBM::PREFILTER_XSOBEL`);
//! 2. per pixel of OpenCV's valid-disparity rectangle and per candidate, the sum of absolute
//!    differences over the `block × block` window;
//! 3. rejected where the window's texture (Σ |prefiltered − cap|) is below the threshold, or
//!    where a candidate more than one step from the best comes within the uniqueness ratio;
//! 4. the first best candidate, refined by OpenCV's parabola-like interpolation to 1/16 px.
//!
//! The speckle filter and the rectangle itself come from OpenCV ([`crate::stereo`]). Where this
//! CPU has no AVX2, the settings need sums wider than 16 bits (OpenCV's own switch: a window
//! over 21 px or a cap over 31) or more than 128 disparities are searched, [`match_pair`]
//! answers `None` and the caller runs OpenCV's matcher.

use std::ops::Range;

/// The settings block matching uses, checked as `cv::StereoBM::compute` checks them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BlockMatching {
    pub min_disparity: i32,
    /// Candidates searched, a positive multiple of 16.
    pub num_disparities: i32,
    /// Odd window side [px], 5..=255.
    pub block_size: i32,
    /// Prefiltered values are clamped to `[0, 2·cap]`, 1..=63.
    pub prefilter_cap: i32,
    /// Least Σ |prefiltered − cap| over a window to match it at all.
    pub texture_threshold: i32,
    /// A second-best more than one candidate away must cost this much more [%].
    pub uniqueness_ratio: i32,
}

/// Fixed-point disparities are in 1/16 px (OpenCV's `DISP_SHIFT` of 4).
pub const DISPARITY_SCALE: i32 = 16;

impl BlockMatching {
    /// The value of a pixel without a match: one step below the smallest disparity.
    pub fn unmatched(&self) -> i16 {
        ((self.min_disparity - 1) * DISPARITY_SCALE) as i16
    }

    fn check(&self, width: usize, height: usize) -> Result<(), String> {
        let b = self.block_size;
        if self.num_disparities <= 0 || self.num_disparities % 16 != 0 {
            return Err(format!("num_disparities = {}: a positive multiple of 16", self.num_disparities));
        }
        if !(5..=255).contains(&b) || b % 2 == 0 || b as usize >= width.min(height) {
            return Err(format!("block_size = {b}: odd, 5..=255 and smaller than the image ({width}x{height})"));
        }
        if !(1..=63).contains(&self.prefilter_cap) {
            return Err(format!("prefilter_cap = {}: 1..=63", self.prefilter_cap));
        }
        if self.texture_threshold < 0 || self.uniqueness_ratio < 0 {
            return Err("texture_threshold and uniqueness_ratio must be non-negative".into());
        }
        Ok(())
    }

    /// OpenCV's switch to 16-bit sums: the largest window cost, block² · 2·cap, fits with room.
    fn sums_fit_16_bits(&self) -> bool {
        self.prefilter_cap <= 31 && self.block_size <= 21
    }
}

/// Where matching runs: OpenCV's valid-disparity rectangle, clipped to where the right window
/// exists (`[x0, x1) × [y0, y1)`; everything outside is unmatched).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MatchRect {
    pub x0: usize,
    pub x1: usize,
    pub y0: usize,
    pub y1: usize,
}

/// The x-Sobel prefilter of `cv::StereoBM` (rows taken in pairs, the row above the first and
/// below the last reflected, the first and last columns and an odd last row set to `cap`).
pub fn prefilter_xsobel(src: &[u8], width: usize, height: usize, cap: i32) -> Vec<u8> {
    let mut dst = vec![cap as u8; width * height];
    if width < 3 {
        return dst;
    }
    let row = |y: usize| &src[y * width..(y + 1) * width];
    let clamp = |v: i32| v.clamp(0, 2 * cap) as u8;
    let mut y = 0;
    while y + 1 < height {
        let above = if y > 0 { y - 1 } else { y + 1 };
        let below = if y + 2 < height { y + 2 } else { y };
        let (s0, s1, s2, s3) = (row(above), row(y), row(y + 1), row(below));
        let (d0, d1) = dst[y * width..(y + 2) * width].split_at_mut(width);
        for x in 1..width - 1 {
            let g = |s: &[u8]| s[x + 1] as i32 - s[x - 1] as i32;
            let (g0, g1, g2, g3) = (g(s0), g(s1), g(s2), g(s3));
            d0[x] = clamp(g0 + 2 * g1 + g2 + cap);
            d1[x] = clamp(g1 + 2 * g2 + g3 + cap);
        }
        y += 2;
    }
    dst
}

/// Fixed-point disparities (1/16 px, [`BlockMatching::unmatched`] where none) of a rectified
/// 8-bit pair, before speckle filtering, or `None` where OpenCV's matcher must run instead.
/// `rect` is OpenCV's valid-disparity rectangle; `threads` splits its rows (0: every core).
pub fn match_pair(
    left: &[u8],
    right: &[u8],
    width: usize,
    height: usize,
    p: &BlockMatching,
    rect: MatchRect,
    threads: usize,
) -> Result<Option<Vec<i16>>, String> {
    p.check(width, height)?;
    if left.len() != width * height || right.len() != width * height {
        return Err(format!("images of {} and {} bytes for {width}x{height}", left.len(), right.len()));
    }
    if !(p.sums_fit_16_bits() && p.num_disparities as usize <= avx2::MAX_DISPARITIES && avx2::available()) {
        return Ok(None);
    }
    let mut out = vec![p.unmatched(); width * height];
    let ndisp = p.num_disparities as usize;
    if rect.x0 >= rect.x1 || rect.y0 >= rect.y1 || ndisp > width {
        return Ok(Some(out));
    }
    let (lp, rp) = (
        prefilter_xsobel(left, width, height, p.prefilter_cap),
        prefilter_xsobel(right, width, height, p.prefilter_cap),
    );
    let job = avx2::Job { left: &lp, right: &rp, width, p, rect };
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let stripes = stripes(rect.y0..rect.y1, threads);
    if stripes.len() == 1 {
        job.rows(stripes[0].clone(), &mut out[rect.y0 * width..rect.y1 * width]);
    } else {
        std::thread::scope(|s| {
            let mut rest = &mut out[rect.y0 * width..rect.y1 * width];
            for rows in stripes {
                let (mine, tail) = rest.split_at_mut(rows.len() * width);
                rest = tail;
                let job = &job;
                s.spawn(move || job.rows(rows, mine));
            }
        });
    }
    Ok(Some(out))
}

/// `rows` cut into `n` contiguous stripes of nearly equal height (none empty).
fn stripes(rows: Range<usize>, n: usize) -> Vec<Range<usize>> {
    let n = n.clamp(1, rows.len().max(1));
    let (start, len) = (rows.start, rows.len());
    (0..n).map(|i| start + i * len / n..start + (i + 1) * len / n).filter(|r| !r.is_empty()).collect()
}

mod avx2;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stripes_cover_the_rows_once_in_order() {
        for n in [1, 2, 3, 7, 500] {
            let s = stripes(7..473, n);
            assert_eq!(s.first().unwrap().start, 7);
            assert_eq!(s.last().unwrap().end, 473);
            assert!(s.windows(2).all(|w| w[0].end == w[1].start));
            assert_eq!(s.len(), n.min(466));
        }
    }

    #[test]
    fn the_prefilter_is_the_clamped_x_sobel_with_cap_on_the_borders() {
        // A ramp of 10 grey levels a column: each interior gradient is 20, the Sobel sum 80.
        let (w, h) = (8, 5);
        let src: Vec<u8> = (0..h).flat_map(|_| (0..w).map(|x| (x * 10) as u8)).collect();
        let f = prefilter_xsobel(&src, w, h, 31);
        for y in 0..h {
            let row = &f[y * w..(y + 1) * w];
            if y == h - 1 {
                assert!(row.iter().all(|&v| v == 31), "odd last row: {row:?}");
            } else {
                assert_eq!((row[0], row[w - 1]), (31, 31));
                assert!(row[1..w - 1].iter().all(|&v| v == 62), "clamped to 2·cap: {row:?}");
            }
        }
        let flat = prefilter_xsobel(&vec![90; w * h], w, h, 31);
        assert!(flat.iter().all(|&v| v == 31));
    }

    #[test]
    fn settings_opencv_refuses_are_refused() {
        let ok = BlockMatching {
            min_disparity: 0,
            num_disparities: 64,
            block_size: 15,
            prefilter_cap: 31,
            texture_threshold: 10,
            uniqueness_ratio: 15,
        };
        let img = vec![0u8; 64 * 48];
        let rect = MatchRect { x0: 0, x1: 0, y0: 0, y1: 0 };
        for bad in [
            BlockMatching { num_disparities: 40, ..ok },
            BlockMatching { block_size: 14, ..ok },
            BlockMatching { block_size: 49, ..ok },
            BlockMatching { prefilter_cap: 64, ..ok },
            BlockMatching { uniqueness_ratio: -1, ..ok },
        ] {
            assert!(match_pair(&img, &img, 64, 48, &bad, rect, 1).is_err(), "{bad:?}");
        }
        assert!(match_pair(&img, &img[1..], 64, 48, &ok, rect, 1).is_err());
    }
}
