//! ConvNet backbones: weight conversion, the weight format, dense inference. No ROS.

pub mod backbone;
pub mod contract;
pub mod convert;
pub mod downscaled;
pub mod efficientnet;
pub mod efficientnet_features;
pub mod graph;
pub mod mbconv;
pub mod ops;
pub mod paper;
pub mod pickle;
pub mod torch_legacy;
pub mod weights;
