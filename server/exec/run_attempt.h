// RunAttempt: the daemon's side of one attempt of one run, whoever runs its
// engine (a worker process over WorkerService, or an engine on an executor
// thread in the in-process mode of the tests). It is the run's sample sink:
//   - the replay check: a restarted run must reproduce the samples its earlier
//     attempt stored (the engine is deterministic); at the first sample that
//     differs, the stored series from there on is replaced and the summary
//     says so, so the store never holds a mix of two trajectories;
//   - live fan-out to watchers (RunHub::Publish) and persistence in batches;
//   - progress into the store, which also tells whether a cancel was asked;
// and it makes the attempt's final state transition (Conclude).
//
// Thread-safety: not thread-safe; the attempt's feeder (one Work call, or the
// engine's thread) calls it from one thread at a time.
#ifndef DRUM_SERVER_EXEC_RUN_ATTEMPT_H_
#define DRUM_SERVER_EXEC_RUN_ATTEMPT_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "base/status.h"
#include "engine/run_scene.h"
#include "engine/sample.h"
#include "server/exec/run_hub.h"
#include "storage/run_store.h"

namespace drum::server {

// How an attempt's engine ended, as the executor learned it.
struct AttemptOutcome {
  // The engine's status (OK, CANCELLED, DIVERGED, ...); INTERNAL when the
  // worker process died or never reported (the message says how).
  Status status;
  std::string summary_json;           // convert/summary_conversion.h SummaryToJsonText; "" if none
  bool checkpointed_at_stop = false;  // the stop wrote a checkpoint to continue from
  int64_t resumed_from_step = 0;      // > 0: continued a checkpoint at that step
  bool stopped_by_signal = false;     // a signal to the worker, not the daemon, stopped it
};

// Why an attempt stopped early, as the executor asked it to.
struct StopReasons {
  bool user_cancel = false;  // CancelRun / CancelSweep
  bool drain = false;        // the daemon is shutting down (checkpoint, requeue)
};

class RunAttempt {
 public:
  struct Options {
    size_t batch_samples = 64;   // persist after this many samples...
    double batch_seconds = 0.5;  // ...or this many wall seconds, whichever first
    // While the store refuses the attempt's final state (its disk is full),
    // Conclude retries every retry_seconds until it is recorded or give_up()
    // (may be empty: never) returns true, e.g. because the daemon drains; a
    // run left RUNNING then is requeued by the next start.
    std::function<bool()> give_up;
    double retry_seconds = 1;
  };

  // `store` and `hub` must outlive the attempt. `run` is the record as claimed.
  RunAttempt(storage::RunStore* store, RunHub* hub, storage::RunRecord run, Options options);

  const storage::RunRecord& run() const { return run_; }

  // One finished sample, in index order. Once a batch could not be stored the
  // samples are dropped (neither buffered nor published): the caller stops the
  // engine and the run ends FAILED ("storage: ...").
  void OnSample(const engine::Sample& sample);
  // A progress report; returns true when the store says a cancel was requested
  // (the caller stops the engine).
  bool OnProgress(const engine::Progress& progress);
  // Persists the pending batch. False once the store has failed (the engine
  // must stop: its samples could not be kept).
  bool Flush();
  bool storage_ok() const { return storage_error_.ok(); }

  // The attempt's end: SUCCEEDED, FAILED (with the reason), CANCELLED, or back
  // to QUEUED when a drain (or the worker itself, before a time limit) stopped
  // it with a checkpoint or before its rotating phase. Flushes first. Removes
  // the run's checkpoint file when the run is terminal. Returns true when the
  // run is terminal (false: requeued).
  bool Conclude(const AttemptOutcome& outcome, const StopReasons& stop,
                const std::string& checkpoint_path, const std::string& worker);

 private:
  // Conclude's two ends: back to QUEUED (logged with why), or the final state
  // recorded (retried while the disk is full, until options_.give_up).
  void Requeue(const AttemptOutcome& outcome, const StopReasons& stop,
               const std::string& checkpoint_path, const std::string& worker);
  void RecordFinal(storage::RunState final_state, const std::string& reason,
                   const std::string& summary, const std::string& worker, int64_t steps,
                   double wall_seconds);

  storage::RunStore* const store_;
  RunHub* const hub_;
  const storage::RunRecord run_;
  const Options options_;

  std::vector<engine::Sample> earlier_;  // samples stored by an earlier attempt
  bool replay_checked_ = true;
  std::string replay_warning_;  // set when a restart did not reproduce them
  std::vector<engine::Sample> batch_;
  std::chrono::steady_clock::time_point last_flush_;
  Status storage_error_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_RUN_ATTEMPT_H_
