#!/usr/bin/env bash
# The Slurm benchmark: the same small sweep through drumsimd's local pool and
# through drumsimd --executor slurm on the one-node cluster of
# ci/slurm-single-node.sh (brought up if no cluster answers; left as found),
# in one run: wall time of each, per point the overhead of the executor
# (CreateSweep to the point's first sample; its last sample to its forcing's
# stored Omega_c fit), and a check that both stored the same Delta K_min bit
# for bit. Prints figures; never passes or fails on time (it exits 1 only if
# a sweep did not succeed or the Delta K_min values differ).
#
# The sweep: docs/examples/sweep_medium_drum.json (1500 grains) with
# BENCH_DURATION s of rotation per point (default 1.5; the steady window is
# the scene's fraction of it), forcings BENCH_FORCINGS (default "0:120
# 1.416:120", A in um), speeds BENCH_OMEGAS (default "2 5 8" rpm): 6 points.
# Both executors run 2 points at once (--workers 2; --slurm-max-concurrent 2
# on a node of nproc CPUs) and load the same settled bed (settled once
# first, so neither pays for the settling).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
DURATION=${BENCH_DURATION:-1.5}
FORCINGS=${BENCH_FORCINGS:-0:120 1.416:120}
OMEGAS=${BENCH_OMEGAS:-2 5 8}
CONCURRENCY=${BENCH_CONCURRENCY:-2}
cmake --build "$BUILD_DIR" -j2 --target drumsimd drumsim drumsim-sweep-bench >/dev/null

slurm_answers() { command -v sinfo >/dev/null && [ -r "${SLURM_CONF:-/etc/slurm/slurm.conf}" ] && timeout 20 sinfo -h >/dev/null 2>&1; }
if ! slurm_answers; then
  echo "== no Slurm answers here: bash ci/slurm-single-node.sh up"
  bash ci/slurm-single-node.sh up
fi

WORK=$(mktemp -d /tmp/drumsim-slurm-bench.XXXXXX)
daemon=""
cleanup() {
  if [ -n "$daemon" ]; then kill -TERM "$daemon" 2>/dev/null || true; wait "$daemon" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT
python3 - "$DURATION" >"$WORK/scene.json" <<'PY'
import json, sys
scene = json.load(open("docs/examples/sweep_medium_drum.json"))
scene["time"]["duration"] = float(sys.argv[1])
print(json.dumps(scene))
PY
args=(--scene "$WORK/scene.json")
for f in $FORCINGS; do args+=(--forcing "$f"); done
for w in $OMEGAS; do args+=(--omega "$w"); done
mkdir -p "$WORK/beds"
echo "== settling the bed once (drumsim run, cached in $WORK/beds)"
"$BUILD_DIR"/client/drumsim run --scene "$WORK/scene.json" --bed-cache "$WORK/beds" --set time.duration=0.001 \
  --out "$WORK/warm" >/dev/null 2>&1

# run_sweep NAME DRUMSIMD_ARGS...: one daemon, one sweep, its JSON line in $WORK/NAME.json
run_sweep() {
  local name=$1; shift
  mkdir -p "$WORK/$name"
  "$BUILD_DIR"/server/drumsimd --listen 127.0.0.1:0 --port-file "$WORK/$name/port" --store "$WORK/$name/runs.db" \
    --no-reuse-results --bed-cache "$WORK/beds" "$@" >"$WORK/$name/drumsimd.log" 2>&1 &
  daemon=$!
  for _ in $(seq 1 100); do [ -s "$WORK/$name/port" ] && break; sleep 0.1; done
  echo "== $name: drumsimd $*"
  "$BUILD_DIR"/bench/drumsim-sweep-bench --server "127.0.0.1:$(cat "$WORK/$name/port")" --label "$name" "${args[@]}" \
    >"$WORK/$name.json"
  kill -TERM "$daemon"; wait "$daemon" || true; daemon=""
}
run_sweep local --workers "$CONCURRENCY"
run_sweep slurm --executor slurm --shared-dir "$WORK/shared" --slurm-max-concurrent "$CONCURRENCY" \
  --slurm-poll-interval "${BENCH_POLL_INTERVAL:-1}"
grep -h "Slurm job array" "$WORK/slurm/drumsimd.log" | sed 's/^/   /' || true

python3 - "$WORK/local.json" "$WORK/slurm.json" "$DURATION" "$CONCURRENCY" <<'PY'
import json, statistics, sys
local, slurm = (json.load(open(p)) for p in sys.argv[1:3])
c = int(sys.argv[4])
def overheads(r):
    pts = r["points"]
    # Points that started at once: CreateSweep to their first sample.
    by_start = sorted(pts, key=lambda p: p["t_first_sample"])
    first = [p["t_first_sample"] for p in by_start[:c]]
    # The others waited for a slot: the point stored that freed it to their first sample.
    stored = sorted(p["t_stored"] for p in pts)
    handoff = [p["t_first_sample"] - stored[k] for k, p in enumerate(by_start[c:])]
    # Each forcing's fit waits for its last point: that point's last sample to the stored fit.
    fit = []
    for f in sorted({p["forcing_index"] for p in pts}):
        mine = [p for p in pts if p["forcing_index"] == f and "t_fit" in p]
        if mine:
            last = max(mine, key=lambda p: p["t_last_sample"])
            fit.append(last["t_fit"] - last["t_last_sample"])
    stored_after = [p["t_stored"] - p["t_last_sample"] for p in pts]
    engine = sum(p.get("engine_wall_seconds", 0) for p in pts)
    return first, handoff, fit, stored_after, engine
med = lambda xs: f"{statistics.median(xs):.2f}" if xs else "-"
rng = lambda xs: f"{min(xs):.2f}-{max(xs):.2f}" if xs else "-"
print(f"== one sweep: {len(local['points'])} points of {sys.argv[3]} s each (1500 grains), {c} at a time, same settled bed")
print("| executor | sweep wall s | engine s (sum over points) | submit -> first sample s (first points) | point stored -> next point's first sample s (median, range) | last sample -> point stored s (median) | last sample -> stored Omega_c fit s (per forcing) |")
print("|---|---|---|---|---|---|---|")
for r in (local, slurm):
    first, handoff, fit, stored_after, engine = overheads(r)
    print(f"| {r['label']} | {r['wall_seconds']:.1f} | {engine:.1f} | {', '.join(f'{x:.2f}' for x in first)} | "
          f"{med(handoff)} ({rng(handoff)}) | {med(stored_after)} | {', '.join(f'{x:.2f}' for x in fit)} |")
ok = local["state"].endswith("SUCCEEDED") and slurm["state"].endswith("SUCCEEDED")
same = True
for a, b in zip(local["points"], slurm["points"]):
    eq = a["delta_k_min"] == b["delta_k_min"] and a["delta_k_min"] != ""
    same = same and eq
    print(f"   point {a['index']} (forcing {a['forcing_index']}, {a['omega_rpm']:g} rpm): engine {a.get('engine_wall_seconds', 0):.1f} | "
          f"{b.get('engine_wall_seconds', 0):.1f} s, Slurm job {b.get('slurm_job_id', '')}, "
          f"Delta K_min {a['delta_k_min']} {'==' if eq else '!='} {b['delta_k_min']}")
print(f"== stored Delta K_min {'identical (17 digits) for every point' if same else 'DIFFER'}; sweeps {local['state']} / {slurm['state']}")
sys.exit(0 if ok and same else 1)
PY
