// WorkerService: the daemon's end of drum.v1.WorkerService
// (proto/drum/v1/worker_service.proto), through which worker processes fetch
// their run and stream its samples back. Each Work call attaches to the
// WorkerSession that the run's executor opened, checks the attempt's secret,
// and feeds the session's RunAttempt (store, hub) with what the worker sends.
//
// A synchronous service: a Work call holds one of gRPC's sync threads for the
// attempt's life (one per running engine, bounded by the executor's worker
// count), and its store writes never block a callback reaction.
//
// Thread-safety: gRPC calls Work concurrently; the sessions table is
// thread-safe and each call feeds only its own attempt.
#ifndef DRUM_SERVER_WORKER_SERVICE_H_
#define DRUM_SERVER_WORKER_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <functional>
#include <string>

#include "drum/v1/worker_service.grpc.pb.h"
#include "server/worker_session.h"

namespace drum::server {

class WorkerService final : public drum::v1::WorkerService::Service {
 public:
  // `sessions` must outlive the service. `on_cancel_requested(run_id)` is
  // called when the store says a run's cancel was asked (a CancelRun that
  // reached only the store); the executor stops that worker.
  WorkerService(WorkerSessions* sessions,
                std::function<void(const std::string&)> on_cancel_requested);

  grpc::Status Work(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<drum::v1::DaemonMessage, drum::v1::WorkerMessage>* stream) override;

 private:
  WorkerSessions* const sessions_;
  const std::function<void(const std::string&)> on_cancel_requested_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_WORKER_SERVICE_H_
