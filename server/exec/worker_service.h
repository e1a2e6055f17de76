// WorkerService: the daemon's end of drum.v1.WorkerService
// (proto/drum/v1/worker_service.proto), through which worker processes fetch
// their run and stream its samples back. Each Work call attaches to the
// WorkerSession that the run's executor opened, checks the attempt's secret,
// and feeds the session's RunAttempt (store, hub) with what the worker sends.
//
// A callback service, as DrumService is: a Work call is a reactor (a few
// hundred bytes) that holds no thread between its reactions. It is served on a
// server of its own (the daemon's private unix socket, and --worker-listen for
// remote workers), never on the public listener.
//
// Admission happens before any read: Work looks at the call's metadata, which
// gRPC has already received, and admits the call only if it names an open
// attempt's run (kWorkRunMetadataKey, convert/work_assignment.h) and carries
// that attempt's secret (kWorkSecretMetadataKey, compared in constant time). A
// call without them, or with a wrong secret, is finished at once with
// PERMISSION_DENIED by a reactor that posts no read: a stranger holds no
// read buffer, no alarm and no place under the cap below. An admitted call
// then reads its first message, the hello, which must repeat the run and the
// secret (and names the worker); until it has, it holds one read buffer and an
// alarm: at most kMaxUnauthenticatedWorkStreams admitted calls wait for their
// hello at once (beyond: RESOURCE_EXHAUSTED at once, before any read), and the
// alarm ends a call that has no valid hello kWorkerHelloSeconds after it
// arrived (DEADLINE_EXCEEDED). Calls over unix sockets (the private one of
// local workers) and over the network are capped apart; a worker refused by a
// full cap or a late hello tries again (server/worker/worker_main.h).
// Refusals are logged at most once per kRefusalLogSeconds, with their count.
//
// Once attached, each message is handled in its read reaction (store writes
// like DrumService's unary RPCs; the next read starts when the message is
// handled, so a fast worker is paced by the store); messages to the worker
// (the assignment, flush acks, stops) go out one write at a time from a queue.
//
// Thread-safety: gRPC runs the reactions of many calls concurrently; the
// sessions table is thread-safe and each call feeds only its own attempt. A
// session may send (a stop, from an executor thread) while its call reads.
#ifndef DRUM_SERVER_EXEC_WORKER_SERVICE_H_
#define DRUM_SERVER_EXEC_WORKER_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "drum/v1/worker_service.grpc.pb.h"
#include "server/exec/worker_session.h"

namespace drum::server {

// Wall s a Work call may take to present a valid hello.
inline constexpr double kWorkerHelloSeconds = 1.0;
// Admitted Work calls (their secret was in the metadata) open at once that
// have not yet presented a valid hello.
inline constexpr int kMaxUnauthenticatedWorkStreams = 64;
// Wall s between two log lines about refused Work calls.
inline constexpr double kRefusalLogSeconds = 10.0;
// Messages to one worker that may wait for its reads; a worker that lets more
// pile up is cut off (RESOURCE_EXHAUSTED).
inline constexpr int kMaxQueuedWorkerMessages = 1024;

// The guard against strangers; tests lengthen the hello deadline to hold the
// cap full for as long as they need.
struct WorkerServiceOptions {
  double hello_seconds = kWorkerHelloSeconds;
  int max_unauthenticated = kMaxUnauthenticatedWorkStreams;  // per kind: local, network
};

class WorkerService final : public drum::v1::WorkerService::CallbackService {
 public:
  // `sessions` must outlive the service. `on_cancel_requested(run_id)` is
  // called when the store says a run's cancel was asked (a CancelRun that
  // reached only the store), and when the run's samples cannot be stored
  // (a full disk); the executor stops that worker. The service must outlive
  // the server it is registered with (Shutdown and Wait first).
  WorkerService(WorkerSessions* sessions,
                std::function<void(const std::string&)> on_cancel_requested,
                WorkerServiceOptions options = WorkerServiceOptions());

  grpc::ServerBidiReactor<drum::v1::WorkerMessage, drum::v1::DaemonMessage>* Work(
      grpc::CallbackServerContext* context) override;

  // Admitted Work calls open now that have not presented a valid hello.
  int unauthenticated_streams() const { return local_waiting_.load() + network_waiting_.load(); }
  // Work calls refused so far because their kind's cap was full.
  int64_t refused_at_cap() const { return refused_at_cap_.load(); }

 private:
  class WorkReactor;

  // The open attempt whose run and secret the call's metadata carry; nullptr
  // if there is none (or the metadata lacks them).
  std::shared_ptr<WorkerSession> Admit(const grpc::CallbackServerContext& context) const;
  // Counts a refusal before any read and logs it, at most once per
  // kRefusalLogSeconds.
  void NoteRefusal(const grpc::CallbackServerContext& context);

  WorkerSessions* const sessions_;
  const std::function<void(const std::string&)> on_cancel_requested_;
  const WorkerServiceOptions options_;
  std::atomic<int64_t> refused_at_cap_{0};
  // Refusals not yet logged, and when the last log line went out
  // (steady_clock ns since its epoch).
  std::atomic<int64_t> refusals_unlogged_{0};
  std::atomic<int64_t> last_refusal_log_ns_{0};
  // Calls without a valid hello yet: over unix sockets, over the network.
  std::atomic<int> local_waiting_{0};
  std::atomic<int> network_waiting_{0};
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_WORKER_SERVICE_H_
