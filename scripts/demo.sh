#!/usr/bin/env bash
# Quick start: installs what is missing, builds, and runs what beamscope can do today on
# the bundled default: renders the moderate 0.2 g scene with known truth, extracts it,
# scores the extraction against the truth, and solves the model's 0.2 g frequency response.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release -q
out=${1:-out/demo}
mkdir -p "$out"
bin=target/release/beamscope
echo "== rendering fixtures/scenes/moderate.toml (0.2 g, 9.2 Hz, 1024x1024 MRAW)"
"$bin" synth fixtures/scenes/moderate.toml --out "$out/footage"
echo "== extracting the centreline (scale inferred from the 81.5 mm beam length)"
"$bin" extract "$out/footage/moderate.mraw" --length-mm 81.5 --out "$out/extract"
echo "== accuracy against the renderer's exact truth"
"$bin" evaluate fixtures/scenes/moderate.toml --extracted "$out/extract" > "$out/accuracy.json"
python3 -c "import json;a=json.load(open('$out/accuracy.json'))['accuracy'];print({k:round(a[k],4) for k in ['centreline_rms_px','tip_w_rms_px','tip_u_rms_px','tip_rotation_rms_deg','base_rms_px']})"
echo "== model frequency response at 0.2 g (exact model, N = 6, folds and stability)"
"$bin" solve --base-rms-g 0.2 --out "$out/model" --orbit-at-peak
echo
echo "Outputs are in $out/: footage/ (MRAW + truth), extract/ (frames.csv, shapes.csv, summary.json),"
echo "accuracy.json, model/ (frf.csv, solve.json). The HTML report is not built yet (issue: overlays and report)."
