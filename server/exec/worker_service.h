// WorkerService: the daemon's end of drum.v1.WorkerService
// (proto/drum/v1/worker_service.proto), through which worker processes fetch
// their run and stream its samples back. Each Work call attaches to the
// WorkerSession that the run's executor opened, checks the attempt's secret,
// and feeds the session's RunAttempt (store, hub) with what the worker sends.
//
// A synchronous service: a Work call holds one of gRPC's sync threads for the
// attempt's life (one per running engine, bounded by the executor's worker
// count), and its store writes never block a callback reaction. It is served
// on a server of its own (the daemon's private unix socket, and --worker-listen
// for remote workers), never on the public listener. A caller that has not sent
// a hello with a matching secret holds its thread for at most
// kWorkerHelloSeconds (a watchdog cancels the call), and at most
// kMaxUnauthenticatedWorkStreams such calls are open at once (beyond:
// RESOURCE_EXHAUSTED at once); the worker server also caps its threads
// (grpc::ResourceQuota), so strangers cannot grow the daemon's thread count.
//
// Thread-safety: gRPC calls Work concurrently; the sessions table is
// thread-safe and each call feeds only its own attempt.
#ifndef DRUM_SERVER_EXEC_WORKER_SERVICE_H_
#define DRUM_SERVER_EXEC_WORKER_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <string>
#include <thread>

#include "base/mutex.h"
#include "drum/v1/worker_service.grpc.pb.h"
#include "server/exec/worker_session.h"

namespace drum::server {

// Wall s a Work call may take to present a valid hello.
inline constexpr double kWorkerHelloSeconds = 1.0;
// Work calls open at once that have not yet presented a valid hello.
inline constexpr int kMaxUnauthenticatedWorkStreams = 64;

class WorkerService final : public drum::v1::WorkerService::Service {
 public:
  // `sessions` must outlive the service. `on_cancel_requested(run_id)` is
  // called when the store says a run's cancel was asked (a CancelRun that
  // reached only the store), and when the run's samples cannot be stored
  // (a full disk); the executor stops that worker.
  WorkerService(WorkerSessions* sessions,
                std::function<void(const std::string&)> on_cancel_requested);
  // Stops the watchdog.
  ~WorkerService() override;

  grpc::Status Work(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<drum::v1::DaemonMessage, drum::v1::WorkerMessage>* stream) override;

 private:
  // Cancels the calls whose hello is overdue, every 100 ms.
  void Watchdog();
  // `context` presented a valid hello, or its call ends: no longer watched.
  void StopWatching(grpc::ServerContext* context);

  WorkerSessions* const sessions_;
  const std::function<void(const std::string&)> on_cancel_requested_;

  Mutex mu_;
  std::condition_variable cv_;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  // Calls awaiting a valid hello, with their deadlines.
  std::map<grpc::ServerContext*, std::chrono::steady_clock::time_point> pending_
      ABSL_GUARDED_BY(mu_);
  std::thread watchdog_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_WORKER_SERVICE_H_
