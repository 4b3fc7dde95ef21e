//! Stereo without ROS: rectified grey pairs → disparity (OpenCV BM or SGBM) → points in the left
//! camera's optical frame, so the offline tools and tests work on image pairs.

use crate::bridge::ffi;
use terrain_core::{Point3f, PointCloud, StereoCamera};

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
    /// Threads OpenCV matches on (0: every core). OpenCV's setting is process-wide, so the last
    /// call's value holds for all. One by default: on the sample pair one core takes 21–23 ms, two
    /// take 17–19 ms of wall time for 27–33 ms of CPU, which the classifier beside it needs more.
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

/// Disparity [px] per left pixel (NaN where none) of a rectified 8-bit grey pair.
pub fn disparity(left: &[u8], right: &[u8], width: u32, height: u32, p: &SgbmParams) -> Result<Vec<f32>, StereoError> {
    let fp = ffi::SgbmParams {
        min_disparity: p.min_disparity,
        num_disparities: p.num_disparities,
        block_size: p.block_size,
        uniqueness_ratio: p.uniqueness_ratio,
        speckle_window_size: p.speckle_window_size,
        speckle_range: p.speckle_range,
        block_matching: p.block_matching,
        threads: p.threads,
    };
    let mut out = vec![f32::NAN; width as usize * height as usize];
    ffi::sgbm_disparity(left, right, width, height, &fp, &mut out).map_err(|e| StereoError(e.what().to_string()))?;
    Ok(out)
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

/// Rec. 601 luma of interleaved RGB.
pub fn grey(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3).map(|p| ((p[0] as u32 * 299 + p[1] as u32 * 587 + p[2] as u32 * 114) / 1000) as u8).collect()
}
