#!/usr/bin/env bash
# Neighbour rebuilds and cost per particle-step at N = 4500 / 20000 / 81000 / 320000,
# before and after, in one run (docs/performance.md, "Rebuilds"): one thread pinned
# to one vCPU, each row printing its rebuild count, the mean speed of the grains that
# set the rebuilds off (v_trig) and the contacts per particle.
#   1. long drums (the paper's drum k times longer, its settled bed repeated):
#      the copies translated (before: the bench's bed until this round) and
#      mirrored (after: the default now);
#   2. drums of the paper's shape scaled up (settled beds, cached): the default
#      skin 0.1 d and the skin 0.14 d that a skin chosen from the measured
#      displacement rate would take at N = 20000 (the optimum of
#      rebuilds x their cost against the list's size grows as the square root
#      of the trigger speed: 0.1 d x sqrt(82 / 43)).
# Prints figures; never passes or fails on time.
#   STEPS=2000  LARGE_STEPS=1000 (N = 319500)  CPU=1  BUILD_DIR=build  BED_CACHE=...
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DRUMSIM="$BUILD_DIR/client/drumsim"
[ -x "$DRUMSIM" ] || { cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null;
                       cmake --build "$BUILD_DIR" -j2 --target drumsim >/dev/null; }
STEPS=${STEPS:-2000}
LARGE_STEPS=${LARGE_STEPS:-1000}
CPU=${CPU:-1}
cache=()
[ -n "${BED_CACHE:-}" ] && cache=(--bed-cache "$BED_CACHE")
echo "== $("$DRUMSIM" --version); $(lscpu | sed -n 's/^Model name: *//p' | head -1), $(nproc) vCPU; one thread on vCPU $CPU; load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== long drums, copies translated (before) and mirrored (after), $STEPS steps ($LARGE_STEPS at N = 319500)"
taskset -c "$CPU" "$DRUMSIM" bench throughput --shape long --particles 4500 18000 81000 \
  --tiling translated mirrored --steps "$STEPS" "${cache[@]}"
taskset -c "$CPU" "$DRUMSIM" bench throughput --shape long --particles 319500 \
  --tiling translated mirrored --steps "$LARGE_STEPS" "${cache[@]}" | tail -n +3
echo "== scaled drums (settled), skin 0.1 d (the default) and 0.14 d, $STEPS steps"
taskset -c "$CPU" "$DRUMSIM" bench throughput --particles 4500 20000 --skin-fraction 0.1 0.14 \
  --steps "$STEPS" "${cache[@]}"
echo "== done; load average $(cut -d' ' -f1-3 /proc/loadavg)"
