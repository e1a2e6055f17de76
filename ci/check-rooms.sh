#!/bin/sh
# Checks that every C++ file includes only headers of the rooms its room may use
# (ARCHITECTURE.md, "Rooms"): the table below, taken transitively. The CMake
# targets link the same rooms; this check also catches a wrong-way include of a
# header-only piece, which no link would notice.
#
#   ci/check-rooms.sh [SOURCE_DIR]    (default: the repository holding this script)
#
# A file belongs to the room of its longest folder prefix; an include belongs to
# the room of its path ("drum/v1/..." and "grpc/..." are proto's generated
# headers; a path without a folder is the file's own room). Exit 1 and one line
# per wrong-way include.
set -eu
cd "${1:-$(dirname "$0")/..}"

# room: the rooms it may use directly.
RULES='
base:
engine: base
storage: base engine
proto:
convert: base engine proto
client: base convert proto engine
server/metrics: base
server/records: base storage convert
server/guard: base proto server/metrics
server/exec: server/records storage convert server/metrics
server/exec/slurm: server/exec
server/sweep: server/exec server/records server/guard engine
server/api: server/records server/guard server/exec server/sweep
server/worker: engine convert proto
server/daemon: server/api server/exec server/exec/slurm server/sweep server/guard server/records server/metrics server/worker
'

FILES=$(find base engine storage convert client server \( -name '*.h' -o -name '*.cc' \) | sort)
for f in $FILES; do
  grep -H '^#include "' "$f" || true
done | awk -v rules="$RULES" '
  function room_of(path,   best, r) {
    best = ""
    for (r in uses) {
      if (index(path, r "/") == 1 && length(r) > length(best)) best = r
    }
    return best
  }
  function allowed(from, to,   queue, seen, head, tail, r, n, i, parts) {
    if (from == to) return 1
    head = 0; tail = 0
    queue[tail++] = from; seen[from] = 1
    while (head < tail) {
      r = queue[head++]
      n = split(uses[r], parts, " ")
      for (i = 1; i <= n; i++) {
        if (parts[i] == to) return 1
        if (!(parts[i] in seen)) { seen[parts[i]] = 1; queue[tail++] = parts[i] }
      }
    }
    return 0
  }
  BEGIN {
    n = split(rules, lines, "\n")
    for (i = 1; i <= n; i++) {
      if (lines[i] == "") continue
      split(lines[i], kv, ":")
      uses[kv[1]] = kv[2]
    }
    bad = 0
  }
  {
    file = $0; sub(/:.*/, "", file)
    inc = $0; sub(/^[^"]*"/, "", inc); sub(/".*/, "", inc)
    from = room_of(file)
    if (from == "") next
    if (inc !~ /\//) next
    if (inc ~ /^(drum|grpc)\//) to = "proto"
    else to = room_of(inc)
    if (to == "") next
    if (!allowed(from, to)) {
      printf "check-rooms: %s (room %s) includes %s (room %s)\n", file, from, inc, to
      bad = 1
    }
  }
  END { exit bad }
' && echo "check-rooms: every include goes the way the rooms allow"
