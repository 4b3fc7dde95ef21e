//! Cost map fusion (§2, §5.2): stereo heights from the labelled cloud and the classifier's
//! per-pixel costs, placed in a rolling odom grid through tf and the camera model, turned into
//! costs by the layers of `~layers` (by default the paper's fusion rule, then inflation by the
//! robot's half-width: `terrain_map::layers`) and published as a costmap_2d-style
//! `nav_msgs/OccupancyGrid` after every stereo frame.
//!
//! Classifier frames are matched to stereo by stamp: the cost and confidence images of one frame
//! are fused together (a cost pixel may say "untaught": the fusion layer's `~untaught_cost`), each pixel placed at its stereo point where stereo saw it and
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

use crate::node::Running;
use crate::report::{kv, LogOnChange, Reporter};
use crate::run::retune_by;
use crate::stamp_sync::{Assembler, KeepUp, Ordered, Recent};
use nalgebra::{Point3, Vector3};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use terrain_core::cost::{LETHAL, NO_COST_PIXEL, UNKNOWN, UNTAUGHT_COST_PIXEL};
use terrain_map::fusion::ClassifierVote;
use terrain_map::layers::stereo_only::StereoOnly;
use terrain_map::layers::{CostLayer, KeptCosts, LayerStack};
use terrain_map::project::{add_classifier_votes, add_stereo_points, Placement};
use terrain_map::rolling_grid::RollingGrid;
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::{camera_from_info, f32_image, labelled_from_msg, mono8_image, occupancy_grid_msg};
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::nav_msgs::OccupancyGrid;
use terrain_ros::msgs::pcl_msgs::ModelCoefficients;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, Image, PointCloud2};
use terrain_ros::msgs::std_msgs::Header;
use terrain_ros::msgs::tf2_msgs::TFMessage;
use terrain_ros::sense::frame_stamp_problem;
use terrain_ros::tf::TfBuffer;
use terrain_ros::{Bus, BusError, Publisher, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// The name of its `/diagnostics` entry, one per input it judged (what `replay_bench` and the
/// main job count frames by).
pub const DIAGNOSTIC: &str = "terrain_nav: cost map";
/// Inputs (remap to the stereo ground node's and the classifier's topics).
pub const TOPIC_LABELLED: &str = "labelled_cloud";
pub const TOPIC_PLANE: &str = "ground_plane";
pub const TOPIC_COST: &str = "cost";
pub const TOPIC_CONFIDENCE: &str = "confidence";
/// The left camera's info: the model the classifier's pixels are projected through.
pub const TOPIC_CAMERA_INFO: &str = "camera_info";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_TF_STATIC: &str = "/tf_static";
/// The cost map of `~layers` (by default fused and inflated: what the planner and `move_base`
/// consume).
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
/// Classifier frames gathering their two images at once; the oldest incomplete one goes.
const INCOMPLETE_CLASSIFIER_FRAMES: usize = 3;
/// Maps whose classifier frames tell whether the classifier keeps up: one it skipped among the
/// last this many, and maps stop waiting for it (waiting buys nothing once frames are dropped,
/// and would hold stereo's obstacles back by the classifier's latency).
const KEEP_UP_WINDOW: usize = 10;

mod params;
pub use params::{tunable, CostmapParams};

mod camera_models;
mod classifier_frames;
mod mapping;
mod publish;
use camera_models::{Arrival, CameraModels};
use classifier_frames::{confidence_part, cost_part, ClassifierFrame, Part};

/// A labelled cloud, decoded when it arrived (a malformed one is reported at once).
struct Cloud {
    header: Header,
    points: Vec<Point3<f32>>,
    heights: Vec<f32>,
    /// Mapped without its ground plane: it never came.
    without_plane: bool,
}

struct Plane {
    normal: Vector3<f64>,
    d: f64,
}

struct CostmapNode {
    params: CostmapParams,
    tf: TfBuffer,
    grid: Option<RollingGrid>,
    /// The `~layers` map and the stereo-only map as last published, each redone where the grid
    /// changed since (`LayerStack::update`).
    kept_costmap: KeptCosts,
    kept_stereo_only: KeptCosts,
    /// The stereo-only map's stack: the one layer.
    stereo_only_layers: LayerStack,
    /// The left camera's models by stamp: each classifier frame is projected through its own.
    cameras: CameraModels,
    planes: Recent<rosrust::Time, Plane>,
    /// Points of the clouds mapped lately, for the depth of the classifier frame of their stamp.
    clouds: Recent<rosrust::Time, Vec<Point3<f32>>>,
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

impl CostmapNode {
    fn error<B: Bus>(&mut self, bus: &B, header: &Header, level: i8, what: &str) {
        self.reporter.problem(bus, header.stamp, &header.frame_id, level, what);
    }

    fn on_tf<B: Bus>(&mut self, bus: &B, msg: TFMessage, fixed: bool) {
        let jumps = self.tf.jumps_back;
        let errors = if fixed { self.tf.insert_static(&msg) } else { self.tf.insert_at(&msg, bus.now().seconds()) };
        if self.tf.jumps_back != jumps {
            let from = self.tf.jumped_from_s - terrain_ros::tf::JUMP_BACK_S;
            self.start_over(rosrust::Time::from_nanos((from.max(0.0) * 1e9) as i64));
            let header = msg.transforms.first().map(|t| t.header.clone()).unwrap_or_default();
            self.error(
                bus,
                &header,
                DiagnosticStatus::WARN,
                "time jumped back (a bag played again?): tf, the map and the frames waiting were cleared",
            );
        }
        for e in errors {
            self.reporter.count("tf_refused");
            self.tf_errors.log(bus, Level::Error, format!("ignoring {e}"));
        }
        self.advance(bus);
    }

    /// Forgets everything time-bound, as after a restart: the map, and the frames, models and
    /// planes stamped `from` or later, which belong to the last run (tf has cleared its own
    /// history). What came stamped before `from` is the new run's first, which arrived while tf
    /// made sure time had jumped: kept, so the new run's maps do not depend on that moment.
    fn start_over(&mut self, from: rosrust::Time) {
        self.grid = None;
        self.cameras.keep_before(from);
        self.planes.keep_before(from);
        self.clouds.keep_before(from);
        self.classifier.keep_before(from);
        self.labelled.keep_before(from);
        self.keep_up.keep_before(from);
        self.waiting.retain(|c| c.header.stamp < from);
        self.ready.retain(|c| c.header.stamp < from);
    }

    /// Queues a cloud; it is mapped once tf has reached its stamp and its plane has come, so
    /// the map does not depend on which message arrived first.
    fn on_cloud<B: Bus>(&mut self, bus: &B, msg: &PointCloud2) {
        // A frame of no time has no tf, no classifier frame and no stamp for its map (#39).
        let decoded = match frame_stamp_problem(msg.header.stamp) {
            Some(why) => Err(why),
            None => labelled_from_msg(msg).map_err(|e| e.to_string()),
        };
        let (cloud, heights) = match decoded {
            Ok(x) => x,
            Err(e) => {
                self.reporter.count("clouds_refused");
                return self.error(bus, &msg.header, DiagnosticStatus::ERROR, &format!("dropping labelled cloud: {e}"));
            }
        };
        self.cameras.frame_seen(msg.header.stamp);
        self.waiting.push_back(Cloud {
            header: msg.header.clone(),
            points: cloud.points,
            heights,
            without_plane: false,
        });
        if self.waiting.len() > WAITING_CLOUDS {
            let old = self.waiting.pop_front().unwrap();
            if self.tf_state(&old.header) == TfState::NotYet {
                self.reporter.count("clouds_unmapped");
                self.error(
                    bus,
                    &old.header,
                    DiagnosticStatus::WARN,
                    &format!("cloud not mapped: tf did not reach its stamp while {WAITING_CLOUDS} newer clouds came"),
                );
            } else {
                self.error(bus, &old.header, DiagnosticStatus::WARN, &format!("no ground plane came with the cloud while {WAITING_CLOUDS} newer clouds came (is ground_plane remapped to stereo_ground's?): mapped without it"));
                self.ready.push_back(Cloud { without_plane: true, ..old });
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
                let _ = self.fuse_reporting(bus, &late);
            }
            self.keep_up.primary_taken(own);
            let t0 = Instant::now();
            let header = cloud.header.clone();
            let without_plane = cloud.without_plane;
            let Some(points) = self.map_cloud(bus, cloud) else { continue };
            self.keep_up.primary_used(t);
            // A map that lacks what its frame should have given is no OK map (#39).
            let mut degraded = without_plane.then(|| "its ground plane never came".to_string());
            if own {
                let f = self.labelled.pop_at(t).expect("the frame of this stamp is the oldest left");
                if let Some(e) = self.fuse_reporting(bus, &f) {
                    degraded = Some(format!("its classifier frame is not in it: {e}"));
                }
            }
            let mapped_ms = t0.elapsed().as_secs_f64() * 1e3;
            self.publish(bus, &header, points, mapped_ms, t0, degraded);
        }
    }

    /// Keeps a camera model for the frame of its stamp; nonsense is refused, strays counted.
    fn on_camera_info<B: Bus>(&mut self, bus: &B, msg: CameraInfo) {
        let camera = match camera_from_info(&msg) {
            Ok(c) => c,
            Err(e) => {
                self.reporter.count("camera_infos_refused");
                return self.error(bus, &msg.header, DiagnosticStatus::ERROR, &format!("camera_info refused: {e}"));
            }
        };
        for arrival in self.cameras.insert(msg.header.stamp, camera) {
            match arrival {
                Arrival::Unmatched(_) => self.reporter.count("camera_infos_unmatched"),
                Arrival::Disagrees { in_use } => {
                    self.reporter.count("camera_infos_disagreeing");
                    let what = format!(
                        "a camera_info disagrees with the model in use (fx {} cx {} cy {} {}x{}, in use fx {} cx {} cy {} {}x{}): \
                         used only for a frame of its own stamp",
                        camera.fx, camera.cx, camera.cy, camera.width, camera.height,
                        in_use.fx, in_use.cx, in_use.cy, in_use.width, in_use.height
                    );
                    self.error(bus, &msg.header, DiagnosticStatus::WARN, &what);
                }
            }
        }
    }

    fn on_plane<B: Bus>(&mut self, bus: &B, msg: ModelCoefficients) {
        let v = &msg.values;
        let ok = v.len() == 4
            && v.iter().all(|x| x.is_finite())
            && ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() - 1.0).abs() < 1e-3;
        if !ok {
            self.reporter.count("planes_refused");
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
}

/// Wires the node to `bus`; keep the returned subscriptions alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: CostmapParams) -> Result<Vec<Subscription>, BusError> {
    start_tunable(bus, params).map(|s| s.subscriptions)
}

/// As [`start`], with the way new [`tunable`] values reach the node: the next map is made with
/// them (the cells keep what they observed, so the whole map shows the change at once).
pub fn start_tunable<B: Bus>(bus: &B, params: CostmapParams) -> Result<Running<CostmapParams>, BusError> {
    let mut tf = TfBuffer::default();
    tf.tolerance_s = params.tf_tolerance_s;
    let wait = params.classifier_wait_frames;
    let node = Arc::new(Mutex::new(CostmapNode {
        params,
        tf,
        grid: None,
        kept_costmap: KeptCosts::default(),
        kept_stereo_only: KeptCosts::default(),
        stereo_only_layers: LayerStack::parse(StereoOnly.name()).expect("the stereo-only layer is registered"),
        cameras: CameraModels::default(),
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
        reporter: Reporter::new(bus, DIAGNOSTIC)?,
        fused_frames: 0,
    }));
    let wire = |n: &Arc<Mutex<CostmapNode>>| (n.clone(), bus.clone());
    let mut subs = Vec::new();
    // What the node was too busy to take is counted under `kind` (its queue dropped the oldest).
    let keep = |subs: &mut Vec<Subscription>, kind: &'static str, s: Subscription| {
        node.lock().unwrap_or_else(|e| e.into_inner()).reporter.watch(kind, &s);
        subs.push(s);
    };
    for (topic, fixed) in [(TOPIC_TF, false), (TOPIC_TF_STATIC, true)] {
        let (n, b) = wire(&node);
        let s = bus.subscribe(topic, 100, move |m: TFMessage| {
            crate::guard::call(&n, &b, "a tf message", |n| n.on_tf(&b, m, fixed))
        })?;
        keep(&mut subs, "tf_skipped", s);
    }
    let (n, b) = wire(&node);
    // Queue 10: each frame's own camera_info must still be here when the frame is fused.
    let s = bus.subscribe(TOPIC_CAMERA_INFO, 10, move |m: CameraInfo| {
        crate::guard::call(&n, &b, "a camera info", |n| n.on_camera_info(&b, m))
    })?;
    keep(&mut subs, "camera_infos_skipped", s);
    let (n, b) = wire(&node);
    let s = bus.subscribe(TOPIC_PLANE, 10, move |m: ModelCoefficients| {
        crate::guard::call(&n, &b, "a ground plane", |n| n.on_plane(&b, m))
    })?;
    keep(&mut subs, "planes_skipped", s);
    let (n, b) = wire(&node);
    // Queue 5, as stereo_ground: a hiccup must not drop a frame of the map.
    let s = bus.subscribe_ref(TOPIC_LABELLED, 5, move |m: &PointCloud2| {
        crate::guard::call(&n, &b, "a labelled cloud", |n| n.on_cloud(&b, m))
    })?;
    keep(&mut subs, "clouds_skipped", s);
    for (topic, part) in
        [(TOPIC_COST, cost_part as fn(&Image) -> Result<Part, String>), (TOPIC_CONFIDENCE, confidence_part)]
    {
        let (n, b) = wire(&node);
        let s = bus.subscribe_ref(topic, 2, move |m: &Image| {
            crate::guard::call(&n, &b, "a classifier image", |n| n.on_classifier_part(&b, m, part))
        })?;
        keep(&mut subs, "classifier_images_skipped", s);
    }
    Ok(Running::tunable(
        subs,
        retune_by(&node, |n: &mut CostmapNode, p| {
            n.keep_up.set_wait(p.classifier_wait_frames);
            n.params = p
        }),
    ))
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct TerrainCostmap;

impl crate::node::Node for TerrainCostmap {
    const NAME: &'static str = "terrain_costmap";
    type Params = CostmapParams;
    fn tunable() -> Vec<&'static str> {
        tunable()
    }
    fn read(p: &mut terrain_ros::params::Params) -> CostmapParams {
        CostmapParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: CostmapParams) -> Result<Running<CostmapParams>, String> {
        start_tunable(bus, params).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests;
