//! Stereo ground: fits the ground plane to each stereo cloud by the 3D Hough transform,
//! starting from where the camera's mount (/tf: `~base_frame` → the cloud's frame) puts the
//! ground, and labels every point obstacle or traversable by its height above it, with a
//! threshold that widens where stereo's depth noise does (from the right camera_info's f·B).
//! A plane the mount disagrees with is never "OK": the status says WARN with both planes, and
//! the last good plane (or the mount's) labels the frame. No ground and nothing to stand in →
//! a WARN with the real reason, nothing labelled; malformed cloud → an ERROR; the node keeps
//! running either way.

use crate::report::{kv, LogOnChange, Reporter};
pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};
use terrain_geometry::ground::{effective_threshold_m, map_heights};
use terrain_geometry::ground_tracker::describe;
use terrain_geometry::{GroundParams, GroundTracker, Mount, PlaneSource, StereoNoise, TrackerParams};
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::{labelled_cloud_msg, points_from_msg, LABEL_OBSTACLE, LABEL_TRAVERSABLE};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::pcl_msgs::ModelCoefficients;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, PointCloud2};
use terrain_ros::msgs::tf2_msgs::TFMessage;
use terrain_ros::params::Params;
use terrain_ros::sense::{baseline_problem, frame_stamp_problem, projection_problem};
use terrain_ros::tf::TfBuffer;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

/// The name of its `/diagnostics` entry, one per input it judged (what `replay_bench` and the
/// main job count frames by).
pub const DIAGNOSTIC: &str = "terrain_nav: stereo ground";
/// Input: the stereo cloud in the camera's optical frame (remap to e.g. `/stereo/points2`).
pub const TOPIC_CLOUD: &str = "points2";
/// Input: the right camera's camera_info, for stereo's f·B (−P[3]) and so its depth noise.
pub const TOPIC_RIGHT_INFO: &str = "right/camera_info";

/// Right camera_infos kept by stamp (a second of a 10 Hz camera) for the clouds of their stamps.
const RECENT_RIGHT_INFOS: usize = 10;
/// Input: tf, for the camera's mount on the robot.
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_TF_STATIC: &str = "/tf_static";
/// x y z + `height` [m] + `label` (0 traversable, 1 obstacle), in the input's frame. `height` is
/// the height above the ground less the part of its stereo noise margin beyond
/// `~obstacle_height_m`, so the one threshold holds at every range (exact heights where the
/// noise is below the clearance, as near the camera).
pub const TOPIC_LABELLED: &str = "~labelled_cloud";
/// The plane a·x + b·y + c·z + d = 0 in the input's frame; (a, b, c) unit, pointing up.
pub const TOPIC_PLANE: &str = "~ground_plane";

#[derive(Debug, Clone, PartialEq)]
pub struct GroundNodeParams {
    pub ground: GroundParams,
    pub tracker: TrackerParams,
    /// The fallback orientation when tf has no mount [deg].
    pub camera_pitch_deg: f64,
    pub base_frame: String,
    pub base_height_m: f64,
    pub obstacle_height_m: f64,
    pub max_range_m: f64,
    pub disparity_noise_px: f64,
    pub noise_sigmas: f64,
}

impl GroundNodeParams {
    pub fn read(p: &mut Params) -> Self {
        let pitch = p.f64(
            "camera_pitch_deg",
            20.0,
            "only without a mount in tf: the camera's downward pitch, which sets the expected ground normal [deg]",
            (-30.0, 90.0),
        );
        let d = GroundParams::for_camera_pitch(pitch);
        let t = TrackerParams::default();
        let ground = GroundParams {
            max_tilt_deg: p.f64(
                "max_tilt_deg",
                d.max_tilt_deg,
                "ground may tilt this far from the expected normal [deg]",
                (1.0, 60.0),
            ),
            min_height_m: p.f64(
                "min_camera_height_m",
                d.min_height_m,
                "lowest plausible camera height above ground [m]",
                (0.0, 10.0),
            ),
            max_height_m: p.f64(
                "max_camera_height_m",
                d.max_height_m,
                "highest plausible camera height above ground [m]",
                (0.1, 20.0),
            ),
            voxel_m: p.f64("voxel_m", d.voxel_m as f64, "voxel grid leaf before Hough voting [m]", (0.005, 1.0)) as f32,
            inlier_band_m: p.f64(
                "inlier_band_m",
                d.inlier_band_m,
                "points this close to the plane support it; wider at range where stereo's depth noise is [m]",
                (0.002, 0.5),
            ),
            min_inlier_fraction: p.f64(
                "min_inlier_fraction",
                d.min_inlier_fraction,
                "support below this fraction of all points is no ground (0: off; real ground's share falls with range) [0..1]",
                (0.0, 1.0),
            ),
            max_below_ratio: p.f64(
                "max_below_ratio",
                d.max_below_ratio,
                "no ground where more points lie well under the plane than this times its support",
                (0.0, 100.0),
            ),
            ..d
        };
        let tracker = TrackerParams {
            max_mount_angle_deg: p.f64(
                "max_mount_angle_deg",
                t.max_mount_angle_deg,
                "a plane tilted further than this from the mount's ground is not believed (WARN) [deg]",
                (0.5, 45.0),
            ),
            max_mount_height_fraction: p.f64(
                "max_mount_height_fraction",
                t.max_mount_height_fraction,
                "nor one whose camera height is off the mount's by more than this share [0..1]",
                (0.01, 1.0),
            ),
            ..t
        };
        GroundNodeParams {
            ground,
            tracker,
            camera_pitch_deg: pitch,
            base_frame: p.string(
                "base_frame",
                "base_link",
                "the robot frame the mount is read from (/tf, → the cloud's frame): its x-y plane parallel to the ground",
            ),
            base_height_m: p.f64(
                "base_height_m",
                0.0,
                "height of ~base_frame's origin above the ground (0 for base_footprint, or a base_link on the ground) [m]",
                (-5.0, 5.0),
            ),
            obstacle_height_m: p.f64(
                "obstacle_height_m",
                0.04,
                "points higher than this above the ground are obstacles: the robot's clearance (paper: 4 cm, 15 cm in the field) [m]",
                (0.005, 2.0),
            ),
            max_range_m: p.f64("max_range_m", 15.0, "points farther than this are ignored [m]", (0.5, 200.0)),
            disparity_noise_px: p.f64(
                "disparity_noise_px",
                0.5,
                "the matcher's disparity noise σd until a frame's ground shows its own (with the right camera_info's f·B: the height noise z·|n·p|·σd/(f·B)) [px]",
                (0.0, 10.0),
            ),
            noise_sigmas: p.f64(
                "noise_sigmas",
                3.0,
                "a point is an obstacle only above this many σ of its height noise (and above ~obstacle_height_m)",
                (0.0, 10.0),
            ),
        }
    }
}

struct GroundNode {
    params: GroundNodeParams,
    tracker: GroundTracker,
    tf: TfBuffer,
    /// The last mount tf gave (a mount is rigid: a frame whose tf is late keeps it).
    mount: Option<Mount>,
    /// Each recent sound right camera_info's noise model, by stamp: a cloud uses its own, else
    /// the newest.
    noises: crate::stamp_sync::Recent<rosrust::Time, Option<StereoNoise>>,
    labelled: Box<dyn Publisher<PointCloud2>>,
    plane: Box<dyn Publisher<ModelCoefficients>>,
    reporter: Reporter,
    /// A stream of malformed clouds is logged once per kind of fault.
    malformed: LogOnChange,
    tf_faults: LogOnChange,
}

impl GroundNode {
    fn on_tf<B: Bus>(&mut self, bus: &B, msg: TFMessage, fixed: bool) {
        let jumps = self.tf.jumps_back;
        let errors = if fixed { self.tf.insert_static(&msg) } else { self.tf.insert_at(&msg, bus.now().seconds()) };
        if self.tf.jumps_back != jumps {
            // A bag played again: the last plane belongs to another time.
            self.tracker.reset();
        }
        for e in errors {
            self.tf_faults.log(bus, Level::Error, format!("ignoring {e}"));
        }
    }

    fn on_right_info<B: Bus>(&mut self, bus: &B, info: &CameraInfo) {
        match projection_problem(info).map(|p| format!("right camera_info: {p}")).or_else(|| baseline_problem(info)) {
            None => {
                let fb = -info.P[3];
                let noise = (self.params.disparity_noise_px > 0.0)
                    .then_some(StereoNoise { fb_px_m: fb, disparity_sigma_px: self.params.disparity_noise_px });
                self.noises.push(info.header.stamp, noise);
            }
            Some(why) => {
                // The noise model keeps the last sound f·B (or none): heights stay as they were.
                self.reporter.count("camera_infos_refused");
                self.tf_faults.log(bus, Level::Error, format!("ignoring {why}"));
            }
        }
    }

    /// The mount at this cloud's stamp, from tf; else the last one tf gave; else the parameter's.
    fn mount(&mut self, frame: &str, stamp: f64) -> (Mount, &'static str) {
        match self.tf.lookup(&self.params.base_frame, frame, stamp) {
            Ok(base_from_cam) => {
                let m = Mount::from_pose(&base_from_cam, self.params.base_height_m);
                self.mount = Some(m);
                (m, "tf")
            }
            Err(_) => match self.mount {
                Some(m) => (m, "tf"),
                None => (Mount::from_pitch(self.params.camera_pitch_deg), "camera_pitch_deg"),
            },
        }
    }

    fn on_cloud<B: Bus>(&mut self, bus: &B, msg: &PointCloud2) {
        let t0 = std::time::Instant::now();
        let (stamp, frame) = (msg.header.stamp, msg.header.frame_id.clone());
        // A cloud of no time has no mount in tf and would stamp its labels with none (#39).
        let decoded = match frame_stamp_problem(stamp) {
            Some(why) => Err(why),
            None => points_from_msg(msg).map_err(|e| e.to_string()),
        };
        let mut cloud = match decoded {
            Ok(c) => c,
            Err(e) => {
                self.reporter.count("clouds_refused");
                self.malformed.log(bus, Level::Error, format!("dropping malformed cloud: {e}"));
                self.reporter.report(
                    bus,
                    stamp,
                    &frame,
                    DiagnosticStatus::ERROR,
                    &format!("malformed cloud: {e}"),
                    vec![],
                );
                return;
            }
        };
        let r2 = (self.params.max_range_m * self.params.max_range_m) as f32;
        cloud.points.retain(|p| p.coords.norm_squared() <= r2);
        let (mount, mount_from) = self.mount(&frame, stamp.seconds());
        // The cloud's own camera_info (as image_geometry users pair them), else the latest sound one.
        let noise = self.noises.at_or_newest(stamp).copied().flatten();
        let estimate = match self.tracker.update(&cloud, &mount, noise) {
            Ok(e) => e,
            Err(e) => {
                self.reporter.report(
                    bus,
                    stamp,
                    &frame,
                    DiagnosticStatus::WARN,
                    &e.to_string(),
                    vec![kv("points", cloud.len()), kv("mount_from", mount_from)],
                );
                return;
            }
        };
        let ground = &estimate.plane;
        let clearance = self.params.obstacle_height_m;
        let noise = estimate.noise;
        let h = map_heights(&cloud, ground, noise.as_ref(), clearance, self.params.noise_sigmas);
        let threshold = clearance as f32;
        let labels: Vec<u8> =
            h.iter().map(|&v| if v > threshold { LABEL_OBSTACLE } else { LABEL_TRAVERSABLE }).collect();
        let obstacles = labels.iter().filter(|&&l| l == LABEL_OBSTACLE).count();
        let out = labelled_cloud_msg(&cloud, &h, &labels, msg.header.clone());
        let n = ground.normal;
        let coeff = ModelCoefficients {
            header: msg.header.clone(),
            values: vec![n.x as f32, n.y as f32, n.z as f32, ground.height_m as f32],
        };
        for e in [self.labelled.publish(out).err(), self.plane.publish(coeff).err()].into_iter().flatten() {
            bus.log(Level::Warn, &e.to_string());
        }
        // The threshold as it stands at 5 and 10 m straight ahead on this ground, for people.
        let threshold_at = |range_m: f64| {
            noise.as_ref().map_or(clearance, |noise| {
                let ahead = nalgebra::Vector3::new(0.0, 0.0, range_m);
                // The ground point range_m ahead: its ray's depth scaled onto the plane.
                let p = ahead - n * ground.height_of(&ahead);
                effective_threshold_m(&p, ground, noise, clearance, self.params.noise_sigmas)
            })
        };
        let share = 100.0 * obstacles as f64 / cloud.len().max(1) as f64;
        let (t5, t10) = (threshold_at(5.0), threshold_at(10.0));
        let (level, message) = match (&estimate.source, &estimate.rejected) {
            (_, Some(rejected)) if estimate.problem().is_none() => (
                DiagnosticStatus::WARN,
                format!(
                    "ground {} (no mount height to check it against: set ~base_frame's tf); {share:.0}% of {} points obstacle",
                    describe(rejected, &mount.normal),
                    cloud.len()
                ),
            ),
            (PlaneSource::LastGood(why) | PlaneSource::Mount(why), _) => (
                DiagnosticStatus::WARN,
                format!(
                    "{why}; labelled on the {} plane ({}); {share:.0}% of {} points obstacle",
                    if matches!(estimate.source, PlaneSource::Mount(_)) { "mount's" } else { "last good" },
                    describe(ground, &mount.normal),
                    cloud.len()
                ),
            ),
            _ => (
                DiagnosticStatus::OK,
                format!(
                    "ground {:.2} m below the camera, {share:.0}% of {} points obstacle (threshold {:.0} cm at 5 m, {:.0} cm at 10 m)",
                    ground.height_m,
                    cloud.len(),
                    100.0 * t5,
                    100.0 * t10
                ),
            ),
        };
        let source = match &estimate.source {
            PlaneSource::Fitted => "fitted",
            PlaneSource::Held => "held (same ground as the last frame)",
            PlaneSource::LastGood(_) => "last good",
            PlaneSource::Mount(_) => "mount",
        };
        let mut values = vec![
            kv("camera_height_m", format!("{:.3}", ground.height_m)),
            kv("normal", format!("{:.4} {:.4} {:.4}", n.x, n.y, n.z)),
            kv("plane_source", source),
            kv("mount_from", mount_from),
            kv("mount_tilt_deg", format!("{:.2}", ground.angle_to_deg(&mount.normal))),
            kv("inliers", ground.inliers),
            kv("used_prior", ground.used_prior),
            kv("obstacle_points", obstacles),
            kv("obstacle_threshold_5m_m", format!("{t5:.3}")),
            kv("obstacle_threshold_10m_m", format!("{t10:.3}")),
            kv(
                "noise_model",
                match &noise {
                    Some(n) => {
                        format!("f·B {:.1} px·m (right camera_info), σd {:.2} px", n.fb_px_m, n.disparity_sigma_px)
                    }
                    None => "none (no right camera_info)".into(),
                },
            ),
            kv("latency_ms", format!("{:.1}", t0.elapsed().as_secs_f64() * 1e3)),
        ];
        if let Some(m) = mount.height_m {
            values.push(kv("mount_height_m", format!("{m:.3}")));
        }
        if let Some(r) = &estimate.rejected {
            values.push(kv("rejected_plane", describe(r, &mount.normal)));
        }
        self.reporter.report(bus, stamp, &frame, level, &message, values);
    }
}

/// Wires the node to `bus`; keep the returned subscriptions alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: GroundNodeParams) -> Result<Vec<Subscription>, BusError> {
    let node = GroundNode {
        tracker: GroundTracker::new(params.ground.clone(), params.tracker),
        params,
        tf: TfBuffer::default(),
        mount: None,
        noises: crate::stamp_sync::Recent::new(RECENT_RIGHT_INFOS),
        labelled: bus.publisher(TOPIC_LABELLED, 2, false)?,
        plane: bus.publisher(TOPIC_PLANE, 2, false)?,
        reporter: Reporter::new(bus, DIAGNOSTIC)?,
        malformed: LogOnChange::default(),
        tf_faults: LogOnChange::default(),
    };
    let node = std::sync::Arc::new(std::sync::Mutex::new(node));
    let mut subs = Vec::new();
    for (topic, fixed) in [(TOPIC_TF, false), (TOPIC_TF_STATIC, true)] {
        let (n, b) = (node.clone(), bus.clone());
        subs.push(bus.subscribe(topic, 100, move |m: TFMessage| {
            crate::guard::call(&n, &b, "a tf message", |n| n.on_tf(&b, m, fixed))
        })?);
    }
    let (n, b) = (node.clone(), bus.clone());
    // Queue as many as it keeps: each cloud's own camera_info must still be here when it comes.
    subs.push(bus.subscribe(TOPIC_RIGHT_INFO, RECENT_RIGHT_INFOS, move |m: CameraInfo| {
        crate::guard::call(&n, &b, "a right camera_info", |n| n.on_right_info(&b, &m))
    })?);
    let (n, b) = (node, bus.clone());
    // Queue 5: a scheduling hiccup on a small computer must not drop a cloud (each one adds
    // to the map); a sustained overload still drops, oldest first.
    // Read in place: in one process the monitor reads the same cloud.
    let n2 = n.clone();
    subs.push(bus.subscribe_ref(TOPIC_CLOUD, 5, move |msg: &PointCloud2| {
        crate::guard::call(&n, &b, "a cloud", |n| n.on_cloud(&b, msg))
    })?);
    n2.lock().unwrap_or_else(|e| e.into_inner()).reporter.watch("clouds_skipped", subs.last().expect("just pushed"));
    Ok(subs)
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct StereoGround;

impl crate::node::Node for StereoGround {
    const NAME: &'static str = "stereo_ground";
    type Params = GroundNodeParams;
    fn read(p: &mut terrain_ros::params::Params) -> GroundNodeParams {
        GroundNodeParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: GroundNodeParams) -> Result<crate::node::Running<GroundNodeParams>, String> {
        use crate::node::Running;
        start(bus, params).map(Running::reacting).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_ros::msgs::sensor_msgs::{CameraInfo, PointField};
    use terrain_ros::msgs::std_msgs::String as RosString;
    use terrain_ros::MemoryBus;

    /// Optical frame, camera 1 m above level ground looking straight ahead (pitch 0): ground at
    /// y = 1; a 30 cm box 3 m ahead.
    fn scene() -> PointCloud2 {
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                pts.push([-1.5 + i as f32 * 0.05, 1.0, 1.0 + j as f32 * 0.1]);
            }
        }
        for i in 0..10 {
            for j in 0..10 {
                pts.push([-0.2 + i as f32 * 0.04, 1.0 - 0.3 + 0.0 * j as f32, 3.0 + j as f32 * 0.02]);
            }
        }
        let data = pts.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let f = |name: &str, offset| PointField { name: name.into(), offset, datatype: PointField::FLOAT32, count: 1 };
        PointCloud2 {
            header: terrain_ros::msgs::std_msgs::Header {
                stamp: rosrust::Time::from_nanos(1_000_000_000),
                ..Default::default()
            },
            height: 1,
            width: pts.len() as u32,
            point_step: 12,
            row_step: 12 * pts.len() as u32,
            fields: vec![f("x", 0), f("y", 4), f("z", 8)],
            data,
            ..Default::default()
        }
    }

    fn node(bus: &MemoryBus) -> Vec<Subscription> {
        let unset = std::collections::HashMap::from([(
            "camera_pitch_deg".to_string(),
            terrain_ros::params::ParamValue::Float(0.0),
        )]);
        let mut p = Params::new(&unset);
        let params = GroundNodeParams::read(&mut p);
        p.finish().unwrap();
        start(bus, params).unwrap()
    }

    #[test]
    fn labels_the_box_and_publishes_the_plane() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        bus.inject(TOPIC_CLOUD, scene());
        bus.inject(TOPIC_CLOUD, scene());
        bus.spin();
        let planes = bus.published::<ModelCoefficients>(TOPIC_PLANE);
        assert_eq!(planes.len(), 2);
        let v = &planes[1].values;
        assert!((v[1] + 1.0).abs() < 1e-3 && (v[3] - 1.0).abs() < 1e-3, "{v:?}");
        let clouds = bus.published::<PointCloud2>(TOPIC_LABELLED);
        let c = &clouds[0];
        let labels: Vec<u8> = c.data.chunks(c.point_step as usize).map(|p| p[16]).collect();
        assert_eq!(labels.iter().filter(|&&l| l == LABEL_OBSTACLE).count(), 100, "exactly the box's points");
        let status = bus.published::<RosString>(TOPIC_STATUS);
        assert!(status[0].data.starts_with("OK: ground 1.00 m below the camera"), "{status:?}");
    }

    #[test]
    fn no_ground_and_bad_clouds_are_reported_not_fatal() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        let mut nan = scene();
        nan.data = nan.data.chunks(4).flat_map(|_| f32::NAN.to_le_bytes()).collect();
        let mut truncated = scene();
        truncated.data.truncate(100);
        bus.inject(TOPIC_CLOUD, nan);
        bus.inject(TOPIC_CLOUD, truncated);
        bus.inject(TOPIC_CLOUD, scene());
        bus.spin();
        let status: Vec<String> = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        assert!(status[0].starts_with("WARN: no ground found: 0 points to fit"), "{status:?}");
        assert!(status[1].starts_with("ERROR: malformed cloud"), "{status:?}");
        assert!(status[2].starts_with("OK: ground"), "{status:?}");
        assert_eq!(bus.published::<PointCloud2>(TOPIC_LABELLED).len(), 1, "only the good cloud is labelled");
    }

    #[test]
    fn a_cloud_of_no_time_and_a_right_camera_of_no_baseline_are_refused() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        let mut info = CameraInfo { width: 640, height: 480, ..Default::default() };
        info.P = [500.0, 0.0, 320.0, -1e308, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        bus.inject(TOPIC_RIGHT_INFO, info);
        let mut zero = scene();
        zero.header.stamp = rosrust::Time::default();
        bus.inject(TOPIC_CLOUD, zero);
        bus.inject(TOPIC_CLOUD, scene());
        bus.spin();
        let status: Vec<String> = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        assert!(status[0].starts_with("ERROR: malformed cloud: stamped 0"), "{status:?}");
        assert!(
            status[1].starts_with("OK: ground")
                && status[1].ends_with("[since start: camera_infos_refused 1, clouds_refused 1]"),
            "{status:?}"
        );
        let labelled = bus.published::<PointCloud2>(TOPIC_LABELLED);
        assert_eq!(labelled.len(), 1);
        assert_eq!(labelled[0].header.stamp, scene().header.stamp, "the labels keep the cloud's stamp");
        assert!(bus.logs().iter().any(|(_, l)| l.contains("no plausible baseline")), "{:?}", bus.logs());
    }

    /// tf with the camera 1 m up on `base_link`, its optical frame pitched down `pitch_deg`.
    fn mount_tf(pitch_deg: f64, height_m: f64) -> TFMessage {
        use terrain_ros::msgs::geometry_msgs::TransformStamped;
        let optical = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.0, pitch_deg.to_radians(), 0.0)
            * nalgebra::UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(optical));
        let mut t = TransformStamped::default();
        t.header.frame_id = "base_link".into();
        t.child_frame_id = "cam".into();
        t.transform.translation.z = height_m;
        let c = q.coords;
        (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w) =
            (c.x, c.y, c.z, c.w);
        TFMessage { transforms: vec![t] }
    }

    fn in_frame(mut c: PointCloud2, frame: &str) -> PointCloud2 {
        c.header.frame_id = frame.into();
        c
    }

    #[test]
    fn the_mount_in_tf_is_the_prior_and_a_plane_it_disagrees_with_is_a_warning() {
        // No camera_pitch_deg: the default (20°) is only the fallback; tf says the camera is
        // level and 1 m up, which the scene agrees with.
        let bus = MemoryBus::new();
        let unset = std::collections::HashMap::new();
        let mut p = Params::new(&unset);
        let params = GroundNodeParams::read(&mut p);
        p.finish().unwrap();
        let _s = start(&bus, params).unwrap();
        bus.inject(TOPIC_TF_STATIC, mount_tf(0.0, 1.0));
        bus.inject(TOPIC_CLOUD, in_frame(scene(), "cam"));
        bus.spin();
        let status: Vec<String> = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        assert!(status[0].starts_with("OK: ground 1.00 m below the camera"), "{status:?}");
        // tf now says 1.5 m up: the 1.00 m ground is 33% off, so WARN with both, and the frame
        // labelled on the last good plane.
        bus.inject(TOPIC_TF_STATIC, mount_tf(0.0, 1.5));
        bus.inject(TOPIC_CLOUD, in_frame(scene(), "cam"));
        bus.spin();
        let status: Vec<String> = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        assert!(
            status[1]
                .starts_with("WARN: fitted plane not believed: 1.00 m below the camera where the mount says 1.50 m"),
            "{status:?}"
        );
        assert!(status[1].contains("labelled on the last good plane (1.00 m below"), "{status:?}");
        assert_eq!(bus.published::<PointCloud2>(TOPIC_LABELLED).len(), 2);
    }

    #[test]
    fn each_cloud_takes_the_noise_model_of_its_own_right_camera_info() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        let info = |stamp_s: i64, fb: f64| {
            let mut info = CameraInfo { width: 640, height: 480, ..Default::default() };
            info.header.stamp = rosrust::Time::from_nanos(stamp_s * 1_000_000_000);
            info.P = [500.0, 0.0, 320.0, -fb, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0];
            info
        };
        // The cloud's own camera_info (stamp 1 s), then the next frame's, another head's f·B,
        // before the cloud comes; then a cloud whose own never comes.
        bus.inject(TOPIC_RIGHT_INFO, info(1, 50.0));
        bus.inject(TOPIC_RIGHT_INFO, info(2, 500.0));
        bus.inject(TOPIC_CLOUD, scene());
        let mut late = scene();
        late.header.stamp = rosrust::Time::from_nanos(3_000_000_000);
        bus.inject(TOPIC_CLOUD, late);
        bus.spin();
        let diag = bus.published::<terrain_ros::msgs::diagnostic_msgs::DiagnosticArray>(TOPIC_DIAGNOSTICS);
        let model: Vec<String> = diag
            .iter()
            .filter_map(|d| d.status[0].values.iter().find(|kv| kv.key == "noise_model").map(|kv| kv.value.clone()))
            .collect();
        assert_eq!(model.len(), 2, "{model:?}");
        assert!(model[0].starts_with("f·B 50.0 px·m"), "the cloud of 1 s uses the camera_info of 1 s: {model:?}");
        assert!(model[1].starts_with("f·B 500.0 px·m"), "a cloud with none of its own, the latest: {model:?}");
    }

    #[test]
    fn the_threshold_widens_with_stereo_noise_at_range() {
        // The same scene with and without a right camera_info (f·B = 50 px·m, a short, coarse
        // stereo head), its ground given the height noise such a head has (σd = 0.5 px: σh =
        // z·h·σd/(f·B), 5 cm at 5 m): far out the ground rises within its noise, above the 4 cm
        // clearance, and is no obstacle only once the noise model knows it.
        let noisy = |with_info: bool| {
            let bus = MemoryBus::new();
            let _s = node(&bus);
            if with_info {
                let mut info = CameraInfo { width: 640, height: 480, ..Default::default() };
                info.P = [500.0, 0.0, 320.0, -50.0, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0];
                bus.inject(TOPIC_RIGHT_INFO, info);
            }
            let mut c = scene();
            let mut data = c.data.clone();
            let mut seed = 0x2545_f491_4f6c_dd1du64;
            let mut gauss = || {
                // The sum of four uniforms, scaled to unit variance: near enough a normal.
                (0..4)
                    .map(|_| {
                        seed ^= seed << 13;
                        seed ^= seed >> 7;
                        seed ^= seed << 17;
                        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
                    })
                    .sum::<f64>()
                    * 3f64.sqrt()
            };
            for (i, p) in c.data.chunks(12).enumerate() {
                let z = f32::from_le_bytes(p[8..12].try_into().unwrap());
                let y = f32::from_le_bytes(p[4..8].try_into().unwrap());
                if (y - 1.0).abs() < 1e-6 {
                    let sigma_h = z as f64 * 1.0 * 0.5 / 50.0;
                    data[i * 12 + 4..i * 12 + 8].copy_from_slice(&(y - (sigma_h * gauss()) as f32).to_le_bytes());
                }
            }
            c.data = data;
            bus.inject(TOPIC_CLOUD, c);
            bus.spin();
            let c = &bus.published::<PointCloud2>(TOPIC_LABELLED)[0];
            let status = bus.published::<RosString>(TOPIC_STATUS)[0].data.clone();
            let diag = bus.published::<terrain_ros::msgs::diagnostic_msgs::DiagnosticArray>(TOPIC_DIAGNOSTICS);
            let noise = diag[0].status[0].values.iter().find(|kv| kv.key == "noise_model").map(|kv| kv.value.clone());
            (c.data.chunks(c.point_step as usize).filter(|p| p[16] == LABEL_OBSTACLE).count(), status, noise)
        };
        let (without, status, _) = noisy(false);
        assert!(without >= 100 + 300, "the far ground counts as raised without a noise model: {without}; {status}");
        let (with, status, noise) = noisy(true);
        // Of the ground's 3600 points, those nearest the camera (σh ≈ 1 cm, against the 4 cm
        // clearance) still poke out now and then: 1 % at most.
        assert!(
            (100..=136).contains(&with),
            "the box, and hardly any ground, with one: {with} (without: {without}); {status}"
        );
        // σd read off the ground: the 0.5 px it was given, near enough.
        let noise = noise.unwrap();
        let sigma: f64 = noise.split("σd ").nth(1).unwrap().trim_end_matches(" px").parse().unwrap();
        assert!((0.4..0.6).contains(&sigma), "{noise}");
        assert!(status.contains("cm at 5 m") && status.contains("cm at 10 m"), "{status}");
    }
}
