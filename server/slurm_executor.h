// SlurmExecutor: the executor of `drumsimd --executor slurm`. Instead of
// starting worker processes here it hands each queued run to Slurm as one batch
// job that runs the same worker mode (`drumsimd worker --server <advertise>
// --run ID --secret-file FILE`, server/worker_main.h); the worker calls back
// over WorkerService exactly as a local one, so the daemon stays the only
// writer of the store and watchers cannot tell the difference.
//
// A run's life here (docs/service.md "Running on a Slurm cluster"):
//   - claim (RunStore::ClaimNextQueued), open a WorkerSession with a fresh
//     secret (written 0600 under <shared>/secrets), `sbatch --parsable
//     --job-name=drumsim-<run id> --time=<minutes> --signal=B:USR1@60 ...
//     --wrap "exec <drumsimd> worker ..."`, then RunStore::SetSlurmJob: the
//     run is QUEUED with its job id (PENDING in Slurm);
//   - the worker's hello (WorkerSession on_attach) makes it RUNNING
//     (RunStore::StartSlurmRun); samples, flushes and the result go through
//     the attempt as for a local worker, and the worker's result ends it
//     (RunAttempt::Conclude: a physics failure is final; a stop by a signal
//     with a checkpoint, e.g. USR1 before the time limit, requeues it);
//   - one `squeue` call per poll interval for all its jobs (+ `scontrol show
//     job` for one that left squeue): a job that ended without a result
//     (vanished, TIMEOUT, NODE_FAIL, OUT_OF_MEMORY, PREEMPTED, ...) is
//     requeued counting an interruption (RunStore::EndSlurmJob), FAILED with
//     Slurm's state and reason at --max-interruptions;
//   - a controller that does not answer (a tool exits non-zero or times out)
//     is retried with backoff and logged once; no run fails because of it;
//   - cancel: the worker gets a stop through its session and the job is
//     scancelled (at once if it never started);
//   - drain: running workers checkpoint and stop (the run goes back to QUEUED),
//     pending jobs are scancelled;
//   - start-up (Start): every run the store says is in Slurm (a daemon crash
//     broke its worker's stream) has its job scancelled and is requeued to
//     continue from its checkpoint; RequeueInterrupted already counted the
//     crash for those that were RUNNING. None is left RUNNING.
//
// Thread-safety: public methods are safe from any thread and never run a Slurm
// command themselves (Cancel and Notify only wake the executor's thread, which
// owns every command and every store transition of its jobs).
#ifndef DRUM_SERVER_SLURM_EXECUTOR_H_
#define DRUM_SERVER_SLURM_EXECUTOR_H_

#include <chrono>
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

#include "engine/cost_limits.h"
#include "server/run_attempt.h"
#include "server/run_executor.h"
#include "server/run_hub.h"
#include "server/slurm_cli.h"
#include "server/worker_session.h"
#include "storage/run_store.h"

namespace drum::server {

// Engine speed assumed for --time: particle-steps per second of one worker on
// one core (this machine's engine does ~1.1e7 on the paper's scene).
inline constexpr double kSlurmParticleStepsPerSecond = 1e7;
// --time = margin x the expected wall time, at least kSlurmMinMinutes.
inline constexpr double kSlurmTimeMargin = 3;
inline constexpr int64_t kSlurmMinMinutes = 5;

// Minutes for sbatch --time of a scene of `particle_steps` (settling included).
int64_t SlurmTimeMinutes(double particle_steps);

class SlurmExecutor : public RunExecutor {
 public:
  struct Options {
    SlurmCli::Options cli;
    std::string worker_command;   // the drumsimd binary as the compute nodes see it
    std::string advertise;        // the address the workers call (HOST:PORT)
    std::string worker_ca_file;   // passed to the worker as --ca ("" = plaintext)
    std::string shared_dir;       // <dir>/secrets, <dir>/logs
    std::string bed_cache_dir;    // in the shared dir: one settled bed for every job
    std::string snapshot_root;    // "" = no snapshots
    std::string checkpoint_dir;   // "" = no checkpoints
    double checkpoint_interval = 60;
    double progress_interval = 0.5;
    std::optional<engine::CostLimits> cost_limits;
    std::string partition, account;
    std::vector<std::string> extra_args;
    int64_t time_minutes = 0;     // 0 = SlurmTimeMinutes of the run
    int max_concurrent = 0;       // runs in Slurm at once; 0 = no limit
    int max_interruptions = 3;    // 0 = no limit
    double poll_interval = 5;     // s between squeue calls
    double max_backoff = 60;      // s between attempts while the controller is down
    double result_grace = 10;     // s a finished job's stream gets to deliver its result
    double cancel_grace = 10;     // s a cancelled running worker gets before scancel
    double drain_timeout = 30;    // s a drain waits for workers to checkpoint
    std::function<void(const storage::RunRecord&)> on_run_changed;  // as WorkerPool's
    WorkerSessions* sessions = nullptr;
  };

  // `store`, `hub` and `options.sessions` must outlive the executor.
  SlurmExecutor(storage::RunStore* store, RunHub* hub, Options options);
  ~SlurmExecutor() override;
  SlurmExecutor(const SlurmExecutor&) = delete;
  SlurmExecutor& operator=(const SlurmExecutor&) = delete;

  // Reconciles the runs a previous daemon left in Slurm (see above), then
  // starts the executor's thread. Call once, after RequeueInterrupted.
  void Start();
  void Notify() override;
  bool Cancel(const std::string& run_id) override;
  // Stops submitting, checkpoints and stops running workers (their runs go back
  // to QUEUED), scancels the rest, and joins the thread. Idempotent.
  void Drain();
  // Runs this executor has in Slurm (pending or running).
  int ActiveCount() const;

 private:
  using Clock = std::chrono::steady_clock;
  struct Job {
    storage::RunRecord run;  // as claimed
    std::string job_id;  // GUARDED_BY(mu_) until set, then constant
    std::string secret_file;
    std::unique_ptr<RunAttempt> attempt;
    std::shared_ptr<WorkerSession> session;
    bool user_cancel = false;  // GUARDED_BY(mu_)
    bool drain = false;        // GUARDED_BY(mu_)
    bool gone = false;         // GUARDED_BY(mu_): given up (an attach waiting for job_id stops)
    std::optional<Clock::time_point> cancel_at;  // when the cancel was seen (thread only)
    bool scancelled = false;                     // thread only
    std::optional<Clock::time_point> ended_at;   // Slurm says the job has ended (thread only)
    std::optional<Clock::time_point> stream_end_at;  // the worker's stream ended without a result
    std::string end_state, end_reason, end_exit;  // thread only
  };

  void Loop();
  void Reconcile();
  void SubmitQueued();
  Status Submit(const storage::RunRecord& run);
  void Poll();
  // Ends jobs whose worker reported or whose Slurm job ended; cancels.
  void Reap();
  void Finish(const std::shared_ptr<Job>& job);
  std::vector<std::string> SbatchArgs(const storage::RunRecord& run, const std::string& secret_file) const;
  std::string CheckpointPath(const std::string& run_id) const;
  // The controller answered (ok) or not; logs the change once.
  void ControllerStatus(const Status& s);

  storage::RunStore* const store_;
  RunHub* const hub_;
  const Options options_;
  const SlurmCli cli_;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool draining_ = false;                                  // GUARDED_BY(mu_)
  bool started_ = false;                                   // GUARDED_BY(mu_)
  uint64_t wake_seq_ = 0;                                  // GUARDED_BY(mu_)
  std::map<std::string, std::shared_ptr<Job>> jobs_;       // GUARDED_BY(mu_), by run id
  std::thread thread_;

  // The executor thread's own state.
  bool controller_down_ = false;
  uint64_t last_seen_seq_ = 0;
  double backoff_ = 0;
  Clock::time_point next_poll_{};
  Clock::time_point next_submit_{};
};

}  // namespace drum::server

#endif  // DRUM_SERVER_SLURM_EXECUTOR_H_
