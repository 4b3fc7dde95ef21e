#!/usr/bin/env bash
# The style gate CI runs before the tests: formatting (rustfmt.toml) and clippy with warnings
# as errors, over every crate and target. Needs scripts/setup.sh's packages (the message
# definitions and PCL/OpenCV headers the crates compile against).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
echo "==> cargo fmt --check"
cargo fmt --all -- --check
echo "==> cargo clippy (warnings are errors)"
cargo clippy --release --locked --workspace --all-targets -- -D warnings
