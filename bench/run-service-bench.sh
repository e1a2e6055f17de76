#!/usr/bin/env bash
# The service benchmark: the engine's throughput inside drumsimd (1 worker,
# pinned to vCPU 0) against the standalone engine on the same scene (also
# vCPU 0), and WatchRun with 1, 10 and 100 watchers (clients on vCPU 1):
# samples per second delivered and the worker's slowdown. Prints figures only.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DURATION=${DURATION:-0.3}
INTERVAL=${INTERVAL:-1e-4}
./deploy/install-deps.sh
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j2 --target drumsimd drumsim drumsim-service-bench >/dev/null
WORK=$(mktemp -d /tmp/drumsim-service-bench.XXXXXX)
trap 'kill -TERM $daemon 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$WORK"' EXIT
BEDS=${BEDS:-$HOME/.cache/drumsim/beds}
REPEAT=${REPEAT:-3}
echo "== standalone engine: paper scene, $DURATION s, sample interval $INTERVAL s, vCPU 0, $REPEAT runs"
standalone=""
for i in $(seq 1 "$REPEAT"); do
  taskset -c 0 "$BUILD_DIR"/client/drumsim run --bed-cache "$BEDS" --set time.duration="$DURATION" \
    --set time.sample_interval="$INTERVAL" --out "$WORK/standalone$i" 2>/dev/null
  standalone="$standalone $(python3 -c "import json;print(json.load(open('$WORK/standalone$i/summary.json'))['particle_steps_per_second'])")"
done
echo "   standalone:$standalone particle-steps/s"
taskset -c 0 "$BUILD_DIR"/server/drumsimd --listen 127.0.0.1:0 --port-file "$WORK/port" --store "$WORK/bench.db" --no-reuse-results \
  --bed-cache "$BEDS" --workers 1 >"$WORK/drumsimd.log" 2>&1 &
daemon=$!
for _ in $(seq 1 100); do [ -s "$WORK/port" ] && break; sleep 0.1; done
echo "== drumsimd (1 worker, vCPU 0), watchers on vCPU 1; the 0-watcher row $REPEAT times"
zeros=$(for i in $(seq 1 "$REPEAT"); do printf '0 '; done)
taskset -c 1 "$BUILD_DIR"/bench/drumsim-service-bench --server 127.0.0.1:$(cat "$WORK/port") \
  --duration "$DURATION" --sample-interval "$INTERVAL" --watchers $zeros 1 10 100 | tee "$WORK/table.txt"
python3 - "$WORK/table.txt" $standalone <<'PY'
import statistics, sys
standalone = [float(x) for x in sys.argv[2:]]
daemon = [float(l.split('|')[2]) for l in open(sys.argv[1]) if l.startswith('| 0 |')]
if daemon and standalone:
    d, s = statistics.median(daemon), statistics.median(standalone)
    print(f"== daemon / standalone (medians of {len(daemon)} and {len(standalone)} runs) = {d:.4g} / {s:.4g} = {d/s:.3f} ({100*(d/s-1):+.1f}%)")
    print(f"   spread: daemon {min(daemon):.4g}-{max(daemon):.4g}, standalone {min(standalone):.4g}-{max(standalone):.4g}")
PY
