#!/usr/bin/env bash
# Builds the documentation book (docs/, mdBook) into target/book; open target/book/index.html.
# Set-up installs mdBook; tests/documentation.rs builds the same book and checks every link.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
mdbook=target/tools/bin/mdbook
[ -x "$mdbook" ] || { echo "no $mdbook: run scripts/setup.sh first" >&2; exit 1; }
"$mdbook" build docs
echo "the book: $ROOT/target/book/index.html"
