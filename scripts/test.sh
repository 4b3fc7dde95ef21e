#!/usr/bin/env bash
# Every test: set up, then the whole workspace's unit tests and the cross-crate ROS tests (each
# starts its own roscore on a free port, so nothing needs to run beforehand).
#
#   bash scripts/test.sh            the style gate and every test (what CI runs)
#   bash scripts/test.sh FILTER     after set-up, only FILTER: a test binary by its file's name
#                                   (`fuzz_nodes`, `real_stereo`), else every test whose name
#                                   holds FILTER (`camera_models`, `one_stray_tf`)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
if [ $# -gt 0 ]; then
    filter="$1"
    shift
    # A file tests/FILTER.rs or rust/<crate>/tests/FILTER.rs is a test binary of its own.
    if compgen -G "tests/$filter.rs" >/dev/null || compgen -G "rust/*/tests/$filter.rs" >/dev/null; then
        exec cargo test --release --locked --workspace --test "$filter" "$@"
    fi
    exec cargo test --release --locked --workspace "$filter" "$@"
fi
# The style gate first (about 1.5 min cold): formatting and clippy, warnings as errors.
bash "$ROOT/scripts/lint.sh"
# --no-fail-fast: one failing test binary must not hide how the others fare.
cargo test --release --locked --workspace --no-fail-fast
