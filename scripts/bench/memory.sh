#!/usr/bin/env bash
# The memory section of scripts/bench.sh: peak memory of `beamscope extract` against the
# recording's length, at 256² and 1024². One period of the moderate scene is rendered
# (174 frames at 1600 frames/s) and repeated into recordings of growing length (the splices
# cost a few low-quality frames, not memory); each is extracted while its
# /proc/<pid>/status is sampled every 20 ms for the peak of anonymous memory (the heap:
# what grows with the work) and of file-backed memory (mapped footage), beside GNU time's
# peak resident set. Lengths are bounded by the disk (an 8-bit MRAW at 1024² is 1 MB a
# frame): BEAMSCOPE_MEMORY_MAX_GB (default 10) per recording.
# Writes bench/memory.json.  Usage: scripts/bench/memory.sh WORK_DIR (binaries built)
set -euo pipefail
work=$1/memory
mkdir -p "$work"
B=target/release/beamscope
max_bytes=$(python3 -c "print(int(${BEAMSCOPE_MEMORY_MAX_GB:-10} * 2**30))")
: > "$work/rows"
for size in 256 1024; do
  mmpx=$(python3 -c "print(0.45 if $size == 256 else 0.14)")
  sed -e "s/^width = .*/width = $size/" -e "s/^height = .*/height = $size/" \
      -e "s/^mm_per_px = .*/mm_per_px = $mmpx/" -e "s/^name = .*/name = \"p$size\"/" \
      fixtures/scenes/moderate.toml > "$work/p$size.toml"
  CI=1 $B synth "$work/p$size.toml" -o "$work" --frames 174 >/dev/null 2>&1
  frame_bytes=$((size * size))
  for repeats in 1 4 16 64 256 1024; do
    total=$((174 * repeats))
    [ $((total * frame_bytes)) -le "$max_bytes" ] || continue
    stem="$work/long$size"
    for _ in $(seq "$repeats"); do cat "$work/p$size.mraw"; done > "$stem.mraw"
    sed -e "s|<totalFrame>174<|<totalFrame>$total<|" -e "s|<recordedFrame>174<|<recordedFrame>$total<|" \
      "$work/p$size.cihx" > "$stem.cihx"
    CI=1 /usr/bin/time -f "%M" -o "$work/time" $B extract "$stem.cihx" -o "$work/out" \
      > /dev/null 2> "$work/log" &
    sleep 0.02
    anon=0; file=0
    while pid=$(pgrep -n -f "beamscope extract $stem.cihx"); do
      a=$(awk '/RssAnon/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)
      f=$(awk '/RssFile/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)
      [ "${a:-0}" -gt "$anon" ] && anon=$a
      [ "${f:-0}" -gt "$file" ] && file=$f
      sleep 0.02
    done
    wait
    echo "$size $total $anon $file $(cat "$work/time")" >> "$work/rows"
    echo "   ${size}² ${total} frames: anonymous ${anon} kB, file ${file} kB, peak RSS $(cat "$work/time") kB"
    rm -f "$stem.mraw"
  done
done
python3 - "$work/rows" <<'PY' > bench/memory.json
import json, sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
print(json.dumps({
    "what": "peak memory of beamscope extract against recording length (moderate scene, 8-bit MRAW)",
    "runs": [{"size_px": int(s), "frames": int(n), "anon_peak_mb": round(int(a) / 1024, 1),
              "file_peak_mb": round(int(f) / 1024, 1), "peak_rss_mb": round(int(r) / 1024, 1)}
             for s, n, a, f, r in rows],
}, indent=1))
PY
