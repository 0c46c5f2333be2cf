#!/usr/bin/env bash
# Fuzzes beamscope's readers of outside input with cargo-fuzz (libFuzzer): the footage
# header parsers and file openers, the manifest reader, image sequences and extraction on
# arbitrary pixels. Each target runs BEAMSCOPE_FUZZ_SECONDS (default 600) on its own;
# BEAMSCOPE_FUZZ_ONLY="<target> ..." picks some, BEAMSCOPE_FUZZ_JOBS (default 2) how many
# run at once. Seeds come from the real camera files in fixtures/external and from footage
# beamscope renders. The corpus each run grows is minimised into fuzz/corpus/<target>/,
# which is committed (its smallest inputs, up to 1 MB): fuzz_corpus.rs replays each in CI. A crash
# is saved under fuzz/artifacts/<target>/ and the script exits non-zero; it becomes a
# named regression test.
#
# cargo-fuzz passes the compiler nightly-only sanitizer flags; this project's machines have
# the stable toolchain only, which accepts them with RUSTC_BOOTSTRAP=1.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if ! command -v cargo-fuzz >/dev/null; then
  echo "== installing cargo-fuzz (crates.io)"
  cargo install cargo-fuzz --locked -q
fi
export RUSTC_BOOTSTRAP=1
secs=${BEAMSCOPE_FUZZ_SECONDS:-600}
jobs=${BEAMSCOPE_FUZZ_JOBS:-2}
targets=${BEAMSCOPE_FUZZ_ONLY:-"cih_text cihx cine_file mraw_files manifest image_sequence extract_frames"}
ext=fixtures/external
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
seed() {  # seed <target> <files...>
  local t=$1; shift
  mkdir -p "$work/$t"
  for f in "$@"; do cp "$f" "$work/$t/seed-$(basename "$f")"; done
}
seed cih_text "$ext/sample_60k_16bit.cih"
seed cihx "$ext/beam.cihx" "$ext/ball_12bit.cihx"
mkdir -p "$work/manifest"
cat > "$work/manifest/seed-every-key.toml" <<'TOML'
[beam]
length_mm = 81.5
thickness_mm = 0.0762
width_mm = 10
youngs_modulus_gpa = 201
density_kg_m3 = 7850
orientation = "upright"

[camera]
fps = 1600
mm_per_px = 0.14
hints = { roi_px = [0, 0, 1024, 1024], polarity = "dark", gravity = "down" }

[[levels]]
name = "0.2g"
base_rms_g = 0.2
hints = { axis = "up", rest_frames = [0, 100] }
runs = [
  { footage = "day1/C001H001S0001.cihx", f_hz = 9.0, sweep = "up", order = 1 },
  { footage = "day2/C001H001S0001.cihx", f_hz = 9.3, sweep = "down", order = 2 },
  { id = "third", footage = "frames/img_*.png", f_hz = 9.6, hints = { root_px = [512, 900], frames = [10, 400] } },
]
TOML
# footage beamscope renders: a 64x48 beam scene as MRAW and as PNG images
cargo build --release -q
scene="$work/scene.toml"
sed -e 's/^width.*/width = 64/' -e 's/^height.*/height = 48/' -e 's/^mm_per_px.*/mm_per_px = 1.8/' \
  fixtures/scenes/moderate.toml > "$scene"
target/release/beamscope synth "$scene" -o "$work/mraw" --frames 6 >/dev/null 2>&1
sed -i 's/^format.*/format = "png"/' "$scene"
target/release/beamscope synth "$scene" -o "$work/png" --frames 3 >/dev/null 2>&1
python3 - "$ext" "$work" <<'PY'
import glob, os, struct, sys
ext, work = sys.argv[1:]
def put(target, name, data):
    os.makedirs(f"{work}/{target}", exist_ok=True)
    open(f"{work}/{target}/seed-{name}", "wb").write(data)
# the CINE sample cut to its header, offset table and first frames (a whole 2.7 MB file is
# too slow an input to mutate)
put("cine_file", "chart1-head.cine", open(f"{ext}/chart1.cine", "rb").read()[:40000])
# mraw_files: a kind byte (0 = cihx, 1 = cih), the header's length (u16 LE), the header,
# then raw bytes (two frames of beam.mraw, whose header says more: a truncation)
for kind, name in [(0, "beam.cihx"), (1, "sample_60k_16bit.cih")]:
    header = open(f"{ext}/{name}", "rb").read()[:65535]
    raw = open(f"{ext}/beam.mraw", "rb").read()[:2 * 1024 * 80 * 2]
    put("mraw_files", name, bytes([kind]) + struct.pack("<H", len(header)) + header + raw)
# image_sequence: per file a kind byte (even = PNG), its length (u16 LE), its bytes
pngs = sorted(glob.glob(f"{work}/png/*/*.png"))[:3]
put("image_sequence", "rendered.bin", b"".join(
    bytes([0]) + struct.pack("<H", len(d)) + d for d in (open(p, "rb").read() for p in pngs)))
# extract_frames: width-16 and height-16 (mod 64), then the pixels of six rendered frames
raw = open(glob.glob(f"{work}/mraw/*.mraw")[0], "rb").read()
put("extract_frames", "rendered.bin", bytes([64 - 16, 48 - 16]) + raw)
PY
for t in $targets; do
  mkdir -p "fuzz/corpus/$t" "$work/$t"
  cp -n "fuzz/corpus/$t"/* "$work/$t/" 2>/dev/null || true
done
cargo fuzz build -O >/dev/null
run_one() {  # run_one <target>: fuzz, then minimise what was found into the committed corpus
  local t=$1
  if ! cargo fuzz run -O "$t" "$work/$t" -- -max_total_time="$secs" -max_len=400000 \
       -rss_limit_mb=2048 -timeout=20 -print_final_stats=1 > "fuzz/$t.log" 2>&1; then
    echo "   $t: a crash; see fuzz/$t.log and fuzz/artifacts/$t/"
    return 1
  fi
  rm -rf "$work/$t.min" && mkdir -p "$work/$t.min"
  cargo fuzz cmin -O "$t" "$work/$t" -- "$work/$t.min" >> "fuzz/$t.log" 2>&1 || true
  rm -rf "fuzz/corpus/$t" && mkdir -p "fuzz/corpus/$t"
  cp "$work/$t.min"/* "fuzz/corpus/$t/" 2>/dev/null || cp "$work/$t"/* "fuzz/corpus/$t/"
  # the committed corpus stays small: the smallest inputs up to 1 MB, and every seed
  python3 - "fuzz/corpus/$t" <<'PY'
import os, sys
d = sys.argv[1]
total = 0
for size, f in sorted((os.path.getsize(os.path.join(d, f)), f) for f in os.listdir(d)):
    if f.startswith("seed-") or total + size <= 1_000_000:
        total += size
    else:
        os.remove(os.path.join(d, f))
PY
  echo "== $t: $(grep -oE 'Done [0-9]+ runs in [0-9]+ second' "fuzz/$t.log" | tail -1), $(ls "fuzz/corpus/$t" | wc -l) inputs kept ($(du -sh "fuzz/corpus/$t" | cut -f1))"
}
export -f run_one
export secs work
status=0
printf '%s\n' $targets | xargs -P "$jobs" -I{} bash -c 'run_one {}' || status=1
exit $status
