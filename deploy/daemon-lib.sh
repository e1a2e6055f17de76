# Sourced by the deploy scripts: start_drumsimd BUILD_DIR DATA starts drumsimd
# on DATA/drumsim.db (bed cache DATA/beds, log DATA/drumsimd.log, WORKERS
# workers, default 2) on a free loopback port, stops it (SIGTERM drain) on exit,
# and exports DRUMSIM_SERVER once it answers. DRUMSIMD_ARGS adds flags.
start_drumsimd() {
  local build_dir=$1 data=$2
  mkdir -p "$data"
  rm -f "$data/drumsimd.port"
  "$build_dir"/server/drumsimd --listen 127.0.0.1:0 --port-file "$data/drumsimd.port" \
    --store "$data/drumsim.db" --bed-cache "$data/beds" --workers "${WORKERS:-2}" ${DRUMSIMD_ARGS:-} \
    >>"$data/drumsimd.log" 2>&1 &
  DRUMSIMD_PID=$!
  trap 'kill -TERM $DRUMSIMD_PID 2>/dev/null; wait $DRUMSIMD_PID 2>/dev/null || true' EXIT
  for _ in $(seq 1 100); do
    [ -s "$data/drumsimd.port" ] && break
    kill -0 $DRUMSIMD_PID 2>/dev/null || { echo "drumsimd failed to start; see $data/drumsimd.log" >&2; exit 1; }
    sleep 0.1
  done
  export DRUMSIM_SERVER=127.0.0.1:$(cat "$data/drumsimd.port")
  # Wait until the store has recovered (health SERVING answers list); give up
  # if the daemon exits or after STARTUP_TIMEOUT seconds (default 120).
  local deadline=$((SECONDS + ${STARTUP_TIMEOUT:-120}))
  until "$build_dir"/client/drumsim list --limit 1 >/dev/null 2>&1; do
    kill -0 $DRUMSIMD_PID 2>/dev/null || { echo "drumsimd exited during start-up; see $data/drumsimd.log" >&2; exit 1; }
    [ $SECONDS -lt $deadline ] || { echo "drumsimd did not answer within ${STARTUP_TIMEOUT:-120} s; see $data/drumsimd.log" >&2; exit 1; }
    sleep 0.2
  done
  echo "drumsimd serving on $DRUMSIM_SERVER (store $data/drumsim.db, log $data/drumsimd.log)"
}
