//! The ground plane frame after frame, as a robot needs it: the search starts from where the
//! camera's mount says the ground is, a plane that disagrees with the mount is not believed
//! (the last good plane, or the mount's own, stands in, and the caller is told why), and an
//! unchanged scene gives an unchanged plane.

use crate::ground::{GroundParams, GroundPlane, NoGround, StereoNoise};
use nalgebra::{Isometry3, Vector3};

/// Where the mount puts the ground, in the sensor's frame: the up normal and the sensor's height
/// above the ground (known from /tf, or only the normal from a pitch parameter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    pub normal: Vector3<f64>,
    /// `None` when only the orientation is known (the `camera_pitch_deg` fallback).
    pub height_m: Option<f64>,
}

impl Mount {
    /// A camera pitched down by `pitch_deg` (optical frame: y down, z forward), height unknown.
    pub fn from_pitch(pitch_deg: f64) -> Mount {
        let p = pitch_deg.to_radians();
        Mount { normal: Vector3::new(0.0, -p.cos(), -p.sin()), height_m: None }
    }

    /// From the sensor's pose in a frame whose x-y plane is parallel to the ground, with its
    /// origin `base_height_m` above it (base_footprint: 0): the frame's +z seen from the sensor,
    /// and the sensor's height over the ground.
    pub fn from_pose(base_from_sensor: &Isometry3<f64>, base_height_m: f64) -> Mount {
        let normal = base_from_sensor.rotation.inverse() * Vector3::z();
        Mount { normal: normal.normalize(), height_m: Some(base_from_sensor.translation.vector.z + base_height_m) }
    }

    /// The plane the mount predicts, where its height is known.
    pub fn plane(&self) -> Option<GroundPlane> {
        self.height_m.map(|h| GroundPlane {
            normal: self.normal,
            height_m: h,
            inliers: 0,
            points: 0,
            used_prior: false,
        })
    }
}

/// How far a fitted plane may stray from the mount's, and how close to the last plane counts as
/// the same.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// A plane tilted further than this from the mount's ground is not believed [deg].
    pub max_mount_angle_deg: f64,
    /// Nor one whose height differs from the mount's by more than this share of it [0..1].
    pub max_mount_height_fraction: f64,
    /// A fit this close to the last plane in angle [deg] and height [m] is the same ground: the
    /// last plane is kept to the bit (the fit's own jitter is below what stereo can tell).
    pub hold_angle_deg: f64,
    pub hold_height_m: f64,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            max_mount_angle_deg: 5.0,
            max_mount_height_fraction: 0.2,
            hold_angle_deg: 0.05,
            hold_height_m: 0.005,
        }
    }
}

/// Where this frame's plane came from.
#[derive(Debug, Clone, PartialEq)]
pub enum PlaneSource {
    /// Fitted to this frame.
    Fitted,
    /// This frame's fit was the same ground as the last plane, which is kept.
    Held,
    /// This frame gave no ground the mount agrees with; the last good plane stands in.
    LastGood(String),
    /// Nor was there a good plane before; the mount's own plane stands in.
    Mount(String),
}

/// This frame's ground.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundEstimate {
    pub plane: GroundPlane,
    pub source: PlaneSource,
    /// The fit that was not believed, if one was found but disagreed with the mount.
    pub rejected: Option<GroundPlane>,
    /// The stereo noise to judge heights by: the caller's σd, or more where this frame's
    /// ground shows more ([`disparity_sigma_of`]); `None` without a noise model.
    pub noise: Option<StereoNoise>,
}

/// Ground residuals farther than this from the plane are not read for the noise [m].
const NOISE_WINDOW_M: f64 = 0.25;
/// Nor points whose height moves less than this per pixel of disparity error [m/px]: near the
/// camera the residuals are the ground's own roughness, not stereo's noise.
const MIN_HEIGHT_PER_PX_M: f64 = 0.01;
/// The σd an estimate may reach: beyond it the matcher is broken, not noisy [px].
pub const MAX_DISPARITY_SIGMA_PX: f64 = 3.0;
/// The least σd an estimate may give: a matcher's sub-pixel steps are no finer [px].
pub const MIN_DISPARITY_SIGMA_PX: f64 = 0.1;

/// The matcher's disparity noise σd as this frame's ground shows it [px]: 1.4826 × the median of
/// |height residual| / (z·|n·p|/(f·B)) over the points within 25 cm of `plane` (obstacles are a
/// minority there, and the median does not see them), and how many points it read. `None` with
/// fewer than 200 points.
pub fn disparity_sigma_of(cloud: &terrain_core::PointCloud, plane: &GroundPlane, fb_px_m: f64) -> Option<(f64, usize)> {
    let mut q: Vec<f64> = cloud
        .points
        .iter()
        .filter_map(|p| {
            let p = p.coords.cast::<f64>();
            let r = plane.height_of(&p);
            let per_px = p.z.abs() * plane.normal.dot(&p).abs() / fb_px_m;
            (r.abs() <= NOISE_WINDOW_M && per_px >= MIN_HEIGHT_PER_PX_M).then(|| r.abs() / per_px)
        })
        .collect();
    if q.len() < 200 {
        return None;
    }
    let mid = q.len() / 2;
    let (_, median, _) = q.select_nth_unstable_by(mid, f64::total_cmp);
    Some((1.4826 * *median, q.len()))
}

impl GroundEstimate {
    /// Why this frame's own fit was not used, if it was not.
    pub fn problem(&self) -> Option<&str> {
        match &self.source {
            PlaneSource::LastGood(why) | PlaneSource::Mount(why) => Some(why),
            PlaneSource::Fitted | PlaneSource::Held => None,
        }
    }
}

/// The plane from frame to frame.
#[derive(Debug, Clone)]
pub struct GroundTracker {
    pub search: GroundParams,
    pub params: TrackerParams,
    last_good: Option<GroundPlane>,
    /// The last frame's σd estimate [px]: the next search's band uses it.
    sigma_px: Option<f64>,
}

/// Describes a plane for a status line: height, tilt from level as the mount sees it.
pub fn describe(plane: &GroundPlane, level: &Vector3<f64>) -> String {
    format!("{:.2} m below, {:.1} deg from the mount's level", plane.height_m, plane.angle_to_deg(level))
}

impl GroundTracker {
    pub fn new(search: GroundParams, params: TrackerParams) -> Self {
        GroundTracker { search, params, last_good: None, sigma_px: None }
    }

    /// Forgets the last plane (time jumped back, the camera moved on its mount).
    pub fn reset(&mut self) {
        self.last_good = None;
        self.sigma_px = None;
    }

    pub fn last_good(&self) -> Option<&GroundPlane> {
        self.last_good.as_ref()
    }

    /// Why `plane` is not the ground the mount predicts, if it is not.
    fn disagrees(&self, plane: &GroundPlane, mount: &Mount) -> Option<String> {
        let angle = plane.angle_to_deg(&mount.normal);
        let p = &self.params;
        if angle > p.max_mount_angle_deg {
            return Some(format!("{angle:.1} deg from the mount's ground (more than {})", p.max_mount_angle_deg));
        }
        let h = mount.height_m?;
        let off = (plane.height_m - h).abs();
        (off > p.max_mount_height_fraction * h).then(|| {
            format!(
                "{:.2} m below the camera where the mount says {h:.2} m (more than {:.0}% off)",
                plane.height_m,
                100.0 * p.max_mount_height_fraction
            )
        })
    }

    /// This frame's ground from `cloud` (in the sensor's frame), the mount as it stands now, and
    /// the stereo noise if known (its `disparity_sigma_px` is the prior: what this frame's and
    /// the next one's σd are until a frame's ground shows its own, [`disparity_sigma_of`],
    /// which is then used within [`MIN_DISPARITY_SIGMA_PX`] ..= [`MAX_DISPARITY_SIGMA_PX`]).
    /// `Err` only when there is neither a fit nor anything to stand in.
    pub fn update(
        &mut self,
        cloud: &terrain_core::PointCloud,
        mount: &Mount,
        noise: Option<StereoNoise>,
    ) -> Result<GroundEstimate, NoGround> {
        let Some(n) = noise else { return self.fit_frame(cloud, mount, None) };
        let seen_on = |plane: &GroundPlane| {
            disparity_sigma_of(cloud, plane, n.fb_px_m)
                .map(|(s, _)| s.clamp(MIN_DISPARITY_SIGMA_PX, MAX_DISPARITY_SIGMA_PX))
        };
        let mut sigma = self.sigma_px.unwrap_or(n.disparity_sigma_px);
        let before = self.last_good.clone();
        let mut estimate = self.fit_frame(cloud, mount, Some(StereoNoise { disparity_sigma_px: sigma, ..n }))?;
        // Only a plane fitted to this frame says what its noise is: a stand-in (the last good
        // plane, the mount's) would read the noise off whatever lies near it.
        let seen_if_fitted = |e: &GroundEstimate| if e.problem().is_none() { seen_on(&e.plane) } else { None };
        let mut seen = seen_if_fitted(&estimate);
        if let Some(s) = seen {
            // The band was far from the noise this frame shows (the first frame, on the prior;
            // a new scene): the frame is searched again with it, as the next one would be, so
            // that the plane does not move on the next, unchanged, frame.
            if (s / sigma - 1.0).abs() > 0.25 {
                self.last_good = before;
                sigma = s;
                estimate = self.fit_frame(cloud, mount, Some(StereoNoise { disparity_sigma_px: sigma, ..n }))?;
                seen = seen_if_fitted(&estimate);
            }
        }
        self.sigma_px = seen.or(Some(sigma));
        estimate.noise = Some(StereoNoise { disparity_sigma_px: seen.unwrap_or(sigma), ..n });
        Ok(estimate)
    }

    fn fit_frame(
        &mut self,
        cloud: &terrain_core::PointCloud,
        mount: &Mount,
        noise: Option<StereoNoise>,
    ) -> Result<GroundEstimate, NoGround> {
        let mut search = GroundParams { expected_normal: mount.normal, noise, ..self.search.clone() };
        // The search starts at the last plane, else at the mount's (within 20% of its height).
        let prior = self.last_good.clone().or_else(|| {
            let plane = mount.plane()?;
            search.prior_height_window_m =
                search.prior_height_window_m.max(self.params.max_mount_height_fraction * plane.height_m);
            Some(plane)
        });
        let fallback = |this: &Self, why: String, rejected: Option<GroundPlane>| -> Option<GroundEstimate> {
            if let Some(last) = &this.last_good {
                return Some(GroundEstimate {
                    plane: last.clone(),
                    source: PlaneSource::LastGood(why),
                    rejected,
                    noise: None,
                });
            }
            mount.plane().map(|plane| GroundEstimate { plane, source: PlaneSource::Mount(why), rejected, noise: None })
        };
        match GroundPlane::fit(cloud, &search, prior.as_ref()) {
            Ok(fit) => {
                if let Some(why) = self.disagrees(&fit, mount) {
                    let why = format!("fitted plane not believed: {why}");
                    let described = format!("{why}; it is {}", describe(&fit, &mount.normal));
                    return match fallback(self, described, Some(fit.clone())) {
                        Some(e) => Ok(e),
                        // Nothing to stand in (no height from the mount, no plane yet): the fit
                        // is used, the caller warned by `rejected`.
                        None => Ok(GroundEstimate {
                            plane: fit.clone(),
                            source: PlaneSource::Fitted,
                            rejected: Some(fit),
                            noise: None,
                        }),
                    };
                }
                if let Some(last) = &self.last_good {
                    let p = &self.params;
                    if fit.angle_deg(last) <= p.hold_angle_deg
                        && (fit.height_m - last.height_m).abs() <= p.hold_height_m
                    {
                        let plane = GroundPlane {
                            inliers: fit.inliers,
                            points: fit.points,
                            used_prior: fit.used_prior,
                            ..last.clone()
                        };
                        return Ok(GroundEstimate { plane, source: PlaneSource::Held, rejected: None, noise: None });
                    }
                }
                self.last_good = Some(fit.clone());
                Ok(GroundEstimate { plane: fit, source: PlaneSource::Fitted, rejected: None, noise: None })
            }
            Err(no) => fallback(self, no.to_string(), None).ok_or(no),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use terrain_core::{Point3f, PointCloud};

    /// Level ground `height_m` under a camera pitched down `pitch_deg`, seen out to 12 m, with a
    /// platform 30 cm up along one side (what a fit may latch onto).
    fn road(pitch_deg: f64, height_m: f64) -> PointCloud {
        let p = pitch_deg.to_radians();
        // Sensor frame from a level frame (x right, y down, z forward): pitched about x.
        let rot = UnitQuaternion::from_euler_angles(p, 0.0, 0.0);
        let mut points = Vec::new();
        for i in 0..80 {
            for j in 0..60 {
                let (x, z) = (-4.0 + i as f64 * 0.1, 2.0 + j as f64 * 0.17);
                let raised = if x > 2.5 { 0.3 } else { 0.0 };
                let level = Vector3::new(x, height_m - raised, z);
                let s = rot * level;
                points.push(Point3f::new(s.x as f32, s.y as f32, s.z as f32));
            }
        }
        PointCloud { points, ..Default::default() }
    }

    fn tracker() -> GroundTracker {
        GroundTracker::new(GroundParams::for_camera_pitch(20.0), TrackerParams::default())
    }

    #[test]
    fn the_mount_from_a_pose_is_the_ground_the_camera_sees() {
        // Optical frame pitched down 10° on a mast 1.5 m up: base x forward, z up.
        let optical = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let r = UnitQuaternion::from_euler_angles(0.0, 10f64.to_radians(), 0.0)
            * UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(optical));
        let mount = Mount::from_pose(&Isometry3::from_parts(Translation3::new(0.2, 0.0, 1.5), r), 0.0);
        let want = Mount::from_pitch(10.0).normal;
        assert!((mount.normal - want).norm() < 1e-9, "{:?} vs {want:?}", mount.normal);
        assert_eq!(mount.height_m, Some(1.5));
        let mut t = tracker();
        let e = t.update(&road(10.0, 1.5), &mount, None).unwrap();
        assert_eq!(e.source, PlaneSource::Fitted);
        assert!(e.plane.angle_to_deg(&want) < 0.2 && (e.plane.height_m - 1.5).abs() < 0.02, "{:?}", e.plane);
    }

    #[test]
    fn a_level_camera_needs_no_parameter_when_the_mount_is_known() {
        // The parameter's fallback (20° down, ±20°) would not reach a camera pitched up 5°.
        let mount = Mount { height_m: Some(1.2), ..Mount::from_pitch(-5.0) };
        let e = tracker().update(&road(-5.0, 1.2), &mount, None).unwrap();
        assert!((e.plane.height_m - 1.2).abs() < 0.02 && e.plane.angle_to_deg(&mount.normal) < 0.2, "{e:?}");
    }

    #[test]
    fn a_plane_the_mount_disagrees_with_is_not_believed() {
        let mut t = tracker();
        // The mount says 2.2 m, the camera sees ground 1.5 m down: not OK, the mount stands in.
        let mount = Mount { height_m: Some(2.2), ..Mount::from_pitch(10.0) };
        let e = t.update(&road(10.0, 1.5), &mount, None).unwrap();
        assert!(matches!(e.source, PlaneSource::Mount(_)), "{e:?}");
        assert!(e.problem().unwrap().contains("where the mount says 2.20 m"), "{:?}", e.problem());
        assert_eq!(e.plane.height_m, 2.2);
        let rejected = e.rejected.unwrap();
        assert!((rejected.height_m - 1.5).abs() < 0.02, "{rejected:?}");
        // A good frame, then one whose ground the mount rejects: the good plane stands in.
        let good = Mount { height_m: Some(1.5), ..Mount::from_pitch(10.0) };
        let first = t.update(&road(10.0, 1.5), &good, None).unwrap();
        assert_eq!(first.source, PlaneSource::Fitted);
        let tilted = t.update(&road(18.0, 1.5), &good, None).unwrap();
        assert!(matches!(tilted.source, PlaneSource::LastGood(_)), "{tilted:?}");
        assert!(tilted.problem().unwrap().contains("deg from the mount's ground"), "{:?}", tilted.problem());
        assert_eq!(tilted.plane, first.plane);
    }

    #[test]
    fn an_unchanged_scene_gives_an_unchanged_plane() {
        let mut t = tracker();
        let mount = Mount { height_m: Some(1.5), ..Mount::from_pitch(10.0) };
        let cloud = road(10.0, 1.5);
        let first = t.update(&cloud, &mount, None).unwrap().plane;
        for _ in 0..10 {
            let e = t.update(&cloud, &mount, None).unwrap();
            assert!(matches!(e.source, PlaneSource::Fitted | PlaneSource::Held));
            assert_eq!((e.plane.normal, e.plane.height_m), (first.normal, first.height_m));
        }
        // A real change (the robot rolled onto a 1° bank) is followed, not held.
        let banked = road(11.0, 1.5);
        let e = t.update(&banked, &mount, None).unwrap();
        assert_eq!(e.source, PlaneSource::Fitted, "{e:?}");
        assert!(e.plane.angle_deg(&first) > 0.8);
    }

    #[test]
    fn no_ground_says_why() {
        let mut t = tracker();
        let empty = PointCloud::default();
        let err = t.update(&empty, &Mount::from_pitch(10.0), None).unwrap_err();
        assert!(err.to_string().starts_with("no ground found: 0 points to fit"), "{err}");
        // A prior resting on the 30 cm platform: the search near it finds the platform, which
        // has the road well under it, so it is not taken; the wide search finds the road.
        let cloud = road(10.0, 1.5);
        let search =
            GroundParams { expected_normal: Mount::from_pitch(10.0).normal, ..GroundParams::for_camera_pitch(10.0) };
        let ledge = Mount { height_m: Some(1.2), ..Mount::from_pitch(10.0) }.plane().unwrap();
        let narrow = GroundParams { prior_height_window_m: 0.05, ..search.clone() };
        let fit = GroundPlane::fit(&cloud, &narrow, Some(&ledge)).unwrap();
        assert!(!fit.used_prior && (fit.height_m - 1.5).abs() < 0.02, "{fit:?}");
        // With the wide search kept off the road (heights up to 1.3 m), the platform is all
        // there is, and the reason says what is wrong with it.
        let capped = GroundParams { max_height_m: 1.3, ..search };
        let err = GroundPlane::fit(&cloud, &capped, None).unwrap_err();
        assert_eq!(err.reason, crate::ground::GroundRejection::PointsBelow, "{err}");
        assert!(err.to_string().contains("lie well under the best plane"), "{err}");
    }
}
