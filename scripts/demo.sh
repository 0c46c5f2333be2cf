#!/usr/bin/env bash
# Quick start: installs what is missing, builds, and runs the pipeline on the bundled default
# experiment: footage rendered from the exact model (eta_d = 0.0037) at 0.2 g and 0.5 g into
# a cache folder on first use, then processed like any recording: extraction of every run,
# steady state and peaks, damping calibration at 0.2 g, validation at 0.5 g.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release -q
out=${1:-out/demo}
bin=target/release/beamscope
echo "== rendering the default experiment (cached in $out/experiment; 28 runs)"
"$bin" synth-experiment fixtures/experiments/ci.toml --out "$out/experiment"
echo "== frequency responses, calibration at 0.2 g, validation at 0.5 g"
status=0
"$bin" run "$out/experiment/manifest.toml" --out "$out/run" || status=$?
echo
echo "Results are in $out/run/: frf.csv (one row per run, measured and model side by side),"
echo "calibration.json (eta_d, its uncertainty, validation), model/ (model responses), runs/ (per run)."
echo "Two runs are bad on purpose (a transient, a mislabelled frequency): the exit status says so."
echo "The figures and report.html are not built yet."
exit $status
