#!/usr/bin/env bash
# Installs the system packages beamscope needs, only where they are missing.
# Debian: apt-get is available as root; run `apt-get update` once before installing.
set -euo pipefail
# Always: OpenCV (video files, Canny, overlay videos), the clang the opencv crate's
# binding generator needs, and FFmpeg's headers for the helper's luma decoder (OpenCV's
# highgui brings them today; named so that a change there does not break the build).
# Callers add more (test.sh adds chromium for the report test).
packages=(libopencv-dev clang libclang-dev pkg-config libavformat-dev libavcodec-dev libavutil-dev "$@")
need=()
for pkg in "${packages[@]}"; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup: missing Debian packages: ${need[*]} (run as root or install them)" >&2
    exit 1
  fi
  echo "setup: installing ${need[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install a Rust toolchain (rustup) first" >&2
  exit 1
fi
