#include "server/health_service.h"

#include <chrono>

#include "server/grpc_status.h"

namespace drum::server {

using grpc::health::v1::HealthCheckRequest;
using grpc::health::v1::HealthCheckResponse;

HealthService::HealthService(const std::vector<std::string>& services) {
  status_[""] = HealthCheckResponse::NOT_SERVING;
  for (const std::string& s : services) status_[s] = HealthCheckResponse::NOT_SERVING;
}

void HealthService::SetServing(bool serving) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shutdown_) return;
    for (auto& [name, status] : status_) {
      status = serving ? HealthCheckResponse::SERVING : HealthCheckResponse::NOT_SERVING;
    }
    ++version_;
  }
  changed_.notify_all();
}

void HealthService::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shutdown_) return;
    shutdown_ = true;
    for (auto& [name, status] : status_) status = HealthCheckResponse::NOT_SERVING;
    ++version_;
  }
  changed_.notify_all();
}

grpc::Status HealthService::Check(grpc::ServerContext* context, const HealthCheckRequest* request,
                                  HealthCheckResponse* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "Health/Check");
  if (!caller.ok()) return ToGrpcStatus(caller.status());
  std::lock_guard<std::mutex> lock(mu_);
  auto it = status_.find(request->service());
  if (it == status_.end()) {
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "unknown service \"" + request->service() + "\"");
  }
  response->set_status(it->second);
  return grpc::Status::OK;
}

grpc::Status HealthService::Watch(grpc::ServerContext* context, const HealthCheckRequest* request,
                                  grpc::ServerWriter<HealthCheckResponse>* writer) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "Health/Watch");
  if (!caller.ok()) return ToGrpcStatus(caller.status());
  bool first = true;
  ServingStatus last = HealthCheckResponse::UNKNOWN;
  uint64_t seen = 0;
  while (true) {
    ServingStatus now;
    bool done;
    {
      std::unique_lock<std::mutex> lock(mu_);
      // Wake on a change, at shutdown, or every 200 ms to notice a client that left.
      changed_.wait_for(lock, std::chrono::milliseconds(first ? 0 : 200),
                        [&] { return version_ != seen || shutdown_; });
      seen = version_;
      auto it = status_.find(request->service());
      now = it == status_.end() ? HealthCheckResponse::SERVICE_UNKNOWN : it->second;
      done = shutdown_;
    }
    if (context->IsCancelled()) return grpc::Status::CANCELLED;
    if (first || now != last) {
      HealthCheckResponse response;
      response.set_status(now);
      if (!writer->Write(response)) return grpc::Status::CANCELLED;  // the client went away
      last = now;
      first = false;
    }
    if (done) return grpc::Status::OK;
  }
}

}  // namespace drum::server
