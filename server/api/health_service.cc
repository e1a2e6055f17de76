#include "server/api/health_service.h"

#include <memory>
#include <optional>
#include <utility>

#include "server/records/grpc_status.h"

namespace drum::server {

using grpc::health::v1::HealthCheckRequest;
using grpc::health::v1::HealthCheckResponse;

// One open Watch. Owned by gRPC until OnDone, which unregisters and deletes it.
// Lock order: HealthService::mu_ before Watcher::mu_.
class HealthService::Watcher final : public grpc::ServerWriteReactor<HealthCheckResponse> {
 public:
  Watcher(HealthService* service, std::string name, StreamQuota::Ticket ticket)
      : service_(service), name_(std::move(name)), ticket_(std::move(ticket)) {}

  const std::string& name() const { return name_; }

  // The status is now `status`; after sending it, end the stream if `last`.
  void Notify(ServingStatus status, bool last) {
    MutexLock lock(mu_);
    pending_ = status;
    if (last) finish_requested_ = true;
    PumpLocked();
  }

  void OnWriteDone(bool ok) override {
    MutexLock lock(mu_);
    writing_ = false;
    if (!ok) {
      FinishLocked(grpc::Status::CANCELLED);  // the client went away
      return;
    }
    PumpLocked();
  }
  void OnCancel() override {
    MutexLock lock(mu_);
    finish_requested_ = true;
    pending_.reset();
    PumpLocked();
  }
  void OnDone() override {
    service_->Unregister(this);
    delete this;
  }

 private:
  // Starts the next write, or finishes when asked and idle.
  void PumpLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (writing_ || finished_) return;
    if (pending_.has_value() && (!sent_any_ || *pending_ != last_sent_)) {
      response_.set_status(*pending_);
      last_sent_ = *pending_;
      sent_any_ = true;
      pending_.reset();
      writing_ = true;
      StartWrite(&response_);
      return;
    }
    pending_.reset();
    if (finish_requested_) FinishLocked(grpc::Status::OK);
  }
  void FinishLocked(const grpc::Status& status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_) return;
    finished_ = true;
    Finish(status);
  }

  HealthService* const service_;
  const std::string name_;
  StreamQuota::Ticket ticket_;  // released with the watcher
  Mutex mu_;
  HealthCheckResponse response_ ABSL_GUARDED_BY(mu_);  // the write in flight
  std::optional<ServingStatus> pending_ ABSL_GUARDED_BY(mu_);
  ServingStatus last_sent_ ABSL_GUARDED_BY(mu_) = HealthCheckResponse::UNKNOWN;
  bool sent_any_ ABSL_GUARDED_BY(mu_) = false;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool finish_requested_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
};

namespace {

// A stream that ends at once with `status`.
class RefusedWatch final : public grpc::ServerWriteReactor<HealthCheckResponse> {
 public:
  explicit RefusedWatch(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

HealthService::HealthService(const std::vector<std::string>& services, Options options)
    : options_(options) {
  status_[""] = HealthCheckResponse::NOT_SERVING;
  for (const std::string& s : services) status_[s] = HealthCheckResponse::NOT_SERVING;
}

HealthService::~HealthService() = default;

HealthService::ServingStatus HealthService::StatusOfLocked(const std::string& service) const {
  auto it = status_.find(service);
  return it == status_.end() ? HealthCheckResponse::SERVICE_UNKNOWN : it->second;
}

void HealthService::NotifyAllLocked() {
  for (Watcher* w : watchers_) w->Notify(StatusOfLocked(w->name()), shutdown_);
}

void HealthService::SetServing(bool serving) {
  MutexLock lock(mu_);
  if (shutdown_) return;
  for (auto& [name, status] : status_) {
    status = serving ? HealthCheckResponse::SERVING : HealthCheckResponse::NOT_SERVING;
  }
  NotifyAllLocked();
}

void HealthService::Shutdown() {
  MutexLock lock(mu_);
  if (shutdown_) return;
  shutdown_ = true;
  for (auto& [name, status] : status_) status = HealthCheckResponse::NOT_SERVING;
  NotifyAllLocked();
}

int64_t HealthService::OpenWatches() const {
  MutexLock lock(mu_);
  return static_cast<int64_t>(watchers_.size());
}

void HealthService::Unregister(Watcher* watcher) {
  MutexLock lock(mu_);
  watchers_.erase(watcher);
}

grpc::ServerUnaryReactor* HealthService::Check(grpc::CallbackServerContext* context,
                                               const HealthCheckRequest* request,
                                               HealthCheckResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "Health/Check");
  if (!caller.ok()) {
    reactor->Finish(ToGrpcStatus(caller.status()));
    return reactor;
  }
  MutexLock lock(mu_);
  auto it = status_.find(request->service());
  if (it == status_.end()) {
    reactor->Finish(grpc::Status(grpc::StatusCode::NOT_FOUND,
                                 "unknown service \"" + request->service().substr(0, 200) + "\""));
    return reactor;
  }
  response->set_status(it->second);
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerWriteReactor<HealthCheckResponse>* HealthService::Watch(
    grpc::CallbackServerContext* context, const HealthCheckRequest* request) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "Health/Watch");
  if (!caller.ok()) return new RefusedWatch(ToGrpcStatus(caller.status()));
  StreamQuota::Ticket ticket;
  if (options_.quota != nullptr) {
    StatusOr<StreamQuota::Ticket> got =
        options_.quota->Acquire(StreamQuota::ClientOf(*context, caller->name));
    if (!got.ok()) {
      return new RefusedWatch(
          grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, got.status().message()));
    }
    ticket = std::move(*got);
  }
  MutexLock lock(mu_);
  if (static_cast<int64_t>(watchers_.size()) >= options_.max_watches) {
    return new RefusedWatch(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                                         "too many open health watches (" +
                                             std::to_string(watchers_.size()) + ", limit " +
                                             std::to_string(options_.max_watches) + ")"));
  }
  auto* watcher = new Watcher(this, request->service(), std::move(ticket));
  watchers_.insert(watcher);
  watcher->Notify(StatusOfLocked(request->service()), shutdown_);
  return watcher;
}

}  // namespace drum::server
