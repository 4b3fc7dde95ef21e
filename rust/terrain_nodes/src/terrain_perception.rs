//! The one perception process (#15; `graph.launch one_process:=true`): the whole graph of
//! [`crate::pipeline`] (terrain_stereo, stereo_monitor, stereo_ground, the classifier, the cost map,
//! the planner, the motor) in one ROS node, as a nodelet manager runs nodelets. The stages are the
//! separate nodes' own logic on an [`InProcessBus`]: frames pass between them by reference, each
//! stage's callbacks on worker threads of their own, and the topics between them keep the separate
//! graph's names (`/stereo_ground/labelled_cloud`, `/terrain_costmap/costmap`, …) but go out to
//! ROS only while someone there subscribes (rviz, `rosbag record`). The camera, `/tf`, `/odom`,
//! goals and model pushes come from ROS as before.
//!
//! Parameters: each stage's under its name (`~terrain_classifier/model_path`,
//! `~terrain_costmap/robot_half_width_m`), with the separate node's defaults; `~camera` (the
//! camera's namespace) and `~max_message_bytes` are the process's own. Live tuning per stage:
//! `rosrun dynamic_reconfigure dynparam set /terrain_perception/terrain_costmap robot_half_width_m 0.3`.

use crate::node::Node;
use crate::node_table::Row;
use crate::pipeline::{self, PipelineParams};
use crate::run::{self, limit_message_bytes};
use terrain_ros::params::{Params, RosParams};
use terrain_ros::reconfigure_server::ReconfigureServer;
use terrain_ros::{InProcessBus, RosBus};

/// Its name: its program (`rosrun terrain_nav terrain_perception`) and ROS node.
pub const NODE: &str = "terrain_perception";

/// The process's own parameter (each stage's are read by [`PipelineParams::read`]; every
/// node's `~max_message_bytes` by [`limit_message_bytes`]): the camera's namespace, global.
pub fn read_camera(p: &mut Params) -> String {
    let camera =
        p.string("camera", "stereo", "namespace of the stereo camera's topics (a relative one is taken as global)");
    format!("/{}", camera.trim_matches('/'))
}

/// Live tuning of the tunable stages, each a dynamic_reconfigure server under `~<stage>/`.
struct Servers<'a> {
    specs: &'a [(&'static str, Vec<terrain_ros::params::ParamSpec>)],
    servers: Vec<ReconfigureServer>,
}

impl pipeline::Tuned for Servers<'_> {
    fn tuned<N: Node>(&mut self, row: Row, retune: crate::run::Retune<N::Params>) {
        let specs = self.specs.iter().find(|(s, _)| *s == row.name).map(|(_, v)| v.clone()).unwrap_or_default();
        self.servers.push(run::tune_in(&format!("~{}/", row.name), N::read, &specs, &N::tunable(), retune));
    }
}

/// The node's whole `main`: parameters read, validated and echoed (invalid ones: logged, exit 2),
/// the stages wired (a failure: logged, exit 1), the inputs bridged from ROS, and the motor ticked
/// at its rate until shutdown.
pub fn main() {
    terrain_core::allocator::keep_freed_buffers();
    rosrust::init(NODE);
    let mut own = Params::new(&RosParams);
    limit_message_bytes(&mut own);
    let camera = read_camera(&mut own);
    let stages = PipelineParams::read(&RosParams);
    let params = match (own.finish(), stages.params) {
        (Ok(echo), Ok(params)) => {
            rosrust::ros_info!(
                "{} starting with parameters:\n  {}",
                rosrust::name(),
                echo.iter().chain(&stages.echo).cloned().collect::<Vec<_>>().join("\n  ")
            );
            params
        }
        (own, stage) => {
            let mut errors = own.err().map(|e| e.0).unwrap_or_default();
            errors.extend(stage.err().unwrap_or_default());
            run::refuse_to_start(&errors)
        }
    };
    let bus = InProcessBus::new(RosBus);
    let mut graph = run::wired(NODE, pipeline::start(&bus, &camera, params));
    let inputs = run::wired(NODE, bus.bridge_inputs());
    rosrust::ros_info!(
        "{} stages in one process ({}); taken from ROS: {}",
        pipeline::stages().len(),
        pipeline::stages().join(" → "),
        inputs.join(", ")
    );
    let mut tuning = Servers { specs: &stages.specs, servers: Vec::new() };
    pipeline::serve_retunes(graph.retunes.take().unwrap_or_default(), &mut tuning);
    let _tuning = tuning.servers;
    // The motor stage's commands go out at its rate, as the terrain_motor binary's do.
    run::tick_until_shutdown(|now| graph.tick(now));
}
