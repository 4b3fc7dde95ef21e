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
    /// The fraction is off by default: on real stereo the share of points on the ground falls
    /// with range and texture, so a share of all points says more about the scene than the
    /// plane (`max_below_ratio` is the sense check that holds).
    pub min_inliers: u32,
    pub min_inlier_fraction: f64,
    /// Not ground when more points lie well under the plane (twice their band and 10 cm) than
    /// this many times its inliers: a plane through kerbs, bonnets or bushes has the real
    /// ground under it.
    pub max_below_ratio: f64,
    /// Stereo's depth noise, which widens the inlier band with range (σz ≈ z²·σd / (f·B));
    /// `None`: the band stays `inlier_band_m` at every range.
    pub noise: Option<StereoNoise>,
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
            min_inlier_fraction: 0.0,
            max_below_ratio: 1.0,
            noise: None,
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
            max_below_ratio: self.max_below_ratio,
            fb_px_m: self.noise.map_or(0.0, |n| n.fb_px_m),
            disparity_sigma_px: self.noise.map_or(0.0, |n| n.disparity_sigma_px),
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

/// A stereo camera's depth noise: a disparity error of `disparity_sigma_px` moves a point at
/// depth z by z²·σd / (f·B) along its ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoNoise {
    /// Focal length times baseline [px·m] (a right camera_info's −P[3]).
    pub fb_px_m: f64,
    /// Disparity noise of the matcher [px of the image the focal length is in].
    pub disparity_sigma_px: f64,
}

impl StereoNoise {
    /// σ of a point's height above `plane` from its depth noise [m]: the depth error along the
    /// ray, z²·σd/(f·B), times |n·p|/z (how steeply the ray falls towards the plane). It grows
    /// with depth and with how far below the camera the point is: far ground is the noisiest,
    /// and a point at the camera's own height has none (its ray runs parallel to the ground).
    pub fn height_sigma_m(&self, p: &Vector3<f64>, plane: &GroundPlane) -> f64 {
        let z = p.z.abs();
        let sensor_side = (plane.normal.dot(p)).abs();
        z * sensor_side * self.disparity_sigma_px / self.fb_px_m
    }
}

/// Why the best plane is not ground (the first rule it fails, in this order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroundRejection {
    /// Fewer inliers than `min_inliers`.
    TooFewInliers,
    /// Fewer than `min_inlier_fraction` of the points.
    TooSmallShare,
    /// More points well under it than `max_below_ratio` × its inliers.
    PointsBelow,
    /// Tilted more than `max_tilt_deg` from the expected normal.
    TooTilted,
    /// The sensor's height above it is outside `min_height_m ..= max_height_m`.
    HeightOutOfRange,
    /// Fewer than three points to fit.
    NoPoints,
}

/// Why no ground was reported, with the numbers that say so.
#[derive(Debug, Clone, PartialEq)]
pub struct NoGround {
    pub reason: GroundRejection,
    pub points: u32,
    pub inliers: u32,
    pub below: u32,
    pub tilt_deg: f64,
    pub height_m: f64,
    pub limits: (u32, f64, f64, f64, f64, f64),
}

impl std::fmt::Display for NoGround {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (min_inliers, share, below_ratio, max_tilt, hmin, hmax) = self.limits;
        let (n, k) = (self.points, self.inliers);
        write!(f, "no ground found: ")?;
        match self.reason {
            GroundRejection::NoPoints => write!(f, "{n} points to fit"),
            GroundRejection::TooFewInliers => {
                write!(f, "the best plane has {k} points within its band (of {n}), fewer than {min_inliers}")
            }
            GroundRejection::TooSmallShare => {
                write!(f, "the best plane has {k} of {n} points within its band, under {:.0}%", 100.0 * share)
            }
            GroundRejection::PointsBelow => write!(
                f,
                "{} points lie well under the best plane and {k} on it (more than {below_ratio}x): it is not the lowest surface",
                self.below
            ),
            GroundRejection::TooTilted => write!(
                f,
                "the best plane ({k} of {n} points) is tilted {:.1} deg from the expected ground, more than {max_tilt}",
                self.tilt_deg
            ),
            GroundRejection::HeightOutOfRange => write!(
                f,
                "the best plane ({k} of {n} points) is {:.2} m below the camera, outside {hmin}..{hmax} m",
                self.height_m
            ),
        }
    }
}

impl std::error::Error for NoGround {}

/// The cloud's points as x y z floats, without a copy (a `Point3<f32>` is three `f32`s).
fn flat(cloud: &PointCloud) -> &[f32] {
    bytemuck::cast_slice(&cloud.points)
}

fn plane(fit: ffi::PlaneFit, params: &GroundParams) -> Result<GroundPlane, NoGround> {
    if !fit.found {
        let reason = match fit.reason {
            2 => GroundRejection::TooSmallShare,
            3 => GroundRejection::PointsBelow,
            4 => GroundRejection::TooTilted,
            5 => GroundRejection::HeightOutOfRange,
            6 => GroundRejection::NoPoints,
            _ => GroundRejection::TooFewInliers,
        };
        let p = params;
        return Err(NoGround {
            reason,
            points: fit.points,
            inliers: fit.inliers,
            below: fit.below,
            tilt_deg: fit.tilt_deg,
            height_m: fit.d,
            limits: (
                p.min_inliers,
                p.min_inlier_fraction,
                p.max_below_ratio,
                p.max_tilt_deg,
                p.min_height_m,
                p.max_height_m,
            ),
        });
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
        plane(ffi::hough_ground_plane(flat(cloud), &params.ffi(prior)), params)
    }

    /// PCL's RANSAC (perpendicular-plane model, same voxel grid, band and orientation limit):
    /// the reference the Hough fit is tested and benchmarked against.
    pub fn fit_ransac(cloud: &PointCloud, params: &GroundParams, iterations: i32) -> Result<GroundPlane, NoGround> {
        plane(ffi::ransac_ground_plane(flat(cloud), &params.ffi(None), iterations), params)
    }

    /// Signed height of a point above the plane [m].
    pub fn height_of(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) + self.height_m
    }

    /// Angle between this plane's normal and `normal` [deg].
    pub fn angle_to_deg(&self, normal: &Vector3<f64>) -> f64 {
        self.normal.dot(&normal.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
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

/// Heights as the map should compare them with a clearance `clearance_m`: each point's height
/// less the part of its noise margin (`sigmas` × its stereo height noise) beyond the clearance,
/// so that "higher than the clearance" means "higher than the clearance or than the noise,
/// whichever is more". Without a noise model, the heights themselves.
pub fn map_heights(
    cloud: &PointCloud,
    ground: &GroundPlane,
    noise: Option<&StereoNoise>,
    clearance_m: f64,
    sigmas: f64,
) -> Vec<f32> {
    let Some(noise) = noise else { return heights(cloud, ground) };
    cloud
        .points
        .iter()
        .map(|p| {
            let p = p.cast::<f64>().coords;
            let h = ground.height_of(&p);
            let margin = (sigmas * noise.height_sigma_m(&p, ground) - clearance_m).max(0.0);
            // Shrunk towards the plane, never across it.
            (if h > 0.0 { (h - margin).max(0.0) } else { h }) as f32
        })
        .collect()
}

/// The obstacle threshold a point at `p` meets: the clearance, or its noise margin where that
/// is more [m] (what `map_heights` compares with the clearance).
pub fn effective_threshold_m(
    p: &Vector3<f64>,
    ground: &GroundPlane,
    noise: &StereoNoise,
    clearance_m: f64,
    sigmas: f64,
) -> f64 {
    clearance_m.max(sigmas * noise.height_sigma_m(p, ground))
}

/// Obstacle where the height exceeds `threshold_m` (the operator's clearance, 4-15 cm).
pub fn label(height_m: f32, threshold_m: f32) -> HeightLabel {
    if height_m > threshold_m {
        HeightLabel::Obstacle
    } else {
        HeightLabel::Traversable
    }
}
