#!/usr/bin/env bash
# Fuzzes the footage header parsers and file openers with cargo-fuzz (libFuzzer), each
# target for a bounded time: BEAMSCOPE_FUZZ_SECONDS (default 60) per target, or
# BEAMSCOPE_FUZZ_ONLY=<target> for one. Seeds come from the real camera files in
# fixtures/external. A crash is saved under fuzz/artifacts/<target>/ and the script exits
# non-zero; each one becomes a regression test in tests/header_mutations.rs.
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
secs=${BEAMSCOPE_FUZZ_SECONDS:-60}
targets=${BEAMSCOPE_FUZZ_ONLY:-"cih_text cihx cine_file mraw_files"}
ext=fixtures/external
seed() {  # seed <target> <files...>
  local t=$1; shift
  mkdir -p "fuzz/corpus/$t"
  for f in "$@"; do cp "$f" "fuzz/corpus/$t/seed-$(basename "$f")"; done
}
seed cih_text "$ext/sample_60k_16bit.cih"
seed cihx "$ext/beam.cihx" "$ext/ball_12bit.cihx"
# the CINE sample cut to its header, offset table and first frames (a whole 2.7 MB file is
# too slow an input to mutate)
mkdir -p fuzz/corpus/cine_file
head -c 40000 "$ext/chart1.cine" > fuzz/corpus/cine_file/seed-chart1-head.cine
# mraw_files' input: a kind byte (0 = cihx, 1 = cih), the header's length (u16 LE), the
# header, then raw bytes (two frames of beam.mraw, whose header says more: a truncation)
python3 - "$ext" <<'PY'
import os, struct, sys
ext = sys.argv[1]
os.makedirs("fuzz/corpus/mraw_files", exist_ok=True)
for kind, name in [(0, "beam.cihx"), (1, "sample_60k_16bit.cih")]:
    header = open(os.path.join(ext, name), "rb").read()[:65535]
    raw = open(os.path.join(ext, "beam.mraw"), "rb").read()[:2 * 1024 * 80 * 2]
    with open(f"fuzz/corpus/mraw_files/seed-{name}", "wb") as f:
        f.write(bytes([kind]) + struct.pack("<H", len(header)) + header + raw)
PY
status=0
for t in $targets; do
  echo "== fuzzing $t for ${secs} s"
  if ! cargo fuzz run "$t" "fuzz/corpus/$t" -- -max_total_time="$secs" -max_len=400000 \
       -rss_limit_mb=2048 -print_final_stats=1 2> "fuzz/$t.log"; then
    echo "   $t: a crash; see fuzz/$t.log and fuzz/artifacts/$t/"
    status=1
  fi
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb|Done [0-9]+ runs" "fuzz/$t.log" | sed 's/^/   /' || true
done
exit $status
