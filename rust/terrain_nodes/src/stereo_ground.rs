//! Stereo ground: fits the ground plane to each stereo cloud by the 3D Hough transform (the
//! previous frame's plane as prior), labels every point obstacle or traversable by its height
//! above it, and publishes the labelled cloud and the plane. No ground → a WARN, nothing
//! labelled; malformed cloud → an ERROR; the node keeps running either way.

use crate::report::{kv, LogOnChange, Reporter};
pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};
use terrain_geometry::ground::{heights, label, HeightLabel};
use terrain_geometry::{GroundParams, GroundPlane};
use terrain_ros::convert::{labelled_cloud_msg, points_from_msg, LABEL_OBSTACLE, LABEL_TRAVERSABLE};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::pcl_msgs::ModelCoefficients;
use terrain_ros::msgs::sensor_msgs::PointCloud2;
use terrain_ros::params::Params;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

/// The name of its `/diagnostics` entry, one per input it judged (what `replay_bench` and the
/// main job count frames by).
pub const DIAGNOSTIC: &str = "terrain_nav: stereo ground";
/// Input: the stereo cloud in the camera's optical frame (remap to e.g. `/stereo/points2`).
pub const TOPIC_CLOUD: &str = "points2";
/// x y z + `height` [m] + `label` (0 traversable, 1 obstacle), in the input's frame.
pub const TOPIC_LABELLED: &str = "~labelled_cloud";
/// The plane a·x + b·y + c·z + d = 0 in the input's frame; (a, b, c) unit, pointing up.
pub const TOPIC_PLANE: &str = "~ground_plane";

#[derive(Debug, Clone, PartialEq)]
pub struct GroundNodeParams {
    pub ground: GroundParams,
    pub obstacle_height_m: f64,
    pub max_range_m: f64,
}

impl GroundNodeParams {
    pub fn read(p: &mut Params) -> Self {
        let pitch = p.f64(
            "camera_pitch_deg",
            20.0,
            "camera's downward pitch: sets the expected ground normal [deg]",
            (-30.0, 90.0),
        );
        let d = GroundParams::for_camera_pitch(pitch);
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
                "points this close to the plane support it [m]",
                (0.002, 0.5),
            ),
            min_inlier_fraction: p.f64(
                "min_inlier_fraction",
                d.min_inlier_fraction,
                "support below this fraction of points is no ground [0..1]",
                (0.0, 1.0),
            ),
            ..d
        };
        GroundNodeParams {
            ground,
            obstacle_height_m: p.f64(
                "obstacle_height_m",
                0.04,
                "points higher than this above the ground are obstacles: the robot's clearance (paper: 4 cm, 15 cm in the field) [m]",
                (0.005, 2.0),
            ),
            max_range_m: p.f64("max_range_m", 15.0, "points farther than this are ignored [m]", (0.5, 200.0)),
        }
    }
}

struct GroundNode {
    params: GroundNodeParams,
    labelled: Box<dyn Publisher<PointCloud2>>,
    plane: Box<dyn Publisher<ModelCoefficients>>,
    reporter: Reporter,
    prior: Option<GroundPlane>,
    /// A stream of malformed clouds is logged once per kind of fault.
    malformed: LogOnChange,
}

impl GroundNode {
    fn on_cloud<B: Bus>(&mut self, bus: &B, msg: &PointCloud2) {
        let t0 = std::time::Instant::now();
        let (stamp, frame) = (msg.header.stamp, msg.header.frame_id.clone());
        let mut cloud = match points_from_msg(msg) {
            Ok(c) => c,
            Err(e) => {
                self.malformed.log(bus, terrain_ros::bus::Level::Error, format!("dropping malformed cloud: {e}"));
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
        let ground = match GroundPlane::fit(&cloud, &self.params.ground, self.prior.as_ref()) {
            Ok(g) => g,
            Err(e) => {
                self.prior = None;
                self.reporter.report(
                    bus,
                    stamp,
                    &frame,
                    DiagnosticStatus::WARN,
                    &e.to_string(),
                    vec![kv("points", cloud.len())],
                );
                return;
            }
        };
        let h = heights(&cloud, &ground);
        let threshold = self.params.obstacle_height_m as f32;
        let labels: Vec<u8> = h
            .iter()
            .map(|&v| if label(v, threshold) == HeightLabel::Obstacle { LABEL_OBSTACLE } else { LABEL_TRAVERSABLE })
            .collect();
        let obstacles = labels.iter().filter(|&&l| l == LABEL_OBSTACLE).count();
        let out = labelled_cloud_msg(&cloud, &h, &labels, msg.header.clone());
        let n = ground.normal;
        let coeff = ModelCoefficients {
            header: msg.header.clone(),
            values: vec![n.x as f32, n.y as f32, n.z as f32, ground.height_m as f32],
        };
        for e in [self.labelled.publish(out).err(), self.plane.publish(coeff).err()].into_iter().flatten() {
            bus.log(terrain_ros::bus::Level::Warn, &e.to_string());
        }
        let message = format!(
            "ground {:.2} m below the camera, {:.0}% of {} points obstacle",
            ground.height_m,
            100.0 * obstacles as f64 / cloud.len().max(1) as f64,
            cloud.len()
        );
        let values = vec![
            kv("camera_height_m", format!("{:.3}", ground.height_m)),
            kv("normal", format!("{:.4} {:.4} {:.4}", n.x, n.y, n.z)),
            kv("inliers", ground.inliers),
            kv("used_prior", ground.used_prior),
            kv("obstacle_points", obstacles),
            kv("latency_ms", format!("{:.1}", t0.elapsed().as_secs_f64() * 1e3)),
        ];
        self.reporter.report(bus, stamp, &frame, DiagnosticStatus::OK, &message, values);
        self.prior = Some(ground);
    }
}

/// Wires the node to `bus`; keep the returned subscription alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: GroundNodeParams) -> Result<Subscription, BusError> {
    let node = GroundNode {
        params,
        labelled: bus.publisher(TOPIC_LABELLED, 2, false)?,
        plane: bus.publisher(TOPIC_PLANE, 2, false)?,
        reporter: Reporter::new(bus, DIAGNOSTIC)?,
        prior: None,
        malformed: LogOnChange::default(),
    };
    let (b, node) = (bus.clone(), std::sync::Mutex::new(node));
    // Queue 5: a scheduling hiccup on a small computer must not drop a cloud (each one adds
    // to the map); a sustained overload still drops, oldest first.
    // Read in place: in one process the monitor reads the same cloud.
    bus.subscribe_ref(TOPIC_CLOUD, 5, move |msg: &PointCloud2| {
        crate::guard::call(&node, &b, "a cloud", |n| n.on_cloud(&b, msg))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_ros::msgs::sensor_msgs::PointField;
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
            height: 1,
            width: pts.len() as u32,
            point_step: 12,
            row_step: 12 * pts.len() as u32,
            fields: vec![f("x", 0), f("y", 4), f("z", 8)],
            data,
            ..Default::default()
        }
    }

    fn node(bus: &MemoryBus) -> Subscription {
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
        assert!(status[0].starts_with("WARN: no ground found"), "{status:?}");
        assert!(status[1].starts_with("ERROR: malformed cloud"), "{status:?}");
        assert!(status[2].starts_with("OK: ground"), "{status:?}");
        assert_eq!(bus.published::<PointCloud2>(TOPIC_LABELLED).len(), 1, "only the good cloud is labelled");
    }
}
