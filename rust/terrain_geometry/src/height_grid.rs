//! Top-down grid of what stereo saw, per cell: max height above the ground, point count, label.
//! Laid out in the ground frame under the camera: x forward (the optical axis projected onto
//! the ground), y left, z up along the plane's normal; origin at the camera's foot point. That
//! is the robot's frame up to the fixed camera mounting, so the cost map can place it with tf.

use crate::ground::{label, GroundPlane, HeightLabel};
use nalgebra::Vector3;
use terrain_core::PointCloud;

#[derive(Debug, Clone, PartialEq)]
pub struct HeightGrid {
    /// Cell size [m/cell].
    pub resolution_m: f64,
    /// Cells along x (forward, from the foot point) and y (left, centred).
    pub length: usize,
    pub width: usize,
    /// Row-major by x then y: `cells[ix * width + iy]`.
    pub max_height_m: Vec<f32>,
    pub count: Vec<u32>,
    pub label: Vec<Option<HeightLabel>>,
}

/// Axes of the ground frame, expressed in the cloud's (optical) frame.
pub struct GroundFrame {
    pub origin: Vector3<f64>,
    pub forward: Vector3<f64>,
    pub left: Vector3<f64>,
    pub up: Vector3<f64>,
}

impl GroundFrame {
    pub fn under_camera(ground: &GroundPlane) -> GroundFrame {
        let up = ground.normal;
        let optical_axis = Vector3::z();
        let forward = (optical_axis - up * up.dot(&optical_axis)).normalize();
        GroundFrame { origin: -up * ground.height_m, forward, left: up.cross(&forward), up }
    }
}

impl HeightGrid {
    /// Bins `cloud` (with its `heights` above `ground`) into a `length_m` × `width_m` grid ahead
    /// of the camera; a cell is an obstacle when its highest point exceeds `threshold_m`.
    pub fn build(
        cloud: &PointCloud,
        heights: &[f32],
        ground: &GroundPlane,
        resolution_m: f64,
        length_m: f64,
        width_m: f64,
        threshold_m: f32,
    ) -> HeightGrid {
        let (length, width) = ((length_m / resolution_m).ceil() as usize, (width_m / resolution_m).ceil() as usize);
        let mut g = HeightGrid {
            resolution_m,
            length,
            width,
            max_height_m: vec![f32::NEG_INFINITY; length * width],
            count: vec![0; length * width],
            label: vec![None; length * width],
        };
        let f = GroundFrame::under_camera(ground);
        for (p, &h) in cloud.points.iter().zip(heights) {
            let q = p.cast::<f64>().coords - f.origin;
            let (x, y) = (q.dot(&f.forward), q.dot(&f.left) + width_m / 2.0);
            if x < 0.0 || y < 0.0 {
                continue;
            }
            let (ix, iy) = ((x / resolution_m) as usize, (y / resolution_m) as usize);
            if ix >= length || iy >= width {
                continue;
            }
            let k = ix * width + iy;
            g.count[k] += 1;
            g.max_height_m[k] = g.max_height_m[k].max(h);
        }
        for k in 0..g.count.len() {
            if g.count[k] > 0 {
                g.label[k] = Some(label(g.max_height_m[k], threshold_m));
            }
        }
        g
    }

    /// The cell containing ground-frame point (x forward, y left) [m], if inside.
    pub fn cell(&self, x_m: f64, y_m: f64) -> Option<usize> {
        let y = y_m + self.width as f64 * self.resolution_m / 2.0;
        if x_m < 0.0 || y < 0.0 {
            return None;
        }
        let (ix, iy) = ((x_m / self.resolution_m) as usize, (y / self.resolution_m) as usize);
        (ix < self.length && iy < self.width).then_some(ix * self.width + iy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ground::heights;
    use terrain_core::Point3f;

    #[test]
    fn bins_a_box_ahead_of_a_level_camera() {
        // Optical frame, camera 1 m above level ground (normal = -y), looking straight ahead.
        let ground = GroundPlane {
            normal: Vector3::new(0.0, -1.0, 0.0),
            height_m: 1.0,
            inliers: 0,
            points: 0,
            used_prior: false,
        };
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push(Point3f::new(-1.0 + i as f32 * 0.1, 1.0, 1.0 + j as f32 * 0.25));
                // ground, 1-6 m ahead
            }
        }
        pts.push(Point3f::new(0.5, 0.7, 3.0)); // 30 cm high, 3 m ahead, 0.5 m to the right
        let cloud = PointCloud { points: pts, ..Default::default() };
        let h = heights(&cloud, &ground);
        let g = HeightGrid::build(&cloud, &h, &ground, 0.2, 10.0, 6.0, 0.15);
        let k = g.cell(3.0, -0.5).unwrap();
        assert_eq!(g.label[k], Some(HeightLabel::Obstacle));
        assert!((g.max_height_m[k] - 0.3).abs() < 1e-5);
        let free = g.cell(2.0, 0.0).unwrap();
        assert_eq!(g.label[free], Some(HeightLabel::Traversable));
        assert_eq!(g.label[g.cell(9.0, 0.0).unwrap()], None, "nothing seen there");
        assert_eq!(g.count.iter().sum::<u32>(), 401);
    }
}
