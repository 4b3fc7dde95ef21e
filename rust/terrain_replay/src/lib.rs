//! Running terrain_nav's real ROS graph on bags — for the cross-crate tests and the demo — and
//! measuring what it produced against the simulator's truth.

pub mod cpu;
pub mod freshness;
pub mod map_eval;
pub mod replay;
pub mod ros_graph;
pub mod sample;
pub mod snapshots;
pub mod stamp;
pub mod truth_eval;

pub use replay::{
    graph_inputs, replay, replay_measured, Graph, ReplayOptions, GRAPH_INPUTS, ONE_PROCESS_NODE, OUTPUT_TOPICS,
    STEREO_IN_PROCESS_NODE,
};
pub use ros_graph::RosGraph;
