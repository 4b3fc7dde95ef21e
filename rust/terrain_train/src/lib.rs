//! Training the paper's ConvNet (§3.1) — the ImageNet learning its classifier's features come
//! from — and, for users without ImageNet, distilling the shipped ImageNet backbone into it.
//! burn on the CPU (ndarray) or any wgpu GPU. Knows nothing of ROS.

pub mod augment;
pub mod backend;
pub mod burn_net;
pub mod dataset;
pub mod distil;
pub mod export;
pub mod rng;
pub mod schedule;
pub mod sgd;
pub mod train;
