#!/usr/bin/env bash
# The check before every commit: clippy with warnings as errors on every target (examples
# and benchmarks included), then everything CI runs (scripts/test.sh: formatting, every
# test).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
echo "== cargo clippy (at ${SECONDS} s)"
cargo clippy --workspace --all-targets -q -- -D warnings
exec scripts/test.sh
