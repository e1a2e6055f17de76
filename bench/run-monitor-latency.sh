#!/usr/bin/env bash
# The browser monitor's figures (docs/monitor.md, "Latency and CPU"): sample-to-pixel
# latency (median and p99) with 1 and with 20 tabs on one run, and the monitor's CPU
# while a sweep runs two points at a time; bench/run-monitor-latency.mjs does the
# work. Needs Debian's chromium and playwright-core in <build>/web-deps
# (deploy/install-deps.sh). Prints figures; never passes or fails on time.
#   BUILD_DIR=build  SAMPLES=200  TABS="1 20"  SAMPLE_INTERVAL=0.5  SWEEP_POINT_S=20
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
if [ ! -x "$BUILD_DIR/client/drumsim" ] || [ ! -x "$BUILD_DIR/server/drumsimd" ]; then
  cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$BUILD_DIR" -j2 --target drumsim drumsimd >/dev/null
fi
export DRUMSIM_PATH=$(realpath "$BUILD_DIR/client/drumsim")
export DRUMSIMD_PATH=$(realpath "$BUILD_DIR/server/drumsimd")
export DRUMSIM_WEB_DEPS=${DRUMSIM_WEB_DEPS:-$(realpath "$BUILD_DIR")/web-deps}
exec node bench/run-monitor-latency.mjs
