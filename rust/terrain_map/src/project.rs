//! Putting what the camera saw onto the map: stereo points (camera frame) and classifier labels
//! (pixels, projected onto the fitted ground plane through the camera model) into odom cells.

use crate::fusion::ClassifierVote;
use crate::grid::RollingGrid;
use nalgebra::{Isometry3, Point3, Vector3};
use terrain_core::PinholeCamera;

/// Adds stereo points given in the camera frame with their heights above the ground.
pub fn add_stereo_points(grid: &mut RollingGrid, odom_from_camera: &Isometry3<f64>, points: &[[f32; 3]], heights: &[f32]) {
    for (p, &h) in points.iter().zip(heights) {
        let w = odom_from_camera * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        grid.add_stereo(w.x, w.y, h);
    }
}

/// Where each pixel's vote goes: to its stereo point where stereo has a depth for it (a raised
/// surface such as tall grass then lands where it stands), else onto the fitted ground plane
/// (camera frame: n·p + d = 0, n up) through the camera model — textureless ground, and terrain
/// beyond stereo range.
pub struct Placement<'a> {
    pub camera: &'a PinholeCamera,
    pub ground_normal: Vector3<f64>,
    pub ground_d: f64,
    /// Optical-axis depth per pixel [m] (NaN where stereo has none), if any.
    pub depth_m: Option<&'a [f32]>,
}

/// Adds every `step`-th pixel's vote at the odom cell it lands in, out to `max_range_m`.
/// `vote(u, v)` gives the classifier's vote for a pixel, `None` to skip it.
pub fn add_classifier_votes(grid: &mut RollingGrid, odom_from_camera: &Isometry3<f64>, place: &Placement, step: usize, max_range_m: f64, mut vote: impl FnMut(usize, usize) -> Option<ClassifierVote>) {
    let camera = place.camera;
    for v in (0..camera.height as usize).step_by(step) {
        for u in (0..camera.width as usize).step_by(step) {
            let ray = camera.ray(u as f64, v as f64);
            let stereo = place.depth_m.map(|d| d[v * camera.width as usize + u]).filter(|z| z.is_finite() && *z > 0.0);
            let p = match stereo {
                Some(z) => ray * z as f64,
                None => {
                    let denom = place.ground_normal.dot(&ray);
                    if denom >= -1e-6 {
                        continue; // at or above the horizon
                    }
                    ray * (-place.ground_d / denom)
                }
            };
            if p.norm() > max_range_m {
                continue;
            }
            if let Some(vt) = vote(u, v) {
                let w = odom_from_camera * Point3::from(p);
                grid.add_vote(w.x, w.y, vt);
            }
        }
    }
}
