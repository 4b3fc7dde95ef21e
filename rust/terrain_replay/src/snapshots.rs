//! PNG snapshots of what the graph produced, for people to look at.

use anyhow::{bail, Result};
use image::RgbImage;
use std::path::Path;
use terrain_core::atomic::save_png_atomic;
use terrain_core::raster::colormap;
use terrain_core::PinholeCamera;
use terrain_ros::msg_convert::{cloud_from_msg, labels_from_msg, LABEL_OBSTACLE};
use terrain_ros::msgs::sensor_msgs::{Image, PointCloud2};

/// An `rgb8`/`bgr8`/`mono8` image message as an RGB image.
pub fn rgb_from_msg(msg: &Image) -> Result<RgbImage> {
    let (w, h, rgb) = terrain_ros::msg_convert::rgb_from_image(msg)?;
    Ok(RgbImage::from_raw(w as u32, h as u32, rgb).expect("size checked"))
}

/// Stereo depth [m] per pixel of an organized cloud (NaN where none).
pub fn depth_image(msg: &PointCloud2) -> Result<(u32, u32, Vec<f32>)> {
    let cloud = cloud_from_msg(msg)?;
    let (Some(px), Some((w, h))) = (&cloud.pixel, cloud.organized) else { bail!("cloud is not organized") };
    let mut depth = vec![f32::NAN; (w * h) as usize];
    for (p, &(u, v)) in cloud.points.iter().zip(px) {
        depth[(v * w + u) as usize] = p.z;
    }
    Ok((w, h, depth))
}

/// Colour-mapped values in [lo, hi]; NaN shows black.
pub fn save_colormap(path: &Path, w: u32, h: u32, values: &[f32], lo: f32, hi: f32) -> Result<()> {
    let img = RgbImage::from_fn(w, h, |x, y| {
        let v = values[(y * w + x) as usize];
        image::Rgb(if v.is_finite() { colormap(v, lo, hi) } else { [0, 0, 0] })
    });
    save_png_atomic(&img, path)?;
    Ok(())
}

/// The labelled cloud's points (x y z label, as `stereo_ground` publishes) projected into a
/// `width` × `height` image through intrinsics (fx, fy, cx, cy): (pixel index, is obstacle) for
/// each point in front of the camera, within `max_range_m` of depth and inside the image.
pub fn labelled_pixels(
    labelled: &PointCloud2,
    intrinsics: (f64, f64, f64, f64),
    width: usize,
    height: usize,
    max_range_m: f64,
) -> Result<Vec<(usize, bool)>> {
    let (fx, fy, cx, cy) = intrinsics;
    let camera = PinholeCamera { width: width as u32, height: height as u32, fx, fy, cx, cy };
    // The nodes' own decoder (layout checked, either byte order), not a second reading of it.
    let (cloud, labels) = labels_from_msg(labelled)?;
    let pixels = cloud.points.iter().zip(labels).filter(|(p, _)| p.z as f64 <= max_range_m).filter_map(|(p, label)| {
        let (u, v) = camera.pixel_of(&nalgebra::Point3::new(p.x as f64, p.y as f64, p.z as f64))?;
        Some((v * width + u, label == LABEL_OBSTACLE))
    });
    Ok(pixels.collect())
}

/// The paper's stereo labelling view (its Fig. 2, left): the rectified left image tinted green
/// where stereo found traversable ground and red where it found obstacles, from a labelled
/// cloud projected through the camera's intrinsics (fx, fy, cx, cy).
pub fn label_overlay(image: &RgbImage, labelled: &PointCloud2, intrinsics: (f64, f64, f64, f64)) -> Result<RgbImage> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let mut tint = vec![None; w * h];
    for (k, obstacle) in labelled_pixels(labelled, intrinsics, w, h, f64::INFINITY)? {
        tint[k] = Some(obstacle);
    }
    let mut out = image.clone();
    for (i, px) in out.pixels_mut().enumerate() {
        if let Some(obstacle) = tint[i] {
            let c = if obstacle { [230u16, 30, 30] } else { [30, 200, 60] };
            for (channel, tint) in px.0.iter_mut().zip(c) {
                *channel = ((*channel as u16 + tint) / 2) as u8;
            }
        }
    }
    Ok(out)
}
