//! The graph of `launch/graph.launch` in one process (#15): each node's logic, unchanged, on
//! one bus, each seeing it as roslaunch would wire it (`terrain_ros::names::Named`, the launch
//! file's remaps), with `terrain_stereo` in place of Debian's `stereo_image_proc`. On a
//! `MemoryBus` this is the offline pipeline (`terrain_nav run --bag`): messages pass by
//! reference, every frame is processed before the next is read, and the maps depend on the
//! bag alone.

use crate::{
    stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap, terrain_motor, terrain_planner, terrain_stereo,
};
use std::collections::HashMap;
use terrain_ros::names::Named;
use terrain_ros::params::{ParamValue, Params};
use terrain_ros::{Bus, Subscription};

/// Every node's parameters.
#[derive(Debug, Clone)]
pub struct PipelineParams {
    pub stereo: terrain_stereo::StereoParams,
    pub monitor: stereo_monitor::MonitorParams,
    pub ground: stereo_ground::GroundNodeParams,
    pub classifier: terrain_classifier::ClassifierParams,
    pub costmap: terrain_costmap::CostmapParams,
    pub planner: terrain_planner::PlannerNodeParams,
    pub motor: terrain_motor::MotorParams,
}

impl PipelineParams {
    /// Every node's defaults (they are `graph.launch`'s defaults too, so a ROS replay and the
    /// offline run map alike: `tests/offline_matches_ros.rs`), with `classifier` values set (e.g. `model_path`, `backbone`);
    /// an invalid value is an error naming it.
    pub fn with_classifier(classifier: &[(&str, ParamValue)]) -> Result<PipelineParams, String> {
        fn read<P>(
            set: &HashMap<String, ParamValue>,
            node: &str,
            f: impl FnOnce(&mut Params) -> P,
        ) -> Result<P, String> {
            let mut p = Params::new(set);
            let v = f(&mut p);
            p.finish().map(|_| v).map_err(|e| format!("{node}: {e}"))
        }
        let none = HashMap::new();
        let set: HashMap<String, ParamValue> = classifier.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        Ok(PipelineParams {
            stereo: read(&none, "terrain_stereo", terrain_stereo::StereoParams::read)?,
            monitor: read(&none, "stereo_monitor", stereo_monitor::MonitorParams::read)?,
            ground: read(&none, "stereo_ground", stereo_ground::GroundNodeParams::read)?,
            classifier: read(&set, "terrain_classifier", terrain_classifier::ClassifierParams::read)?,
            costmap: read(&none, "terrain_costmap", terrain_costmap::CostmapParams::read)?,
            planner: read(&none, "terrain_planner", terrain_planner::PlannerNodeParams::read)?,
            motor: read(&none, "terrain_motor", terrain_motor::MotorParams::read)?,
        })
    }
}

/// The running nodes: keep it alive, and [`Pipeline::tick`] it as time passes (the motor
/// sends commands at its own rate, as its binary does).
pub struct Pipeline<B: Bus> {
    _subscriptions: Vec<Subscription>,
    motor: std::sync::Arc<std::sync::Mutex<terrain_motor::Motor>>,
    motor_bus: Named<B>,
    ticker: terrain_motor::Ticker,
}

impl<B: Bus> Pipeline<B> {
    /// The motor's command when one is due at `now`.
    pub fn tick(&mut self, now: rosrust::Time) {
        if self.ticker.due(now.seconds()) {
            self.motor.lock().unwrap_or_else(std::sync::PoisonError::into_inner).tick(&self.motor_bus, now);
        }
    }
}

fn failed(node: &str, e: impl std::fmt::Display) -> String {
    format!("{node}: {e}")
}

/// Starts every node on `bus`, the camera's topics under `camera` (e.g. `/stereo`).
pub fn start<B: Bus>(bus: &B, camera: &str, p: PipelineParams) -> Result<Pipeline<B>, String> {
    let cam = |t: &str| format!("{camera}/{t}");
    let (points, left_info, rect) = (cam("points2"), cam("left/camera_info"), cam("left/image_rect_color"));
    let named = |node: &str, remaps: &[(&str, &str)]| Named::new(bus.clone(), node, remaps);
    let mut subs = Vec::new();
    let stereo_in = [
        ("left/image_raw", cam("left/image_raw")),
        ("right/image_raw", cam("right/image_raw")),
        ("left/camera_info", left_info.clone()),
        ("right/camera_info", cam("right/camera_info")),
        ("left/image_rect_color", rect.clone()),
        ("points2", points.clone()),
    ];
    let stereo_remaps: Vec<(&str, &str)> = stereo_in.iter().map(|(f, t)| (*f, t.as_str())).collect();
    subs.extend(
        terrain_stereo::start(&named(&cam("terrain_stereo"), &stereo_remaps), p.stereo)
            .map_err(|x| failed("terrain_stereo", x))?,
    );
    subs.push(
        stereo_monitor::start(&named("/stereo_monitor", &[("points2", &points)]), p.monitor)
            .map_err(|x| failed("stereo_monitor", x))?,
    );
    subs.push(
        stereo_ground::start(&named("/stereo_ground", &[("points2", &points)]), p.ground)
            .map_err(|x| failed("stereo_ground", x))?,
    );
    let classifier = named(
        "/terrain_classifier",
        &[("image", &rect), ("labelled_cloud", "/stereo_ground/labelled_cloud"), ("camera_info", &left_info)],
    );
    subs.extend(terrain_classifier::start(&classifier, p.classifier).map_err(|x| failed("terrain_classifier", x))?);
    let costmap = named(
        "/terrain_costmap",
        &[
            ("labelled_cloud", "/stereo_ground/labelled_cloud"),
            ("ground_plane", "/stereo_ground/ground_plane"),
            ("cost", "/terrain_classifier/cost"),
            ("confidence", "/terrain_classifier/confidence"),
            ("novelty", "/terrain_classifier/novelty"),
            ("camera_info", &left_info),
        ],
    );
    subs.extend(terrain_costmap::start(&costmap, p.costmap).map_err(|x| failed("terrain_costmap", x))?);
    let planner = named("/terrain_planner", &[("costmap", "/terrain_costmap/costmap")]);
    subs.extend(terrain_planner::start(&planner, p.planner).map_err(|x| failed("terrain_planner", x))?);
    let motor_bus = named("/terrain_motor", &[("path", "/terrain_planner/path"), ("goal", "/terrain_planner/goal")]);
    let ticker = terrain_motor::Ticker::new(p.motor.rate_hz, bus.now().seconds());
    let (motor, s) = terrain_motor::start(&motor_bus, p.motor).map_err(|x| failed("terrain_motor", x))?;
    subs.extend(s);
    Ok(Pipeline { _subscriptions: subs, motor, motor_bus, ticker })
}
