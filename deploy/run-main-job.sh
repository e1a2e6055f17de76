#!/usr/bin/env bash
# The main job: installs the Debian packages, builds drumsim, starts drumsimd
# on its embedded SQLite store (./drumsim-data/drumsim.db, kept between
# invocations), submits the paper's scene and streams K(t) live, then prints
# the run's summary and stops the daemon (SIGTERM drain).
#
# Demo length: DEMO_DURATION seconds of drum rotation after settling (default
# 2 s: the bed's solid-body lift and first avalanche at 10 rpm; 200,000 steps
# of 4500 grains, about a minute and a half here; the first invocation also
# settles the bed, ~10 s, later ones reuse it from ./drumsim-data/beds).
# A full paper run is two turns: DEMO_DURATION=12 (10 rpm).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j2 --target drumsimd drumsim
DATA=${DRUMSIM_DATA:-$PWD/drumsim-data}
. ./deploy/daemon-lib.sh
# Every invocation computes its run live (an identical earlier run would
# otherwise be reused: drumsimd's result reuse, docs/service.md).
DRUMSIMD_ARGS="--no-reuse-results ${DRUMSIMD_ARGS:-}" start_drumsimd "$BUILD_DIR" "$DATA"
DRUMSIM="$BUILD_DIR/client/drumsim"
id=$("$DRUMSIM" submit --set time.duration="${DEMO_DURATION:-2}" | head -n 1)
echo "submitted the paper's scene (10 rpm, A = 0.8 um, 120 Hz, ${DEMO_DURATION:-2} s of rotation) as run $id"
status=0
"$DRUMSIM" watch "$id" || status=$?
"$DRUMSIM" get "$id"
echo "runs in the store:"
"$DRUMSIM" list --limit 5
exit $status
