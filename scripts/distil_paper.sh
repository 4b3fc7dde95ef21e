#!/usr/bin/env bash
# Remakes models/paper-distilled.safetensors: the paper's conv layers distilled from the shipped
# EfficientNet-Lite0 on permissively licensed frames (see models/README.md). Needs set-up done
# (the sample bag). About 10 minutes on 2 cores.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
frames="$(mktemp -d)"
trap 'rm -rf "$frames"' EXIT
# Real frames: OAK-D stereo demo (MIT), one PCL RGB-D floor frame (BSD-3; frames 2 and 3 are
# held out: they are the accuracy test), the ImageNet self-check photos (Open Images, CC BY 2.0).
cp data/stereodemo_oakd/*_left.png data/rgbd_floor/frame_20121214T142255.814212.png \
   data/imagenet_check/*.bmp data/imagenet_check/*.jpg "$frames/"
cargo build --release --locked -p terrain_cli
./target/release/terrain_nav distil --images "$frames" --bag data/generated/sample.bag \
    --topic /stereo/left/image_raw --every 4 --steps 300 --seed 1 --out models/paper-distilled.safetensors
