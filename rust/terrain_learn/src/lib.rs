//! Learning terrain from a person's strokes (the paper's §3, §5.1): frozen backbone features at
//! the stroked pixels train a single-layer perceptron in milliseconds; it then labels every
//! pixel of new frames, with a probability and a novelty score so that downstream can say
//! "unknown" instead of guessing. Beyond the paper (the regions recipe, the default): the frame
//! in superpixels described by pooled ConvNet features, colour, texture and position, strokes
//! grown into their segments, labels smoothed along image edges. No ROS.

pub mod classify;
pub mod colour;
pub mod eval;
pub mod flood;
pub mod frame;
pub mod head;
pub mod kinds;
pub mod model;
pub mod novelty;
pub mod recipe;
pub mod self_check;
pub mod self_labels;
pub mod smooth;
pub mod suggest;
pub mod superpixels;
pub mod train_options;
pub mod training_samples;

pub use classify::{classify, LabelImage};
pub use frame::FrameFeatures;
pub use head::{Head, TrainOptions};
pub use model::{ClassInfo, Model};
pub use recipe::Recipe;
pub use training_samples::Samples;
