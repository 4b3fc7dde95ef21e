//! The teaching page (the paper's human teacher, §3, §5.1): camera frames in a browser canvas,
//! strokes per class with a brush, erase and undo; Train fits the classifier on every frame's
//! strokes in well under a second and shows the overlays of this and other recent frames, with
//! per-class probability and novelty on hover; Push sends the model to the robot's classifier
//! and the page shows its acknowledgement; label sets and models are saved by name.
//!
//! [`state`] holds frames, strokes, classes and the model; [`server`] serves the page and its
//! API. ROS (live frames, the push, the acknowledgement) is wired by the `terrain_teach` node.

pub mod server;
pub mod state;

pub use server::{serve, Robot, ServerConfig};
pub use state::{TeachError, TeachState};
