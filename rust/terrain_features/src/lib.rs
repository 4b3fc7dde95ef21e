//! ConvNet backbones: weight conversion, the weight format, dense inference. No ROS.

pub mod pickle;
pub mod torch_legacy;
pub mod ops;
pub mod paper;
pub mod efficientnet;
pub mod weights;
pub mod backbone;
pub mod convert;
