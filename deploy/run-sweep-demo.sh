#!/usr/bin/env bash
# The sweep demo: installs the Debian packages, builds drumsim, starts drumsimd on
# its store (./drumsim-data/drumsim.db, a free port), submits a SMALL sweep, watches
# it, prints `drumsim sweep get` (the points, Omega_c per forcing, the model fit),
# writes the plots with `drumsim plot sweep` into ./drumsim-out/sweep-demo/, and
# stops the daemon (SIGTERM drain).
#
# The sweep: a reduced drum (300 grains of 1 mm in a 20 mm x 5 mm drum, ~10% fill,
# SWEEP_DURATION s of rotation per point, default 3 s; the steady window is its
# second half) under 3 of the study's forcings (sets a, f, h: A = 0, 0.555,
# 0.833 um at 120 Hz) at Omega = 1, 2, 4, 6, 8, 10 rpm: 18 runs sharing one settled
# bed (the bed cache), a few minutes on 2 workers; that drum is too thin to show
# the transition. Override the lists with SWEEP_FORCINGS ("A_um:f_Hz:label ...") and
# SWEEP_OMEGAS ("1 2 ..."), and the base scene with SWEEP_SCENE_ARGS, e.g.
# "--scene docs/examples/sweep_short_runs.json" for the paper's drum with the README's
# short-run protocol (3 s per point from a pre-rotated bed; about 40 minutes for the
# README's 6 forcings x 9 speeds on 2 workers).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
# The project defaults to a Release build; an existing build dir keeps its type.
cmake -S . -B "$BUILD_DIR" >/dev/null
cmake --build "$BUILD_DIR" -j2 --target drumsimd drumsim
DATA=${DRUMSIM_DATA:-$PWD/drumsim-data}
OUT=${DRUMSIM_OUT:-$PWD/drumsim-out/sweep-demo}
mkdir -p "$OUT"
. ./deploy/daemon-lib.sh
start_drumsimd "$BUILD_DIR" "$DATA"
DRUMSIM="$BUILD_DIR/client/drumsim"

if [ -n "${SWEEP_SCENE_ARGS:-}" ]; then
  read -r -a args <<<"$SWEEP_SCENE_ARGS"
else
  args=(--set particles.count=300 --set drum.diameter=0.02 --set drum.length=0.005
        --set time.duration="${SWEEP_DURATION:-3}")
fi
for f in ${SWEEP_FORCINGS:-0:120:a 0.555:120:f 0.833:120:h}; do args+=(--forcing "$f"); done
for w in ${SWEEP_OMEGAS:-1 2 4 6 8 10}; do args+=(--omega "$w"); done
start=$(date +%s)
id=$("$DRUMSIM" sweep submit "${args[@]}" | head -n 1)
echo "submitted sweep $id: drumsim sweep submit ${args[*]}"
status=0
"$DRUMSIM" sweep watch "$id" || status=$?
echo "sweep wall time: $(( $(date +%s) - start )) s"
"$DRUMSIM" sweep get "$id"
"$DRUMSIM" plot sweep "$id" --out "$OUT/$id"
echo "plots: $OUT/$id""_hinge.png, $OUT/$id""_critical.png (and .svg, .gp, .csv)"
exit $status
