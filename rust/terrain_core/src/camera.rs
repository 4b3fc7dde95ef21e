//! Rectified pinhole cameras, in ROS's optical-frame convention (x right, y down, z forward).

use nalgebra::{Point3, Vector3};

/// A rectified (distortion-free) pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    /// Focal lengths [px].
    pub fx: f64,
    pub fy: f64,
    /// Principal point [px]; pixel (u, v) integer coordinates are pixel centres, as in ROS.
    pub cx: f64,
    pub cy: f64,
}

impl PinholeCamera {
    /// Direction through pixel (u, v), with z = 1 (so `depth_m * ray` is the 3D point).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
    /// Pixel coordinates of a point in the optical frame; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-9).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
    /// The pixel (column, row) whose centre is nearest to `p`'s projection, or `None` when `p` is
    /// behind the camera or projects outside the image. The project's one point → pixel rule
    /// (stereo depth images, ground votes, self-supervised labels and their evaluation).
    pub fn pixel_of(&self, p: &Point3<f64>) -> Option<(usize, usize)> {
        let (u, v) = self.project(p)?;
        let (u, v) = (u.round(), v.round());
        (u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64).then_some((u as usize, v as usize))
    }
    /// Row-major 3x3 intrinsic matrix, as `sensor_msgs/CameraInfo.K`.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }
}

/// A rectified stereo pair: the right camera sits `baseline_m` along the left camera's +x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoCamera {
    pub left: PinholeCamera,
    /// Distance between the optical centres [m].
    pub baseline_m: f64,
}

impl StereoCamera {
    /// Row-major 3x4 projection matrix of the left (`right = false`) or right camera, as
    /// `sensor_msgs/CameraInfo.P`: the right one carries `Tx = -fx * baseline`.
    pub fn projection(&self, right: bool) -> [f64; 12] {
        let c = &self.left;
        let tx = if right { -c.fx * self.baseline_m } else { 0.0 };
        [c.fx, 0.0, c.cx, tx, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    }
    /// Disparity [px] of a point at depth `depth_m`.
    pub fn disparity_px(&self, depth_m: f64) -> f64 {
        self.left.fx * self.baseline_m / depth_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_and_project_are_inverse() {
        let c = PinholeCamera { width: 640, height: 480, fx: 500.0, fy: 510.0, cx: 320.5, cy: 240.0 };
        let p = Point3::from(c.ray(100.0, 400.0) * 3.5);
        let (u, v) = c.project(&p).unwrap();
        assert!((u - 100.0).abs() < 1e-9 && (v - 400.0).abs() < 1e-9);
        assert!((p.z - 3.5).abs() < 1e-12);
        assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn right_projection_carries_baseline() {
        let c = PinholeCamera { width: 640, height: 480, fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 };
        let s = StereoCamera { left: c, baseline_m: 0.12 };
        assert_eq!(s.projection(true)[3], -60.0);
        assert_eq!(s.projection(false)[3], 0.0);
        assert!((s.disparity_px(2.0) - 30.0).abs() < 1e-12);
    }
}
