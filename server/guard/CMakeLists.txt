# drum_server_guard: callers and cost: bearer tokens and roles (auth.h), stream
# quotas (stream_quota.h), the request checks and the request log
# (request_status_interceptor.h, request_log_interceptor.h, which counts into
# metrics). May use base, proto, metrics.
add_library(drum_server_guard STATIC
  auth.cc
  stream_quota.cc
  request_status_interceptor.cc
  request_log_interceptor.cc
)
target_link_libraries(drum_server_guard
  PUBLIC drum_base drum_proto drum_server_metrics gRPC::grpc++
  PRIVATE spdlog::spdlog OpenSSL::Crypto Threads::Threads)
drum_warnings(drum_server_guard)
