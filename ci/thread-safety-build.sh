#!/bin/sh
# Checks the thread annotations (base/mutex.h, ABSL_GUARDED_BY /
# ABSL_EXCLUSIVE_LOCKS_REQUIRED) with clang's -Wthread-safety, as errors.
#
#   ci/thread-safety-build.sh [BUILD_DIR]    (default: build)
#
# Cost: clang -fsyntax-only over the annotated libraries' sources only
# (storage/ and the annotated server/ files), no code generation and no link,
# about a minute on one core; it reuses BUILD_DIR's generated protobuf headers,
# so it runs after the regular build (.ci/run calls it there). Needs clang
# (Debian: apt-get install clang).
set -eu
cd "$(dirname "$0")/.."
BUILD=${1:-build}
CXX=${CLANG_CXX:-clang++}
if ! command -v "$CXX" >/dev/null 2>&1; then
  echo "thread-safety-build: $CXX not found (apt-get install clang)" >&2
  exit 1
fi
if [ ! -f "$BUILD/proto/gen/drum/v1/drum_service.pb.h" ]; then
  echo "thread-safety-build: no generated protobuf headers in $BUILD (build first)" >&2
  exit 1
fi
FILES=$(ls storage/*.cc)
FILES="$FILES $(grep -l 'base/mutex.h' server/*.h server/*.cc | sed 's/\.h$/.cc/' | sort -u)"
status=0
for f in $FILES; do
  [ -f "$f" ] || continue
  if ! "$CXX" -std=c++20 -fsyntax-only -I. -I"$BUILD/proto/gen" -isystem /usr/include/eigen3 \
      -DSPDLOG_COMPILED_LIB -DSPDLOG_FMT_EXTERNAL -DSPDLOG_SHARED_LIB -DFMT_SHARED \
      $(pkg-config --cflags cpp-httplib 2>/dev/null) -Wthread-safety -Werror=thread-safety "$f"; then
    echo "thread-safety-build: $f" >&2
    status=1
  fi
done
[ $status -eq 0 ] && echo "thread-safety-build: $(echo $FILES | wc -w) files clean"
exit $status
