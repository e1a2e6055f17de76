// RunStore: drumsimd's durable record of runs (which double as the persistent job
// queue), their sample time series, parameter sweeps, and the fits made from them.
//
// Storage is one SQLite file in WAL mode (schema in docs/storage.md). Every method
// that returns OK has committed its change before it returns: a kill -9 of the daemon
// at any later moment loses nothing that was acknowledged (see database.h on why
// synchronous=NORMAL is enough for process crashes).
//
// Thread-safety: a RunStore is safe for concurrent use from any number of threads
// without external synchronization. Writes are serialized on one writer connection
// behind a mutex; reads use a small pool of separate reader connections, so a read
// never waits behind a long write (WAL readers see the last committed state).
//
// Times are REAL unix seconds (UTC, sub-second resolution); 0 in a record means
// "not set" (NULL in the file).
#ifndef DRUM_STORAGE_RUN_STORE_H_
#define DRUM_STORAGE_RUN_STORE_H_

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "base/mutex.h"
#include "base/status.h"
#include "engine/sample.h"

namespace drum::storage {

class Database;

// The lifecycle of a run (and of a sweep, which uses the same names):
//   QUEUED -> RUNNING -> SUCCEEDED | FAILED | CANCELLED, and QUEUED -> CANCELLED.
//   RUNNING -> QUEUED only through RequeueInterrupted() at daemon start-up and
//   RequeueDrained() when a drain stops the run, and for runs in Slurm through
//   SetSlurmJob() (the job is pending) and EndSlurmJob().
enum class RunState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };

// "QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED" (the values stored in the file).
const char* RunStateName(RunState state);
// Inverse of RunStateName (exact, upper case); INVALID_ARGUMENT for anything else.
StatusOr<RunState> ParseRunState(std::string_view name);
// True for SUCCEEDED, FAILED and CANCELLED.
bool IsTerminal(RunState state);

struct RunRecord {
  std::string id;            // "run-" + 12 lower-case hex digits, random
  std::string request_id;    // client's idempotency key; "" if none
  std::string sweep_id;      // "" if the run is not part of a sweep
  int64_t sweep_point = -1;  // index of the run within its sweep; -1 if none
  RunState state = RunState::kQueued;
  std::string scene_json;      // the fully resolved scene
  double created_at = 0;       // unix s
  double started_at = 0;       // unix s of the latest claim; 0 if never started
  double finished_at = 0;      // unix s; 0 unless terminal
  std::string failure_reason;  // set for FAILED (and CANCELLED, if given)
  std::string worker;          // name of the worker holding / last holding the run
  int attempts = 0;            // number of claims (1 after the first, 2 after a requeue, ...)
  bool cancel_requested = false;
  double progress_sim_time = 0;          // s of simulated time reached
  double progress_end_time = 0;          // s of simulated time at which the run ends
  double progress_steps_per_second = 0;  // steps/s (wall clock)
  double progress_eta_seconds = 0;       // s of wall time left (estimate)
  std::string progress_phase;            // e.g. "settling", "rotating"
  std::string
      summary_json;  // drum.v1.RunSummary as JSON (convert/summary_conversion.h); "" until finished
  int64_t queue_seq = 0;     // FIFO position: unique, increasing with creation, kept on requeue
  int interruptions = 0;     // daemon stops without a drain while the run was RUNNING
  std::string owner;         // user who created it (drumsimd --tokens); "" if unknown / no tokens
  std::string slurm_job_id;  // Slurm job holding / last holding it (--executor slurm); "" if none
  std::string name;          // the run's label (not unique); "" if none
};

// What RequeueInterrupted did, each list in queue order.
struct RequeueReport {
  std::vector<std::string> requeued;   // RUNNING -> QUEUED
  std::vector<std::string> cancelled;  // RUNNING with a cancel request -> CANCELLED
  std::vector<std::string> failed;     // RUNNING at the interruption limit -> FAILED
};

struct SweepRecord {
  std::string id;          // "sweep-" + 12 lower-case hex digits, random
  std::string request_id;  // "" if none
  std::string spec_json;   // the sweep request as submitted
  RunState state = RunState::kQueued;
  double created_at = 0;   // unix s
  double finished_at = 0;  // unix s; 0 unless terminal
  std::string failure_reason;
  std::string owner;  // user who created it; "" if unknown / no tokens (its points share it)
};

// A point added to an existing sweep (RunStore::AddSweepPoints).
struct NewSweepPoint {
  int64_t index = 0;  // its sweep_point
  std::string scene_json;
  std::string name;  // the run's name ("" for none)
};

struct FitRecord {
  int64_t id = 0;
  std::string sweep_id;
  std::string kind;         // "omega_c", "onset" or "model"
  std::string forcing_key;  // e.g. "A=0.8e-6,f=120"; "" for the model fit
  std::string result_json;
  double created_at = 0;  // unix s of the first insert
  double updated_at = 0;  // unix s of the latest upsert
};

class RunStore {
 public:
  struct Options {
    // Wall clock returning unix seconds; tests may inject a fake. Called with the
    // writer mutex held, so it must not call back into the store.
    std::function<double()> clock;
    // Reader connections kept open at most (>= 1).
    int max_readers = 4;
    // synchronous=FULL instead of NORMAL: also survive power loss / kernel crash,
    // at the cost of an fsync per commit. Not needed for process crashes.
    bool sync_full = false;
  };

  // Opens (creating if needed, including missing parent directories) the store at
  // `path` and migrates its schema to the current version. FAILED_PRECONDITION if
  // the file was written by a newer drumsim (schema version unknown here),
  // DATA_LOSS if it is not a database or is corrupt, UNAVAILABLE if locked.
  static StatusOr<std::unique_ptr<RunStore>> Open(const std::string& path);
  static StatusOr<std::unique_ptr<RunStore>> Open(const std::string& path, Options options);

  ~RunStore();
  RunStore(const RunStore&) = delete;
  RunStore& operator=(const RunStore&) = delete;

  // ---- Runs ----

  // Creates a QUEUED run at the back of the queue. If `request_id` is non-empty and a
  // run that the same `owner` created with it exists, returns that run unchanged and
  // sets *created=false (scene is not compared); request ids are scoped per owner,
  // so another owner's equal id is a different key. `sweep_id` "" for none (else it must name an
  // existing sweep: NOT_FOUND otherwise); `sweep_point` -1 for none. `created` may be null.
  // `owner`: the creating user ("" = unknown); `name`: the run's label ("" = none).
  StatusOr<RunRecord> CreateRun(const std::string& scene_json, const std::string& request_id,
                                const std::string& sweep_id, int64_t sweep_point, bool* created,
                                const std::string& owner = "", const std::string& name = "");

  // NOT_FOUND if unknown.
  StatusOr<RunRecord> GetRun(const std::string& id);

  // Newest first (by creation). `state`, `sweep_id` and `name` ("" = any) filter;
  // a `name` ending in '*' matches every name starting with the rest.
  // `page_size` <= 0 means 50; capped at 1000. `page_token` "" for the first page,
  // else a token returned by a previous call with the same filters (INVALID_ARGUMENT
  // if malformed). *next_page_token (may be null, may alias page_token) is set to ""
  // at the end.
  StatusOr<std::vector<RunRecord>> ListRuns(std::optional<RunState> state, int page_size,
                                            const std::string& page_token,
                                            std::string* next_page_token,
                                            const std::string& sweep_id = "",
                                            const std::string& name = "");

  // How many runs are in each state (states without runs are absent); one
  // GROUP BY over the runs table, for drumsimd --metrics-listen.
  StatusOr<std::map<RunState, int64_t>> CountRunsByState();

  // The run `owner` created with `request_id`, or nullopt if none (INVALID_ARGUMENT
  // for an empty request_id). One indexed read (request_id is UNIQUE).
  StatusOr<std::optional<RunRecord>> FindRunByRequestId(const std::string& request_id,
                                                        const std::string& owner = "");

  // All runs of a sweep, ordered by sweep_point (unpaged; sweeps are small).
  StatusOr<std::vector<RunRecord>> ListSweepRuns(const std::string& sweep_id);

  // Atomically takes the oldest QUEUED run (FIFO by queue_seq), marks it RUNNING with
  // `worker`, started_at = now, attempts + 1, progress cleared. nullopt if the queue is
  // empty. Each queued run is handed to exactly one caller.
  StatusOr<std::optional<RunRecord>> ClaimNextQueued(const std::string& worker);

  // Records progress of a RUNNING run. NOT_FOUND if unknown, FAILED_PRECONDITION if
  // not RUNNING. If `cancel_requested` is non-null it receives the run's cancel flag,
  // so a worker can poll for cancellation with the same call.
  Status UpdateProgress(const std::string& id, double sim_time, double end_time,
                        double steps_per_second, double eta_seconds, const std::string& phase,
                        bool* cancel_requested = nullptr);

  // Moves a RUNNING or QUEUED run to `terminal_state` (INVALID_ARGUMENT if that is
  // not terminal), sets finished_at, failure_reason and summary_json ("" stores NULL).
  // NOT_FOUND if unknown, FAILED_PRECONDITION if the run is already terminal.
  Status FinishRun(const std::string& id, RunState terminal_state,
                   const std::string& failure_reason, const std::string& summary_json);

  // QUEUED -> CANCELLED at once; RUNNING -> sets cancel_requested (the worker sees it
  // via UpdateProgress/GetRun and calls FinishRun(kCancelled)); terminal ->
  // FAILED_PRECONDITION. Repeating it on a RUNNING run is OK. Returns the record after.
  StatusOr<RunRecord> RequestCancel(const std::string& id);

  // For daemon start-up, before any worker claims: every RUNNING run (the daemon
  // stopped without draining it: crash, kill -9, OOM) goes back to QUEUED keeping
  // its queue_seq (so it runs before newer work), worker and progress cleared, its
  // interruptions count raised. Policy: a requeued run continues from its last
  // checkpoint if the worker wrote one, else restarts from the beginning; the
  // engine is deterministic, so samples already stored are identical, kept, and
  // re-appends are ignored (INSERT OR IGNORE). A RUNNING run whose cancel was
  // requested is CANCELLED instead; one whose interruptions would reach
  // `max_interruptions` (> 0; 0: no limit) is FAILED with the reason "daemon
  // restart: ...", so a run that crashes the daemon cannot stall the queue forever.
  StatusOr<RequeueReport> RequeueInterrupted(int max_interruptions = 0);

  // A drain stopped the run (checkpointed or not): RUNNING -> QUEUED keeping its
  // queue_seq, without counting an interruption. FAILED_PRECONDITION if the run
  // is not RUNNING.
  Status RequeueDrained(const std::string& id);

  // ---- Runs in Slurm (drumsimd --executor slurm, server/exec/slurm/slurm_executor.h) ----
  // A run claimed with ClaimNextQueued and submitted as Slurm job `job_id`:
  // RUNNING -> QUEUED with the job id (the job is PENDING); such a run is not
  // claimed again until its job ends. FAILED_PRECONDITION if the run is not
  // RUNNING or already has a job.
  Status SetSlurmJob(const std::string& id, const std::string& job_id);
  // The run's job started (its worker said hello): QUEUED with a job -> RUNNING
  // with `worker`. FAILED_PRECONDITION if it is not a pending Slurm run or its
  // cancel was requested.
  Status StartSlurmRun(const std::string& id, const std::string& worker);
  // The run's job ended without a final result (vanished, TIMEOUT, NODE_FAIL,
  // ...; `interruption` counts one) or was given up by the daemon: QUEUED or
  // RUNNING -> CANCELLED if its cancel was requested, else FAILED with
  // `reason` when the interruptions reach `max_interruptions` (> 0), else
  // QUEUED without a job (claimable again, continuing from its checkpoint).
  // Returns the new state; FAILED_PRECONDITION if the run is terminal.
  StatusOr<RunState> EndSlurmJob(const std::string& id, bool interruption,
                                 const std::string& reason, int max_interruptions);
  // QUEUED and RUNNING runs with a Slurm job, in queue order (for a restart's
  // reconciliation).
  StatusOr<std::vector<RunRecord>> ListSlurmRuns();

  // Number of runs (in `state`, if given). -1 if the store cannot be read.
  int64_t CountRuns(std::optional<RunState> state);

  // ---- Samples ----

  // Stores `batch` in one transaction: all of it or none. Indices already stored for
  // the run are left as they are (INSERT OR IGNORE). NOT_FOUND if the run is unknown.
  // An empty batch is OK and writes nothing.
  Status AppendSamples(const std::string& run_id, const std::vector<drum::engine::Sample>& batch);

  // The oldest SUCCEEDED run other than `run_id` with exactly this resolved scene
  // whose summary names `build_id` (the engine's BuildIdentity) and that was
  // itself computed (not reused): its result is this run's, bit for bit. None if
  // there is no such run.
  StatusOr<std::optional<RunRecord>> FindSucceededTwin(const std::string& run_id,
                                                       const std::string& scene_json,
                                                       const std::string& build_id);
  // Copies every sample of `from_run` to `to_run` (indices kept; indices already
  // stored for `to_run` are left as they are), in one statement.
  Status CopySamples(const std::string& from_run, const std::string& to_run);

  // Removes the run's samples with index >= from_index (a restarted run whose
  // engine no longer reproduces them, e.g. after an upgrade). OK if none.
  Status DeleteSamplesFrom(const std::string& run_id, int64_t from_index);

  // Samples with index >= from_index in index order, at most `limit` (<= 0: no limit).
  // NOT_FOUND if the run is unknown (an existing run with no samples gives {}).
  StatusOr<std::vector<drum::engine::Sample>> ReadSamples(const std::string& run_id,
                                                          int64_t from_index, int64_t limit);

  // Number of samples stored for the run (0 if unknown), -1 if the store cannot be read.
  int64_t SampleCount(const std::string& run_id);

  // ---- Sweeps ----

  // Creates a QUEUED sweep and, in the same transaction, one QUEUED run per entry of
  // `point_scene_jsons` (sweep_point = its index, no request_id), so a crash never
  // leaves a sweep with half its runs. Idempotent on a non-empty `request_id` of the
  // same `owner` like CreateRun (*created=false, nothing added). `created` may be null. `owner`
  // is recorded on the sweep and on each of its point runs. Point i is named
  // "<name, or the sweep's id if empty>/<point_labels[i]>" (none without labels).
  StatusOr<SweepRecord> CreateSweep(const std::string& spec_json, const std::string& request_id,
                                    const std::vector<std::string>& point_scene_jsons,
                                    bool* created, const std::string& owner = "",
                                    const std::string& name = "",
                                    const std::vector<std::string>& point_labels = {});

  // NOT_FOUND if unknown.
  StatusOr<SweepRecord> GetSweep(const std::string& id);

  // Adds QUEUED point runs to a QUEUED or RUNNING sweep (an onset refinement's
  // next speeds) in one transaction, at the back of the queue, each with the
  // sweep's owner. A point whose index the sweep already has is skipped, so a
  // repeated call adds nothing. Returns the runs created, in the order given.
  // NOT_FOUND if the sweep is unknown, FAILED_PRECONDITION if it is terminal.
  StatusOr<std::vector<RunRecord>> AddSweepPoints(const std::string& sweep_id,
                                                  const std::vector<NewSweepPoint>& points);

  // The sweep `owner` created with `request_id`, or nullopt if none (INVALID_ARGUMENT
  // for an empty request_id).
  StatusOr<std::optional<SweepRecord>> FindSweepByRequestId(const std::string& request_id,
                                                            const std::string& owner = "");

  // Every sweep not in a terminal state (QUEUED or RUNNING), oldest first; for the
  // daemon's start-up re-check (unpaged: unfinished sweeps are few).
  StatusOr<std::vector<SweepRecord>> ListUnfinishedSweeps();

  // Newest first; paging as ListRuns.
  StatusOr<std::vector<SweepRecord>> ListSweeps(int page_size, const std::string& page_token,
                                                std::string* next_page_token);

  // Sets the sweep's state (finished_at = now when terminal; failure_reason "" stores
  // NULL). NOT_FOUND if unknown, FAILED_PRECONDITION if the sweep is already terminal
  // (setting the same terminal state again is also refused).
  Status UpdateSweepState(const std::string& id, RunState state, const std::string& failure_reason);

  // ---- Fits ----

  // Inserts or replaces the fit keyed by (sweep_id, kind, forcing_key). `kind` must be
  // "omega_c" or "onset" (forcing_key non-empty) or "model" (forcing_key "") else
  // INVALID_ARGUMENT;
  // NOT_FOUND if the sweep is unknown. Returns the stored record.
  StatusOr<FitRecord> UpsertFit(const std::string& sweep_id, const std::string& kind,
                                const std::string& forcing_key, const std::string& result_json);

  // Removes the fit (a model fit whose inputs no longer support it). NOT_FOUND if none.
  Status DeleteFit(const std::string& sweep_id, const std::string& kind,
                   const std::string& forcing_key);

  // NOT_FOUND if no such fit.
  StatusOr<FitRecord> GetFit(const std::string& sweep_id, const std::string& kind,
                             const std::string& forcing_key);

  // The sweep's fits ordered by kind, then forcing_key. {} if none (or unknown sweep).
  StatusOr<std::vector<FitRecord>> ListFits(const std::string& sweep_id);

 private:
  class ReaderLease;

  RunStore(std::string path, Options options, std::unique_ptr<Database> writer);

  // Borrows an idle reader connection (opening one if fewer than max_readers exist,
  // else waiting). The lease returns it on destruction.
  StatusOr<ReaderLease> AcquireReader();
  void ReleaseReader(std::unique_ptr<Database> db);

  double Now();  // requires writer_mu_
  std::string NewId(std::string_view prefix) ABSL_EXCLUSIVE_LOCKS_REQUIRED(writer_mu_);
  StatusOr<RunRecord> GetRunOn(Database& db, const std::string& id);
  StatusOr<SweepRecord> GetSweepOn(Database& db, const std::string& id);
  StatusOr<FitRecord> GetFitOn(Database& db, const std::string& sweep_id, const std::string& kind,
                               const std::string& forcing_key);
  // Inserts a QUEUED run inside the caller's transaction; requires writer_mu_.
  StatusOr<std::string> InsertRunLocked(const std::string& scene_json,
                                        const std::string& request_id, const std::string& sweep_id,
                                        int64_t sweep_point, double now, const std::string& owner,
                                        const std::string& name)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(writer_mu_);

  const std::string path_;
  const Options options_;

  Mutex writer_mu_;  // serializes every write
  std::unique_ptr<Database> writer_ ABSL_GUARDED_BY(writer_mu_);
  std::mt19937_64 rng_ ABSL_GUARDED_BY(writer_mu_);

  Mutex readers_mu_;
  std::condition_variable readers_cv_;
  std::vector<std::unique_ptr<Database>> idle_readers_ ABSL_GUARDED_BY(readers_mu_);
  int open_readers_ ABSL_GUARDED_BY(readers_mu_) = 0;
};

}  // namespace drum::storage

#endif  // DRUM_STORAGE_RUN_STORE_H_
