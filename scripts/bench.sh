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
echo "== calibration from precomputed per-run results (fixtures/experiments/ci.toml)"
exp=${BEAMSCOPE_BENCH_EXPERIMENT:-out/bench-experiment}
CI=1 target/release/beamscope synth-experiment fixtures/experiments/ci.toml --out "$exp" 2>/dev/null
CI=1 target/release/beamscope frf "$exp/manifest.toml" --out "$exp/run" 2>/dev/null || true  # two runs are bad on purpose
for objective in peak curve; do
  start=$(date +%s.%N)
  CI=1 target/release/beamscope calibrate "$exp/manifest.toml" --out "$exp/run" --objective $objective 2>/dev/null
  end=$(date +%s.%N)
  cp "$exp/run/calibration.json" "$work/calibration-$objective.json"
  echo "$objective $(python3 -c "print($end-$start)")" >> "$work/cal-times"
done
python3 - "$work" <<'PY' > bench/calibrate.json
import json, sys
work = sys.argv[1]
out = {"experiment": "fixtures/experiments/ci.toml (exact model, eta_d = 0.0037, 0.2 g and 0.5 g)",
       "target_seconds": 30, "objectives": {}}
times = dict(l.split() for l in open(f"{work}/cal-times"))
for o in ["peak", "curve"]:
    c = json.load(open(f"{work}/calibration-{o}.json"))
    out["objectives"][o] = {
        "eta_d": c["eta_d"], "eta_d_sigma": c["eta_d_sigma"],
        "eta_d_error_vs_rendered": c["eta_d"] / 0.0037 - 1,
        "calibration_seconds": c["calibration"]["seconds"],
        "command_seconds_including_validation": float(times[o]),
        "stages_seconds": c["calibration"]["stages"],
        "validation": [{k: v[k] for k in ["level", "peak_amplitude_error", "peak_frequency_error", "rms_w_d", "model_source"]} for v in c["validation"]],
    }
print(json.dumps(out, indent=1))
PY
cat bench/calibrate.json
