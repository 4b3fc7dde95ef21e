//! Running terrain_nav's real ROS graph on bags — for the cross-crate tests and the demo — and
//! measuring what it produced against the simulator's truth.

pub mod cpu;
pub mod eval;
pub mod freshness;
pub mod graph;
pub mod map_eval;
pub mod replay;
pub mod sample;
pub mod snapshots;
pub mod stamp;

pub use graph::RosGraph;
pub use replay::{
    graph_inputs, replay, replay_measured, Graph, ReplayOptions, GRAPH_INPUTS, ONE_PROCESS_NODE, OUTPUT_TOPICS,
    STEREO_IN_PROCESS_NODE,
};
