#!/usr/bin/env bash
# The storage section of scripts/bench.sh: the same rendered scene stored as 8-bit, 12-bit
# packed and 16-bit MRAW and as Phantom CINE in its four packings (8-bit and 16-bit
# bottom-up, packed 10-bit through the camera's table, packed 12-bit), each extracted from
# the page cache. Writes bench/storage.json.
# Usage: scripts/bench/storage.sh WORK_DIR   (binaries built by bench.sh)
set -euo pipefail
work=$1/storage
mkdir -p "$work"
frames=${BEAMSCOPE_BENCH_STORAGE_FRAMES:-800}
: > "$work/runs"
formats="mraw8 mraw12 mraw16 cine8 cine10 cine12 cine16"
footage() { case $1 in mraw*) echo "$work/s$1.mraw" ;; *) echo "$work/s$1.cine" ;; esac; }
for format in $formats; do
  sed -e "s/^frames = .*/frames = $frames/" -e "s/^format = .*/format = \"$format\"/" \
      -e "s/^name = .*/name = \"s$format\"/" fixtures/scenes/moderate.toml > "$work/$format.toml"
  CI=1 target/release/beamscope synth "$work/$format.toml" --out "$work" >/dev/null 2>&1
done
# rounds over every format rather than each format's runs together: this machine's speed
# drifts by 20-40 % over minutes, and a drift should not fall on one format
for repeat in $(seq "${BEAMSCOPE_BENCH_STORAGE_REPEATS:-5}"); do
  for format in $formats; do
    file=$(footage "$format")
    open=$file
    case $format in mraw*) open="${file%.mraw}.cihx" ;; esac
    cat "$file" > /dev/null
    start=$(date +%s.%N)
    CI=1 target/release/beamscope extract "$open" --mm-per-px 0.14 --out "$work/ex" 2>/dev/null
    end=$(date +%s.%N)
    echo "$format $(python3 -c "print($end-$start)")" >> "$work/runs"
  done
done
for format in $formats; do rm -f "$(footage "$format")"; done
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
    "method": "wall clock of `beamscope extract FILE.cihx|FILE.cine --mm-per-px 0.14`, page cache warm, median of the rounds (each round every format once)",
    "target_over_mraw8": 0.8,
    "formats": [{"storage": f, "frames_per_second": round(rate[f], 1),
                 "over_mraw8": round(rate[f] / rate["mraw8"], 3),
                 "seconds": [round(x, 3) for x in runs[f]]} for f in runs],
}, indent=1))
PY
cat bench/storage.json
