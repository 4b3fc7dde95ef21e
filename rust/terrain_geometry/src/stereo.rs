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
    /// Match on the pair shrunk this many times (2×2 box average for 2): a quarter of the
    /// pixels and half the disparities, so semi-global matching costs what block matching does
    /// at full size, and on weak texture (asphalt, dirt) the wider effective window finds more
    /// matches. The cloud keeps the full image's layout, one point per `downscale`² block.
    pub downscale: u32,
    /// Semi-global matching's smoothness penalties per pixel of the block: P1 (a disparity
    /// change of one between neighbours) and P2 (more). OpenCV's suggestion is 8 and 32; a
    /// smaller P1 lets slanted ground (whose disparity changes every few rows) keep its slope
    /// instead of being pulled into fronto-parallel steps.
    pub p1_per_px: i32,
    pub p2_per_px: i32,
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
            downscale: 1,
            p1_per_px: 8,
            p2_per_px: 32,
        }
    }
}

impl SgbmParams {
    /// Semi-global matching on the half-size pair: what `terrain_stereo` runs by default on
    /// real cameras (docs/geometry.md has the measurements that chose it).
    pub fn semi_global_half() -> Self {
        SgbmParams {
            block_matching: false,
            block_size: 5,
            uniqueness_ratio: 5,
            downscale: 2,
            p1_per_px: 1,
            ..SgbmParams::default()
        }
    }

    /// The settings as they apply to the shrunk pair: disparities and speckle sizes in its
    /// pixels.
    fn at_scale(&self) -> SgbmParams {
        let s = self.downscale.max(1) as i32;
        if s == 1 {
            return self.clone();
        }
        let num = (self.num_disparities / s + 15) / 16 * 16;
        SgbmParams {
            min_disparity: self.min_disparity / s,
            num_disparities: num.max(16),
            speckle_window_size: self.speckle_window_size / (s * s),
            downscale: 1,
            ..self.clone()
        }
    }
}

/// A disparity image, possibly of a shrunk pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Disparity {
    /// Disparity [px of this image] per pixel, NaN where none.
    pub values: Vec<f32>,
    pub width: u32,
    pub height: u32,
    /// How many times smaller than the camera's image (1: the same size).
    pub downscale: u32,
}

/// The s×s box average of an 8-bit image (the last partial rows and columns dropped).
pub fn shrink(img: &[u8], width: u32, height: u32, s: u32) -> (Vec<u8>, u32, u32) {
    if s <= 1 {
        return (img.to_vec(), width, height);
    }
    let (w, h) = (width / s, height / s);
    let (ss, wi) = (s * s, width as usize);
    let mut out = Vec::with_capacity((w * h) as usize);
    let mut sums = vec![0u32; w as usize];
    for v in 0..h as usize {
        sums.iter_mut().for_each(|x| *x = 0);
        for dy in 0..s as usize {
            let row = &img[(v * s as usize + dy) * wi..][..wi];
            for (u, sum) in sums.iter_mut().enumerate() {
                *sum += row[u * s as usize..][..s as usize].iter().map(|&b| b as u32).sum::<u32>();
            }
        }
        out.extend(sums.iter().map(|&x| ((x + ss / 2) / ss) as u8));
    }
    (out, w, h)
}

/// Disparity of a rectified grey pair as `p` asks: on the pair itself, or on the pair shrunk
/// `p.downscale` times.
pub fn match_pair(
    left: &[u8],
    right: &[u8],
    width: u32,
    height: u32,
    p: &SgbmParams,
) -> Result<Disparity, StereoError> {
    let s = p.downscale.max(1);
    if s == 1 {
        return Ok(Disparity { values: disparity(left, right, width, height, p)?, width, height, downscale: 1 });
    }
    let (l, w, h) = shrink(left, width, height, s);
    let (r, _, _) = shrink(right, width, height, s);
    Ok(Disparity { values: disparity(&l, &r, w, h, &p.at_scale())?, width: w, height: h, downscale: s })
}

impl Disparity {
    /// The camera of the image matched: `camera` itself, or shrunk (pixel centres
    /// (u + ½)·s − ½ of the full image, focal lengths / s; the baseline unchanged).
    pub fn camera(&self, camera: &StereoCamera) -> StereoCamera {
        let s = self.downscale.max(1) as f64;
        let c = &camera.left;
        let left = terrain_core::PinholeCamera {
            width: self.width,
            height: self.height,
            fx: c.fx / s,
            fy: c.fy / s,
            cx: (c.cx + 0.5) / s - 0.5,
            cy: (c.cy + 0.5) / s - 0.5,
        };
        StereoCamera { left, baseline_m: camera.baseline_m }
    }
}

/// Points from a (possibly shrunk) disparity image, organized in the matched image's own layout
/// (what `terrain_stereo` publishes: a shrunk pair gives a cloud of the shrunk size).
pub fn cloud_of(d: &Disparity, camera: &StereoCamera, max_depth_m: f32) -> PointCloud {
    cloud_from_disparity(&d.values, &d.camera(camera), max_depth_m)
}

/// As [`cloud_of`], in the camera's full-size layout: a shrunk pixel (u, v) is the point of
/// full-size pixel (s·u, s·v), so pixels index the full image (its truth masks, say).
pub fn cloud_from_matched(d: &Disparity, camera: &StereoCamera, max_depth_m: f32) -> PointCloud {
    let s = d.downscale.max(1);
    let mut cloud = cloud_of(d, camera, max_depth_m);
    if s > 1 {
        cloud.organized = Some((camera.left.width, camera.left.height));
        if let Some(px) = cloud.pixel.as_mut() {
            px.iter_mut().for_each(|(u, v)| (*u, *v) = (*u * s, *v * s));
        }
    }
    cloud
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
            p1_per_px: self.p1_per_px,
            p2_per_px: self.p2_per_px,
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
    fn a_shrunk_pair_keeps_the_camera_geometry() {
        // 2×2 box averages, rounded, partial rows and columns dropped.
        let img: Vec<u8> = (0..5 * 3).map(|i| (i * 10) as u8).collect();
        let (s, w, h) = shrink(&img, 5, 3, 2);
        assert_eq!((w, h), (2, 1));
        // Pixel values are 10 × their index: blocks (0, 1, 5, 6) and (2, 3, 7, 8).
        assert_eq!(s, vec![(120 + 2) / 4, (200 + 2) / 4]);
        // A shrunk pixel's point lies on the ray of the full image through the block's centre
        // and lands in the block's even pixel; depth is f·B / d with the full image's f·B.
        let camera = StereoCamera {
            left: terrain_core::PinholeCamera { width: 8, height: 6, fx: 100.0, fy: 100.0, cx: 3.5, cy: 2.5 },
            baseline_m: 0.1,
        };
        let mut values = vec![f32::NAN; 4 * 3];
        values[4 + 1] = 2.5; // shrunk pixel (1, 1): disparity 2.5 there is 5 at full size
        let cloud = cloud_from_matched(&Disparity { values, width: 4, height: 3, downscale: 2 }, &camera, 100.0);
        assert_eq!((cloud.len(), cloud.organized, cloud.pixel.as_ref().unwrap()[0]), (1, Some((8, 6)), (2, 2)));
        let p = cloud.points[0];
        assert!((p.z - 2.0).abs() < 1e-6, "z = f·B / d = 100·0.1/5: {p:?}");
        // The block's centre is full-size pixel (2.5, 2.5).
        let ray = camera.left.ray(2.5, 2.5);
        assert!((p.x as f64 - ray.x * 2.0).abs() < 1e-6 && (p.y as f64 - ray.y * 2.0).abs() < 1e-6, "{p:?}");
    }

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
