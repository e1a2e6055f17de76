#!/usr/bin/env bash
# The Fig. 3b reproduction experiments of docs/reproduction.md, end to end
# through a daemon: sweeps over (A, f) x Omega with several seeds, refitted with
# each Delta K_min definition, the study's protocol on a subset, and the
# vibration's frequency response. Long (an hour or more on 2 cores); it prints
# figures and writes CSV and plots, it never passes or fails on them.
#
#   DRUMSIM_SERVER=HOST:PORT bench/run-reproduction.sh [EXPERIMENT ...]
#
# Experiments (default: all, in this order):
#   medium     1500-grain drum (docs/examples/sweep_medium_drum.json), 6 s from the
#              pre-rotated bed, window 1-6 s, forcings a f h h+ (120 Hz) and e
#              (240 Hz), Omega 1.5-7 rpm, SEEDS seeds (default 3)
#   study      the study's protocol (--preset study: level bed, two turns,
#              dt = t_c/50) on the same drum, A = 0 and 1.0 um, Omega 4-7 rpm
#              (around this drum's short-protocol Omega_c of 5-6 rpm)
#   resonance  the 1500-grain drum driven on its own mode: A = 0.6667 um at 180 Hz
#              (the peak wall speed of A = 1.0 um at 120 Hz, 754 um/s; the medium
#              drum's response at 180 Hz matches the paper drum's at 120 Hz), as
#              `medium`, SEEDS seeds; compare with medium's forcing a (A = 0)
#   f240       the 1500-grain drum with the study's 240 Hz forcing e (A = 0.416 um),
#              as `medium`, SEEDS seeds
#   fh         the 1500-grain drum with forcings f and h (A = 0.555, 0.833 um at
#              120 Hz), as `medium`, SEEDS seeds (the amplitudes between a and h+)
#   paper      the paper's drum with the short protocol of docs/reproduction.md
#              (docs/examples/sweep_short_runs.json), the same forcings, SEEDS seeds
#   paper-fh   the paper's drum, forcings f and h only (A = 0.555, 0.833 um at
#              120 Hz), as `paper` (completes a paper sweep that ran a, h+ and e)
#   options    the code options of docs/reproduction_options.md on the paper's drum:
#              default, contact.wall_sliding_spring=unprojected and
#              contact.rolling_stiffness_ratio=0.4 at A = 0 and 1.0 um, and
#              vibration.mode=breathing at 1.0 um (at A = 0 it is the default bit
#              for bit), Omega 2.5, 3.5, 4.5 rpm, OPTION_SEEDS seeds (default 2):
#              42 runs, one sweep per configuration
#   response   `drumsim vibration-response` on both drums (local, no daemon)
# Outputs: OUT (default drumsim-out/reproduction)/<experiment>_{points,fits}.csv,
# <experiment>_hinge.* / _critical.* (drumsim plot sweep), response_*.{csv,svg,png}.
# Without DRUMSIM_SERVER a daemon is started on ./drumsim-data-repro (2 workers).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DRUMSIM="$BUILD_DIR/client/drumsim"
OUT=${OUT:-drumsim-out/reproduction}
SEEDS=${SEEDS:-3}
OPTION_SEEDS=${OPTION_SEEDS:-2}
mkdir -p "$OUT"
if [ -z "${DRUMSIM_SERVER:-}" ]; then
  cmake -S . -B "$BUILD_DIR" >/dev/null
  cmake --build "$BUILD_DIR" -j2 --target drumsimd drumsim
  . ./deploy/daemon-lib.sh
  start_drumsimd "$BUILD_DIR" "${DRUMSIM_DATA:-$PWD/drumsim-data-repro}"
fi
experiments=("$@")
[ ${#experiments[@]} -gt 0 ] || experiments=(medium study paper response)
FORCINGS=(--forcing 0:120:a --forcing 0.555:120:f --forcing 0.833:120:h --forcing 1.0:120:h+ --forcing 0.416:240:e)
OMEGAS=()
for w in 1.5 2 2.5 3 3.5 4 4.5 5 5.5 6 7; do OMEGAS+=(--omega "$w"); done

sweep() {  # name, then sweep submit arguments
  local name=$1; shift
  local start id
  start=$(date +%s)
  id=$("$DRUMSIM" sweep submit "$@" | head -n 1)
  echo "== $name: sweep $id: drumsim sweep submit $*"
  "$DRUMSIM" sweep watch "$id" >/dev/null || true
  echo "$name wall time: $(( $(date +%s) - start )) s"
  report "$name" "$id"
}

report() {  # name, sweep id
  "$DRUMSIM" sweep refit "$2" --points-csv "$OUT/$1_points.csv" --fits-csv "$OUT/$1_fits.csv"
  "$DRUMSIM" sweep refit "$2" --regime strict --definition gap_mean --definition gap_median
  "$DRUMSIM" plot sweep "$2" --out "$OUT/$1" >/dev/null
}

for e in "${experiments[@]}"; do
  case $e in
    medium)
      sweep medium --scene docs/examples/sweep_medium_drum.json --set time.duration=6 \
        --set analysis.steady_window_start=0.1666666667 --seeds "$SEEDS" "${FORCINGS[@]}" "${OMEGAS[@]}" ;;
    study)
      sweep study --scene docs/examples/sweep_medium_drum.json --preset study \
        --forcing 0:120:a --forcing 1.0:120:h+ --omega 4 --omega 5 --omega 6 --omega 7 ;;
    resonance)
      sweep resonance --scene docs/examples/sweep_medium_drum.json --set time.duration=6 \
        --set analysis.steady_window_start=0.1666666667 --seeds "$SEEDS" \
        --forcing 0.6667:180:h180 "${OMEGAS[@]}" ;;
    f240)
      sweep f240 --scene docs/examples/sweep_medium_drum.json --set time.duration=6 \
        --set analysis.steady_window_start=0.1666666667 --seeds "$SEEDS" \
        --forcing 0.416:240:e "${OMEGAS[@]}" ;;
    fh)
      sweep fh --scene docs/examples/sweep_medium_drum.json --set time.duration=6 \
        --set analysis.steady_window_start=0.1666666667 --seeds "$SEEDS" \
        --forcing 0.555:120:f --forcing 0.833:120:h "${OMEGAS[@]}" ;;
    paper)
      sweep paper --scene docs/examples/sweep_short_runs.json --seeds "$SEEDS" \
        "${FORCINGS[@]}" "${OMEGAS[@]}" ;;
    paper-fh)
      sweep paper_fh --scene docs/examples/sweep_short_runs.json --seeds "$SEEDS" \
        --forcing 0.555:120:f --forcing 0.833:120:h "${OMEGAS[@]}" ;;
    options)
      OPT_OMEGAS=(--omega 2.5 --omega 3.5 --omega 4.5)
      sweep options_default --scene docs/examples/sweep_short_runs.json --seeds "$OPTION_SEEDS" \
        --forcing 0:120:a --forcing 1.0:120:h+ "${OPT_OMEGAS[@]}"
      sweep options_unprojected --scene docs/examples/sweep_short_runs.json \
        --seeds "$OPTION_SEEDS" --set contact.wall_sliding_spring=unprojected \
        --forcing 0:120:a --forcing 1.0:120:h+ "${OPT_OMEGAS[@]}"
      sweep options_roll25 --scene docs/examples/sweep_short_runs.json \
        --seeds "$OPTION_SEEDS" --set contact.rolling_stiffness_ratio=0.4 \
        --forcing 0:120:a --forcing 1.0:120:h+ "${OPT_OMEGAS[@]}"
      sweep options_breathing --scene docs/examples/sweep_short_runs.json \
        --seeds "$OPTION_SEEDS" --set vibration.mode=breathing \
        --forcing 1.0:120:h+ "${OPT_OMEGAS[@]}" ;;
    response)
      "$DRUMSIM" vibration-response --scene docs/examples/sweep_short_runs.json --out "$OUT/response_paper"
      "$DRUMSIM" vibration-response --scene docs/examples/sweep_short_runs.json \
        --set contact.wall_calibration=single_stiffness --out "$OUT/response_paper_single_stiffness"
      "$DRUMSIM" vibration-response --scene docs/examples/sweep_medium_drum.json --out "$OUT/response_medium" ;;
    *) echo "unknown experiment $e (medium, study, resonance, f240, fh, paper, paper-fh, options, response)" >&2; exit 2 ;;
  esac
done
