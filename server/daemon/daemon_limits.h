// DaemonLimits: drumsimd's bounds on what one request may cost (docs/service.md,
// "Limits"): the engine's CostLimits (engine/cost_limits.h) and the largest
// request message. Each is a row of the daemon's option table
// (server/daemon/daemon_config.cc: flag, TOML key, default, range); plus the check of
// the listen address's port. Pure functions; thread-compatible.
#ifndef DRUM_SERVER_DAEMON_DAEMON_LIMITS_H_
#define DRUM_SERVER_DAEMON_DAEMON_LIMITS_H_

#include <cstdint>
#include <string>

#include "base/status.h"
#include "engine/cost_limits.h"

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

// listen: "unix:PATH" or HOST:PORT with PORT in [0, 65535] (gRPC would bind a
// larger port modulo 65536).
Status ValidateListen(const std::string& listen);

}  // namespace drum::server

#endif  // DRUM_SERVER_DAEMON_DAEMON_LIMITS_H_
