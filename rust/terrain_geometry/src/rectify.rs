//! Rectification of a raw camera image through its calibration (`sensor_msgs/CameraInfo`'s K,
//! D, R, P; OpenCV's `initUndistortRectifyMap` with the plumb_bob model), as `image_proc` does
//! before `stereo_image_proc` matches: for each rectified pixel, the raw pixel it sees, computed
//! once per calibration; each frame is then a bilinear lookup.

/// A camera's calibration as `CameraInfo` holds it (row-major matrices).
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub width: u32,
    pub height: u32,
    /// Raw intrinsics.
    pub k: [f64; 9],
    /// plumb_bob distortion k1, k2, p1, p2, k3 (fewer: the rest are 0; none: no distortion).
    pub d: Vec<f64>,
    /// Rectifying rotation (raw camera → rectified camera).
    pub r: [f64; 9],
    /// Rectified projection (its left 3×3 is the rectified intrinsics).
    pub p: [f64; 12],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RectifyError {
    #[error("distortion model {0:?} is not supported (plumb_bob, rational_polynomial's first five terms, or none)")]
    Model(String),
    #[error("calibration has a singular projection or rotation")]
    Singular,
}

/// Where each rectified pixel samples the raw image; `None` when raw and rectified are the same
/// pixels (no distortion, identity rotation, K equal to P's intrinsics), as in the simulator.
#[derive(Debug, Clone)]
pub struct RectifyMap {
    width: usize,
    height: usize,
    /// Raw (x, y) per rectified pixel, row-major.
    map: Option<Vec<(f32, f32)>>,
}

/// Plumb-bob distortion of normalised coordinates (x, y).
fn distort(d: &[f64; 5], x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = *d;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
}

impl RectifyMap {
    pub fn new(c: &Calibration, model: &str) -> Result<RectifyMap, RectifyError> {
        if !matches!(model, "plumb_bob" | "rational_polynomial" | "") {
            return Err(RectifyError::Model(model.into()));
        }
        let mut d = [0.0; 5];
        d.iter_mut().zip(&c.d).for_each(|(o, v)| *o = *v);
        let (width, height) = (c.width as usize, c.height as usize);
        let identity_r = c.r == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let same_k = [0, 1, 2, 4, 5].iter().all(|&i| c.k[i] == c.p[i + i / 4]);
        if d.iter().all(|&v| v == 0.0) && identity_r && same_k {
            return Ok(RectifyMap { width, height, map: None });
        }
        let pk = nalgebra::Matrix3::new(c.p[0], c.p[1], c.p[2], c.p[4], c.p[5], c.p[6], c.p[8], c.p[9], c.p[10]);
        let r = nalgebra::Matrix3::from_row_slice(&c.r);
        // Rectified pixel → ray in the rectified camera → raw camera (Rᵀ) → distorted → raw pixel.
        let back = (pk * r).try_inverse().ok_or(RectifyError::Singular)?;
        let mut map = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let ray = back * nalgebra::Vector3::new(u as f64, v as f64, 1.0);
                let (x, y) = distort(&d, ray.x / ray.z, ray.y / ray.z);
                map.push(((c.k[0] * x + c.k[1] * y + c.k[2]) as f32, (c.k[4] * y + c.k[5]) as f32));
            }
        }
        Ok(RectifyMap { width, height, map: Some(map) })
    }

    /// Whether rectifying changes nothing.
    pub fn is_identity(&self) -> bool {
        self.map.is_none()
    }

    /// The rectified image of a raw one (`width` × `height` pixels of `channels` interleaved
    /// bytes, no padding), each channel sampled bilinearly at the same raw point; pixels that
    /// see outside the raw image are 0, as OpenCV's constant border.
    pub fn apply(&self, raw: &[u8], channels: usize) -> Vec<u8> {
        let Some(map) = &self.map else { return raw.to_vec() };
        let (w, h, n) = (self.width, self.height, channels);
        let at = |x: usize, y: usize, c: usize| raw[(y * w + x) * n + c] as f32;
        let mut out = vec![0u8; map.len() * n];
        for (px, &(x, y)) in out.chunks_exact_mut(n).zip(map) {
            if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f32 && y <= (h - 1) as f32) {
                continue;
            }
            let (x0, y0) = (x as usize, y as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            for (c, o) in px.iter_mut().enumerate() {
                let top = at(x0, y0, c) * (1.0 - fx) + at(x1, y0, c) * fx;
                let bottom = at(x0, y1, c) * (1.0 - fx) + at(x1, y1, c) * fx;
                *o = terrain_core::round::round_i64((top * (1.0 - fy) + bottom * fy) as f64) as u8;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calibration(d: Vec<f64>) -> Calibration {
        let k = [400.0, 0.0, 160.0, 0.0, 400.0, 120.0, 0.0, 0.0, 1.0];
        Calibration {
            width: 320,
            height: 240,
            k,
            d,
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [400.0, 0.0, 160.0, 0.0, 0.0, 400.0, 120.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }

    #[test]
    fn an_ideal_camera_is_left_as_it_is() {
        let m = RectifyMap::new(&calibration(vec![0.0; 5]), "plumb_bob").unwrap();
        assert!(m.is_identity());
        let raw: Vec<u8> = (0..320 * 240).map(|i| (i % 251) as u8).collect();
        assert_eq!(m.apply(&raw, 1), raw);
        assert!(RectifyMap::new(&calibration(vec![]), "equidistant").is_err());
    }

    #[test]
    fn barrel_distortion_is_undone() {
        // A raw image of a vertical edge that the lens bends: raw column of the edge at row v is
        // where the straight rectified column 300 lands after distortion.
        let c = calibration(vec![-0.3, 0.05, 0.0, 0.0, 0.0]);
        let m = RectifyMap::new(&c, "plumb_bob").unwrap();
        assert!(!m.is_identity());
        let d = [-0.3, 0.05, 0.0, 0.0, 0.0];
        let edge_at = |v: usize| {
            let (x, y) = ((300.0 - 160.0) / 400.0, (v as f64 - 120.0) / 400.0);
            400.0 * distort(&d, x, y).0 + 160.0
        };
        assert!(edge_at(0) < edge_at(120) - 3.0, "the edge is bent in the raw image");
        let raw: Vec<u8> =
            (0..320 * 240).map(|i| if (i % 320) as f64 >= edge_at(i / 320) { 200 } else { 20 }).collect();
        let rect = m.apply(&raw, 1);
        // Interleaved channels go through the same map, each as if it were alone.
        let planes: [Vec<u8>; 3] =
            [raw.clone(), raw.iter().map(|v| 255 - v).collect(), raw.iter().map(|v| v / 2).collect()];
        let rgb: Vec<u8> = (0..raw.len()).flat_map(|i| planes.iter().map(move |p| p[i])).collect();
        let rect_rgb = m.apply(&rgb, 3);
        for (c, plane) in planes.iter().enumerate() {
            assert!(rect_rgb.iter().skip(c).step_by(3).eq(m.apply(plane, 1).iter()), "channel {c}");
        }
        // In the rectified image the edge is straight: at column 300 on every row.
        for v in [5, 60, 120, 180, 235] {
            let row = &rect[v * 320..(v + 1) * 320];
            assert!(row[298] < 60 && row[302] > 160, "row {v}: {:?}", &row[295..306]);
        }
    }
}
