// The drum.v1.WorkAssignment an executor hands a `drumsimd worker` process, and
// the engine's cost limits it carries: the daemon builds it (both executors),
// the worker reads it back. Pure functions; thread-compatible.
#ifndef DRUM_CONVERT_WORK_ASSIGNMENT_H_
#define DRUM_CONVERT_WORK_ASSIGNMENT_H_

#include <optional>
#include <string>

#include "drum/v1/worker_service.pb.h"
#include "engine/cost_limits.h"

namespace drum::server {

// What an executor hands a worker: the
// resolved scene, where its bed cache, snapshots and checkpoint go, the
// intervals (wall s), samples sent one at a time (live), and the cost limits.
drum::v1::WorkAssignment MakeWorkAssignment(const std::string& scene_json,
                                            const std::string& bed_cache_dir,
                                            const std::string& snapshot_dir,
                                            const std::string& particles_path,
                                            const std::string& checkpoint_path,
                                            double checkpoint_interval, double progress_interval,
                                            const std::optional<engine::CostLimits>& cost_limits);
// The worker's side: the limits an assignment carries (nullopt: none).
std::optional<engine::CostLimits> CostLimitsOf(const drum::v1::WorkAssignment& assignment);

// The metadata keys of a Work call that name its run and carry the attempt's
// secret (proto/drum/v1/worker_service.proto): the daemon checks them before
// it reads any message of the call.
inline constexpr char kWorkRunMetadataKey[] = "drum-run";
inline constexpr char kWorkSecretMetadataKey[] = "drum-attempt-secret";

}  // namespace drum::server

#endif  // DRUM_CONVERT_WORK_ASSIGNMENT_H_
