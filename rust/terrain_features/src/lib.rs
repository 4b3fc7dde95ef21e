//! ConvNet backbones: weight conversion, the weight format, dense inference. No ROS.

#[macro_use]
pub mod backbone;
pub mod checkpoint;
pub mod contract;
pub mod downscaled;
pub mod efficientnet;
pub mod mbconv;
pub mod net_graph;
pub mod ops;
pub mod pickle;
pub mod torch_legacy;
pub mod weights;

// The backbones `~backbone` / `--backbone` choose from, in order: each line declares the
// backbone's module and is its line of `backbone::REGISTRY` (its name, and the shipped weights
// file in `models/`). §3.1's network's shipped weights are distilled from EfficientNet-Lite0
// (models/README.md).
backbones! {
    efficientnet_features::EfficientNetFeatures, "efficientnet-lite0", backbone::DEFAULT_WEIGHTS_FILE;
    paper_features::PaperFeatures, "paper", "paper-distilled.safetensors";
}
