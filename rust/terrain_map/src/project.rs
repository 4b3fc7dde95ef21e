//! Putting what the camera saw onto the map: stereo points (camera frame) and classifier labels
//! (pixels, projected onto the fitted ground plane through the camera model) into odom cells.

use crate::fusion::ClassifierVote;
use crate::grid::RollingGrid;
use nalgebra::{Isometry3, Point3, Vector3};
use terrain_core::PinholeCamera;

/// Adds the stereo points (camera frame) within `max_range_m` of the camera, with their
/// heights above the ground; gives how many that was.
pub fn add_stereo_points(
    grid: &mut RollingGrid,
    odom_from_camera: &Isometry3<f64>,
    points: &[Point3<f32>],
    heights: &[f32],
    max_range_m: f64,
) -> usize {
    // The rotation as a matrix once: a matrix-vector product per point instead of a
    // quaternion rotation.
    let (r, t) = (odom_from_camera.rotation.to_rotation_matrix(), odom_from_camera.translation.vector);
    let range2 = (max_range_m * max_range_m) as f32;
    let mut mapped = 0;
    for (p, &h) in points.iter().zip(heights).filter(|(p, _)| p.coords.norm_squared() <= range2) {
        let c = p.coords.cast::<f64>();
        let w = r * c + t;
        grid.add_stereo(w.x, w.y, h, c.norm());
        mapped += 1;
    }
    mapped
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

/// Adds the classifier's votes, `vote(u, v)` giving a pixel's (`None` to skip it), out to
/// `max_range_m` from the camera, in two passes:
/// 1. every `step`-th pixel that stereo has a depth for, at its stereo point;
/// 2. every map cell whose ground-plane point the camera sees, through the pixel it projects
///    to — unless stereo saw something nearer along that pixel (a raised surface, placed by
///    pass 1). Going from cells to pixels leaves no gaps far away, where one pixel row covers
///    many cells of ground.
pub fn add_classifier_votes(
    grid: &mut RollingGrid,
    odom_from_camera: &Isometry3<f64>,
    place: &Placement,
    step: usize,
    max_range_m: f64,
    mut vote: impl FnMut(usize, usize) -> Option<ClassifierVote>,
) {
    let camera = place.camera;
    let (w, h) = (camera.width as usize, camera.height as usize);
    let depth_at = |u: usize, v: usize| place.depth_m.map(|d| d[v * w + u]).filter(|z| z.is_finite() && *z > 0.0);
    for v in (0..h).step_by(step.max(1)) {
        for u in (0..w).step_by(step.max(1)) {
            let Some(z) = depth_at(u, v) else { continue };
            let p = camera.ray(u as f64, v as f64) * z as f64;
            if p.norm() <= max_range_m {
                if let Some(vt) = vote(u, v) {
                    let o = odom_from_camera * Point3::from(p);
                    grid.add_vote(o.x, o.y, vt, p.norm());
                }
            }
        }
    }
    // The ground plane in odom: n·p + d = 0.
    let n = odom_from_camera.rotation * place.ground_normal;
    let d = place.ground_d - n.dot(&odom_from_camera.translation.vector);
    if n.z.abs() < 1e-3 {
        return; // a vertical "ground": nothing to put on the map
    }
    // A cell centre's ground point (x, y, z(x, y)) is affine in (x, y), and so is its camera
    // point: p = base + x·ex + y·ey, a few adds a cell instead of a transform.
    let camera_from_odom = odom_from_camera.inverse();
    let r = camera_from_odom.rotation.to_rotation_matrix();
    let base = r * Vector3::new(0.0, 0.0, -d / n.z) + camera_from_odom.translation.vector;
    let (ex, ey) = (r * Vector3::new(1.0, 0.0, -n.x / n.z), r * Vector3::new(0.0, 1.0, -n.y / n.z));
    let g = grid.geometry;
    let (cx, cy) = (odom_from_camera.translation.x, odom_from_camera.translation.y);
    let range2 = max_range_m * max_range_m;
    for row in 0..g.height {
        let (_, y) = g.centre_at(0, row);
        if (y - cy).abs() > max_range_m {
            continue;
        }
        let along = base + y * ey;
        for col in 0..g.width {
            let (x, _) = g.centre_at(col, row);
            if (x - cx).powi(2) + (y - cy).powi(2) > range2 {
                continue;
            }
            let p = Point3::from(along + x * ex);
            if p.coords.norm_squared() > range2 {
                continue;
            }
            let Some((u, v)) = camera.pixel_of(&p) else { continue };
            if depth_at(u, v).is_some_and(|s| (s as f64) < 0.95 * p.z) {
                continue; // something stands in front of this ground
            }
            if let Some(vt) = vote(u, v) {
                grid.add_vote_at(row * g.width + col, vt, p.coords.norm());
            }
        }
    }
}
