#!/usr/bin/env bash
# The calibration's speed against accuracy: eta_d (and f1) error against the number of runs
# per level and the recording length in cycles, beside the time a calibration takes.
# One rendered 12-run sweep at 0.2 g (fixtures/experiments/sweep12.toml, eta_d = 0.0037,
# 8 cycles a run); each variant keeps a subset of its runs (evenly spread in frequency) and
# of each run's frames (`frames = [0, n]`), runs `frf` and then `calibrate` with the
# defaults (the objective and the time scale chosen as for a user; the exact N = 4 model, so
# that the model choice does not move between variants). Writes bench/calibration.json.
# Usage: scripts/bench/calibration.sh WORK_DIR
set -euo pipefail
cd "$(dirname "$0")/../.."
work=${1:?work dir}
mkdir -p "$work"
bin=target/release/beamscope
exp="$work/sweep12"
[ -f "$exp/manifest.toml" ] || CI=1 $bin synth-experiment fixtures/experiments/sweep12.toml --out "$exp" 2>/dev/null
: > "$work/calibration-variants"
variant() {
  local runs=$1 cycles=$2 key="r${1}_c${2}"
  python3 - "$exp/manifest.toml" "$exp/$key.toml" "$runs" "$cycles" <<'PY'
import re, sys, math
src, dst, n, cycles = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
text = open(src).read()
fps = float(re.search(r"^fps = ([0-9.]+)", text, re.M).group(1))
lines = text.split("\n")
runs = [i for i, l in enumerate(lines) if l.strip().startswith("{ footage")]
keep = sorted({round(k * (len(runs) - 1) / (n - 1)) for k in range(n)})
out = []
for i, l in enumerate(lines):
    if i in runs:
        if runs.index(i) not in keep:
            continue
        f = float(re.search(r"f_hz = ([0-9.]+)", l).group(1))
        # one frame more than the cycles span: n frames span n − 1 intervals
        frames = math.ceil(cycles * fps / f) + 1
        l = l.replace("f_hz =", f"hints = {{ frames = [0, {frames}] }}, f_hz =")
    out.append(l)
open(dst, "w").write("\n".join(out))
PY
  CI=1 $bin frf "$exp/$key.toml" --out "$exp/out_$key" 2>/dev/null || true
  local start end
  start=$(date +%s.%N)
  CI=1 $bin calibrate "$exp/$key.toml" --out "$exp/out_$key" --model exact --modes 4 2>/dev/null \
    || echo "calibrate failed for $key" >&2
  end=$(date +%s.%N)
  echo "$key $runs $cycles $(python3 -c "print($end-$start)")" >> "$work/calibration-variants"
}
for runs in 4 6 8 12; do variant "$runs" 8; done
for cycles in 2 3 4 6; do variant 8 "$cycles"; done
python3 - "$exp" "$work/calibration-variants" <<'PY' > bench/calibration.json
import json, os, sys
exp, variants = sys.argv[1], sys.argv[2]
truth_eta, truth_f1 = 0.0037, None
out = {"experiment": "fixtures/experiments/sweep12.toml (exact model N = 6, eta_d = 0.0037, 0.2 g, 12 runs, 8 cycles)",
       "calibration": "defaults (objective and time scale as chosen), exact model N = 4", "variants": []}
for line in open(variants):
    key, runs, cycles, seconds = line.split()
    path = f"{exp}/out_{key}/calibration.json"
    v = {"runs": int(runs), "cycles": float(cycles), "command_seconds": float(seconds)}
    if os.path.exists(path):
        c = json.load(open(path))
        fit = c.get("time_scale_fit")
        v.update({"eta_d": c["eta_d"], "eta_d_sigma": c["eta_d_sigma"],
                  "eta_d_error": c["eta_d"] / truth_eta - 1, "objective": c["objective"],
                  "calibration_seconds": fit["seconds"] if fit else c["calibration"]["seconds"],
                  "f1_hz": c["first_mode"]["f_hz"], "f1_fitted": fit is not None,
                  "warnings": c["calibration"]["warnings"]})
    else:
        import csv
        notes = [r["note"] for r in csv.DictReader(open(f"{exp}/out_{key}/frf.csv")) if r["note"]]
        v["error"] = "calibration failed" + (f": {notes[0]}" if notes else "")
    out["variants"].append(v)
# the rendered beam's f1 (the exact model's, N = 4, at the manifest's E): the time scale
# given, as the 4-run variant uses it
given = [v for v in out["variants"] if v.get("f1_fitted") is False]
if given:
    f1 = given[0]["f1_hz"]
    for v in out["variants"]:
        if "f1_hz" in v:
            v["f1_error"] = v["f1_hz"] / f1 - 1
print(json.dumps(out, indent=1))
PY
cat bench/calibration.json
