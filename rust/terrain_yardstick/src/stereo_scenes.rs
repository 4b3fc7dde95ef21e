//! The geometry yardstick on real stereo pairs: each pair with its calibration, the drivable
//! polygons drawn for the classifier's yardstick (`data/real_terrain/`), and a nominal mount (what
//! a robot's URDF would say: pitch and roll to 5°, height to 10 cm). Truth is derived, not
//! measured: the ground plane is a trimmed least-squares fit to the densest matcher's points
//! inside the drivable polygon, which the system under test never sees; a point's true height
//! is its height above that plane. What is scored is what the robot acts on: the plane found
//! from the whole cloud with only the mount and the calibration to go on, the share of road
//! points labelled traversable, the share of points more than 20 cm up labelled obstacle, and
//! the road's depth coverage.

use crate::truth::Truth;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};
use terrain_core::{PinholeCamera, PointCloud, StereoCamera};
use terrain_geometry::ground::{map_heights, GroundParams, GroundPlane};
use terrain_geometry::ground_tracker::{MAX_DISPARITY_SIGMA_PX, MIN_DISPARITY_SIGMA_PX};
use terrain_geometry::stereo::{cloud_from_matched, grey, match_pair, Disparity, SgbmParams};
use terrain_geometry::{GroundTracker, Mount, StereoNoise, TrackerParams};

/// A real pair and what is known about it.
pub struct StereoScene {
    pub name: &'static str,
    pub left_grey: Vec<u8>,
    pub right_grey: Vec<u8>,
    /// The pair in colour (grey copied to three channels where the camera is grey).
    pub left_rgb: Vec<u8>,
    pub right_rgb: Vec<u8>,
    pub camera: StereoCamera,
    /// Class per left pixel (1 drivable, 2 obstacle, 0 not scored), with `BOUNDARY_PX` either
    /// side of every boundary between classes not scored.
    pub truth: Vec<u8>,
    /// The nominal mount: pitch down and roll [deg], height [m].
    pub mount: (f64, f64, f64),
    /// Points farther than this are not used (what `max_range_m` is on the robot) [m].
    pub max_range_m: f64,
    /// Disparities to search at full size (a multiple of 16).
    pub num_disparities: i32,
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SceneError(String);

fn err(e: impl std::fmt::Display) -> SceneError {
    SceneError(e.to_string())
}

fn rgb_of_grey(grey: &[u8]) -> Vec<u8> {
    grey.iter().flat_map(|&g| [g, g, g]).collect()
}

fn grey_png(path: &Path) -> Result<(Vec<u8>, u32, u32), SceneError> {
    let img = image::open(path).map_err(|e| err(format!("{}: {e}", path.display())))?.into_luma8();
    let (w, h) = img.dimensions();
    Ok((img.into_raw(), w, h))
}

/// Pixels this close to a boundary between classes are not scored [px]: a matching window (5 px
/// on the half-size pair is 10 here) straddling the edge of a car's bonnet gives the bonnet's
/// depth to the road pixels just beside it, and the polygons themselves are drawn to a few
/// pixels. Stereo benchmarks leave such bands out likewise.
pub const BOUNDARY_PX: i64 = 12;

fn truth_mask(path: &Path, w: u32, h: u32) -> Result<Vec<u8>, SceneError> {
    let t = Truth::load(path).map_err(err)?;
    if (t.width, t.height) != (w as usize, h as usize) {
        return Err(err(format!("{}: truth is {}x{}, the frame {w}x{h}", path.display(), t.width, t.height)));
    }
    Ok(without_boundaries(&t.rasterise(), w as i64, h as i64, BOUNDARY_PX))
}

/// `mask` with every pixel within `r` (a square) of a pixel of another class set to 0.
fn without_boundaries(mask: &[u8], w: i64, h: i64, r: i64) -> Vec<u8> {
    let at = |x: i64, y: i64| mask[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
    // Rows then columns: a pixel is on a boundary if its (2r+1)² square holds another class.
    let mut mixed_row = vec![false; mask.len()];
    for y in 0..h {
        for x in 0..w {
            let c = at(x, y);
            mixed_row[(y * w + x) as usize] = (x - r..=x + r).any(|xx| at(xx, y) != c);
        }
    }
    let mut out = mask.to_vec();
    for y in 0..h {
        for x in 0..w {
            let c = at(x, y);
            let mixed = (y - r..=y + r).any(|yy| {
                let yy = yy.clamp(0, h - 1);
                at(x, yy) != c || mixed_row[(yy * w + x) as usize]
            });
            if mixed {
                out[(y * w + x) as usize] = 0;
            }
        }
    }
    out
}

/// The scenes under `data` (the repository's `data/`): PCL's outdoor road pair (BSD-3) and the
/// OAK-D hallway pair (MIT).
pub fn load(data: &Path) -> Result<Vec<StereoScene>, SceneError> {
    let mut scenes = Vec::new();
    // PCL's road pair: calibration from PCL's stereo_ground_segmentation app, which runs on it.
    let (l, r) = (
        terrain_geometry::pcd::Pcd::load(&data.join("pcl_testdata/stereo_left.pcd")).map_err(err)?,
        terrain_geometry::pcd::Pcd::load(&data.join("pcl_testdata/stereo_right.pcd")).map_err(err)?,
    );
    scenes.push(StereoScene {
        name: "pcl_road",
        left_grey: grey(&l.rgb),
        right_grey: grey(&r.rgb),
        left_rgb: l.rgb.clone(),
        right_rgb: r.rgb.clone(),
        camera: StereoCamera {
            left: PinholeCamera { width: 640, height: 480, fx: 368.5347, fy: 368.5347, cx: 318.1122, cy: 224.3349 },
            baseline_m: 0.8387445,
        },
        truth: truth_mask(&data.join("real_terrain/pcl_road/stereo_left.truth"), l.width, l.height)?,
        mount: (5.0, 0.0, 1.5),
        max_range_m: 15.0,
        num_disparities: 128,
    });
    let (lg, w, h) = grey_png(&data.join("stereodemo_oakd/cycles_left.png"))?;
    let (rg, _, _) = grey_png(&data.join("stereodemo_oakd/cycles_right.png"))?;
    scenes.push(StereoScene {
        name: "oakd_hallway",
        left_rgb: rgb_of_grey(&lg),
        right_rgb: rgb_of_grey(&rg),
        left_grey: lg,
        right_grey: rg,
        camera: StereoCamera {
            left: PinholeCamera { width: w, height: h, fx: 451.0345, fy: 451.0345, cx: 299.0384, cy: 255.1650 },
            baseline_m: 0.075,
        },
        truth: truth_mask(&data.join("real_terrain/oakd_hallway/cycles_left.truth"), w, h)?,
        mount: (20.0, -5.0, 1.0),
        max_range_m: 6.0,
        num_disparities: 64,
    });
    Ok(scenes)
}

/// The repository's `data/` folder.
pub fn repo_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data")
}

impl StereoScene {
    /// The nominal mount as the sensor sees it: a base frame (x forward, z up) holding an
    /// optical frame pitched down and rolled as `mount` says.
    pub fn nominal_mount(&self) -> Mount {
        Mount::from_pose(&self.base_from_optical(), 0.0)
    }

    /// The nominal mount as base_link (on the ground, x forward, z up) → the left optical frame.
    pub fn base_from_optical(&self) -> Isometry3<f64> {
        let (pitch, roll, height) = self.mount;
        let optical = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let r = UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), 0.0)
            * UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(optical));
        Isometry3::from_parts(Translation3::new(0.0, 0.0, height), r)
    }

    /// A bag of this pair as a parked robot would record it: `frames` stereo frames at
    /// `rate_hz` (the same pair each time), under `/stereo` with full camera_info, and /tf with
    /// odom → base_link (still) → the left optical frame (the nominal mount). What
    /// `terrain_nav run --bag` and `replay.launch` take.
    pub fn write_bag(&self, path: &Path, frames: usize, rate_hz: f64) -> Result<PathBuf, SceneError> {
        use terrain_bag::{BagWriter, Time};
        use terrain_sim::rosmsg;
        let mut bag = BagWriter::create(path).map_err(err)?;
        let (img, info, tf) = (
            rosmsg::spec("sensor_msgs/Image"),
            rosmsg::spec("sensor_msgs/CameraInfo"),
            rosmsg::spec("tf2_msgs/TFMessage"),
        );
        let c = [
            bag.add_connection("/stereo/left/image_raw", &img, false),
            bag.add_connection("/stereo/left/camera_info", &info, false),
            bag.add_connection("/stereo/right/image_raw", &img, false),
            bag.add_connection("/stereo/right/camera_info", &info, false),
            bag.add_connection("/tf", &tf, false),
        ];
        let (w, h, optical) = (self.camera.left.width, self.camera.left.height, "camera_left_optical");
        for i in 0..frames {
            let stamp = Time::from_secs_f64(1_700_000_000.0 + i as f64 / rate_hz);
            let seq = i as u32;
            let tfs = [
                rosmsg::Tf { parent: "odom", child: "base_link", parent_from_child: Isometry3::identity() },
                rosmsg::Tf { parent: "base_link", child: optical, parent_from_child: self.base_from_optical() },
            ];
            bag.write(c[4], stamp, &rosmsg::tf_message(stamp, &tfs)).map_err(err)?;
            bag.write(c[0], stamp, &rosmsg::image_rgb8(seq, stamp, optical, w, h, &self.left_rgb)).map_err(err)?;
            bag.write(c[1], stamp, &rosmsg::camera_info(seq, stamp, optical, &self.camera, false)).map_err(err)?;
            bag.write(c[2], stamp, &rosmsg::image_rgb8(seq, stamp, optical, w, h, &self.right_rgb)).map_err(err)?;
            bag.write(c[3], stamp, &rosmsg::camera_info(seq, stamp, optical, &self.camera, true)).map_err(err)?;
        }
        bag.finish().map_err(err)
    }

    /// The pair matched as `matching` says (with this scene's disparity range).
    pub fn disparity(&self, matching: &SgbmParams) -> Result<Disparity, SceneError> {
        let c = &self.camera.left;
        let p = SgbmParams { num_disparities: self.num_disparities, ..matching.clone() };
        match_pair(&self.left_grey, &self.right_grey, c.width, c.height, &p).map_err(err)
    }

    pub fn cloud(&self, matching: &SgbmParams) -> Result<PointCloud, SceneError> {
        Ok(cloud_from_matched(&self.disparity(matching)?, &self.camera, self.max_range_m as f32))
    }

    /// Road pixels whose ray meets the truth plane within `max_range_m` of depth (the clouds'
    /// own limit): the road stereo could give depth to.
    pub fn road_pixels_in_range(&self, truth: &GroundPlane) -> usize {
        let c = &self.camera.left;
        (0..c.height)
            .flat_map(|v| (0..c.width).map(move |u| (u, v)))
            .filter(|&(u, v)| self.class_of((u, v)) == 1)
            .filter(|&(u, v)| {
                // n·(z ray) + d = 0 with ray = (x/z, y/z, 1): the ground's depth z = −d / (n·ray).
                let down = truth.normal.dot(&c.ray(u as f64, v as f64));
                down < 0.0 && -truth.height_m / down <= self.max_range_m
            })
            .count()
    }

    fn class_of(&self, pixel: (u32, u32)) -> u8 {
        self.truth[(pixel.1 * self.camera.left.width + pixel.0) as usize]
    }

    /// The truth plane: a trimmed least-squares fit to the full-size semi-global matcher's
    /// points in the drivable polygons (the densest depth there is of the road).
    pub fn truth_plane(&self) -> Result<GroundPlane, SceneError> {
        let dense = SgbmParams { block_matching: false, block_size: 5, uniqueness_ratio: 5, ..SgbmParams::default() };
        let cloud = self.cloud(&dense)?;
        let px = cloud.pixel.as_ref().expect("stereo clouds are organized");
        let road: Vec<Vector3<f64>> = (0..cloud.len())
            .filter(|&i| self.class_of(px[i]) == 1)
            .map(|i| cloud.points[i].coords.cast::<f64>())
            .collect();
        if road.len() < 100 {
            return Err(err(format!("{}: only {} road points to derive the truth plane from", self.name, road.len())));
        }
        let up = self.nominal_mount().normal;
        let mut plane = fit_plane(&road, &up);
        for _ in 0..8 {
            let mut r: Vec<f64> = road.iter().map(|p| (plane.0.dot(p) + plane.1).abs()).collect();
            r.sort_by(f64::total_cmp);
            let cut = 2.5 * 1.4826 * r[r.len() / 2] + 0.01;
            let kept: Vec<Vector3<f64>> =
                road.iter().filter(|p| (plane.0.dot(p) + plane.1).abs() <= cut).copied().collect();
            plane = fit_plane(&kept, &up);
        }
        Ok(GroundPlane {
            normal: plane.0,
            height_m: plane.1,
            inliers: road.len() as u32,
            points: road.len() as u32,
            used_prior: false,
        })
    }
}

/// Least squares (smallest principal axis) through `points`, normal on the side of `up`.
fn fit_plane(points: &[Vector3<f64>], up: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let cov = points.iter().map(|p| (p - mean) * (p - mean).transpose()).sum::<Matrix3<f64>>() / n;
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let mut normal: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    if normal.dot(up) < 0.0 {
        normal = -normal;
    }
    (normal, -normal.dot(&mean))
}

/// A way of getting from the pair to labelled points.
#[derive(Debug, Clone)]
pub struct Method {
    pub name: String,
    pub matching: SgbmParams,
    pub ground: GroundParams,
    /// The stereo noise model (widening band and threshold); off as the stack shipped before.
    pub noise_px: Option<f64>,
    /// How the plane is found.
    pub plane: PlaneMethod,
}

/// The plane search a method uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlaneMethod {
    /// The 3D Hough search from the mount, checked against it (`GroundTracker`): the stack's.
    Hough,
    /// PCL's RANSAC (perpendicular-plane model around the mount's normal): a peer.
    Ransac,
    /// The v-disparity road line (Labayrade et al.): the field's standard peer; no roll.
    VDisparity,
}

/// Clearance the labels use (the paper's 4 cm) [m].
pub const CLEARANCE_M: f64 = 0.04;
/// A point this far above the truth plane must be an obstacle [m].
pub const RAISED_M: f64 = 0.20;
/// Height-noise sigmas of the threshold (`~noise_sigmas`' default).
pub const NOISE_SIGMAS: f64 = 3.0;

impl Method {
    /// What `terrain_perception` runs by default now.
    pub fn default_stack() -> Method {
        Method {
            name: "sgbm half-size + noise-aware plane and threshold (default)".into(),
            matching: SgbmParams::semi_global_half(),
            ground: GroundParams::for_camera_pitch(20.0),
            noise_px: Some(0.5),
            plane: PlaneMethod::Hough,
        }
    }

    /// The methods the report compares, the default first.
    pub fn all() -> Vec<Method> {
        let old_ground = GroundParams {
            min_inlier_fraction: 0.1,
            max_below_ratio: f64::INFINITY,
            ..GroundParams::for_camera_pitch(20.0)
        };
        let d = Method::default_stack();
        vec![
            d.clone(),
            Method {
                name: "sgbm full-size + noise-aware".into(),
                matching: SgbmParams { downscale: 1, ..d.matching.clone() },
                ..d.clone()
            },
            Method { name: "bm full-size + noise-aware".into(), matching: SgbmParams::default(), ..d.clone() },
            Method { name: "sgbm half-size, fixed 3 cm band and threshold".into(), noise_px: None, ..d.clone() },
            Method {
                name: "the fit as shipped before (bm, fixed band, 10 % support rule), mount-checked".into(),
                matching: SgbmParams::default(),
                ground: old_ground,
                noise_px: None,
                plane: PlaneMethod::Hough,
            },
            Method { name: "sgbm half-size + PCL RANSAC plane (peer)".into(), plane: PlaneMethod::Ransac, ..d.clone() },
            Method {
                name: "sgbm half-size + v-disparity road line (peer)".into(),
                plane: PlaneMethod::VDisparity,
                ..d
            },
        ]
    }
}

/// One method on one scene.
#[derive(Debug, Clone)]
pub struct StereoScore {
    pub scene: String,
    pub method: String,
    /// The plane found, or why none.
    pub plane: Result<GroundPlane, String>,
    pub angle_err_deg: f64,
    /// |found − true| camera height, as a share of the true height.
    pub height_err: f64,
    pub truth_height_m: f64,
    /// Road points labelled traversable, of the road points with depth.
    pub road_traversable: f64,
    pub road_points: usize,
    /// Points more than `RAISED_M` above the truth plane labelled obstacle.
    pub raised_obstacle: f64,
    pub raised_points: usize,
    /// Road pixels (of the matched image) with depth, of those whose ground lies within range.
    pub road_coverage: f64,
    pub matching_ms: f64,
    /// The σd the heights were judged by (the floor, or what the frame's ground showed) [px].
    pub sigma_px: Option<f64>,
}

pub fn score(scene: &StereoScene, method: &Method, truth: &GroundPlane) -> Result<StereoScore, SceneError> {
    let t0 = std::time::Instant::now();
    let cloud = scene.cloud(&method.matching)?;
    let matching_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mount = scene.nominal_mount();
    let noise = method
        .noise_px
        .map(|s| StereoNoise { fb_px_m: scene.camera.left.fx * scene.camera.baseline_m, disparity_sigma_px: s });
    // The heights of a peer's plane are judged by the noise its ground shows, as the default's
    // are: the rows then differ by the plane alone.
    let seen = |plane: &Result<GroundPlane, String>| match (plane, noise) {
        (Ok(g), Some(n)) => terrain_geometry::ground_tracker::disparity_sigma_of(&cloud, g, n.fb_px_m)
            .map(|(s, _)| StereoNoise {
                disparity_sigma_px: s.clamp(MIN_DISPARITY_SIGMA_PX, MAX_DISPARITY_SIGMA_PX),
                ..n
            })
            .or(noise),
        _ => noise,
    };
    let (plane, noise) = match method.plane {
        PlaneMethod::Ransac => {
            let p = GroundParams { expected_normal: mount.normal, noise, ..method.ground.clone() };
            let plane = GroundPlane::fit_ransac(&cloud, &p, 1000).map_err(|e| e.to_string());
            let n = seen(&plane);
            (plane, n)
        }
        PlaneMethod::VDisparity => {
            let d = scene.disparity(&method.matching)?;
            // The slope the mount's height gives (B·cos θ / h, cos θ ≈ 1), within a factor of
            // two: the same prior the Hough search starts from.
            let a = scene.camera.baseline_m / scene.mount.2;
            let plane = terrain_geometry::v_disparity::road_line(
                &d.values,
                d.width as usize,
                d.height as usize,
                (a / 2.0, 2.0 * a),
            )
            .and_then(|line| terrain_geometry::v_disparity::plane_of(&line, &d.camera(&scene.camera)))
            .ok_or_else(|| "no road line".to_string());
            let n = seen(&plane);
            (plane, n)
        }
        PlaneMethod::Hough => {
            let mut tracker = GroundTracker::new(method.ground.clone(), TrackerParams::default());
            match tracker.update(&cloud, &mount, noise) {
                Ok(e) => match e.problem() {
                    Some(why) => (Err(why.to_string()), e.noise),
                    None => (Ok(e.plane), e.noise),
                },
                Err(e) => (Err(e.to_string()), noise),
            }
        }
    };
    let sigma_px = noise.map(|n| n.disparity_sigma_px);
    let px = cloud.pixel.as_ref().expect("stereo clouds are organized");
    let block = (method.matching.downscale.max(1) * method.matching.downscale.max(1)) as f64;
    let road_pixels = scene.road_pixels_in_range(truth) as f64 / block;
    let truth_h: Vec<f64> = cloud.points.iter().map(|p| truth.height_of(&p.coords.cast::<f64>())).collect();
    let (mut road, mut road_ok, mut raised, mut raised_ok) = (0usize, 0usize, 0usize, 0usize);
    let labels: Vec<bool> = match &plane {
        Ok(g) => map_heights(&cloud, g, noise.as_ref(), CLEARANCE_M, NOISE_SIGMAS)
            .iter()
            .map(|&h| h as f64 > CLEARANCE_M)
            .collect(),
        // No plane: nothing is labelled; every point counts as failed both ways.
        Err(_) => vec![],
    };
    for i in 0..cloud.len() {
        let obstacle = labels.get(i).copied();
        if scene.class_of(px[i]) == 1 {
            road += 1;
            road_ok += (obstacle == Some(false)) as usize;
        }
        if truth_h[i] > RAISED_M && scene.class_of(px[i]) != 0 {
            raised += 1;
            raised_ok += (obstacle == Some(true)) as usize;
        }
    }
    let (angle_err_deg, height_err) = match &plane {
        Ok(g) => (g.angle_deg(truth), (g.height_m - truth.height_m).abs() / truth.height_m),
        Err(_) => (f64::NAN, f64::NAN),
    };
    Ok(StereoScore {
        scene: scene.name.into(),
        method: method.name.clone(),
        plane,
        angle_err_deg,
        height_err,
        truth_height_m: truth.height_m,
        road_traversable: road_ok as f64 / road.max(1) as f64,
        road_points: road,
        raised_obstacle: raised_ok as f64 / raised.max(1) as f64,
        raised_points: raised,
        road_coverage: road as f64 / road_pixels.max(1.0),
        matching_ms,
        sigma_px,
    })
}

/// Every method on every scene.
pub fn run(scenes: &[StereoScene], methods: &[Method]) -> Result<Vec<StereoScore>, SceneError> {
    let mut out = Vec::new();
    for scene in scenes {
        let truth = scene.truth_plane()?;
        for m in methods {
            out.push(score(scene, m, &truth)?);
        }
    }
    Ok(out)
}

/// The scores as a Markdown table.
pub fn table(scores: &[StereoScore]) -> String {
    let mut s = String::from(
        "| scene | method | plane (camera height; angle, height error) | road traversable | raised > 20 cm obstacle | road depth coverage | σd [px] | matching [ms] |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in scores {
        let plane = match &r.plane {
            Ok(g) => format!(
                "{:.2} m (truth {:.2}); {:.2}°, {:.1} %",
                g.height_m,
                r.truth_height_m,
                r.angle_err_deg,
                100.0 * r.height_err
            ),
            Err(why) => format!("none: {why}"),
        };
        s += &format!(
            "| {} | {} | {plane} | {:.1} % of {} | {:.1} % of {} | {:.1} % | {} | {:.0} |\n",
            r.scene,
            r.method,
            100.0 * r.road_traversable,
            r.road_points,
            100.0 * r.raised_obstacle,
            r.raised_points,
            100.0 * r.road_coverage,
            r.sigma_px.map_or("–".into(), |s| format!("{s:.2}")),
            r.matching_ms
        );
    }
    s
}
