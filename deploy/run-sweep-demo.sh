#!/usr/bin/env bash
# The sweep demo: installs the Debian packages, builds drumsim, starts drumsimd on
# its store (./drumsim-data/drumsim.db, a free port), submits a SMALL sweep, watches
# it, prints `drumsim sweep get` (the points, Omega_c per forcing, the model fit),
# writes the plots with `drumsim plot sweep` into ./drumsim-out/sweep-demo/, and
# stops the daemon (SIGTERM drain).
#
# The sweep: a reduced drum (docs/examples/sweep_medium_drum.json: 1500 grains of
# 1 mm in a 34.7 x 6.9 mm drum, the paper's drum scaled to a third of its grains,
# 3 s of rotation per point from the settled bed turned by 34 deg, dt = t_c/20,
# steady window 1-3 s) under 3 of the study's forcings (sets a, h, j: A = 0,
# 0.833, 1.416 um at 120 Hz) at Omega = 2..8 rpm: 21 runs sharing one settled bed,
# about 4 minutes on 2 workers; it shows a transition for each forcing, so the
# service fits Omega_c per forcing and the model (docs/reproduction.md, "A sweep
# in four minutes"). Override the lists with SWEEP_FORCINGS ("A_um:f_Hz:label ...") and
# SWEEP_OMEGAS ("1 2 ..."), and the base scene with SWEEP_SCENE_ARGS, e.g.
# "--scene docs/examples/sweep_short_runs.json" for the paper's drum with the
# short-run protocol of docs/reproduction.md ("The paper's drum, short protocol") (about 40 minutes for 6 forcings x 9 speeds on 2 workers).
# EXECUTOR=slurm runs every point as a Slurm job instead (drumsimd --executor
# slurm, docs/service.md "Running on a Slurm cluster"; the Slurm tools must be on
# PATH, e.g. `bash ci/slurm-single-node.sh up`): the shared directory is
# DATA/shared and the jobs call back on the daemon's loopback port, so this is
# for a one-node cluster; SLURM_ARGS adds --slurm-* flags.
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
if [ "${EXECUTOR:-local}" = slurm ]; then
  command -v sbatch >/dev/null || { echo "EXECUTOR=slurm: sbatch is not on PATH (bash ci/slurm-single-node.sh up)" >&2; exit 2; }
  DRUMSIMD_ARGS="${DRUMSIMD_ARGS:-} --executor slurm --shared-dir $DATA/shared ${SLURM_ARGS:-}"
  export DRUMSIMD_ARGS
elif [ "${EXECUTOR:-local}" != local ]; then
  echo "EXECUTOR=${EXECUTOR}: expected local or slurm" >&2
  exit 2
fi
. ./deploy/daemon-lib.sh
start_drumsimd "$BUILD_DIR" "$DATA"
DRUMSIM="$BUILD_DIR/client/drumsim"

if [ -n "${SWEEP_SCENE_ARGS:-}" ]; then
  read -r -a args <<<"$SWEEP_SCENE_ARGS"
else
  args=(--scene docs/examples/sweep_medium_drum.json)
fi
for f in ${SWEEP_FORCINGS:-0:120:a 0.833:120:h 1.416:120:j}; do args+=(--forcing "$f"); done
for w in ${SWEEP_OMEGAS:-2 3 4 5 6 7 8}; do args+=(--omega "$w"); done
start=$(date +%s)
id=$("$DRUMSIM" sweep submit "${args[@]}" | head -n 1)
echo "submitted sweep $id: drumsim sweep submit ${args[*]}"
status=0
"$DRUMSIM" sweep watch "$id" || status=$?
echo "sweep wall time: $(( $(date +%s) - start )) s"
"$DRUMSIM" sweep get "$id"
if [ "${EXECUTOR:-local}" = slurm ]; then
  echo "Slurm jobs of the points (one job array; a point requeued after a TIMEOUT etc. runs in a job of its own):"
  "$DRUMSIM" list --limit 500 -o json | python3 -c '
import json, sys
runs = [r for r in json.load(sys.stdin) if r.get("sweep_id") == sys.argv[1]]
for r in sorted(runs, key=lambda r: int(r.get("sweep_point", 0))):
    print("  point %s: %s %s, slurm job %s" % (r.get("sweep_point", 0), r["id"], r["state"], r.get("slurm_job_id", "")))
' "$id"
fi
"$DRUMSIM" plot sweep "$id" --out "$OUT/$id"
echo "plots: $OUT/$id""_hinge.png, $OUT/$id""_critical.png (and .svg, .gp, .csv)"
exit $status
