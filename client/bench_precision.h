// `drumsim bench accuracy --precision`: the mixed-precision kernel's rows of
// the speed-against-error table (docs/validation.md), each against the double,
// single-thread reference. Prints figures; never passes or fails on them.
#ifndef DRUM_CLIENT_BENCH_PRECISION_H_
#define DRUM_CLIENT_BENCH_PRECISION_H_

#include <string>

#include "engine/scene.h"

namespace drum::client {

struct PrecisionStudyArgs {
  int seeds = 3;           // independently filled beds for the Delta K_min rows
  double drift_time = 10;  // s, the resting settled bed's run
  std::string bed_cache;   // settled beds (shared by both precisions)
};

// `scene`: the drum of the Delta K_min and drift rows (bench accuracy's default:
// 1000 grains of the paper's shape and fill, 10 rpm, 2 s). Returns the exit code.
int RunPrecisionStudy(const engine::Scene& scene, const PrecisionStudyArgs& args);

}  // namespace drum::client

#endif  // DRUM_CLIENT_BENCH_PRECISION_H_
