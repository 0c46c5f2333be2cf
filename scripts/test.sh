#!/usr/bin/env bash
# What CI runs: formatting and every test. Clippy, which CI cannot afford (3.5 minutes of
# a clean build, most of it checking the dependencies a second time), is in
# scripts/check.sh, the check before every commit.
set -euo pipefail
cd "$(dirname "$0")/.."
# chromium: the report test opens report.html in a headless browser.
scripts/setup.sh chromium
export BEAMSCOPE_REQUIRE_CHROMIUM=1
# A second Photron reader for the MRAW writer's round trip; where it installs, the test
# that uses it is mandatory.
if python3 -m pip install -q --disable-pip-version-check pyMRAW >/dev/null 2>&1 && python3 -c "import pyMRAW, numpy" 2>/dev/null; then
  export BEAMSCOPE_REQUIRE_PYMRAW=1
else
  echo "note: pyMRAW could not be installed; the cross-reader check will be skipped"
fi
export CARGO_TERM_COLOR=never
# A clean build gains nothing from incremental state, and writing it costs time.
if [ -n "${CI:-}" ]; then export CARGO_INCREMENTAL=0; fi
echo "== cargo fmt --check (at ${SECONDS} s)"
cargo fmt --all -- --check
# Examples are compiled by scripts/check.sh's clippy; building them at the test profile
# cost 40 s of CI for no test. Built apart from the run so that the log shows which costs
# what.
targets=(--workspace --lib --bins --tests)
echo "== cargo test: build (at ${SECONDS} s)"
cargo test "${targets[@]}" --no-run -q
echo "== cargo test: run (at ${SECONDS} s)"
log=$(mktemp)
status=0
cargo test "${targets[@]}" -q 2>&1 | tee "$log" || status=$?
passed=$(grep -Eo '[0-9]+ passed' "$log" | awk '{s+=$1} END {print s+0}')
failed=$(grep -Eo '[0-9]+ failed' "$log" | awk '{s+=$1} END {print s+0}')
rm -f "$log"
echo "tests: $passed passed, $failed failed (at ${SECONDS} s)"
exit $status
