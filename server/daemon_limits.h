// DaemonLimits: drumsimd's bounds on what one request may cost (docs/service.md,
// "Limits"): the engine's CostLimits (engine/cost_limits.h) and the largest
// request message, each a flag and a config key of DaemonConfig; plus the range
// checks of the listen port and the worker count.
//
// Kept apart from daemon_config.cc so that the limits are one concept with one
// table of flags / keys / ranges. Pure functions; thread-compatible.
#ifndef DRUM_SERVER_DAEMON_LIMITS_H_
#define DRUM_SERVER_DAEMON_LIMITS_H_

#include <CLI/CLI.hpp>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "engine/cost_limits.h"
#include "engine/status.h"

namespace drum::server {

// Workers allowed: 0 (= one per core) to this many threads.
inline constexpr int kMaxWorkers = 256;

struct DaemonLimits {
  engine::CostLimits cost;  // defaults documented in engine/cost_limits.h
  // Bytes of one received gRPC message (grpc::ServerBuilder::SetMaxReceiveMessageSize);
  // larger requests get RESOURCE_EXHAUSTED from gRPC before any handler runs.
  // 16 MiB holds ~180,000 explicit particles in scene_json.
  int64_t max_request_bytes = int64_t{16} << 20;
};

// The flags --max-particle-steps, --max-samples, --max-snapshots,
// --max-grid-bytes, --max-explicit-particles, --max-json-depth and
// --max-request-bytes (integers; 1e13 is accepted). The object must outlive the
// app's parse.
class LimitFlags {
 public:
  void Add(CLI::App* app);
  // Copies the flags given on the command line into *limits (flags win over the file).
  void ApplyGiven(DaemonLimits* limits) const;

 private:
  DaemonLimits flags_;
  std::vector<CLI::Option*> options_;  // in LimitKeys() order
};

// Applies config key `key` (max_particle_steps, max_samples, max_snapshots,
// max_grid_bytes, max_explicit_particles, max_json_depth, max_request_bytes) when
// it is one of them: returns true and sets *status (INVALID_ARGUMENT for a value
// that is not an integer). False for any other key.
bool ApplyLimitConfigKey(const std::string& key, const nlohmann::json& value, DaemonLimits* limits,
                         Status* status);

// Adds the limit keys to a config JSON object (--print-config).
void AddLimitsToJson(const DaemonLimits& limits, nlohmann::json* config);

// The ranges: particle-steps, samples, grid bytes, explicit particles >= 1,
// snapshots >= 0, JSON depth [4, 1000], request bytes [1 KiB, 2 GiB - 1];
// INVALID_ARGUMENT naming the setting, the value and the range.
Status ValidateLimits(const DaemonLimits& limits);

// listen: "unix:PATH" or HOST:PORT with PORT in [0, 65535] (gRPC would bind a
// larger port modulo 65536); workers in [0, kMaxWorkers].
Status ValidateListenAndWorkers(const std::string& listen, int workers);

}  // namespace drum::server

#endif  // DRUM_SERVER_DAEMON_LIMITS_H_
