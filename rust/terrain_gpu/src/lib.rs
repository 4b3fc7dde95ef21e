//! The GPU path of terrain_nav's classifier, through `wgpu` (Vulkan, Metal, DX12): WGSL compute
//! kernels for every layer the shipped backbones use (convolution, depthwise and pointwise
//! convolution, ReLU/ReLU6, max-pooling, the hypercolumn's average pooling and bilinear
//! upsampling) and for the head (perceptron, softmax, novelty, per-pixel bilinear labels). One
//! upload of the frame, one download of the result; pipelines, weights and buffers created
//! once. It gives the CPU path's answers: features within float rounding, the same labels
//! (tests/agreement.rs, on Mesa's lavapipe in CI). Knows nothing of ROS.

pub mod context;
pub mod dense;
mod net;
pub mod select;

pub use context::{Gpu, GpuError};
pub use dense::GpuDense;
pub use select::{ComputeChoice, DenseLabeller, Labelled};
/// wgpu's backend set, for callers choosing where to look for an adapter.
pub use wgpu::Backends;
