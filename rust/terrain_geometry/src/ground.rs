//! The ground plane and heights above it: the paper's geometric half (§2).

use crate::bridge::ffi;
use nalgebra::Vector3;
use terrain_core::PointCloud;

/// Settings of the Hough ground-plane search. All in the sensor's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundParams {
    /// Voxel-grid leaf before voting [m]; evens out density between near and far ground.
    pub voxel_m: f32,
    /// The ground's up normal expected from the camera's mounting (optical frame: y is down, so
    /// level ground seen by a camera pitched down by p has normal (0, −cos p, −sin p)).
    pub expected_normal: Vector3<f64>,
    /// Planes tilted further than this from `expected_normal` are not ground [deg].
    pub max_tilt_deg: f64,
    /// Plausible sensor heights above the ground [m].
    pub min_height_m: f64,
    pub max_height_m: f64,
    /// Accumulator resolution: height bins [m], coarse and fine normal steps [deg].
    pub height_step_m: f64,
    pub coarse_step_deg: f64,
    pub fine_step_deg: f64,
    /// Points within this distance of the plane count as ground for refinement and support [m].
    pub inlier_band_m: f64,
    /// Minimum support to call it ground: absolute, and as a fraction of the (voxelized) points.
    pub min_inliers: u32,
    pub min_inlier_fraction: f64,
    /// With a previous plane: search only this close to it first [deg, m].
    pub prior_radius_deg: f64,
    pub prior_height_window_m: f64,
}

impl GroundParams {
    /// Defaults for a camera pitched down by `pitch_deg` (optical frame).
    pub fn for_camera_pitch(pitch_deg: f64) -> Self {
        let p = pitch_deg.to_radians();
        GroundParams {
            voxel_m: 0.05,
            expected_normal: Vector3::new(0.0, -p.cos(), -p.sin()),
            max_tilt_deg: 20.0,
            min_height_m: 0.1,
            max_height_m: 4.0,
            height_step_m: 0.02,
            coarse_step_deg: 2.5,
            fine_step_deg: 0.5,
            inlier_band_m: 0.03,
            min_inliers: 100,
            min_inlier_fraction: 0.1,
            prior_radius_deg: 3.0,
            prior_height_window_m: 0.15,
        }
    }

    fn ffi(&self, prior: Option<&GroundPlane>) -> ffi::HoughParams {
        let n = self.expected_normal.normalize();
        let (pn, pd) = prior.map_or((n, 0.0), |p| (p.normal, p.height_m));
        ffi::HoughParams {
            voxel_m: self.voxel_m,
            expected_normal_x: n.x,
            expected_normal_y: n.y,
            expected_normal_z: n.z,
            max_tilt_deg: self.max_tilt_deg,
            d_min_m: self.min_height_m,
            d_max_m: self.max_height_m,
            d_step_m: self.height_step_m,
            coarse_step_deg: self.coarse_step_deg,
            fine_step_deg: self.fine_step_deg,
            inlier_band_m: self.inlier_band_m,
            min_inliers: self.min_inliers,
            min_inlier_fraction: self.min_inlier_fraction,
            use_prior: prior.is_some(),
            prior_normal_x: pn.x,
            prior_normal_y: pn.y,
            prior_normal_z: pn.z,
            prior_d: pd,
            prior_radius_deg: self.prior_radius_deg,
            prior_d_window_m: self.prior_height_window_m,
        }
    }
}

/// The ground: points p with `normal · p + height_m = 0`; `normal` is unit and points up
/// (towards the sensor), so `height_m` is the sensor's height above the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundPlane {
    pub normal: Vector3<f64>,
    pub height_m: f64,
    /// Points within the inlier band, and points searched (after downsampling).
    pub inliers: u32,
    pub points: u32,
    /// Whether the previous frame's plane guided the search.
    pub used_prior: bool,
}

/// Why no ground was reported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no ground found: best plane has {inliers} of {points} points within the band")]
pub struct NoGround {
    pub points: u32,
    pub inliers: u32,
}

/// The cloud's points as x y z floats, without a copy (a `Point3<f32>` is three `f32`s).
fn flat(cloud: &PointCloud) -> &[f32] {
    bytemuck::cast_slice(&cloud.points)
}

fn plane(fit: ffi::PlaneFit) -> Result<GroundPlane, NoGround> {
    if !fit.found {
        return Err(NoGround { points: fit.points, inliers: fit.inliers });
    }
    Ok(GroundPlane {
        normal: Vector3::new(fit.normal_x, fit.normal_y, fit.normal_z),
        height_m: fit.d,
        inliers: fit.inliers,
        points: fit.points,
        used_prior: fit.used_prior,
    })
}

impl GroundPlane {
    /// The ground by the 3D Hough transform; `prior` (the previous frame's plane) is tried first.
    pub fn fit(
        cloud: &PointCloud,
        params: &GroundParams,
        prior: Option<&GroundPlane>,
    ) -> Result<GroundPlane, NoGround> {
        plane(ffi::hough_ground_plane(flat(cloud), &params.ffi(prior)))
    }

    /// PCL's RANSAC (perpendicular-plane model, same voxel grid, band and orientation limit):
    /// the reference the Hough fit is tested and benchmarked against.
    pub fn fit_ransac(cloud: &PointCloud, params: &GroundParams, iterations: i32) -> Result<GroundPlane, NoGround> {
        plane(ffi::ransac_ground_plane(flat(cloud), &params.ffi(None), iterations))
    }

    /// Signed height of a point above the plane [m].
    pub fn height_of(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) + self.height_m
    }

    /// Angle between two planes' normals [deg].
    pub fn angle_deg(&self, other: &GroundPlane) -> f64 {
        self.normal.dot(&other.normal).clamp(-1.0, 1.0).acos().to_degrees()
    }
}

/// A point's label by its height above the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeightLabel {
    Traversable,
    Obstacle,
}

/// Height above `ground` of every point of `cloud` [m], in the cloud's order.
pub fn heights(cloud: &PointCloud, ground: &GroundPlane) -> Vec<f32> {
    cloud.points.iter().map(|p| ground.height_of(&p.cast::<f64>().coords) as f32).collect()
}

/// Obstacle where the height exceeds `threshold_m` (the operator's clearance, 4-15 cm).
pub fn label(height_m: f32, threshold_m: f32) -> HeightLabel {
    if height_m > threshold_m {
        HeightLabel::Obstacle
    } else {
        HeightLabel::Traversable
    }
}
