//! Stereo without ROS: rectified grey pairs → disparity (block matching as OpenCV's StereoBM, or
//! OpenCV's SGBM) → points in the left camera's optical frame, so the offline tools and tests
//! work on image pairs.

use crate::block_match::{self, BlockMatching, MatchRect, DISPARITY_SCALE};
use crate::bridge::ffi;
use terrain_core::{Point3f, PointCloud, StereoCamera};

/// Block matching's prefilter clamp: OpenCV's default, which stereo_image_proc keeps.
pub const PREFILTER_CAP: i32 = 31;
/// Block matching's least window texture, stereo_image_proc's default.
pub const TEXTURE_THRESHOLD: i32 = 10;

/// Stereo matching settings. The default is plain block matching with a 15 px window — what
/// `stereo_image_proc` runs on the robot, so offline and online clouds agree. Semi-global
/// matching (`block_matching: false`) fills more of textureless regions but its smoothness term
/// pulls slanted ground towards fronto-parallel steps: on the simulator's ground it biases depth
/// by ~1 % and tilts the fitted plane by ~0.5°, against 0.04° for block matching.
#[derive(Debug, Clone, PartialEq)]
pub struct SgbmParams {
    pub min_disparity: i32,
    /// Search range [px], a multiple of 16.
    pub num_disparities: i32,
    /// Odd block size [px].
    pub block_size: i32,
    pub uniqueness_ratio: i32,
    pub speckle_window_size: i32,
    pub speckle_range: i32,
    /// Plain block matching (OpenCV StereoBM, as stereo_image_proc) instead of semi-global.
    pub block_matching: bool,
    /// Threads matching runs on (0: every core). For OpenCV's SGBM the setting is process-wide,
    /// so the last call's value holds for all. One by default: a second costs more CPU than the
    /// time it saves, and the classifier beside it needs the core more.
    pub threads: i32,
}

impl Default for SgbmParams {
    fn default() -> Self {
        SgbmParams {
            min_disparity: 0,
            num_disparities: 96,
            block_size: 15,
            uniqueness_ratio: 10,
            speckle_window_size: 100,
            speckle_range: 2,
            block_matching: true,
            threads: 1,
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("stereo: {0}")]
pub struct StereoError(String);

impl SgbmParams {
    fn ffi(&self) -> ffi::SgbmParams {
        ffi::SgbmParams {
            min_disparity: self.min_disparity,
            num_disparities: self.num_disparities,
            block_size: self.block_size,
            uniqueness_ratio: self.uniqueness_ratio,
            speckle_window_size: self.speckle_window_size,
            speckle_range: self.speckle_range,
            block_matching: self.block_matching,
            threads: self.threads,
            prefilter_cap: PREFILTER_CAP,
            texture_threshold: TEXTURE_THRESHOLD,
        }
    }

    fn block_matching(&self) -> BlockMatching {
        BlockMatching {
            min_disparity: self.min_disparity,
            num_disparities: self.num_disparities,
            block_size: self.block_size,
            prefilter_cap: PREFILTER_CAP,
            texture_threshold: TEXTURE_THRESHOLD,
            uniqueness_ratio: self.uniqueness_ratio,
        }
    }
}

/// Disparity [px] per left pixel (NaN where none) of a rectified 8-bit grey pair.
pub fn disparity(left: &[u8], right: &[u8], width: u32, height: u32, p: &SgbmParams) -> Result<Vec<f32>, StereoError> {
    let fixed = disparity_fixed_point(left, right, width, height, p)?;
    // Unmatched pixels are (min_disparity − 1)·16; zero disparity is at infinity.
    let unmatched = p.min_disparity * DISPARITY_SCALE - 1;
    let scale = 1.0 / DISPARITY_SCALE as f32;
    Ok(fixed.iter().map(|&d| if d as i32 <= unmatched || d <= 0 { f32::NAN } else { d as f32 * scale }).collect())
}

/// The fixed-point disparity (1/16 px, `(min_disparity − 1)·16` where none). Block matching runs
/// on this crate's AVX2 matcher where it can ([`crate::block_match`]: OpenCV's StereoBM answer
/// to the bit, in a little over half its time), else on OpenCV's, as does SGBM.
pub fn disparity_fixed_point(
    left: &[u8],
    right: &[u8],
    width: u32,
    height: u32,
    p: &SgbmParams,
) -> Result<Vec<i16>, StereoError> {
    if p.block_matching {
        if let Some(d) = own_block_matching(left, right, width, height, p)? {
            return Ok(d);
        }
    }
    opencv_disparity_fixed_point(left, right, width, height, p)
}

/// [`disparity_fixed_point`] by OpenCV's own matchers: the peer the benchmark and the tests hold
/// this crate's block matcher to.
pub fn opencv_disparity_fixed_point(
    left: &[u8],
    right: &[u8],
    width: u32,
    height: u32,
    p: &SgbmParams,
) -> Result<Vec<i16>, StereoError> {
    let mut out = vec![0i16; width as usize * height as usize];
    ffi::opencv_disparity(left, right, width, height, &p.ffi(), &mut out)
        .map_err(|e| StereoError(e.what().to_string()))?;
    Ok(out)
}

/// Block matching on this crate's matcher and OpenCV's speckle filter, or `None` where this CPU
/// or these settings leave it to OpenCV (see [`block_match::match_pair`]).
pub fn own_block_matching(
    left: &[u8],
    right: &[u8],
    width: u32,
    height: u32,
    p: &SgbmParams,
) -> Result<Option<Vec<i16>>, StereoError> {
    let bm = p.block_matching();
    let (w, h) = (width as usize, height as usize);
    // OpenCV matches inside its valid-disparity rectangle, and only where the right window can
    // lie in the image: left columns [max(0, max_d), width + min_disparity).
    let r = ffi::valid_disparity_rect(width, height, p.min_disparity, p.num_disparities, p.block_size);
    let max_d = p.min_disparity + p.num_disparities - 1;
    let (lo, hi) = (max_d.max(0), width as i32 + p.min_disparity);
    // An empty rectangle is OpenCV's (0, 0, 0, 0), so x0 ≥ x1 then too (as when the right
    // window lies wholly outside: hi ≤ 0).
    let (x0, x1) = (r.x.max(lo), (r.x + r.width).min(hi));
    let rect = if x0 >= x1 || r.height <= 0 {
        MatchRect { x0: 0, x1: 0, y0: 0, y1: 0 }
    } else {
        MatchRect { x0: x0 as usize, x1: x1 as usize, y0: r.y as usize, y1: (r.y + r.height) as usize }
    };
    let Some(mut d) =
        block_match::match_pair(left, right, w, h, &bm, rect, p.threads.max(0) as usize).map_err(StereoError)?
    else {
        return Ok(None);
    };
    if p.speckle_range >= 0 && p.speckle_window_size > 0 {
        // In 1/16 px, as StereoBM::compute passes it: OpenCV's quirk, kept for the same answer.
        ffi::filter_speckles(&mut d, width, height, bm.unmatched(), p.speckle_window_size, p.speckle_range)
            .map_err(|e| StereoError(e.what().to_string()))?;
    }
    Ok(Some(d))
}

/// Points from a disparity image: z = fx·b / d, organized (each point keeps its pixel).
pub fn cloud_from_disparity(disparity: &[f32], camera: &StereoCamera, max_depth_m: f32) -> PointCloud {
    let c = &camera.left;
    let (w, h) = (c.width, c.height);
    let fb = (c.fx * camera.baseline_m) as f32;
    // The ray's x depends on the column alone and its y on the row alone: each is worked out
    // once (the same division `PinholeCamera::ray` makes), not once per pixel.
    let ray_x: Vec<f32> = (0..w).map(|u| c.ray(u as f64, 0.0).x as f32).collect();
    let valid = disparity.iter().filter(|d| **d > 0.0).count();
    let (mut points, mut pixel) = (Vec::with_capacity(valid), Vec::with_capacity(valid));
    for v in 0..h {
        let ray_y = c.ray(0.0, v as f64).y as f32;
        let row = &disparity[(v * w) as usize..((v + 1) * w) as usize];
        for (u, (&d, &rx)) in (0..w).zip(row.iter().zip(&ray_x)) {
            if d.is_nan() || d <= 0.0 {
                continue;
            }
            let z = fb / d;
            if z > max_depth_m {
                continue;
            }
            points.push(Point3f::new(rx * z, ray_y * z, z));
            pixel.push((u, v));
        }
    }
    PointCloud { organized: Some((w, h)), pixel: Some(pixel), points, ..Default::default() }
}

/// Rec. 601 luma of interleaved RGB: (299 R + 587 G + 114 B) / 1000, rounded down.
pub fn grey(rgb: &[u8]) -> Vec<u8> {
    let n = rgb.len() / 3;
    let mut out = vec![0u8; n];
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("sse4.1") && std::is_x86_feature_detected!("ssse3") {
        done = n / 16 * 16;
        // SAFETY: the CPU has SSE4.1 and SSSE3, checked just above.
        unsafe { grey_sse41(&rgb[..3 * done], &mut out[..done]) };
    }
    for (o, p) in out[done..].iter_mut().zip(rgb[3 * done..].chunks_exact(3)) {
        *o = ((p[0] as u32 * 299 + p[1] as u32 * 587 + p[2] as u32 * 114) / 1000) as u8;
    }
    out
}

/// [`grey`] of 16 pixels at a time: the channels picked out of the 48 bytes by shuffles, the
/// weighted sum by pairs (multiply-add of 16-bit lanes), and the division by 1000 exact in
/// 32-bit lanes as ⌊⌊v / 8⌋ · 33555 / 2²²⌋ (exact for v / 8 < 59074, and v ≤ 255000; the
/// unit test checks every colour).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn grey_sse41(rgb: &[u8], out: &mut [u8]) {
    use std::arch::x86_64::*;
    // Byte k of 48 interleaved bytes holds channel k % 3 of pixel k / 3: per channel and
    // 16-byte part, which of the part's bytes go to which pixel (-128: none).
    let select = |ch: usize, part: usize| -> __m128i {
        let m: [i8; 16] = std::array::from_fn(|px| {
            let k = 3 * px + ch;
            if k / 16 == part {
                (k % 16) as i8
            } else {
                -128
            }
        });
        // SAFETY: 16 bytes read from a 16-byte array.
        unsafe { _mm_loadu_si128(m.as_ptr().cast()) }
    };
    let masks: [[__m128i; 3]; 3] = std::array::from_fn(|ch| std::array::from_fn(|part| select(ch, part)));
    let rg = _mm_setr_epi16(299, 587, 299, 587, 299, 587, 299, 587);
    let b0 = _mm_setr_epi16(114, 0, 114, 0, 114, 0, 114, 0);
    let (zero, magic) = (_mm_setzero_si128(), _mm_set1_epi32(33555));
    // Four pixels' luma from their channels (16-bit lanes, the half `hi` of eight).
    let four = |r: __m128i, g: __m128i, b: __m128i, hi: bool| {
        let (pairs, blue) = if hi {
            (_mm_unpackhi_epi16(r, g), _mm_unpackhi_epi16(b, zero))
        } else {
            (_mm_unpacklo_epi16(r, g), _mm_unpacklo_epi16(b, zero))
        };
        let v = _mm_add_epi32(_mm_madd_epi16(pairs, rg), _mm_madd_epi16(blue, b0));
        _mm_srli_epi32::<22>(_mm_mullo_epi32(_mm_srli_epi32::<3>(v), magic))
    };
    for (src, dst) in rgb.chunks_exact(48).zip(out.chunks_exact_mut(16)) {
        // SAFETY: `src` holds 48 bytes, `dst` 16.
        let parts: [__m128i; 3] = std::array::from_fn(|k| unsafe { _mm_loadu_si128(src.as_ptr().add(16 * k).cast()) });
        let [r, g, b]: [__m128i; 3] = std::array::from_fn(|ch| {
            let pick = |k: usize| _mm_shuffle_epi8(parts[k], masks[ch][k]);
            _mm_or_si128(_mm_or_si128(pick(0), pick(1)), pick(2))
        });
        let (rl, gl, bl) = (_mm_unpacklo_epi8(r, zero), _mm_unpacklo_epi8(g, zero), _mm_unpacklo_epi8(b, zero));
        let (rh, gh, bh) = (_mm_unpackhi_epi8(r, zero), _mm_unpackhi_epi8(g, zero), _mm_unpackhi_epi8(b, zero));
        let lo = _mm_packs_epi32(four(rl, gl, bl, false), four(rl, gl, bl, true));
        let hi = _mm_packs_epi32(four(rh, gh, bh, false), four(rh, gh, bh, true));
        // SAFETY: `dst` holds 16 bytes.
        unsafe { _mm_storeu_si128(dst.as_mut_ptr().cast(), _mm_packus_epi16(lo, hi)) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_is_the_rec601_formula_for_every_colour() {
        // Every 24-bit colour once, then a few pixels more than a whole number of vectors.
        let mut rgb: Vec<u8> = (0..1u32 << 24).flat_map(|v| [(v >> 16) as u8, (v >> 8) as u8, v as u8]).collect();
        rgb.extend_from_slice(&[255, 254, 253, 1, 2, 3, 200, 100, 50]);
        let want: Vec<u8> = rgb
            .chunks_exact(3)
            .map(|p| ((p[0] as u32 * 299 + p[1] as u32 * 587 + p[2] as u32 * 114) / 1000) as u8)
            .collect();
        assert!(grey(&rgb) == want, "some colour's luma differs");
        assert!(grey(&[]).is_empty());
    }
}
