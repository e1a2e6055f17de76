// RequestLogInterceptor: one log line per RPC, when its status is sent:
//   rpc CreateRun req=d-1f3a9c000002 peer=ipv4:127.0.0.1:41234 -> OK (1.8 ms)
// at info for the calls that change state (Create*, Cancel*) and for every
// refusal (any status but OK), at warn for INTERNAL / UNKNOWN / DATA_LOSS, and at
// debug for the rest (reads, watches, health checks, workers that succeeded), so
// the default level shows what changed and who was refused, and `--log-level
// debug` shows every call.
//
// Request ids: a client's `x-request-id` metadata (printable ASCII, at most 64
// characters) is kept, else the daemon draws one ("d-" + 12 hex digits: a
// per-start random prefix and a counter). The id is added to the call's
// received metadata (handlers read it with RequestIdOf, so their own log lines
// name it) and sent back to the client as `x-request-id` initial metadata.
//
// Thread-safety: one interceptor per call (gRPC creates them); the factory
// holds only an atomic counter.
#ifndef DRUM_SERVER_GUARD_REQUEST_LOG_INTERCEPTOR_H_
#define DRUM_SERVER_GUARD_REQUEST_LOG_INTERCEPTOR_H_

#include <grpcpp/server_context.h>
#include <grpcpp/support/server_interceptor.h>

#include <atomic>
#include <cstdint>
#include <string>

namespace drum::server {

inline constexpr char kRequestIdKey[] = "x-request-id";

class RequestLogInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  RequestLogInterceptorFactory();
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;

  // The next daemon-drawn request id.
  std::string NextId();

 private:
  const uint32_t prefix_;  // random per daemon start
  std::atomic<uint32_t> counter_{0};
};

// The call's request id ("" outside an intercepted call).
std::string RequestIdOf(const grpc::ServerContextBase& context);

// A client-chosen request id as the daemon keeps it: printable ASCII without
// spaces, at most 64 characters; "" when `raw` is not such a string.
std::string SanitizedRequestId(const std::string& raw);

}  // namespace drum::server

#endif  // DRUM_SERVER_GUARD_REQUEST_LOG_INTERCEPTOR_H_
