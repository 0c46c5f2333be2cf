#!/usr/bin/env bash
# Benchmarks (timings live here, never in tests): the model solver and the extraction
# speed on rendered 1024x1024 8-bit MRAW footage read from the page cache.
# Writes bench/solver.json and bench/extract.json. BEAMSCOPE_BENCH_QUICK=1 for a short run.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release -q
echo "== solver"
cargo bench -q -p beamscope-model --bench solver
echo "== extraction speed"
frames=${BEAMSCOPE_BENCH_FRAMES:-1600}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
sed "s/^frames = .*/frames = $frames/" fixtures/scenes/moderate.toml > "$work/scene.toml"
CI=1 target/release/beamscope synth "$work/scene.toml" --out "$work" >/dev/null 2>&1
cat "$work/moderate.mraw" > /dev/null   # into the page cache
start=$(date +%s.%N)
CI=1 target/release/beamscope extract "$work/moderate.mraw" --mm-per-px 0.14 --out "$work/ex" 2> "$work/log"
end=$(date +%s.%N)
fps=$(python3 -c "print(round($frames/($end-$start), 1))")
acc=$(CI=1 target/release/beamscope evaluate "$work/scene.toml" --extracted "$work/ex")
mkdir -p bench
python3 - "$fps" "$frames" <<PY > bench/extract.json
import json, sys
acc = json.loads('''$acc''')["accuracy"]
acc.pop("status", None); acc.pop("frame_max_px", None)
print(json.dumps({"method": "ridge", "frames": int(sys.argv[2]), "frames_per_second_end_to_end": float(sys.argv[1]),
                  "target_frames_per_second": 3200, "footage": "moderate scene, 1024x1024 mraw8, page cache",
                  "accuracy": acc}, indent=1))
PY
cat bench/extract.json
