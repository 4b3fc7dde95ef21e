//! Pixels people look at: colour maps for depth and camera pixels in ROS's encodings as
//! interleaved RGB. (Saving them: `crate::atomic`.)

/// Maps `value` in [lo, hi] to a perceptual-ish blue→green→yellow→red colour (for depth maps).
pub fn colormap(value: f32, lo: f32, hi: f32) -> [u8; 3] {
    let t = ((value - lo) / (hi - lo)).clamp(0.0, 1.0);
    let stops: [[f32; 3]; 5] =
        [[48.0, 18.0, 59.0], [40.0, 130.0, 230.0], [40.0, 200.0, 120.0], [240.0, 210.0, 40.0], [200.0, 30.0, 20.0]];
    let x = t * (stops.len() - 1) as f32;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f32;
    let mut out = [0u8; 3];
    for c in 0..3 {
        out[c] = (stops[i][c] * (1.0 - f) + stops[i + 1][c] * f).round() as u8;
    }
    out
}

/// The colour of a cost (costmap_2d scale) in cost-map PNGs: free light grey, graded costs
/// yellow to orange, inscribed dark orange, lethal red, unknown near-black.
pub fn cost_colour(cost: i8) -> [u8; 3] {
    use crate::cost::{FREE, INSCRIBED, LETHAL, UNKNOWN};
    match cost {
        UNKNOWN => [30, 30, 30],
        FREE => [205, 215, 205],
        LETHAL => [220, 20, 20],
        INSCRIBED => [235, 110, 20],
        c if c > FREE && c < INSCRIBED => {
            let t = c as f32 / INSCRIBED as f32;
            [240, (230.0 - 110.0 * t) as u8, (120.0 - 100.0 * t) as u8]
        }
        _ => [255, 0, 255], // not on the scale: shows as magenta
    }
}

/// Why camera pixels could not be read as RGB.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PixelsError {
    #[error("image encoding {0:?} is not supported here (expected rgb8, bgr8 or mono8)")]
    Encoding(String),
    #[error("image {width}x{height} with step {step} does not fit its {len} bytes")]
    Size { width: usize, height: usize, step: usize, len: usize },
    #[error("image {width}x{height} has no pixels")]
    Empty { width: usize, height: usize },
}

/// Interleaved RGB from an image's pixel bytes in a ROS encoding (`rgb8`, `bgr8`, `mono8`; rows
/// `step` bytes apart, as `sensor_msgs/Image` has them).
pub fn rgb_from_pixels(
    encoding: &str,
    width: usize,
    height: usize,
    step: usize,
    data: &[u8],
) -> Result<Vec<u8>, PixelsError> {
    let channels = match encoding {
        "rgb8" | "bgr8" => 3,
        "mono8" => 1,
        e => return Err(PixelsError::Encoding(e.into())),
    };
    if width == 0 || height == 0 {
        return Err(PixelsError::Empty { width, height });
    }
    if width.checked_mul(channels).is_none_or(|row| step < row)
        || step.checked_mul(height).is_none_or(|n| n > data.len())
    {
        return Err(PixelsError::Size { width, height, step, len: data.len() });
    }
    let mut out = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        let row = &data[y * step..y * step + width * channels];
        match encoding {
            "rgb8" => out.extend_from_slice(row),
            "bgr8" => row.chunks_exact(3).for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]])),
            _ => row.iter().for_each(|&g| out.extend_from_slice(&[g, g, g])),
        }
    }
    Ok(out)
}

/// A cost map as people look at it from above (x right, y up; colours from
/// [`cost_colour`]), `scale` pixels per cell, with a path in blue and the
/// goal, where it falls inside the map, as a magenta dot.
pub fn costmap_image(
    map: &crate::cost_grid::CostGrid,
    path: &[(f64, f64)],
    goal: Option<(f64, f64)>,
    scale: u32,
) -> image::RgbImage {
    let g = &map.geometry;
    let (w, h) = (g.width as u32, g.height as u32);
    let mut img = image::RgbImage::from_fn(w * scale, h * scale, |px, py| {
        let (col, row) = ((px / scale) as usize, (h - 1 - py / scale) as usize);
        image::Rgb(cost_colour(map.costs[row * g.width + col]))
    });
    let mut dot = |x: f64, y: f64, r: i64, c: [u8; 3]| {
        let (u, v) = (
            ((x - g.origin_x_m) / g.resolution_m * scale as f64) as i64,
            ((h as f64) * scale as f64 - (y - g.origin_y_m) / g.resolution_m * scale as f64) as i64,
        );
        for dv in -r..=r {
            for du in -r..=r {
                let (a, b) = (u + du, v + dv);
                if du * du + dv * dv <= r * r && a >= 0 && b >= 0 && a < (w * scale) as i64 && b < (h * scale) as i64 {
                    img.put_pixel(a as u32, b as u32, image::Rgb(c));
                }
            }
        }
    };
    for &(x, y) in path {
        dot(x, y, scale as i64 / 2, [30, 90, 255]);
    }
    if let Some((x, y)) = goal {
        dot(x, y, 3 * scale as i64, [230, 0, 230]);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_that_do_not_fit_or_do_not_exist_are_refused() {
        assert_eq!(rgb_from_pixels("bgr8", 2, 1, 6, &[1, 2, 3, 4, 5, 6]).unwrap(), vec![3, 2, 1, 6, 5, 4]);
        assert_eq!(rgb_from_pixels("mono8", 0, 480, 0, &[]), Err(PixelsError::Empty { width: 0, height: 480 }));
        assert_eq!(rgb_from_pixels("rgb8", 640, 0, 1920, &[]).unwrap_err().to_string(), "image 640x0 has no pixels");
        assert!(
            matches!(rgb_from_pixels("rgb8", usize::MAX / 2, 1, 3, &[0; 3]), Err(PixelsError::Size { .. })),
            "a width whose row overflows"
        );
        assert!(matches!(rgb_from_pixels("rgb8", 2, 2, 6, &[0; 11]), Err(PixelsError::Size { .. })), "one byte short");
    }
}
