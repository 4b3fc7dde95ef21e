//! Proof that the converted weights are loaded right: the full converted EfficientNet-Lite0
//! classifies the self-check photos (`data/imagenet_check/`, CC BY 2.0) as a correctly loaded
//! network does. Transposed kernels, wrong padding or wrong normalisation all fail this.

use std::path::PathBuf;
use terrain_features::efficientnet::EfficientNetLite0;
use terrain_features::weights;

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel)
}

fn full_weights() -> weights::Weights {
    let p = repo("data/generated/weights/efficientnet-lite0-full.safetensors");
    weights::load(&p).unwrap_or_else(|e| panic!("{e} (scripts/setup.sh converts it from PyPI)"))
}

#[test]
fn full_network_classifies_the_check_images() {
    let w = full_weights();
    assert_eq!(w.metadata["backbone"], "efficientnet-lite0");
    let net = EfficientNetLite0::from_weights(&w.tensors, 16).unwrap();
    let labels: Vec<String> = std::fs::read_to_string(repo("data/imagenet_check/imagenet_labels.txt"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    for (file, want) in [
        ("cat.bmp", "Egyptian cat"),
        ("bird.bmp", "chickadee"),
        ("dragonfly.bmp", "dragonfly"),
        ("hot_dog.jpg", "hotdog"),
    ] {
        let img = image::open(repo(&format!("data/imagenet_check/{file}"))).unwrap().to_rgb8();
        let img = image::imageops::resize(&img, 224, 224, image::imageops::FilterType::Triangle);
        let logits = net.classify(&EfficientNetLite0::input(img.as_raw(), 224, 224)).unwrap();
        let top = (0..1000).max_by(|&a, &b| logits[a].total_cmp(&logits[b])).unwrap();
        // labels.txt starts with "background": ImageNet class k is on line k + 1 (0-based).
        let got = &labels[top + 1];
        assert!(got.starts_with(want), "{file}: top-1 {got:?}, expected {want:?}");
    }
}

#[test]
fn committed_early_blocks_are_the_full_networks_first_blocks() {
    let full = full_weights();
    let early = weights::load(&repo("models/efficientnet-lite0-blocks8.safetensors")).unwrap();
    assert_eq!(early.metadata["blocks"], "8");
    assert_eq!(early.metadata["licence"], "Apache-2.0");
    assert!(!early.tensors.is_empty());
    for (name, t) in &early.tensors {
        assert_eq!(Some(t), full.tensors.get(name), "{name} differs from the full conversion");
    }
    assert!(!early.tensors.contains_key("_fc.weight") && !early.tensors.contains_key("_blocks.8._project_conv.weight"));
}

#[test]
fn corrupt_and_mismatched_weights_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("terrain_features_bad_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("truncated.safetensors");
    let good = std::fs::read(repo("models/efficientnet-lite0-blocks8.safetensors")).unwrap();
    std::fs::write(&p, &good[..good.len() / 2]).unwrap();
    let err = weights::load(&p).err().expect("truncated file must not load").to_string();
    assert!(err.contains("not a valid safetensors file"), "{err}");
    // Early blocks only: asking for the whole network names the first missing tensor.
    let early = weights::load(&repo("models/efficientnet-lite0-blocks8.safetensors")).unwrap();
    let err = EfficientNetLite0::from_weights(&early.tensors, 9).err().unwrap().to_string();
    assert_eq!(err, "weights lack tensor _blocks.8._expand_conv.weight");
    std::fs::remove_dir_all(&dir).ok();
}
