#!/usr/bin/env bash
# Replays rows of the committed result CSVs with the current build and cold
# caches, and prints each row as identical or different with both values.
# Not part of the test suite: each row is a whole run (a minute or more).
#
#   bench/replay-docs.sh [--rows N] [--only I,J,...] [--scene FILE] CSV [CSV ...]
#
# CSV: a `sweep refit --points-csv` file (docs/img/repro_*_points.csv) with columns
# amplitude_um, frequency_hz, omega_rpm, seed, delta_k_min_lowest_J,
# vibration_floor_J, regime_strict. --rows N (default 6) takes N rows spread evenly
# over all the files' SUCCEEDED rows (always the same rows for the same files);
# --only I,J,... replays only those of the N rows (1-based), e.g. to finish a replay.
# --scene: the base scene the rows were made with (default
# docs/examples/sweep_short_runs.json, the paper drum's short protocol). Each row
# runs `drumsim run --no-bed-cache` (a fresh settle: no bed of any build is
# reused) and is compared to the CSV's printed digits (10 significant).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DRUMSIM="$BUILD_DIR/client/drumsim"
rows=6
only=
scene=docs/examples/sweep_short_runs.json
csvs=()
while [ $# -gt 0 ]; do
  case $1 in
    --rows) rows=$2; shift 2 ;;
    --only) only=$2; shift 2 ;;
    --scene) scene=$2; shift 2 ;;
    *) csvs+=("$1"); shift ;;
  esac
done
[ ${#csvs[@]} -gt 0 ] || { sed -n 2,16p "$0"; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "build: $("$DRUMSIM" --version); scene $scene; rows $rows${only:+ (only $only)} of ${csvs[*]}"
python3 - "$rows" "$only" "${csvs[@]}" > "$work/rows.tsv" <<'PY'
import csv, sys
n = int(sys.argv[1])
only = {int(i) for i in sys.argv[2].split(",") if i}
rows = []
for path in sys.argv[3:]:
    with open(path) as f:
        for r in csv.DictReader(f):
            if r.get("state") == "SUCCEEDED":
                r["_file"] = path
                rows.append(r)
if not rows:
    sys.exit("replay-docs: no SUCCEEDED rows")
step = max(1, len(rows) // n)
for k, r in enumerate(rows[::step][:n], start=1):
    if only and k not in only:
        continue
    print("\t".join([r["_file"], r.get("forcing", ""), r["amplitude_um"], r["frequency_hz"],
                     r["omega_rpm"], r["seed"], r["delta_k_min_lowest_J"],
                     r.get("vibration_floor_J", ""), r.get("regime_strict", ""),
                     r.get("run_id", "")]))
PY
same=0; differ=0
while IFS=$'\t' read -r file forcing amp freq rpm seed dk floor strict run_id; do
  out="$work/run"
  rm -rf "$out"
  amp_m=$(python3 -c "print(float('$amp') * 1e-6)")
  if ! "$DRUMSIM" run --scene "$scene" --set vibration.amplitude="$amp_m" \
      --set vibration.frequency="$freq" --set drum.omega_rpm="$rpm" --set particles.seed="$seed" \
      --no-bed-cache --out "$out" >/dev/null 2>"$work/err"; then
    echo "ERROR $file $forcing $rpm rpm seed $seed: $(tail -1 "$work/err")"; differ=$((differ + 1)); continue
  fi
  verdict=$(python3 - "$out/summary.json" "$dk" "$floor" "$strict" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
def g10(x):
    return "" if x in (None, "") else "%.10g" % float(x)
now = (g10(s.get("delta_k_min_lowest")), g10(s.get("vibration_floor", 0)), s.get("regime_strict", ""))
was = (g10(sys.argv[2]), g10(sys.argv[3] or 0), sys.argv[4])
tag = "identical" if now == was else "different"
print(f"{tag}\tcsv dKmin {was[0]} J floor {was[1]} J {was[2]}\tnow dKmin {now[0]} J floor {now[1]} J {now[2]}")
PY
)
  case $verdict in identical*) same=$((same + 1)) ;; *) differ=$((differ + 1)) ;; esac
  printf '%s  %s A=%s um f=%s Hz %s rpm seed %s (%s, %s)\n' "${verdict%%$'\t'*}" "$forcing" "$amp" "$freq" "$rpm" "$seed" "$(basename "$file")" "$run_id"
  printf '    %s\n' "$(cut -f2- <<<"$verdict" | tr '\t' '\n' | paste -sd ';' | sed 's/;/\n    /')"
done < "$work/rows.tsv"
echo "replay: $same identical, $differ different"
