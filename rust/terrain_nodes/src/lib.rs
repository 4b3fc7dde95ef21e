//! Node logic, one module per node, written against [`terrain_ros::Bus`] so it is tested with the
//! in-memory bus; `src/bin/terrain_node.rs` is the one binary that runs each on a real master
//! (the program it is called as: [`node_table::programs`]).

pub mod guard;
pub mod move_base_action;
pub mod node;
pub mod node_table;
pub mod offline;
pub mod pipeline;
pub mod push_model;
pub mod report;
pub mod run;
pub mod stamp_sync;
pub mod stereo_ground;
pub mod stereo_monitor;
pub mod terrain_classifier;
pub mod terrain_costmap;
pub mod terrain_motor;
pub mod terrain_perception;
pub mod terrain_planner;
pub mod terrain_stereo;
pub mod terrain_teach;
