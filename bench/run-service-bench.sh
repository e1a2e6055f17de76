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
echo "== standalone engine: paper scene, $DURATION s, sample interval $INTERVAL s, vCPU 0"
taskset -c 0 "$BUILD_DIR"/client/drumsim run --bed-cache "$BEDS" --set time.duration="$DURATION" \
  --set time.sample_interval="$INTERVAL" --out "$WORK/standalone" 2>/dev/null
standalone=$(python3 -c "import json;print(json.load(open('$WORK/standalone/summary.json'))['particle_steps_per_second'])")
echo "   standalone: $standalone particle-steps/s"
taskset -c 0 "$BUILD_DIR"/server/drumsimd --listen 127.0.0.1:0 --port-file "$WORK/port" --store "$WORK/bench.db" \
  --bed-cache "$BEDS" --workers 1 >"$WORK/drumsimd.log" 2>&1 &
daemon=$!
for _ in $(seq 1 100); do [ -s "$WORK/port" ] && break; sleep 0.1; done
echo "== drumsimd (1 worker, vCPU 0), watchers on vCPU 1"
taskset -c 1 "$BUILD_DIR"/bench/drumsim-service-bench --server 127.0.0.1:$(cat "$WORK/port") \
  --duration "$DURATION" --sample-interval "$INTERVAL" --watchers 0 1 10 100 | tee "$WORK/table.txt"
python3 - "$standalone" "$WORK/table.txt" <<'PY'
import sys
standalone = float(sys.argv[1])
rows = [l.split('|') for l in open(sys.argv[2]) if l.startswith('| 0 |')]
if rows:
    daemon = float(rows[0][2])
    print(f"== daemon (0 watchers) / standalone = {daemon:.4g} / {standalone:.4g} = {daemon/standalone:.3f} ({100*(daemon/standalone-1):+.1f}%)")
PY
