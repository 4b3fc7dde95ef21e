//! The one-process graph ([`crate::pipeline`]) fed from a bag without a roscore: each message
//! onto an in-memory bus at its bag time, and every callback it causes run before the next is
//! read, so every stereo frame is labelled and the maps depend on the bag alone (what a ROS
//! replay slow enough to label every frame gives; `tests/offline_matches_ros.rs`).

use crate::pipeline::{self, PipelineParams};
use std::collections::BTreeMap;
use std::path::Path;
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::geometry_msgs::PoseStamped;
use terrain_ros::msgs::nav_msgs::Odometry;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, Image, NavSatFix};
use terrain_ros::msgs::tf2_msgs::TFMessage;
use terrain_ros::{Bus, MemoryBus};

pub struct OfflineOptions<'a> {
    pub bag: &'a Path,
    /// Namespace of the camera's topics in the bag (`/stereo`).
    pub camera: &'a str,
    /// A goal in odom (x, y) [m], sent as rviz's 2D Nav Goal before the first message.
    pub goal: Option<(f64, f64)>,
    /// Only the bag's first this many seconds [s].
    pub seconds: Option<f64>,
}

/// What was read.
#[derive(Debug, Default)]
pub struct OfflineReport {
    /// Messages the graph took, and those of other types by type (not fed).
    pub messages: usize,
    pub skipped: BTreeMap<String, usize>,
    /// Bag time from the first message to the last one fed [s].
    pub bag_seconds: f64,
}

/// A bag message onto the bus by its type; false for a type the graph does not take.
fn inject(bus: &MemoryBus, topic: &str, msg_type: &str, data: &[u8]) -> Result<bool, String> {
    let bad = |e: std::io::Error| format!("{topic} ({msg_type}): {e}");
    match msg_type {
        "sensor_msgs/Image" => bus.inject(topic, decode::<Image>(data).map_err(bad)?),
        "sensor_msgs/CameraInfo" => bus.inject(topic, decode::<CameraInfo>(data).map_err(bad)?),
        "tf2_msgs/TFMessage" => bus.inject(topic, decode::<TFMessage>(data).map_err(bad)?),
        "nav_msgs/Odometry" => bus.inject(topic, decode::<Odometry>(data).map_err(bad)?),
        "sensor_msgs/NavSatFix" => bus.inject(topic, decode::<NavSatFix>(data).map_err(bad)?),
        _ => return Ok(false),
    }
    Ok(true)
}

/// Runs the bag through the graph; after each message fed, `each(bus, bag_seconds)` may take
/// what was published ([`MemoryBus::drain_published`]); whatever it leaves is forgotten, so a
/// long bag does not pile up clouds in memory.
pub fn run_bag(
    opts: &OfflineOptions,
    params: PipelineParams,
    mut each: impl FnMut(&MemoryBus, f64),
) -> Result<OfflineReport, String> {
    let bus = MemoryBus::new();
    let mut graph = pipeline::start(&bus, opts.camera, params)?;
    if let Some((x, y)) = opts.goal {
        let mut g = PoseStamped::default();
        g.header.frame_id = "odom".into();
        (g.pose.position.x, g.pose.position.y, g.pose.orientation.w) = (x, y, 1.0);
        bus.inject("/move_base_simple/goal", g);
        bus.spin();
    }
    let mut report = OfflineReport::default();
    let mut start = None;
    let reader = terrain_bag::BagReader::open(opts.bag).map_err(|e| format!("{}: {e}", opts.bag.display()))?;
    for m in reader {
        let m = m.map_err(|e| format!("{}: {e}", opts.bag.display()))?;
        let t = m.time.as_secs_f64();
        let t0 = *start.get_or_insert(t);
        if opts.seconds.is_some_and(|s| t - t0 > s) {
            break;
        }
        bus.set_now(t);
        if !inject(&bus, &m.topic, &m.msg_type, &m.data)? {
            *report.skipped.entry(m.msg_type).or_default() += 1;
            continue;
        }
        report.messages += 1;
        report.bag_seconds = t - t0;
        bus.spin();
        graph.tick(bus.now());
        bus.spin();
        each(&bus, report.bag_seconds);
        bus.forget_published();
    }
    Ok(report)
}
