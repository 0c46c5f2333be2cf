#!/usr/bin/env bash
# The setup section of scripts/bench.sh: `beamscope setup` at 1 Mpx (target 2 s), a setup
# that finds no beam at 1 Mpx (target: a clear error within 5 s), and the real fork clips
# extracted with their hints beside decoding them alone (target: the decoder's speed).
# Writes bench/setup.json.  Usage: scripts/bench/setup.sh WORK_DIR (binaries built by bench.sh)
set -euo pipefail
work=$1/setup
mkdir -p "$work"
now() { date +%s.%N; }
sed -e "s/^frames = .*/frames = 64/" -e "s/^name = .*/name = \"setup1m\"/" \
    fixtures/scenes/moderate.toml > "$work/setup1m.toml"
CI=1 target/release/beamscope synth "$work/setup1m.toml" --out "$work" >/dev/null 2>&1
# a 1 Mpx recording of noise: no beam anywhere
python3 - "$work/noise" <<'PY'
import os, random, sys
d = sys.argv[1]; os.makedirs(d, exist_ok=True)
random.seed(3)
open(os.path.join(d, "noise.mraw"), "wb").write(bytes(random.getrandbits(8) for _ in range(1024 * 1024 * 4)))
open(os.path.join(d, "noise.cih"), "w").write(
    "Record Rate(fps) : 1600\nShutter Speed(s) : 1/8000\nTotal Frame : 4\nImage Width : 1024\n"
    "Image Height : 1024\nColor Type : Mono\nColor Bit : 8\nFile Format : MRaw\nEffectiveBit Depth : 8\n")
PY
: > "$work/runs"
for repeat in 1 2 3; do
  s=$(now); CI=1 target/release/beamscope setup "$work/setup1m.cihx" -o "$work/s.png" >/dev/null 2>&1; e=$(now)
  echo "setup_1mpx $(python3 -c "print($e-$s)")" >> "$work/runs"
  s=$(now); CI=1 target/release/beamscope extract "$work/noise/noise.cih" -o "$work/ex" >/dev/null 2>"$work/fail.log" && exit 1; e=$(now)
  echo "failure_1mpx $(python3 -c "print($e-$s)")" >> "$work/runs"
done
for fork in "fork128 309,338 270,141,390,400 19.4" "fork32 304,405 260,131,400,419 27.1"; do
  set -- $fork
  clip=fixtures/real/${1}_rec1000fps.mp4
  for repeat in 1 2 3; do
    s=$(now); target/release/beamscope-video decode-rate "$clip" > /dev/null; m=$(now)
    CI=1 target/release/beamscope extract "$clip" --fps 1000 --root "$2" --roi "$3" \
      --mm-per-px 0.1 --length-mm "$4" -o "$work/ex" >/dev/null 2>&1; e=$(now)
    echo "$1 $(python3 -c "print($m-$s)") $(python3 -c "print($e-$m)")" >> "$work/runs"
  done
done
python3 - "$work/runs" "$work/fail.log" <<'PY' > bench/setup.json
import json, statistics, sys
runs = {}
for line in open(sys.argv[1]):
    k, *v = line.split()
    runs.setdefault(k, []).append([float(x) for x in v])
med = lambda k, i=0: statistics.median(r[i] for r in runs[k])
forks = []
for k in ("fork128", "fork32"):
    frames = 3336
    forks.append({"clip": f"fixtures/real/{k}_rec1000fps.mp4", "frames": frames,
                  "decode_frames_per_second": round(frames / med(k, 0), 1),
                  "extract_frames_per_second": round(frames / med(k, 1), 1),
                  "extract_over_decode": round(med(k, 0) / med(k, 1), 3)})
print(json.dumps({
    "method": "wall clock of whole commands, median of 3; 1 Mpx = the moderate scene at 1024x1024 (8-bit MRAW)",
    "setup_1mpx_seconds": round(med("setup_1mpx"), 3), "setup_target_seconds": 2.0,
    "failure_1mpx_seconds": round(med("failure_1mpx"), 3), "failure_target_seconds": 5.0,
    "failure_message": open(sys.argv[2]).read().strip()[:400],
    "forks": forks,
}, indent=1))
PY
cat bench/setup.json
