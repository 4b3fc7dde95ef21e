#!/usr/bin/env bash
# The main job: set up, replay the sample bag through the ROS graph, print a summary and write
# PNG snapshots into ./out (or the folder given as $1).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
./target/release/terrain_demo --out "${1:-out}"
