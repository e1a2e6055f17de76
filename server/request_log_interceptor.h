// One log line per request (docs/service.md, "Logs"): a request id counting the
// daemon's requests from 1, the method and the peer, e.g.
//   2026-12-18T13:59:33.776Z debug request 17 /drum.v1.DrumService/CreateRun from
//   ipv4:127.0.0.1:50412: OK in 2.1 ms
// OK at debug (drumsimd --log-level debug), any other status at info with its
// message, so a refused or failing call is always in the log with whom it came
// from. Thread-safe (the counter is atomic).
#ifndef DRUM_SERVER_REQUEST_LOG_INTERCEPTOR_H_
#define DRUM_SERVER_REQUEST_LOG_INTERCEPTOR_H_

#include <grpcpp/support/server_interceptor.h>

namespace drum::server {

class RequestLogInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_REQUEST_LOG_INTERCEPTOR_H_
