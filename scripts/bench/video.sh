#!/usr/bin/env bash
# The video section of scripts/bench.sh: each video format decoded alone with OpenCV (a
# read() loop in the helper, `beamscope-video decode-rate`) beside extracting the same
# file, in the same run; probe on a file whose duration lies. Writes bench/video.json.
# Usage: scripts/bench/video.sh WORK_DIR   (binaries built by bench.sh)
set -euo pipefail
work=$1
mkdir -p "$work/video"
: > "$work/video/runs"
now() { date +%s.%N; }
# (size, frames, mm/px): 1024² as the camera records, 640x420 as a phone or export does;
# long enough (2-4 s of decoding) that the rate is the rate, not the start-up
for size in "1024 1024 960 0.14" "640 420 2400 0.32"; do
  set -- $size
  w=$1; h=$2; frames=$3; scale=$4
  for format in mkv mp4 avi; do
    name="v${w}x${h}$format"
    sed -e "s/^frames = .*/frames = $frames/" -e "s/^format = .*/format = \"$format\"/" \
        -e "s/^name = .*/name = \"$name\"/" -e "s/^width = .*/width = $w/" \
        -e "s/^height = .*/height = $h/" -e "s/^mm_per_px = .*/mm_per_px = $scale/" \
        fixtures/scenes/moderate.toml > "$work/video/$name.toml"
    CI=1 target/release/beamscope synth "$work/video/$name.toml" --out "$work/video" >/dev/null 2>&1
    clip="$work/video/$name.$format"
    if [ "$format" = mkv ]; then
      # as a recorder that stopped before closing the file leaves it: no Cues (seek index)
      python3 - "$clip" <<'PY'
import sys
p = sys.argv[1]
b = open(p, "rb").read()
at = b.rfind(bytes([0x1C, 0x53, 0xBB, 0x6B]))
assert at > len(b) // 2
open(p, "wb").write(b[:at])
PY
    fi
    cat "$clip" > /dev/null
    for repeat in 1 2 3; do
      start=$(now)
      target/release/beamscope-video decode-rate "$clip" > "$work/video/decode.json"
      mid=$(now)
      rm -rf "$work/video/ex"
      if CI=1 target/release/beamscope extract "$clip" --fps 1600 --out "$work/video/ex" 2> "$work/video/log"; then
        end=$(now)
        acc=$(CI=1 target/release/beamscope evaluate "$work/video/$name.toml" --extracted "$work/video/ex" \
              | python3 -c "import json, sys; a = json.load(sys.stdin)['accuracy']; print(json.dumps({k: a[k] for k in ['tip_w_rms_px', 'tip_u_rms_px', 'tip_rotation_rms_deg', 'lost'] if k in a}))")
      else
        end=$(now)
        acc=$(tail -1 "$work/video/log" | python3 -c "import json, sys; print(json.dumps({'error': sys.stdin.read().strip()}))")
      fi
      decoded=$(python3 -c "import json; print(json.load(open('$work/video/decode.json'))['frames'])")
      echo "$format|${w}x$h|$frames|$decoded|$(python3 -c "print($mid-$start)")|$(python3 -c "print($end-$mid)")|$acc" >> "$work/video/runs"
    done
    rm -f "$clip"
  done
done
# probe on an FFV1/MKV whose Duration claims a billion frames
sed -e "s/^frames = .*/frames = 12/" -e "s/^format = .*/format = \"mkv\"/" -e 's/^name = .*/name = "liar"/' \
    fixtures/scenes/moderate.toml > "$work/video/liar.toml"
CI=1 target/release/beamscope synth "$work/video/liar.toml" --out "$work/video" >/dev/null 2>&1
python3 - "$work/video/liar.mkv" <<'PY'
import struct, sys
p = sys.argv[1]
b = bytearray(open(p, "rb").read())
at = b.find(bytes([0x44, 0x89, 0x88])) + 3
b[at:at + 8] = struct.pack(">d", 1e9)
open(p, "wb").write(b)
PY
start=$(now)
target/release/beamscope probe "$work/video/liar.mkv" > /dev/null
probe_s=$(python3 -c "print($(now)-$start)")
python3 - "$work/video/runs" "$probe_s" "$(nproc)" <<'PY' > bench/video.json
import json, statistics, sys
rows = {}
for line in open(sys.argv[1]):
    fmt, size, frames, decoded, dec_s, ex_s, acc = line.rstrip("\n").split("|")
    rows.setdefault((fmt, size), []).append((int(frames), int(decoded), float(dec_s), float(ex_s), json.loads(acc)))
codec = {"mkv": "FFV1 in MKV, no seek index (Cues cut off)", "mp4": "H.264 in MP4 (libx264 defaults, GOP 250)", "avi": "MJPEG in AVI"}
out = {"machine_cores": int(sys.argv[3]),
       "method": "wall clock of `beamscope-video decode-rate FILE` (OpenCV read() loop, process start included) beside `beamscope extract FILE --fps 1600` (everything: helper start, setup, tracking, writing); median of 3, page cache warm",
       "target_extract_over_decode": 0.8,
       "probe_seconds_file_announcing_1e9_frames": round(float(sys.argv[2]), 3),
       "probe_target_seconds": 2.0,
       "formats": []}
for (fmt, size), runs in rows.items():
    frames = runs[0][0]
    dec = statistics.median(r[2] for r in runs)
    ex = statistics.median(r[3] for r in runs)
    out["formats"].append({"format": codec[fmt], "size": size, "frames": frames,
        "decoded_by_opencv": runs[0][1],
        "decode_only_frames_per_second": round(frames / dec, 1),
        "extract_frames_per_second": round(frames / ex, 1),
        "extract_over_decode": round(dec / ex, 3),
        "seconds_decode": [round(r[2], 3) for r in runs], "seconds_extract": [round(r[3], 3) for r in runs],
        "accuracy": runs[0][4]})
print(json.dumps(out, indent=1))
PY
cat bench/video.json
