// WorkerPool: the local executor. Each of its threads claims the oldest queued
// run from the store (the queue is persistent: it is the store's QUEUED runs)
// and executes one attempt of it: in the daemon, as a worker process
// (`drumsimd worker`, server/worker/worker_main.h) that fetches its scene and streams
// its samples back over WorkerService, so a crash of an engine (a signal, an
// allocation failure) ends only that run, FAILED with the signal named, and
// the daemon and every other run go on; in-process tests may run the engine on
// the pool's thread instead (worker_command ""). Either way the attempt's
// samples go through one RunAttempt (replay check, batches into the store,
// live fan-out through the RunHub) and it ends in RunAttempt::Conclude.
// Runs are independent: a slow, failing or crashing run occupies only its worker.
//
// Cancellation: Cancel() sets the flag the engine polls every step.
// StopClaiming() (the first step of a drain) makes the threads take no more
// runs; the runs executing keep running. Drain() stops claiming and asks every running engine to
// checkpoint and stop: the engine writes <checkpoint_dir>/<run id>.ckpt (after the worker has
// persisted every sample so far) and the run goes back to QUEUED (RunStore::RequeueDrained), so the
// next start continues it from there, bit-identically. A run still settling has nothing to
// checkpoint and restarts from the beginning. Engines also write a checkpoint every
// checkpoint_interval seconds, so a run interrupted by a crash (requeued by
// RunStore::RequeueInterrupted) resumes from its last one. A run's checkpoint is removed when the
// run ends (docs/service.md, "Restart policy").
//
// Thread-safety: all public methods are safe to call from any thread.
#ifndef DRUM_SERVER_EXEC_WORKER_POOL_H_
#define DRUM_SERVER_EXEC_WORKER_POOL_H_

#include <sys/types.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "base/mutex.h"
#include "engine/cost_limits.h"
#include "server/exec/run_attempt.h"
#include "server/exec/run_executor.h"
#include "server/exec/run_hub.h"
#include "server/exec/worker_process.h"
#include "server/exec/worker_session.h"
#include "storage/run_store.h"

namespace drum::server {

class WorkerPool : public RunExecutor {
 public:
  struct Options {
    int workers = 1;                     // threads, >= 1
    int threads_per_run = 1;             // engine threads of each run (RunOptions::threads)
    std::string bed_cache_dir;           // engine RunOptions::bed_cache_dir ("" = no cache)
    std::string snapshot_root;           // runs with output.snapshot_interval > 0 write
                                         // ParaView snapshots to <root>/<run id> ("" = none)
    std::string name_prefix = "worker";  // worker i is "<name_prefix>-<i>"
    size_t batch_samples = 64;           // persist after this many samples...
    double batch_seconds = 0.5;          // ...or this many wall seconds, whichever first
    double idle_poll_seconds = 1.0;      // look at the queue at least this often
    double progress_interval = 0.5;      // wall s between progress reports
    std::string checkpoint_dir;          // <dir>/<run id>.ckpt ("" = no checkpoints)
    double checkpoint_interval = 60;     // wall s between periodic checkpoints (0 = drain only)
    // A run whose resolved scene equals that of a run this binary computed and
    // that SUCCEEDED takes that run's samples and summary (summary
    // reused_from_run) instead of recomputing them: the engine is deterministic.
    // Not for runs that write snapshots or already hold samples.
    bool reuse_results = true;
    // Engine RunOptions::cost_limits: a run over them is FAILED before its engine
    // allocates anything (the service refuses such scenes at CreateRun already).
    std::optional<engine::CostLimits> cost_limits;
    // Called on the worker's thread when a run starts (after the store marked it
    // RUNNING) and when it ends (after its terminal state is written; not for a
    // run left RUNNING by a drain), with the run's record as claimed. Must not
    // block (the daemon enqueues the run's sweep for the SweepCoordinator).
    std::function<void(const storage::RunRecord&)> on_run_changed;
    // Worker processes: the drumsimd binary to start as `<command> worker
    // --server <worker_address> --run ID` ("" = run engines on the pool's
    // threads), the daemon's address for them (a private unix: socket), and
    // the sessions table the daemon's WorkerService looks them up in.
    std::string worker_command;
    std::string worker_address;
    WorkerSessions* sessions = nullptr;
    // Wall s a worker asked to stop may take before it is killed (SIGKILL).
    double kill_grace_seconds = 30;
  };

  // `store` and `hub` must outlive the pool.
  WorkerPool(storage::RunStore* store, RunHub* hub, Options options);
  // Drains (if still running).
  ~WorkerPool() override;
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  // Starts the worker threads. Call once, after RequeueInterrupted.
  void Start();
  // New work was queued: idle workers look at the queue now.
  void Notify() override;
  // Stops the run's engine (within one step) if a worker here runs it; the worker
  // then records it CANCELLED. Returns whether the run was running here.
  bool Cancel(const std::string& run_id) override;
  // No thread claims a run once this returns (a claim in progress finishes
  // first); the runs executing go on. Idempotent.
  void StopClaiming();
  // Stops claiming, stops running engines (checkpointed where they can be; their
  // runs go back to QUEUED) and joins the workers. Idempotent.
  void Drain();
  // Runs currently executing.
  int ActiveCount() const;

 private:
  struct ActiveRun {
    std::atomic<bool> cancel{false};
    std::atomic<bool> checkpoint_and_stop{false};  // set before cancel by a drain
    // Guarded by the pool's mu_ (the analysis cannot name it from here).
    bool user_cancel = false;
    bool drain = false;
    std::shared_ptr<WorkerSession> session;  // its worker process's link
  };

  void WorkerLoop(int index);
  void Execute(const std::string& worker, const storage::RunRecord& run);
  // The reuse path of Execute: true if the run was finished from a twin.
  bool FinishFromTwin(const std::string& worker, const storage::RunRecord& run);
  // One attempt's engine, on this thread or in a worker process.
  AttemptOutcome RunInThread(const engine::Scene& scene, const std::string& snapshot_dir,
                             RunAttempt* attempt, const std::shared_ptr<ActiveRun>& active);
  AttemptOutcome RunInProcess(const std::string& worker, const std::string& snapshot_dir,
                              RunAttempt* attempt, const std::shared_ptr<ActiveRun>& active);
  // RunInProcess's phases: the attempt's session registered (and stopped at
  // once if the run was cancelled meanwhile); the child reaped, killed after
  // kill_grace_seconds of a stop request; the outcome from the worker's result,
  // or from how the process ended when it sent none.
  std::shared_ptr<WorkerSession> OpenSession(const std::string& secret,
                                             const std::string& snapshot_dir, RunAttempt* attempt,
                                             const std::shared_ptr<ActiveRun>& active);
  ChildExit ReapWorker(const std::string& id, WorkerProcess* process, const ActiveRun& active);
  AttemptOutcome OutcomeOfWorker(const std::string& id, pid_t pid, const ChildExit& exit,
                                 const std::optional<drum::v1::WorkerResult>& result,
                                 const ActiveRun& active);
  std::string CheckpointPath(const std::string& run_id) const;
  void CancelLocked(ActiveRun* run, bool user) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  storage::RunStore* const store_;
  RunHub* const hub_;
  const Options options_;

  // Held across a claim, so StopClaiming waits for the one in progress.
  Mutex claim_mu_;
  bool claiming_ ABSL_GUARDED_BY(claim_mu_) = true;

  mutable Mutex mu_;
  std::condition_variable cv_;
  bool draining_ ABSL_GUARDED_BY(mu_) = false;
  bool claiming_stopped_ ABSL_GUARDED_BY(mu_) = false;  // StopClaiming was called
  uint64_t wake_seq_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<std::string, std::shared_ptr<ActiveRun>> active_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread> threads_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_WORKER_POOL_H_
