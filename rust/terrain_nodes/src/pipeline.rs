//! The graph of `launch/graph.launch` in one process (#15): each node's logic, unchanged, on
//! one bus, each seeing it as roslaunch would wire it (`terrain_ros::names::Named`, the launch
//! file's remaps), with `terrain_stereo` in place of Debian's `stereo_image_proc`. On an
//! `InProcessBus` over ROS this is the one-process node (`terrain_perception`): stages on
//! threads of their own, frames between them by reference. On a `MemoryBus` it is the offline
//! pipeline (`terrain_nav run --bag`): every frame is processed before the next is read, and the
//! maps depend on the bag alone.

use crate::run::{retune_by, Retune};
use crate::{
    stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap, terrain_motor, terrain_planner, terrain_stereo,
};
use std::collections::HashMap;
use terrain_ros::names::Named;
use terrain_ros::params::{ParamSource, ParamSpec, ParamValue, Params};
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

/// The stages in graph order, by their node names (`/terrain_classifier`) less the slash: each
/// reads its parameters under that name in the one-process node (`~terrain_classifier/model_path`).
pub const STAGES: &[&str] = &[
    "terrain_stereo",
    "stereo_monitor",
    "stereo_ground",
    "terrain_classifier",
    "terrain_costmap",
    "terrain_planner",
    "terrain_motor",
];

/// Every stage's parameters as read, and every problem found (all of them, for one report).
pub struct ReadParams {
    pub params: Result<PipelineParams, Vec<String>>,
    /// `~<stage>/<name> = value (set|default): doc`, every stage's, in graph order.
    pub echo: Vec<String>,
    /// What each tunable stage declared, for live tuning: (stage, its specs).
    pub specs: Vec<(&'static str, Vec<ParamSpec>)>,
    /// Every parameter some stage reads, as `<stage>/<name>` (to tell a typo from a setting).
    pub known: Vec<String>,
}

impl PipelineParams {
    /// Every stage's parameters from `source`, each under its stage's name (see [`STAGES`]).
    /// Unset ones take their defaults, which are `graph.launch`'s too, so a ROS replay and the
    /// offline run map alike (`tests/offline_matches_ros.rs`).
    pub fn read(source: &dyn ParamSource) -> ReadParams {
        let (mut echo, mut errors, mut specs) = (Vec::new(), Vec::new(), Vec::new());
        let mut stage = |name: &'static str, read: &mut dyn FnMut(&mut Params)| {
            let mut p = Params::scoped(source, &format!("{name}/"));
            read(&mut p);
            specs.push((name, p.specs().to_vec()));
            match p.finish() {
                Ok(lines) => echo.extend(lines),
                Err(e) => errors.extend(e.0),
            }
        };
        let (mut stereo, mut monitor, mut ground, mut classifier, mut costmap, mut planner, mut motor) =
            (None, None, None, None, None, None, None);
        stage(STAGES[0], &mut |p| stereo = Some(terrain_stereo::StereoParams::read(p)));
        stage(STAGES[1], &mut |p| monitor = Some(stereo_monitor::MonitorParams::read(p)));
        stage(STAGES[2], &mut |p| ground = Some(stereo_ground::GroundNodeParams::read(p)));
        stage(STAGES[3], &mut |p| classifier = Some(terrain_classifier::ClassifierParams::read(p)));
        stage(STAGES[4], &mut |p| costmap = Some(terrain_costmap::CostmapParams::read(p)));
        stage(STAGES[5], &mut |p| planner = Some(terrain_planner::PlannerNodeParams::read(p)));
        stage(STAGES[6], &mut |p| motor = Some(terrain_motor::MotorParams::read(p)));
        let params = match (stereo, monitor, ground, classifier, costmap, planner, motor) {
            (
                Some(stereo),
                Some(monitor),
                Some(ground),
                Some(classifier),
                Some(costmap),
                Some(planner),
                Some(motor),
            ) if errors.is_empty() => {
                Ok(PipelineParams { stereo, monitor, ground, classifier, costmap, planner, motor })
            }
            _ => Err(errors),
        };
        let known = specs.iter().flat_map(|(stage, s)| s.iter().map(move |p| format!("{stage}/{}", p.name))).collect();
        specs.retain(|(name, _)| matches!(*name, "terrain_classifier" | "terrain_costmap" | "terrain_motor"));
        ReadParams { params, echo, specs, known }
    }

    /// Every stage's defaults with `classifier` values set (e.g. `model_path`, `backbone`); an
    /// invalid value is an error naming it.
    pub fn with_classifier(classifier: &[(&str, ParamValue)]) -> Result<PipelineParams, String> {
        let set: HashMap<String, ParamValue> =
            classifier.iter().map(|(k, v)| (format!("terrain_classifier/{k}"), v.clone())).collect();
        PipelineParams::read(&set).params.map_err(|e| e.join("; "))
    }
}

/// How new parameters reach the tunable stages while they run (see [`crate::run::tune`]).
pub struct Retunes {
    pub classifier: Retune<terrain_classifier::ClassifierParams>,
    pub costmap: Retune<terrain_costmap::CostmapParams>,
    pub motor: Retune<terrain_motor::MotorParams>,
}

/// The running nodes: keep it alive, and [`Pipeline::tick`] it as time passes (the motor
/// sends commands at its own rate, as its binary does).
pub struct Pipeline<B: Bus> {
    _subscriptions: Vec<Subscription>,
    motor: std::sync::Arc<std::sync::Mutex<terrain_motor::Motor>>,
    motor_bus: Named<B>,
    ticker: terrain_motor::Ticker,
    /// Taken by a process that serves live tuning (the one-process node).
    pub retunes: Option<Retunes>,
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
    let right_info = cam("right/camera_info");
    subs.extend(
        stereo_ground::start(
            &named("/stereo_ground", &[("points2", &points), ("right/camera_info", &right_info)]),
            p.ground,
        )
        .map_err(|x| failed("stereo_ground", x))?,
    );
    let classifier = named(
        "/terrain_classifier",
        &[("image", &rect), ("labelled_cloud", "/stereo_ground/labelled_cloud"), ("camera_info", &left_info)],
    );
    let classifier =
        terrain_classifier::start_tunable(&classifier, p.classifier).map_err(|x| failed("terrain_classifier", x))?;
    subs.extend(classifier.subscriptions);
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
    let costmap = terrain_costmap::start_tunable(&costmap, p.costmap).map_err(|x| failed("terrain_costmap", x))?;
    subs.extend(costmap.subscriptions);
    let planner = named("/terrain_planner", &[("costmap", "/terrain_costmap/costmap")]);
    subs.extend(terrain_planner::start(&planner, p.planner).map_err(|x| failed("terrain_planner", x))?);
    let motor_bus = named("/terrain_motor", &[("path", "/terrain_planner/path"), ("goal", "/terrain_planner/goal")]);
    let ticker = terrain_motor::Ticker::new(p.motor.rate_hz, bus.now().seconds());
    let (motor, s) = terrain_motor::start(&motor_bus, p.motor).map_err(|x| failed("terrain_motor", x))?;
    subs.extend(s);
    let retunes = Retunes {
        classifier: classifier.retune,
        costmap: costmap.retune,
        motor: retune_by(&motor, terrain_motor::Motor::retune),
    };
    Ok(Pipeline { _subscriptions: subs, motor, motor_bus, ticker, retunes: Some(retunes) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_stage_reads_its_parameters_under_its_name_and_every_problem_is_reported() {
        let set: HashMap<String, ParamValue> = [
            ("terrain_costmap/size_m", ParamValue::Float(20.0)),
            ("terrain_classifier/threads", ParamValue::Int(2)),
            ("terrain_stereo/max_depth_m", ParamValue::Float(9.0)),
            // Another stage's name: no stage reads it.
            ("size_m", ParamValue::Float(3.0)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let read = PipelineParams::read(&set);
        let p = read.params.unwrap();
        assert_eq!((p.costmap.size_m, p.classifier.threads, p.stereo.max_depth_m), (20.0, 2, 9.0));
        assert!(read.echo.iter().any(|l| l.starts_with("~terrain_costmap/size_m = 20 (set)")), "{:?}", read.echo);
        assert!(read.echo.iter().any(|l| l.starts_with("~terrain_planner/")), "every stage is echoed");
        let tunable: Vec<&str> = read.specs.iter().map(|(s, _)| *s).collect();
        assert_eq!(tunable, ["terrain_classifier", "terrain_costmap", "terrain_motor"]);

        let bad: HashMap<String, ParamValue> = [
            ("terrain_motor/max_speed_mps", ParamValue::Float(-1.0)),
            ("terrain_costmap/size_m", ParamValue::Str("big".into())),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let errors = PipelineParams::read(&bad).params.err().unwrap();
        assert_eq!(errors.len(), 2, "{errors:?}");
        assert!(errors.iter().any(|e| e.starts_with("~terrain_motor/max_speed_mps = -1 is outside")), "{errors:?}");
        assert!(errors.iter().any(|e| e.starts_with("~terrain_costmap/size_m must be a number")), "{errors:?}");
    }
}
