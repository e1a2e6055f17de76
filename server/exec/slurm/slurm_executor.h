// SlurmExecutor: the executor of `drumsimd --executor slurm`. Instead of
// starting worker processes here it hands each queued run to Slurm as one batch
// job that runs the same worker mode (`drumsimd worker --server <advertise>
// --run ID --secret-file FILE`, server/worker/worker_main.h); the worker calls back
// over WorkerService exactly as a local one, so the daemon stays the only
// writer of the store and watchers cannot tell the difference.
//
// A run's life here (docs/service.md "Running on a Slurm cluster"):
//   - claim (RunStore::ClaimNextQueued), open a WorkerSession with a fresh
//     secret (written 0600 under <shared>/secrets), submit, then
//     RunStore::SetSlurmJob: the run is QUEUED with its job id (PENDING in
//     Slurm). Consecutive queued points of one sweep are claimed together and
//     submitted as ONE job array: `sbatch --parsable --array=0-<n-1>%<M>
//     --job-name=drumsim-<sweep id> ...`, M = --slurm-max-concurrent; element
//     k finds its run and secret file on line k of an index file
//     <shared>/arrays/<sweep id>-<random>.index (`drumsimd worker
//     --array-index FILE`, $SLURM_ARRAY_TASK_ID), and the run records the job
//     "<array job id>_<k>". Any other run (a single run, or a sweep point
//     requeued alone after a TIMEOUT etc.) is one job `--job-name=drumsim-<run
//     id>`. Always `--time` (SlurmTimeMinutes of the longest element, unless
//     --slurm-time) and `--signal=B:USR1@60`;
//   - the worker's hello (WorkerSession on_attach) makes it RUNNING
//     (RunStore::StartSlurmRun); samples, flushes and the result go through
//     the attempt as for a local worker, and the worker's result ends it
//     (RunAttempt::Conclude: a physics failure is final; a stop by a signal
//     with a checkpoint, e.g. USR1 before the time limit, requeues it);
//   - one `squeue -r -j <job and array ids>` call per poll interval for all
//     its jobs and arrays (+ `scontrol show job` for one that ended or left
//     squeue): a job that ended without a result (vanished, TIMEOUT,
//     NODE_FAIL, OUT_OF_MEMORY, PREEMPTED, ...) is requeued counting an
//     interruption (RunStore::EndSlurmJob), FAILED with Slurm's state and
//     reason at --max-interruptions;
//   - a controller that does not answer (a tool exits non-zero or times out)
//     is retried with backoff and logged once; no run fails because of it;
//   - cancel: the worker gets a stop through its session; pending jobs are
//     scancelled. Cancels that arrive within kSlurmCancelCoalesceSeconds of
//     each other are handled together: when every open element of an array is
//     cancelled (CancelSweep) that is one `scancel <array job id>`, else one
//     `scancel <job>_<task> ...` for the pending ones;
//   - drain: running workers checkpoint and stop (the run goes back to QUEUED),
//     pending jobs are scancelled;
//   - start-up (the executor's thread, before it submits anything, retried
//     with backoff while the controller does not answer): the jobs the store
//     records, and every job named after them (`squeue --name=drumsim-<run or
//     sweep id>,...`), are reconciled with Slurm: a job still PENDING or
//     RUNNING keeps its run, whose session is re-opened with the attempt's
//     secret from <shared>/secrets (the worker of a running job is
//     reconnecting: it resends the samples the store lacks and goes on); a
//     job that ended or vanished without a report requeues its run (one
//     interruption, unless RequeueInterrupted already counted the crash for
//     it) or FAILS it at the limit; a job of a run that is terminal, or a job
//     with our name that no run records (an sbatch the crash cut off), is
//     scancelled. None is left RUNNING without a job.
//
// Thread-safety: public methods are safe from any thread and never run a Slurm
// command themselves (Cancel and Notify only wake the executor's thread, which
// owns every command and every store transition of its jobs).
#ifndef DRUM_SERVER_EXEC_SLURM_SLURM_EXECUTOR_H_
#define DRUM_SERVER_EXEC_SLURM_SLURM_EXECUTOR_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "base/mutex.h"
#include "engine/cost_limits.h"
#include "server/exec/run_attempt.h"
#include "server/exec/run_executor.h"
#include "server/exec/run_hub.h"
#include "server/exec/slurm/slurm_cli.h"
#include "server/exec/worker_session.h"
#include "storage/run_store.h"

namespace drum::server {

// Engine speed assumed for --time: particle-steps per second of one worker on
// one core (this machine's engine does ~1.1e7 on the paper's scene).
inline constexpr double kSlurmParticleStepsPerSecond = 1e7;
// --time = margin x the expected wall time, at least kSlurmMinMinutes.
inline constexpr double kSlurmTimeMargin = 3;
inline constexpr int64_t kSlurmMinMinutes = 5;

// Elements of one job array at most (Slurm's default MaxArraySize is 1001).
inline constexpr size_t kSlurmMaxArrayElements = 1000;
// Cancels this close together are handled as one (s).
inline constexpr double kSlurmCancelCoalesceSeconds = 0.25;

// Minutes for sbatch --time of a scene of `particle_steps` (settling included).
int64_t SlurmTimeMinutes(double particle_steps);

class SlurmExecutor : public RunExecutor {
 public:
  struct Options {
    SlurmCli::Options cli;
    std::string worker_command;  // the drumsimd binary as the compute nodes see it
    std::string advertise;       // the address the workers call (HOST:PORT)
    std::string worker_ca_file;  // passed to the worker as --ca ("" = plaintext)
    std::string shared_dir;      // <dir>/secrets, <dir>/logs
    std::string bed_cache_dir;   // in the shared dir: one settled bed for every job
    std::string snapshot_root;   // "" = no snapshots
    std::string checkpoint_dir;  // "" = no checkpoints
    double checkpoint_interval = 60;
    double progress_interval = 0.5;
    std::optional<engine::CostLimits> cost_limits;
    std::string partition, account;
    std::vector<std::string> extra_args;
    int64_t time_minutes = 0;  // 0 = SlurmTimeMinutes of the run
    // Engine threads of each job's run: sbatch --cpus-per-task, and the
    // worker's RunOptions::threads (the job uses its whole allocation).
    int threads_per_run = 1;
    // Array elements running at once (sbatch --array=...%M) and single jobs
    // the daemon keeps in Slurm at once; 0 = no limit.
    int max_concurrent = 0;
    int max_interruptions = 3;  // 0 = no limit
    double poll_interval = 5;   // s between squeue calls
    double max_backoff = 60;    // s between attempts while the controller is down
    double result_grace = 10;   // s a finished job's stream gets to deliver its result
    double cancel_grace = 10;   // s a cancelled running worker gets before scancel
    double drain_timeout = 30;  // s a drain waits for workers to checkpoint
    double reconnect_timeout =
        600;  // s a job's worker waits for a restarted daemon (--reconnect-timeout)
    std::function<void(const storage::RunRecord&)> on_run_changed;  // as WorkerPool's
    WorkerSessions* sessions = nullptr;
  };

  // `store`, `hub` and `options.sessions` must outlive the executor.
  SlurmExecutor(storage::RunStore* store, RunHub* hub, Options options);
  ~SlurmExecutor() override;
  SlurmExecutor(const SlurmExecutor&) = delete;
  SlurmExecutor& operator=(const SlurmExecutor&) = delete;

  // Starts the executor's thread, which first reconciles the runs a previous
  // daemon left in Slurm (see above). Call once, after RequeueInterrupted;
  // `restart` is its report (the crashes it counted, the runs it ended).
  void Start(const storage::RequeueReport& restart = {});
  // The restart's reconciliation is done (for tests and logs).
  bool Reconciled() const;
  void Notify() override;
  bool Cancel(const std::string& run_id) override;
  // No run is claimed or submitted once this returns (a submission in
  // progress, one sbatch, finishes first); the jobs in Slurm go on. Idempotent.
  void StopSubmitting();
  // Stops submitting, checkpoints and stops running workers (their runs go back
  // to QUEUED), scancels the rest, and joins the thread. Idempotent.
  void Drain();
  // Runs this executor has in Slurm (pending or running).
  int ActiveCount() const;

 private:
  using Clock = std::chrono::steady_clock;
  // An array's index file, removed with the last of its elements.
  struct IndexFile {
    std::string path;
    ~IndexFile();
  };
  struct Job {
    storage::RunRecord run;  // as claimed
    // The fields marked "mu_" are guarded by the executor's mu_ (the analysis
    // cannot name it from here).
    std::string job_id;                // mu_ until set, then constant: "<id>" or "<array>_<task>"
    std::string array_id;              // with job_id: the array job's id; "" for a single job
    std::shared_ptr<IndexFile> index;  // the array's index file; null for a single job
    std::string secret_file;
    std::unique_ptr<RunAttempt> attempt;
    std::shared_ptr<WorkerSession> session;
    bool user_cancel = false;  // mu_
    bool drain = false;        // mu_
    bool gone = false;         // mu_: given up (an attach waiting for job_id stops)
    std::optional<Clock::time_point> cancel_requested_at;  // mu_
    std::optional<Clock::time_point> cancel_at;            // when the cancel was seen (thread only)
    bool scancelled = false;                               // thread only
    std::optional<Clock::time_point> ended_at;       // Slurm says the job has ended (thread only)
    std::optional<Clock::time_point> stream_end_at;  // the worker's stream ended without a result
    std::string end_state, end_reason, end_exit;     // thread only
  };

  void Loop();
  // The restart's reconciliation; false while the controller does not answer
  // (nothing has changed then; it is tried again after the backoff).
  bool TryReconcile();
  // TryReconcile's phases. What it works from: the runs in Slurm, those the
  // restart ended (cancelled, or FAILED at the limit) whose job may still be
  // alive, the runs whose interruption the restart counted, and the job names
  // and ids to look for.
  struct ReconcileRuns {
    std::vector<storage::RunRecord> in_slurm;
    std::vector<storage::RunRecord> ended;
    std::set<std::string> counted;
    std::set<std::string> names, recorded;
  };
  // False on a store error.
  bool ListReconcileRuns(ReconcileRuns* out);
  // Slurm's state of every recorded job (`state`, by job id; VANISHED if it
  // knows none) and of every job named after ours (`ours`). Asks only; false if
  // the controller does not answer.
  bool AskSlurm(const ReconcileRuns& runs, std::map<std::string, SlurmJobInfo>* ours,
                std::map<std::string, SlurmJobInfo>* state);
  // The arrays' index files in the shared directory (all of them into `all`),
  // by the run id of each element.
  std::map<std::string, std::shared_ptr<IndexFile>> ReadIndexFiles(
      std::vector<std::shared_ptr<IndexFile>>* all) const;
  // A run recorded in Slurm: reattached if its job lives and its secret is
  // there, else its job scancelled (into `cancel`) and the run requeued or
  // ended; `counted`: the restart counted its interruption already.
  void ReattachOrEnd(const storage::RunRecord& r, const SlurmJobInfo& info, bool counted,
                     const std::map<std::string, std::shared_ptr<IndexFile>>& index_of_run,
                     std::vector<std::string>* cancel);
  // A job for `run` with the attempt's secret, its session registered.
  std::shared_ptr<Job> NewJob(const storage::RunRecord& run, const std::string& secret_file,
                              const std::string& secret, int64_t stored_samples);
  // Undoes NewJob for a job that never reached Slurm (or whose record failed).
  void DropJob(const std::shared_ptr<Job>& job);
  void SubmitQueued() ABSL_LOCKS_EXCLUDED(submit_mu_);
  // Submits `runs` (> 1: the points of one sweep) as one job or one array.
  Status Submit(const std::vector<storage::RunRecord>& runs);
  // scancel of these jobs in one call: an array whose open elements are all
  // among them by its array id, the others one by one. Marks them scancelled.
  Status CancelJobs(const std::vector<std::shared_ptr<Job>>& jobs);
  void Poll();
  // Ends jobs whose worker reported or whose Slurm job ended; cancels.
  void Reap();
  // Reap's cancels: scancel of the jobs a user cancelled, once no cancel came for
  // kSlurmCancelCoalesceSeconds (a sweep's cancel is then one call): pending jobs,
  // and running elements only with their whole array.
  void ScancelRequested(const std::vector<std::shared_ptr<Job>>& jobs);
  // Reap of one job: Finish once its session or its Slurm job ended (after a grace
  // for the other), or a running job scancelled after cancel_grace.
  void ReapJob(const std::shared_ptr<Job>& job);
  void Finish(const std::shared_ptr<Job>& job);
  std::vector<std::string> SbatchArgs(const std::vector<storage::RunRecord>& runs,
                                      const std::string& secret_file,
                                      const std::string& index_file) const;
  std::string CheckpointPath(const std::string& run_id) const;
  // The controller answered (ok) or not; logs the change once.
  void ControllerStatus(const Status& s);

  storage::RunStore* const store_;
  RunHub* const hub_;
  const Options options_;
  const SlurmCli cli_;

  // Held across SubmitQueued, so StopSubmitting waits for the submission in progress.
  Mutex submit_mu_;
  bool submitting_ ABSL_GUARDED_BY(submit_mu_) = true;

  mutable Mutex mu_;
  std::condition_variable cv_;
  bool draining_ ABSL_GUARDED_BY(mu_) = false;
  bool started_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t wake_seq_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<std::string, std::shared_ptr<Job>> jobs_ ABSL_GUARDED_BY(mu_);  // by run id
  std::thread thread_;

  storage::RequeueReport restart_;  // set by Start, then read by the thread
  bool reconciled_ ABSL_GUARDED_BY(mu_) = false;

  // The executor thread's own state.
  std::optional<storage::RunRecord> carry_;  // claimed, not yet submitted (ends a sweep's group)
  Clock::time_point next_reconcile_{};
  bool controller_down_ = false;
  uint64_t last_seen_seq_ = 0;
  double backoff_ = 0;
  Clock::time_point next_poll_{};
  Clock::time_point next_submit_{};
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_SLURM_SLURM_EXECUTOR_H_
