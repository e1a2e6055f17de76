// HealthService: grpc.health.v1.Health (Check and Watch) for drumsimd, used
// instead of gRPC's default health service because that one reports SERVING
// from the moment the server starts; ours starts NOT_SERVING, so no client can
// see SERVING before the store has recovered. It answers for the whole server
// ("") and for each registered service name ("drum.v1.DrumService"); other names
// are NOT_FOUND (Check) or SERVICE_UNKNOWN (Watch), as the protocol says.
//
// Callback API: an open Watch is a reactor, not a thread. It sends the current
// status, then every change (at most one write in flight; a change that comes
// while a write is in flight replaces any older unsent one, so a slow watcher
// sees the latest status, never a backlog), and ends when the client goes
// away or at Shutdown. Open watches are capped (Options::max_watches, and per
// client by the StreamQuota the daemon passes); beyond: RESOURCE_EXHAUSTED.
//
// Thread-safety: all public methods are safe from any thread. Call Shutdown()
// before Server::Shutdown so open watches end (after sending NOT_SERVING).
#ifndef DRUM_SERVER_API_HEALTH_SERVICE_H_
#define DRUM_SERVER_API_HEALTH_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "base/mutex.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/guard/auth.h"
#include "server/guard/stream_quota.h"

namespace drum::server {

class HealthService final : public grpc::health::v1::Health::CallbackService {
 public:
  using ServingStatus = grpc::health::v1::HealthCheckResponse::ServingStatus;

  struct Options {
    int64_t max_watches = 10000;   // open Watch streams in all
    StreamQuota* quota = nullptr;  // per-client stream cap (may be null: none)
  };

  // `services`: the names answered besides "" (every name starts NOT_SERVING).
  explicit HealthService(const std::vector<std::string>& services)
      : HealthService(services, Options()) {}
  HealthService(const std::vector<std::string>& services, Options options);
  ~HealthService() override;

  // Sets every name to SERVING or NOT_SERVING; open watches send the change.
  void SetServing(bool serving);
  // NOT_SERVING for good; open and later watches end after sending it.
  void Shutdown();
  // Watch streams open now.
  int64_t OpenWatches() const;
  // With drumsimd --tokens, Check and Watch need role reader (server/guard/auth.h);
  // null (the default) = open. Set before serving; must outlive the server.
  void SetAuthorizer(const Authorizer* auth) { auth_ = auth; }

  grpc::ServerUnaryReactor* Check(grpc::CallbackServerContext* context,
                                  const grpc::health::v1::HealthCheckRequest* request,
                                  grpc::health::v1::HealthCheckResponse* response) override;
  grpc::ServerWriteReactor<grpc::health::v1::HealthCheckResponse>* Watch(
      grpc::CallbackServerContext* context,
      const grpc::health::v1::HealthCheckRequest* request) override;

 private:
  class Watcher;
  void Unregister(Watcher* watcher);
  ServingStatus StatusOfLocked(const std::string& service) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void NotifyAllLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const Options options_;
  mutable Mutex mu_;
  std::map<std::string, ServingStatus> status_ ABSL_GUARDED_BY(mu_);
  std::set<Watcher*> watchers_ ABSL_GUARDED_BY(mu_);
  bool shutdown_ ABSL_GUARDED_BY(mu_) = false;
  const Authorizer* auth_ = nullptr;  // set before serving; read-only after
};

}  // namespace drum::server

#endif  // DRUM_SERVER_API_HEALTH_SERVICE_H_
