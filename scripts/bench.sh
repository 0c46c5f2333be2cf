#!/usr/bin/env bash
# Benchmarks (timings live here, never in tests): the model solver and the extraction
# speed on rendered 1024x1024 8-bit MRAW footage read from the page cache.
# Writes bench/solver.json, bench/render.json, bench/extract.json, bench/storage.json,
# bench/video.json, bench/setup.json, bench/memory.json,
# bench/calibrate.json, bench/calibration.json and bench/boundaries.json, and draws
# bench/bench_extract.png, bench_solver.png, bench_axis.png and bench_calibration.png.
# BEAMSCOPE_BENCH_QUICK=1 for a short run; BEAMSCOPE_BENCH_ONLY=solver|render|extract|storage|video|setup|axis|memory|calibrate|calibration|boundaries
# for one section.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release -q
only=${BEAMSCOPE_BENCH_ONLY:-all}
want() { [ "$only" = all ] || [ "$only" = "$1" ]; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
if want solver; then
echo "== solver"
cargo bench -q -p beamscope-model --bench solver
fi
if want render; then
echo "== rendering speed (moderate scene, 1024x1024, 8 sub-exposures, 2 cores)"
frames=${BEAMSCOPE_BENCH_RENDER_FRAMES:-800}
mkdir -p "$work/render"
sed "s/^frames = .*/frames = $frames/" fixtures/scenes/moderate.toml > "$work/render/scene.toml"
start=$(date +%s.%N)
CI=1 target/release/beamscope synth "$work/render/scene.toml" --out "$work/render" >/dev/null 2>&1
end=$(date +%s.%N)
# and the 8-bit MRAW it wrote, streamed back from the page cache
cargo build --release -q --example read_speed
cat "$work/render/moderate.mraw" > /dev/null
target/release/examples/read_speed "$work/render/moderate.mraw" > "$work/render/read.json"
python3 - "$work/render/moderate.scene.json" "$frames" "$(python3 -c "print($end-$start)")" "$work/render/read.json" <<'PY' > bench/render.json
import json, sys
s = json.load(open(sys.argv[1]))
read = json.load(open(sys.argv[4]))
o = s["scene"]["optics"]
print(json.dumps({
    "scene": "fixtures/scenes/moderate.toml", "frames": int(sys.argv[2]),
    "width": s["scene"]["camera"]["width"], "height": s["scene"]["camera"]["height"],
    "motion_samples": o["motion_samples"], "analytic_pixels": o["analytic_pixels"],
    "render_frames_per_second": s["frames_per_second_rendered"],
    "command_seconds_including_model_and_truth": float(sys.argv[3]),
    "target_frames_per_second": 100,
    "mraw8_streaming": {k: read[k] for k in ["frames", "read_frame_per_second", "read_rows_into_per_second", "mapped_read_in_place_per_second", "target_frames_per_second"]},
}, indent=1))
PY
cat bench/render.json
rm -rf "$work/render"
fi
if want extract; then
echo "== extraction speed"
frames=${BEAMSCOPE_BENCH_FRAMES:-1600}
sed "s/^frames = .*/frames = $frames/" fixtures/scenes/moderate.toml > "$work/scene.toml"
CI=1 target/release/beamscope synth "$work/scene.toml" --out "$work" >/dev/null 2>&1
cat "$work/moderate.mraw" > /dev/null   # into the page cache
# every method and its main settings, each a full end-to-end extraction of the same file
: > "$work/extract-runs"
for variant in "ridge" "ridge --sigma-px 0.8" "ridge --sigma-px 1.6" "ridge --band-px 2.5" \
               "ridge --band-px 8" "ridge --station-px 1.0" "ridge --station-px 3.0" \
               "canny" "canny --sigma-px 0.8" "canny --sigma-px 1.6"; do
  set -- $variant
  method=$1; shift
  # the headline (ridge, defaults) is run several times: this machine's timings vary by
  # 20-40 % from run to run, so the median is reported with every run beside it
  repeats=1
  [ "$variant" = ridge ] && repeats=${BEAMSCOPE_BENCH_REPEATS:-5}
  runs=""
  for _ in $(seq "$repeats"); do
    start=$(date +%s.%N)
    CI=1 target/release/beamscope extract "$work/moderate.mraw" --method "$method" "$@" --mm-per-px 0.14 --out "$work/ex" 2> "$work/log"
    end=$(date +%s.%N)
    runs="$runs${runs:+,}$(python3 -c "print(round($end-$start, 4))")"
  done
  median=$(python3 -c "import statistics; print(statistics.median([$runs]))")
  acc=$(CI=1 target/release/beamscope evaluate "$work/scene.toml" --extracted "$work/ex" \
        | python3 -c "import json, sys; print(json.dumps(json.load(sys.stdin)))")
  echo "$method|$*|$median|$acc|$frames|$runs" >> "$work/extract-runs"
  echo "  $variant: $(python3 -c "print(round($frames/$median))") frames/s (median of $repeats: $runs s)"
done
# a longer clip (5 s of recording by default): the fixed costs (process start, setup,
# writing) spread over more frames, as in a real run
long=${BEAMSCOPE_BENCH_LONG_FRAMES:-8000}
if [ "$long" -gt 0 ]; then
  rm -f "$work/moderate.mraw"
  mkdir -p "$work/long"
  sed "s/^frames = .*/frames = $long/" fixtures/scenes/moderate.toml > "$work/long/scene.toml"
  CI=1 target/release/beamscope synth "$work/long/scene.toml" --out "$work/long" >/dev/null 2>&1
  cat "$work/long/moderate.mraw" > /dev/null
  start=$(date +%s.%N)
  CI=1 /usr/bin/time -f "%M" -o "$work/long/rss" target/release/beamscope extract "$work/long/moderate.mraw" --method ridge --mm-per-px 0.14 --out "$work/long/ex" 2> "$work/log"
  end=$(date +%s.%N)
  acc=$(CI=1 target/release/beamscope evaluate "$work/long/scene.toml" --extracted "$work/long/ex" \
        | python3 -c "import json, sys; print(json.dumps(json.load(sys.stdin)))")
  echo "ridge|defaults, $long-frame clip, peak RSS $(cat "$work/long/rss") KB|$(python3 -c "print($end-$start)")|$acc|$long|$(python3 -c "print(round($end-$start, 4))")" >> "$work/extract-runs"
  echo "  ridge on $long frames: $(python3 -c "print(round($long/($end-$start)))") frames/s, peak RSS $(cat "$work/long/rss") KB"
  rm -rf "$work/long"
fi
mkdir -p bench
python3 - "$frames" "$work/extract-runs" <<'PY' > bench/extract.json
import json, sys
frames = int(sys.argv[1])
out = []
for line in open(sys.argv[2]):
    method, setting, seconds, acc, n, runs = line.rstrip("\n").split("|")
    a = json.loads(acc)["accuracy"]
    a.pop("status", None); a.pop("frame_max_px", None)
    s = float(seconds)
    n = int(n)
    out.append({"method": method, "setting": setting or "defaults", "frames": n,
                "frames_per_second_end_to_end": round(n / s, 1), "ms_per_frame": round(1e3 * s / n, 4),
                "seconds_per_run": [float(r) for r in runs.split(",")],
                "target_frames_per_second": 3200, "footage": "moderate scene, 1024x1024 mraw8, page cache",
                "accuracy": a})
print(json.dumps(out, indent=1))
PY
cat bench/extract.json
fi
if want storage; then
echo "== storage: MRAW 8, 12 packed, 16; CINE 8, 10 and 12 packed, 16 (bench/storage.json)"
scripts/bench/storage.sh "$work"
fi
if want setup; then
echo "== setup at 1 Mpx, a failure at 1 Mpx, the real fork clips (bench/setup.json)"
scripts/bench/setup.sh "$work"
fi
if want memory; then
echo "== memory against recording length, 256² and 1024² (bench/memory.json)"
scripts/bench/memory.sh "$work"
fi
if want calibration; then
echo "== the calibration's speed against accuracy: runs per level, cycles a run (bench/calibration.json)"
scripts/bench/calibration.sh "$work"
fi
if want axis; then
echo "== the rest axis from the beam: rolled, askew and off-centre clamps (bench/axis.json)"
scripts/bench/axis.sh "$work"
fi
if want video; then
echo "== video formats: decoding alone beside extracting (bench/video.json)"
scripts/bench/video.sh "$work"
fi
if want calibrate; then
echo "== calibration from precomputed per-run results (fixtures/experiments/ci.toml)"
exp=${BEAMSCOPE_BENCH_EXPERIMENT:-out/bench-experiment}
CI=1 target/release/beamscope synth-experiment fixtures/experiments/ci.toml --out "$exp" 2>/dev/null
CI=1 target/release/beamscope frf "$exp/manifest.toml" --out "$exp/run" 2>/dev/null || true  # two runs are bad on purpose
# The manifest's Young's modulus 3 % low (f₁ 1.5 % low): what the f₁ fit must recover.
# Footage paths are relative to the manifest, so the copy sits beside it.
sed 's/^youngs_modulus_gpa = .*/youngs_modulus_gpa = 195.145631/' "$exp/manifest.toml" > "$exp/manifest_e_low.toml"
grep -q 195.145631 "$exp/manifest_e_low.toml"
# --model auto (the default) with both objectives (curve fits f₁ with eta_d), and the exact
# model with N = 6 always
for variant in "peak" "curve" "peak --model exact --modes 6" "curve_e_low"; do
  set -- $variant
  objective=$1; shift
  key=$(echo "$variant" | tr ' ' '_' | tr -d '-')
  manifest="$exp/manifest.toml"
  if [ "$objective" = curve_e_low ]; then objective=curve; manifest="$exp/manifest_e_low.toml"; fi
  start=$(date +%s.%N)
  CI=1 target/release/beamscope calibrate "$manifest" --out "$exp/run" --objective $objective "$@" 2>/dev/null
  end=$(date +%s.%N)
  cp "$exp/run/calibration.json" "$work/calibration-$key.json"
  echo "$key $(python3 -c "print($end-$start)")" >> "$work/cal-times"
done
python3 - "$work" <<'PY' > bench/calibrate.json
import json, sys
work = sys.argv[1]
out = {"experiment": "fixtures/experiments/ci.toml (exact model, eta_d = 0.0037, 0.2 g and 0.5 g)",
       "target_seconds": 30, "objectives": {}}
times = dict(l.split() for l in open(f"{work}/cal-times"))
for o in ["peak", "curve", "peak_model_exact_modes_6", "curve_e_low"]:
    c = json.load(open(f"{work}/calibration-{o}.json"))
    choice = c.get("model_choice") or {}
    fit = c.get("time_scale_fit")
    out["objectives"][o] = {
        "model": c["model"],
        "model_choice_seconds": choice.get("seconds"),
        "model_choice_reason": choice.get("reason"),
        "eta_d": c["eta_d"], "eta_d_sigma": c["eta_d_sigma"],
        "eta_d_error_vs_rendered": c["eta_d"] / 0.0037 - 1,
        "calibration_seconds": c["calibration"]["seconds"],
        "command_seconds_including_validation": float(times[o]),
        "stages_seconds": c["calibration"]["stages"],
        "validation": [{k: v[k] for k in ["level", "peak_amplitude_error", "peak_frequency_error", "rms_w_d", "model_source"]} for v in c["validation"]],
        "time_scale_from": c["time_scale_from"],
    }
    if fit:
        # the rendered beam's f₁ is the manifest's own where E is right
        out["objectives"][o]["f1_fit"] = {k: fit[k] for k in ["level", "f1_hz", "f1_sigma_hz", "f1_manifest_hz", "youngs_modulus_factor", "correlation", "calibrations", "seconds", "warnings"]}
truth = out["objectives"]["curve"].get("f1_fit")
low = out["objectives"]["curve_e_low"].get("f1_fit")
if truth and low:
    out["e_low_against_e_right"] = {
        "f1_relative_difference": low["f1_hz"] / truth["f1_hz"] - 1,
        "eta_d_relative_difference": out["objectives"]["curve_e_low"]["eta_d"] / out["objectives"]["curve"]["eta_d"] - 1,
        "youngs_modulus_factor_fitted": low["youngs_modulus_factor"], "youngs_modulus_factor_true": 1.03,
    }
a, e = out["objectives"]["peak"], out["objectives"]["peak_model_exact_modes_6"]
out["auto_against_exact_n6_peak"] = {
    "calibration_seconds_saved": e["calibration_seconds"] - a["calibration_seconds"],
    "command_seconds_saved": e["command_seconds_including_validation"] - a["command_seconds_including_validation"],
    "eta_d_relative_difference": a["eta_d"] / e["eta_d"] - 1,
}
print(json.dumps(out, indent=1))
PY
cat bench/calibrate.json
fi
if want boundaries; then
echo "== failure boundaries (bench/boundaries.json; about 12 minutes)"
cargo run --release -q --example failure_boundaries 2>&1 | grep -v '^ '
fi
# the speed-against-accuracy charts beside the numbers: bench/bench_extract.png, bench/bench_solver.png
target/release/beamscope bench-charts --bench bench
