//! Cost map fusion (§2, §5.2): stereo heights from the labelled cloud and the classifier's
//! per-pixel costs, placed in a rolling odom grid through tf and the camera model, fused by the
//! paper's rule, inflated by the robot's half-width and published as a costmap_2d-style
//! `nav_msgs/OccupancyGrid` after every stereo frame.
//!
//! Classifier frames are matched to stereo by stamp: the cost, confidence and novelty images of
//! one frame are fused together, each pixel placed at its stereo point where stereo saw it and
//! on the ground plane of that frame otherwise. Missing pieces (no camera_info, no plane, no tf
//! at the stamp) are reported and the frame skipped; bad messages are errors; the node goes on.
//!
//! Frames are fused in stamp order, whatever order their messages arrive in: a cloud waits for
//! tf to reach its stamp and for its ground plane, then for the classifier's frame of the same
//! stamp (message_filters' exact-time policy, bounded): the map of stereo frame t is made of the
//! stereo frames up to t and the classifier frames up to t. It is published without the
//! classifier's frame once the classifier has labelled a later frame (it dropped this one) or
//! `classifier_wait_frames` newer clouds are ready (it is slow), and at once while it skips
//! frames or is gone. So when the classifier keeps up, replaying a bag twice gives the same maps
//! bit for bit. The bookkeeping of that rule is [`crate::stamp_sync`]'s, unit-tested there.

use crate::report::{kv, LogOnChange, Reporter};
use crate::run::{retune_by, Started};
use crate::stamp_sync::{Assembler, KeepUp, Ordered, Recent};
use nalgebra::{Point3, Vector3};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use terrain_core::cost::{LETHAL, NO_COST_PIXEL, UNKNOWN};
use terrain_core::PinholeCamera;
use terrain_map::fusion::{ClassifierVote, FusionParams};
use terrain_map::grid::RollingGrid;
use terrain_map::inflate::{inflate, InflationParams};
use terrain_map::project::{add_classifier_votes, add_stereo_points, Placement};
use terrain_ros::bus::Level;
use terrain_ros::convert::{camera_from_info, f32_image, labelled_from_msg, mono8_image, occupancy_grid_msg};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::nav_msgs::OccupancyGrid;
use terrain_ros::msgs::pcl_msgs::ModelCoefficients;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, Image, PointCloud2};
use terrain_ros::msgs::std_msgs::Header;
use terrain_ros::msgs::tf2_msgs::TFMessage;
use terrain_ros::params::Params;
use terrain_ros::tf::TfBuffer;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// Inputs (remap to the stereo ground node's and the classifier's topics).
pub const TOPIC_LABELLED: &str = "labelled_cloud";
pub const TOPIC_PLANE: &str = "ground_plane";
pub const TOPIC_COST: &str = "cost";
pub const TOPIC_CONFIDENCE: &str = "confidence";
pub const TOPIC_NOVELTY: &str = "novelty";
/// The left camera's info: the model the classifier's pixels are projected through.
pub const TOPIC_CAMERA_INFO: &str = "camera_info";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_TF_STATIC: &str = "/tf_static";
/// The fused, inflated cost map (what the planner and `move_base` consume).
pub const TOPIC_COSTMAP: &str = "~costmap";
/// The stereo-only map (§2's rule: obstacle above the stereo-only height), not inflated: the
/// baseline the paper compares against.
pub const TOPIC_STEREO_ONLY: &str = "~stereo_only";

/// Stereo frames kept to give late classifier frames their stereo depth.
const RECENT_CLOUDS: usize = 6;
/// Ground planes kept; a classifier frame uses its own frame's, else the latest before it.
const RECENT_PLANES: usize = 50;
/// A plane older than this is not used for a classifier frame [s].
const PLANE_MAX_AGE_S: f64 = 1.0;
/// Clouds waiting for tf to reach their stamp and for their ground plane (tf2's message
/// filter); beyond this the oldest is mapped without its plane, or dropped without tf.
const WAITING_CLOUDS: usize = 5;
/// Complete classifier frames kept waiting for their cloud.
const WAITING_CLASSIFIER_FRAMES: usize = 10;
/// Classifier frames gathering their three images at once; the oldest incomplete one goes.
const INCOMPLETE_CLASSIFIER_FRAMES: usize = 3;
/// Maps whose classifier frames tell whether the classifier keeps up: one it skipped among the
/// last this many, and maps stop waiting for it (waiting buys nothing once frames are dropped,
/// and would hold stereo's obstacles back by the classifier's latency).
const KEEP_UP_WINDOW: usize = 10;

#[derive(Debug, Clone, PartialEq)]
pub struct CostmapParams {
    pub odom_frame: String,
    pub base_frame: String,
    pub size_m: f64,
    pub resolution_m: f64,
    pub fusion: FusionParams,
    pub inflation: InflationParams,
    pub max_stereo_range_m: f64,
    pub max_vote_range_m: f64,
    pub vote_step_px: usize,
    pub tf_tolerance_s: f64,
    /// Newer clouds a map may wait behind for the classifier's frame of its stamp (0: none).
    pub classifier_wait_frames: usize,
}

/// Parameters tunable while the node runs (dynamic_reconfigure): how heights, the classifier's
/// labels and the robot's size become costs. The map's size, frames and matching are fixed.
pub const TUNABLE: &[&str] = &[
    "stereo_obstacle_height_m",
    "override_height_m",
    "min_confidence",
    "max_novelty",
    "robot_half_width_m",
    "inflation_radius_m",
    "cost_scaling_factor",
];

impl CostmapParams {
    pub fn read(p: &mut Params) -> Self {
        let size_m =
            p.f64("size_m", 15.0, "side of the square rolling map around the robot (paper: ~15 m) [m]", (1.0, 200.0));
        let resolution_m = p.f64("resolution_m", 0.05, "map cell size [m/cell]", (0.01, 1.0));
        let d = FusionParams::default();
        let fusion = FusionParams {
            stereo_obstacle_height_m: p.f64("stereo_obstacle_height_m", d.stereo_obstacle_height_m as f64, "stereo-only obstacle height, for the stereo-only map and where the classifier is silent (paper §2: 4 cm) [m]", (0.005, 2.0)) as f32,
            override_height_m: p.f64("override_height_m", d.override_height_m as f64, "stereo above this is lethal whatever the classifier says (paper §5.2: 15 cm) [m]", (0.01, 5.0)) as f32,
            min_confidence: p.f64("min_confidence", d.min_confidence as f64, "classifier pixels less confident than this are not used [0..1]", (0.0, 1.0)) as f32,
            max_novelty: p.f64("max_novelty", d.max_novelty as f64, "classifier pixels more novel than this are not used (1 = typical distance between labelled pixels)", (0.0, 1e9)) as f32,
        };
        let i = InflationParams::default();
        let inflation = InflationParams {
            inscribed_radius_m: p.f64(
                "robot_half_width_m",
                i.inscribed_radius_m,
                "the robot's half-width: cells this close to an obstacle are inscribed (paper §5.2.1: 15 cm) [m]",
                (0.0, 5.0),
            ),
            inflation_radius_m: p.f64(
                "inflation_radius_m",
                i.inflation_radius_m,
                "cost decays out to this distance from obstacles [m]",
                (0.0, 10.0),
            ),
            cost_scaling: p.f64(
                "cost_scaling_factor",
                i.cost_scaling,
                "exponential decay rate of inflated cost, as costmap_2d [1/m]",
                (0.0, 100.0),
            ),
        };
        CostmapParams {
            odom_frame: p.string("odom_frame", "odom", "the map's fixed frame"),
            base_frame: p.string("base_frame", "base_link", "the robot's frame: the map rolls with it"),
            size_m,
            resolution_m,
            fusion,
            inflation,
            max_stereo_range_m: p.f64("max_stereo_range_m", 8.0, "stereo points farther than this are not mapped: height error grows with range squared [m]", (0.5, 100.0)),
            max_vote_range_m: p.f64("max_classifier_range_m", 12.0, "classifier pixels landing farther than this are not mapped [m]", (0.5, 100.0)),
            vote_step_px: p.i64("classifier_step_px", 2, "every n-th pixel of the classifier's images is placed on the map", (1, 64)) as usize,
            tf_tolerance_s: p.f64("tf_tolerance_s", 0.2, "tf may be this far from a message's stamp before it counts as stale [s]", (0.0, 10.0)),
            classifier_wait_frames: p.i64("classifier_wait_frames", 3, "a stereo frame's map waits for the classifier's frame of the same stamp while fewer than this many newer clouds are ready (0: publish at once; maps then depend on timing) [frames]", (0, 50)) as usize,
        }
    }
}

/// The classifier's images of one stamp, as they arrive.
struct ClassifierFrame {
    stamp: rosrust::Time,
    frame_id: String,
    size: (u32, u32),
    cost: Option<Vec<u8>>,
    confidence: Option<Vec<f32>>,
    novelty: Option<Vec<f32>>,
}

enum Part {
    Cost(Vec<u8>),
    Confidence(Vec<f32>),
    Novelty(Vec<f32>),
}

/// A labelled cloud, decoded when it arrived (a malformed one is reported at once).
struct Cloud {
    header: Header,
    points: Vec<Point3<f32>>,
    heights: Vec<f32>,
}

struct Plane {
    normal: Vector3<f64>,
    d: f64,
}

struct CostmapNode {
    params: CostmapParams,
    tf: TfBuffer,
    grid: Option<RollingGrid>,
    camera: Option<PinholeCamera>,
    planes: Recent<rosrust::Time, Plane>,
    /// Points of the clouds mapped lately, for the depth of the classifier frame of their stamp.
    clouds: Recent<rosrust::Time, Vec<[f32; 3]>>,
    /// Classifier frames whose three images have not all arrived.
    classifier: Assembler<rosrust::Time, ClassifierFrame>,
    /// Complete classifier frames waiting for their cloud, in stamp order.
    labelled: Ordered<rosrust::Time, ClassifierFrame>,
    /// Whether a ready cloud still waits for the classifier's frame of its stamp (counted in
    /// frames, not seconds, so that the maps do not depend on timing).
    keep_up: KeepUp<rosrust::Time>,
    /// Clouds whose stamp tf has not reached yet or whose plane has not come, oldest first.
    waiting: VecDeque<Cloud>,
    /// Clouds with tf and plane, waiting for the classifier's frame of their stamp.
    ready: VecDeque<Cloud>,
    /// A broken tf source repeats at its rate: each distinct fault is logged once.
    tf_errors: LogOnChange,
    costmap: Box<dyn Publisher<OccupancyGrid>>,
    stereo_only: Box<dyn Publisher<OccupancyGrid>>,
    reporter: Reporter,
    /// Classifier frames fused since the last map.
    fused_frames: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum TfState {
    Reached,
    NotYet,
    Failed,
}

fn percent(n: usize, of: usize) -> f64 {
    100.0 * n as f64 / of.max(1) as f64
}

impl CostmapNode {
    fn error<B: Bus>(&mut self, bus: &B, header: &Header, level: i8, what: &str) {
        self.reporter.problem(bus, header.stamp, &header.frame_id, level, what);
    }

    fn on_tf<B: Bus>(&mut self, bus: &B, msg: TFMessage, fixed: bool) {
        let jumps = self.tf.jumps_back;
        let errors = if fixed { self.tf.insert_static(&msg) } else { self.tf.insert(&msg) };
        if self.tf.jumps_back != jumps {
            self.start_over();
            let header = msg.transforms.first().map(|t| t.header.clone()).unwrap_or_default();
            self.error(
                bus,
                &header,
                DiagnosticStatus::WARN,
                "time jumped back (a bag played again?): tf, the map and the frames waiting were cleared",
            );
        }
        for e in errors {
            self.tf_errors.log(bus, Level::Error, format!("ignoring {e}"));
        }
        self.advance(bus);
    }

    /// Forgets everything time-bound, as after a restart: the map, the frames waiting, the
    /// classifier's record (tf has cleared its own history).
    fn start_over(&mut self) {
        self.grid = None;
        self.planes.clear();
        self.clouds.clear();
        self.classifier.clear();
        self.labelled.clear();
        self.keep_up.clear();
        self.waiting.clear();
        self.ready.clear();
    }

    /// Queues a cloud; it is mapped once tf has reached its stamp and its plane has come, so
    /// the map does not depend on which message arrived first.
    fn on_cloud<B: Bus>(&mut self, bus: &B, msg: PointCloud2) {
        let (cloud, heights) = match labelled_from_msg(&msg) {
            Ok(x) => x,
            Err(e) => {
                return self.error(bus, &msg.header, DiagnosticStatus::ERROR, &format!("dropping labelled cloud: {e}"))
            }
        };
        self.waiting.push_back(Cloud { header: msg.header, points: cloud.points, heights });
        if self.waiting.len() > WAITING_CLOUDS {
            let old = self.waiting.pop_front().unwrap();
            if self.tf_state(&old.header) == TfState::NotYet {
                self.error(
                    bus,
                    &old.header,
                    DiagnosticStatus::WARN,
                    &format!("cloud not mapped: tf did not reach its stamp while {WAITING_CLOUDS} newer clouds came"),
                );
            } else {
                self.error(bus, &old.header, DiagnosticStatus::WARN, &format!("no ground plane came with the cloud while {WAITING_CLOUDS} newer clouds came (is ground_plane remapped to stereo_ground's?): mapped without it"));
                self.ready.push_back(old);
            }
        }
        self.advance(bus);
    }

    /// Whether tf has reached a cloud's stamp, or never will (an unknown frame, a gap: mapping
    /// reports it).
    fn tf_state(&self, header: &Header) -> TfState {
        let stamp = header.stamp.seconds();
        let mut state = TfState::Reached;
        for f in [header.frame_id.as_str(), self.params.base_frame.as_str()] {
            match self.tf.lookup_interpolated(&self.params.odom_frame, f, stamp) {
                Ok(_) => {}
                Err(terrain_ros::tf::TfError::NotYet { .. }) => return TfState::NotYet,
                Err(_) => state = TfState::Failed,
            }
        }
        state
    }

    /// Moves clouds along, oldest first: waiting (tf, plane) → ready (the classifier's frame)
    /// → mapped, fused with the classifier's frame of their stamp, published.
    fn advance<B: Bus>(&mut self, bus: &B) {
        while let Some(front) = self.waiting.front() {
            let t = front.header.stamp;
            match self.tf_state(&front.header) {
                TfState::NotYet => break,
                TfState::Reached if !self.planes.has_at_or_after(t) => break,
                _ => {}
            }
            let cloud = self.waiting.pop_front().unwrap();
            self.ready.push_back(cloud);
        }
        while let Some(front) = self.ready.front() {
            let t = front.header.stamp;
            let own = self.labelled.contains(t);
            if !own && self.keep_up.should_wait(t, self.ready.len()) {
                return;
            }
            let cloud = self.ready.pop_front().unwrap();
            // Classifier frames older than this cloud came after their own map (or their cloud
            // never did): fused now, they show from this map on.
            while let Some((_, late)) = self.labelled.pop_older_than(t) {
                self.fuse_reporting(bus, &late);
            }
            self.keep_up.primary_taken(own);
            let t0 = Instant::now();
            let Some(points) = self.map_cloud(bus, &cloud) else { continue };
            self.keep_up.primary_used(t);
            if own {
                let f = self.labelled.pop_at(t).expect("the frame of this stamp is the oldest left");
                self.fuse_reporting(bus, &f);
            }
            let mapped_ms = t0.elapsed().as_secs_f64() * 1e3;
            self.publish(bus, &cloud.header, points, mapped_ms, t0);
        }
    }

    fn on_camera_info<B: Bus>(&mut self, bus: &B, msg: CameraInfo) {
        match camera_from_info(&msg) {
            Ok(c) => self.camera = Some(c),
            Err(e) => {
                self.camera = None;
                self.error(bus, &msg.header, DiagnosticStatus::ERROR, &format!("bad camera_info: {e}"));
            }
        }
    }

    fn on_plane<B: Bus>(&mut self, bus: &B, msg: ModelCoefficients) {
        let v = &msg.values;
        let ok = v.len() == 4
            && v.iter().all(|x| x.is_finite())
            && ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() - 1.0).abs() < 1e-3;
        if !ok {
            self.error(
                bus,
                &msg.header,
                DiagnosticStatus::ERROR,
                &format!("bad ground plane {v:?}: expected a unit normal and an offset"),
            );
            return;
        }
        self.planes.push(
            msg.header.stamp,
            Plane { normal: Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64), d: v[3] as f64 },
        );
        self.advance(bus);
    }

    /// The grid, centred on the robot at `stamp` (created on first use).
    fn grid_at(&mut self, stamp: f64) -> Result<&mut RollingGrid, String> {
        let odom_from_base = self
            .tf
            .lookup(&self.params.odom_frame, &self.params.base_frame, stamp)
            .map_err(|e| format!("stale or missing tf: {e}"))?;
        let (x, y) = (odom_from_base.translation.x, odom_from_base.translation.y);
        let p = &self.params;
        let grid = self.grid.get_or_insert_with(|| RollingGrid::new(p.size_m, p.resolution_m, x, y));
        grid.recenter(x, y);
        Ok(grid)
    }

    /// Adds a cloud's stereo heights to the grid (rolled to the robot at its stamp); the number
    /// of points mapped, or `None` (reported) when it could not be.
    fn map_cloud<B: Bus>(&mut self, bus: &B, msg: &Cloud) -> Option<usize> {
        let stamp = msg.header.stamp.seconds();
        let odom_from_cam = match self.tf.lookup(&self.params.odom_frame, &msg.header.frame_id, stamp) {
            Ok(t) => t,
            Err(e) => {
                self.error(
                    bus,
                    &msg.header,
                    DiagnosticStatus::WARN,
                    &format!("stale or missing tf, cloud not mapped: {e}"),
                );
                return None;
            }
        };
        let r2 = (self.params.max_stereo_range_m * self.params.max_stereo_range_m) as f32;
        let (pts, hs): (Vec<[f32; 3]>, Vec<f32>) = msg
            .points
            .iter()
            .zip(&msg.heights)
            .filter(|(p, _)| p.coords.norm_squared() <= r2)
            .map(|(p, &h)| ([p.x, p.y, p.z], h))
            .unzip();
        let grid = match self.grid_at(stamp) {
            Ok(g) => g,
            Err(e) => {
                self.error(bus, &msg.header, DiagnosticStatus::WARN, &format!("{e}; cloud not mapped"));
                return None;
            }
        };
        add_stereo_points(grid, &odom_from_cam, &pts, &hs);
        self.clouds.push(msg.header.stamp, msg.points.iter().map(|p| [p.x, p.y, p.z]).collect());
        Some(pts.len())
    }

    fn publish<B: Bus>(&mut self, bus: &B, cloud_header: &Header, points: usize, mapped_ms: f64, t0: Instant) {
        let Some(grid) = &self.grid else { return };
        let (fused, _) = grid.costs(&self.params.fusion);
        let inflated = inflate(&fused, &grid.geometry, &self.params.inflation);
        let stereo: Vec<i8> =
            grid.cells.iter().map(|c| terrain_map::fusion::stereo_only(c, &self.params.fusion)).collect();
        let header =
            Header { seq: cloud_header.seq, stamp: cloud_header.stamp, frame_id: self.params.odom_frame.clone() };
        let n = fused.len();
        let (lethal, unknown) =
            (fused.iter().filter(|&&c| c == LETHAL).count(), fused.iter().filter(|&&c| c == UNKNOWN).count());
        let g = grid.geometry;
        for r in [
            self.costmap.publish(occupancy_grid_msg(&inflated, &g, header.clone())),
            self.stereo_only.publish(occupancy_grid_msg(&stereo, &g, header)),
        ] {
            if let Err(e) = r {
                bus.log(Level::Warn, &e.to_string());
            }
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let message = format!(
            "{}x{} map at {} m/cell: {:.1}% lethal, {:.0}% unknown",
            g.width,
            g.height,
            g.resolution_m,
            percent(lethal, n),
            percent(unknown, n)
        );
        let values = vec![
            kv("stereo_points", points),
            kv("classifier_frames", self.fused_frames),
            kv("map_ms", format!("{mapped_ms:.1}")),
            kv("latency_ms", format!("{ms:.1}")),
        ];
        self.fused_frames = 0;
        self.reporter.report(bus, cloud_header.stamp, &cloud_header.frame_id, DiagnosticStatus::OK, &message, values);
    }

    fn on_classifier_part<B: Bus>(&mut self, bus: &B, msg: Image, part: fn(&Image) -> Result<Part, String>) {
        let part = match part(&msg) {
            Ok(p) => p,
            Err(e) => {
                return self.error(
                    bus,
                    &msg.header,
                    DiagnosticStatus::ERROR,
                    &format!("dropping classifier image: {e}"),
                )
            }
        };
        let (size, stamp) = ((msg.width, msg.height), msg.header.stamp);
        let f = self.classifier.entry(stamp, || ClassifierFrame {
            stamp,
            frame_id: msg.header.frame_id.clone(),
            size,
            cost: None,
            confidence: None,
            novelty: None,
        });
        if f.size != size {
            let what = format!("classifier images of one frame differ in size: {:?} and {:?}", f.size, size);
            self.classifier.take(stamp);
            return self.error(bus, &msg.header, DiagnosticStatus::ERROR, &what);
        }
        match part {
            Part::Cost(c) => f.cost = Some(c),
            Part::Confidence(c) => f.confidence = Some(c),
            Part::Novelty(n) => f.novelty = Some(n),
        }
        if f.cost.is_some() && f.confidence.is_some() && f.novelty.is_some() {
            let f = self.classifier.take(stamp).expect("the frame just completed");
            self.keep_up.secondary_came(stamp);
            if let Some((_, old)) = self.labelled.insert(stamp, f) {
                self.error(bus, &Header { stamp: old.stamp, frame_id: old.frame_id, ..Default::default() }, DiagnosticStatus::WARN, &format!("classifier frame not mapped: no cloud of its stamp while {WAITING_CLASSIFIER_FRAMES} newer classifier frames came"));
            }
            self.advance(bus);
        }
    }

    fn fuse_reporting<B: Bus>(&mut self, bus: &B, f: &ClassifierFrame) {
        if let Err(e) = self.fuse_classifier(f) {
            self.error(
                bus,
                &Header { stamp: f.stamp, frame_id: f.frame_id.clone(), ..Default::default() },
                DiagnosticStatus::WARN,
                &format!("classifier frame not mapped: {e}"),
            );
        }
    }

    fn fuse_classifier(&mut self, f: &ClassifierFrame) -> Result<(), String> {
        let camera = self.camera.ok_or("no camera_info yet")?;
        if (camera.width, camera.height) != f.size {
            return Err(format!(
                "camera_info is {}x{} but the classifier's images are {}x{}",
                camera.width, camera.height, f.size.0, f.size.1
            ));
        }
        let t = f.stamp.seconds();
        let (_, plane) = self
            .planes
            .iter()
            .rev()
            .find(|(s, _)| *s <= f.stamp && t - s.seconds() <= PLANE_MAX_AGE_S)
            .ok_or("no ground plane at or shortly before its stamp")?;
        let (normal, d) = (plane.normal, plane.d);
        let odom_from_cam =
            self.tf.lookup(&self.params.odom_frame, &f.frame_id, t).map_err(|e| format!("stale or missing tf: {e}"))?;
        // Stereo depth per pixel from the same frame's cloud, where it came.
        let (w, h) = (camera.width as usize, camera.height as usize);
        let depth = self.clouds.get(f.stamp).map(|pts| {
            let mut depth = vec![f32::NAN; w * h];
            for p in pts {
                if let Some((u, v)) = camera.pixel_of(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)) {
                    let k = v * w + u;
                    if depth[k].is_nan() || depth[k] > p[2] {
                        depth[k] = p[2];
                    }
                }
            }
            depth
        });
        let (step, range) = (self.params.vote_step_px, self.params.max_vote_range_m);
        // The map rolls with stereo frames only: an older classifier frame must not move it back.
        let grid = self.grid.as_mut().ok_or("no map yet: waiting for the first stereo frame")?;
        let place = Placement { camera: &camera, ground_normal: normal, ground_d: d, depth_m: depth.as_deref() };
        let (cost, conf, nov) = (f.cost.as_ref().unwrap(), f.confidence.as_ref().unwrap(), f.novelty.as_ref().unwrap());
        add_classifier_votes(grid, &odom_from_cam, &place, step, range, |u, v| {
            let k = v * w + u;
            (cost[k] != NO_COST_PIXEL).then(|| ClassifierVote { cost: cost[k], confidence: conf[k], novelty: nov[k] })
        });
        self.fused_frames += 1;
        Ok(())
    }
}

fn cost_part(m: &Image) -> Result<Part, String> {
    let c = mono8_image(m).map_err(|e| e.to_string())?;
    match c.iter().find(|&&v| v > LETHAL as u8 && v != NO_COST_PIXEL) {
        Some(v) => Err(format!("cost image holds {v}: expected 0..=100 or {NO_COST_PIXEL} (no cost)")),
        None => Ok(Part::Cost(c)),
    }
}

fn confidence_part(m: &Image) -> Result<Part, String> {
    f32_image(m).map(Part::Confidence).map_err(|e| e.to_string())
}

fn novelty_part(m: &Image) -> Result<Part, String> {
    f32_image(m).map(Part::Novelty).map_err(|e| e.to_string())
}

/// Wires the node to `bus`; keep the returned subscriptions alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: CostmapParams) -> Result<Vec<Subscription>, BusError> {
    start_tunable(bus, params).map(|s| s.subscriptions)
}

/// As [`start`], with the way new [`TUNABLE`] values reach the node: the next map is made with
/// them (the cells keep what they observed, so the whole map shows the change at once).
pub fn start_tunable<B: Bus>(bus: &B, params: CostmapParams) -> Result<Started<CostmapParams>, BusError> {
    let mut tf = TfBuffer::default();
    tf.tolerance_s = params.tf_tolerance_s;
    let wait = params.classifier_wait_frames;
    let node = Arc::new(Mutex::new(CostmapNode {
        params,
        tf,
        grid: None,
        camera: None,
        planes: Recent::new(RECENT_PLANES),
        clouds: Recent::new(RECENT_CLOUDS),
        classifier: Assembler::new(INCOMPLETE_CLASSIFIER_FRAMES),
        labelled: Ordered::new(WAITING_CLASSIFIER_FRAMES),
        keep_up: KeepUp::new(wait, KEEP_UP_WINDOW),
        waiting: VecDeque::new(),
        ready: VecDeque::new(),
        tf_errors: LogOnChange::default(),
        costmap: bus.publisher(TOPIC_COSTMAP, 2, true)?,
        stereo_only: bus.publisher(TOPIC_STEREO_ONLY, 2, true)?,
        reporter: Reporter::new(bus, "terrain_nav: cost map")?,
        fused_frames: 0,
    }));
    let wire = |n: &Arc<Mutex<CostmapNode>>| (n.clone(), bus.clone());
    let mut subs = Vec::new();
    for (topic, fixed) in [(TOPIC_TF, false), (TOPIC_TF_STATIC, true)] {
        let (n, b) = wire(&node);
        subs.push(bus.subscribe(topic, 100, move |m: TFMessage| {
            crate::guard::call(&n, &b, "a tf message", |n| n.on_tf(&b, m, fixed))
        })?);
    }
    let (n, b) = wire(&node);
    subs.push(bus.subscribe(TOPIC_CAMERA_INFO, 1, move |m: CameraInfo| {
        crate::guard::call(&n, &b, "a camera info", |n| n.on_camera_info(&b, m))
    })?);
    let (n, b) = wire(&node);
    subs.push(bus.subscribe(TOPIC_PLANE, 10, move |m: ModelCoefficients| {
        crate::guard::call(&n, &b, "a ground plane", |n| n.on_plane(&b, m))
    })?);
    let (n, b) = wire(&node);
    // Queue 5, as stereo_ground: a hiccup must not drop a frame of the map.
    subs.push(bus.subscribe(TOPIC_LABELLED, 5, move |m: PointCloud2| {
        crate::guard::call(&n, &b, "a labelled cloud", |n| n.on_cloud(&b, m))
    })?);
    for (topic, part) in [
        (TOPIC_COST, cost_part as fn(&Image) -> Result<Part, String>),
        (TOPIC_CONFIDENCE, confidence_part),
        (TOPIC_NOVELTY, novelty_part),
    ] {
        let (n, b) = wire(&node);
        subs.push(bus.subscribe(topic, 2, move |m: Image| {
            crate::guard::call(&n, &b, "a classifier image", |n| n.on_classifier_part(&b, m, part))
        })?);
    }
    Ok(Started {
        subscriptions: subs,
        retune: retune_by(&node, |n: &mut CostmapNode, p| {
            n.keep_up.set_wait(p.classifier_wait_frames);
            n.params = p
        }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use terrain_core::cost::{FREE, INSCRIBED};
    use terrain_core::{Point3f, PointCloud};
    use terrain_ros::convert::{image_msg, labelled_cloud_msg};
    use terrain_ros::msgs::geometry_msgs::{Quaternion, Transform, TransformStamped, Vector3 as V3};
    use terrain_ros::msgs::std_msgs::String as RosString;
    use terrain_ros::MemoryBus;

    const CAM: PinholeCamera = PinholeCamera { width: 320, height: 240, fx: 200.0, fy: 200.0, cx: 160.0, cy: 120.0 };

    fn header(frame: &str, t: f64) -> Header {
        Header { frame_id: frame.into(), stamp: rosrust::Time::from_nanos((t * 1e9) as i64), ..Default::default() }
    }

    fn tf(parent: &str, child: &str, t: f64, iso: Isometry3<f64>) -> TransformStamped {
        let (v, q) = (iso.translation.vector, iso.rotation);
        TransformStamped {
            header: header(parent, t),
            child_frame_id: child.into(),
            transform: Transform {
                translation: V3 { x: v.x, y: v.y, z: v.z },
                rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
            },
        }
    }

    /// odom → base_link (robot at x = `x`) → optical frame 1 m up, looking along base x.
    fn tfs(t: f64, x: f64) -> TFMessage {
        let base = Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity());
        // Optical z forward = base x, optical x right = base −y, optical y down = base −z.
        let rot = nalgebra::Rotation3::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
        let cam = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), UnitQuaternion::from_rotation_matrix(&rot));
        TFMessage { transforms: vec![tf("odom", "base_link", t, base), tf("base_link", "cam", t, cam)] }
    }

    /// Flat ground 1 m below the camera from 1 to 6 m ahead, and a 30 cm box 3 m ahead.
    fn cloud(t: f64) -> PointCloud2 {
        let mut pts = Vec::new();
        // 2.5 cm apart: every 5 cm cell gets points.
        for i in 0..80 {
            for j in 0..200 {
                pts.push(Point3f::new(-1.0 + i as f32 * 0.025, 1.0, 1.0 + j as f32 * 0.025));
            }
        }
        for i in 0..8 {
            for j in 0..6 {
                pts.push(Point3f::new(-0.2 + i as f32 * 0.05, 0.7 + j as f32 * 0.05, 3.0));
            }
        }
        let h: Vec<f32> = pts.iter().map(|p| 1.0 - p.y).collect();
        let labels = vec![0; pts.len()];
        labelled_cloud_msg(&PointCloud { points: pts, ..Default::default() }, &h, &labels, header("cam", t))
    }

    fn info() -> CameraInfo {
        let mut i =
            CameraInfo { header: header("cam", 0.0), width: CAM.width, height: CAM.height, ..Default::default() };
        i.P = [CAM.fx, 0.0, CAM.cx, 0.0, 0.0, CAM.fy, CAM.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
        i
    }

    fn plane(t: f64) -> ModelCoefficients {
        ModelCoefficients { header: header("cam", t), values: vec![0.0, -1.0, 0.0, 1.0] }
    }

    /// The classifier's three images for one frame: every pixel `cost`, confident, familiar.
    fn classifier(bus: &MemoryBus, t: f64, cost: u8) {
        classifier_with(bus, t, cost, 0.95)
    }

    fn classifier_with(bus: &MemoryBus, t: f64, cost: u8, confidence: f32) {
        let n = (CAM.width * CAM.height) as usize;
        let f = |v: f32| (0..n).flat_map(|_| v.to_le_bytes()).collect::<Vec<u8>>();
        let (w, h) = (CAM.width as usize, CAM.height as usize);
        bus.inject(TOPIC_COST, image_msg(header("cam", t), w, h, "mono8", vec![cost; n]));
        bus.inject(TOPIC_CONFIDENCE, image_msg(header("cam", t), w, h, "32FC1", f(confidence)));
        bus.inject(TOPIC_NOVELTY, image_msg(header("cam", t), w, h, "32FC1", f(0.5)));
    }

    /// The node with its default parameters: maps wait for the classifier's frame.
    fn node(bus: &MemoryBus) -> Vec<Subscription> {
        node_waiting(bus, None)
    }

    fn node_waiting(bus: &MemoryBus, classifier_wait_frames: Option<usize>) -> Vec<Subscription> {
        let unset = std::collections::HashMap::new();
        let mut p = Params::new(&unset);
        let mut params = CostmapParams::read(&mut p);
        p.finish().unwrap();
        if let Some(w) = classifier_wait_frames {
            params.classifier_wait_frames = w;
        }
        start(bus, params).unwrap()
    }

    /// A stereo-only node: maps published at once.
    fn stereo_node(bus: &MemoryBus) -> Vec<Subscription> {
        node_waiting(bus, Some(0))
    }

    fn cost_at(m: &OccupancyGrid, x: f64, y: f64) -> i8 {
        let (col, row) = (
            ((x - m.info.origin.position.x) / m.info.resolution as f64) as usize,
            ((y - m.info.origin.position.y) / m.info.resolution as f64) as usize,
        );
        m.data[row * m.info.width as usize + col]
    }

    fn status(bus: &MemoryBus) -> Vec<String> {
        bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect()
    }

    #[test]
    fn stereo_obstacles_are_lethal_and_inflated() {
        let bus = MemoryBus::new();
        let _s = stereo_node(&bus);
        bus.inject(TOPIC_TF, tfs(10.0, 2.0));
        bus.inject(TOPIC_LABELLED, cloud(10.0));
        bus.spin();
        assert!(bus.published::<OccupancyGrid>(TOPIC_COSTMAP).is_empty(), "the cloud waits for its ground plane");
        bus.inject(TOPIC_PLANE, plane(10.0));
        bus.spin();
        let maps = bus.published::<OccupancyGrid>(TOPIC_COSTMAP);
        let m = &maps[0];
        assert_eq!(
            (m.info.width, m.info.height, m.info.resolution, m.header.frame_id.as_str()),
            (300, 300, 0.05, "odom")
        );
        // Centred on the robot at x = 2; the box 3 m ahead of it.
        assert!((m.info.origin.position.x - (2.0 - 7.5)).abs() < 1e-9);
        assert_eq!(cost_at(m, 5.02, 0.0), LETHAL);
        assert_eq!(cost_at(m, 5.02, 0.27), INSCRIBED, "within the robot's half-width of the box");
        assert_eq!(cost_at(m, 4.0, 0.0), FREE, "flat ground");
        assert_eq!(cost_at(m, 2.0, 5.0), UNKNOWN, "never seen");
        assert_eq!(cost_at(&bus.published::<OccupancyGrid>(TOPIC_STEREO_ONLY)[0], 5.02, 0.0), LETHAL);
        assert!(status(&bus)[0].starts_with("OK: 300x300 map at 0.05 m/cell"), "{:?}", status(&bus));
    }

    #[test]
    fn live_tuning_shows_in_the_next_map() {
        use terrain_ros::params::ParamValue;
        use terrain_ros::reconfigure::Tuning;
        let bus = MemoryBus::new();
        let unset = std::collections::HashMap::new();
        let mut p = Params::new(&unset);
        let params = CostmapParams { classifier_wait_frames: 0, ..CostmapParams::read(&mut p) };
        let mut tuning = Tuning::new(Box::new(CostmapParams::read), p.specs(), TUNABLE).unwrap();
        let started = start_tunable(&bus, params).unwrap();
        let frame = |t: f64| {
            bus.inject(TOPIC_TF, tfs(t, 2.0));
            bus.inject(TOPIC_LABELLED, cloud(t));
            bus.inject(TOPIC_PLANE, plane(t));
            bus.spin();
            bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap()
        };
        let m = frame(10.0);
        // The box's side is at y = 0.25; 0.35 m beyond it, inflated but not inscribed.
        let beside = cost_at(&m, 5.02, 0.6);
        assert!(beside > FREE && beside < INSCRIBED, "0.35 m from the box with a 0.15 m half-width: {beside}");
        // As the dynamic_reconfigure server does it: validated by the node's own read, then handed over.
        let (p, changed) = tuning.set(&[("robot_half_width_m".into(), ParamValue::Float(0.5))]).unwrap();
        assert_eq!(changed.len(), 1);
        (started.retune)(CostmapParams { classifier_wait_frames: 0, ..p });
        let m = frame(10.1);
        assert_eq!(cost_at(&m, 5.02, 0.6), INSCRIBED, "within the new 0.5 m half-width");
        // A frame-level setting is not tunable; a height out of range is refused.
        assert!(tuning.set(&[("size_m".into(), ParamValue::Float(30.0))]).is_err());
        assert!(tuning.set(&[("override_height_m".into(), ParamValue::Float(-1.0))]).unwrap_err()[0]
            .contains("outside [0.01, 5]"));
    }

    #[test]
    fn a_cloud_ahead_of_tf_waits_for_it() {
        let bus = MemoryBus::new();
        let _s = stereo_node(&bus);
        bus.inject(TOPIC_TF, tfs(9.9, 1.0));
        bus.inject(TOPIC_PLANE, plane(10.0));
        bus.inject(TOPIC_LABELLED, cloud(10.0));
        bus.spin();
        assert!(bus.published::<OccupancyGrid>(TOPIC_COSTMAP).is_empty(), "tf has not reached 10.0 s yet");
        bus.inject(TOPIC_TF, tfs(10.1, 3.0));
        bus.spin();
        let m = &bus.published::<OccupancyGrid>(TOPIC_COSTMAP)[0];
        // Robot at x = 2 at 10.0 s (halfway): the box 3 m ahead of it.
        assert_eq!(cost_at(m, 5.02, 0.0), LETHAL);
        assert_eq!(cost_at(m, 4.0, 0.0), FREE);
    }

    /// One stereo frame at `t` (tf, cloud, plane) with the robot at x = 0.
    fn stereo(bus: &MemoryBus, t: f64) {
        bus.inject(TOPIC_TF, tfs(t, 0.0));
        bus.inject(TOPIC_LABELLED, cloud(t));
        bus.inject(TOPIC_PLANE, plane(t));
    }

    #[test]
    fn the_classifier_decides_flat_ground_and_textureless_ground() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        bus.inject(TOPIC_CAMERA_INFO, info());
        stereo(&bus, 10.0);
        bus.spin();
        assert!(
            bus.published::<OccupancyGrid>(TOPIC_COSTMAP).is_empty(),
            "the map waits for the classifier's frame of its stamp"
        );
        classifier(&bus, 10.0, 100); // "mud" everywhere
        bus.spin();
        let m = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
        let stereo_only = bus.published::<OccupancyGrid>(TOPIC_STEREO_ONLY).pop().unwrap();
        assert_eq!(cost_at(&stereo_only, 2.0, 0.0), FREE, "stereo alone: flat is drivable");
        assert_eq!(cost_at(&m, 2.0, 0.0), LETHAL, "taught: this flat ground is an obstacle");
        // 7 m ahead: beyond the stereo cloud, only the classifier, on the ground plane.
        assert_eq!(cost_at(&stereo_only, 7.0, 0.0), UNKNOWN);
        assert_eq!(cost_at(&m, 7.0, 0.0), LETHAL);

        // Drivable votes cannot clear the box: it stands above the override height.
        stereo(&bus, 10.1);
        classifier(&bus, 10.1, 0);
        bus.spin();
        let last = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
        assert_eq!(cost_at(&last, 3.02, 0.0), LETHAL);
        assert_eq!(cost_at(&last, 2.0, 0.0), LETHAL, "of equally sure votes from as near, the costlier stays");
        stereo(&bus, 10.2);
        classifier_with(&bus, 10.2, 0, 0.99);
        bus.spin();
        let last = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
        assert_eq!(cost_at(&last, 2.0, 0.0), FREE, "a surer vote from as near repaints the ground");
    }

    /// Published maps: (stamp [ns], cells).
    fn maps(bus: &MemoryBus) -> Vec<(i64, Vec<i8>)> {
        bus.published::<OccupancyGrid>(TOPIC_COSTMAP).into_iter().map(|m| (m.header.stamp.nanos(), m.data)).collect()
    }

    #[test]
    fn maps_wait_for_the_classifier_frame_of_their_stamp_whatever_the_arrival_order() {
        // Stereo frames at 10.0 … 10.4; the classifier labels 10.0 to 10.2 as mud everywhere,
        // then 10.3 and 10.4 as drivable, surer.
        let costs = [(10.0, 100), (10.1, 100), (10.2, 100), (10.3, 0), (10.4, 0)];
        let classifier =
            |bus: &MemoryBus, t: f64, cost: u8| classifier_with(bus, t, cost, if cost == 0 { 0.99 } else { 0.95 });
        let in_order = MemoryBus::new();
        let _a = node(&in_order);
        in_order.inject(TOPIC_CAMERA_INFO, info());
        for k in 0..5 {
            let t = 10.0 + k as f64 * 0.1;
            stereo(&in_order, t);
            if let Some(&(t, c)) = costs.iter().find(|(s, _)| (s - t).abs() < 1e-9) {
                classifier(&in_order, t, c);
            }
            in_order.spin();
        }
        // The classifier two frames behind stereo, then 10.3's images before its cloud.
        let late = MemoryBus::new();
        let _b = node(&late);
        late.inject(TOPIC_CAMERA_INFO, info());
        stereo(&late, 10.0);
        stereo(&late, 10.1);
        late.spin();
        assert!(maps(&late).is_empty(), "map 10.0 waits for the classifier");
        classifier(&late, 10.0, 100);
        late.spin();
        assert_eq!(maps(&late).len(), 1, "10.1 waits: the classifier may still label it");
        stereo(&late, 10.2);
        classifier(&late, 10.1, 100);
        classifier(&late, 10.2, 100);
        classifier(&late, 10.3, 0);
        late.spin();
        stereo(&late, 10.3);
        stereo(&late, 10.4);
        classifier(&late, 10.4, 0);
        late.spin();
        let (a, b) = (maps(&in_order), maps(&late));
        assert_eq!(
            a.iter().map(|m| m.0).collect::<Vec<_>>(),
            (0..5).map(|k| 10_000_000_000 + k * 100_000_000).collect::<Vec<_>>()
        );
        assert!(a == b, "the same frames give the same maps, bit for bit, whatever order they arrive in");
        assert_eq!(
            cost_at(&in_order.published::<OccupancyGrid>(TOPIC_COSTMAP)[2], 2.0, 0.0),
            LETHAL,
            "map 10.2 has its classifier frame"
        );
        assert_eq!(cost_at(&in_order.published::<OccupancyGrid>(TOPIC_COSTMAP)[3], 2.0, 0.0), FREE, "and 10.3 its own");
        // Each map fused exactly its own classifier frame.
        let fused: Vec<String> = in_order
            .published::<terrain_ros::msgs::diagnostic_msgs::DiagnosticArray>(TOPIC_DIAGNOSTICS)
            .iter()
            .flat_map(|d| {
                d.status
                    .iter()
                    .flat_map(|s| s.values.iter().filter(|v| v.key == "classifier_frames").map(|v| v.value.clone()))
            })
            .collect();
        assert_eq!(fused, ["1"; 5]);
    }

    #[test]
    fn once_the_classifier_drops_frames_maps_stop_waiting_until_it_keeps_up_again() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        bus.inject(TOPIC_CAMERA_INFO, info());
        let t = |k: usize| 10.0 + k as f64 * 0.1;
        let step = |k: usize, label: bool| {
            stereo(&bus, t(k));
            bus.spin();
            let at_once = maps(&bus).len();
            if label {
                classifier(&bus, t(k), 100);
                bus.spin();
            }
            at_once
        };
        assert_eq!(step(0, true), 0, "map 0 waits for its classifier frame");
        assert_eq!(maps(&bus).len(), 1);
        assert_eq!(step(1, false), 1, "map 1 waits: the classifier may still send it");
        assert_eq!(step(2, true), 1);
        assert_eq!(maps(&bus).len(), 3, "frame 2 came: 1 was dropped, so map 1 goes without it, map 2 with");
        // The classifier dropped a frame: maps no longer wait, while that drop is among the last
        // KEEP_UP_WINDOW maps, even though it labels each frame (just after its cloud).
        for k in 3..3 + KEEP_UP_WINDOW - 1 {
            assert_eq!(step(k, true), k + 1, "map {k} at once");
        }
        // Frame 1 has left the window: every recent frame was labelled, so maps wait again.
        let k = 2 + KEEP_UP_WINDOW;
        assert_eq!(step(k, true), k, "map {k} waits for its classifier frame again");
        assert_eq!(maps(&bus).len(), k + 1);
    }

    #[test]
    fn without_a_classifier_maps_stop_waiting_for_it() {
        let bus = MemoryBus::new();
        let _s = node(&bus);
        let wait = CostmapParams::read(&mut Params::new(&std::collections::HashMap::new())).classifier_wait_frames;
        // Each map waits until `wait` newer clouds are ready; after twice that many maps without
        // a classifier frame, they are published at once.
        let mut published = Vec::new();
        for k in 0..12 {
            stereo(&bus, 10.0 + k as f64 * 0.1);
            bus.spin();
            published.push(maps(&bus).len());
        }
        let expect: Vec<usize> = (0..12)
            .map(|k| {
                if k < wait {
                    0
                } else if k < 3 * wait {
                    k + 1 - wait
                } else {
                    k + 1
                }
            })
            .collect();
        assert_eq!(published, expect);
        // A classifier frame brings the wait back.
        classifier(&bus, 11.2, 100);
        stereo(&bus, 11.2);
        stereo(&bus, 11.3);
        bus.spin();
        assert_eq!(
            maps(&bus).len(),
            14,
            "11.2 with its frame, and 11.3 at once: the classifier has yet to show that it keeps up"
        );
    }

    #[test]
    fn a_bag_played_again_starts_a_fresh_map() {
        let bus = MemoryBus::new();
        let _s = stereo_node(&bus);
        for t in [10.0, 10.1, 10.2] {
            stereo(&bus, t);
        }
        bus.spin();
        assert_eq!(cost_at(&maps_full(&bus).pop().unwrap(), 3.02, 0.0), LETHAL, "the box 3 m ahead");
        // The clock goes back to 5 s and the robot is 3 m further back: the box is now at 0.02,
        // and 3.02 lies beyond what this cloud sees.
        bus.inject(TOPIC_TF, tfs(5.0, -3.0));
        bus.inject(TOPIC_LABELLED, cloud(5.0));
        bus.inject(TOPIC_PLANE, plane(5.0));
        bus.spin();
        let m = maps_full(&bus).pop().unwrap();
        assert_eq!(m.header.stamp.seconds(), 5.0);
        assert_eq!(cost_at(&m, 0.02, 0.0), LETHAL);
        assert_eq!(cost_at(&m, 3.02, 0.0), UNKNOWN, "the first pass's evidence is gone");
        assert!(status(&bus).iter().any(|s| s.starts_with("WARN: time jumped back")), "{:?}", status(&bus));
    }

    fn maps_full(bus: &MemoryBus) -> Vec<OccupancyGrid> {
        bus.published::<OccupancyGrid>(TOPIC_COSTMAP)
    }

    #[test]
    fn bad_inputs_are_reported_and_the_node_goes_on() {
        let bus = MemoryBus::new();
        // Maps at once: each bad input's report comes in the order it was sent.
        let _s = stereo_node(&bus);
        bus.inject(TOPIC_PLANE, plane(10.0));
        // A cloud with no tf yet: unknown frame.
        bus.inject(TOPIC_LABELLED, cloud(10.0));
        // NaN odometry in tf: refused.
        let mut nan = tfs(10.0, 0.0);
        nan.transforms[0].transform.translation.x = f64::NAN;
        bus.inject(TOPIC_TF, nan);
        bus.inject(TOPIC_TF, tfs(10.0, 0.0));
        // A plain stereo cloud (no heights), a truncated one, and a stale one.
        let mut plain = cloud(10.0);
        plain.fields.truncate(3);
        bus.inject(TOPIC_LABELLED, plain);
        let mut truncated = cloud(10.0);
        truncated.data.truncate(100);
        bus.inject(TOPIC_LABELLED, truncated);
        bus.inject(TOPIC_PLANE, plane(30.0));
        bus.inject(TOPIC_LABELLED, cloud(30.0));
        // Classifier images: wrong encoding, then a frame whose camera_info has another size.
        bus.inject(TOPIC_COST, image_msg(header("cam", 10.0), 320, 240, "rgb8", vec![0; 320 * 240 * 3]));
        bus.inject(TOPIC_COST, image_msg(header("cam", 10.0), 320, 240, "mono8", vec![150; 320 * 240]));
        bus.inject(TOPIC_CAMERA_INFO, CameraInfo { width: 32, ..info() });
        bus.inject(TOPIC_PLANE, ModelCoefficients { header: header("cam", 10.0), values: vec![f32::NAN; 4] });
        classifier(&bus, 10.0, 100);
        bus.inject(TOPIC_LABELLED, cloud(10.0));
        // And a good frame after all of it.
        bus.inject(TOPIC_CAMERA_INFO, info());
        classifier(&bus, 10.0, 100);
        bus.inject(TOPIC_LABELLED, cloud(10.0));
        bus.spin();
        let s = status(&bus);
        let expect = [
            "WARN: stale or missing tf, cloud not mapped: frame \"odom\" is unknown to tf",
            "ERROR: dropping labelled cloud: PointCloud2 has no \"height\" field",
            "ERROR: dropping labelled cloud: PointCloud2 data is 100 bytes",
            "WARN: stale or missing tf, cloud not mapped: tf base_link -> cam has nothing within 0.2 s of t = 30.000",
            "ERROR: dropping classifier image: image encoding \"rgb8\"",
            "ERROR: dropping classifier image: cost image holds 150",
            "ERROR: bad ground plane [NaN, NaN, NaN, NaN]",
            "WARN: classifier frame not mapped: camera_info is 32x240 but the classifier's images are 320x240",
            "OK: 300x300 map",
            "OK: 300x300 map",
        ];
        assert_eq!(s.len(), expect.len(), "{s:#?}");
        for (got, want) in s.iter().zip(expect) {
            assert!(got.starts_with(want), "{got:?} should start with {want:?}\nall: {s:#?}");
        }
        assert!(
            bus.logs().iter().any(|(l, t)| *l == Level::Error && t.contains("is not a valid transform")),
            "NaN tf logged"
        );
        let last = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
        assert_eq!(cost_at(&last, 2.0, 0.0), LETHAL, "the good classifier frame was fused");
    }
}
