#!/usr/bin/env bash
# The quick start: installs the Debian packages beamscope needs where they are missing,
# builds in release mode and runs `beamscope demo`: the bundled default experiment
# (footage rendered from the exact model with eta_d = 0.0037 at 0.2 g and 0.5 g, cached
# after the first run) through extraction, frequency responses, damping calibration at
# 0.2 g, validation at 0.5 g, figures, overlay videos and report.html.
# Usage: scripts/demo.sh [OUT_DIR]   (default out/demo)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
echo "== building (release)"
cargo build --release -q
out=${1:-out/demo}
target/release/beamscope demo --out "$out"
echo "Open $out/report.html in a browser. Two runs are bad on purpose (a transient and a"
echo "mislabelled frequency); the report lists them under Problems."
