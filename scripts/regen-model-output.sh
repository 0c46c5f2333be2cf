#!/usr/bin/env bash
# Regenerates the bundled model output in model/frf/ (the paper's Figs. 4, 7, 11, 12) with
# the reference beam's dimensionless groups (gamma = 0.4280, chi = 7.28e-8, T = 59.63 ms).
# Each folder's solve.json records the exact command that made it. Takes a few minutes.
set -uo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q --bin beamscope
bin=target/release/beamscope
out=model/frf
only="${1:-}"
status=0
run() {
  local name="$1"; shift
  if [ -n "$only" ] && [ "$only" != "$name" ]; then return; fi
  echo "== $name"
  if ! CI=1 "$bin" solve --orbits shooting --eta-d 0.0037 --f-min 8 --f-max 11 --out "$out/$name" "$@"; then
    echo "   $name stopped early: its branch.csv keeps the points before the error"
    status=1
  fi
}
run fig4-exact-n6-az0.1211 --az 0.1211 --model exact --modes 6 --orbit-at-peak
run fig7-exact-n6-az0.3027 --az 0.3027 --model exact --modes 6 --orbit-at-peak
for az in 0.025 0.10 0.20 0.40; do
  run "fig11-exact-n6-az$az" --az "$az" --model exact --modes 6
  run "fig11-third-order-n6-az$az" --az "$az" --model third-order --modes 6
done
for n in 1 2 3 4 5 6 7 8; do
  run "fig12-exact-n$n-az0.40" --az 0.40 --model exact --modes "$n"
done
exit $status
