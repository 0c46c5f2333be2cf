#!/usr/bin/env bash
# The memory section of scripts/bench.sh: peak memory of `beamscope extract` against the
# recording's length, at 256² and 1024². One period of the moderate scene is rendered
# (174 frames at 1600 frames/s) and repeated into recordings of growing length (the splices
# cost a few low-quality frames, not memory); each is extracted while its
# /proc/<pid>/status is sampled every 20 ms for the peak of anonymous memory (the heap:
# what grows with the work) and of file-backed memory (mapped footage), beside GNU time's
# peak resident set. MRAW lengths are bounded by the disk (an 8-bit MRAW at 1024² is 1 MB a
# frame): BEAMSCOPE_MEMORY_MAX_GB (default 10) per recording. The longest recordings (10⁶
# frames at 256², 10⁵ at 1024²: 65 and 105 GB as MRAW) are H.264 MP4 instead: the period
# encoded once (one closed group of pictures) and its stream copied end to end by ffmpeg's
# concat demuxer, so a million frames cost seconds and 40 MB; their memory is
# beamscope's and its video helper's together. BEAMSCOPE_MEMORY_VIDEO (default
# "256:1000000 1024:100000") lists size:frames, empty for none.
# Writes bench/memory.json.  Usage: scripts/bench/memory.sh WORK_DIR (binaries built)
set -euo pipefail
work=$1/memory
mkdir -p "$work"
B=target/release/beamscope
max_bytes=$(python3 -c "print(int(${BEAMSCOPE_MEMORY_MAX_GB:-10} * 2**30))")
: > "$work/rows"
# sample_peaks <command line>: until the process ends, the peaks of its anonymous and
# file-backed memory with its children's (the video helper) added, kB, into $anon, $file
sample_peaks() {
  anon=0; file=0
  local pid a f p x y
  while pid=$(pgrep -n -f "$1"); do
    a=0; f=0
    for p in $pid $(pgrep -P "$pid"); do
      x=$(awk '/RssAnon/ {print $2}' "/proc/$p/status" 2>/dev/null) || true
      y=$(awk '/RssFile/ {print $2}' "/proc/$p/status" 2>/dev/null) || true
      a=$((a + ${x:-0})); f=$((f + ${y:-0}))
    done
    [ "$a" -gt "$anon" ] && anon=$a
    [ "$f" -gt "$file" ] && file=$f
    sleep 0.02
  done
  wait
}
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
    sample_peaks "beamscope extract $stem.cihx"
    echo "$size $total mraw $anon $file $(cat "$work/time")" >> "$work/rows"
    echo "   ${size}² ${total} frames (MRAW): anonymous ${anon} kB, file ${file} kB, peak RSS $(cat "$work/time") kB"
    rm -f "$stem.mraw"
  done
  for spec in ${BEAMSCOPE_MEMORY_VIDEO-256:1000000 1024:100000}; do
    [ "${spec%%:*}" = "$size" ] || continue
    command -v ffmpeg >/dev/null || { echo "   (no ffmpeg: the video rows are skipped)"; break; }
    want=${spec##*:}
    repeats=$(( (want + 173) / 174 ))
    total=$((174 * repeats))
    ffmpeg -loglevel error -y -f rawvideo -pix_fmt gray -video_size "${size}x${size}" \
      -framerate 1600 -i "$work/p$size.mraw" -c:v libx264 -preset ultrafast -crf 16 \
      -g 174 -pix_fmt yuv420p "$work/period$size.mp4"
    for _ in $(seq "$repeats"); do echo "file 'period$size.mp4'"; done > "$work/list$size.txt"
    ffmpeg -loglevel error -y -f concat -safe 0 -i "$work/list$size.txt" -c copy "$work/long$size.mp4"
    CI=1 /usr/bin/time -f "%M" -o "$work/time" $B extract "$work/long$size.mp4" --fps 1600 \
      -o "$work/out" > /dev/null 2> "$work/log" &
    sleep 0.02
    sample_peaks "beamscope extract $work/long$size.mp4"
    echo "$size $total mp4 $anon $file $(cat "$work/time")" >> "$work/rows"
    echo "   ${size}² ${total} frames (H.264): anonymous ${anon} kB, file ${file} kB (with the helper's), peak RSS $(cat "$work/time") kB"
    rm -f "$work/long$size.mp4"
  done
done
python3 - "$work/rows" <<'PY' > bench/memory.json
import json, sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
print(json.dumps({
    "what": "peak memory of beamscope extract against recording length (moderate scene; 8-bit MRAW, and H.264 MP4 beyond the disk; peak_rss_mb is beamscope alone)",
    "runs": [{"size_px": int(s), "frames": int(n), "footage": k,
              "anon_peak_mb": round(int(a) / 1024, 1),
              "file_peak_mb": round(int(f) / 1024, 1), "peak_rss_mb": round(int(r) / 1024, 1)}
             for s, n, k, a, f, r in rows],
}, indent=1))
PY
