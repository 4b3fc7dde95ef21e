//! One replay: a bag through `replay.launch` on a private master, with chosen topics recorded.

use crate::cpu::{CpuSnapshot, CpuUse};
use crate::ros_graph::RosGraph;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Topics a replay records by default: what the graph produces that people and tests look at.
pub const OUTPUT_TOPICS: &[&str] = &[
    "/stereo/points2",
    "/stereo/left/image_rect_color",
    "/stereo/left/camera_info",
    "/stereo_ground/labelled_cloud",
    "/stereo_ground/ground_plane",
    "/diagnostics",
    "/stereo_monitor/status",
    "/stereo_ground/status",
    "/terrain_classifier/labels",
    "/terrain_classifier/overlay",
    "/terrain_classifier/model_info",
    "/terrain_costmap/costmap",
    "/terrain_costmap/stereo_only",
    "/terrain_costmap/status",
    "/terrain_planner/path",
    "/terrain_planner/goal",
    "/terrain_planner/status",
    "/terrain_motor/cmd_vel",
    "/terrain_motor/status",
];

/// (topic, node): what graph.launch (in replay.launch and robot.launch) wires into each node
/// from the camera and from the other nodes, with Debian's stereo_image_proc as the stereo
/// stage; a replay waits for all of them before playback. [`graph_inputs`] gives either graph's.
pub const GRAPH_INPUTS: &[(&str, &str)] = &[
    ("/stereo/left/image_raw", "/stereo/stereo_image_proc"),
    ("/stereo/right/image_raw", "/stereo/stereo_image_proc"),
    ("/stereo/points2", "/stereo_ground"),
    ("/stereo/points2", "/stereo_monitor"),
    ("/stereo/left/image_rect_color", "/terrain_classifier"),
    ("/stereo_ground/labelled_cloud", "/terrain_costmap"),
    ("/stereo_ground/ground_plane", "/terrain_costmap"),
    ("/terrain_classifier/cost", "/terrain_costmap"),
    ("/terrain_classifier/confidence", "/terrain_costmap"),
    ("/stereo/left/camera_info", "/terrain_costmap"),
    ("/tf", "/terrain_costmap"),
    ("/terrain_costmap/costmap", "/terrain_planner"),
    ("/tf", "/terrain_planner"),
    ("/terrain_planner/path", "/terrain_motor"),
    ("/odom", "/terrain_motor"),
];

/// terrain_stereo's node name in graph.launch with `stereo_in_process:=true`.
pub const STEREO_IN_PROCESS_NODE: &str = "/stereo/terrain_stereo";

/// What terrain_stereo takes in stereo_image_proc's place: the raw pair and, since it pairs
/// each image with its calibration, both camera_infos from the first frame.
const STEREO_IN_PROCESS_INPUTS: &[(&str, &str)] = &[
    ("/stereo/left/image_raw", STEREO_IN_PROCESS_NODE),
    ("/stereo/right/image_raw", STEREO_IN_PROCESS_NODE),
    ("/stereo/left/camera_info", STEREO_IN_PROCESS_NODE),
    ("/stereo/right/camera_info", STEREO_IN_PROCESS_NODE),
];

/// The one-process node's name in graph.launch with `one_process:=true`.
pub const ONE_PROCESS_NODE: &str = "/terrain_perception";

/// What the one process takes from ROS: the camera and the robot's motion; every topic between
/// its stages stays inside it.
const ONE_PROCESS_INPUTS: &[(&str, &str)] = &[
    ("/stereo/left/image_raw", ONE_PROCESS_NODE),
    ("/stereo/right/image_raw", ONE_PROCESS_NODE),
    ("/stereo/left/camera_info", ONE_PROCESS_NODE),
    ("/stereo/right/camera_info", ONE_PROCESS_NODE),
    ("/tf", ONE_PROCESS_NODE),
    ("/odom", ONE_PROCESS_NODE),
];

/// Which of graph.launch's graphs runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Graph {
    /// Separate nodes, Debian's stereo_image_proc as the stereo stage (graph.launch's default;
    /// robot.launch and replay.launch start the one process unless told `one_process:=false`).
    StereoImageProc,
    /// Separate nodes, terrain_stereo as the stereo stage (`stereo_in_process:=true`).
    TerrainStereo,
    /// Every stage in one process, terrain_perception (`one_process:=true`).
    OneProcess,
}

impl Graph {
    pub const ALL: [Graph; 3] = [Graph::StereoImageProc, Graph::TerrainStereo, Graph::OneProcess];

    /// Its name on command lines and in reports: `debian`, `terrain`, `process`.
    pub fn name(self) -> &'static str {
        match self {
            Graph::StereoImageProc => "debian",
            Graph::TerrainStereo => "terrain",
            Graph::OneProcess => "process",
        }
    }

    /// The graph of that [`Graph::name`]; an error naming every graph otherwise.
    pub fn by_name(name: &str) -> Result<Graph, String> {
        Graph::ALL.into_iter().find(|g| g.name() == name).ok_or_else(|| {
            let all: Vec<&str> = Graph::ALL.iter().map(|g| g.name()).collect();
            format!("{name:?} is none of {}", all.join(", "))
        })
    }

    /// What it is, for people.
    pub fn describe(self) -> &'static str {
        match self {
            Graph::StereoImageProc => "separate nodes, stereo by stereo_image_proc",
            Graph::TerrainStereo => "separate nodes, stereo by terrain_stereo",
            Graph::OneProcess => "one process (terrain_perception), stereo by terrain_stereo",
        }
    }

    /// graph.launch's arguments that choose it.
    pub fn launch_args(self) -> [(&'static str, &'static str); 2] {
        let b = |x: bool| if x { "true" } else { "false" };
        [("one_process", b(self == Graph::OneProcess)), ("stereo_in_process", b(self == Graph::TerrainStereo))]
    }

    /// The ROS node that runs the separate graph's node `node` (`/terrain_classifier`).
    pub fn node(self, node: &'static str) -> &'static str {
        if self == Graph::OneProcess {
            ONE_PROCESS_NODE
        } else {
            node
        }
    }
}

/// (topic, ROS node) that `graph` must have subscribed before the first frame is played.
pub fn graph_inputs(graph: Graph) -> Vec<(&'static str, &'static str)> {
    match graph {
        Graph::StereoImageProc => GRAPH_INPUTS.to_vec(),
        Graph::TerrainStereo => {
            let downstream = GRAPH_INPUTS.iter().filter(|(_, node)| *node != "/stereo/stereo_image_proc");
            STEREO_IN_PROCESS_INPUTS.iter().chain(downstream).copied().collect()
        }
        Graph::OneProcess => ONE_PROCESS_INPUTS.to_vec(),
    }
}

pub struct ReplayOptions<'a> {
    pub bag: &'a Path,
    pub work_dir: &'a Path,
    pub topics: &'a [&'a str],
    /// Playback rate factor (1.0 = real time).
    pub rate: f64,
    /// Play only the bag's first this many seconds (all of it: `None`).
    pub seconds: Option<f64>,
    /// A model pushed to the classifier (with `push_model`, acknowledged) before playback.
    pub push_model: Option<&'a Path>,
    /// A goal (odom x, y [m]) sent as rviz's 2D Nav Goal, with `rostopic pub`, before playback.
    pub goal: Option<(f64, f64)>,
    /// The classifier's backbone (`backbone:=`); the pushed model must be trained on it.
    pub backbone: &'a str,
    /// Which graph runs.
    pub graph: Graph,
}

impl<'a> ReplayOptions<'a> {
    /// Plays `bag` at real time, recording `topics`, with no model and no goal.
    pub fn new(bag: &'a Path, work_dir: &'a Path, topics: &'a [&'a str]) -> Self {
        ReplayOptions {
            bag,
            work_dir,
            topics,
            rate: 1.0,
            seconds: None,
            push_model: None,
            goal: None,
            backbone: "efficientnet-lite0",
            graph: Graph::StereoImageProc,
        }
    }
}

/// Plays `bag` through the graph and returns the bag `rosbag record` captured of `topics`.
/// Playback starts only once stereo_image_proc and the recorder are subscribed, so no frame is
/// lost to start-up; afterwards the graph gets a moment to drain before the recorder stops.
pub fn replay(opts: &ReplayOptions, progress: impl FnMut(&str)) -> Result<PathBuf> {
    replay_measured(opts, progress).map(|(bag, _)| bag)
}

/// As [`replay`], with the CPU the graph's processes and the machine used while the bag played:
/// from about its first message (rosbag's [`crate::ros_graph::PLAY_DELAY`] after it started) to its
/// end; see [`crate::cpu`].
pub fn replay_measured(opts: &ReplayOptions, mut progress: impl FnMut(&str)) -> Result<(PathBuf, CpuUse)> {
    std::fs::create_dir_all(opts.work_dir)?;
    let bag = opts.bag.canonicalize().with_context(|| format!("bag {}", opts.bag.display()))?;
    progress("starting roscore");
    let mut graph = RosGraph::start(opts.work_dir)?;
    progress("launching terrain_nav replay.launch");
    // No model and no goal from the launch file's defaults: the options say what this replay gets.
    let mut args =
        vec![("play", "false"), ("rviz", "false"), ("model", "none"), ("goal", "false"), ("backbone", opts.backbone)];
    args.extend(opts.graph.launch_args());
    graph.launch("terrain_nav", "replay.launch", &args)?;
    let recorded = opts.work_dir.join("recorded.bag");
    progress("starting rosbag record");
    let recorder = graph.record(opts.topics, &recorded)?;
    // Every node subscribed to its inputs before the first frame: a message published before a
    // subscriber has connected is lost to it, and a map missing the first cloud or plane would
    // differ from one replay to the next.
    for (topic, node) in graph_inputs(opts.graph) {
        graph.wait_for_subscriber(topic, node, Duration::from_secs(60))?;
    }
    if let Some(model) = opts.push_model {
        progress("pushing the model to the classifier");
        let classifier = opts.graph.node("/terrain_classifier");
        graph.wait_for_subscriber("/terrain_classifier/model", classifier, Duration::from_secs(60))?;
        let ack = graph.output("rosrun", &["terrain_nav", "push_model", &model.display().to_string()])?;
        progress(ack.lines().last().unwrap_or("pushed"));
    }
    if let Some((x, y)) = opts.goal {
        graph.wait_for_subscriber(
            "/move_base_simple/goal",
            opts.graph.node("/terrain_planner"),
            Duration::from_secs(60),
        )?;
        let msg =
            format!("{{header: {{frame_id: odom}}, pose: {{position: {{x: {x}, y: {y}}}, orientation: {{w: 1.0}}}}}}");
        // Latched and left running (under sim time `rostopic pub -1` would wait for /clock).
        graph.spawn("goal", "rostopic", &["pub", "-l", "/move_base_simple/goal", "geometry_msgs/PoseStamped", &msg])?;
        graph.wait_for_message("/terrain_planner/goal", Duration::from_secs(30), |_| true)?;
        progress(&format!("sent the goal ({x:.2}, {y:.2}) in odom; the planner has it"));
    }
    progress("playing the bag");
    let (pids, mut before) = (graph.pids(), None);
    graph.play_then(&bag, opts.rate, opts.seconds, Duration::from_secs(600), || {
        before = Some(CpuSnapshot::take(&pids));
    })?;
    let before = before.context("rosbag play ended before its first message was due")??;
    let cpu = before.until(&CpuSnapshot::take(&pids)?);
    std::thread::sleep(Duration::from_secs(3));
    progress("stopping rosbag record");
    let out = recorder.stop()?;
    progress("shutting the graph down");
    graph.shut_down()?;
    Ok((out, cpu))
}
