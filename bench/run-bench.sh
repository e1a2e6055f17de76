#!/usr/bin/env bash
# drumsim's benchmark: the paper's scene single-threaded on vCPU 0, the same
# scene in LIGGGHTS (bench/peers/liggghts, Debian package) in the same run,
# the ratio, drumsim on 1 and 2 threads against LIGGGHTS on 1 and 2 ranks (and the
# same two drumsim rows beside a busy competing process), what the second vCPU adds (two engines at once, one per vCPU, as
# the daemon's worker pool runs them), and the cost per step at N = 4500,
# 20000 and 80000, one run on 1 and 2 threads in double and mixed precision against
# LIGGGHTS on 1 and 2 MPI ranks, the cost per particle-step up to N = 320000 with and
# without Morton reordering, the speed-against-error tables (dt, and mixed precision)
# and the study's price. Prints figures; never passes or fails on time.
#   SKIP_LIGGGHTS=1  skip the peer     SIZES="4500 20000" (settled, cached; 80000 settles for long)   STEPS=20000
#   LONG_SIZES="4500 18000 81000 319500"  (the long-drum scaling table)
#   SKIP_ACCURACY=1  skip the speed-against-error tables (about 8 CPU minutes)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
STEPS=${STEPS:-20000}
SIZES=${SIZES:-"4500 20000"}
PEER=${PEER:-$(pwd)/bench/peers/liggghts}
./deploy/install-deps.sh
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j2 --target drumsim >/dev/null
DRUMSIM="$BUILD_DIR/client/drumsim"
OUT=${OUT:-bench-out}
mkdir -p "$OUT"
# The machine beside every figure: CPU model (lscpu) and the engine's instruction-set level.
CPU_MODEL=$(lscpu | sed -n 's/^Model name: *//p' | head -1)
ISA=$("$DRUMSIM" --version | sed -E 's/.*\.//')
MACHINE="$CPU_MODEL, $(nproc) vCPU, $ISA"
echo "== machine: $MACHINE; load: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== drumsim $(git describe --always --dirty 2>/dev/null), paper scene, 1 thread pinned to vCPU 0 [$MACHINE]"
taskset -c 0 "$DRUMSIM" bench throughput --particles 4500 --steps "$STEPS" --json "$OUT/drumsim_4500.json" | tee "$OUT/drumsim_4500.txt"
ours=$(python3 -c "import json;print(json.load(open('$OUT/drumsim_4500.json'))[0]['particle_steps_per_second'])")

if [ "${SKIP_LIGGGHTS:-0}" != 1 ] && [ -x "$PEER/run.sh" ]; then
  echo "== LIGGGHTS 3.8.0, same scene (mesh drum), 1 rank pinned to vCPU 0 and 2 ranks, $STEPS steps ($MACHINE)"
  export LIGGGHTS_WORK=${LIGGGHTS_WORK:-$(realpath -m "$OUT")/liggghts-work}
  PIN1=0 NSTEPS=$STEPS "$PEER/run.sh" > "$OUT/liggghts.txt" 2>&1 || true
  grep -E "bench_np[12]:" "$OUT/liggghts.txt" || tail -5 "$OUT/liggghts.txt"
  theirs=$(grep -E "bench_np1:" "$OUT/liggghts.txt" | sed -E 's/.*-> ([0-9.e+]+) particle-steps.*/\1/' | tail -1)
  theirs2=$(grep -E "bench_np2:" "$OUT/liggghts.txt" | sed -E 's/.*-> ([0-9.e+]+) particle-steps.*/\1/' | tail -1)
  if [ -n "$theirs" ]; then
    python3 -c "o=$ours;t=$theirs;print(f'== ratio drumsim / LIGGGHTS (1 thread each, vCPU 0): {o:.4g} / {t:.4g} = {o/t:.2f}x  ({1e9/o:.0f} vs {1e9/t:.0f} ns per particle-step; $MACHINE)')"
  fi
fi

echo "== drumsim 1 and 2 threads against LIGGGHTS 1 and 2 ranks, paper scene (N = 4500), $STEPS steps, vCPUs 0 and 1 ($MACHINE)"
taskset -c 0,1 "$DRUMSIM" bench throughput --particles 4500 --steps "$STEPS" --threads 1 2 \
  --json "$OUT/paper_threads.json" | tee "$OUT/paper_threads.txt"
python3 - "$OUT/paper_threads.json" "${theirs:-0}" "${theirs2:-0}" "$MACHINE" <<'PY'
import json, sys
rows, l1, l2, machine = json.load(open(sys.argv[1])), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
for r in rows:
    ps = r["particle_steps_per_second"]
    vs = f" = {ps/l1:.2f}x LIGGGHTS 1 rank ({l1:.4g}), {ps/l2:.2f}x LIGGGHTS 2 ranks ({l2:.4g})" if l1 > 0 and l2 > 0 else ""
    print(f"   drumsim {r['threads']} thread(s): {ps:.4g} particle-steps/s{vs}  [{machine}]")
PY

echo "== under contention: the same, with one busy competing process on vCPUs 0 and 1 (bench throughput --load 1; $MACHINE)"
taskset -c 0,1 "$DRUMSIM" bench throughput --particles 4500 --steps "$STEPS" --threads 1 2 --load 1 \
  --json "$OUT/paper_threads_load1.json" | tee "$OUT/paper_threads_load1.txt"

echo "== one run on 1 and 2 threads, double and mixed, N = ${THREAD_SIZES:-4500 18000 81000} (long drums; unpinned: 2 threads need both vCPUs; $MACHINE)"
"$DRUMSIM" bench throughput --shape long --particles ${THREAD_SIZES:-4500 18000 81000} \
  --steps "${THREAD_STEPS:-3000}" --threads 1 2 --precision double mixed --json "$OUT/threads.json" \
  | tee "$OUT/threads.txt"
if [ -n "${theirs2:-}" ]; then
  python3 - "$OUT/threads.json" "$theirs" "$theirs2" <<'PY'
import json, sys
rows, l1, l2 = json.load(open(sys.argv[1])), float(sys.argv[2]), float(sys.argv[3])
for r in rows:
    if r["particles"] == 4500:
        print(f"   N 4500 {r['precision']:6s} {r['threads']} thread(s): {r['particle_steps_per_second']:.4g}"
              f" = {r['particle_steps_per_second']/l1:.2f}x LIGGGHTS 1 rank, {r['particle_steps_per_second']/l2:.2f}x 2 ranks")
PY
fi

echo "== cost per particle-step up to N = 320000: the paper's drum made longer (bed repeated): sorted, shuffled, shuffled + reordered (vCPU 0) [$MACHINE]"
taskset -c 0 "$DRUMSIM" bench throughput --shape long --particles ${LONG_SIZES:-4500 18000 81000 319500} \
  --steps "${LONG_STEPS:-2000}" --json "$OUT/long_sorted.json" | tee "$OUT/long_sorted.txt"
taskset -c 0 "$DRUMSIM" bench throughput --shape long --particles ${LONG_SIZES:-4500 18000 81000 319500} \
  --shuffle --reorder-interval 0 2000 --steps "${LONG_STEPS:-2000}" --json "$OUT/long_shuffled.json" \
  | tee "$OUT/long_shuffled.txt"

echo "== second vCPU: two paper-scene engines at once (vCPU 0 and vCPU 1) [$MACHINE]"
taskset -c 0 "$DRUMSIM" bench throughput --particles 4500 --steps "$STEPS" --json "$OUT/core0.json" > "$OUT/core0.txt" &
p0=$!
taskset -c 1 "$DRUMSIM" bench throughput --particles 4500 --steps "$STEPS" --json "$OUT/core1.json" > "$OUT/core1.txt" &
p1=$!
wait $p0 $p1
python3 - "$OUT" "$ours" <<'PY'
import json, sys
out, single = sys.argv[1], float(sys.argv[2])
a = json.load(open(f"{out}/core0.json"))[0]["particle_steps_per_second"]
b = json.load(open(f"{out}/core1.json"))[0]["particle_steps_per_second"]
print(f"   vCPU 0: {a:.4g}, vCPU 1: {b:.4g}, together {a+b:.4g} particle-steps/s = {(a+b)/single:.2f}x one engine alone")
PY

echo "== O(N): cost per step for drums of the paper's shape and fill, N = $SIZES (settled beds, cached; vCPU 0) [$MACHINE]"
taskset -c 0 "$DRUMSIM" bench throughput --particles $SIZES --steps "${SCALING_STEPS:-5000}" --json "$OUT/scaling.json"

if [ "${SKIP_ACCURACY:-0}" != 1 ]; then
  echo "== speed against error: dt = t_c/20, t_c/50, t_c/100 against t_c/200 (1000 grains, vCPU 0; SKIP_ACCURACY=1 skips) [$MACHINE]"
  taskset -c 0 "$DRUMSIM" bench accuracy | tee "$OUT/accuracy.md"
  echo "== mixed precision against double (restitution by phase, a resting bed for 10 s, Delta K_min over 3 seeds, hard cases; vCPU 0) [$MACHINE]"
  taskset -c 0 "$DRUMSIM" bench accuracy --precision | tee "$OUT/precision.md"
fi

echo "== what the study costs (both precisions, both thread modes) [$MACHINE]"
"$DRUMSIM" bench price | tee "$OUT/price.txt"
