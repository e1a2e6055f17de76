#!/usr/bin/env bash
# Every figure of the speed issue in one run on this machine, each printed beside
# the machine (CPU model, vCPUs, the engine's instruction-set level, the build
# and the load average):
#   1. one run on 1 and 2 threads at N = 4500 (the paper's scene) and N = 81000
#      (the paper's drum 18 times longer), and 2 threads / 1 thread;
#   2. the same beside one busy competing process (`bench throughput --load 1`);
#   3. drumsim on 1 and 2 threads against LIGGGHTS 3.8.0 on 1 and 2 MPI ranks on
#      the paper's scene (bench/peers/liggghts, Debian's package), and the ratios.
# Prints figures; never passes or fails on time. Run it on a quiet machine: the
# figures are wall-clock rates.
#   SHORT=1            a quick check that every part runs (fewer steps; the
#                      figures are then rough)
#   STEPS=N            steps per row at N = 4500 (default 20000; SHORT: 2000)
#   LARGE_STEPS=N      steps per row at N = 81000 (default 3000; SHORT: 300)
#   SKIP_LIGGGHTS=1    leave out part 3's peer (its first run settles a bed: minutes)
#   BUILD_DIR=build    the build whose client/drumsim is measured (built if missing)
#   OUT=DIR            where the raw figures go (default speed-table-out)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DRUMSIM="$BUILD_DIR/client/drumsim"
if [ ! -x "$DRUMSIM" ]; then
  cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$BUILD_DIR" -j2 --target drumsim >/dev/null
fi
if [ "${SHORT:-0}" = 1 ]; then
  STEPS=${STEPS:-2000}
  LARGE_STEPS=${LARGE_STEPS:-300}
else
  STEPS=${STEPS:-20000}
  LARGE_STEPS=${LARGE_STEPS:-3000}
fi
OUT=${OUT:-speed-table-out}
mkdir -p "$OUT"
OUT=$(realpath "$OUT")
PEER=$(pwd)/bench/peers/liggghts

CPU_MODEL=$(lscpu | sed -n 's/^Model name: *//p' | head -1)
VERSION=$("$DRUMSIM" --version)
ISA=${VERSION##*.}
MACHINE="$CPU_MODEL, $(nproc) vCPU, ISA level $ISA"
machine() { echo "[$MACHINE; $VERSION; load average $(cut -d' ' -f1-3 /proc/loadavg)]"; }
echo "== machine: $MACHINE"
echo "== build: $VERSION"
echo "== steps: $STEPS at N = 4500, $LARGE_STEPS at N = 81000$([ "${SHORT:-0}" = 1 ] && echo ' (SHORT=1: rough figures)')"
echo "== started $(date -u +%FT%TZ) $(machine)"

# The 2 / 1 thread ratio of each size from a bench JSON file.
ratios() {
  python3 - "$1" "$2" <<'PY'
import json, sys
rows, what = json.load(open(sys.argv[1])), sys.argv[2]
by = {}
for r in rows:
    by.setdefault(r["particles"], {})[r["threads"]] = r
for n, t in sorted(by.items()):
    if 1 in t and 2 in t:
        a, b = t[1], t[2]
        same = "same bits" if a["final_state_fnv1a"] == b["final_state_fnv1a"] else "BITS DIFFER"
        print(f"   N = {n:6d} {what}: 1 thread {a['particle_steps_per_second']:.4g} p-steps/s "
              f"({a['ns_per_particle_step']:.1f} ns), 2 threads {b['particle_steps_per_second']:.4g} "
              f"({b['ns_per_particle_step']:.1f} ns): 2T/1T = {b['particle_steps_per_second'] / a['particle_steps_per_second']:.2f}x ({same})")
PY
}

for load in 0 1; do
  if [ "$load" = 0 ]; then what="no competing process"; else what="one busy competing process"; fi
  echo
  echo "== 1 and 2 threads, $what, vCPUs 0 and 1 $(machine)"
  for n in 4500 81000; do
    steps=$STEPS
    [ "$n" = 81000 ] && steps=$LARGE_STEPS
    # --shape long at N = 4500 is the paper's scene, its settled bed in cell order.
    taskset -c 0,1 "$DRUMSIM" bench throughput --shape long --particles "$n" --steps "$steps" \
      --threads 1 2 --load "$load" --json "$OUT/threads_${n}_load${load}.json" \
      | tee "$OUT/threads_${n}_load${load}.txt" | sed 's/^/   /'
  done
  python3 -c "import json,sys; json.dump(sum((json.load(open(f)) for f in sys.argv[2:]), []), open(sys.argv[1], 'w'))" \
    "$OUT/threads_load${load}.json" "$OUT/threads_4500_load${load}.json" "$OUT/threads_81000_load${load}.json"
  ratios "$OUT/threads_load${load}.json" "($what)"
done

echo
echo "== drumsim 1 and 2 threads against LIGGGHTS 1 and 2 ranks, the paper's scene (N = 4500), $STEPS steps $(machine)"
taskset -c 0,1 "$DRUMSIM" bench throughput --particles 4500 --steps "$STEPS" --threads 1 2 \
  --json "$OUT/paper.json" | tee "$OUT/paper.txt" | sed 's/^/   /'
l1=0
l2=0
if [ "${SKIP_LIGGGHTS:-0}" != 1 ] && [ -x "$PEER/run.sh" ]; then
  # The peer's settled bed is kept in LIGGGHTS_WORK, so only the first run settles.
  export LIGGGHTS_WORK=${LIGGGHTS_WORK:-$OUT/liggghts-work}
  echo "   LIGGGHTS 3.8.0 (bench/peers/liggghts/run.sh, work folder $LIGGGHTS_WORK): 1 rank on vCPU 0, then 2 ranks $(machine)"
  PIN1=0 NSTEPS=$STEPS "$PEER/run.sh" >"$OUT/liggghts.txt" 2>&1 || echo "   LIGGGHTS failed: see $OUT/liggghts.txt"
  grep -E "bench_np[12]:" "$OUT/liggghts.txt" | sed 's/^/   /' || true
  rate() { { grep -E "$1:" "$OUT/liggghts.txt" || true; } | sed -E 's/.*-> ([0-9.e+]+) particle-steps.*/\1/' | tail -1; }
  l1=$(rate bench_np1)
  l2=$(rate bench_np2)
else
  echo "   LIGGGHTS skipped (SKIP_LIGGGHTS=1 or no $PEER/run.sh)"
fi
python3 - "$OUT/paper.json" "${l1:-0}" "${l2:-0}" "$MACHINE" <<'PY'
import json, sys
rows, l1, l2, machine = json.load(open(sys.argv[1])), float(sys.argv[2] or 0), float(sys.argv[3] or 0), sys.argv[4]
print(f"   {'engine':22s} {'p-steps/s':>11s} {'ns/p-step':>10s} {'vs LIGGGHTS 1 rank':>19s} {'vs 2 ranks':>11s}")
for r in rows:
    ps = r["particle_steps_per_second"]
    v1 = f"{ps / l1:.2f}x" if l1 > 0 else "-"
    v2 = f"{ps / l2:.2f}x" if l2 > 0 else "-"
    print(f"   drumsim {r['threads']} thread(s)     {ps:11.4g} {1e9 / ps:10.1f} {v1:>19s} {v2:>11s}")
for name, l in (("LIGGGHTS 1 rank", l1), ("LIGGGHTS 2 ranks", l2)):
    if l > 0:
        print(f"   {name:22s} {l:11.4g} {1e9 / l:10.1f}")
print(f"   [{machine}]")
PY
echo
echo "== finished $(date -u +%FT%TZ) $(machine); raw figures in $OUT"
