#!/usr/bin/env bash
# The runs that decide Fig. 3b under the study's own protocol (docs/reproduction.md,
# "Fig. 3b under the study's protocol"): level settled bed, two whole turns at
# dt = 1e-5 s (`--preset study`), each run stopped as soon as its regime is decided
# (time.stop = decided, capped at the two turns), through a daemon with periodic
# checkpoints. One sweep per seed, submitted in seed order, so the first seed of
# every point finishes before the second starts. Long (hours on 2 cores): it prints
# figures and writes CSV, it never passes or fails on them.
#
#   [DRUMSIM_SERVER=HOST:PORT] bench/run-fidelity.sh EXPERIMENT [SEED ...]
#
# Experiments:
#   e1   is there a discrete regime above 1.107 um? Forcings i, j, k (1.166, 1.416,
#        1.666 um at 120 Hz) and h+ (1.0 um) at 1, 1.5, 2 and 2.5 rpm
#   e2   the onset at a (A = 0) and h+ (1.0 um): 2 to 6 rpm in 0.5 rpm steps
#   e3   Fig. 3b complete: all 11 forcings a-k (b and e at 240 Hz), 1 to 8 rpm
#   response  `drumsim vibration-response` of the paper's drum with single-stiffness
#        walls (contact.wall_calibration = single_stiffness), local
# Seeds: particles.seed values (default 1 2 3). Outputs under OUT (default
# drumsim-out/fidelity): <experiment>_seed<S>_{points,fits}.csv (sweep refit), and
# <experiment>_seed<S>_runs.jsonl (each run's id, state and summary, `get -o json`).
# Without DRUMSIM_SERVER a daemon is started on ./drumsim-data-fidelity (2 workers,
# checkpoints every 60 s, so a stop loses at most a minute of each running run).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DRUMSIM="$BUILD_DIR/client/drumsim"
OUT=${OUT:-drumsim-out/fidelity}
[ $# -ge 1 ] || { sed -n 2,24p "$0"; exit 2; }
experiment=$1; shift
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(1 2 3)
mkdir -p "$OUT"

case $experiment in
  e1)
    FORCINGS=(--forcing 1.0:120:h+ --forcing 1.166:120:i --forcing 1.416:120:j --forcing 1.666:120:k)
    OMEGAS=(1 1.5 2 2.5) ;;
  e2)
    FORCINGS=(--forcing 0:120:a --forcing 1.0:120:h+)
    OMEGAS=(2 2.5 3 3.5 4 4.5 5 5.5 6) ;;
  e3)
    FORCINGS=(--forcing 0:120:a --forcing 0.208:240:b --forcing 0.277:120:c --forcing 0.333:120:d
              --forcing 0.416:240:e --forcing 0.555:120:f --forcing 0.714:120:g --forcing 0.833:120:h
              --forcing 1.166:120:i --forcing 1.416:120:j --forcing 1.666:120:k)
    OMEGAS=(1 2 3 4 5 6 8) ;;
  response)
    "$DRUMSIM" vibration-response --preset study --set contact.wall_calibration=single_stiffness \
      --out "$OUT/response_single_stiffness"
    exit 0 ;;
  *) echo "run-fidelity.sh: unknown experiment '$experiment' (allowed: e1 e2 e3 response)" >&2; exit 2 ;;
esac

if [ -z "${DRUMSIM_SERVER:-}" ]; then
  . ./deploy/daemon-lib.sh
  DRUMSIMD_ARGS="${DRUMSIMD_ARGS:-} --checkpoint-interval 60" start_drumsimd "$BUILD_DIR" "${DRUMSIM_DATA:-$PWD/drumsim-data-fidelity}"
fi
omega_args=()
for w in "${OMEGAS[@]}"; do omega_args+=(--omega "$w"); done

echo "build: $("$DRUMSIM" --version)"
echo "cpu: $(lscpu | sed -n 's/^Model name: *//p')"
ids=()
for seed in "${seeds[@]}"; do
  id=$("$DRUMSIM" sweep submit --preset study --set time.stop=decided --set particles.seed="$seed" \
         --name "fidelity-$experiment-seed$seed" "${FORCINGS[@]}" "${omega_args[@]}" | head -n 1)
  echo "== $experiment seed $seed: sweep $id"
  ids+=("$seed:$id")
done
for entry in "${ids[@]}"; do
  seed=${entry%%:*}; id=${entry#*:}
  start=$(date +%s)
  "$DRUMSIM" sweep watch "$id" >/dev/null || true
  echo "$experiment seed $seed wall time: $(( $(date +%s) - start )) s (sweep $id)"
  base="$OUT/${experiment}_seed${seed}"
  "$DRUMSIM" sweep refit "$id" --points-csv "${base}_points.csv" --fits-csv "${base}_fits.csv" || true
  : > "${base}_runs.jsonl"
  for run in $("$DRUMSIM" sweep get "$id" -o json | python3 -c '
import json, sys
s = json.load(sys.stdin)
for p in s.get("points", []):
    r = p.get("run_id") or p.get("run", {}).get("id")
    if r: print(r)'); do
    "$DRUMSIM" get "$run" -o json | python3 -c 'import json,sys; print(json.dumps(json.load(sys.stdin)))' >> "${base}_runs.jsonl"
  done
  python3 bench/fidelity_table.py "${base}_runs.jsonl"
done
