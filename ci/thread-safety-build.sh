#!/bin/sh
# Checks the thread annotations (base/mutex.h, ABSL_GUARDED_BY /
# ABSL_EXCLUSIVE_LOCKS_REQUIRED) with clang's -Wthread-safety, as errors.
#
#   ci/thread-safety-build.sh [BUILD_DIR]    (default: build)
#
# Covers every source file of server/ (every room), storage/, convert/ and
# engine/ (engine/analysis/ included), whether or not it includes base/mutex.h
# today, so a guarded member added anywhere there is checked. A mutex there is a drum::Mutex (a std::mutex
# carries no capability, so members it guards could not be annotated).
#
# Cost: clang -fsyntax-only over those sources, no code generation and no link,
# a few minutes on one core; it reuses BUILD_DIR's generated headers (protobuf,
# the build version) and its engine instruction-set level, so it runs after the
# regular build (.ci/run calls it there). Needs clang (Debian: apt-get install clang).
set -eu
cd "$(dirname "$0")/.."
BUILD=${1:-build}
CXX=${CLANG_CXX:-clang++}
if ! command -v "$CXX" >/dev/null 2>&1; then
  echo "thread-safety-build: $CXX not found (apt-get install clang)" >&2
  exit 1
fi
if [ ! -f "$BUILD/proto/gen/drum/v1/drum_service.pb.h" ] || [ ! -f "$BUILD/generated/drum_build_version.h" ]; then
  echo "thread-safety-build: no generated headers in $BUILD (build first)" >&2
  exit 1
fi
ISA=$(sed -n 's/^DRUM_ISA:STRING=//p' "$BUILD/CMakeCache.txt" 2>/dev/null || true)
ISA=${ISA:-x86-64-v3}
FILES=$(find server storage convert engine -name '*.cc' | sort)
status=0
for f in $FILES; do
  if ! "$CXX" -std=c++20 -fsyntax-only -I. -I"$BUILD/proto/gen" -I"$BUILD/generated" \
      -isystem /usr/include/eigen3 -march="$ISA" -fno-math-errno \
      -DSPDLOG_COMPILED_LIB -DSPDLOG_FMT_EXTERNAL -DSPDLOG_SHARED_LIB -DFMT_SHARED \
      $(pkg-config --cflags cpp-httplib 2>/dev/null) -Wthread-safety -Werror=thread-safety "$f"; then
    echo "thread-safety-build: $f" >&2
    status=1
  fi
done
[ $status -eq 0 ] && echo "thread-safety-build: $(echo $FILES | wc -w) files clean"
exit $status
