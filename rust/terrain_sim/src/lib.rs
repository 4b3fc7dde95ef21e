//! Deterministic stereo scene simulator.
//!
//! A robot drives along a gravel path through synthetic off-road terrain (see [`scene`]) carrying
//! a rectified stereo camera. [`simulate`] writes a ROS bag with what the robot's sensors would
//! publish (left/right `sensor_msgs/Image` + `CameraInfo`, `/tf`, `nav_msgs/Odometry`) and, beside
//! it, the ground truth of every pixel (class, height above ground, depth) and a top-down truth map.
//! The same seed and config always give the same bytes.

pub mod render;
mod rng;
pub mod rosmsg;
pub mod scene;
pub mod teacher_strokes;
mod texture;
pub mod truth;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use scene::Scene;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use terrain_bag::{BagWriter, Time};
use terrain_core::{PinholeCamera, StereoCamera};

/// Bumped whenever the same config would render different bytes; recorded in the truth's
/// `scene.json` so that stale generated samples are regenerated.
pub const GENERATOR: &str = "terrain_sim 2";

/// Frame names the bag uses (REP 105: odom → base_link; optical frames per REP 103).
pub mod frames {
    pub const ODOM: &str = "odom";
    pub const BASE: &str = "base_link";
    pub const CAMERA: &str = "camera_link";
    pub const LEFT_OPTICAL: &str = "camera_left_optical";
    pub const RIGHT_OPTICAL: &str = "camera_right_optical";
}

/// Topics the bag uses; `stereo_image_proc` runs in the `/stereo` namespace.
pub mod topics {
    pub const LEFT_IMAGE: &str = "/stereo/left/image_raw";
    pub const LEFT_INFO: &str = "/stereo/left/camera_info";
    pub const RIGHT_IMAGE: &str = "/stereo/right/image_raw";
    pub const RIGHT_INFO: &str = "/stereo/right/camera_info";
    pub const TF: &str = "/tf";
    pub const ODOM: &str = "/odom";
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SimConfig {
    pub seed: u64,
    pub duration_s: f64,
    pub rate_hz: f64,
    pub width: u32,
    pub height: u32,
    /// Focal length [px] (square pixels).
    pub focal_px: f64,
    pub baseline_m: f64,
    /// Camera height above base_link (on the ground) [m] and its downward pitch [deg].
    pub camera_height_m: f64,
    pub camera_pitch_deg: f64,
    /// Forward speed [m/s].
    pub speed_mps: f64,
    /// Tilt of the ground plane in the odom frame: roll then pitch [deg].
    pub ground_roll_deg: f64,
    pub ground_pitch_deg: f64,
    /// Bag start time [s since epoch].
    pub start_time_s: f64,
    /// Top-down truth map resolution [m/cell].
    pub map_resolution_m: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 7,
            duration_s: 20.0,
            rate_hz: 10.0,
            width: 640,
            height: 480,
            focal_px: 525.0,
            baseline_m: 0.12,
            camera_height_m: 1.0,
            camera_pitch_deg: 20.0,
            speed_mps: 0.5,
            ground_roll_deg: 1.0,
            ground_pitch_deg: 2.0,
            start_time_s: 1_700_000_000.0,
            map_resolution_m: 0.05,
        }
    }
}

impl SimConfig {
    pub fn stereo(&self) -> StereoCamera {
        StereoCamera {
            left: PinholeCamera {
                width: self.width,
                height: self.height,
                fx: self.focal_px,
                fy: self.focal_px,
                cx: (self.width as f64 - 1.0) / 2.0,
                cy: (self.height as f64 - 1.0) / 2.0,
            },
            baseline_m: self.baseline_m,
        }
    }
    pub fn frame_count(&self) -> usize {
        (self.duration_s * self.rate_hz).round() as usize + 1
    }
    /// Odom (world) from ground frame G: the tilt of the terrain.
    pub fn odom_from_ground(&self) -> Isometry3<f64> {
        let r =
            Rotation3::from_euler_angles(self.ground_roll_deg.to_radians(), self.ground_pitch_deg.to_radians(), 0.0);
        Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_rotation_matrix(&r))
    }
    pub fn base_from_camera(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.1, 0.0, self.camera_height_m),
            UnitQuaternion::from_euler_angles(0.0, self.camera_pitch_deg.to_radians(), 0.0),
        )
    }
    /// camera_link (x forward, z up) from an optical frame (z forward, x right, y down), with the
    /// right camera `baseline_m` to the right of the left one.
    pub fn camera_from_optical(&self, right: bool) -> Isometry3<f64> {
        let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        let y = if right { -self.baseline_m } else { 0.0 };
        Isometry3::from_parts(Translation3::new(0.0, y, 0.0), r)
    }
}

/// The robot's pose at time `t` [s], in the ground frame G: along the path, with a little
/// suspension pitch and roll so the camera's view of the plane is not constant.
pub fn ground_from_base(scene: &Scene, cfg: &SimConfig, t: f64) -> Isometry3<f64> {
    let x = cfg.speed_mps * t;
    let y = scene.path_center_y(x);
    let yaw = scene.path_heading(x);
    let pitch = 0.4f64.to_radians() * (std::f64::consts::TAU * t / 1.3).sin();
    let roll = 0.3f64.to_radians() * (std::f64::consts::TAU * t / 1.7).sin();
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw) * UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
    Isometry3::from_parts(Translation3::new(x, y, 0.0), rot)
}

/// Where a simulation run put its files.
#[derive(Debug, Clone)]
pub struct SimOutput {
    pub bag: PathBuf,
    pub truth_dir: PathBuf,
    pub frames: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Bag(#[from] terrain_bag::BagError),
    #[error("writing truth: {0}")]
    Io(#[from] std::io::Error),
    #[error("config: {0}")]
    Config(String),
}

/// Renders every frame and writes `<out_dir>/<name>.bag` and `<out_dir>/<name>_truth/`.
/// `progress(done, total)` is called after each frame. Output appears atomically: the bag and the
/// truth folder are written under temporary names and renamed when complete.
pub fn simulate(
    cfg: &SimConfig,
    out_dir: &Path,
    name: &str,
    mut progress: impl FnMut(usize, usize),
) -> Result<SimOutput, SimError> {
    if !(cfg.rate_hz > 0.0 && cfg.duration_s > 0.0 && cfg.width >= 16 && cfg.height >= 16 && cfg.baseline_m > 0.0) {
        return Err(SimError::Config(format!("invalid simulation config {cfg:?}")));
    }
    std::fs::create_dir_all(out_dir)?;
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let stereo = cfg.stereo();
    let n = cfg.frame_count();
    let mut truth = truth::TruthWriter::create(out_dir, name)?;
    let mut bag = BagWriter::create(out_dir.join(format!("{name}.bag")))?;
    let (img, info, tf, odom) = (
        rosmsg::spec("sensor_msgs/Image"),
        rosmsg::spec("sensor_msgs/CameraInfo"),
        rosmsg::spec("tf2_msgs/TFMessage"),
        rosmsg::spec("nav_msgs/Odometry"),
    );
    let c_limg = bag.add_connection(topics::LEFT_IMAGE, &img, false);
    let c_linfo = bag.add_connection(topics::LEFT_INFO, &info, false);
    let c_rimg = bag.add_connection(topics::RIGHT_IMAGE, &img, false);
    let c_rinfo = bag.add_connection(topics::RIGHT_INFO, &info, false);
    let c_tf = bag.add_connection(topics::TF, &tf, false);
    let c_odom = bag.add_connection(topics::ODOM, &odom, false);

    let odom_from_g = cfg.odom_from_ground();
    let base_from_cam = cfg.base_from_camera();
    let (cam_from_left, cam_from_right) = (cfg.camera_from_optical(false), cfg.camera_from_optical(true));
    let dt = 1.0 / cfg.rate_hz;
    for i in 0..n {
        let t = i as f64 * dt;
        let stamp = Time::from_secs_f64(cfg.start_time_s + t);
        let g_from_base = ground_from_base(&scene, cfg, t);
        let g_from_left = g_from_base * base_from_cam * cam_from_left;
        let g_from_right = g_from_base * base_from_cam * cam_from_right;
        let (left, right) = rayon::join(
            || render::render(&scene, &stereo.left, &g_from_left, cfg.seed),
            || render::render(&scene, &stereo.left, &g_from_right, cfg.seed),
        );
        let seq = i as u32;
        let odom_from_base = odom_from_g * g_from_base;
        // Velocities by central difference, in base_link.
        let (before, after) = (ground_from_base(&scene, cfg, t - 0.01), ground_from_base(&scene, cfg, t + 0.01));
        let delta = before.inverse() * after;
        let linear = delta.translation.vector / 0.02;
        let angular = delta.rotation.scaled_axis() / 0.02;

        let tfs = [
            rosmsg::Tf { parent: frames::ODOM, child: frames::BASE, parent_from_child: odom_from_base },
            rosmsg::Tf { parent: frames::BASE, child: frames::CAMERA, parent_from_child: base_from_cam },
            rosmsg::Tf { parent: frames::CAMERA, child: frames::LEFT_OPTICAL, parent_from_child: cam_from_left },
            rosmsg::Tf { parent: frames::CAMERA, child: frames::RIGHT_OPTICAL, parent_from_child: cam_from_right },
        ];
        bag.write(c_tf, stamp, &rosmsg::tf_message(stamp, &tfs))?;
        bag.write(
            c_odom,
            stamp,
            &rosmsg::odometry(seq, stamp, frames::ODOM, frames::BASE, &odom_from_base, linear, angular),
        )?;
        // Left and right carry the same stamp, as a hardware-synchronised stereo camera does
        // (stereo_image_proc pairs them by exact time). Both carry the left optical frame: ROS's
        // StereoCameraModel requires it, the right camera's offset lives in its P matrix.
        bag.write(
            c_limg,
            stamp,
            &rosmsg::image_rgb8(seq, stamp, frames::LEFT_OPTICAL, cfg.width, cfg.height, &left.rgb),
        )?;
        bag.write(c_linfo, stamp, &rosmsg::camera_info(seq, stamp, frames::LEFT_OPTICAL, &stereo, false))?;
        bag.write(
            c_rimg,
            stamp,
            &rosmsg::image_rgb8(seq, stamp, frames::LEFT_OPTICAL, cfg.width, cfg.height, &right.rgb),
        )?;
        bag.write(c_rinfo, stamp, &rosmsg::camera_info(seq, stamp, frames::LEFT_OPTICAL, &stereo, true))?;
        truth.frame(i, stamp, &(odom_from_g * g_from_left), &left)?;
        progress(i + 1, n);
    }
    let bag_path = bag.finish()?;
    let truth_dir = truth.finish(&scene, cfg)?;
    Ok(SimOutput { bag: bag_path, truth_dir, frames: n })
}

/// Height-above-ground of the plane's normal in odom: the ground plane's unit normal [odom].
pub fn ground_normal_odom(cfg: &SimConfig) -> Vector3<f64> {
    cfg.odom_from_ground().rotation * Vector3::z()
}
