//! Learning terrain from a person's strokes (the paper's §3, §5.1): frozen backbone features at
//! the stroked pixels train a single-layer perceptron in milliseconds; it then labels every
//! pixel of new frames, with a probability and a novelty score so that downstream can say
//! "unknown" instead of guessing. No ROS.

pub mod classify;
pub mod eval;
pub mod head;
pub mod model;
pub mod novelty;
pub mod samples;
pub mod self_labels;

pub use classify::{classify, LabelImage};
pub use head::{Head, TrainOptions};
pub use model::{ClassInfo, Model};
pub use samples::Samples;
