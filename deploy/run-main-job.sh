#!/usr/bin/env bash
# The main job: install, build, and run the paper's scene locally with K(t)
# shown live (DEMO_DURATION seconds of drum rotation after settling; default 1).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j2 --target drumsim
OUT=${OUT:-drumsim-out/paper-demo}
"$BUILD_DIR"/client/drumsim run --set time.duration="${DEMO_DURATION:-1}" --out "$OUT"
echo "summary: $OUT/summary.json"
