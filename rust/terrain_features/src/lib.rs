//! ConvNet backbones: weight conversion, the weight format, dense inference. No ROS.

pub mod backbone;
pub mod checkpoint;
pub mod contract;
pub mod downscaled;
pub mod efficientnet;
pub mod efficientnet_features;
pub mod mbconv;
pub mod net_graph;
pub mod ops;
pub mod paper_features;
pub mod pickle;
pub mod torch_legacy;
pub mod weights;
