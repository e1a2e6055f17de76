// HealthService: grpc.health.v1.Health (Check and Watch) for drumsimd, used
// instead of gRPC's default health service because that one reports SERVING
// from the moment the server starts; ours starts NOT_SERVING, so no client can
// see SERVING before the store has recovered. It answers for the whole server
// ("") and for each registered service name ("drum.v1.DrumService"); other names
// are NOT_FOUND (Check) or SERVICE_UNKNOWN (Watch), as the protocol says.
//
// Watch is a synchronous handler: one gRPC sync thread per open watch, which
// sends the current status, then every change, and ends when the client goes
// away or at Shutdown. Health watchers are few (load balancers, probes), and a
// blocking loop keeps the code free of reactor lifetimes.
//
// Thread-safety: all public methods are safe from any thread. Call Shutdown()
// before Server::Shutdown so open watches end (after sending NOT_SERVING).
#ifndef DRUM_SERVER_HEALTH_SERVICE_H_
#define DRUM_SERVER_HEALTH_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "server/auth.h"

namespace drum::server {

class HealthService final : public grpc::health::v1::Health::Service {
 public:
  using ServingStatus = grpc::health::v1::HealthCheckResponse::ServingStatus;

  // `services`: the names answered besides "" (every name starts NOT_SERVING).
  explicit HealthService(const std::vector<std::string>& services);

  // Sets every name to SERVING or NOT_SERVING; open watches send the change.
  void SetServing(bool serving);
  // NOT_SERVING for good; open and later watches end after sending it.
  void Shutdown();
  // With drumsimd --tokens, Check and Watch need role reader (server/auth.h);
  // null (the default) = open. Set before serving; must outlive the server.
  void SetAuthorizer(const Authorizer* auth) { auth_ = auth; }

  grpc::Status Check(grpc::ServerContext* context, const grpc::health::v1::HealthCheckRequest* request,
                     grpc::health::v1::HealthCheckResponse* response) override;
  grpc::Status Watch(grpc::ServerContext* context, const grpc::health::v1::HealthCheckRequest* request,
                     grpc::ServerWriter<grpc::health::v1::HealthCheckResponse>* writer) override;

 private:
  std::mutex mu_;
  std::condition_variable changed_;
  std::map<std::string, ServingStatus> status_;  // GUARDED_BY(mu_)
  uint64_t version_ = 0;                         // GUARDED_BY(mu_): bumped on every change
  bool shutdown_ = false;                        // GUARDED_BY(mu_)
  const Authorizer* auth_ = nullptr;             // set before serving; read-only after
};

}  // namespace drum::server

#endif  // DRUM_SERVER_HEALTH_SERVICE_H_
