//! One replay: a bag through `replay.launch` on a private master, with chosen topics recorded.

use crate::graph::RosGraph;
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
];

pub struct ReplayOptions<'a> {
    pub bag: &'a Path,
    pub work_dir: &'a Path,
    pub topics: &'a [&'a str],
    /// Playback rate factor (1.0 = real time).
    pub rate: f64,
    /// A model pushed to the classifier (with `push_model`, acknowledged) before playback.
    pub push_model: Option<&'a Path>,
}

/// Plays `bag` through the graph and returns the bag `rosbag record` captured of `topics`.
/// Playback starts only once stereo_image_proc and the recorder are subscribed, so no frame is
/// lost to start-up; afterwards the graph gets a moment to drain before the recorder stops.
pub fn replay(opts: &ReplayOptions, mut progress: impl FnMut(&str)) -> Result<PathBuf> {
    std::fs::create_dir_all(opts.work_dir)?;
    let bag = opts.bag.canonicalize().with_context(|| format!("bag {}", opts.bag.display()))?;
    progress("starting roscore");
    let mut graph = RosGraph::start(opts.work_dir)?;
    progress("launching terrain_nav replay.launch");
    graph.launch("terrain_nav", "replay.launch", &[("play", "false"), ("rviz", "false")])?;
    let recorded = opts.work_dir.join("recorded.bag");
    progress("starting rosbag record");
    let recorder = graph.record(opts.topics, &recorded)?;
    graph.wait_for_subscriber("/stereo/left/image_raw", "/stereo/stereo_image_proc", Duration::from_secs(60))?;
    if let Some(model) = opts.push_model {
        progress("pushing the model to the classifier");
        graph.wait_for_subscriber("/terrain_classifier/model", "/terrain_classifier", Duration::from_secs(60))?;
        let ack = graph.output("rosrun", &["terrain_nav", "push_model", &model.display().to_string()])?;
        progress(ack.lines().last().unwrap_or("pushed"));
    }
    progress("playing the bag");
    graph.play(&bag, opts.rate, Duration::from_secs(600))?;
    std::thread::sleep(Duration::from_secs(3));
    progress("stopping rosbag record");
    let out = recorder.stop()?;
    Ok(out)
}
