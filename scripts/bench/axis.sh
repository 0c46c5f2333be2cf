#!/usr/bin/env bash
# The rest-axis section of scripts/bench.sh: 1024² scenes rolled 0–3°, some with the strip
# clamped 0.5° askew and 0.3 px off-centre in its block, blur σ 0.7–1.2 px, 0.2 g and 0.5 g,
# 1/8000 s shutter, 400 frames/s for 4.2 cycles; each extracted with the scale given three
# ways: the axis from the beam (the default), the block's axis (given as a hint: the axis
# before the beam gave it) and the true axis (the reference). Then one askew scene with
# fewer frames for the axis, and the scale inferred from the length.
# Writes bench/axis.json.  Usage: scripts/bench/axis.sh WORK_DIR (binaries built by bench.sh)
set -euo pipefail
work=$1/axis
mkdir -p "$work"
B=target/release/beamscope
# name base roll askew offset_px blur
scenes="level0 moderate 0.0 0.0 0.0 0.7
roll12 moderate 1.2 0.0 0.0 1.0
askew3 moderate 3.0 0.5 0.3 1.2
askew12g5 extreme 1.2 0.5 0.3 0.7
roll3g5 extreme -3.0 0.0 0.0 1.0"
: > "$work/runs"
while read -r name base roll askew offset blur; do
  mmpx=$(awk -F' = ' '/^mm_per_px/ {print $2}' "fixtures/scenes/$base.toml")
  sed -e "s/^frames = .*/frames = 183/" -e "s/^name = .*/name = \"$name\"/" \
      -e "s/^fps = .*/fps = 400.0/" -e "s/^roll_deg = .*/roll_deg = $roll/" \
      -e "s/^blur_sigma_px = .*/blur_sigma_px = $blur/" "fixtures/scenes/$base.toml" > "$work/$name.toml"
  printf '\n[clamp]\naskew_deg = %s\noffset_mm = %s\n' "$askew" \
    "$(python3 -c "print($offset * $mmpx)")" >> "$work/$name.toml"
  CI=1 $B synth "$work/$name.toml" -o "$work" >/dev/null 2>&1
  true_dir=$(python3 -c "print(90 + $roll)")
  CI=1 $B extract "$work/$name.cihx" --mm-per-px "$mmpx" -o "$work/beam" >/dev/null 2>&1
  block_roll=$(python3 -c "import json; print(json.load(open('$work/beam/$name.summary.json'))['rest_axis']['block_roll_deg'])")
  CI=1 $B extract "$work/$name.cihx" --mm-per-px "$mmpx" --axis "$(python3 -c "print(90 + $block_roll)")" \
    -o "$work/block" >/dev/null 2>&1
  CI=1 $B extract "$work/$name.cihx" --mm-per-px "$mmpx" --axis "$true_dir" -o "$work/true" >/dev/null 2>&1
  CI=1 $B extract "$work/$name.cihx" -o "$work/scale" >/dev/null 2>&1
  for way in beam block true; do
    CI=1 $B evaluate "$work/$name.toml" --extracted "$work/$way" > "$work/$name.$way.eval.json" 2>/dev/null
  done
  echo "$name $base $roll $askew $offset $blur $mmpx" >> "$work/runs"
done <<< "$scenes"
# fewer frames for the axis: the askew scene cut to 2.1–4.2 cycles
for n in 92 110 138 160 183; do
  CI=1 $B extract "$work/askew3.cihx" --mm-per-px 0.14 --frames "0..$n" -o "$work/cut$n" >/dev/null 2>&1
  CI=1 $B evaluate "$work/askew3.toml" --extracted "$work/cut$n" --frames "$n" > "$work/cut$n.eval.json" 2>/dev/null || true
done
python3 - "$work" <<'PY' > bench/axis.json
import json, sys, os
work = sys.argv[1]
def acc(path):
    a = json.load(open(path))["accuracy"]
    return {k: round(a[k], 4) for k in ("tip_w_rms_px", "tip_u_rms_px", "tip_rotation_rms_deg", "centreline_rms_px")}
scenes = []
for line in open(os.path.join(work, "runs")):
    name, base, roll, askew, offset, blur, mmpx = line.split()
    roll, mmpx = float(roll), float(mmpx)
    entry = {"scene": name, "motion": {"moderate": "0.2 g, 9.2 Hz", "extreme": "0.5 g, 9.45 Hz"}[base],
             "roll_deg": roll, "askew_deg": float(askew), "offset_px": float(offset), "blur_sigma_px": float(blur)}
    for way in ("beam", "block", "true"):
        s = json.load(open(os.path.join(work, way, name + ".summary.json")))
        e = acc(os.path.join(work, f"{name}.{way}.eval.json"))
        e["roll_error_deg"] = round(s["rest_axis"]["roll_deg"] - roll, 5)
        if way == "beam":
            a = s["rest_axis"]
            e.update(source=a["source"], sigma_deg=a["sigma_deg"], askew_reported=a["askew"],
                     block_roll_error_deg=round(a["block_roll_deg"] - roll, 5), cycles=a["cycles"],
                     asymmetry=a["asymmetry"])
        entry[{"beam": "beam_axis", "block": "block_axis", "true": "true_axis"}[way]] = e
    sc = json.load(open(os.path.join(work, "scale", name + ".summary.json")))["scale"]
    entry["scale_inferred_relative_error"] = round(sc["mm_per_px"] / mmpx - 1, 6)
    scenes.append(entry)
cuts = []
for n in (92, 110, 138, 160, 183):
    s = json.load(open(os.path.join(work, f"cut{n}", "askew3.summary.json")))["rest_axis"]
    row = {"frames": n, "source": s["source"], "cycles": s["cycles"],
           "roll_error_deg": round(s["roll_deg"] - 3.0, 5), "sigma_deg": s["sigma_deg"]}
    p = os.path.join(work, f"cut{n}.eval.json")
    if os.path.getsize(p) > 0:
        row.update(acc(p))
    cuts.append(row)
print(json.dumps({
    "method": "1024x1024 8-bit MRAW rendered by beamscope synth, 400 frames/s, shutter 1/8000 s, 183 frames; "
              "scale given; errors RMS over all frames against the rendered truth",
    "targets": {"tip_w_u_px": 0.05, "tip_rotation_deg": 0.1, "roll_error_deg": 0.005, "scale_relative": 3e-4},
    "scenes": scenes, "frames_for_the_axis": cuts}, indent=1))
PY
echo "bench/axis.json written"
