#!/usr/bin/env bash
# The storage section of scripts/bench.sh: the same rendered scene stored as 8-bit, 12-bit
# packed and 16-bit MRAW, each extracted from the page cache. Writes bench/storage.json.
# Usage: scripts/bench/storage.sh WORK_DIR   (binaries built by bench.sh)
set -euo pipefail
work=$1/storage
mkdir -p "$work"
frames=${BEAMSCOPE_BENCH_STORAGE_FRAMES:-800}
: > "$work/runs"
for format in mraw8 mraw12 mraw16; do
  sed -e "s/^frames = .*/frames = $frames/" -e "s/^format = .*/format = \"$format\"/" \
      -e "s/^name = .*/name = \"s$format\"/" fixtures/scenes/moderate.toml > "$work/$format.toml"
  CI=1 target/release/beamscope synth "$work/$format.toml" --out "$work" >/dev/null 2>&1
  for repeat in 1 2 3; do
    cat "$work/s$format.mraw" > /dev/null
    start=$(date +%s.%N)
    CI=1 target/release/beamscope extract "$work/s$format.cihx" --mm-per-px 0.14 --out "$work/ex" 2>/dev/null
    end=$(date +%s.%N)
    echo "$format $(python3 -c "print($end-$start)")" >> "$work/runs"
  done
  rm -f "$work/s$format.mraw"
done
python3 - "$work/runs" "$frames" <<'PY' > bench/storage.json
import json, statistics, sys
frames = int(sys.argv[2])
runs = {}
for line in open(sys.argv[1]):
    f, s = line.split()
    runs.setdefault(f, []).append(float(s))
rate = {f: frames / statistics.median(v) for f, v in runs.items()}
print(json.dumps({
    "scene": "fixtures/scenes/moderate.toml, 1024x1024", "frames": frames,
    "method": "wall clock of `beamscope extract FILE.cihx --mm-per-px 0.14`, page cache warm, median of 3",
    "target_over_mraw8": 0.8,
    "formats": [{"storage": f, "frames_per_second": round(rate[f], 1),
                 "over_mraw8": round(rate[f] / rate["mraw8"], 3),
                 "seconds": [round(x, 3) for x in runs[f]]} for f in runs],
}, indent=1))
PY
cat bench/storage.json
