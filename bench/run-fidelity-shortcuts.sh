#!/usr/bin/env bash
# The cost of the shortcuts (issue 21 item 6, docs/reproduction.md "The shortcuts
# measured on a 300-grain drum"): full-length runs under the study's protocol
# (--preset study: settled level bed, two turns, dt = 1e-5 s) on the paper's drum
# scaled to 300 grains (docs/examples/fidelity_small_drum.json), against
#   - decided stops: `drumsim analyze RUN --stop decided` replays the run driver's
#     stop rule over each full run (a decided run is a prefix of the full run),
#   - onset refinement: a sweep with --refine onset under time.stop = decided,
# and the subsets: the bed pre-rotated by 34 deg, dt = t_c/20 = 2.5e-5 s, and
# contact.wall_calibration = single_stiffness. Submits everything to one daemon
# (DRUMSIM_SERVER), in the order the page needs it; prints each sweep's id.
# Long (about an hour of one core); bench/fidelity_shortcuts.py makes the tables.
#
#   DRUMSIM_SERVER=HOST:PORT [BUILD_DIR=build] bench/run-fidelity-shortcuts.sh submit > ids.txt
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DRUMSIM="$BUILD_DIR/client/drumsim"
SCENE=docs/examples/fidelity_small_drum.json
[ "${1:-}" = submit ] || { sed -n 2,15p "$0"; exit 2; }
: "${DRUMSIM_SERVER:?set DRUMSIM_SERVER to the daemon}"
FORCINGS=(--forcing 0:120:a --forcing 1.0:120:h+)
OMEGAS=(--omega 12 --omega 15 --omega 18 --omega 24)
# The study's protocol spelled out, for the subsets that change one of its keys.
STUDY_KEYS=(--set filling.pre_rotation_deg=0 --set time.turns=2 --set time.duration=0
            --set time.dt=1e-5 --set analysis.steady_window_start=0.5
            --set analysis.steady_window_end=1)
submit() {  # NAME ARGS...: one sweep, its id on stdout as "NAME ID"
  local name=$1; shift
  echo "$name $("$DRUMSIM" sweep submit --scene "$SCENE" --name "shortcuts-$name" "$@" | head -n 1)"
}
echo "# build: $("$DRUMSIM" --version)"
submit full-seed1 --preset study --set particles.seed=1 "${FORCINGS[@]}" "${OMEGAS[@]}"
submit refine-seed1 --preset study --set particles.seed=1 --set time.stop=decided \
  --refine onset --refine-tolerance 1 "${FORCINGS[@]}" "${OMEGAS[@]}"
submit single-stiffness-seed1 --preset study --set particles.seed=1 \
  --set contact.wall_calibration=single_stiffness "${FORCINGS[@]}" --omega 15 --omega 18
submit prerotated-seed1 "${STUDY_KEYS[@]}" --set filling.pre_rotation_deg=34 \
  --set particles.seed=1 --forcing 0:120:a --omega 12 --omega 15 --omega 18
submit dt-tc20-seed1 "${STUDY_KEYS[@]}" --set time.dt=2.5e-5 --set particles.seed=1 \
  --forcing 0:120:a --omega 12 --omega 15 --omega 18
submit full-seed2 --preset study --set particles.seed=2 "${FORCINGS[@]}" "${OMEGAS[@]}"
submit full-seed3 --preset study --set particles.seed=3 "${FORCINGS[@]}" "${OMEGAS[@]}"
