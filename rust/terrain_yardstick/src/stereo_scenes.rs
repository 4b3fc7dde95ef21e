//! The geometry yardstick on real stereo pairs: each pair with its calibration, the drivable
//! polygons drawn for the classifier's yardstick (`data/real_terrain/`), and a nominal mount (what
//! a robot's URDF would say: pitch and roll to 5°, height to 10 cm). Truth is derived, not
//! measured: the ground plane is a trimmed least-squares fit to the densest matcher's points
//! inside the drivable polygon, which the system under test never sees; a point's true height
//! is its height above that plane. What is scored is what the robot acts on: the plane found
//! from the whole cloud with only the mount and the calibration to go on, the share of road
//! points labelled traversable, the share of points more than 20 cm up labelled obstacle, and
//! the road's depth coverage.

use crate::polygon_truth::Truth;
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
    /// Measured depth per left pixel [m] (0: none), where the scene has it (LiDAR): the truth
    /// plane and heights then come from it, and depth error is scored against it.
    pub depth_truth: Option<Vec<f32>>,
    /// How the pair was made, for the report.
    pub source: &'static str,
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
        depth_truth: None,
        source: "real pair",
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
        depth_truth: None,
        source: "real pair",
    });
    scenes.push(orfd_track(data)?);
    Ok(scenes)
}

/// The baseline of the stereo head the ORFD track's right view is made for [m]: a mid-size
/// outdoor head (ZED 2: 0.12 m, MultiSense S21: 0.21 m, Bumblebee XB3: 0.24 m).
pub const ORFD_BASELINE_M: f64 = 0.2;

/// ORFD's dirt track (MIT): the real left image (the yardstick's 2×-halved frame) and its
/// LiDAR depth (halved the same way), with the right view a camera `ORFD_BASELINE_M` to the
/// right would see, made from that depth ([`synthesize_right`]). Real texture (dirt, grass,
/// trees) and real geometry with measured truth; only the right view's photometry is made.
fn orfd_track(data: &Path) -> Result<StereoScene, SceneError> {
    let dir = data.join("real_terrain/orfd_dirt_track");
    let img = image::open(dir.join("1623721491895.png")).map_err(err)?.into_rgb8();
    let (w, h) = img.dimensions();
    let left_rgb = img.into_raw();
    let depth16 = image::open(dir.join("lidar/1623721491895_depth.png")).map_err(err)?.into_luma16();
    if depth16.dimensions() != (2 * w, 2 * h) {
        return Err(err(format!("ORFD depth is {:?}, the frame {w}x{h} halved", depth16.dimensions())));
    }
    // Halved as the frame was: the mean of a 2×2 block's measured depths, where at least three
    // of the four have one and they agree within 5 % (no average across an edge).
    let (dw, raw) = (2 * w as usize, depth16.into_raw());
    let depth: Vec<f32> = (0..(w * h) as usize)
        .map(|i| {
            let (u, v) = (i % w as usize, i / w as usize);
            let block: Vec<f32> = [(0, 0), (1, 0), (0, 1), (1, 1)]
                .iter()
                .map(|&(du, dv)| raw[(2 * v + dv) * dw + 2 * u + du] as f32 / 256.0)
                .filter(|&z| z > 0.0)
                .collect();
            let (lo, hi) = block.iter().fold((f32::MAX, 0.0f32), |(a, b), &z| (a.min(z), b.max(z)));
            if block.len() >= 3 && hi <= 1.05 * lo {
                block.iter().sum::<f32>() / block.len() as f32
            } else {
                0.0
            }
        })
        .collect();
    let calib = std::fs::read_to_string(dir.join("lidar/1623721491895_calib.txt")).map_err(err)?;
    let k: Vec<f64> = calib
        .lines()
        .find_map(|l| l.strip_prefix("cam_K:"))
        .ok_or_else(|| err("ORFD calib: no cam_K line"))?
        .split_whitespace()
        .map(|x| x.parse().map_err(err))
        .collect::<Result<_, _>>()?;
    if k.len() != 9 {
        return Err(err(format!("ORFD calib: cam_K has {} numbers", k.len())));
    }
    // The halved image's camera: focal lengths / 2, pixel centres (c + ½)/2 − ½.
    let camera = StereoCamera {
        left: PinholeCamera {
            width: w,
            height: h,
            fx: k[0] / 2.0,
            fy: k[4] / 2.0,
            cx: (k[2] + 0.5) / 2.0 - 0.5,
            cy: (k[5] + 0.5) / 2.0 - 0.5,
        },
        baseline_m: ORFD_BASELINE_M,
    };
    let right_rgb = synthesize_right(&left_rgb, &depth, w as usize, h as usize, camera.left.fx * camera.baseline_m);
    let mut scene = StereoScene {
        name: "orfd_track",
        left_grey: grey(&left_rgb),
        right_grey: grey(&right_rgb),
        left_rgb,
        right_rgb,
        camera,
        truth: truth_mask(&dir.join("1623721491895.truth"), w, h)?,
        mount: (0.0, 0.0, 0.0),
        max_range_m: 15.0,
        num_disparities: 64,
        depth_truth: Some(depth),
        source: "real left image and LiDAR depth, right view made from them",
    };
    // ORFD gives no mount: the nominal one is the LiDAR plane rounded as a URDF would give it
    // (pitch and roll to 5°, height to 10 cm).
    let t = scene.truth_plane()?;
    let pitch = (-t.normal.z).atan2(-t.normal.y).to_degrees();
    let roll = t.normal.x.asin().to_degrees();
    let round = |x: f64, step: f64| (x / step).round() * step;
    scene.mount = (round(pitch, 5.0), round(-roll, 5.0), round(t.height_m, 0.1));
    Ok(scene)
}

/// The right view of a rectified pair from the left image and its depth: each left pixel moves
/// left by its disparity f·B / z (none: at infinity), surfaces between neighbours whose
/// disparities differ by less than a pixel are drawn by linear interpolation at the right
/// image's pixel centres, the nearest surface wins where several land, and what the left camera
/// could not see (disocclusions) takes the farther neighbour's colour.
pub fn synthesize_right(left_rgb: &[u8], depth_m: &[f32], w: usize, h: usize, fb_px_m: f64) -> Vec<u8> {
    let mut out = vec![0u8; w * h * 3];
    for v in 0..h {
        let d: Vec<f64> =
            (0..w).map(|u| depth_m[v * w + u]).map(|z| if z > 0.0 { fb_px_m / z as f64 } else { 0.0 }).collect();
        let px = |u: usize, c: usize| left_rgb[(v * w + u) * 3 + c] as f64;
        let mut best = vec![f64::NEG_INFINITY; w];
        let row = &mut out[v * w * 3..(v + 1) * w * 3];
        for u in 0..w - 1 {
            if (d[u] - d[u + 1]).abs() >= 1.0 {
                continue;
            }
            let (xa, xb) = (u as f64 - d[u], u as f64 + 1.0 - d[u + 1]);
            if xb <= xa {
                continue;
            }
            let (lo, hi) = (xa.ceil().max(0.0) as i64, xb.floor().min(w as f64 - 1.0) as i64);
            for x in lo..=hi {
                let t = (x as f64 - xa) / (xb - xa);
                let disp = d[u] + t * (d[u + 1] - d[u]);
                if disp > best[x as usize] {
                    best[x as usize] = disp;
                    for c in 0..3 {
                        row[x as usize * 3 + c] = (px(u, c) * (1.0 - t) + px(u + 1, c) * t).round() as u8;
                    }
                }
            }
        }
        // Holes: the neighbour farther away (smaller disparity) of the two nearest drawn.
        let drawn: Vec<bool> = best.iter().map(|b| b.is_finite()).collect();
        for x in 0..w {
            if drawn[x] {
                continue;
            }
            let before = (0..x).rev().find(|&k| drawn[k]);
            let after = (x + 1..w).find(|&k| drawn[k]);
            let from = match (before, after) {
                (Some(a), Some(b)) => Some(if best[a] <= best[b] { a } else { b }),
                (a, b) => a.or(b),
            };
            if let Some(k) = from {
                for c in 0..3 {
                    row[x * 3 + c] = row[k * 3 + c];
                }
            }
        }
    }
    out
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

    /// The measured depth as points (within range), organized as the left image.
    fn truth_cloud(&self) -> PointCloud {
        let c = &self.camera.left;
        let depth = self.depth_truth.as_deref().unwrap_or(&[]);
        let (mut points, mut pixel) = (Vec::new(), Vec::new());
        for (i, &z) in depth.iter().enumerate() {
            let (u, v) = ((i as u32) % c.width, (i as u32) / c.width);
            if z > 0.0 && z as f64 <= self.max_range_m {
                points.push(terrain_core::Point3f::from((c.ray(u as f64, v as f64) * z as f64).cast::<f32>()));
                pixel.push((u, v));
            }
        }
        PointCloud { organized: Some((c.width, c.height)), pixel: Some(pixel), points, ..Default::default() }
    }

    fn class_of(&self, pixel: (u32, u32)) -> u8 {
        self.truth[(pixel.1 * self.camera.left.width + pixel.0) as usize]
    }

    /// The truth plane: a trimmed least-squares fit to the full-size semi-global matcher's
    /// points in the drivable polygons (the densest depth there is of the road).
    pub fn truth_plane(&self) -> Result<GroundPlane, SceneError> {
        let cloud = match &self.depth_truth {
            Some(_) => self.truth_cloud(),
            None => {
                let dense =
                    SgbmParams { block_matching: false, block_size: 5, uniqueness_ratio: 5, ..SgbmParams::default() };
                self.cloud(&dense)?
            }
        };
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
    /// Against measured depth, where the scene has it: the median relative depth error of the
    /// road points, and the share of them more than 5 % off.
    pub road_depth_err: Option<(f64, f64)>,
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
    // A point's true height: of the measured point at its pixel where the scene has depth
    // (no measurement there: not scored as raised), else its own above the truth plane.
    let c = &scene.camera.left;
    let measured = |i: usize| -> Option<Vector3<f64>> {
        let depth = scene.depth_truth.as_ref()?;
        let (u, v) = px[i];
        let z = depth[(v * c.width + u) as usize];
        (z > 0.0).then(|| c.ray(u as f64, v as f64) * z as f64)
    };
    let truth_h: Vec<f64> = (0..cloud.len())
        .map(|i| match (&scene.depth_truth, measured(i)) {
            (Some(_), Some(p)) => truth.height_of(&p),
            (Some(_), None) => f64::NAN,
            (None, _) => truth.height_of(&cloud.points[i].coords.cast::<f64>()),
        })
        .collect();
    let mut depth_errs: Vec<f64> = (0..cloud.len())
        .filter(|&i| scene.class_of(px[i]) == 1)
        .filter_map(|i| measured(i).map(|p| ((cloud.points[i].z as f64 - p.z) / p.z).abs()))
        .collect();
    let road_depth_err = (!depth_errs.is_empty()).then(|| {
        let n = depth_errs.len();
        let gross = depth_errs.iter().filter(|&&e| e > 0.05).count() as f64 / n as f64;
        let (_, median, _) = depth_errs.select_nth_unstable_by(n / 2, f64::total_cmp);
        (*median, gross)
    });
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
        road_depth_err,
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
        "| scene | method | plane (camera height; angle, height error) | road traversable | raised > 20 cm obstacle | road depth coverage | road depth error (median; > 5 %) | σd [px] | matching [ms] |\n|---|---|---|---|---|---|---|---|---|\n",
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
            "| {} | {} | {plane} | {:.1} % of {} | {:.1} % of {} | {:.1} % | {} | {} | {:.0} |\n",
            r.scene,
            r.method,
            100.0 * r.road_traversable,
            r.road_points,
            100.0 * r.raised_obstacle,
            r.raised_points,
            100.0 * r.road_coverage,
            r.road_depth_err.map_or("–".into(), |(m, g)| format!("{:.1} %; {:.1} %", 100.0 * m, 100.0 * g)),
            r.sigma_px.map_or("–".into(), |s| format!("{s:.2}")),
            r.matching_ms
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_made_right_view_is_the_left_shifted_by_each_surfaces_disparity() {
        // A wall at 10 m (f·B = 40: 4 px) behind a post at 2 m (20 px) over columns 30..40;
        // columns carry their index as grey, so what lands where can be read off.
        let (w, h) = (80usize, 2usize);
        let left: Vec<u8> = (0..w * h).flat_map(|i| [(i % w) as u8; 3]).collect();
        let depth: Vec<f32> = (0..w * h).map(|i| if (30..40).contains(&(i % w)) { 2.0 } else { 10.0 }).collect();
        let right = synthesize_right(&left, &depth, w, h, 40.0);
        let at = |x: usize| right[x * 3];
        // The wall: right column x shows left column x + 4.
        assert_eq!((at(0), at(20), at(70)), (4, 24, 74));
        // The post: left columns 30..39 land on right columns 10..19, over the wall.
        assert_eq!((at(10), at(15), at(19)), (30, 35, 39));
        // Beside it the wall shows: right columns 20..25 are left 24..29; 26..35 are wall the
        // left camera saw only behind the post, filled with the wall's colour beside the hole.
        assert!((20..26).all(|x| at(x) as usize == x + 4));
        assert!((26..36).all(|x| at(x) == 29), "{:?}", (20..36).map(at).collect::<Vec<_>>());
    }
}
