// WorkerSession: the link between an executor, which starts a worker process
// for one attempt of one run, and that process's WorkerService.Work call.
// WorkerSessions: the daemon's table of open sessions, by run id, which the
// Work handler looks up when a worker says hello.
//
// The executor creates the session (with a fresh secret and the run's
// RunAttempt), registers it, starts the worker, and waits for it to end; the
// Work handler attaches to it once (a second worker for the same attempt is
// refused), feeds the attempt and sets the result; a stop (cancel, drain) goes
// to the worker through the session whether or not it has attached yet.
//
// Thread-safety: WorkerSession and WorkerSessions are safe to use from any
// thread; the RunAttempt behind a session is fed only by the attached Work
// call (one thread at a time).
#ifndef DRUM_SERVER_EXEC_WORKER_SESSION_H_
#define DRUM_SERVER_EXEC_WORKER_SESSION_H_

#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "base/mutex.h"
#include "convert/work_assignment.h"
#include "drum/v1/worker_service.pb.h"
#include "engine/cost_limits.h"
#include "server/exec/run_attempt.h"

namespace drum::server {

// A fresh random secret: 32 hex digits from /dev/urandom.
std::string NewWorkerSecret();

class WorkerSession {
 public:
  // Sends one message to the attached worker; false when the stream is gone.
  using Writer = std::function<bool(const drum::v1::DaemonMessage&)>;

  // `attempt` must outlive the session's attachment (the executor owns both).
  WorkerSession(std::string secret, RunAttempt* attempt, drum::v1::WorkAssignment assignment);

  const std::string& run_id() const { return attempt_->run().id; }
  // Called by Attach before the assignment is sent (with the session's lock
  // held; it must not call back into the session); a non-OK status refuses the
  // worker. The Slurm executor marks the run RUNNING here (its job started).
  // Set before the session is registered.
  void SetOnAttach(std::function<Status()> on_attach) { on_attach_ = std::move(on_attach); }
  // Constant-time comparison with the session's secret.
  bool SecretMatches(const std::string& secret) const;

  // ---- The Work handler's side ----
  // Attaches the worker's stream, sends the assignment (and a stop already
  // requested). False if a worker attached before (one worker per attempt) or
  // the session is closed.
  bool Attach(Writer writer);
  // Sends a message (serialized with stops). False if not attached.
  bool Send(const drum::v1::DaemonMessage& message);
  void SetResult(const drum::v1::WorkerResult& result);
  // Runs `fn` on the attempt, unless the executor has given up on this worker
  // (then false: the handler ends the call).
  bool Feed(const std::function<void(RunAttempt*)>& fn);
  // The stream ended: no more sends.
  void Detach();

  // ---- The executor's side ----
  // Asks the worker to stop (with a checkpoint first when `checkpoint`); sent
  // now if attached, else right after the assignment.
  void RequestStop(bool checkpoint);
  // Refuses any later Attach; waits up to `timeout_seconds` for an attached
  // worker's stream to end. Returns the worker's result, if it sent one.
  std::optional<drum::v1::WorkerResult> Close(double timeout_seconds);
  // After Close: the attempt is the executor's alone from now on (a worker
  // still feeding it is cut off).
  void Abandon();
  bool ever_attached() const;
  // A worker attached and its stream has ended (its result, if any, is in).
  bool finished() const;
  // The worker sent its result.
  bool has_result() const;

 private:
  const std::string secret_;
  RunAttempt* const attempt_;
  const drum::v1::WorkAssignment assignment_;
  std::function<Status()> on_attach_;

  Mutex feed_mu_;  // held while the handler feeds the attempt
  bool abandoned_ ABSL_GUARDED_BY(feed_mu_) = false;

  mutable Mutex mu_;
  std::condition_variable cv_;
  Writer writer_ ABSL_GUARDED_BY(mu_);  // set while attached
  bool attached_ever_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  std::optional<bool> stop_ ABSL_GUARDED_BY(mu_);  // requested, with checkpoint?
  std::optional<drum::v1::WorkerResult> result_ ABSL_GUARDED_BY(mu_);
};

class WorkerSessions {
 public:
  void Add(const std::shared_ptr<WorkerSession>& session);
  void Remove(const std::string& run_id);
  std::shared_ptr<WorkerSession> Find(const std::string& run_id) const;

 private:
  mutable Mutex mu_;
  std::map<std::string, std::shared_ptr<WorkerSession>> sessions_ ABSL_GUARDED_BY(mu_);
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_WORKER_SESSION_H_
