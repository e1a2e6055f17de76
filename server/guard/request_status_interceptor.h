// RequestStatusInterceptor: a server interceptor that gives malformed requests
// a status a client can act on. gRPC's callback handlers answer a request
// they cannot deserialize (bytes that are not the message, a proto3 string
// field that is not valid UTF-8) with UNIMPLEMENTED and an empty message, as
// if the method did not exist. Our handlers never answer UNIMPLEMENTED, so for
// a method this server implements the interceptor rewrites exactly that
// status to INVALID_ARGUMENT naming the method and the request type.
//
// Thread-safety: one interceptor per call (gRPC creates them); the factory is
// stateless.
#ifndef DRUM_SERVER_GUARD_REQUEST_STATUS_INTERCEPTOR_H_
#define DRUM_SERVER_GUARD_REQUEST_STATUS_INTERCEPTOR_H_

#include <grpcpp/support/server_interceptor.h>

#include <memory>
#include <string>
#include <vector>

namespace drum::server {

class RequestStatusInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  // `services`: the full names of the services this server implements (a
  // method of any other service stays UNIMPLEMENTED).
  explicit RequestStatusInterceptorFactory(std::vector<std::string> services)
      : services_(std::move(services)) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;

 private:
  const std::vector<std::string> services_;
};

// The interceptor creators for grpc::ServerBuilder::experimental().SetInterceptorCreators:
// the request log (server/guard/request_log_interceptor.h), then this one.
std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
RequestInterceptors(std::vector<std::string> services);

}  // namespace drum::server

#endif  // DRUM_SERVER_GUARD_REQUEST_STATUS_INTERCEPTOR_H_
