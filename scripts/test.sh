#!/usr/bin/env bash
# Every test: set up, then the whole workspace's unit tests and the cross-crate ROS tests (each
# starts its own roscore on a free port, so nothing needs to run beforehand).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# The style gate first (about 1.5 min cold): formatting and clippy, warnings as errors.
bash "$ROOT/scripts/lint.sh"
# --no-fail-fast: one failing test binary must not hide how the others fare.
cargo test --release --locked --workspace --no-fail-fast
